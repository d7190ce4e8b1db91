"""The waypoints' rows (their pins are the unknowns' boxes: planner.transcription.boxes):
a gate's disc or ball and crossing direction at its joint node; at a stop, each leg's
own dynamics row and |V''| <= J_max either side (J at a hover, as at the ends, where the
dense rows cannot see it)."""

from __future__ import annotations

import math

import casadi as ca

from planner.problem import Waypoint
from planner.transcription.rows.base import RowBlock, RowContext, rows
from planner.transcription.rows.kinematics import velocity_second_derivative

GATE_NORMAL_SPEED_M_S = 0.1  # a gate with a normal is crossed at least this fast along it
# A gate is planned through the inner share of its radius, the rest left to the tracking
# error as an obstacle's margin is (a plan on the rim of a 0.5 m gate passes or misses
# in flight by the tracker's few centimetres, tests/gcs/test_mission_waypoints.py)
GATE_PLAN_SHARE = 0.5


def _gate(ctx: RowContext, wp: Waypoint, e: int, node: int) -> list[RowBlock]:
    """Within the inner share of the radius at the node; with a normal, in its plane and
    moving along it."""
    assert wp.radius_m is not None
    X, mm = ctx.u.X, ctx.mm
    vs = ctx.kin_scales[0]
    off = X[0:3, node] - ca.DM(list(wp.position_ned_m))
    out = [rows(ca.sumsqr(off) / wp.radius_m ** 2, -math.inf, GATE_PLAN_SHARE ** 2,
                block="gate radius")]
    n_hat = wp.unit_normal
    if n_hat is not None:
        # the position's rate arriving at the node (any model's NED velocity)
        r_in = int(mm.row_start[e]) - 1
        vel_ned = (X[0:3, :] @ ca.DM(mm.colloc[r_in])) / ctx.half[r_in]
        out += [rows(ca.dot(ca.DM(n_hat), off) / wp.radius_m, 0.0, 0.0, block="gate plane"),
                rows(ca.dot(ca.DM(n_hat), vel_ned) / vs, GATE_NORMAL_SPEED_M_S / vs,
                     math.inf, block="gate crossing direction")]
    return out


def _stop_dynamics(ctx: RowContext, e: int) -> RowBlock:
    """The two legs' rows at the hover apart (assembled, they are summed and one leg's
    defect offsets the other's: open loop across a dwell the point mass drifted 55 cm),
    as at the two ends: the right element's own row (its collocation row; the left's is
    the sum less it)."""
    mm, half = ctx.mm, ctx.half
    r = int(mm.row_start[e])
    inv_sx = ca.DM(1.0 / ctx.layout.scales.states)
    return rows(ctx.u.Xi @ ca.DM(mm.colloc[r]) - ctx.f_rows[:, r] * half[r] * inv_sx, 0.0, 0.0,
                block="dynamics at stops, each leg's own")


def _stop_jerk(ctx: RowContext, e: int) -> RowBlock:
    """|V''| <= J_max either side of a stop's joint."""
    jmax = ctx.problem.jerk_max_m_s3
    assert jmax is not None
    j_sc = ctx.kin_scales[2]
    sides = [int(ctx.mm.row_start[e]) - 1, int(ctx.mm.row_start[e])]
    ddV = velocity_second_derivative(ctx)
    return rows(ca.sum1(ddV[:, sides] ** 2) / j_sc ** 2, 0.0, (jmax / j_sc) ** 2, "J",
                power=2, block="J at stops")


def waypoint_rows(ctx: RowContext) -> list[RowBlock]:
    """Each waypoint's rows, in the waypoints' order."""
    problem = ctx.problem
    out: list[RowBlock] = []
    for wp, e, node in zip(problem.waypoints, ctx.joints, ctx.waypoint_nodes, strict=True):
        if wp.kind == "gate":
            out += _gate(ctx, wp, e, node)
        elif wp.kind == "stop" and ctx.method.transcription == "galerkin":
            out.append(_stop_dynamics(ctx, e))
        if wp.kind == "stop" and ctx.layout.kinematic and problem.jerk_max_m_s3 is not None:
            out.append(_stop_jerk(ctx, e))
    return out
