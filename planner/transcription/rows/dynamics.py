"""The dynamics rows, multiplied through by t_f / 2 rather than divided (the package's
doc: Galerkin or collocation), and the algebraic unknowns' residuals."""

from __future__ import annotations

from typing import Any

import casadi as ca

from planner.models.base import ImplicitModel
from planner.problem import Problem
from planner.transcription.layout import Unknowns
from planner.transcription.mesh import MeshMatrices
from planner.transcription.rows.base import RowBlock, RowContext, rows


def at_element_rows(problem: Problem, smoothing_m_s: float, mm: MeshMatrices,
                    u: Unknowns) -> tuple[Any, Any]:
    """(f, algebraic residual) at every element row (nx x R, nz x R): the model at one
    node (SX), mapped over the rows."""
    model = problem.model
    wind = ca.DM(list(problem.wind_ned_m_s))
    nx, nu = len(model.state_names), len(model.control_names)
    xs, us = ca.SX.sym("x", nx), ca.SX.sym("u", nu)
    if isinstance(model, ImplicitModel) and model.algebraic_names:
        zs = ca.SX.sym("z", len(model.algebraic_names))
        fdot, res = model.f_implicit(xs, us, zs, wind, smoothing_m_s)
        node_fun = ca.Function("node", [xs, us, zs], [fdot, res])
    else:
        zs = ca.SX.sym("z", 0)
        node_fun = ca.Function("node", [xs, us, zs], [model.f(xs, us, wind, smoothing_m_s),
                                                      ca.SX(0, 1)])
    F, R = node_fun.map(mm.row_node.size)(u.X[:, list(mm.row_node)], u.U, u.Z)
    return F, R


def dynamics(ctx: RowContext) -> list[RowBlock]:
    """Galerkin: at each node, sum over its element rows of w_i (h_k / 2) f(x_i, u_i^k)
    against the assembled w_i d_ij; collocation: each element row's own."""
    mm, u, F, half = ctx.mm, ctx.u, ctx.f_rows, ctx.half
    nx, nn, nr = ctx.layout.n_states, ctx.layout.n_nodes, ctx.layout.n_rows
    inv_sx = ca.DM(1.0 / ctx.layout.scales.states)
    if ctx.method.transcription == "galerkin":
        dyn = u.Xi @ ca.DM(mm.galerkin).T - ((F * ca.repmat(half, nx, 1))
                                              @ ca.DM(mm.row_scatter_w).T) \
            * ca.repmat(inv_sx, 1, nn)
    else:
        dyn = u.Xi @ ca.DM(mm.colloc).T - (F * ca.repmat(half, nx, 1)) \
            * ca.repmat(inv_sx, 1, nr)
    return [rows(dyn, 0.0, 0.0, block="dynamics")]


def inflow(ctx: RowContext) -> list[RowBlock]:
    """The model's algebraic residuals (HeLion's inflow) at every element row."""
    if not ctx.layout.n_algebraic:
        return []
    return [rows(ctx.residual_rows, 0.0, 0.0, block="algebraic (inflow)")]
