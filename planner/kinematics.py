"""Jerk-limited rest-to-rest motion along a straight line, in closed form.

This is the analytic bound of the minimum-time problem (no vehicle that obeys
|V| <= v_max, |a| <= a_max, |J| <= j_max can cover the distance faster, starting and
ending at rest with zero acceleration), the planner's initial guess, and a plan that
tests downstream can fly without solving an NLP.

The profile has up to seven phases: jerk +j, accel const, jerk -j, cruise, jerk -j,
decel const, jerk +j. Position is a cubic in each phase, so an LGL segment of degree
>= 3 per phase reproduces it exactly.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class JerkLimitedProfile:
    """Rest-to-rest profile over ``distance_m`` (phase durations in s)."""

    distance_m: float
    v_max_m_s: float
    a_max_m_s2: float
    j_max_m_s3: float
    t_jerk_s: float
    t_accel_s: float
    t_cruise_s: float
    v_peak_m_s: float

    @property
    def duration_s(self) -> float:
        return 2.0 * (2.0 * self.t_jerk_s + self.t_accel_s) + self.t_cruise_s

    def phase_boundaries_s(self) -> FloatArray:
        """Start of each of the seven phases and the end, zero-length phases removed."""
        tj, ta, tc = self.t_jerk_s, self.t_accel_s, self.t_cruise_s
        edges = np.cumsum([0.0, tj, ta, tj, tc, tj, ta, tj])
        keep = np.concatenate([[True], np.diff(edges) > 1e-12])
        return np.asarray(edges[keep])

    def sample(self, t_s: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """(s, v, a, j) at ``t_s``: distance along the line, speed, accel, jerk."""
        t = np.clip(np.atleast_1d(np.asarray(t_s, dtype=float)), 0.0, self.duration_s)
        tj, ta, tc, j = self.t_jerk_s, self.t_accel_s, self.t_cruise_s, self.j_max_m_s3
        jerks = [j, 0.0, -j, 0.0, -j, 0.0, j]
        lengths = [tj, ta, tj, tc, tj, ta, tj]
        s = np.zeros_like(t)
        v = np.zeros_like(t)
        a = np.zeros_like(t)
        jj = np.zeros_like(t)
        s0 = v0 = a0 = 0.0
        start = 0.0
        for phase, (jp, dur) in enumerate(zip(jerks, lengths, strict=True)):
            end = start + dur
            last = phase == len(lengths) - 1
            mask = (t >= start) & ((t < end) | (last & (t <= end + 1e-12)))
            dt = t[mask] - start
            s[mask] = s0 + v0 * dt + a0 * dt**2 / 2 + jp * dt**3 / 6
            v[mask] = v0 + a0 * dt + jp * dt**2 / 2
            a[mask] = a0 + jp * dt
            jj[mask] = jp
            s0, v0, a0 = (s0 + v0 * dur + a0 * dur**2 / 2 + jp * dur**3 / 6,
                          v0 + a0 * dur + jp * dur**2 / 2, a0 + jp * dur)
            start = end
        return s, v, a, jj


def _accel_phase(v_peak: float, a_max: float, j_max: float) -> tuple[float, float]:
    """(t_jerk, t_accel) that reach ``v_peak`` from rest as fast as the limits allow."""
    if v_peak * j_max >= a_max * a_max:
        tj = a_max / j_max
        return tj, v_peak / a_max - tj
    return math.sqrt(v_peak / j_max), 0.0


def jerk_limited_profile(distance_m: float, v_max_m_s: float, a_max_m_s2: float,
                         j_max_m_s3: float) -> JerkLimitedProfile:
    """The time-optimal rest-to-rest profile over ``distance_m`` under the three limits."""
    for name, value in (("distance_m", distance_m), ("v_max_m_s", v_max_m_s),
                        ("a_max_m_s2", a_max_m_s2), ("j_max_m_s3", j_max_m_s3)):
        if not (math.isfinite(value) and value > 0):
            raise ValueError(f"{name} must be a positive finite number, got {value}")

    def accel_distance(v_peak: float) -> float:
        tj, ta = _accel_phase(v_peak, a_max_m_s2, j_max_m_s3)
        return v_peak * (2.0 * tj + ta) / 2.0  # the speed curve is point-symmetric

    if 2.0 * accel_distance(v_max_m_s) <= distance_m:
        v_peak = v_max_m_s
    else:  # v_max is not reached: bisection on the monotone distance of the ramp
        lo, hi = 0.0, v_max_m_s
        for _ in range(200):
            mid = 0.5 * (lo + hi)
            if 2.0 * accel_distance(mid) > distance_m:
                hi = mid
            else:
                lo = mid
        v_peak = 0.5 * (lo + hi)
    tj, ta = _accel_phase(v_peak, a_max_m_s2, j_max_m_s3)
    tc = max(0.0, (distance_m - 2.0 * accel_distance(v_peak)) / v_peak)
    return JerkLimitedProfile(distance_m, v_max_m_s, a_max_m_s2, j_max_m_s3, tj, ta, tc, v_peak)


def rest_to_rest_time_s(distance_m: float, v_max_m_s: float, a_max_m_s2: float,
                        j_max_m_s3: float) -> float:
    """Lower bound on t_f: for 50 m, 3.8 m/s, 0.8 m/s^2, 0.85 m/s^3 it is 18.8490712 s."""
    return jerk_limited_profile(distance_m, v_max_m_s, a_max_m_s2, j_max_m_s3).duration_s


POINT_MASS_STATES = ("px", "py", "pz", "vx", "vy", "vz", "ax", "ay", "az", "psi")
POINT_MASS_CONTROLS = ("jx", "jy", "jz")


def straight_line_plan(start_ned_m: ArrayLike, goal_ned_m: ArrayLike, v_max_m_s: float,
                       a_max_m_s2: float, j_max_m_s3: float, degree: int = 5,
                       yaw_rad: float = 0.0):  # -> planner.plan.Plan
    """The jerk-limited profile as a plan of a triple-integrator point mass (NED).

    One LGL segment of ``degree`` per phase, so the plan's polynomials are the profile
    exactly. Needs no solver: tests and demos of the downstream packages fly it.
    """
    from planner import lgl
    from planner.plan import Plan, Segment

    p0 = np.asarray(start_ned_m, dtype=float).reshape(3)
    p1 = np.asarray(goal_ned_m, dtype=float).reshape(3)
    length = float(np.linalg.norm(p1 - p0))
    if length <= 0.0:
        raise ValueError("start and goal must differ")
    direction = (p1 - p0) / length
    profile = jerk_limited_profile(length, v_max_m_s, a_max_m_s2, j_max_m_s3)
    edges = profile.phase_boundaries_s()
    tau = lgl.nodes(max(degree, 3))
    segments = []
    for t0, t1 in itertools.pairwise(edges):
        t = t0 + (tau + 1.0) * (t1 - t0) / 2.0
        # Sample just inside the phase, so the jerk at the shared end nodes is this phase's.
        s, v, a, _ = profile.sample(t)
        _, _, _, j = profile.sample(np.clip(t, t0 + 1e-9, t1 - 1e-9))
        states = np.column_stack([
            p0[None, :] + s[:, None] * direction, v[:, None] * direction,
            a[:, None] * direction, np.full(t.size, yaw_rad)])
        segments.append(Segment(tau=tau.copy(), t_s=t, states=states,
                                controls=j[:, None] * direction))
    return Plan(
        model="point-mass",
        state_names=POINT_MASS_STATES,
        control_names=POINT_MASS_CONTROLS,
        segments=tuple(segments),
        problem={"kind": "jerk-limited straight line", "start_ned_m": p0.tolist(),
                 "goal_ned_m": p1.tolist(), "v_max_m_s": v_max_m_s,
                 "a_max_m_s2": a_max_m_s2, "j_max_m_s3": j_max_m_s3},
        solver={"name": "closed-form", "status": "exact", "success": True,
                "iterations": 0, "wall_time_s": 0.0},
    )


def lag_behind_profile_s(plan: Any, profile: JerkLimitedProfile, distance_m: float,
                         samples: int = 20001) -> float:
    """How much later than ``profile`` a straight-north ``plan`` (planner.plan.Plan) first
    reaches ``distance_m`` north of its start, s (negative: earlier). Along-track time
    lost against the bound, phase by phase, as the planner benchmark splits it."""
    t = np.linspace(0.0, plan.tf_s, samples)
    north = plan.position_ned_m(t)[:, 0] - plan.position_ned_m(0.0)[0, 0]
    t_bound = np.linspace(0.0, profile.duration_s, samples)
    s_bound = profile.sample(t_bound)[0]
    return float(np.interp(distance_m, north, t) - np.interp(distance_m, s_bound, t_bound))
