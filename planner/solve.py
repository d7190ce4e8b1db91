"""Solve a Problem by a Method: IPOPT (exact Hessian) or CasADi's SQP, never a failed plan.

``solve`` returns a :class:`planner.plan.Plan` only when the solver certified a local
optimum; otherwise it raises :class:`SolveError` (exit code 3) carrying the solver's
status. Progress (iteration, objective, constraint violation) is the solver's own
iteration table, printed when ``method.verbose``.
"""

from __future__ import annotations

import time
from dataclasses import replace
from typing import Any

import casadi as ca
import numpy as np

from planner.plan import Plan, Segment
from planner.problem import Method, Problem
from planner.transcription import Transcription


class SolveError(RuntimeError):
    """The solver stopped without a certified optimum (status in the message)."""

    exit_code = 3

    def __init__(self, message: str, stats: dict[str, Any] | None = None) -> None:
        super().__init__(message)
        self.stats = stats or {}


# The C1 pass starts from the C0 pass's optimum with its multipliers (the new rows' at
# 0): IPOPT's warm start, with a barrier parameter near where the C0 pass ended.
# Measured 2026-12-14: from the point alone with IPOPT's defaults (mu_init 0.1), paper-1's
# C1 pass climbed to t_f x 1.7 with dual infeasibility 1e14 in 40 iterations; from the
# point with mu_init 1e-4 and bound_push 1e-8 it converged on paper-1 (272 iterations)
# but took 1697 on the point mass, whose C0 pass takes 20. With the multipliers: paper-1
# 194 iterations, the point mass 31.
WARM_START_OPTIONS: dict[str, Any] = {
    "ipopt.warm_start_init_point": "yes", "ipopt.mu_init": 1e-6,
    "ipopt.warm_start_bound_push": 1e-9, "ipopt.warm_start_mult_bound_push": 1e-9}


def solver_options(method: Method) -> tuple[str, dict[str, Any]]:
    """The nlpsol plugin and its options for ``method``."""
    if method.solver == "ipopt":
        extra: dict[str, Any] = ({"ipopt.max_wall_time": float(method.max_wall_time_s)}
                                 if method.max_wall_time_s else {})
        return "ipopt", {
            **extra,
            "expand": True,
            "print_time": False,
            "ipopt.print_level": 5 if method.verbose else 0,
            "ipopt.sb": "yes",
            "ipopt.tol": method.tolerance,
            "ipopt.max_iter": method.max_iterations,
            "ipopt.linear_solver": "mumps",
            "ipopt.mu_strategy": "adaptive",
        }
    # CasADi's sqpmethod (exact Hessian, qpOASES sparse). It does NOT converge on this
    # NLP (README, Planner, "Solvers"); the path exists so that the failure is reported
    # (SolveError, exit 3), never returned as a plan. Measured on the point mass
    # (Mesh(12, 5)), why:
    # * the exact Lagrangian Hessian is indefinite (the lifted speed rows s^2 = |V|^2 are
    #   saddles, the h_k f products bilinear): eigenvalues down to -1.4e4 at IPOPT's
    #   optimum, -2e2 after 10 iterations. "regularize" shifts it by its Gershgorin
    #   bound (-1.4e4 at the optimum), so every QP step is a short gradient step (||d||
    #   ~5e-5, about inf_du / 2e2): t_f creeps down 1.5e-5 per iteration with inf_du
    #   stuck at 1e-2 (100 iterations, 250 s, no optimum). Without convexification the
    #   QP is unbounded and the line search takes a 1e16 step. eigen-clip crashed in
    #   CasADi; limited-memory makes the QP dense.
    # * the optimum is degenerate: the equality Jacobian has rank 833 of 846 (2 rows
    #   from psi, whose dynamics are zero with both ends pinned; 11 where s = |vx| on
    #   the straight line makes the s, a rows repeat the velocity rows), 1415 strongly
    #   active rows and bounds have rank 906 (dense-point bounds all active on a
    #   bang-bang arc), and the reduced Hessian is ~0 (|eig| < 1e-5) on the 126-dim null
    #   space: no LICQ, no second-order sufficiency, which active-set QPs (qpOASES,
    #   blocksqp's qpOASES/LDL: "Initialisation failed") do not survive.
    # Also tried (none converges): qpsol piqp (multipliers diverge to 1e42), an IPOPT QP
    # via qpsol "nlpsol" (same creep; on paper-2 multipliers diverge, 40 s/iteration),
    # feasiblesqpmethod (CasADi assertion lb <= ub). On paper-2 qpOASES does not finish
    # the first QP in 290 s.
    return "sqpmethod", {
        "expand": True,
        "print_time": False,
        "print_header": method.verbose,
        "print_iteration": method.verbose,
        "print_status": method.verbose,
        "hessian_approximation": "exact",
        "convexify_strategy": "regularize",
        "convexify_margin": 1e-6,
        "max_iter": method.max_iterations,
        "tol_pr": method.tolerance,
        "tol_du": 1e-6,
        "qpsol": "qpoases",
        "qpsol_options": {"printLevel": "none", "sparse": True, "error_on_fail": False,
                          "nWSR": 100000},
        "error_on_fail": False,
    }


