"""The plan's controls (and states) as feed-forward, aligned with the setpoint stream.

A ground station streams hold setpoints at the plan's start first (PX4 needs a stream
before OFFBOARD), then the plan. The plan's clock starts where the stream starts to move:
at the first setpoint with a velocity or acceleration, whose speed is matched on the
plan's own speed profile (rising from rest) to find the plan time it was sampled at. The
feed-forward then runs on the vehicle clock from there and ends at the plan's end.
"""

from __future__ import annotations

import numpy as np

from planner.plan import Plan
from sitl.tracking import plan_reference

MOVING_M_S = 1e-3
MOVING_M_S2 = 1e-3


class PlanFeedForward:
    def __init__(self, plan: Plan, model: object) -> None:
        self.plan = plan
        self._t_grid = np.linspace(0.0, min(3.0, plan.tf_s), 601)
        _, vel, acc, _, _ = plan_reference(plan, model, self._t_grid)
        self._speed = np.linalg.norm(vel, axis=1)
        self._accel = np.linalg.norm(acc, axis=1)
        self.started_s: float | None = None

    def reset(self) -> None:
        self.started_s = None

    def observe(self, now_s: float, velocity: np.ndarray | None,
                accel: np.ndarray | None) -> None:
        """Called with every accepted setpoint until the plan's clock has started."""
        if self.started_s is not None:
            return
        v = float(np.linalg.norm(velocity)) if velocity is not None else 0.0
        a = float(np.linalg.norm(accel)) if accel is not None else 0.0
        if v < MOVING_M_S and a < MOVING_M_S2:
            return
        # The first moment on the plan's rising edge with this speed (or acceleration).
        if v >= MOVING_M_S:
            k = int(np.argmax(self._speed >= v)) if np.any(self._speed >= v) else 0
        else:
            k = int(np.argmax(self._accel >= a)) if np.any(self._accel >= a) else 0
        self.started_s = now_s - float(self._t_grid[k])

    def at(self, now_s: float) -> tuple[np.ndarray, np.ndarray] | None:
        """(control, state) of the plan now, or None before its start and after its end."""
        if self.started_s is None:
            return None
        t = now_s - self.started_s
        if not 0.0 <= t <= self.plan.tf_s:
            return None
        return self.plan.controls_at(t)[0], self.plan.states_at(t)[0]
