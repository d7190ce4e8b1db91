"""HeLion in the SITL: the planner's exact model, the RPT outer loop, and an LQR inner loop
designed here from the model's own linearization at hover.

Inner loop. Linearize f at the hover trim (CasADi Jacobians of the exact model), keep the
attitude subsystem [phi theta psi p q r a_s b_s delta_ped_int] with inputs [delta_lat
delta_lon delta_ped], discretize it at the controller step (zero-order hold) and solve the
discrete LQR (weights below). Collective: the body-z acceleration per unit delta_col from
the same linearization maps the thrust the outer loop asks for.

Attitude references from the outer loop's acceleration command a (NED):
* with the plan's controls as feed-forward (the vehicle was given the plan): around the
  plan's own attitude, flap and pedal-integrator states, the acceleration *correction*
  a - a_plan maps linearly (heading frame: d theta = -d a_x / g, d phi = d a_y / g);
  the plan's controls are the base the LQR corrects;
* without: the thrust direction that gives a, offset by the hover trim attitude (the
  trim roll balances the tail rotor's side force), around the hover trim controls.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np
from scipy import linalg, signal

from mavio.protocol import MavType
from planner.models.helion import HelionModel
from planner.models.quadrotor import rotation_body_to_ned
from sitl.control import (
    Ref,
    RptTuning,
    attitude_from_acceleration,
    rpt_outer_loop,
    wrap_pi,
)
from sitl.vehicles import ControllerExpr, SimVehicle, VehicleSpec

HELION_SPEC = VehicleSpec(name="helion", mav_type=MavType.HELICOPTER, dt_s=0.01, substeps=1,
                          memory_len=3)
ATTITUDE_STATES = (6, 7, 8, 9, 10, 11, 12, 13, 14)  # phi theta psi p q r a_s b_s ped_int
ATTITUDE_INPUTS = (1, 2, 3)                         # delta_lat delta_lon delta_ped
HELION_TUNING = RptTuning(omega_n_rad_s=1.0, zeta=1.0, omega_i_rad_s=0.35, epsilon=0.5,
                          accel_limit_horizontal_m_s2=3.0, accel_limit_vertical_m_s2=3.0)


@dataclass(frozen=True)
class LqrWeights:
    """Diagonal LQR weights (state order ATTITUDE_STATES, input order ATTITUDE_INPUTS)."""

    q: tuple[float, ...] = (4000.0, 4000.0, 100.0, 4.0, 4.0, 4.0, 1.0, 1.0, 1.0)
    r: tuple[float, ...] = (100.0, 100.0, 400.0)


@dataclass(frozen=True)
class HelionInnerDesign:
    gain: np.ndarray          # (3, 9) discrete LQR gain
    accel_per_col: float      # d(w_dot)/d(delta_col) at hover, m/s^2 per unit
    trim_state: np.ndarray
    trim_control: np.ndarray
    closed_loop_poles: np.ndarray


def design_inner_loop(model: HelionModel, dt_s: float,
                      weights: LqrWeights = LqrWeights()) -> HelionInnerDesign:
    trim = model.hover_trim()
    x = ca.SX.sym("x", 15)
    u = ca.SX.sym("u", 4)
    fx = model.f(x, u)
    jac = ca.Function("helion_linearization", [x, u], [ca.jacobian(fx, x), ca.jacobian(fx, u)])
    a_full, b_full = (np.asarray(m) for m in jac(trim.state, trim.control))
    idx, inp = list(ATTITUDE_STATES), list(ATTITUDE_INPUTS)
    a = a_full[np.ix_(idx, idx)]
    b = b_full[np.ix_(idx, inp)]
    ad, bd, *_ = signal.cont2discrete((a, b, np.eye(len(idx)), np.zeros((len(idx), 3))),
                                      dt_s, method="zoh")
    q, r = np.diag(weights.q), np.diag(weights.r)
    p = linalg.solve_discrete_are(ad, bd, q, r)
    gain = np.linalg.solve(r + bd.T @ p @ bd, bd.T @ p @ ad)
    poles = np.linalg.eigvals(ad - bd @ gain)
    return HelionInnerDesign(gain=gain, accel_per_col=float(b_full[5, 0]),
                             trim_state=trim.state, trim_control=trim.control,
                             closed_loop_poles=np.log(poles.astype(complex)) / dt_s)


def helion_controller(model: HelionModel, design: HelionInnerDesign,
                      tuning: RptTuning) -> ControllerExpr:
    g = model.params.g_m_s2
    k = ca.DM(design.gain)
    xt, ut = design.trim_state, design.trim_control
    b_w = design.accel_per_col

    def controller(x: Any, mem: Any, ref: Any, uff: Any, xff: Any, ff_on: Any, noise: Any,
                   dt: Any) -> tuple[Any, Any]:
        phi, theta, psi = x[6], x[7], x[8]
        pos = x[0:3] + noise[0:3]
        vel = rotation_body_to_ned(phi, theta, psi) @ x[3:6] + noise[3:6]
        a_cmd, integral, a_fb = rpt_outer_loop(pos, vel, mem[0:3], ref, dt, tuning)
        # Without feed-forward: full inversion around hover.
        roll_h, pitch_h, f_h = attitude_from_acceleration(a_cmd, psi, g, 0.5)
        roll_h = roll_h + xt[6]
        pitch_h = pitch_h + xt[7]
        # With feed-forward: the feedback correction around the plan's attitude.
        da = a_fb
        c, s = ca.cos(psi), ca.sin(psi)
        da_x = c * da[0] + s * da[1]
        da_y = -s * da[0] + c * da[1]
        roll_f = xff[6] + da_y / g
        pitch_f = xff[7] - da_x / g
        # Specific force of the plan's own acceleration (from its state and control, so
        # never of a setpoint's, which may be clamped or wiggle) and with the correction.
        a_plan = _plan_accel(model, xff, uff)
        f_ref = ca.sqrt(a_plan[0] ** 2 + a_plan[1] ** 2 + (a_plan[2] - g) ** 2)
        a_corr = a_plan + da
        f_cmd = ca.sqrt(a_corr[0] ** 2 + a_corr[1] ** 2 + (a_corr[2] - g) ** 2)
        on = ff_on[0]
        roll_d = on * roll_f + (1 - on) * roll_h
        pitch_d = on * pitch_f + (1 - on) * pitch_h
        base_u = on * uff + (1 - on) * ca.DM(ut)
        base_x = on * xff + (1 - on) * ca.DM(xt)
        # Collective: more upward specific force = more negative delta_col (b_w > 0).
        f_base = on * f_ref + (1 - on) * g
        col = base_u[0] - ((on * f_cmd + (1 - on) * f_h) - f_base) / b_w
        yaw_err = wrap_pi(ref[Ref.YAW] - psi) * ref[Ref.YAW_VALID]
        r_ref = on * xff[11] + (1 - on) * ref[Ref.YAW_RATE] * ref[Ref.YAW_RATE_VALID]
        err = ca.vertcat(roll_d - phi, pitch_d - theta, yaw_err,
                         base_x[9] - x[9], base_x[10] - x[10], r_ref - x[11],
                         base_x[12] - x[12], base_x[13] - x[13], base_x[14] - x[14])
        du = k @ err
        u = ca.vertcat(col, base_u[1] + du[0], base_u[2] + du[1], base_u[3] + du[2])
        lo = ca.DM([-0.4, -0.3, -0.3, -0.3])
        hi = ca.DM([0.1, 0.3, 0.3, 0.3])
        return ca.fmin(ca.fmax(u, lo), hi), integral

    return controller


def _plan_accel(model: HelionModel, x: Any, u: Any) -> Any:
    """NED acceleration of state x under control u: R_nb (d[u v w]/dt + omega x [u v w])."""
    dx = model.f(x, u)
    vel_b, rates = x[3:6], x[9:12]
    return rotation_body_to_ned(x[6], x[7], x[8]) @ (dx[3:6] + ca.cross(rates, vel_b))


def make_helion(tuning: RptTuning = HELION_TUNING,
                weights: LqrWeights = LqrWeights()) -> SimVehicle:
    model = HelionModel()
    design = design_inner_loop(model, HELION_SPEC.dt_s, weights)
    state = design.trim_state.copy()
    state[6:8] = 0.0  # on the ground, level
    state[12:14] = 0.0
    vehicle = SimVehicle(HELION_SPEC, model, helion_controller(model, design, tuning), state,
                         design.trim_control)
    vehicle.trim_state[:] = design.trim_state
    vehicle.xff[:] = design.trim_state
    vehicle.design = design  # type: ignore[attr-defined]
    return vehicle
