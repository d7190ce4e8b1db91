"""A triple-integrator point mass (NED): the kinematic skeleton of every minimum-time problem.

It has no physics of its own, which makes it the planner's control experiment: with
|V|, |a|, |J| bounds its minimum time is exactly the jerk-limited rest-to-rest bound
(planner.kinematics), so any gap between a plan and that bound is the transcription's.
Names match :func:`planner.kinematics.straight_line_plan`.
"""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np

from planner.kinematics import POINT_MASS_CONTROLS, POINT_MASS_STATES
from planner.models.base import PLAN_DEGREE, PLAN_SECONDS_PER_ELEMENT, Bounds, Trim


class PointMassModel:
    """States ``px py pz vx vy vz ax ay az psi`` (NED, SI); controls jerk ``jx jy jz``."""

    name = "point-mass"
    state_names: tuple[str, ...] = POINT_MASS_STATES
    control_names: tuple[str, ...] = POINT_MASS_CONTROLS
    velocity_names: tuple[str, str, str] = ("vx", "vy", "vz")
    pin_trim_controls = False  # the jerk is free at the ends of a rest-to-rest motion
    steers_heading = False     # psi is carried along, constant (planner.pointing)
    plan_degree = PLAN_DEGREE
    plan_seconds_per_element = PLAN_SECONDS_PER_ELEMENT

    def f(self, x: Any, u: Any, wind_ned_m_s: Any = None, smoothing: float = 0.0) -> Any:
        """dx/dt; wind does not act on a kinematic point."""
        if not isinstance(x, ca.SX | ca.MX | ca.DM):
            x = ca.DM(np.asarray(x, dtype=float).reshape(-1))
        if not isinstance(u, ca.SX | ca.MX | ca.DM):
            u = ca.DM(np.asarray(u, dtype=float).reshape(-1))
        return ca.vertcat(x[3:6], x[6:9], u[0:3], 0.0 * x[9])

    def hover_trim(self, position_ned_m: tuple[float, float, float] = (0.0, 0.0, 0.0),
                   yaw_rad: float = 0.0) -> Trim:
        state = np.zeros(10)
        state[0:3] = position_ned_m
        state[9] = yaw_rad
        return Trim(state=state, control=np.zeros(3), residual=0.0)

    def default_bounds(self) -> Bounds:
        return Bounds(state={}, control={})
