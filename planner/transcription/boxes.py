"""The unknowns' boxes: each name's bounds at every node or element row, the ends and
the waypoints pinned, the element durations, the lifted kinematics' limits."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np

from planner import pointing
from planner.models.base import FloatArray
from planner.problem import Problem
from planner.transcription.layout import Layout, Part
from planner.transcription.mesh import MeshMatrices


def box_per_name(bounds: Mapping[str, tuple[float, float]], names: Sequence[str]
                 ) -> list[tuple[float, float]]:
    """(lower, upper) for each of ``names`` in order; -inf/+inf where a name is free."""
    inf = math.inf
    return [(float(bounds.get(n, (-inf, inf))[0]), float(bounds.get(n, (-inf, inf))[1]))
            for n in names]


def node_boxes(lohi: list[tuple[float, float]], scale: FloatArray, columns: int,
               start: FloatArray | None, goal: FloatArray | None
               ) -> tuple[FloatArray, FloatArray]:
    """Scaled (lower, upper), names x ``columns``, the first and the last column pinned to
    ``start`` and ``goal`` where given."""
    lo = np.repeat(np.array([b[0] for b in lohi])[:, None], columns, 1) / scale[:, None]
    hi = np.repeat(np.array([b[1] for b in lohi])[:, None], columns, 1) / scale[:, None]
    if start is not None:
        lo[:, 0] = hi[:, 0] = np.asarray(start) / scale
    if goal is not None:
        lo[:, -1] = hi[:, -1] = np.asarray(goal) / scale
    return lo, hi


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


def variable_boxes(problem: Problem, layout: Layout, mm: MeshMatrices, guess_tf_s: float,
                   state_box: list[tuple[float, float]],
                   control_box: list[tuple[float, float]], joints: Sequence[int],
                   stop_nodes: Sequence[int]) -> tuple[FloatArray, FloatArray]:
    """(lbw, ubw): the boxes of every unknown, scaled, in the layout's order."""
    inf = math.inf
    sc = layout.scales
    nn, nr, nz, K = layout.n_nodes, layout.n_rows, layout.n_algebraic, layout.n_elements
    lbx, ubx = node_boxes(state_box, sc.states, nn, problem.start_state, problem.goal_state)
    lbu, ubu = node_boxes(control_box, sc.controls, nr, problem.start_control,
                          problem.goal_control)
    pin_waypoints(problem, mm, joints, (lbx, ubx, sc.states), (lbu, ubu, sc.controls))
    h_guess = guess_tf_s * mm.fractions
    lower: dict[Part, FloatArray] = {"states": lbx, "controls": lbu,
                                     "algebraic": np.full(nz * nr, -inf),
                                     "durations": 0.05 * h_guess * K / sc.time_s}
    # no cap from the guess: a slow problem takes what it needs, up to tf_max_s
    upper: dict[Part, FloatArray] = {"states": ubx, "controls": ubu,
                                     "algebraic": np.full(nz * nr, inf),
                                     "durations": np.full(K, problem.tf_max_s) * K / sc.time_s}
    if layout.kinematic:
        vs, a_sc, j_sc = sc.kinematic
        s_hi = np.full(nn, (problem.speed_max_m_s or inf) / vs)
        s_hi[[0, -1, *stop_nodes]] = 0.0  # hover ends and stops: |V| = 0
        amax = problem.accel_max_m_s2 or inf
        jmax = problem.jerk_max_m_s3 or inf
        lower["speed"], upper["speed"] = np.zeros(nn), s_hi
        lower["accel"], upper["accel"] = np.full(nn, -amax / a_sc), np.full(nn, amax / a_sc)
        lower["jerk_rows"] = np.full(nr, -jmax / j_sc)
        upper["jerk_rows"] = np.full(nr, jmax / j_sc)
    if layout.end_jerk_lifted:
        lower["end_second"], upper["end_second"] = np.full(6, -inf), np.full(6, inf)
    return layout.pack(lower), layout.pack(upper)


def limit_boxes(problem: Problem, layout: Layout) -> list[tuple[str, slice]]:
    """The unknowns whose box is a limit (the lifted speed, a, J), for
    limit_sensitivity_s: (limit, where in w)."""
    if not layout.kinematic:
        return []
    limits: tuple[tuple[str, Part, float | None], ...] = (
        ("speed", "speed", problem.speed_max_m_s), ("a", "accel", problem.accel_max_m_s2),
        ("J", "jerk_rows", problem.jerk_max_m_s3))
    return [(name, layout.slice(part)) for name, part, lim in limits if lim is not None]
