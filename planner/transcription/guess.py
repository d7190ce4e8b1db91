"""The initial guess: a jerk-limited profile along the guess's path (planner.roadmap)
at the nodes, the element durations it suggests, the waypoints' legs, and the scales
and start point of the unknowns that follow from it."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from planner import kinematics, roadmap
from planner.kinematic_guess import (
    WaypointProfile,
    leg_counts,
    leg_fractions,
    waypoint_profile,
)
from planner.models.base import FloatArray, ImplicitModel
from planner.problem import Mesh, PlanningInputError, Problem
from planner.transcription.layout import Layout, Part, Scales
from planner.transcription.mesh import MeshMatrices, end_second_derivative

GRAVITY_M_S2 = 9.781


@dataclass(frozen=True)
class Guess:
    """Initial guess: X (nx, Nn) at the nodes, U (nu, R) at the element rows, tf, s/a
    (Nn,), J (R,)."""

    tf_s: float
    states: FloatArray
    controls: FloatArray
    speed: FloatArray
    accel: FloatArray
    jerk_rows: FloatArray


def guess_path(problem: Problem) -> tuple[FloatArray, list[str]]:
    """The polyline the guess follows (corners (m, 3), NED) and, per obstacle, the side it
    passes on: the straight line where it clears every obstacle, else the shortest path
    through a visibility roadmap round them, shortened and smoothed
    (:func:`planner.roadmap.route`). IPOPT starts on those sides: the homotopy is the
    guess's (recorded in the plan)."""
    from planner.roadmap import route

    found = route(problem)
    return found.path_ned_m, list(found.sides)


def guess_profile(problem: Problem) -> kinematics.JerkLimitedProfile | WaypointProfile:
    """The jerk-limited rest-to-rest profile the guess follows along its path
    (:func:`guess_path`).

    Limits slightly inside the problem's (98 %), so the guess itself is feasible for the
    kinematic bounds; where the problem sets none, ones the model's bounds allow.
    """
    path, _ = guess_path(problem)
    dist = float(np.sum(np.linalg.norm(np.diff(path, axis=0), axis=1)))
    v_lim = problem.speed_max_m_s
    if v_lim is None:
        his = [problem.state_bounds.get(n, (-math.inf, math.inf))[1]
               for n in problem.velocity_names]
        v_lim = min([h for h in his if math.isfinite(h)], default=5.0)
    tilt = min([problem.state_bounds[n][1] for n in ("phi", "theta")
                if n in problem.state_bounds], default=0.3)
    a_lim = problem.accel_max_m_s2 or 0.6 * GRAVITY_M_S2 * math.tan(tilt)
    j_lim = problem.jerk_max_m_s3 or a_lim
    if problem.waypoints:
        found = roadmap.route(problem)
        return waypoint_profile(problem, found.waypoint_s_m, found.length_m, 0.98 * v_lim,
                                0.98 * a_lim, 0.98 * j_lim)
    return kinematics.jerk_limited_profile(dist, 0.98 * v_lim, 0.98 * a_lim, 0.98 * j_lim)


def phase_fractions(profile: kinematics.JerkLimitedProfile | WaypointProfile, segments: int,
                    legs: Sequence[int] = ()) -> FloatArray:
    """Initial element durations (fractions of t_f) with joints at the guess's jerk switches.

    Each phase gets one element, the rest go one by one to the phase whose elements are
    longest; with fewer elements than phases, equal elements. With waypoints, a joint at
    each (``legs`` elements per leg, else shared out: planner.kinematic_guess).
    """
    if isinstance(profile, WaypointProfile):
        return leg_fractions(profile, legs or leg_counts(profile, segments))
    edges = profile.phase_boundaries_s()
    lengths = np.diff(edges)
    if segments < lengths.size:
        return np.full(segments, 1.0 / segments)
    count = np.ones(lengths.size, dtype=int)
    for _ in range(segments - lengths.size):
        count[int(np.argmax(lengths / count))] += 1
    frac = np.concatenate([np.full(c, d / c) for c, d in zip(count, lengths, strict=True)])
    return np.asarray(frac / frac.sum())


