"""The NLP of one problem on one mesh (:class:`Transcription`): the guess, the layout of
the unknowns and their boxes, then the rows, family by family, in their order."""

from __future__ import annotations

import copy
from collections.abc import Sequence
from typing import Any, NamedTuple

import casadi as ca
import numpy as np

from planner.kinematic_guess import waypoint_joints
from planner.models.base import FloatArray, ImplicitModel
from planner.problem import Method, PlanningInputError, Problem
from planner.transcription.boxes import box_per_name, limit_boxes, variable_boxes
from planner.transcription.guess import (
    algebraic_guess,
    guess_profile,
    guess_scales,
    kinematic_guess,
    phase_fractions,
    start_point,
    waypoint_legs,
)
from planner.transcription.layout import Layout, NodeValues
from planner.transcription.mesh import mesh_matrices
from planner.transcription.rows import (
    between,
    bounds,
    dynamics,
    joints,
    kinematics,
    modal,
    obstacles,
    point_at,
    timing,
    waypoints,
)
from planner.transcription.rows.base import RowBlock, RowContext


class BlockSpan(NamedTuple):
    """Where a block of rows is in g, for planner.diagnostics and the stage reports."""

    label: str
    start: int
    rows: int


class LimitRows(NamedTuple):
    """Rows that hold a limit, for limit_sensitivity_s: the limit of each row (cycled
    down each column, as ca.vec orders), where they are in g, d(row)/d(ln limit) with the
    bounds held (an expression of w, or None), the limit's power in the bound."""

    names: tuple[str, ...]
    start: int
    rows: int
    derivative: Any
    power: int


