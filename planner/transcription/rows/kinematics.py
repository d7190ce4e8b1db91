"""The rows of the |V|, a and J limits: the lifted s, a, J at the nodes, the speed's
true a and J from the velocity polynomials at check points, J at the hover ends (the
package's doc, Kinematics and Between nodes)."""

from __future__ import annotations

import math
from typing import Any

import casadi as ca
import numpy as np

from planner.models.base import FloatArray
from planner.transcription.mesh import MeshMatrices
from planner.transcription.rows.base import RowBlock, RowContext, rows


def velocity_second_derivative(ctx: RowContext) -> Any:
    """V'' at every element row from the element's own polynomial (3, R)."""
    half, colloc = ctx.half, ctx.colloc
    dV = (ctx.u.X[ctx.velocity_rows, :] @ colloc.T) / ca.repmat(half, 3, 1)
    return (dV @ ca.DM(ctx.mm.block_d).T) / ca.repmat(half, 3, 1)


def lifted_at_nodes(ctx: RowContext) -> list[RowBlock]:
    """s = |V| at the nodes (not at hovers, where the box pins s = 0), s' = a and a' = J
    on every element, and J at the hover ends."""
    if not ctx.layout.kinematic:
        return []
    problem, mm, u, kin, half, colloc = ctx.problem, ctx.mm, ctx.u, ctx.kin, ctx.half, ctx.colloc
    vs, a_sc, j_sc = ctx.kin_scales
    nn, nr = ctx.layout.n_nodes, ctx.layout.n_rows
    V = u.X[ctx.velocity_rows, :]
    interior = [i for i in range(1, nn - 1) if i not in ctx.stop_nodes]
    out = [rows((kin.S[interior].T ** 2 - ca.sum1(V[:, interior] ** 2)) / vs ** 2, 0.0, 0.0,
                block="s = |V| at nodes"),
           rows((kin.S.T @ colloc.T - half * kin.A[list(mm.row_node)].T) / vs, 0.0, 0.0,
                block="s' = a at nodes"),
           rows((kin.A.T @ colloc.T - half * kin.J.T) / a_sc, 0.0, 0.0,
                block="a' = J at nodes")]
    if problem.jerk_max_m_s3 is None:
        return out
    # A bounded jerk keeps the acceleration continuous, so it is zero where the hover
    # before the start and after the goal leaves it. The Galerkin and collocation forms
    # impose V' = f(trim) = 0 there with their end rows, so J at a hover end is |V''|
    # (the limit of d2|V|/dt2 as |V| -> 0 with V' = 0), which the dense points cannot
    # see: bounded here.
    ends = [0, nr - 1]
    ddV = velocity_second_derivative(ctx)
    jmax2 = (problem.jerk_max_m_s3 / j_sc) ** 2
    if ctx.layout.end_jerk_lifted:
        # The row |V''|^2 itself has a Hessian ~degree^8 (3.9e6 at degree-5 end elements,
        # 7.6e8 at degree 10, planner.diagnostics) and IPOPT blew up on degree-10 ends;
        # through Y the polynomial part is linear and the quadratic one is |Y|^2,
        # Hessian 2.
        return [*out, rows(ddV[:, ends] / j_sc - u.Yi, 0.0, 0.0,
                           block="V'' = Y at the hover ends"),
                rows(ca.sum1(u.Yi ** 2), 0.0, jmax2, "J", power=2,
                     block="J at the hover ends")]
    return [*out, rows(ca.sum1(ddV[:, ends] ** 2) / j_sc ** 2, 0.0, jmax2, "J", power=2,
                       block="J at the hover ends")]


def speed_derivative_rows(ctx: RowContext, V: Any, dV: Any, ddV: Any, fraction: FloatArray,
                          where: str, lifted: tuple[Any, Any] | None = None
                          ) -> list[RowBlock]:
    """a and J of the speed from velocity polynomials (V, V', V'' at points at
    ``fraction`` of t_f), each within its limit, the division by |V| multiplied out
    (see :func:`at_check_points`); ``lifted``: the lifted a and J at the same points,
    bounded too, each ahead of its own rows."""
    problem, profile = ctx.problem, ctx.profile
    vs, a_sc, j_sc = ctx.kin_scales
    inf = math.inf
    Vn, An = V / vs, dV / a_sc
    qn = ca.sum1(Vn ** 2)
    speed_g = profile.sample(fraction * profile.duration_s)[1]
    qg = ca.DM(np.maximum(np.abs(speed_g) / vs, 1e-3) ** 2).T
    pn = ca.sum1(Vn * An)
    out = []
    if problem.accel_max_m_s2 is not None:
        amax = problem.accel_max_m_s2 / a_sc
        if lifted is not None:
            out.append(rows(lifted[0], -amax, amax, "a", block=f"lifted a {where}"))
        root_q = ca.sqrt(qn)
        out += [rows((pn - amax * root_q) / ca.sqrt(qg), -inf, 0.0, "a",
                     -amax * root_q / ca.sqrt(qg), block=f"a <= amax {where}"),
                rows((pn + amax * root_q) / ca.sqrt(qg), 0.0, inf, "a",
                     amax * root_q / ca.sqrt(qg), block=f"a >= -amax {where}")]
    if problem.jerk_max_m_s3 is not None:
        jmax = problem.jerk_max_m_s3 / j_sc
        if lifted is not None:
            out.append(rows(lifted[1], -jmax, jmax, "J", block=f"lifted J {where}"))
        Jn = ddV / j_sc
        c = a_sc ** 2 / (vs * j_sc)
        num = (c * ca.sum1(An ** 2) + ca.sum1(Vn * Jn)) * qn - c * pn ** 2
        q32 = qn * ca.sqrt(qn)
        out += [rows((num - jmax * q32) / qg ** 1.5, -inf, 0.0, "J",
                     -jmax * q32 / qg ** 1.5, block=f"J <= jmax {where}"),
                rows((num + jmax * q32) / qg ** 1.5, 0.0, inf, "J",
                     jmax * q32 / qg ** 1.5, block=f"J >= -jmax {where}")]
    return out