def kinematic_guess(problem: Problem, mm: MeshMatrices,
                    prof: kinematics.JerkLimitedProfile | WaypointProfile) -> Guess:
    """The profile at the nodes along the guess's path (its curvature included: the
    acceleration and jerk of a point moving along it), attitude from its acceleration
    (pitch -atan(a/g))."""
    m = problem.model
    names = m.state_names
    tf = prof.duration_s
    t = mm.node_fraction * tf
    s, v, a, _ = prof.sample(t)
    # jerk per element row, sampled just inside its element
    row_t = mm.node_fraction[mm.row_node] * tf
    lo = mm.starts[mm.row_elem] * tf
    hi = lo + 2.0 * mm.row_half_frac * tf
    _, _, _, j_rows = prof.sample(np.clip(row_t, lo + 1e-9, hi - 1e-9))
    _, _, _, j = prof.sample(np.clip(t, 1e-9, tf - 1e-9))

    nn = t.size
    w = (mm.node_fraction)[None, :]
    X = (1.0 - w) * problem.start_state[:, None] + w * problem.goal_state[:, None]
    route = roadmap.route(problem)
    pos, vel_ned, acc_ned, jerk_ned = roadmap.motion_along(route, s, v, a, j)
    X[0:3] = pos
    if "psi" in names and problem.point_at_ned_m is not None:
        # the heading of the guess: the bearing to the target from each node, unwrapped
        target = problem.point_at_ned_m
        bearings = np.unwrap(np.arctan2(target[1] - pos[1], target[0] - pos[0]))
        start_psi = float(problem.start_state[names.index("psi")])
        X[names.index("psi")] = bearings + 2 * np.pi * round((start_psi - bearings[0])
                                                              / (2 * np.pi))
    headed = [(t_w, w.yaw_rad) for t_w, w in
              zip(prof.waypoint_times_s if isinstance(prof, WaypointProfile) else (),
                  problem.waypoints, strict=False)
              if w.yaw_rad is not None]
    if "psi" in names and headed:
        # the heading of the guess: through each waypoint's, linear in time between
        k = names.index("psi")
        X[k] = np.interp(t, [0.0, *(h[0] for h in headed), tf],
                         [problem.start_state[k], *(h[1] for h in headed),
                          problem.goal_state[k]])
    psi = X[names.index("psi")] if "psi" in names else np.zeros(nn)

    def yaw_t(v: FloatArray) -> FloatArray:  # NED -> each node's heading frame
        c, sn = np.cos(psi), np.sin(psi)
        return np.vstack([c * v[0] + sn * v[1], -sn * v[0] + c * v[1], v[2]])

    acc_h = yaw_t(acc_ned)
    jerk_h = yaw_t(jerk_ned)
    vn = problem.velocity_names
    vel_b = yaw_t(vel_ned) if vn == ("u", "v", "w") else vel_ned
    for i, name in enumerate(vn):
        X[names.index(name)] = vel_b[i]
    for i, name in enumerate(("ax", "ay", "az")):
        if name in names:
            X[names.index(name)] = acc_ned[i]
    g = GRAVITY_M_S2
    if "theta" in names:
        X[names.index("theta")] += -np.arctan(acc_h[0] / g)
    if "phi" in names:
        X[names.index("phi")] += np.arctan(acc_h[1] / g)
    if "q" in names:
        X[names.index("q")] = -jerk_h[0] / g
    if "p" in names:
        X[names.index("p")] = jerk_h[1] / g
    nu = len(m.control_names)
    if problem.start_control is not None and problem.goal_control is not None:
        U = (1.0 - w) * problem.start_control[:, None] + w * problem.goal_control[:, None]
    else:
        U = np.zeros((nu, nn))
    if m.control_names == ("jx", "jy", "jz"):
        U = jerk_ned
    X[:, 0], X[:, -1] = problem.start_state, problem.goal_state
    U_rows = U[:, mm.row_node].copy()
    if m.control_names == ("jx", "jy", "jz"):
        rn = mm.row_node
        U_rows = roadmap.motion_along(route, s[rn], v[rn], a[rn], j_rows)[3]
    if problem.start_control is not None:
        U_rows[:, 0] = problem.start_control
    if problem.goal_control is not None:
        U_rows[:, -1] = problem.goal_control
    return Guess(tf, X, U_rows, v, a, j_rows)


