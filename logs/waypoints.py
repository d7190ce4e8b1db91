"""A plan's waypoints and gates as typed values, and how close a flown path came to each.

Read from the plan file: ``"waypoints"`` (index, kind, time_s, position_ned_m, dwell_s:
planner.plan.WaypointPassage) and, for a gate's radius and normal, the problem's own
entry ``problem.waypoints[index]`` (planner/problem.py writes both).

Flown miss: the least distance from the flown path (plan frame) to the waypoint's
position (a gate's centre) within a window of plan time. For a flight that streamed the
plan (its clock is the plan's), the window is the planned time -2 s to the planned
departure (arrival + dwell) +2 s, cut at the neighbouring waypoints' planned times, so
that the approach to one waypoint never counts for the next. A mission keeps the path but
not the plan's timing (the autopilot's own speeds and corners), so there the window runs
in order: from the time the previous waypoint was passed closest to the end of the flight.
A gate is passed when the miss is within its radius; a gate with a normal also needs a
crossing of its plane, along the normal, within the radius of the centre.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from planner.plan import Plan

FloatArray = NDArray[np.float64]

WINDOW_S = 2.0  # either side of a waypoint's planned time (stream flights)
GATE = "gate"
STOP = "stop"


@dataclass(frozen=True)
class PlannedWaypoint:
    """One waypoint of a plan, plan frame (NED m), plan time (s)."""

    index: int
    kind: str  # "pass", "stop" or "gate"
    time_s: float  # reached (a stop: arrival)
    position_ned_m: tuple[float, float, float]  # the waypoint's (a gate's centre)
    dwell_s: float = 0.0  # a stop's hover after arrival
    radius_m: float | None = None  # a gate's
    normal_ned: tuple[float, float, float] | None = None  # a gate's, unit length

    @property
    def leave_s(self) -> float:
        return self.time_s + self.dwell_s

    def describe(self) -> str:
        p = ", ".join(f"{v:g}" for v in self.position_ned_m)
        if self.kind == GATE:
            return (f"gate r {self.radius_m:g} m at ({p})"
                    + ("" if self.normal_ned is None else " with a normal"))
        if self.kind == STOP:
            return f"stop at ({p})" + (f", {self.dwell_s:g} s dwell" if self.dwell_s else "")
        return f"pass-through at ({p})"


def _triple(value: Any) -> tuple[float, float, float] | None:
    if not isinstance(value, Sequence) or isinstance(value, str) or len(value) != 3:
        return None
    return (float(value[0]), float(value[1]), float(value[2]))


def planned_waypoints(plan: Plan) -> tuple[PlannedWaypoint, ...]:
    """The plan's waypoints in order, with each gate's radius and unit normal."""
    spec: Sequence[Mapping[str, Any]] = list(plan.problem.get("waypoints") or [])
    out = []
    for w in plan.waypoints:
        entry = spec[w.index] if 0 <= w.index < len(spec) else {}
        radius = entry.get("radius_m")
        normal = _triple(entry.get("normal_ned"))
        if normal is not None:
            length = math.sqrt(sum(v * v for v in normal))
            normal = (normal[0] / length, normal[1] / length, normal[2] / length)
        position = _triple(w.position_ned_m)
        assert position is not None, f"waypoint {w.index}: position_ned_m is not N, E, D"
        out.append(PlannedWaypoint(w.index, w.kind, w.time_s, position, w.dwell_s,
                                   None if radius is None else float(radius), normal))
    return tuple(out)


@dataclass(frozen=True)
class FlownMiss:
    """How close the flown path came to one waypoint (m, plan frame; times plan time s).

    ``miss_m`` None: no flown sample in the window. ``plane_miss_m``: for a gate with a
    normal, the distance from the centre where the path crossed the gate's plane along the
    normal (None: it did not cross in the window). ``passed``: gates only (None otherwise).
    """

    waypoint: PlannedWaypoint
    window_s: tuple[float, float]
    miss_m: float | None
    at_t_s: float | None
    plane_miss_m: float | None = None
    passed: bool | None = None

    def to_dict(self) -> dict[str, Any]:
        w = self.waypoint
        return {"index": w.index, "kind": w.kind, "planned_time_s": w.time_s,
                "position_ned_m": list(w.position_ned_m), "dwell_s": w.dwell_s,
                "radius_m": w.radius_m,
                "normal_ned": None if w.normal_ned is None else list(w.normal_ned),
                "window_s": list(self.window_s), "flown_miss_m": self.miss_m,
                "flown_at_t_s": self.at_t_s, "plane_miss_m": self.plane_miss_m,
                "passed": self.passed}


def _plane_miss_m(w: PlannedWaypoint, p: FloatArray) -> float | None:
    """The least distance from the centre at which ``p`` (n, 3) crosses the gate's plane
    going along its normal (linear between samples); None without such a crossing."""
    assert w.normal_ned is not None
    centre, n = np.asarray(w.position_ned_m), np.asarray(w.normal_ned)
    s = (p - centre) @ n
    k = np.nonzero((s[:-1] < 0.0) & (s[1:] >= 0.0))[0]
    if len(k) == 0:
        return None
    f = (-s[k] / (s[k + 1] - s[k]))[:, None]
    at = p[k] + f * (p[k + 1] - p[k])
    return float(np.min(np.linalg.norm(at - centre, axis=1)))


def _judge(w: PlannedWaypoint, window: tuple[float, float], t: FloatArray, p: FloatArray
           ) -> FlownMiss:
    inside = (t >= window[0]) & (t <= window[1])
    if not np.any(inside):
        return FlownMiss(w, window, None, None, None, False if w.kind == GATE else None)
    tw, pw = t[inside], p[inside]
    d = np.linalg.norm(pw - np.asarray(w.position_ned_m), axis=1)
    k = int(np.argmin(d))
    miss, plane, passed = float(d[k]), None, None
    if w.kind == GATE:
        radius = w.radius_m if w.radius_m is not None else 0.0
        passed = miss <= radius
        if w.normal_ned is not None:
            plane = _plane_miss_m(w, pw)
            passed = plane is not None and plane <= radius
    return FlownMiss(w, window, miss, float(tw[k]), plane, passed)


def flown_misses(waypoints: Sequence[PlannedWaypoint], t_plan_s: FloatArray,
                 flown_ned_m: FloatArray, in_order: bool = False) -> tuple[FlownMiss, ...]:
    """Each waypoint's flown miss. ``t_plan_s`` (n,) plan time of each flown sample,
    ``flown_ned_m`` (n, 3) in the plan frame; ``in_order``: the mission window (module
    docstring), else the planned-time window."""
    t = np.asarray(t_plan_s, dtype=float)
    p = np.asarray(flown_ned_m, dtype=float).reshape(-1, 3)
    out: list[FlownMiss] = []
    for i, w in enumerate(waypoints):
        if in_order:
            start = out[-1].at_t_s if out and out[-1].at_t_s is not None else -math.inf
            end = float(t[-1]) if len(t) else math.inf
            window = (start if math.isfinite(start) else (float(t[0]) if len(t) else 0.0), end)
        else:
            lo, hi = w.time_s - WINDOW_S, w.leave_s + WINDOW_S
            if i > 0:
                lo = max(lo, waypoints[i - 1].leave_s)
            if i + 1 < len(waypoints):
                hi = min(hi, waypoints[i + 1].time_s)
            window = (lo, hi)
        out.append(_judge(w, window, t, p))
    return tuple(out)


def missed_gates(misses: Sequence[FlownMiss]) -> list[str]:
    """One line per gate not passed in flight; empty when every gate was."""
    lines = []
    for m in misses:
        if m.waypoint.kind != GATE or m.passed:
            continue
        w = m.waypoint
        if m.miss_m is None:
            why = "no flown position in its window"
        elif w.normal_ned is not None and m.plane_miss_m is None:
            why = f"the path never crossed its plane along the normal (closest {m.miss_m:.3f} m)"
        else:
            at = m.plane_miss_m if w.normal_ned is not None else m.miss_m
            why = f"passed {at:.3f} m from its centre"
        lines.append(f"gate {w.index} (radius {w.radius_m:g} m at "
                     f"{', '.join(f'{v:g}' for v in w.position_ned_m)}) missed in flight: {why}")
    return lines