def at_element_nodes(ctx: RowContext) -> list[RowBlock]:
    """node_speed_rows: the speed rows at the element rows themselves (each element's own
    derivatives, so both sides of a joint), but the two hover ends and the stops."""
    if not (ctx.method.node_speed_rows and ctx.layout.kinematic):
        return []
    problem, mm, half = ctx.problem, ctx.mm, ctx.half
    nr = ctx.layout.n_rows
    Vt = ctx.u.X[ctx.velocity_rows, :]
    rest_rows = {r for e in (e_ for e_, wp in zip(ctx.joints, problem.waypoints, strict=True)
                             if wp.kind == "stop")
                 for r in (int(mm.row_start[e]) - 1, int(mm.row_start[e]))}
    at = [r for r in range(1, nr - 1) if r not in rest_rows]
    hr = half[at]
    d1 = mm.colloc[at]
    d2 = (mm.block_d @ mm.colloc)[at]
    return speed_derivative_rows(ctx, Vt[:, list(mm.row_node[at])],
                                 (Vt @ ca.DM(d1).T) / ca.repmat(hr, 3, 1),
                                 (Vt @ ca.DM(d2).T) / ca.repmat(hr ** 2, 3, 1),
                                 mm.node_fraction[mm.row_node[at]], "at element nodes")


def _speed_rows_at(ctx: RowContext, pm: MeshMatrices, where: str,
                   lifted: tuple[Any, Any] | None) -> list[RowBlock]:
    """:func:`speed_derivative_rows` at the check points of ``pm``."""
    Vt = ctx.u.X[ctx.velocity_rows, :]
    dh = ctx.u.halves(pm.dense_elem)
    return speed_derivative_rows(
        ctx, Vt @ ca.DM(pm.dense).T, (Vt @ ca.DM(pm.dense_deriv).T) / ca.repmat(dh, 3, 1),
        (Vt @ ca.DM(pm.dense_deriv2).T) / ca.repmat(dh ** 2, 3, 1), pm.dense_fraction, where,
        lifted)


def at_check_points(ctx: RowContext, pm: MeshMatrices, where: str) -> list[RowBlock]:
    """|V| and the lifted s within the speed limit at the check points of ``pm``, then the
    speed's true derivatives there, from the velocity polynomials, with the division by
    |V| multiplied out; the lifted s, a, J equal |V| and its derivatives only at the
    nodes."""
    if not ctx.layout.kinematic:
        return []
    problem, u, kin = ctx.problem, ctx.u, ctx.kin
    vs = ctx.kin_scales[0]
    E = ca.DM(pm.dense)
    out = []
    if problem.speed_max_m_s is not None:
        Vd = u.X[ctx.velocity_rows, :] @ E.T
        out += [rows(ca.sum1(Vd ** 2) / vs ** 2, -math.inf, (problem.speed_max_m_s / vs) ** 2,
                     "speed", power=2, block=f"|V| {where}"),
                rows(kin.Si.T @ E.T, 0.0, problem.speed_max_m_s / vs, "speed",
                     block=f"lifted s {where}")]
    return [*out, *_speed_rows_at(ctx, pm, where,
                                  (kin.Ai.T @ E.T, kin.Ji.T @ ca.DM(pm.dense_elem_rows).T))]


def at_element_ends(ctx: RowContext, pm: MeshMatrices, where: str) -> list[RowBlock]:
    """The speed's a and J rows at an element's own end nodes (tau = +-1, the points of
    ``pm``): its nodes hold every box and obstacle already, but not these from this
    element's derivatives (each side of a joint has its own)."""
    if not ctx.layout.kinematic:
        return []
    return _speed_rows_at(ctx, pm, where, None)