def waypoint_legs(problem: Problem, profile: kinematics.JerkLimitedProfile | WaypointProfile,
                  mesh: Mesh) -> tuple[int, ...]:
    """Elements per leg between the waypoints: the mesh's ``legs``, else shared out by
    the guess's time in each leg (planner.kinematic_guess.leg_counts); () without
    waypoints."""
    if not problem.waypoints:
        return ()
    assert isinstance(profile, WaypointProfile)
    if mesh.legs:
        if len(mesh.legs) != len(problem.waypoints) + 1:
            raise PlanningInputError(f"mesh legs {list(mesh.legs)}: expected "
                                     f"{len(problem.waypoints) + 1} legs for "
                                     f"{len(problem.waypoints)} waypoints")
        return mesh.legs
    return leg_counts(profile, mesh.segments)


def variable_scales(lohi: list[tuple[float, float]], guess: FloatArray,
                    floor: float) -> FloatArray:
    """Per-name scale: the guess's largest magnitude, widened by a finite box."""
    out = []
    for (lo, hi), row in zip(lohi, guess, strict=True):
        scale = float(np.max(np.abs(row))) if row.size else 0.0
        if math.isfinite(lo) and math.isfinite(hi):
            scale = max(scale, 0.5 * (hi - lo), max(abs(lo), abs(hi)) * 0.25)
        out.append(max(scale, floor))
    return np.array(out)


def algebraic_guess(problem: Problem, mm: MeshMatrices, guess: Guess, smoothing_m_s: float
                    ) -> FloatArray:
    """The model's algebraic unknowns (HeLion's inflow) solved at the guess's element rows:
    (nz, R), (0, R) for an explicit model."""
    model, nr = problem.model, mm.row_node.size
    if not (isinstance(model, ImplicitModel) and model.algebraic_names):
        return np.zeros((0, nr))
    wind = ca.DM(list(problem.wind_ned_m_s))
    return np.column_stack([
        np.asarray(model.inflow(guess.states[:, mm.row_node[r]], guess.controls[:, r],
                                wind, smoothing_m_s)).reshape(-1)
        for r in range(nr)])


def guess_scales(problem: Problem, guess: Guess, algebraic: FloatArray,
                 state_box: list[tuple[float, float]],
                 control_box: list[tuple[float, float]]) -> Scales:
    """Each unknown's scale from the guess (and the boxes, the kinematic limits)."""
    return Scales(
        states=variable_scales(state_box, guess.states, 1e-2),
        controls=variable_scales(control_box, guess.controls, 1e-2),
        algebraic=(np.maximum(np.max(np.abs(algebraic), axis=1), 1.0) if algebraic.size
                   else np.zeros(0)),
        time_s=max(guess.tf_s, 1.0),
        speed_m_s=problem.speed_max_m_s or float(np.max(guess.speed)) or 1.0,
        accel_m_s2=problem.accel_max_m_s2 or float(np.max(np.abs(guess.accel))) or 1.0,
        jerk_m_s3=problem.jerk_max_m_s3 or float(np.max(np.abs(guess.jerk_rows))) or 1.0)


def start_point(problem: Problem, layout: Layout, mm: MeshMatrices, guess: Guess,
                algebraic: FloatArray, velocity_rows: list[int]) -> FloatArray:
    """w at the guess (scaled; not yet clipped to the box)."""
    h_guess = guess.tf_s * mm.fractions
    parts: dict[Part, Any] = {"states": layout.scaled("states", guess.states),
                              "controls": layout.scaled("controls", guess.controls),
                              "algebraic": layout.scaled("algebraic", algebraic),
                              "durations": layout.scaled("durations", h_guess)}
    if layout.kinematic:
        parts["speed"] = layout.scaled("speed", guess.speed)
        parts["accel"] = layout.scaled("accel", guess.accel)
        parts["jerk_rows"] = layout.scaled("jerk_rows", guess.jerk_rows)
    if layout.end_jerk_lifted:
        # V'' at the hover ends starts at the limit along the guess's own V'' at each
        # end: started from the guess's value (0.98 of the limit) the point mass's 12 x 5
        # ran 1000 iterations without converging, from the limit it took 20 (2026-12-17)
        ddv_g = end_second_derivative(mm, guess.states[velocity_rows, :], h_guess)
        norms = np.linalg.norm(ddv_g, axis=0)
        y0 = np.where(norms > 0, ddv_g / np.where(norms > 0, norms, 1.0), 0.0)
        parts["end_second"] = float(problem.jerk_max_m_s3 or 0.0) / layout.scales.jerk_m_s3 * y0
    return layout.pack(parts)
