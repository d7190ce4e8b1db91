"""Simulated vehicles: a model from planner/models, its controller, one generated step.

Each vehicle compiles one CasADi function ``step(x, mem, ref, uff, xff, ff_on, noise,
wind, armed, dt) -> (x_next, mem_next, u)`` (``uff``, ``xff``: the plan's control and
state now, used when ``ff_on``) (controller at the start of the step, the control
held over ``substeps`` RK4 steps of the exact model, smoothing 0) and calls it through
CasADi's buffer interface: about 2 us per call, so the Python loop around it sets the
speed, not the maths.

Array shapes: ``state`` (nx,) in the model's state order; ``ref`` (REF_LEN,), see
sitl/control.py; ``wind`` (3,) NED m/s; ``noise`` (6,) NED position m, velocity m/s.
Ground: z = 0 (NED down) is the ground at home; the vehicle cannot sink below it, and a
disarmed vehicle on the ground stays put.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from mavio.protocol import MavType
from planner.models.quadrotor import QuadrotorModel, mixer_matrix, rotation_body_to_ned
from planner.models.quadrotor_params import QUADROTOR, QuadrotorParams
from sitl.control import (
    NOISE_LEN,
    REF_LEN,
    Ref,
    RptTuning,
    attitude_from_acceleration,
    rpt_outer_loop,
    yaw_rate_command,
)

# controller(x, mem, ref, uff, xff, ff_on, noise, dt) -> (u, mem_next)
ControllerExpr = Callable[[Any, Any, Any, Any, Any, Any, Any, Any], tuple[Any, Any]]


@dataclass(frozen=True)
class VehicleSpec:
    """What the autopilot needs to know of a vehicle beyond its dynamics."""

    name: str
    mav_type: int              # MAV_TYPE of its heartbeat
    dt_s: float                # controller period = one step
    substeps: int              # RK4 steps per controller step
    memory_len: int            # controller memory (integrators)


def _rk4(f: Callable[[Any], Any], x: Any, h: Any) -> Any:
    k1 = f(x)
    k2 = f(x + h / 2 * k1)
    k3 = f(x + h / 2 * k2)
    k4 = f(x + h * k3)
    return x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


class SimVehicle:
    """A model, its controller and its state; ``step()`` advances one ``spec.dt_s``."""

    def __init__(self, spec: VehicleSpec, model: Any, controller: ControllerExpr,
                 initial_state: np.ndarray, trim_control: np.ndarray) -> None:
        self.spec = spec
        self.model = model
        nx, nu, nm = len(model.state_names), len(model.control_names), spec.memory_len
        self.nx, self.nu = nx, nu
        x = ca.SX.sym("x", nx)
        mem = ca.SX.sym("mem", nm)
        ref = ca.SX.sym("ref", REF_LEN)
        uff = ca.SX.sym("uff", nu)
        xff = ca.SX.sym("xff", nx)
        ff_on = ca.SX.sym("ff_on")
        noise = ca.SX.sym("noise", NOISE_LEN)
        wind = ca.SX.sym("wind", 3)
        armed = ca.SX.sym("armed")
        dt = ca.SX.sym("dt")
        u, mem_next = controller(x, mem, ref, uff, xff, ff_on, noise, dt)
        u = u * armed
        h = dt / spec.substeps
        x_next = x
        for _ in range(spec.substeps):
            x_next = _rk4(lambda s: model.f(s, u, wind), x_next, h)
        self._function = ca.Function(
            f"{spec.name}_step", [x, mem, ref, uff, xff, ff_on, noise, wind, armed, dt],
            [x_next, mem_next, u])
        self.state = np.array(initial_state, dtype=float)
        self.memory = np.zeros(nm)
        self.ref = np.zeros(REF_LEN)
        self.trim_control = np.array(trim_control, dtype=float)
        self.trim_state = np.array(initial_state, dtype=float)
        self.uff = self.trim_control.copy()
        self.xff = self.trim_state.copy()
        self.ff_on = np.zeros(1)
        self.noise = np.zeros(NOISE_LEN)
        self.wind = np.zeros(3)
        self.armed = np.zeros(1)
        self._dt = np.array([spec.dt_s])
        self._x_next = np.zeros(nx)
        self._mem_next = np.zeros(nm)
        self.control = np.zeros(nu)
        buf, self._eval = self._function.buffer()
        inputs = (self.state, self.memory, self.ref, self.uff, self.xff, self.ff_on, self.noise,
                  self.wind, self.armed, self._dt)
        for i, arr in enumerate(inputs):
            buf.set_arg(i, memoryview(arr))  # type: ignore[call-arg, arg-type]
        for i, arr in enumerate((self._x_next, self._mem_next, self.control)):
            buf.set_res(i, memoryview(arr))  # type: ignore[call-arg, arg-type]
        self._buffer = buf  # keeps the buffer (and so the views) alive
        self.time_s = 0.0
        self.hold_position(self.state[0:3], float(self.state[8]))

    # ---- stepping -------------------------------------------------------------------
    def step(self) -> None:
        on_ground = self.state[2] >= 0.0
        if on_ground and not self.armed[0]:
            self._rest_on_ground()
        else:
            self._eval()
            if not np.all(np.isfinite(self._x_next)):
                # A state that left the reals would poison everything after it; put the
                # vehicle down where it was instead (never expected; counted).
                self.nonfinite_steps += 1
                self._rest_on_ground()
            else:
                self.state[:] = self._x_next
                self.memory[:] = self._mem_next
                if self.state[2] > 0.0:
                    self._touch_ground()
        self.time_s += self.spec.dt_s
        self.ref[Ref.TAU] += self.spec.dt_s

    nonfinite_steps = 0

    def _rest_on_ground(self) -> None:
        self.state[2] = max(0.0, min(self.state[2], 0.0))
        self.state[3:6] = 0.0
        self.state[6:8] = 0.0
        self.state[9:12] = 0.0
        self.memory[:] = 0.0

    def _touch_ground(self) -> None:
        self.state[2] = 0.0
        vertical = self.velocity_ned_m_s()[2]
        if vertical > 0.0:  # sinking into the ground: stop, and level the vehicle
            self.state[3:6] = 0.0
            self.state[6:8] = 0.0
            self.state[9:12] = 0.0

    # ---- references -----------------------------------------------------------------
    def set_reference(self, position_ned_m: Any = None, velocity_ned_m_s: Any = None,
                      accel_ned_m_s2: Any = None, yaw_rad: float | None = None,
                      yaw_rate_rad_s: float | None = None) -> None:
        """A new setpoint: fields left None are not controlled (their valid flag is 0)."""
        r = self.ref
        r[:] = 0.0
        if position_ned_m is not None:
            r[Ref.POSITION] = position_ned_m
            r[Ref.POSITION_VALID] = 1.0
        if velocity_ned_m_s is not None:
            r[Ref.VELOCITY] = velocity_ned_m_s
            r[Ref.VELOCITY_VALID] = 1.0
        if accel_ned_m_s2 is not None:
            r[Ref.ACCELERATION] = accel_ned_m_s2
            r[Ref.ACCELERATION_VALID] = 1.0
        if yaw_rad is not None:
            r[Ref.YAW] = yaw_rad
            r[Ref.YAW_VALID] = 1.0
        if yaw_rate_rad_s is not None:
            r[Ref.YAW_RATE] = yaw_rate_rad_s
            r[Ref.YAW_RATE_VALID] = 1.0

    def held_yaw_rad(self) -> float:
        """The yaw the reference holds, or the present heading when it holds none."""
        if self.ref[Ref.YAW_VALID]:
            return float(self.ref[Ref.YAW])
        return float(self.euler_rad()[2])

    def reference_age_s(self, age_s: float) -> None:
        """Set how old the present reference already is (it arrived ``age_s`` ago)."""
        self.ref[Ref.TAU] = age_s

    def hold_position(self, position_ned_m: Any, yaw_rad: float) -> None:
        self.set_reference(position_ned_m=np.array(position_ned_m, dtype=float),
                           velocity_ned_m_s=np.zeros(3), yaw_rad=yaw_rad)

    def set_feed_forward(self, control: np.ndarray | None,
                         state: np.ndarray | None = None) -> None:
        """The plan's control (and state) now; None switches feed-forward off."""
        if control is None:
            self.ff_on[0] = 0.0
        else:
            self.uff[:] = control
            if state is not None:
                self.xff[:] = state
            self.ff_on[0] = 1.0

    def teleport(self, offset_ned_m: Any) -> None:
        self.state[0:3] += np.asarray(offset_ned_m, dtype=float)
        self.state[2] = min(self.state[2], 0.0)

    def reset_integrators(self) -> None:
        self.memory[:] = 0.0

    # ---- readings -------------------------------------------------------------------
    def position_ned_m(self) -> np.ndarray:
        return self.state[0:3].copy()

    def euler_rad(self) -> tuple[float, float, float]:
        return float(self.state[6]), float(self.state[7]), float(self.state[8])

    def body_rates_rad_s(self) -> tuple[float, float, float]:
        return float(self.state[9]), float(self.state[10]), float(self.state[11])

    def velocity_ned_m_s(self) -> np.ndarray:
        phi, theta, psi = self.euler_rad()
        return _r_nb(phi, theta, psi) @ self.state[3:6]

    @property
    def on_ground(self) -> bool:
        return bool(self.state[2] >= -0.02 and abs(self.velocity_ned_m_s()[2]) < 0.3)


