"""Controllers, written as CasADi expressions so that one generated function steps
controller and vehicle together (sitl/vehicles.py).

* The RPT outer loop (both vehicles): per NED axis an acceleration command
  ``a = a_r - k_p e - k_d de - k_i int(e)``, e = x - x_r, with the gains from Chen's
  robust-perfect-tracking choice in a tuning parameter epsilon: closed-loop error
  dynamics ``(s + w_i/eps)(s^2 + 2 zeta w_n s/eps + w_n^2/eps^2)`` (the structure of the
  NUS flight code's ``ctl.cpp``, which flew the seed's flight test). Integrators and the
  acceleration command are clamped.
* The quadrotor's Naza-like attitude loop: the acceleration command becomes a thrust
  direction and magnitude (exact inversion instead of Naza's linear stick map), the
  attitude follows a second-order law of natural frequency w_n, damping zeta (estimates in
  planner/models/quadrotor_params.py), the torques go through the X mixer to the motors.
* HeLion's inner loop: LQR state feedback on the attitude subsystem of the model's own
  linearization at hover (sitl/helion_vehicle.py), plus the plan's controls as
  feed-forward when the vehicle was given the plan.

Reference vector (``REF_LEN`` floats, NED, SI), as the autopilot fills it: its layout is
``Ref`` (position, velocity, acceleration, yaw, yaw rate, a valid flag for each, and tau,
the seconds since the setpoint arrived).

Between setpoints the reference is extrapolated by its own velocity and acceleration
over ``tau`` (a 50 Hz stream at 3.8 m/s would otherwise be a 7.6 cm staircase).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import casadi as ca


class Ref:
    """Where each part of the reference vector lives (indices and slices of it)."""

    POSITION = slice(0, 3)        # NED m
    VELOCITY = slice(3, 6)        # NED m/s
    ACCELERATION = slice(6, 9)    # NED m/s^2
    YAW = 9                       # rad
    YAW_RATE = 10                 # rad/s
    POSITION_VALID = 11           # 1.0: the part above is to be followed, 0.0: not given
    VELOCITY_VALID = 12
    ACCELERATION_VALID = 13
    YAW_VALID = 14
    YAW_RATE_VALID = 15
    TAU = 16                      # s since the setpoint arrived (the vehicle advances it)


REF_LEN = 17
NOISE_LEN = 6  # position (3) and velocity (3) measurement noise, NED


@dataclass(frozen=True)
class RptTuning:
    """RPT outer-loop tuning. Frequencies in rad/s (before division by epsilon)."""

    omega_n_rad_s: float = 1.0
    zeta: float = 1.0
    omega_i_rad_s: float = 0.35
    epsilon: float = 0.5  # 0.4 tracks tighter but rings after a saturating step (bench)
    integral_limit_m_s: float = 0.5        # clamp of each integrator, m*s
    accel_limit_horizontal_m_s2: float = 6.0
    accel_limit_vertical_m_s2: float = 4.0
    # Position-only setpoints (no velocity given): the position error is clamped so that
    # the loop's own velocity stays below these, as PX4 limits a plain goto.
    position_only_speed_h_m_s: float = 5.0
    position_only_speed_v_m_s: float = 2.0

    @property
    def gains(self) -> tuple[float, float, float]:
        """(k_p 1/s^2, k_d 1/s, k_i 1/s^3) from the RPT error polynomial."""
        wn, z, wi, eps = self.omega_n_rad_s, self.zeta, self.omega_i_rad_s, self.epsilon
        k_d = wi / eps + 2.0 * z * wn / eps
        k_p = wn**2 / eps**2 + 2.0 * z * wn * wi / eps**2
        k_i = wi * wn**2 / eps**3
        return k_p, k_d, k_i


def wrap_pi(angle: Any) -> Any:
    return ca.atan2(ca.sin(angle), ca.cos(angle))


def extrapolated_reference(ref: Any) -> tuple[Any, Any, Any]:
    """(position, velocity, acceleration) of the reference at its age ``tau``."""
    tau = ref[Ref.TAU]
    p_r = ref[Ref.POSITION]
    v_r = ref[Ref.VELOCITY] * ref[Ref.VELOCITY_VALID]
    a_r = ref[Ref.ACCELERATION] * ref[Ref.ACCELERATION_VALID]
    return (p_r + (v_r * tau + 0.5 * a_r * tau**2) * ref[Ref.POSITION_VALID], v_r + a_r * tau,
            a_r)


def _clamp_accel(a: Any, tuning: RptTuning) -> Any:
    """Clamp the horizontal part by its norm (keeps its direction), the vertical alone."""
    a_h = ca.sqrt(a[0] ** 2 + a[1] ** 2 + 1e-12)
    scale = ca.fmin(1.0, tuning.accel_limit_horizontal_m_s2 / a_h)
    lim_v = tuning.accel_limit_vertical_m_s2
    return ca.vertcat(a[0] * scale, a[1] * scale, ca.fmin(ca.fmax(a[2], -lim_v), lim_v))


def rpt_outer_loop(position: Any, velocity: Any, integral: Any, ref: Any, dt: Any,
                   tuning: RptTuning) -> tuple[Any, Any, Any]:
    """Acceleration command (NED, m/s^2, clamped), the next integrator state (3,), and
    the feedback part alone (command minus reference acceleration, clamped itself)."""
    k_p, k_d, k_i = tuning.gains
    p_r, v_r, a_r = extrapolated_reference(ref)
    pos_on = ref[Ref.POSITION_VALID]
    e_p = (position - p_r) * pos_on
    # Without a velocity setpoint, clamp the error: k_p |e| <= k_d v_max (see RptTuning).
    e_h = ca.sqrt(e_p[0] ** 2 + e_p[1] ** 2 + 1e-12)
    lim_h = k_d * tuning.position_only_speed_h_m_s / k_p
    lim_z = k_d * tuning.position_only_speed_v_m_s / k_p
    free = 1.0 - ref[Ref.VELOCITY_VALID]
    shrink = 1.0 - free * (1.0 - ca.fmin(1.0, lim_h / e_h))
    e_p = ca.vertcat(e_p[0] * shrink, e_p[1] * shrink,
                     e_p[2] + free * (ca.fmin(ca.fmax(e_p[2], -lim_z), lim_z) - e_p[2]))
    # no velocity given: ask for rest (PX4 does the same)
    e_v = velocity - v_r * ref[Ref.VELOCITY_VALID]
    lim = tuning.integral_limit_m_s
    # Integrate the error clamped to +-1 m: a far-away setpoint (a goto, a teleport) must
    # not wind the integrators up; the integrators are for small steady offsets.
    e_int = ca.fmin(ca.fmax(e_p, -1.0), 1.0)
    integral_next = ca.fmin(ca.fmax(integral + e_int * dt, -lim), lim)
    feedback = -k_p * e_p - k_d * e_v - k_i * integral_next * pos_on
    return (_clamp_accel(a_r + feedback, tuning), integral_next,
            _clamp_accel(feedback, tuning))


def yaw_rate_command(yaw: Any, ref: Any, gain_1_s: float) -> Any:
    """Yaw rate (rad/s): toward the yaw setpoint if valid, plus the yaw-rate setpoint."""
    to_go = wrap_pi(ref[Ref.YAW] - yaw) * ref[Ref.YAW_VALID]
    return gain_1_s * to_go + ref[Ref.YAW_RATE] * ref[Ref.YAW_RATE_VALID]


def attitude_from_acceleration(a_cmd: Any, yaw: Any, g: float,
                               tilt_max_rad: float) -> tuple[Any, Any, Any]:
    """(roll, pitch, specific-force magnitude) that produce ``a_cmd`` at heading ``yaw``.

    Specific force f = a - g e_z (NED); the thrust axis -z_body points along f. In the
    heading frame z_body = (cos(phi) sin(theta), -sin(phi), cos(phi) cos(theta)).
    """
    fx, fy, fz = a_cmd[0], a_cmd[1], a_cmd[2] - g
    fz = ca.fmin(fz, -0.2 * g)  # never ask for less than 20 % of hover thrust upward
    c, s = ca.cos(yaw), ca.sin(yaw)
    hx = c * fx + s * fy
    hy = -s * fx + c * fy
    norm = ca.sqrt(hx**2 + hy**2 + fz**2)
    roll = ca.asin(ca.fmin(ca.fmax(hy / norm, -0.99), 0.99))
    pitch = ca.atan2(-hx, -fz)
    roll = ca.fmin(ca.fmax(roll, -tilt_max_rad), tilt_max_rad)
    pitch = ca.fmin(ca.fmax(pitch, -tilt_max_rad), tilt_max_rad)
    return roll, pitch, norm
