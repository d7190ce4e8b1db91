"""The rows at the element joints: derivatives continuous (C1) and controls equal either
side, and the objective's price on the position derivatives' jumps."""

from __future__ import annotations

from typing import Any

import casadi as ca

from planner.problem import Method, PlanningInputError, Problem
from planner.transcription.rows.base import RowBlock, RowContext, rows


def c1_state_indices(problem: Problem, method: Method) -> list[int]:
    """States whose derivative is continuous at joints: the velocities and c1_states."""
    names = problem.model.state_names
    unknown = [n for n in method.c1_states if n not in names]
    if unknown:
        raise PlanningInputError(f"c1_states: {', '.join(unknown)} not a state of "
                                 f"{problem.model.name}; expected some of {', '.join(names)}")
    c1 = [names.index(n) for n in problem.velocity_names]
    return c1 + [names.index(n) for n in method.c1_states if names.index(n) not in c1]


def continuous_controls(problem: Problem, method: Method) -> bool:
    """Whether the controls are equal either side of a joint: the method's, else where
    their rates are bounded."""
    continuous = (method.continuous_controls if method.continuous_controls is not None
                  else bool(problem.control_rate_bounds))
    if method.c1_controls and not continuous:
        raise PlanningInputError("c1_controls needs continuous controls: bound their "
                                 "rates (control_rate_bounds) or drop c1_controls")
    return continuous


def _joint_jumps(ctx: RowContext, Y: Any) -> Any:
    """d/dt of the rows of Y (node values) at each joint: left minus right."""
    left, right, half = ctx.left, ctx.right, ctx.half
    dY = Y @ ctx.colloc.T
    return dY[:, left] / ca.repmat(half[left], Y.shape[0], 1) \
        - dY[:, right] / ca.repmat(half[right], Y.shape[0], 1)


def _c1_applies(ctx: RowContext) -> bool:
    """C1 rows are the Galerkin form's, on more than one element (the package's doc)."""
    return ctx.method.transcription == "galerkin" and ctx.mm.fractions.size > 1


def velocity_c1(ctx: RowContext, c1: list[int]) -> list[RowBlock]:
    """The velocities' derivative continuous across element joints."""
    if not _c1_applies(ctx):
        return []
    nv = len(ctx.problem.velocity_names)
    return [rows(_joint_jumps(ctx, ctx.u.Xi[c1[:nv], :]), 0.0, 0.0,
                 block="velocity C1 at joints")]


def kink_price(ctx: RowContext) -> Any:
    """The objective's term on the joints' position-derivative jumps (m/s)."""
    if not (_c1_applies(ctx) and ctx.method.kink_weight > 0):
        return ca.DM(0.0)
    # The assembled Galerkin rows leave position derivatives free to jump at the joints
    # (README, Planner): a small quadratic price on the jumps (m/s) picks, among
    # nearly-equal-time plans, the one that does not zig-zag.
    return ctx.method.kink_weight * ca.sum2(ca.sum1(_joint_jumps(ctx, ctx.u.X[0:3, :]) ** 2))


def c1_state_rows(ctx: RowContext, c1: list[int]) -> list[RowBlock]:
    """The c1_states' derivative continuous across joints (the velocities' are
    :func:`velocity_c1`'s); these go after the C0 rows (planner.solve's C0 stage)."""
    nv = len(ctx.problem.velocity_names)
    extra = c1[nv:]
    if not (_c1_applies(ctx) and extra):
        return []
    return [rows(_joint_jumps(ctx, ctx.u.Xi[extra, :]), 0.0, 0.0, block="c1_states at joints")]


def controls_equal(ctx: RowContext) -> list[RowBlock]:
    """The controls equal either side of each joint, when continuous."""
    left, right = ctx.left, ctx.right
    if not (ctx.continuous_controls and left):
        return []
    return [rows(ctx.u.Ui[:, left] - ctx.u.Ui[:, right], 0.0, 0.0,
                 block="controls continuous at joints")]


def control_slopes(ctx: RowContext) -> list[RowBlock]:
    """The controls' slopes equal either side of each joint (c1_controls)."""
    left, right, half = ctx.left, ctx.right, ctx.half
    if not (ctx.method.c1_controls and ctx.continuous_controls and left):
        return []
    nu = ctx.layout.n_controls
    dU = ctx.u.Ui @ ca.DM(ctx.mm.block_d).T  # controls live on element rows: block d
    return [rows(dU[:, left] / ca.repmat(half[left], nu, 1)
                 - dU[:, right] / ca.repmat(half[right], nu, 1), 0.0, 0.0,
                 block="control slopes continuous at joints")]
