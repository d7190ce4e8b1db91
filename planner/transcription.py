"""From a Problem and a Method to a CasADi NLP on an hp mesh of LGL elements, and back.

Unknowns (scaled to O(1) per name): node states X and controls U (segment ends shared,
so states and controls are continuous), the models' algebraic unknowns Z (HeLion's
induced velocities), the final time t_f, and, when |V|, a or J are bounded, the lifted
kinematics: speed s >= 0 and a at every node, J at every element node (an element's
end nodes carry their own J, so jerk may jump between elements, as a bang-bang jerk
does). Element k spans the fraction ``frac_k`` of [0, t_f]; with tau in [-1, 1] its
time is t = t_f (c_k + (tau + 1) frac_k / 2).

Dynamics, multiplied through by t_f / 2 rather than divided (reference/planner-notes.md):

* ``galerkin``: the continuous Galerkin form of the seed, eq. (2), assembled over the
  elements: test functions are the continuous piecewise Lagrange basis, so on element
  k the rows are sum_j w_i d_ij x_j = w_i (frac_k t_f / 2) f(x_i, u_i), and at a node
  shared by two elements the two rows are added (the hat-shaped test function spans
  both). By LGL quadrature (exact to degree 2N - 1) the seed's
  D_ij = sum_k phi_i(t_k) phi_j'(t_k) w_k equals w_i d_ij.
* ``collocation``: plain LGL collocation, sum_j d_ij x_j = (frac_k t_f / 2) f(x_i, u_i)
  at every node of every element, both rows kept at shared nodes.

On one element the two are the same equations row-scaled by w_i > 0 (same solutions,
different multipliers and tolerance weighting); on several elements Galerkin imposes
only the w-weighted sum of the two rows at a shared node, collocation both.

Kinematics, as the seed's eq. (4) with d: s_i^2 = V_i . V_i (s pinned to 0 at the
hover ends, where the square root is not differentiable: lifting it is what makes a
hover-to-hover problem solvable at all); on every element (frac_k t_f / 2) a = d s and
(frac_k t_f / 2) J = d a. Control rates likewise from d on each element.

Between nodes: every box bound, the control rates, |V| (from the state polynomials, not
only s), a, J (the lifted ones and the true d|V|/dt, d2|V|/dt2 of the velocity
polynomials) and obstacles are also imposed at check points, through the (linear)
interpolation matrices of the element: ``dense_points`` equally spaced in each node
interval, then the ``checks`` the bound exchange adds (planner/solve.py), each set's rows
after all others. Obstacles also get OBSTACLE_POINTS per interval. At the hover ends,
where |V| = 0, J is |V''|, bounded there.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from planner import kinematics, lgl, pointing, roadmap
from planner.kinematic_guess import (
    WaypointProfile,
    leg_counts,
    leg_fractions,
    waypoint_joints,
    waypoint_profile,
)
from planner.models.base import FloatArray, ImplicitModel
from planner.problem import OBSTACLE_PAD_M, Mesh, Method, PlanningInputError, Problem

GRAVITY_M_S2 = 9.781
OBSTACLE_POINTS = 15  # obstacle clearance check points per node interval
OBSTACLE_NEAR_M = 2.0  # ... where the guess passes this near (+ 5 % of the hop)
GATE_NORMAL_SPEED_M_S = 0.1  # a gate with a normal is crossed at least this fast along it
# A gate is planned through the inner share of its radius, the rest left to the tracking
# error as an obstacle's margin is (a plan on the rim of a 0.5 m gate passes or misses
# in flight by the tracker's few centimetres, tests/gcs/test_mission_waypoints.py)
GATE_PLAN_SHARE = 0.5


@dataclass(frozen=True, eq=False)
class MeshMatrices:
    """Constant matrices of an hp mesh: K elements, element k of degree n_k; Nn nodes,
    R = sum_k (n_k + 1) element rows."""

    fractions: FloatArray            # (K,) element share of t_f
    starts: FloatArray               # (K,) element start as a fraction of t_f
    node_fraction: FloatArray        # (Nn,) node time / t_f
    element_nodes: list[np.ndarray]  # K arrays of node indices
    galerkin: FloatArray             # (Nn, Nn) assembled w_i d_ij
    mass: FloatArray                 # (Nn,) assembled w_i frac_k / 2
    colloc: FloatArray               # (R, Nn) d of each element, scattered
    row_node: np.ndarray             # (R,) node of each element row
    row_half_frac: FloatArray        # (R,) frac_k / 2 of each element row
    dense: FloatArray                # (P, Nn) interpolation at the dense points
    dense_deriv: FloatArray          # (P, Nn) d/dtau at the dense points
    dense_deriv2: FloatArray         # (P, Nn) d2/dtau2 at the dense points
    dense_half_frac: FloatArray      # (P,)
    dense_elem_rows: FloatArray      # (P, R) interpolation of element-row values (J)
    dense_fraction: FloatArray       # (P,) dense point time / t_f
    row_elem: np.ndarray             # (R,) element of each element row
    dense_elem: np.ndarray           # (P,) element of each dense point
    node_mass: FloatArray            # (Nn, K) w_i / 2 of node i in element k (summed)
    row_scatter_w: FloatArray        # (Nn, R) w_i at (node of row, row)
    block_d: FloatArray              # (R, R) block-diagonal d
    dense_elem_rows_d: FloatArray    # (P, R) d/dtau of element-row values at dense points
    degrees: tuple[int, ...]         # (K,) n_k
    row_start: np.ndarray            # (K + 1,) first element row of each element, then R

    def element_rows(self, k: int) -> slice:
        """The element rows of element k."""
        return slice(int(self.row_start[k]), int(self.row_start[k + 1]))


def _interval_points(tau: FloatArray, points: int) -> FloatArray:
    """``points`` equally spaced points strictly inside every interval of ``tau``."""
    s = np.arange(1, points + 1) / (points + 1)
    return np.asarray((tau[:-1, None] + s[None, :] * np.diff(tau)[:, None]).reshape(-1))


def mesh_matrices(segments: int, degree: int | Sequence[int], dense_points: int,
                  fractions: FloatArray | None = None,
                  points: Sequence[FloatArray] | None = None) -> MeshMatrices:
    """The matrices of ``segments`` elements of ``degree`` (one for all, or one each).

    The between-node ("dense") matrices are at ``dense_points`` equally spaced points in
    every node interval, or, with ``points``, at those tau in [-1, 1] of each element (at
    +-1 the element's own end node, its own derivatives)."""
    K = segments
    degs = (degree,) * K if isinstance(degree, int) else tuple(int(n) for n in degree)
    if len(degs) != K:
        raise PlanningInputError(f"mesh: {len(degs)} element degrees for {K} elements; "
                                 f"give one degree or one per element")
    rules = {n: lgl.LGL.of_degree(n) for n in set(degs)}
    frac = np.full(K, 1.0 / K) if fractions is None else np.asarray(fractions, float)
    frac = frac / frac.sum()
    starts = np.concatenate([[0.0], np.cumsum(frac)[:-1]])
    node_start = np.concatenate([[0], np.cumsum(degs)])
    row_start = np.concatenate([[0], np.cumsum(np.asarray(degs) + 1)])
    nn, nr = int(node_start[-1]) + 1, int(row_start[-1])
    elem = [np.arange(node_start[k], node_start[k] + degs[k] + 1) for k in range(K)]
    m = dense_points
    if points is not None and len(points) != K:
        raise ValueError(f"check points for {len(points)} elements of {K}")
    at_of = [np.sort(np.asarray(points[k], dtype=float)) if points is not None
             else (_interval_points(rules[degs[k]].tau, m) if m else np.zeros(0))
             for k in range(K)]
    per = [a.size for a in at_of]
    dense_start = np.concatenate([[0], np.cumsum(per)])
    npts = int(dense_start[-1])
    gal, mass = np.zeros((nn, nn)), np.zeros(nn)
    coll, block = np.zeros((nr, nn)), np.zeros((nr, nr))
    node_frac, node_mass = np.zeros(nn), np.zeros((nn, K))
    scatter = np.zeros((nn, nr))
    dense, dderiv, dderiv2 = np.zeros((npts, nn)), np.zeros((npts, nn)), np.zeros((npts, nn))
    delem, delem_d = np.zeros((npts, nr)), np.zeros((npts, nr))
    dfrac = np.zeros(npts)
    row_half, dhalf = np.zeros(nr), np.zeros(npts)
    row_elem, dense_elem = np.zeros(nr, dtype=int), np.zeros(npts, dtype=int)
    for k, idx in enumerate(elem):
        L = rules[degs[k]]
        rows = slice(int(row_start[k]), int(row_start[k + 1]))
        gal[np.ix_(idx, idx)] += L.w[:, None] * L.d
        mass[idx] += L.w * frac[k] / 2.0
        coll[rows, idx] = L.d
        block[rows, rows] = L.d
        node_frac[idx] = starts[k] + (L.tau + 1.0) * frac[k] / 2.0
        node_mass[idx, k] += L.w / 2.0
        scatter[idx, np.arange(rows.start, rows.stop)] = L.w
        row_half[rows], row_elem[rows] = frac[k] / 2.0, k
        if at_of[k].size:
            at = at_of[k]
            interp = lgl.interpolation_matrix(L.tau, at)
            pts = slice(int(dense_start[k]), int(dense_start[k + 1]))
            dense[pts, idx] = interp
            dderiv[pts, idx] = interp @ L.d
            dderiv2[pts, idx] = interp @ L.d @ L.d
            delem[pts, rows] = interp
            delem_d[pts, rows] = interp @ L.d
            dfrac[pts] = starts[k] + (at + 1.0) * frac[k] / 2.0
            dhalf[pts], dense_elem[pts] = frac[k] / 2.0, k
    return MeshMatrices(frac, starts, node_frac, elem, gal, mass, coll, np.concatenate(elem),
                        row_half, dense, dderiv, dderiv2, dhalf, delem, dfrac, row_elem,
                        dense_elem, node_mass, scatter, block, delem_d, degs, row_start)


def interior_interpolation(mm: MeshMatrices, points: int) -> FloatArray:
    """(sum_k n_k points, Nn): interpolation at ``points`` equally spaced points strictly
    inside every node interval of every element."""
    blocks = []
    for k, idx in enumerate(mm.element_nodes):
        tau = lgl.nodes(mm.degrees[k])
        interp = lgl.interpolation_matrix(tau, _interval_points(tau, points))
        block = np.zeros((interp.shape[0], mm.node_fraction.size))
        block[:, idx] = interp
        blocks.append(block)
    return np.vstack(blocks)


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
              zip(getattr(prof, "waypoint_times_s", ()), problem.waypoints, strict=False)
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


def pin_waypoints(problem: Problem, mm: MeshMatrices, joints: Sequence[int],
                  states: tuple[FloatArray, FloatArray, FloatArray],
                  controls: tuple[FloatArray, FloatArray, FloatArray]) -> None:
    """Pin, in the (scaled) variable boxes ``states`` (lower, upper, scale: nx x Nn) and
    ``controls`` (nu x R), a pass-through's position at its joint node and a stop's
    whole hover (the model's trim there at its own heading, else the start's; its
    controls on both sides of the joint where the model pins trim controls, as at the
    ends); a pass-through's or a gate's heading where it has one."""
    lbx, ubx, sx = states
    lbu, ubu, su = controls
    names = problem.model.state_names
    pos = [names.index(n) for n in ("px", "py", "pz")]
    yaw = float(problem.start_state[names.index("psi")]) if "psi" in names else 0.0
    corners = [tuple(problem.start_state[0:3])]
    for wp, e in zip(problem.waypoints, joints, strict=True):
        node = int(mm.element_nodes[e][0])
        corners.append(wp.position_ned_m)
        if wp.kind == "pass":
            lbx[pos, node] = ubx[pos, node] = np.asarray(wp.position_ned_m) / sx[pos]
        if wp.kind != "stop" and wp.yaw_rad is not None:
            k = names.index("psi")
            lbx[k, node] = ubx[k, node] = wp.yaw_rad / sx[k]
        elif wp.kind == "stop":
            if problem.point_at_ned_m is not None:  # the stop's hover faces the target
                yaw = pointing.end_yaws_rad(corners, problem.point_at_ned_m)[1]
            trim = problem.model.hover_trim(wp.position_ned_m,
                                            yaw if wp.yaw_rad is None else wp.yaw_rad)
            lbx[:, node] = ubx[:, node] = trim.state / sx
            if problem.start_control is not None:
                for r in (int(mm.row_start[e]) - 1, int(mm.row_start[e])):
                    lbu[:, r] = ubu[:, r] = trim.control / su


def rest_sides(problem: Problem, joints: Sequence[int], element: int) -> list[float]:
    """The ends (tau -1, +1) of ``element`` that are a stop's joint."""
    out = []
    for wp, e in zip(problem.waypoints, joints, strict=True):
        if wp.kind == "stop":
            out += [1.0] if element == e - 1 else [-1.0] if element == e else []
    return out


def c1_state_indices(problem: Problem, method: Method) -> list[int]:
    """States whose derivative is continuous at joints: the velocities and c1_states."""
    names = problem.model.state_names
    unknown = [n for n in method.c1_states if n not in names]
    if unknown:
        raise PlanningInputError(f"c1_states: {', '.join(unknown)} not a state of "
                                 f"{problem.model.name}; expected some of {', '.join(names)}")
    c1 = [names.index(n) for n in problem.velocity_names]
    return c1 + [names.index(n) for n in method.c1_states if names.index(n) not in c1]


def box_per_name(bounds: Mapping[str, tuple[float, float]], names: Sequence[str]
                 ) -> list[tuple[float, float]]:
    """(lower, upper) for each of ``names`` in order; -inf/+inf where a name is free."""
    inf = math.inf
    return [(float(bounds.get(n, (-inf, inf))[0]), float(bounds.get(n, (-inf, inf))[1]))
            for n in names]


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


def end_second_derivative(mm: MeshMatrices, values: FloatArray,
                          durations_s: FloatArray) -> FloatArray:
    """d2/dt2 of node values (rows x nodes) at the first and the last node: (rows, 2)."""
    rows_h = 0.5 * np.asarray(durations_s, dtype=float)[mm.row_elem]
    first = (values @ mm.colloc.T) / rows_h
    second = (first @ mm.block_d.T) / rows_h
    return np.asarray(second[:, [0, -1]], dtype=float)


class Transcription:
    """The NLP of one problem on one mesh. ``nlp``, bounds and ``w0`` feed ``ca.nlpsol``."""

    def __init__(self, problem: Problem, method: Method,
                 fractions: FloatArray | None = None,
                 checks: Sequence[Sequence[FloatArray]] = ()) -> None:
        """``checks``: check-point sets of the exchange rounds, each tau per element."""
        self.problem, self.method = problem, method
        model = problem.model
        if method.mesh is None:
            raise PlanningInputError("a transcription needs a mesh (Method.mesh)")
        mesh = method.mesh
        profile = guess_profile(problem)
        legs = waypoint_legs(problem, profile, mesh)
        if fractions is None and (method.align_joints or legs):
            fractions = phase_fractions(profile, mesh.segments, legs)
        self.mm = mm = mesh_matrices(mesh.segments, mesh.element_degrees,
                                     method.dense_points, fractions)
        # the waypoints' joints (elements before each) and nodes; a stop's node is a hover
        self.waypoint_joints = joints = waypoint_joints(legs) if legs else ()
        wp_nodes = [int(mm.element_nodes[e][0]) for e in joints]
        stop_nodes = [n for n, wp in zip(wp_nodes, problem.waypoints, strict=True)
                      if wp.kind == "stop"]
        nx, nu = len(model.state_names), len(model.control_names)
        nn = mm.node_fraction.size
        nr = mm.row_node.size
        nz = len(model.algebraic_names) if isinstance(model, ImplicitModel) else 0
        kin = any(v is not None for v in (problem.speed_max_m_s, problem.accel_max_m_s2,
                                           problem.jerk_max_m_s3))
        self.kinematic = kin
        guess = kinematic_guess(problem, mm, profile)
        self.guess = guess
        eps = method.smoothing_m_s
        wind = ca.DM(list(problem.wind_ned_m_s))

        # ---- dynamics function at one node (SX), mapped over the nodes
        xs, us = ca.SX.sym("x", nx), ca.SX.sym("u", nu)
        if nz and isinstance(model, ImplicitModel):
            zs = ca.SX.sym("z", nz)
            fdot, res = model.f_implicit(xs, us, zs, wind, eps)
            node_fun = ca.Function("node", [xs, us, zs], [fdot, res])
            z_guess = np.column_stack([
                np.asarray(model.inflow(guess.states[:, mm.row_node[r]],
                                        guess.controls[:, r], wind, eps)).reshape(-1)
                for r in range(nr)])
        else:
            zs = ca.SX.sym("z", 0)
            node_fun = ca.Function("node", [xs, us, zs], [model.f(xs, us, wind, eps),
                                                          ca.SX(0, 1)])
            z_guess = np.zeros((0, nr))

        # ---- scales and bounds per name
        inf = math.inf
        x_lohi = box_per_name(problem.state_bounds, model.state_names)
        u_lohi = box_per_name(problem.control_bounds, model.control_names)
        sx = variable_scales(x_lohi, guess.states, 1e-2)
        su = variable_scales(u_lohi, guess.controls, 1e-2)
        sz = np.maximum(np.max(np.abs(z_guess), axis=1), 1.0) if nz else np.zeros(0)
        st = max(guess.tf_s, 1.0)
        self.sx, self.su, self.sz, self.st = sx, su, sz, st
        vs = problem.speed_max_m_s or float(np.max(guess.speed)) or 1.0
        a_sc = problem.accel_max_m_s2 or float(np.max(np.abs(guess.accel))) or 1.0
        j_sc = problem.jerk_max_m_s3 or float(np.max(np.abs(guess.jerk_rows))) or 1.0
        self.kin_scales = (vs, a_sc, j_sc)

        # ---- decision variables (scaled)
        Xi = ca.MX.sym("X", nx, nn)
        Ui = ca.MX.sym("U", nu, nr)  # per element row: an element's own end values
        Zi = ca.MX.sym("Z", nz, nr)
        K = mesh.segments
        Hi = ca.MX.sym("h", K)  # element durations, scaled by st / K
        parts = [ca.vec(Xi), ca.vec(Ui), ca.vec(Zi), Hi]
        X = ca.diag(ca.DM(sx)) @ Xi
        U = ca.diag(ca.DM(su)) @ Ui
        Z = ca.diag(ca.DM(sz)) @ Zi if nz else Zi
        hk = (st / K) * Hi
        tf = ca.sum1(hk)

        def halves(elem_of: np.ndarray) -> Any:
            """Row vector of h_k / 2 for the element of each entry."""
            sel = np.zeros((elem_of.size, K))
            sel[np.arange(elem_of.size), elem_of] = 0.5
            return (ca.DM(sel) @ hk).T
        lbx, ubx = self._box(x_lohi, sx, nn, problem.start_state, problem.goal_state)
        lbu, ubu = self._box(u_lohi, su, nr, problem.start_control, problem.goal_control)
        pin_waypoints(problem, mm, joints, (lbx, ubx, sx), (lbu, ubu, su))
        h_guess = guess.tf_s * mm.fractions
        h_start = nx * nn + nu * nr + nz * nr
        self.h_slice = slice(h_start, h_start + K)
        lbw = [lbx.ravel(order="F"), lbu.ravel(order="F"), np.full(nz * nr, -inf),
               0.05 * h_guess * K / st]
        # no cap from the guess: a slow problem takes what it needs, up to tf_max_s
        ubw = [ubx.ravel(order="F"), ubu.ravel(order="F"), np.full(nz * nr, inf),
               np.full(K, problem.tf_max_s) * K / st]
        w0 = [(guess.states / sx[:, None]).ravel(order="F"),
              (guess.controls / su[:, None]).ravel(order="F"),
              (z_guess / sz[:, None]).ravel(order="F") if nz else np.zeros(0),
              h_guess * K / st]
        self.limit_boxes: list[tuple[str, slice]] = []  # variables whose box is a limit
        if kin:
            Si, Ai, Ji = ca.MX.sym("s", nn), ca.MX.sym("a", nn), ca.MX.sym("J", nr)
            o_kin = h_start + K
            for name, lim, n_ in (("speed", problem.speed_max_m_s, nn),
                                  ("a", problem.accel_max_m_s2, nn),
                                  ("J", problem.jerk_max_m_s3, nr)):
                if lim is not None:
                    self.limit_boxes.append((name, slice(o_kin, o_kin + n_)))
                o_kin += n_
            parts += [Si, Ai, Ji]
            S, A, J = vs * Si, a_sc * Ai, j_sc * Ji
            s_lo, s_hi = np.zeros(nn), np.full(nn, (problem.speed_max_m_s or inf) / vs)
            s_hi[[0, -1, *stop_nodes]] = 0.0  # hover ends and stops: |V| = 0
            amax = problem.accel_max_m_s2 or inf
            jmax = problem.jerk_max_m_s3 or inf
            lbw += [s_lo, np.full(nn, -amax / a_sc), np.full(nr, -jmax / j_sc)]
            ubw += [s_hi, np.full(nn, amax / a_sc), np.full(nr, jmax / j_sc)]
            w0 += [guess.speed / vs, guess.accel / a_sc, guess.jerk_rows / j_sc]
        vel_idx = [model.state_names.index(n) for n in problem.velocity_names]
        lifted = bool(kin and method.end_jerk_lifted and problem.jerk_max_m_s3 is not None)
        self.end_jerk_lifted = lifted
        self.velocity_rows = vel_idx
        if lifted:
            # V'' at the two hover ends as variables Y (3 x 2, scaled by j_sc), tied to
            # the polynomials by linear rows; the jerk limit bounds |Y| (below). They
            # start at the limit along the guess's own V'' at each end: started from
            # the guess's value (0.98 of the limit) the point mass's 12 x 5 ran 1000
            # iterations without converging, from the limit it took 20 (2026-12-17).
            Yi = ca.MX.sym("Yend", 3, 2)
            parts.append(ca.vec(Yi))
            lbw.append(np.full(6, -inf))
            ubw.append(np.full(6, inf))
            ddv_g = end_second_derivative(mm, guess.states[vel_idx, :], h_guess)
            norms = np.linalg.norm(ddv_g, axis=0)
            y0 = np.where(norms > 0, ddv_g / np.where(norms > 0, norms, 1.0), 0.0)
            w0.append((float(problem.jerk_max_m_s3 or 0.0) / j_sc * y0).ravel(order="F"))
        w = ca.vertcat(*parts)

        # the rows go to ``sink[0]``: this transcription, or (``extended``) a copy
        self._g: list[Any] = []
        self._lbg: list[FloatArray] = []
        self._ubg: list[FloatArray] = []
        sink: list[Transcription] = [self]
        self._sink = sink

        # rows that hold a limit, for limit_sensitivity_s: (limit, first row, rows,
        # d(row)/d(ln limit) with the bounds held (an expression of w), bound power)
        # (a list of names: one per row of each column of expr, cycled, as ca.vec orders)
        self.limit_rows: list[tuple[str | list[str], int, int, Any, int]] = []

        # what each block of rows is, for planner.diagnostics: (label, first row, rows)
        self.row_blocks: list[tuple[str, int, int]] = []

        def add(expr: Any, lo: Any, hi: Any, limit: str | list[str] | None = None,
                d_expr: Any = None, power: int = 1, *, block: str) -> None:
            t = sink[0]
            g, lbg, ubg = t._g, t._lbg, t._ubg
            e = ca.vec(expr)
            start = sum(int(x.shape[0]) for x in g)
            t.row_blocks.append((block, start, int(e.shape[0])))
            if limit is not None:
                t.limit_rows.append((limit, start, int(e.shape[0]),
                                        None if d_expr is None else ca.vec(d_expr), power))
            n_e = e.shape[0]
            g.append(e)
            for store, b in ((lbg, lo), (ubg, hi)):
                arr = np.asarray(b, float)
                arr = arr.ravel(order="F") if arr.ndim > 1 else arr  # as ca.vec orders
                store.append(np.broadcast_to(arr, (n_e,)).copy())

        colloc = ca.DM(mm.colloc)
        half = halves(mm.row_elem)
        fmap = node_fun.map(nr)
        F, R = fmap(X[:, list(mm.row_node)], U, Z)
        inv_sx = ca.DM(1.0 / sx)
        if method.transcription == "galerkin":
            # sum over the rows of each node of w_i (h_k / 2) f(x_i, u_i^k)
            dyn = Xi @ ca.DM(mm.galerkin).T - ((F * ca.repmat(half, nx, 1))
                                                @ ca.DM(mm.row_scatter_w).T) \
                * ca.repmat(inv_sx, 1, nn)
        else:
            dyn = Xi @ ca.DM(mm.colloc).T - (F * ca.repmat(half, nx, 1)) \
                * ca.repmat(inv_sx, 1, nr)
        add(dyn, 0.0, 0.0, block="dynamics")
        right = [int(r) for r in mm.row_start[1:-1]]  # element rows at joints
        left = [r - 1 for r in right]

        def joint_jumps(Y: Any) -> Any:
            """d/dt of the rows of Y (node values) at each joint: left minus right."""
            dY = Y @ colloc.T
            return dY[:, left] / ca.repmat(half[left], Y.shape[0], 1) \
                - dY[:, right] / ca.repmat(half[right], Y.shape[0], 1)

        def speed_rows(V: Any, dV: Any, ddV: Any, fraction: FloatArray, where: str,
                       lifted: tuple[Any, Any] | None = None) -> None:
            """a and J of the speed from velocity polynomials (V, V', V'' at points at
            ``fraction`` of t_f), each within its limit, the division by |V| multiplied
            out (see the dense rows below); ``lifted``: the lifted a and J at the same
            points, bounded too, each ahead of its own rows."""
            Vn, An = V / vs, dV / a_sc
            qn = ca.sum1(Vn ** 2)
            speed_g = profile.sample(fraction * profile.duration_s)[1]
            qg = ca.DM(np.maximum(np.abs(speed_g) / vs, 1e-3) ** 2).T
            pn = ca.sum1(Vn * An)
            if problem.accel_max_m_s2 is not None:
                amax = problem.accel_max_m_s2 / a_sc
                if lifted is not None:
                    add(lifted[0], -amax, amax, "a", block=f"lifted a {where}")
                root_q = ca.sqrt(qn)
                add((pn - amax * root_q) / ca.sqrt(qg), -inf, 0.0, "a",
                    -amax * root_q / ca.sqrt(qg), block=f"a <= amax {where}")
                add((pn + amax * root_q) / ca.sqrt(qg), 0.0, inf, "a",
                    amax * root_q / ca.sqrt(qg), block=f"a >= -amax {where}")
            if problem.jerk_max_m_s3 is not None:
                jmax = problem.jerk_max_m_s3 / j_sc
                if lifted is not None:
                    add(lifted[1], -jmax, jmax, "J", block=f"lifted J {where}")
                Jn = ddV / j_sc
                c = a_sc ** 2 / (vs * j_sc)
                num = (c * ca.sum1(An ** 2) + ca.sum1(Vn * Jn)) * qn - c * pn ** 2
                q32 = qn * ca.sqrt(qn)
                add((num - jmax * q32) / qg ** 1.5, -inf, 0.0, "J",
                    -jmax * q32 / qg ** 1.5, block=f"J <= jmax {where}")
                add((num + jmax * q32) / qg ** 1.5, 0.0, inf, "J",
                    jmax * q32 / qg ** 1.5, block=f"J >= -jmax {where}")

        kink = ca.DM(0.0)
        c1 = c1_state_indices(problem, method)  # a bad name is an error on any mesh
        c1_extra: list[int] = []
        if method.transcription == "galerkin" and mesh.segments > 1:
            # velocity derivative continuous across element joints (see module doc)
            nv = len(problem.velocity_names)
            add(joint_jumps(Xi[c1[:nv], :]), 0.0, 0.0, block="velocity C1 at joints")
            c1_extra = c1[nv:]  # c1_states: their rows go last (solve's C0 stage)
            if method.kink_weight > 0:
                # The assembled Galerkin rows leave position derivatives free to jump at
                # the joints (README, Planner): a small quadratic price on the jumps
                # (m/s) picks, among nearly-equal-time plans, the one that does not
                # zig-zag.
                kink = method.kink_weight * ca.sum2(ca.sum1(joint_jumps(X[0:3, :]) ** 2))
        if nz:
            add(R, 0.0, 0.0, block="algebraic (inflow)")
        # the cap on t_f as a row only where it may bind (the guess above a quarter of
        # it): the inactive row changed IPOPT's path enough that paper-1's 16 x 5 no
        # longer converged (2026-12-22); planner.solve checks every plan against it
        if guess.tf_s > 0.25 * problem.tf_max_s:
            add(tf / st, -inf, problem.tf_max_s / st, block="t_f <= tf_max_s")
        # fixed-joint mode: h_k = frac_k t_f (rows made equalities by the solve's bounds)
        g_start = sum(int(e.shape[0]) for e in self._g)
        add(Hi - ca.DM(K * mm.fractions) * ca.sum1(Hi) / K, -inf, inf, block="fixed-joint split")
        self.fix_slice = slice(g_start, g_start + K)
        continuous = (method.continuous_controls if method.continuous_controls is not None
                      else bool(problem.control_rate_bounds))
        self.continuous_controls = continuous
        if method.c1_controls and not continuous:
            raise PlanningInputError("c1_controls needs continuous controls: bound their "
                                     "rates (control_rate_bounds) or drop c1_controls")
        if continuous and left:
            add(Ui[:, left] - Ui[:, right], 0.0, 0.0, block="controls continuous at joints")

        if kin:
            V = X[vel_idx, :]
            interior = [i for i in range(1, nn - 1) if i not in stop_nodes]
            add((S[interior].T ** 2 - ca.sum1(V[:, interior] ** 2)) / vs ** 2, 0.0, 0.0,
                block="s = |V| at nodes")
            add((S.T @ colloc.T - half * A[list(mm.row_node)].T) / vs, 0.0, 0.0,
                block="s' = a at nodes")
            add((A.T @ colloc.T - half * J.T) / a_sc, 0.0, 0.0, block="a' = J at nodes")
            if problem.jerk_max_m_s3 is not None:
                # A bounded jerk keeps the acceleration continuous, so it is zero where
                # the hover before the start and after the goal leaves it. The Galerkin
                # and collocation forms impose V' = f(trim) = 0 there with their end
                # rows, so J at a hover end is |V''| (the limit of d2|V|/dt2 as |V| -> 0
                # with V' = 0), which the dense points cannot see: bounded here.
                ends = [0, nr - 1]
                dV = (X[vel_idx, :] @ colloc.T) / ca.repmat(half, 3, 1)
                ddV = (dV @ ca.DM(mm.block_d).T) / ca.repmat(half, 3, 1)
                if lifted:
                    # The row |V''|^2 itself has a Hessian ~degree^8 (3.9e6 at degree-5
                    # end elements, 7.6e8 at degree 10, planner.diagnostics) and IPOPT
                    # blew up on degree-10 ends; through Y the polynomial part is linear
                    # and the quadratic one is |Y|^2, Hessian 2.
                    add(ddV[:, ends] / j_sc - Yi, 0.0, 0.0, block="V'' = Y at the hover ends")
                    add(ca.sum1(Yi ** 2), 0.0, (problem.jerk_max_m_s3 / j_sc) ** 2, "J",
                        power=2, block="J at the hover ends")
                else:
                    add(ca.sum1(ddV[:, ends] ** 2) / j_sc ** 2, 0.0,
                        (problem.jerk_max_m_s3 / j_sc) ** 2, "J", power=2,
                        block="J at the hover ends")

        rate_names = [n for n in model.control_names if n in problem.control_rate_bounds]
        if rate_names:
            ridx = [model.control_names.index(n) for n in rate_names]
            rate_limits = [f"d({n})/dt" for n in rate_names]  # cycled down each column
            r_lo = np.array([problem.control_rate_bounds[n][0] for n in rate_names])[:, None]
            r_hi = np.array([problem.control_rate_bounds[n][1] for n in rate_names])[:, None]
            rate = (U[ridx, :] @ ca.DM(mm.block_d).T) / ca.repmat(half, len(ridx), 1)
            add(rate, np.repeat(r_lo, nr, 1), np.repeat(r_hi, nr, 1), rate_limits,
                block="control rates at nodes")

        # ---- between the nodes: rows at check points, one set per exchange round
        def between(pm: MeshMatrices, where: str) -> None:
            """Every bound at the check points of ``pm`` (its dense matrices)."""
            E = ca.DM(pm.dense)
            npts = pm.dense.shape[0]
            if npts == 0:
                return
            xb = [i for i, (lo_, hi_) in enumerate(x_lohi)
                  if math.isfinite(lo_) or math.isfinite(hi_)]
            if xb:
                lo = np.array([x_lohi[i][0] for i in xb]) / sx[xb]
                hi = np.array([x_lohi[i][1] for i in xb]) / sx[xb]
                add(Xi[xb, :] @ E.T, np.repeat(lo[:, None], npts, 1),
                    np.repeat(hi[:, None], npts, 1), block=f"state boxes {where}")
            ub_ = [i for i, (lo_, hi_) in enumerate(u_lohi)
                   if math.isfinite(lo_) or math.isfinite(hi_)]
            if ub_:
                lo = np.array([u_lohi[i][0] for i in ub_]) / su[ub_]
                hi = np.array([u_lohi[i][1] for i in ub_]) / su[ub_]
                add(Ui[ub_, :] @ ca.DM(pm.dense_elem_rows).T, np.repeat(lo[:, None], npts, 1),
                    np.repeat(hi[:, None], npts, 1), block=f"control boxes {where}")
            if rate_names:
                dh = halves(pm.dense_elem)
                rate = (U[ridx, :] @ ca.DM(pm.dense_elem_rows_d).T) / ca.repmat(dh, len(ridx), 1)
                add(rate, np.repeat(r_lo, npts, 1), np.repeat(r_hi, npts, 1), rate_limits,
                    block=f"control rates {where}")
            if kin:
                if problem.speed_max_m_s is not None:
                    Vd = X[vel_idx, :] @ E.T
                    add(ca.sum1(Vd ** 2) / vs ** 2, -inf, (problem.speed_max_m_s / vs) ** 2,
                        "speed", power=2, block=f"|V| {where}")
                    add(Si.T @ E.T, 0.0, problem.speed_max_m_s / vs, "speed",
                        block=f"lifted s {where}")
                # The speed's true derivatives between nodes, from the velocity
                # polynomials, with the division by |V| multiplied out (speed_rows); the
                # lifted s, a, J equal |V| and its derivatives only at the nodes.
                Vt = X[vel_idx, :]
                dh = halves(pm.dense_elem)
                speed_rows(Vt @ E.T, (Vt @ ca.DM(pm.dense_deriv).T) / ca.repmat(dh, 3, 1),
                           (Vt @ ca.DM(pm.dense_deriv2).T) / ca.repmat(dh ** 2, 3, 1),
                           pm.dense_fraction, where,
                           (Ai.T @ E.T, Ji.T @ ca.DM(pm.dense_elem_rows).T))
            obstacle_rows(X[0:3, :] @ E.T, where)
            if problem.point_at_ned_m is not None:
                # the heading within the band of the line of sight (planner.pointing)
                cross, dot, range2 = pointing.line_of_sight_rows(
                    X[0, :] @ E.T, X[1, :] @ E.T, X[ipsi, :] @ E.T, problem.point_at_ned_m)
                band = math.sin(pointing.POINTING_BAND_RAD) ** 2
                add((cross ** 2 - band * range2) / los_sc ** 2, -inf, 0.0,
                    block=f"pointing band {where}")
                add(dot / los_sc, 0.0, inf, block=f"pointing ahead {where}")

        def obstacle_rows(P: Any, where: str, near: Sequence[np.ndarray] | None = None
                          ) -> None:
            """Every obstacle's row at the columns of ``P`` (``near``: obstacle i's at
            the columns ``near[i]`` only)."""
            for i, ob in enumerate(problem.obstacles):
                Pi = P if near is None else P[:, near[i].tolist()]
                add(ob.clearance_row([Pi[0, :], Pi[1, :], Pi[2, :]], problem.margin_m(ob),
                                     OBSTACLE_PAD_M), 0.0, inf,
                    block=f"obstacle clearance {where}")

        if method.node_speed_rows and kin:
            # the speed rows at the element rows themselves (each element's own
            # derivatives, so both sides of a joint), but the two hover ends
            Vt = X[vel_idx, :]
            rest_rows = {r for e in (e_ for e_, wp in zip(joints, problem.waypoints, strict=True)
                                     if wp.kind == "stop")
                         for r in (int(mm.row_start[e]) - 1, int(mm.row_start[e]))}
            rows = [r for r in range(1, nr - 1) if r not in rest_rows]
            hr = half[rows]
            d1 = mm.colloc[rows]
            d2 = (mm.block_d @ mm.colloc)[rows]
            speed_rows(Vt[:, list(mm.row_node[rows])],
                       (Vt @ ca.DM(d1).T) / ca.repmat(hr, 3, 1),
                       (Vt @ ca.DM(d2).T) / ca.repmat(hr ** 2, 3, 1),
                       mm.node_fraction[mm.row_node[rows]], "at element nodes")
        if problem.obstacles:
            # at the nodes, and (a curved path cuts the chord between check points) at
            # OBSTACLE_POINTS per node interval where the guess passes within
            # OBSTACLE_NEAR_M (+ 5 % of the hop) of the obstacle's margin. In a field of
            # 20 (tests/planner/test_obstacle_field.py, 10 x 5) the rows everywhere were
            # 16,700, 0.3 s per IPOPT iteration (the point mass without obstacles: 0.05)
            # and CasADi's nlpsol took 13.3 s CPU to build; near, 3,100 and 2.3 s, and
            # the plan strayed at most 0.46 m from the guess at the same share of t_f. A
            # far row the plan needs after all is the dense check's to find and the
            # exchange's to add (at its check points every obstacle has its row).
            grid = interior_interpolation(mm, OBSTACLE_POINTS)
            near_m = OBSTACLE_NEAR_M + 0.05 * problem.distance_m
            at = (grid @ guess.states[0:3, :].T)
            nodes = np.arange(nn)
            near = [np.concatenate([nodes, nn + np.flatnonzero(
                ob.distance_m(at) - problem.margin_m(ob) <= near_m)])
                for ob in problem.obstacles]
            obstacle_rows(ca.horzcat(X[0:3, :], X[0:3, :] @ ca.DM(grid).T), "on the grid",
                          near)
        if problem.point_at_ned_m is not None:
            # the nose on the target at every node but the pinned hovers (trims that
            # face it already: problem.hover_to_hover, pin_waypoints)
            ipsi = model.state_names.index("psi")
            los_sc = max(1.0, problem.distance_m)
            pinned = {0, nn - 1} | {n for n, wp in zip(wp_nodes, problem.waypoints,
                                                       strict=True) if wp.kind == "stop"}
            free = [n for n in range(nn) if n not in pinned]
            cross, dot, _ = pointing.line_of_sight_rows(X[0, free], X[1, free], X[ipsi, free],
                                                        problem.point_at_ned_m)
            add(cross / los_sc, 0.0, 0.0, block="pointing at nodes")
            add(dot / los_sc, 0.0, inf, block="pointing ahead at nodes")
        between(mm, "between nodes")

        # ---- waypoints (pins in pin_waypoints): a gate's disc or ball and crossing
        # direction at its joint node; at a stop, |V''| <= J_max either side (J at a
        # hover, as at the ends, where the dense rows cannot see it)
        for wp, e, node in zip(problem.waypoints, joints, wp_nodes, strict=True):
            if wp.kind == "gate":
                assert wp.radius_m is not None
                off = X[0:3, node] - ca.DM(list(wp.position_ned_m))
                add(ca.sumsqr(off) / wp.radius_m ** 2, -inf, GATE_PLAN_SHARE ** 2,
                    block="gate radius")
                n_hat = wp.unit_normal
                if n_hat is not None:
                    # the position's rate arriving at the node (any model's NED velocity)
                    r_in = int(mm.row_start[e]) - 1
                    vel_ned = (X[0:3, :] @ ca.DM(mm.colloc[r_in])) / half[r_in]
                    add(ca.dot(ca.DM(n_hat), off) / wp.radius_m, 0.0, 0.0,
                        block="gate plane")
                    add(ca.dot(ca.DM(n_hat), vel_ned) / vs, GATE_NORMAL_SPEED_M_S / vs, inf,
                        block="gate crossing direction")
            elif wp.kind == "stop" and method.transcription == "galerkin":
                # the two legs' rows at the hover apart (assembled, they are summed and
                # one leg's defect offsets the other's: open loop across a dwell the
                # point mass drifted 55 cm), as at the two ends: the right element's
                # own row (its collocation row; the left's is the sum less it)
                r = int(mm.row_start[e])
                add(Xi @ ca.DM(mm.colloc[r]) - F[:, r] * half[r] * inv_sx, 0.0, 0.0,
                    block="dynamics at stops, each leg's own")
            if wp.kind == "stop" and kin and problem.jerk_max_m_s3 is not None:
                sides = [int(mm.row_start[e]) - 1, int(mm.row_start[e])]
                dV = (X[vel_idx, :] @ colloc.T) / ca.repmat(half, 3, 1)
                ddV = (dV @ ca.DM(mm.block_d).T) / ca.repmat(half, 3, 1)
                add(ca.sum1(ddV[:, sides] ** 2) / j_sc ** 2, 0.0,
                    (problem.jerk_max_m_s3 / j_sc) ** 2, "J", power=2, block="J at stops")

        # c1_states and control-slope rows after these, so that the NLP without them is
        # a prefix of this one: solve.solve starts from its optimum, multipliers and all
        # row groups, each with its own derivatives (planner.stages.ipopt_functions):
        # the rows the C0 pass has, the C1 rows, then one group per exchange round
        self.c0_rows = self._row_count()
        self.row_groups: list[Any] = []  # MX rows per group (_close_group)
        self._closed_entries = 0
        self._close_group()
        if method.transcription == "galerkin" and mesh.segments > 1 and c1_extra:
            add(joint_jumps(Xi[c1_extra, :]), 0.0, 0.0, block="c1_states at joints")
        if method.c1_controls and continuous and left:
            dU = Ui @ ca.DM(mm.block_d).T  # controls live on element rows: block d
            add(dU[:, left] / ca.repmat(half[left], nu, 1)
                - dU[:, right] / ca.repmat(half[right], nu, 1), 0.0, 0.0,
                block="control slopes continuous at joints")
        self._n_before = self._row_count()
        self._close_group()
        self._objective = tf / st + kink
        self.w = w

        # the exchange rounds' check points last, one set after the other, so that a
        # round's NLP extends the last one's and starts from its multipliers
        def round_rows(r: int, pts: Sequence[FloatArray]) -> None:
            inner = [np.asarray(p)[np.abs(np.asarray(p)) < 1.0] for p in pts]
            at_ends = [np.asarray(p)[np.abs(np.asarray(p)) >= 1.0] for p in pts]
            at_ends = [t[~np.isin(np.sign(t), rest_sides(problem, joints, e))]
                       for e, t in enumerate(at_ends)]  # |V| = 0 at a stop: no a, J rows
            between(mesh_matrices(mesh.segments, mesh.element_degrees, 0, fractions, inner),
                    f"at check points (round {r + 1})")
            if kin and any(e.size for e in at_ends):
                # an element's own end node (tau = +-1): its nodes hold every box and
                # obstacle already, but not the speed's a and J from this element's
                # derivatives (each side of a joint has its own)
                pm = mesh_matrices(mesh.segments, mesh.element_degrees, 0, fractions, at_ends)
                Vt = X[vel_idx, :]
                dh = halves(pm.dense_elem)
                speed_rows(Vt @ ca.DM(pm.dense).T,
                           (Vt @ ca.DM(pm.dense_deriv).T) / ca.repmat(dh, 3, 1),
                           (Vt @ ca.DM(pm.dense_deriv2).T) / ca.repmat(dh ** 2, 3, 1),
                           pm.dense_fraction, f"at element ends (round {r + 1})")

        self._round_rows = round_rows
        self.checks: list[Sequence[FloatArray]] = []
        for pts in checks:
            self.checks.append(pts)
            round_rows(len(self.checks) - 1, pts)
            self._close_group()
        self.lbw, self.ubw = np.concatenate(lbw), np.concatenate(ubw)
        self.w0 = np.clip(np.concatenate(w0), self.lbw, self.ubw)
        # planner.stages.ipopt_functions: each row group's SX form and derivatives, made
        # once and shared with the extended transcriptions of later exchange rounds
        self.group_functions: dict[int, Any] = {}
        self._finish()
        self.sizes = (nx, nu, nz, nn, nr)

    def _row_count(self) -> int:
        return sum(int(e.shape[0]) for e in self._g)

    def _close_group(self) -> None:
        """The rows added since the last group closed, as one group (MX)."""
        parts = self._g[self._closed_entries:]
        self.row_groups.append(ca.vertcat(*parts) if parts else ca.MX(0, 1))
        self._closed_entries = len(self._g)

    def _finish(self) -> None:
        """The NLPs, their row bounds and masks from the rows and groups."""
        n_all = self._row_count()
        self.c0_mask = np.ones(n_all, dtype=bool)
        self.c0_mask[self.c0_rows:self._n_before] = False  # the C1 rows
        self.check_rows = n_all - self._n_before
        groups = list(range(len(self.row_groups)))
        # which groups each NLP is (planner.stages.ipopt_functions)
        self.nlp_c0 = {"x": self.w, "f": self._objective,
                       "g": ca.vertcat(*[self.row_groups[i] for i in groups if i != 1])}
        self.nlp = {"x": self.w, "f": self._objective,
                    "g": ca.vertcat(*self.row_groups)}
        self.nlp_groups = {id(self.nlp_c0): [i for i in groups if i != 1],
                           id(self.nlp): groups}
        exprs = [d for (_, _, _, d, _) in self.limit_rows if d is not None]
        self._limit_row_derivatives = ca.Function(
            "limit_row_derivatives", [self.w],
            [ca.vertcat(*exprs) if exprs else ca.MX(0, 1)])
        self.solver_functions: dict[int, Any] = {}
        self.lbg, self.ubg = np.concatenate(self._lbg), np.concatenate(self._ubg)

    def extended(self, points: Sequence[FloatArray]) -> Transcription:
        """This NLP with one more exchange round's check points (tau per element): its
        rows and their derivatives are shared, only the new round's are made."""
        new = copy.copy(self)
        new._g, new._lbg, new._ubg = list(self._g), list(self._lbg), list(self._ubg)
        new.row_blocks, new.limit_rows = list(self.row_blocks), list(self.limit_rows)
        new.row_groups = list(self.row_groups)
        new.checks = [*self.checks, points]
        self._sink[0] = new
        try:
            self._round_rows(len(new.checks) - 1, points)
        finally:
            self._sink[0] = self
        new._close_group()
        new._finish()
        return new

    @staticmethod
    def _box(lohi: list[tuple[float, float]], scale: FloatArray, nn: int,
             start: FloatArray | None, goal: FloatArray | None) -> tuple[FloatArray, FloatArray]:
        lo = np.repeat(np.array([b[0] for b in lohi])[:, None], nn, 1) / scale[:, None]
        hi = np.repeat(np.array([b[1] for b in lohi])[:, None], nn, 1) / scale[:, None]
        if start is not None:
            lo[:, 0] = hi[:, 0] = np.asarray(start) / scale
        if goal is not None:
            lo[:, -1] = hi[:, -1] = np.asarray(goal) / scale
        return lo, hi

    def limit_sensitivity_s(self, w_opt: Any, lam_x: Any, lam_g: Any) -> dict[str, float]:
        """d t_f / d ln(limit) at an optimum, in seconds, for each speed, a, J and
        control-rate limit: what t_f gains per unit relative change of that limit
        (x 0.01 for 1 %; negative: more of the limit saves time), first order, from the
        solver's multipliers. With L = f + lam_x'w + lam_g'g (CasADi's signs) and each
        limit row lo(s) <= g(w, s) <= hi(s): d f* / d s = sum lam_i (dg_i/ds - db_i/ds),
        b_i the bound the row is active at. The objective is t_f / st plus the joints'
        kink price; it is reported in seconds of t_f."""
        lg = np.asarray(lam_g, dtype=float).reshape(-1)
        lx = np.asarray(lam_x, dtype=float).reshape(-1)
        dg = np.asarray(self._limit_row_derivatives(np.asarray(w_opt, float).reshape(-1)),
                        dtype=float).reshape(-1)
        out: dict[str, float] = {}
        o = 0
        for name, start, n, d_expr, power in self.limit_rows:
            lam = lg[start:start + n]
            bound = np.where(lam > 0, self.ubg[start:start + n], self.lbg[start:start + n])
            bound = np.where(np.isfinite(bound), bound, 0.0)
            d_row: Any = 0.0
            if d_expr is not None:
                d_row = dg[o:o + n]
                o += n
            share = lam * (d_row - power * bound)
            names = [name] if isinstance(name, str) else name
            for i, nm in enumerate(names):
                out[nm] = out.get(nm, 0.0) + float(np.sum(share[i::len(names)]))
        for name, sl in self.limit_boxes:
            lam = lx[sl]
            bound = np.where(lam > 0, self.ubw[sl], self.lbw[sl])
            out[name] = out.get(name, 0.0) - float(np.sum(lam * bound))
        return {k: v * self.st for k, v in out.items()}

    def encode(self, states: FloatArray, control_rows: FloatArray, algebraic: FloatArray,
               durations_s: FloatArray) -> FloatArray:
        """The scaled solution vector of node values (decode's inverse), clipped to the box.

        The lifted unknowns are made consistent with the states: s = |V| at the nodes, a
        and J the derivatives of s and a along each element (a node's a the mean of the
        element rows that meet there), and V'' at the hover ends when they are lifted.
        """
        _, _, nz, nn, _ = self.sizes
        mm, K = self.mm, self.mm.fractions.size
        h = np.asarray(durations_s, dtype=float)
        parts = [(states / self.sx[:, None]).ravel(order="F"),
                 (control_rows / self.su[:, None]).ravel(order="F"),
                 (algebraic / self.sz[:, None]).ravel(order="F") if nz else np.zeros(0),
                 h * K / self.st]
        if self.kinematic:
            vs, a_sc, j_sc = self.kin_scales
            rows_h = 0.5 * h[mm.row_elem]
            speed = np.linalg.norm(states[self.velocity_rows, :], axis=0)
            speed[[0, -1]] = 0.0
            per_row = (mm.colloc @ speed) / rows_h
            accel = (np.bincount(mm.row_node, per_row, nn)
                     / np.bincount(mm.row_node, minlength=nn))
            jerk_rows = (mm.colloc @ accel) / rows_h
            parts += [speed / vs, accel / a_sc, jerk_rows / j_sc]
            if self.end_jerk_lifted:
                ends = end_second_derivative(mm, states[self.velocity_rows, :], h)
                parts.append((ends / j_sc).ravel(order="F"))
        w = np.concatenate(parts)
        if w.size != self.lbw.size:
            raise ValueError(f"encode built {w.size} values for {self.lbw.size} unknowns")
        return np.clip(w, self.lbw, self.ubw)

    def decode(self, wopt: Any) -> dict[str, Any]:
        """Node values (unscaled) from a solution vector."""
        nx, nu, nz, nn, nr = self.sizes
        v = np.asarray(wopt, dtype=float).reshape(-1)
        o = 0
        X = v[o:o + nx * nn].reshape((nx, nn), order="F") * self.sx[:, None]
        o += nx * nn
        U = v[o:o + nu * nr].reshape((nu, nr), order="F") * self.su[:, None]
        o += nu * nr
        Z = v[o:o + nz * nr].reshape((nz, nr), order="F") * (self.sz[:, None] if nz else 1)
        o += nz * nr
        K = self.mm.fractions.size
        h = v[o:o + K] * self.st / K
        o += K
        out: dict[str, Any] = {"states": X, "control_rows": U, "algebraic": Z,
                               "tf_s": float(np.sum(h)), "durations_s": h}
        if self.kinematic:
            vs, a_sc, j_sc = self.kin_scales
            out["speed"] = v[o:o + nn] * vs
            out["accel"] = v[o + nn:o + 2 * nn] * a_sc
            out["jerk_rows"] = v[o + 2 * nn:o + 2 * nn + nr] * j_sc
        return out
