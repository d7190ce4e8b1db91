"""Mesh refinement from a solved plan: split elements, raise degrees, solve warm.

GPOPS-II's way (Patterson & Rao, "GPOPS-II", ACM TOMS 41(1), 2014, section 4): each new
mesh is solved from the last mesh's solution interpolated onto it. Here the refinement
is given, not estimated: ``split`` halves some of the plan's elements, ``method.mesh``
gives every new element its degree, and the joints are held at the plan's, held at the
jerk-limited bound's switches, or free (t_f is free in all three). Each new element's
nodes take the plan's polynomials at their times; the lifted unknowns are made
consistent with them (:meth:`Transcription.encode`).

The warm solve starts IPOPT near its end: a monotone barrier from mu 1e-6 and the
variables pushed 1e-9 (not 1e-2) inside their bounds. Measured 2026-12-17 on paper-2:
from the same interpolated point IPOPT's adaptive barrier left it (t_f +1 %, primal
infeasibility 0.14) where the monotone one converged (README, Planner, "Finer ends").
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any, Literal

import casadi as ca
import numpy as np

from planner import kinematics
from planner.models.base import FloatArray, ImplicitModel
from planner.plan import Plan, json_safe
from planner.problem import Method, PlanningInputError, Problem
from planner.stages import not_converged, package, solver_info, solver_options, stage_report
from planner.transcription import Transcription, phase_fractions

WARM_OPTIONS: dict[str, Any] = {"ipopt.mu_strategy": "monotone", "ipopt.mu_init": 1e-6,
                                "ipopt.bound_push": 1e-9, "ipopt.bound_frac": 1e-9}
# restarting where a moving-joint solve stopped, already nearer the optimum
HELD_RESTART_OPTIONS: dict[str, Any] = {**WARM_OPTIONS, "ipopt.mu_init": 1e-7}


def refined_fractions(plan: Plan, split: Sequence[int],
                      joints: FloatArray | None = None) -> FloatArray:
    """Duration fractions of the refined mesh: the plan's segments (or ``joints``, one
    fraction per plan segment), those in ``split`` halved."""
    n = len(plan.segments)
    bad = [k for k in split if not 0 <= k < n]
    if bad or len(set(split)) != len(split):
        raise PlanningInputError(f"split expects distinct segment indices 0..{n - 1} of the "
                                 f"plan, got {list(split)}")
    base = (np.array([seg.t1_s - seg.t0_s for seg in plan.segments]) if joints is None
            else np.asarray(joints, dtype=float))
    out: list[float] = []
    for k, h in enumerate(base):
        out += [h / 2.0, h / 2.0] if k in split else [float(h)]
    d = np.asarray(out)
    return np.asarray(d / d.sum(), dtype=float)


def warm_start(tr: Transcription, plan: Plan) -> FloatArray:
    """The scaled unknowns of ``tr`` from the plan's polynomials at its node times (the
    plan's t_f split by the transcription's fractions)."""
    from planner import lgl

    model = tr.problem.model
    lay, mm = tr.layout, tr.mm
    nx, nu, nz, nn, nr = (lay.n_states, lay.n_controls, lay.n_algebraic, lay.n_nodes,
                          lay.n_rows)
    X, U = np.zeros((nx, nn)), np.zeros((nu, nr))
    durations = plan.tf_s * np.asarray(mm.fractions, dtype=float)
    starts = np.concatenate([[0.0], np.cumsum(durations)[:-1]])
    for k, h in enumerate(durations):
        t = starts[k] + (lgl.nodes(mm.degrees[k]) + 1.0) * h / 2.0
        X[:, mm.element_nodes[k]] = plan.states_at(t).T
        # an element's own control rows: just inside it, where a joint's controls jump
        inside = np.clip(t, starts[k] + 1e-9 * h, starts[k] + (1.0 - 1e-9) * h)
        U[:, mm.element_rows(k)] = plan.controls_at(inside).T
    Z = np.zeros((nz, nr))
    if nz and isinstance(model, ImplicitModel):
        wind = np.asarray(tr.problem.wind_ned_m_s, dtype=float)
        for r in range(nr):
            Z[:, r] = np.asarray(model.inflow(
                X[:, mm.row_node[r]], U[:, r], wind, tr.method.smoothing_m_s)).reshape(-1)
    return tr.encode(X, U, Z, durations)


def bound_profile(problem: Problem) -> kinematics.JerkLimitedProfile:
    """The jerk-limited rest-to-rest motion at the problem's own |V|, a, J limits: the
    bound, the point mass's optimum (the guess's profile is at 98 % of them)."""
    limits = problem.kinematic_limits()
    if limits is None:
        raise PlanningInputError("joints at the bound's switches need |V|, a and J limits; "
                                 "use the plan's joints")
    return kinematics.jerk_limited_profile(problem.distance_m, *limits)


def refine(problem: Problem, method: Method, plan: Plan, split: Sequence[int] = (),
           joints: Literal["plan", "bound", "free"] = "plan",
           moving_iterations: int | None = None) -> Plan:
    """Solve ``problem`` on ``method.mesh`` warm from ``plan`` with ``split`` segments
    halved, the joints held at the plan's (``joints="plan"``) or at the jerk switches of
    the jerk-limited bound for as many segments as the plan has (``"bound"``), or moving
    from the plan's (``"free"``: the element durations unknowns again; if that solve
    does not converge in ``moving_iterations``, default ``method.max_iterations``, the
    joints are held where it stopped and IPOPT restarts there); a Plan only for a
    certified optimum (else SolveError, as :func:`planner.solve.solve`)."""
    if plan.model != problem.model.name or tuple(plan.state_names) != tuple(
            problem.model.state_names):
        raise PlanningInputError(f"the plan to refine is for model {plan.model!r} with "
                                 f"states {list(plan.state_names)}; the problem's is "
                                 f"{problem.model.name!r} with {list(problem.model.state_names)}")
    mine = problem.to_dict()
    differs = [k for k in ("start_state", "goal_state", "speed_max_m_s", "accel_max_m_s2",
                           "jerk_max_m_s3", "state_bounds", "control_bounds",
                           "control_rate_bounds_per_s", "obstacles")
               if k in plan.problem and json_safe(plan.problem[k]) != json_safe(mine[k])]
    if differs:
        raise PlanningInputError(f"the plan to refine was solved for another problem "
                                 f"({', '.join(differs)} differ); refine a plan of this one")
    if joints not in ("plan", "bound", "free"):
        raise PlanningInputError(f"joints must be plan, bound or free, got {joints!r}")
    base = (phase_fractions(bound_profile(problem), len(plan.segments))
            if joints == "bound" else None)
    fractions = refined_fractions(plan, split, base)
    if method.mesh is None:
        raise PlanningInputError("refining a plan needs the refined mesh (Method.mesh)")
    if method.mesh.segments != fractions.size:
        raise PlanningInputError(
            f"refining a plan of {len(plan.segments)} segments with {len(split)} split "
            f"gives {fractions.size} elements; the mesh has {method.mesh.segments} "
            f"(give one degree per element)")
    t0 = time.perf_counter()
    tr = Transcription(problem, method, fractions)
    plugin, opts = solver_options(method)
    if method.solver == "ipopt":
        opts = {**opts, **WARM_OPTIONS}
    first = dict(opts)
    if joints == "free" and moving_iterations is not None and method.solver == "ipopt":
        first["ipopt.max_iter"] = int(moving_iterations)
    nlp = ca.nlpsol("mintraj_refine", plugin, tr.nlp, first)
    w0 = warm_start(tr, plan)
    lbg, ubg = tr.lbg.copy(), tr.ubg.copy()
    if joints != "free":
        lbg[tr.fix_slice] = ubg[tr.fix_slice] = 0.0
    t_build = time.perf_counter() - t0
    t1 = time.perf_counter()
    sol = nlp(x0=w0, lbx=tr.lbw, ubx=tr.ubw, lbg=lbg, ubg=ubg)
    held = ("joints moving from the plan's" if joints == "free"
            else f"joints held at the {joints}'s")
    stages = [stage_report(nlp, sol, tr, lbg, ubg,
                           f"{held}, warm from a {len(plan.segments)}-segment plan")]
    if joints == "free" and not stages[-1]["success"]:
        # The moving-joint solve creeps (a degenerate optimum, planner/solve.py): hold
        # the joints where it stopped and restart IPOPT from its last point. Measured
        # 2026-12-17 (scratch): paper-2's split degree-8 ends, 1500 moving iterations
        # unconverged at 18.8703 s, then held: IPOPT's acceptable level in 591, 18.8696 s.
        last = tr.decode(np.asarray(sol["x"]).reshape(-1))
        h = last.durations_s
        if not (np.all(np.isfinite(h)) and np.all(h > 0)):
            raise not_converged(method, f"refining the plan of {problem.name}", stages)
        tr = Transcription(problem, method, h / h.sum())
        # the new transcription's scales come from its own guess: rescale by value
        w_last = tr.encode(last.states, last.control_rows, last.algebraic, h)
        nlp = ca.nlpsol("mintraj_refine_held", plugin, tr.nlp,
                        {**opts, **HELD_RESTART_OPTIONS} if method.solver == "ipopt" else opts)
        lbg, ubg = tr.lbg.copy(), tr.ubg.copy()
        lbg[tr.fix_slice] = ubg[tr.fix_slice] = 0.0
        sol = nlp(x0=w_last, lbx=tr.lbw, ubx=tr.ubw, lbg=lbg, ubg=ubg)
        stages.append(stage_report(nlp, sol, tr, lbg, ubg,
                                   "joints held where the moving solve stopped"))
    if not stages[-1]["success"]:
        raise not_converged(method, f"refining the plan of {problem.name}", stages)
    info = solver_info(method, plugin, stages, tr, sol, t_build,
                       time.perf_counter() - t1)
    info["refined_from"] = {"segments": len(plan.segments), "split": list(split),
                            "joints": joints, "tf_s": plan.tf_s}
    values = tr.decode(np.asarray(sol["x"]).reshape(-1))
    return package(problem, method, tr, values, info)