class Transcription:
    """The NLP of one problem on one mesh. ``nlp``, bounds and ``w0`` feed ``ca.nlpsol``."""

    def __init__(self, problem: Problem, method: Method,
                 fractions: FloatArray | None = None,
                 checks: Sequence[Sequence[FloatArray]] = ()) -> None:
        """``checks``: check-point sets of the exchange rounds, each tau per element."""
        self.problem, self.method = problem, method
        model = problem.model
        if method.mesh is None:
            raise PlanningInputError("a transcription needs a mesh (Method.mesh)")
        mesh = method.mesh
        profile = guess_profile(problem)
        legs = waypoint_legs(problem, profile, mesh)
        if fractions is None and (method.align_joints or legs):
            fractions = phase_fractions(profile, mesh.segments, legs)
        self.mm = mm = mesh_matrices(mesh.segments, mesh.element_degrees,
                                     method.dense_points, fractions)
        # the waypoints' joints (elements before each) and nodes; a stop's node is a hover
        self.waypoint_joints = joint_elements = waypoint_joints(legs) if legs else ()
        wp_nodes = [int(mm.element_nodes[e][0]) for e in joint_elements]
        stop_nodes = [n for n, wp in zip(wp_nodes, problem.waypoints, strict=True)
                      if wp.kind == "stop"]
        self.guess = guess = kinematic_guess(problem, mm, profile)
        z_guess = algebraic_guess(problem, mm, guess, method.smoothing_m_s)
        state_box = box_per_name(problem.state_bounds, model.state_names)
        control_box = box_per_name(problem.control_bounds, model.control_names)
        kinematic = any(v is not None for v in (problem.speed_max_m_s, problem.accel_max_m_s2,
                                                 problem.jerk_max_m_s3))
        self.layout = layout = Layout(
            n_states=len(model.state_names), n_controls=len(model.control_names),
            n_algebraic=len(model.algebraic_names) if isinstance(model, ImplicitModel) else 0,
            n_nodes=mm.node_fraction.size, n_rows=mm.row_node.size,
            n_elements=mesh.segments, kinematic=kinematic,
            end_jerk_lifted=bool(kinematic and method.end_jerk_lifted
                                 and problem.jerk_max_m_s3 is not None),
            scales=guess_scales(problem, guess, z_guess, state_box, control_box))
        self.end_jerk_lifted = layout.end_jerk_lifted
        self.st = layout.scales.time_s
        velocity_rows = [model.state_names.index(n) for n in problem.velocity_names]
        self._velocity_rows = velocity_rows
        u = layout.unknowns()
        self.w = u.w
        self.lbw, self.ubw = variable_boxes(problem, layout, mm, guess.tf_s, state_box,
                                            control_box, joint_elements, stop_nodes)
        self.w0 = np.clip(start_point(problem, layout, mm, guess, z_guess, velocity_rows),
                          self.lbw, self.ubw)
        self.limit_boxes = limit_boxes(problem, layout)  # unknowns whose box is a limit
        f_rows, residual_rows = dynamics.at_element_rows(problem, method.smoothing_m_s, mm, u)
        c1 = joints.c1_state_indices(problem, method)  # a bad name is an error on any mesh
        self.continuous_controls = joints.continuous_controls(problem, method)
        ctx = RowContext(
            problem=problem, method=method, mm=mm, layout=layout, u=u, guess=guess,
            profile=profile, state_box=state_box, control_box=control_box,
            joints=joint_elements, waypoint_nodes=wp_nodes, stop_nodes=stop_nodes,
            velocity_rows=velocity_rows, continuous_controls=self.continuous_controls,
            f_rows=f_rows, residual_rows=residual_rows, half=u.halves(mm.row_elem),
            colloc=ca.DM(mm.colloc), fractions=fractions)
        self._ctx = ctx

        split = timing.fixed_split(ctx)
        # the rows without the C1 joints (solve.solve's C0 pass), then the c1_states and
        # control-slope rows, so that the NLP without them is a prefix of this one:
        # solve.solve starts from its optimum, multipliers and all. Row groups, each with
        # its own derivatives (planner.stages.ipopt_functions): those two, then one per
        # exchange round, whose check points go last, one set after the other, so that a
        # round's NLP extends the last one's and starts from its multipliers
        c0 = [*dynamics.dynamics(ctx), *joints.velocity_c1(ctx, c1), *dynamics.inflow(ctx),
              *timing.tf_cap(ctx), split, *joints.controls_equal(ctx),
              *kinematics.lifted_at_nodes(ctx), *bounds.control_rates_at_nodes(ctx),
              *kinematics.at_element_nodes(ctx), *obstacles.near_the_guess(ctx),
              *point_at.at_nodes(ctx), *between.at_check_points(ctx, mm, "between nodes"),
              *waypoints.waypoint_rows(ctx)]
        c1_rows = [*joints.c1_state_rows(ctx, c1), *joints.control_slopes(ctx)]
        self._objective = u.tf / self.st + joints.kink_price(ctx) + modal.modal_price(ctx)
        self._groups: list[list[RowBlock]] = [
            c0, c1_rows, *(between.exchange_round(ctx, r, pts) for r, pts in enumerate(checks))]
        start = sum(b.count for b in c0[:c0.index(split)])
        # fixed-joint mode: h_k = frac_k t_f (rows made equalities by the solve's bounds)
        self.fix_slice = slice(start, start + split.count)
        self.row_groups = [_group_rows(g) for g in self._groups]  # MX rows per group
        # planner.stages.ipopt_functions: each row group's SX form and derivatives, made
        # once and shared with the extended transcriptions of later exchange rounds
        self.group_functions: dict[int, Any] = {}
        self._finish()

    def _finish(self) -> None:
        """The NLPs, their row bounds, blocks and masks from the row groups."""
        blocks = [b for g in self._groups for b in g]
        starts = np.concatenate([[0], np.cumsum([b.count for b in blocks])]).astype(int)
        # what each block of rows is, for planner.diagnostics
        self.row_blocks = [BlockSpan(b.label, int(s), b.count)
                           for b, s in zip(blocks, starts[:-1], strict=True)]
        self.limit_rows = [LimitRows(b.limit, int(s), b.count, b.limit_derivative, b.power)
                           for b, s in zip(blocks, starts[:-1], strict=True) if b.limit]
        n_c0, n_c1 = (sum(b.count for b in g) for g in self._groups[:2])
        self.c0_mask = np.ones(int(starts[-1]), dtype=bool)
        self.c0_mask[n_c0:n_c0 + n_c1] = False  # the C1 rows
        groups = list(range(len(self.row_groups)))
        # which groups each NLP is (planner.stages.ipopt_functions)
        self.nlp_c0 = {"x": self.w, "f": self._objective,
                       "g": ca.vertcat(*[self.row_groups[i] for i in groups if i != 1])}
        self.nlp = {"x": self.w, "f": self._objective,
                    "g": ca.vertcat(*self.row_groups)}
        self.nlp_groups = {id(self.nlp_c0): [i for i in groups if i != 1],
                           id(self.nlp): groups}
        exprs = [r.derivative for r in self.limit_rows if r.derivative is not None]
        self._limit_row_derivatives = ca.Function(
            "limit_row_derivatives", [self.w],
            [ca.vertcat(*exprs) if exprs else ca.MX(0, 1)])
        self.solver_functions: dict[int, Any] = {}
        self.lbg = np.concatenate([b.lower for b in blocks])
        self.ubg = np.concatenate([b.upper for b in blocks])

    def extended(self, points: Sequence[FloatArray]) -> Transcription:
        """This NLP with one more exchange round's check points (tau per element): its
        rows and their derivatives are shared, only the new round's are made."""
        new = copy.copy(self)
        group = between.exchange_round(self._ctx, len(self._groups) - 2, points)
        new._groups = [*self._groups, group]
        new.row_groups = [*self.row_groups, _group_rows(group)]
        new._finish()
        return new

    def limit_sensitivity_s(self, w_opt: Any, lam_x: Any, lam_g: Any) -> dict[str, float]:
        """d t_f / d ln(limit) at an optimum, in seconds, for each speed, a, J and
        control-rate limit: what t_f gains per unit relative change of that limit
        (x 0.01 for 1 %; negative: more of the limit saves time), first order, from the
        solver's multipliers. With L = f + lam_x'w + lam_g'g (CasADi's signs) and each
        limit row lo(s) <= g(w, s) <= hi(s): d f* / d s = sum lam_i (dg_i/ds - db_i/ds),
        b_i the bound the row is active at. The objective is t_f / st plus the joints'
        kink price; it is reported in seconds of t_f."""
        lg = np.asarray(lam_g, dtype=float).reshape(-1)
        lx = np.asarray(lam_x, dtype=float).reshape(-1)
        dg = np.asarray(self._limit_row_derivatives(np.asarray(w_opt, float).reshape(-1)),
                        dtype=float).reshape(-1)
        out: dict[str, float] = {}
        o = 0
        for names, start, n, d_expr, power in self.limit_rows:
            lam = lg[start:start + n]
            bound = np.where(lam > 0, self.ubg[start:start + n], self.lbg[start:start + n])
            bound = np.where(np.isfinite(bound), bound, 0.0)
            d_row: Any = 0.0
            if d_expr is not None:
                d_row = dg[o:o + n]
                o += n
            share = lam * (d_row - power * bound)
            for i, nm in enumerate(names):
                out[nm] = out.get(nm, 0.0) + float(np.sum(share[i::len(names)]))
        for name, sl in self.limit_boxes:
            lam = lx[sl]
            bound = np.where(lam > 0, self.ubw[sl], self.lbw[sl])
            out[name] = out.get(name, 0.0) - float(np.sum(lam * bound))
        return {k: v * self.st for k, v in out.items()}

    def encode(self, states: FloatArray, control_rows: FloatArray, algebraic: FloatArray,
               durations_s: FloatArray) -> FloatArray:
        """The scaled solution vector of node values (decode's inverse), clipped to the box;
        the lifted unknowns made consistent with the states (Layout.encode)."""
        w = self.layout.encode(self.mm, self._velocity_rows, states, control_rows, algebraic,
                               durations_s)
        return np.clip(w, self.lbw, self.ubw)

    def decode(self, wopt: Any) -> NodeValues:
        """Node values (unscaled) from a solution vector."""
        return self.layout.decode(wopt)


def _group_rows(blocks: list[RowBlock]) -> Any:
    """One group's rows as one MX column."""
    return ca.vertcat(*[b.expr for b in blocks]) if blocks else ca.MX(0, 1)