def solve(problem: Problem, method: Method | None = None) -> Plan:
    """Transcribe, solve and package as a Plan (validation not yet filled in).

    With ``method.moving_mesh`` the element durations are unknowns; if that solve does not
    converge, the same NLP is solved again with the durations held at the guess's
    phase-aligned split (more robust, a little slower plan). With ``method.c1_states`` or
    ``method.c1_controls`` each of these is two passes: without their joint rows (C0),
    then with them, warm from
    the first pass (from the kinematic guess IPOPT did not converge on paper-1 with them);
    if either pass fails, the full NLP once more from the kinematic guess.
    Only a certified optimum becomes a plan; ``solver.stages`` records what ran.
    """
    method = method or Method()
    t0 = time.perf_counter()
    tr = Transcription(problem, method)
    plugin, opts = solver_options(method)
    two_pass = tr.c0_rows < tr.lbg.size
    # the full NLP; with c1_states it is only ever started warm from the C0 pass
    full = ca.nlpsol("mintraj", plugin, tr.nlp, {**opts, **WARM_START_OPTIONS}
                     if two_pass and method.solver == "ipopt" else opts)
    solver_c0 = ca.nlpsol("mintraj_c0", plugin, tr.nlp_c0, opts) if two_pass else None
    t_build = time.perf_counter() - t0
    t1 = time.perf_counter()
    stages: list[dict[str, Any]] = []
    cold: dict[str, Any] = {}  # the full NLP without warm-start options, built if needed

    def run(lbg: Any, ubg: Any, name: str) -> Any:
        if solver_c0 is None:
            sol = full(x0=tr.w0, lbx=tr.lbw, ubx=tr.ubw, lbg=lbg, ubg=ubg)
            stages.append(stage_report(full, sol, tr, lbg, ubg, name))
            return sol
        n0 = tr.c0_rows
        sol0 = solver_c0(x0=tr.w0, lbx=tr.lbw, ubx=tr.ubw, lbg=lbg[:n0], ubg=ubg[:n0])
        stages.append(stage_report(solver_c0, sol0, tr, lbg[:n0], ubg[:n0],
                                    f"{name}, C0 joints"))
        if stages[-1]["success"]:
            lam_g = np.concatenate([np.asarray(sol0["lam_g"]).reshape(-1),
                                    np.zeros(lbg.size - n0)])
            sol = full(x0=sol0["x"], lam_x0=sol0["lam_x"], lam_g0=lam_g, lbx=tr.lbw,
                       ubx=tr.ubw, lbg=lbg, ubg=ubg)
            stages.append(stage_report(full, sol, tr, lbg, ubg, f"{name}, C1 joints"))
            if stages[-1]["success"]:
                return sol
        # Either pass failed: the full NLP from the kinematic guess, IPOPT's own start.
        # Measured 2026-12-15 (paper-1, fixed joints): on 8 x 5 the warm C1 pass needs
        # 1472 iterations (22.407 s) where this takes 501 (22.833 s); on 16 x 5 (the
        # example) this does not converge and the two passes do.
        if "solver" not in cold:  # built once, on the first fallback
            cold["solver"] = ca.nlpsol("mintraj_cold", plugin, tr.nlp, opts)
        sol = cold["solver"](x0=tr.w0, lbx=tr.lbw, ubx=tr.ubw, lbg=lbg, ubg=ubg)
        stages.append(stage_report(cold["solver"], sol, tr, lbg, ubg,
                                    f"{name}, C1 joints from the guess"))
        return sol

    best = None
    if method.moving_mesh:
        sol = run(tr.lbg, tr.ubg, "moving joints")
        if stages[-1]["success"]:
            best = sol
    if best is None:
        lbg, ubg = tr.lbg.copy(), tr.ubg.copy()
        lbg[tr.fix_slice] = ubg[tr.fix_slice] = 0.0
        sol = run(lbg, ubg, "fixed joints")
        if not stages[-1]["success"]:
            raise not_converged(method, f"on {problem.name}", stages)
        best = sol
    values = tr.decode(np.asarray(best["x"]).reshape(-1))
    info = solver_info(method, plugin, stages, tr, best, t_build, time.perf_counter() - t1)
    return package(problem, method, tr, values, info)


