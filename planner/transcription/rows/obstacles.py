"""The obstacles' clearance rows: at the nodes, on a finer grid where the guess passes
near, and at the check points."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import casadi as ca
import numpy as np

from planner.problem import OBSTACLE_PAD_M
from planner.transcription.mesh import MeshMatrices, interior_interpolation
from planner.transcription.rows.base import RowBlock, RowContext, rows

OBSTACLE_POINTS = 15  # obstacle clearance check points per node interval
OBSTACLE_NEAR_M = 2.0  # ... where the guess passes this near (+ 5 % of the hop)


def clearance_rows(ctx: RowContext, P: Any, where: str,
                   near: Sequence[np.ndarray] | None = None) -> list[RowBlock]:
    """Every obstacle's row at the columns of ``P`` (positions, 3 x m; ``near``: obstacle
    i's at the columns ``near[i]`` only)."""
    problem = ctx.problem
    out = []
    for i, ob in enumerate(problem.obstacles):
        Pi = P if near is None else P[:, near[i].tolist()]
        out.append(rows(ob.clearance_row([Pi[0, :], Pi[1, :], Pi[2, :]], problem.margin_m(ob),
                                         OBSTACLE_PAD_M), 0.0, math.inf,
                        block=f"obstacle clearance {where}"))
    return out


def near_the_guess(ctx: RowContext) -> list[RowBlock]:
    """At the nodes, and (a curved path cuts the chord between check points) at
    OBSTACLE_POINTS per node interval where the guess passes within OBSTACLE_NEAR_M (+ 5 %
    of the hop) of the obstacle's margin. In a field of 20
    (tests/planner/test_obstacle_field.py, 10 x 5) the rows everywhere were 16,700, 0.3 s
    per IPOPT iteration (the point mass without obstacles: 0.05) and CasADi's nlpsol took
    13.3 s CPU to build; near, 3,100 and 2.3 s, and the plan strayed at most 0.46 m from
    the guess at the same share of t_f. A far row the plan needs after all is the dense
    check's to find and the exchange's to add (at its check points every obstacle has its
    row)."""
    problem, mm, X = ctx.problem, ctx.mm, ctx.u.X
    if not problem.obstacles:
        return []
    nn = ctx.layout.n_nodes
    grid = interior_interpolation(mm, OBSTACLE_POINTS)
    near_m = OBSTACLE_NEAR_M + 0.05 * problem.distance_m
    at = (grid @ ctx.guess.states[0:3, :].T)
    nodes = np.arange(nn)
    near = [np.concatenate([nodes, nn + np.flatnonzero(
        ob.distance_m(at) - problem.margin_m(ob) <= near_m)])
        for ob in problem.obstacles]
    return clearance_rows(ctx, ca.horzcat(X[0:3, :], X[0:3, :] @ ca.DM(grid).T), "on the grid",
                          near)


def at_check_points(ctx: RowContext, pm: MeshMatrices, where: str) -> list[RowBlock]:
    """Every obstacle's row at every check point of ``pm``."""
    return clearance_rows(ctx, ctx.u.X[0:3, :] @ ca.DM(pm.dense).T, where)
