"""A plan's kinematic reference: what a setpoint stream and a tracker follow.

Position, velocity and acceleration (local NED; m, m/s, m/s^2), yaw (rad) and yaw rate
(rad/s) at given times. For a plan of a rigid-body model (body velocities u, v, w, Euler
angles, body rates: HeLion, the quadrotor) the velocity and acceleration come from the
plan's own states and controls: v = R_nb [u v w], a = R_nb (d[u v w]/dt + omega x
[u v w]) with the derivative from the model's f. A Galerkin plan meets its dynamics in
the weak sense only: the derivatives of its position polynomials wiggle between nodes
and jump at joints (an early paper-2 plan: +-0.45 m/s east and 5 m/s^2 at a segment
boundary; gates-4 on 10 x 5: 2200 m/s^2 at a joint, against 6 m/s^2 flown). For other
plans (the point mass, whose states are the position and its derivatives) the
polynomial derivatives are the plan.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from planner.models import MODEL_NAMES, model_named
from planner.models.base import VehicleModel
from planner.plan import Plan

FloatArray = NDArray[np.float64]
RIGID_BODY_STATES = ("px", "py", "pz", "u", "v", "w", "phi", "theta", "psi", "p", "q", "r")


@dataclass(frozen=True)
class Reference:
    """The plan's kinematics at m given times: rows of NED vectors (m, 3), yaw (m,)."""

    position_ned_m: FloatArray
    velocity_ned_m_s: FloatArray
    acceleration_ned_m_s2: FloatArray
    yaw_rad: FloatArray
    yaw_rate_rad_s: FloatArray


def rigid_body(plan: Plan, model: VehicleModel | None = None) -> VehicleModel | None:
    """The plan's model when its states begin with a rigid body's, else None."""
    if model is None:
        if plan.model not in MODEL_NAMES:
            return None
        model = model_named(plan.model)
    if plan.model != model.name or \
            tuple(plan.state_names) != tuple(model.state_names) or \
            tuple(plan.state_names[:len(RIGID_BODY_STATES)]) != RIGID_BODY_STATES:
        return None
    return model


def plan_reference(plan: Plan, t_s: ArrayLike, model: VehicleModel | None = None
                   ) -> Reference:
    """The reference at ``t_s``; held at the ends (zero rates) outside [0, t_f]."""
    t = np.atleast_1d(np.asarray(t_s, dtype=float))
    body = rigid_body(plan, model)
    if body is None:
        return Reference(plan.position_ned_m(t), plan.position_ned_m(t, 1),
                         plan.position_ned_m(t, 2), plan.yaw_rad(t), plan.yaw_rad(t, 1))
    import casadi as ca

    from planner.models.quadrotor import rotation_body_to_ned

    x = ca.SX.sym("x", len(body.state_names))
    u = ca.SX.sym("u", len(body.control_names))
    r_nb = rotation_body_to_ned(x[6], x[7], x[8])
    dx = body.f(x, u)
    vel_b, rates = x[3:6], x[9:12]
    fun = ca.Function("plan_kinematics", [x, u], [
        ca.vertcat(r_nb @ vel_b, r_nb @ (dx[3:6] + ca.cross(rates, vel_b)), dx[8])])
    tc = np.clip(t, 0.0, plan.tf_s)
    xs, us = plan.states_at(tc), plan.controls_at(tc)
    out = np.asarray(fun.map(t.size)(xs.T, us.T)).T if t.size else np.zeros((0, 7))
    vel, acc, yaw_rate = out[:, 0:3].copy(), out[:, 3:6].copy(), out[:, 6].copy()
    hold = (t < 0.0) | (t > plan.tf_s)
    vel[hold], acc[hold], yaw_rate[hold] = 0.0, 0.0, 0.0
    return Reference(xs[:, 0:3], vel, acc, xs[:, 8], yaw_rate)
