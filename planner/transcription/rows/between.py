"""Every bound between the nodes, at check points: ``dense_points`` equally spaced in each
node interval from the start, then one set per round of the bound exchange
(planner/solve.py), each set's rows after all others."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from planner.models.base import FloatArray
from planner.problem import Problem
from planner.transcription.mesh import MeshMatrices
from planner.transcription.rows import bounds, kinematics, obstacles, point_at
from planner.transcription.rows.base import RowBlock, RowContext


def rest_sides(problem: Problem, joints: Sequence[int], element: int) -> list[float]:
    """The ends (tau -1, +1) of ``element`` that are a stop's joint."""
    out = []
    for wp, e in zip(problem.waypoints, joints, strict=True):
        if wp.kind == "stop":
            out += [1.0] if element == e - 1 else [-1.0] if element == e else []
    return out


def at_check_points(ctx: RowContext, pm: MeshMatrices, where: str) -> list[RowBlock]:
    """Every bound at the check points of ``pm`` (its dense matrices): boxes, control
    rates, the speed's limits, obstacles, pointing."""
    if pm.dense.shape[0] == 0:
        return []
    return [*bounds.boxes_at(ctx, pm, where), *bounds.control_rates_at(ctx, pm, where),
            *kinematics.at_check_points(ctx, pm, where),
            *obstacles.at_check_points(ctx, pm, where),
            *point_at.at_check_points(ctx, pm, where)]


def exchange_round(ctx: RowContext, r: int, points: Sequence[FloatArray]) -> list[RowBlock]:
    """Round ``r``'s rows (0 the first) at ``points`` (tau per element): every bound inside
    the elements, and the speed's a and J at the element ends among them (|V| = 0 at a
    stop: none at a stop's joint)."""
    inner = [np.asarray(p)[np.abs(np.asarray(p)) < 1.0] for p in points]
    at_ends = [np.asarray(p)[np.abs(np.asarray(p)) >= 1.0] for p in points]
    at_ends = [t[~np.isin(np.sign(t), rest_sides(ctx.problem, ctx.joints, e))]
               for e, t in enumerate(at_ends)]
    out = at_check_points(ctx, ctx.at_points(inner), f"at check points (round {r + 1})")
    if ctx.layout.kinematic and any(e.size for e in at_ends):
        out += kinematics.at_element_ends(ctx, ctx.at_points(at_ends),
                                          f"at element ends (round {r + 1})")
    return out
