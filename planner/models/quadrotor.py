"""The flight-test quadrotor: 6-DOF rigid body, four first-order motors, X mixing, linear drag.

State (16): position NED (m), body velocity u v w (m/s), Euler ZYX phi theta psi (rad),
body rates p q r (rad/s), rotor thrusts f1..f4 (N). Control (4): normalized thrust
commands c1..c4 in [0, 1] (command = c_i * max rotor thrust); each rotor follows its
command with a first-order lag.

Rotor layout, PX4's quad X numbering (body x forward, y right, z down): 1 front right
(CCW), 2 rear left (CCW), 3 front left (CW), 4 rear right (CW). A rotor spinning CCW seen
from above pushes the body clockwise seen from above, which is +yaw in NED.

Numbers: planner/models/quadrotor_params.py (mass from the seed, the rest estimates).
The model has no non-smooth operation, so ``smoothing`` changes nothing.
"""

from __future__ import annotations

import math
from typing import Any

import casadi as ca
import numpy as np

from planner.models.base import BODY_VELOCITY_NAMES, Bounds, Trim
from planner.models.quadrotor_params import QUADROTOR, QuadrotorParams

STATE_NAMES = ("px", "py", "pz", "u", "v", "w", "phi", "theta", "psi", "p", "q", "r",
               "f1", "f2", "f3", "f4")
CONTROL_NAMES = ("c1", "c2", "c3", "c4")


def rotor_geometry(params: QuadrotorParams) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(x_m, y_m, yaw_sign) of rotors 1..4 in the body frame; each (4,)."""
    d = params.arm_m / math.sqrt(2.0)
    x = np.array([d, -d, d, -d])
    y = np.array([d, -d, -d, d])
    yaw_sign = np.array([1.0, 1.0, -1.0, -1.0])
    return x, y, yaw_sign


def mixer_matrix(params: QuadrotorParams) -> np.ndarray:
    """(4, 4) map from rotor thrusts (N) to [total thrust N, L, M, N (N m)] in body axes."""
    x, y, s = rotor_geometry(params)
    return np.vstack([np.ones(4), -y, x, s * params.torque_per_thrust_m])


def rotation_body_to_ned(phi: Any, theta: Any, psi: Any) -> Any:
    """R_nb (3x3 CasADi or NumPy-compatible), Euler ZYX."""
    cph, sph = ca.cos(phi), ca.sin(phi)
    cth, sth = ca.cos(theta), ca.sin(theta)
    cps, sps = ca.cos(psi), ca.sin(psi)
    return ca.vertcat(
        ca.horzcat(cth * cps, sph * sth * cps - cph * sps, cph * sth * cps + sph * sps),
        ca.horzcat(cth * sps, sph * sth * sps + cph * cps, cph * sth * sps - sph * cps),
        ca.horzcat(-sth, sph * cth, cph * cth))


class QuadrotorModel:
    """VehicleModel of the NUS flight-test quadrotor (numbers mostly estimates)."""

    name = "quadrotor"
    state_names = STATE_NAMES
    control_names = CONTROL_NAMES
    velocity_names: tuple[str, str, str] = BODY_VELOCITY_NAMES
    pin_trim_controls = True
    steers_heading = True
    # the self-refinement's first mesh (planner.solve.initial_mesh): five nodes per element
    # do not resolve the motors' 0.04 s lag under moving commands (gates-4: 10 x 5 49 cm
    # off in the RK check, 12 x 8 4.3 cm; 2026-12-25)
    plan_degree = 8
    plan_seconds_per_element = 1.2

    def __init__(self, params: QuadrotorParams = QUADROTOR) -> None:
        self.params = params
        self._mix = mixer_matrix(params)

    def f(self, x: Any, u: Any, wind_ned_m_s: Any = None, smoothing: float = 0.0) -> Any:
        p = self.params
        phi, theta, psi = x[6], x[7], x[8]
        rates = ca.vertcat(x[9], x[10], x[11])
        vel_b = ca.vertcat(x[3], x[4], x[5])
        thrusts = ca.vertcat(x[12], x[13], x[14], x[15])
        r_nb = rotation_body_to_ned(phi, theta, psi)
        wind = ca.DM.zeros(3) if wind_ned_m_s is None else ca.vertcat(*[wind_ned_m_s[i]
                                                                        for i in range(3)])
        air_b = vel_b - r_nb.T @ wind
        wrench = ca.DM(self._mix) @ thrusts
        drag = ca.vertcat(*[-p.drag_n_s_m[i] * air_b[i] for i in range(3)])
        g_b = r_nb.T @ ca.DM([0.0, 0.0, p.gravity_m_s2])
        force_b = ca.vertcat(0.0, 0.0, -wrench[0]) + drag
        acc_b = force_b / p.mass_kg + g_b - ca.cross(rates, vel_b)
        ixx, iyy, izz = p.inertia_kg_m2
        pr, qr, rr = rates[0], rates[1], rates[2]
        dp = (wrench[1] + (iyy - izz) * qr * rr) / ixx
        dq = (wrench[2] - (ixx - izz) * pr * rr) / iyy
        dr = (wrench[3] + (ixx - iyy) * pr * qr) / izz
        dphi = pr + ca.sin(phi) * ca.tan(theta) * qr + ca.cos(phi) * ca.tan(theta) * rr
        dtheta = ca.cos(phi) * qr - ca.sin(phi) * rr
        dpsi = (ca.sin(phi) * qr + ca.cos(phi) * rr) / ca.cos(theta)
        cmd = ca.vertcat(u[0], u[1], u[2], u[3]) * p.rotor_thrust_max_n
        dthrust = (cmd - thrusts) / p.motor_time_constant_s
        return ca.vertcat(r_nb @ vel_b, acc_b, dphi, dtheta, dpsi, dp, dq, dr, dthrust)

    def hover_trim(self, position_ned_m: tuple[float, float, float] = (0.0, 0.0, 0.0),
                   yaw_rad: float = 0.0) -> Trim:
        p = self.params
        f_hover = p.hover_thrust_per_rotor_n
        state = np.zeros(len(STATE_NAMES))
        state[0:3] = position_ned_m
        state[8] = yaw_rad
        state[12:16] = f_hover
        control = np.full(4, f_hover / p.rotor_thrust_max_n)
        residual = float(np.max(np.abs(np.asarray(self.f(state, control)).ravel())))
        return Trim(state=state, control=control, residual=residual)

    def default_bounds(self) -> Bounds:
        """What a plan may ask: tilt, rotor thrust commands and body rates inside the
        planning limits of quadrotor_params (the tracker flies the margin); the rotor
        commands' rates bounded."""
        p = self.params
        tilt = p.plan_tilt_max_rad
        f_max = p.rotor_thrust_max_n
        lo, hi = p.plan_command_range
        rates = dict(zip(("p", "q", "r"), p.plan_body_rate_max_rad_s, strict=True))
        state = {"phi": (-tilt, tilt), "theta": (-tilt, tilt),
                 **{f"f{i}": (0.0, f_max) for i in range(1, 5)},
                 **{name: (-limit, limit) for name, limit in rates.items()}}
        rate = p.plan_command_rate_max_1_s
        return Bounds(state=state, control={n: (lo, hi) for n in CONTROL_NAMES},
                      control_rate={n: (-rate, rate) for n in CONTROL_NAMES})
