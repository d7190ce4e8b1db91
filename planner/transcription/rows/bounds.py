"""The box bounds between the nodes (the nodes hold theirs as the unknowns' boxes) and
the control rates, from d on each element, at the nodes and between them."""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from planner.models.base import FloatArray
from planner.transcription.mesh import MeshMatrices
from planner.transcription.rows.base import RowBlock, RowContext, rows


@dataclass(frozen=True)
class RateLimits:
    """The controls with a rate bound: their indices, limits' names, bounds (n, 1)."""

    controls: list[int]
    names: list[str]  # cycled down each column (limit_sensitivity_s)
    lower: FloatArray
    upper: FloatArray


def rate_limits(ctx: RowContext) -> RateLimits | None:
    problem, names = ctx.problem, ctx.problem.model.control_names
    rated = [n for n in names if n in problem.control_rate_bounds]
    if not rated:
        return None
    return RateLimits([names.index(n) for n in rated], [f"d({n})/dt" for n in rated],
                      np.array([problem.control_rate_bounds[n][0] for n in rated])[:, None],
                      np.array([problem.control_rate_bounds[n][1] for n in rated])[:, None])


def control_rates_at_nodes(ctx: RowContext) -> list[RowBlock]:
    """Each bounded control's rate at every element row (controls live on element rows:
    block d)."""
    lim = rate_limits(ctx)
    if lim is None:
        return []
    nr = ctx.layout.n_rows
    rate = (ctx.u.U[lim.controls, :] @ ca.DM(ctx.mm.block_d).T) \
        / ca.repmat(ctx.half, len(lim.controls), 1)
    return [rows(rate, np.repeat(lim.lower, nr, 1), np.repeat(lim.upper, nr, 1), lim.names,
                 block="control rates at nodes")]


def boxes_at(ctx: RowContext, pm: MeshMatrices, where: str) -> list[RowBlock]:
    """Every finite state and control box at the check points of ``pm``."""
    u, sc = ctx.u, ctx.layout.scales
    E = ca.DM(pm.dense)
    npts = pm.dense.shape[0]
    out = []
    xb = [i for i, (lo_, hi_) in enumerate(ctx.state_box)
          if math.isfinite(lo_) or math.isfinite(hi_)]
    if xb:
        lo = np.array([ctx.state_box[i][0] for i in xb]) / sc.states[xb]
        hi = np.array([ctx.state_box[i][1] for i in xb]) / sc.states[xb]
        out.append(rows(u.Xi[xb, :] @ E.T, np.repeat(lo[:, None], npts, 1),
                        np.repeat(hi[:, None], npts, 1), block=f"state boxes {where}"))
    ub = [i for i, (lo_, hi_) in enumerate(ctx.control_box)
          if math.isfinite(lo_) or math.isfinite(hi_)]
    if ub:
        lo = np.array([ctx.control_box[i][0] for i in ub]) / sc.controls[ub]
        hi = np.array([ctx.control_box[i][1] for i in ub]) / sc.controls[ub]
        out.append(rows(u.Ui[ub, :] @ ca.DM(pm.dense_elem_rows).T,
                        np.repeat(lo[:, None], npts, 1), np.repeat(hi[:, None], npts, 1),
                        block=f"control boxes {where}"))
    return out


def control_rates_at(ctx: RowContext, pm: MeshMatrices, where: str) -> list[RowBlock]:
    """Each bounded control's rate at the check points of ``pm``."""
    lim = rate_limits(ctx)
    if lim is None:
        return []
    npts = pm.dense.shape[0]
    dh = ctx.u.halves(pm.dense_elem)
    rate = (ctx.u.U[lim.controls, :] @ ca.DM(pm.dense_elem_rows_d).T) \
        / ca.repmat(dh, len(lim.controls), 1)
    return [rows(rate, np.repeat(lim.lower, npts, 1), np.repeat(lim.upper, npts, 1),
                 lim.names, block=f"control rates {where}")]