def not_converged(method: Method, what: str, stages: list[dict[str, Any]]) -> SolveError:
    """The SolveError of a solve whose last stage failed (``what``: on which problem)."""
    st = stages[-1]
    return SolveError(
        f"{method.solver} did not converge {what}: {st['status']} after "
        f"{sum(x['iterations'] for x in stages)} iterations (constraint violation "
        f"{st['violation']:.2e}); no plan written",
        {"status": st["status"], "iterations": st["iterations"]})


def solver_info(method: Method, plugin: str, stages: list[dict[str, Any]], tr: Transcription,
                sol: Any, t_build: float, t_solve: float) -> dict[str, Any]:
    """The plan's ``solver`` record for the solution ``sol`` of the last stage."""
    chosen = stages[-1]
    return {
        "name": method.solver,
        "plugin": plugin,
        "status": chosen["status"],
        "success": True,
        "iterations": int(sum(s["iterations"] for s in stages)),
        "wall_time_s": t_build + t_solve,
        "build_time_s": t_build,
        "solve_time_s": t_solve,
        "constraint_violation": chosen["violation"],
        "variables": int(tr.w.shape[0]),
        "constraints": int(tr.lbg.size),
        "stages": stages,
        "plan_from_stage": chosen["stage"],
        # d t_f / d ln(limit), s, per limit: which limits the time is bought with
        "limit_sensitivity_s": tr.limit_sensitivity_s(sol["x"], sol["lam_x"], sol["lam_g"]),
    }


def stage_report(solver: Any, sol: Any, tr: Transcription, lbg: Any, ubg: Any,
                  stage: str) -> dict[str, Any]:
    stats = solver.stats()
    w = np.asarray(sol["x"]).reshape(-1)
    g = np.asarray(sol["g"]).reshape(-1)
    violation = float(np.max(np.concatenate([[0.0], lbg - g, g - ubg, tr.lbw - w,
                                             w - tr.ubw])))
    return {"stage": stage, "status": str(stats.get("return_status", "unknown")),
            "success": bool(stats.get("success", False)),
            "iterations": int(stats.get("iter_count", -1)),
            "objective": float(sol["f"]), "violation": violation,
            "tf_s": float(sol["f"]) * tr.st}


def package(problem: Problem, method: Method, tr: Transcription, values: dict[str, Any],
            record: dict[str, Any]) -> Plan:
    from planner import lgl

    mm = tr.mm
    tf = values["tf_s"]
    h = values["durations_s"]
    starts = np.concatenate([[0.0], np.cumsum(h)[:-1]])
    segments: list[Segment] = []
    for k, idx in enumerate(mm.element_nodes):
        tau = lgl.nodes(mm.degrees[k])
        t = starts[k] + (tau + 1.0) * h[k] / 2.0
        t[0] = 0.0 if k == 0 else segments[-1].t_s[-1]
        rows = values["control_rows"][:, mm.element_rows(k)]
        segments.append(Segment(tau=tau.copy(), t_s=t, states=values["states"][:, idx].T.copy(),
                                controls=rows.T.copy()))
    bound = problem.kinematic_bound_s()
    info = dict(record)
    info["tf_s"] = tf
    if bound is not None:
        info["kinematic_bound_s"] = bound
        info["gap_to_bound"] = tf / bound - 1.0
    problem_info = problem.to_dict()
    problem_info["method"] = {
        "transcription": method.transcription,
        "segments": method.mesh.segments,
        "degree": method.mesh.degree,
        **({"degrees": list(method.mesh.degrees)} if method.mesh.degrees else {}),
        "nodes": method.mesh.node_count,
        "dense_points": method.dense_points,
        "continuous_controls": tr.continuous_controls,
        "smoothing_m_s": method.smoothing_m_s,
        "c1_states": list(method.c1_states),
        "c1_controls": method.c1_controls,
        "node_speed_rows": method.node_speed_rows,
        "end_jerk_lifted": tr.end_jerk_lifted,
        "tolerance": method.tolerance,
    }
    return Plan(model=problem.model.name, state_names=tuple(problem.model.state_names),
                control_names=tuple(problem.model.control_names),
                segments=tuple(segments), problem=problem_info, solver=info)


def with_mesh(method: Method, segments: int, degree: int) -> Method:
    from planner.problem import Mesh

    return replace(method, mesh=Mesh(segments, degree))
