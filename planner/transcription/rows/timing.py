"""The rows on time: the cap on t_f, and the element durations' split of it."""

from __future__ import annotations

import math

import casadi as ca

from planner.transcription.rows.base import RowBlock, RowContext, rows


def tf_cap(ctx: RowContext) -> list[RowBlock]:
    """t_f <= tf_max_s as a row only where it may bind (the guess above a quarter of
    it): the inactive row changed IPOPT's path enough that paper-1's 16 x 5 no longer
    converged (2026-12-22); planner.solve checks every plan against it."""
    problem, st = ctx.problem, ctx.layout.scales.time_s
    if not ctx.guess.tf_s > 0.25 * problem.tf_max_s:
        return []
    return [rows(ctx.u.tf / st, -math.inf, problem.tf_max_s / st, block="t_f <= tf_max_s")]


def fixed_split(ctx: RowContext) -> RowBlock:
    """h_k - frac_k t_f, free: the fixed-joint mode makes them equalities by the solve's
    bounds (Transcription.fix_slice)."""
    K, Hi = ctx.layout.n_elements, ctx.u.Hi
    return rows(Hi - ca.DM(K * ctx.mm.fractions) * ca.sum1(Hi) / K, -math.inf, math.inf,
                block="fixed-joint split")
