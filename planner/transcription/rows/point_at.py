"""The nose on ``point_at_ned_m`` (planner.pointing): on the line of sight at the nodes,
within a band of it at the check points."""

from __future__ import annotations

import math

import casadi as ca

from planner import pointing
from planner.transcription.mesh import MeshMatrices
from planner.transcription.rows.base import RowBlock, RowContext, rows


def _los_scale_m(ctx: RowContext) -> float:
    """What the line-of-sight rows (m) are divided by."""
    return max(1.0, ctx.problem.distance_m)


def at_nodes(ctx: RowContext) -> list[RowBlock]:
    """On the line of sight, facing the target, at every node but the pinned hovers
    (trims that face it already: problem.hover_to_hover, pin_waypoints)."""
    problem, X = ctx.problem, ctx.u.X
    if problem.point_at_ned_m is None:
        return []
    nn = ctx.layout.n_nodes
    ipsi = problem.model.state_names.index("psi")
    los_sc = _los_scale_m(ctx)
    pinned = {0, nn - 1} | {n for n, wp in zip(ctx.waypoint_nodes, problem.waypoints,
                                               strict=True) if wp.kind == "stop"}
    free = [n for n in range(nn) if n not in pinned]
    cross, dot, _ = pointing.line_of_sight_rows(X[0, free], X[1, free], X[ipsi, free],
                                                problem.point_at_ned_m)
    return [rows(cross / los_sc, 0.0, 0.0, block="pointing at nodes"),
            rows(dot / los_sc, 0.0, math.inf, block="pointing ahead at nodes")]


def at_check_points(ctx: RowContext, pm: MeshMatrices, where: str) -> list[RowBlock]:
    """The heading within the band of the line of sight at the check points of ``pm``."""
    problem, X = ctx.problem, ctx.u.X
    if problem.point_at_ned_m is None:
        return []
    E = ca.DM(pm.dense)
    ipsi = problem.model.state_names.index("psi")
    los_sc = _los_scale_m(ctx)
    cross, dot, range2 = pointing.line_of_sight_rows(
        X[0, :] @ E.T, X[1, :] @ E.T, X[ipsi, :] @ E.T, problem.point_at_ned_m)
    band = math.sin(pointing.POINTING_BAND_RAD) ** 2
    return [rows((cross ** 2 - band * range2) / los_sc ** 2, -math.inf, 0.0,
                 block=f"pointing band {where}"),
            rows(dot / los_sc, 0.0, math.inf, block=f"pointing ahead {where}")]