def _r_nb(phi: float, theta: float, psi: float) -> np.ndarray:
    cph, sph, cth, sth = math.cos(phi), math.sin(phi), math.cos(theta), math.sin(theta)
    cps, sps = math.cos(psi), math.sin(psi)
    return np.array([
        [cth * cps, sph * sth * cps - cph * sps, cph * sth * cps + sph * sps],
        [cth * sps, sph * sth * sps + cph * cps, cph * sth * sps - sph * cps],
        [-sth, sph * cth, cph * cth]])


# ---- the quadrotor ----------------------------------------------------------------------

QUADROTOR_SPEC = VehicleSpec(name="quadrotor", mav_type=MavType.QUADROTOR, dt_s=0.004,
                             substeps=1, memory_len=3)


def quadrotor_controller(params: QuadrotorParams, tuning: RptTuning) -> ControllerExpr:
    """RPT outer loop, Naza-like attitude loop, X mixer (all CasADi).

    With the plan's feed-forward on (a plan of this model), the outer loop adds its
    feedback to the plan's own specific force (its rotors' thrust along its body z, the
    plan's drag in it; never a setpoint's acceleration), and the attitude command leads
    by the known attitude loop: plus
    2 zeta / wn times the plan's body rates and 1 / wn^2 their derivatives, so that
    the loop's output is the plan's attitude (RPT's perfect-tracking feed-forward;
    without the lead a 2.7 kg quadrotor on gates-4 lagged 0.2 s and 0.14 m, 2026-12-25).
    The rotors get the plan's commands (which already lead their 0.04 s lag) plus the
    loop's correction to the plan's thrusts.
    """
    mix_inv = ca.DM(np.linalg.inv(mixer_matrix(params)))
    ixx, iyy, izz = params.inertia_kg_m2
    inertia = ca.DM(np.diag([ixx, iyy, izz]))
    wn, zeta = params.attitude_wn_rad_s, params.attitude_zeta
    model = QuadrotorModel(params)
    lead_rate_s, lead_accel_s2 = 2.0 * zeta / wn, 1.0 / wn**2
    tilt = params.tilt_max_rad

    def controller(x: Any, mem: Any, ref: Any, uff: Any, xff: Any, ff_on: Any, noise: Any,
                   dt: Any) -> tuple[Any, Any]:
        phi, theta, psi = x[6], x[7], x[8]
        rates = x[9:12]
        pos = x[0:3] + noise[0:3]
        vel = rotation_body_to_ned(phi, theta, psi) @ x[3:6] + noise[3:6]
        a_cmd, integral, a_fb = rpt_outer_loop(pos, vel, mem[0:3], ref, dt, tuning)
        on = ff_on[0]
        dx_ff = model.f(xff, uff)
        # the plan's specific force (its rotors' thrust along its body z, per kg) as the
        # acceleration it makes against gravity alone: the plan's drag is in it, which
        # a reconstruction from the plan's acceleration would leave to the feedback
        # (0.15 1/s x 7 m/s = 1 m/s^2 on gates-4)
        thrust_ff = xff[12] + xff[13] + xff[14] + xff[15]
        a_thrust = rotation_body_to_ned(xff[6], xff[7], xff[8]) @ ca.vertcat(
            0.0, 0.0, -thrust_ff / params.mass_kg) + ca.vertcat(0.0, 0.0, params.gravity_m_s2)
        a_use = on * (a_thrust + a_fb) + (1 - on) * a_cmd
        roll_d, pitch_d, f_norm = attitude_from_acceleration(
            a_use, psi, params.gravity_m_s2, tilt)
        # the lead in body rates, as the loop damps body rates: at the plan, the loop's
        # angular acceleration is then the plan's own
        roll_d = roll_d + on * (lead_rate_s * xff[9] + lead_accel_s2 * dx_ff[9])
        pitch_d = pitch_d + on * (lead_rate_s * xff[10] + lead_accel_s2 * dx_ff[10])
        roll_d = ca.fmin(ca.fmax(roll_d, -tilt), tilt)
        pitch_d = ca.fmin(ca.fmax(pitch_d, -tilt), tilt)
        # the yaw-rate loop follows body r: the plan's, not the setpoint's heading rate
        # (they differ by the bank: 12 % and a q term at 20 deg of roll and pitch)
        r_d = yaw_rate_command(psi, ref, 2.0) + on * (
            xff[11] - ref[Ref.YAW_RATE] * ref[Ref.YAW_RATE_VALID])
        alpha = ca.vertcat(wn**2 * (roll_d - phi) - 2 * zeta * wn * rates[0],
                           wn**2 * (pitch_d - theta) - 2 * zeta * wn * rates[1],
                           params.yaw_rate_gain_1_s * (r_d - rates[2]) + on * dx_ff[11])
        torque = inertia @ alpha + ca.cross(rates, inertia @ rates)
        wrench = ca.vertcat(params.mass_kg * f_norm, torque)
        thrusts = mix_inv @ wrench
        u_loop = thrusts / params.rotor_thrust_max_n
        u_ff = uff + (thrusts - xff[12:16]) / params.rotor_thrust_max_n
        u = on * u_ff + (1 - on) * u_loop
        return ca.fmin(ca.fmax(u, 0.0), 1.0), integral

    return controller


def make_quadrotor(params: QuadrotorParams = QUADROTOR,
                   tuning: RptTuning | None = None,
                   position_ned_m: tuple[float, float, float] = (0.0, 0.0, 0.0),
                   yaw_rad: float = 0.0) -> SimVehicle:
    model = QuadrotorModel(params)
    trim = model.hover_trim(position_ned_m, yaw_rad)
    state = trim.state.copy()
    state[12:16] = 0.0  # motors stopped on the ground
    return SimVehicle(QUADROTOR_SPEC, model,
                      quadrotor_controller(params, tuning or RptTuning()), state,
                      trim.control)
