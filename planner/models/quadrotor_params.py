"""The flight-test quadrotor's numbers: one place, each with its unit and its source.

Source of the few hard facts: the seed paper, section "Flight test" (NUS quadrotor,
2.7 kg with sensors, 86 cm tip to tip, 740 kV T-Motors on 4S, DJI Naza attitude loop,
RPT outer loop, gusts up to 2 m/s). No airframe data are public; every other number is an
ESTIMATE (shared/reference/helion-model.md, "The flight-test quadrotor and its tracker"),
marked so below. Change them here and nowhere else.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class QuadrotorParams:
    # --- from the seed paper ---------------------------------------------------------
    mass_kg: float = 2.7                 # seed: "2.7 kg with sensors"
    tip_to_tip_m: float = 0.86           # seed: "86 cm from tip-to-tip"
    # --- estimates ---------------------------------------------------------------------
    arm_m: float = 0.277                 # ESTIMATE: hub to motor, if the 86 cm include 12" props
    thrust_coeff_n_s2: float = 2.9e-5    # ESTIMATE: k_f of a 12" prop, N per (rad/s)^2
    rotor_speed_max_rad_s: float = 750.0  # ESTIMATE: 740 kV on 4S loaded, ~7200 rpm
    torque_per_thrust_m: float = 0.016   # ESTIMATE: yaw torque / thrust of a 12" prop
    inertia_kg_m2: tuple[float, float, float] = (0.035, 0.035, 0.060)  # ESTIMATE (Ixx, Iyy, Izz)
    motor_time_constant_s: float = 0.04  # ESTIMATE: 0.03-0.06 s for this motor class
    drag_n_s_m: tuple[float, float, float] = (0.40, 0.40, 0.60)  # ESTIMATE: linear body drag
    gravity_m_s2: float = 9.781          # same local g as the HeLion model (Singapore)
    # --- the Naza-like attitude loop (estimates: 2nd order, wn 5-8 rad/s, zeta 0.7-0.9) --
    attitude_wn_rad_s: float = 8.0       # ESTIMATE
    attitude_zeta: float = 0.8           # ESTIMATE
    yaw_rate_gain_1_s: float = 6.0       # ESTIMATE: yaw-rate loop bandwidth
    tilt_max_rad: float = math.radians(35.0)  # ESTIMATE: Naza-like tilt limit
    # --- what a plan may ask of it (the tracker keeps the rest for gusts and errors) ----
    # Inside the tracker's own limits (sitl/control.py RptTuning: 6 m/s^2 horizontal,
    # 4 m/s^2 vertical; tilt_max_rad above), so that a position loop without the plan's
    # feed-forward can follow it too: 20 deg on roll and pitch each (28 deg together, 5.2
    # m/s^2 level), rotor commands 0.25-0.57 (hover 0.41: 0.62-1.41 g of thrust, so
    # vertical accelerations within 4 m/s^2). ESTIMATES; gates-4 with 25 deg and 0.05-0.85
    # rode the 35 deg tilt limit and flew 0.08-0.14 m RMS in 2 m/s gusts, with these
    # 0.06-0.08 m (2026-12-25, docs/planner-experiments.md).
    plan_tilt_max_rad: float = math.radians(20.0)
    plan_command_range: tuple[float, float] = (0.25, 0.57)
    # ESTIMATE: body-rate limits (roll, pitch, yaw); PX4's MC_ROLLRATE_MAX default is
    # 220 deg/s (3.8 rad/s), a 2.7 kg camera platform flies well inside it
    plan_body_rate_max_rad_s: tuple[float, float, float] = (2.5, 2.5, 1.5)
    # A rotor command changes by at most 2 per second (its range above in 0.16 s): the
    # motors lag it by motor_time_constant_s, and a plan whose commands step leaves the
    # thrusts' transients between the nodes, where the exact model then flies off the
    # path (gates-4 on 10 x 5, the older 25 deg limits: RK 4.6 m without a rate limit, 1.1
    # m with 2 /s; today's limits on 10 x 8: 1 /s 2.5 cm, 1.5 /s 4.8 cm, 2 /s 5.3 cm; on
    # 12 x 8 at 2 /s 4.3 cm; 2026-12-25)
    plan_command_rate_max_1_s: float = 2.0

    @property
    def rotor_thrust_max_n(self) -> float:
        return self.thrust_coeff_n_s2 * self.rotor_speed_max_rad_s ** 2

    @property
    def hover_thrust_per_rotor_n(self) -> float:
        return self.mass_kg * self.gravity_m_s2 / 4.0


QUADROTOR = QuadrotorParams()
