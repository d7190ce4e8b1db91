"""The initial guess's timing through waypoints, and the mesh's legs between them.

With waypoints the guess follows the route through them (planner.roadmap: each leg
routed round the obstacles, pass-through and gate corners rounded through the point,
stops kept as corners) with one jerk-limited rest-to-rest profile per section between
rests (start, each stop, goal), one after the other; a pass-through or gate is reached
when the section's profile reaches its arc length. The mesh puts each waypoint at an
element joint: the elements are shared out among the legs between waypoints by the
guess's time in each (every leg at least one), and inside a leg at the guess's jerk
switches, as without waypoints (planner.transcription.phase_fractions). Refining splits
elements inside legs only, so the joints at the waypoints stay (planner.solve).
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from planner import kinematics
from planner.models.base import FloatArray
from planner.plan import Segment, WaypointPassage
from planner.problem import PlanningInputError, Problem


@dataclass(frozen=True)
class WaypointProfile:
    """Rest-to-rest profiles one after the other along the route, one per section
    between rests; the same face as :class:`planner.kinematics.JerkLimitedProfile`
    (``duration_s``, ``phase_boundaries_s``, ``sample``), ``s`` the arc length along the
    whole route."""

    sections: tuple[kinematics.JerkLimitedProfile, ...]
    waypoint_times_s: tuple[float, ...]

    @property
    def duration_s(self) -> float:
        return float(sum(p.duration_s for p in self.sections))

    @property
    def _starts(self) -> tuple[FloatArray, FloatArray]:
        t0 = np.concatenate([[0.0], np.cumsum([p.duration_s for p in self.sections])])
        s0 = np.concatenate([[0.0], np.cumsum([p.distance_m for p in self.sections])])
        return t0, s0

    def phase_boundaries_s(self) -> FloatArray:
        t0, _ = self._starts
        edges = np.concatenate([p.phase_boundaries_s() + t0[k]
                                for k, p in enumerate(self.sections)])
        return np.asarray(np.unique(np.round(edges, 12)))

    def sample(self, t_s: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        t = np.clip(np.atleast_1d(np.asarray(t_s, dtype=float)), 0.0, self.duration_s)
        t0, s0 = self._starts
        k = np.clip(np.searchsorted(t0, t, side="right") - 1, 0, len(self.sections) - 1)
        out = [np.zeros_like(t) for _ in range(4)]
        for i, p in enumerate(self.sections):
            mask = k == i
            if np.any(mask):
                parts = p.sample(t[mask] - t0[i])
                for o, v in zip(out, parts, strict=True):
                    o[mask] = v
                out[0][mask] += s0[i]
        return out[0], out[1], out[2], out[3]


def waypoint_profile(problem: Problem, waypoint_s_m: Sequence[float], length_m: float,
                     v_m_s: float, a_m_s2: float, j_m_s3: float) -> WaypointProfile:
    """The guess's profile along a route of ``length_m`` whose waypoints sit at arc
    lengths ``waypoint_s_m`` (planner.roadmap.Route), under the limits given."""
    rests = [0.0] + [s for s, wp in zip(waypoint_s_m, problem.waypoints, strict=True)
                     if wp.kind == "stop"] + [length_m]
    sections = tuple(kinematics.jerk_limited_profile(max(b - a, 1e-6), v_m_s, a_m_s2, j_m_s3)
                     for a, b in itertools.pairwise(rests))
    prof = WaypointProfile(sections, ())
    grid = np.linspace(0.0, prof.duration_s, 20001)
    s_of_t = prof.sample(grid)[0]
    times = []
    for s in waypoint_s_m:
        # s(t) is monotone: the first time it reaches the waypoint's arc length, refined
        # by bisection between grid points
        i = int(np.clip(np.searchsorted(s_of_t, s - 1e-12), 1, grid.size - 1))
        lo, hi = float(grid[i - 1]), float(grid[i])
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            if float(prof.sample(mid)[0][0]) < s:
                lo = mid
            else:
                hi = mid
        times.append(0.5 * (lo + hi))
    return WaypointProfile(sections, tuple(times))


def leg_counts(profile: WaypointProfile, segments: int) -> tuple[int, ...]:
    """Elements per leg between waypoints: one each, the rest one by one to the leg whose
    elements are longest in the guess's time."""
    legs = len(profile.waypoint_times_s) + 1
    if segments < legs:
        raise PlanningInputError(
            f"a mesh of {segments} elements cannot put {legs - 1} waypoints at element "
            f"joints; give at least {legs} segments (one per leg)")
    edges = np.concatenate([[0.0], profile.waypoint_times_s, [profile.duration_s]])
    lengths = np.diff(edges)
    count = np.ones(legs, dtype=int)
    for _ in range(segments - legs):
        count[int(np.argmax(lengths / count))] += 1
    return tuple(int(c) for c in count)


def leg_fractions(profile: WaypointProfile, legs: Sequence[int], align: bool = True
                  ) -> FloatArray:
    """Element shares of t_f with a joint at each waypoint's guess time: inside each leg
    at the guess's jerk switches (``align``; with fewer elements than phases, or
    without ``align``, equal elements within the leg)."""
    edges = np.concatenate([[0.0], profile.waypoint_times_s, [profile.duration_s]])
    if len(legs) != edges.size - 1:
        raise PlanningInputError(f"mesh legs {list(legs)}: expected {edges.size - 1} legs "
                                 f"for {edges.size - 2} waypoints")
    switches = profile.phase_boundaries_s()
    out: list[float] = []
    for k, n in enumerate(legs):
        t0, t1 = float(edges[k]), float(edges[k + 1])
        inner = switches[(switches > t0 + 1e-9) & (switches < t1 - 1e-9)]
        cuts = np.diff(np.concatenate([[t0], inner, [t1]]))
        if not align or n < cuts.size:
            out += [(t1 - t0) / n] * n
            continue
        count = np.ones(cuts.size, dtype=int)
        for _ in range(n - cuts.size):
            count[int(np.argmax(cuts / count))] += 1
        for c, d in zip(count, cuts, strict=True):
            out += [float(d) / int(c)] * int(c)
    frac = np.asarray(out)
    return np.asarray(frac / frac.sum())


def waypoint_joints(legs: Sequence[int]) -> tuple[int, ...]:
    """The joint of each waypoint: the number of elements before it."""
    return tuple(int(x) for x in np.cumsum(legs)[:-1])


def passages(problem: Problem, joints: Sequence[int], segments: Sequence[Segment]
             ) -> tuple[WaypointPassage, ...]:
    """Each waypoint's passage in a solved plan: the time of its joint and where the
    plan is then."""
    names = problem.model.state_names
    pos = [names.index(n) for n in ("px", "py", "pz")]
    out = []
    for i, (wp, joint) in enumerate(zip(problem.waypoints, joints, strict=True)):
        seg = segments[joint - 1]
        out.append(WaypointPassage(
            index=i, kind=wp.kind, time_s=seg.t1_s,
            position_ned_m=tuple(float(x) for x in wp.position_ned_m),
            planned_ned_m=tuple(float(x) for x in seg.states[-1, pos]),
            joint=int(joint), dwell_s=float(wp.dwell_s)))
    return tuple(out)
