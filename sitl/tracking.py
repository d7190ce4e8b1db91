"""Fly a plan in-process, without a link: the setpoints a ground station would send,
fed straight into the tracker at full speed (lockstep: vehicle time only).

This is what the tracking tests and the lockstep benchmark measure. The same vehicle,
controller and physics fly behind the MAVLink face; only the transport is left out.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from planner.plan import Plan
from planner.reference import plan_reference as kinematic_reference
from sitl.environment import Environment, EnvironmentConfig
from sitl.vehicles import SimVehicle


@dataclass(frozen=True)
class TrackingResult:
    """Position error along the plan (NED, m): RMS and max over [0, tf + tail]."""

    rms_m: float
    max_m: float
    final_m: float
    simulated_s: float
    wall_s: float
    steps: int
    times_s: np.ndarray   # (n,) vehicle time since the first setpoint
    errors_m: np.ndarray  # (n,) |position - plan position|

    @property
    def realtime_factor(self) -> float:
        return self.simulated_s / self.wall_s if self.wall_s > 0 else math.inf


def start_in_hover(vehicle: SimVehicle, position_ned_m: np.ndarray, yaw_rad: float) -> None:
    """Put the vehicle in trimmed hover at the plan's start, armed, holding there."""
    trim = vehicle.model.hover_trim(tuple(float(x) for x in position_ned_m), yaw_rad)
    vehicle.state[:] = trim.state
    vehicle.uff[:] = trim.control
    vehicle.armed[0] = 1.0
    vehicle.reset_integrators()
    vehicle.hold_position(position_ned_m, yaw_rad)


def plan_reference(plan: Plan, model: Any, t_s: np.ndarray) -> tuple[np.ndarray, ...]:
    """(position, velocity, acceleration (m, 3) NED, yaw, yaw rate (m,)) at ``t_s``: the
    plan's kinematic reference (planner.reference), from ``model``'s dynamics when the
    plan is this model's."""
    ref = kinematic_reference(plan, t_s, model)
    return (ref.position_ned_m, ref.velocity_ned_m_s, ref.acceleration_ned_m_s2,
            ref.yaw_rad, ref.yaw_rate_rad_s)


def track_plan(vehicle: SimVehicle, plan: Plan,
               environment: EnvironmentConfig | None = None, setpoint_rate_hz: float = 50.0,
               settle_s: float = 2.0, tail_s: float = 2.0,
               feed_forward: bool = True) -> TrackingResult:
    """Hover at the plan's start for ``settle_s``, then fly it from setpoints sent at
    ``setpoint_rate_hz`` (position, velocity, acceleration, yaw and yaw rate, as
    gcs/ sends them), feeding the plan's controls forward when they are this vehicle's."""
    dt = vehicle.spec.dt_s
    env = Environment(environment or EnvironmentConfig(), dt)
    p0 = plan.position_ned_m(0.0)[0]
    start_in_hover(vehicle, p0, float(plan.yaw_rad(0.0)[0]))
    for _ in range(round(settle_s / dt)):
        if env.active:
            env.fill(vehicle.wind, vehicle.noise)
        vehicle.step()
    n = round((plan.tf_s + tail_s) / dt)
    every = max(1, round(1.0 / setpoint_rate_hz / dt))
    t = np.arange(n + 1) * dt
    pos, vel, acc, yaw, yaw_rate = plan_reference(plan, vehicle.model, t)
    use_ff = feed_forward and plan.model == vehicle.model.name and \
        tuple(plan.control_names) == tuple(vehicle.model.control_names)
    controls = plan.controls_at(np.minimum(t, plan.tf_s)) if use_ff else None
    states = plan.states_at(np.minimum(t, plan.tf_s)) if use_ff else None
    errors = np.empty(n)
    wall0 = time.perf_counter()
    for i in range(n):
        if i % every == 0:
            vehicle.set_reference(pos[i], vel[i], acc[i], float(yaw[i]), float(yaw_rate[i]))
        if controls is not None and states is not None:
            vehicle.set_feed_forward(controls[i] if t[i] <= plan.tf_s else None, states[i])
        if env.active:
            env.fill(vehicle.wind, vehicle.noise)
        vehicle.step()
        errors[i] = float(np.linalg.norm(vehicle.state[0:3] - pos[i + 1]))
    wall = time.perf_counter() - wall0
    return TrackingResult(rms_m=float(np.sqrt(np.mean(errors**2))), max_m=float(errors.max()),
                          final_m=float(errors[-1]), simulated_s=n * dt, wall_s=wall, steps=n,
                          times_s=t[1:], errors_m=errors)
