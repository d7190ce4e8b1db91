"""Solve a Problem: on a pinned mesh, or on meshes the planner chooses and refines.

On one mesh (:func:`solve_on_mesh`) the between-node bounds are imposed where they bind
(a bound exchange): the first solve has rows at the nodes only (and at
``method.dense_points`` per interval), then every bound the plan's polynomials exceed by
more than ``method.exchange_threshold`` on the validation's dense grid gets a check point
at each peak, and the NLP with those rows appended is solved again, warm from the last
optimum and its multipliers; until nothing is exceeded or ``exchange_rounds`` are spent.
A round whose warm start fails is solved from the guess; a mesh whose exchange still
fails is solved again with FALLBACK_DENSE_POINTS per interval from the start.

Without a pinned mesh (:func:`solve`), the first mesh comes from the problem (one element
per ~1.6 s of the guess's duration, degree 5) and each next one splits the third of the
elements whose dynamics residual between the nodes is largest, solved warm from the last
plan (joints moving first, then held; afresh from the guess when those fail; a first
mesh that fails is tried once with 1.5x its elements), until t_f moves by at most
``tolerances.tf_change`` between two meshes (the refinement history goes in the plan's
``solver.refinement``).

Only a certified optimum becomes a plan; otherwise :class:`SolveError` (exit 3). Whether
the plan is fit to fly is the validation's verdict (planner.verdict), not this module's.
"""

from __future__ import annotations

import itertools
import math
import time
import weakref
from collections.abc import Callable, Sequence
from dataclasses import replace
from typing import Any

import numpy as np

from planner.models.base import FloatArray
from planner.plan import Plan, with_dwells
from planner.problem import Mesh, Method, Problem
from planner.refine import warm_start
from planner.stages import (
    Progress,
    SolveError,
    not_converged,
    package,
    run_stage,
    solver_info,
    solver_options,
)
from planner.transcription import Transcription, guess_profile, phase_fractions

__all__ = ["SolveError", "initial_mesh", "solve", "solve_on_mesh", "solver_options"]

# A round's warm start: IPOPT from the last optimum and its multipliers (the new rows'
# at 0), its barrier parameter near where the last round ended.
WARM_START_OPTIONS: dict[str, Any] = {
    "ipopt.warm_start_init_point": "yes", "ipopt.mu_init": 1e-6,
    "ipopt.warm_start_bound_push": 1e-9, "ipopt.warm_start_mult_bound_push": 1e-9}
# a warm start from a point alone (another mesh's plan): IPOPT's adaptive barrier from
# a small mu. Refine's monotone mu_init 1e-6 diverged (t_f to 1e4 s) on a HeLion hop's
# third mesh where this converged in 289 iterations (2026-12-22).
WARM_POINT_OPTIONS: dict[str, Any] = {"ipopt.mu_init": 1e-2, "ipopt.bound_push": 1e-4,
                                      "ipopt.bound_frac": 1e-4}
EXCHANGE_GRID = 20  # samples per node interval where the exchange looks for excess
ELEMENT_POINTS = 3  # check points per node interval of an element when it first exceeds
# IPOPT iterations for a stage that has a fallback behind it (a warm exchange round, the
# moving-joint attempt of a mesh): one that has not converged by then was diverging
# (a warm round that converges took 10-250 iterations, a first solve 100-400; the
# failures ran to the 1000-iteration limit with constraint violation 1e4, 2026-12-22)
WARM_ROUND_ITERATIONS = 300
ATTEMPT_ITERATIONS = 400
# Check points per interval from the start when a mesh's exchange fails. Nodes-only rows
# first: 3 everywhere made a bang-bang optimum degenerate (the point mass's exact 16 x 5
# plan did not converge in 1800 iterations, paper-2's 12 x 5 not in 400), but where the
# polynomials wiggle between the nodes the exchange chased the excess from point to
# point until IPOPT diverged (J 1e4 % over on a 32 m climb), which 3 from the start
# solved in 10 s (2026-12-22).
FALLBACK_DENSE_POINTS = 3
# A finer mesh's first solve whose t_f is this much above the last mesh's found another,
# worse local optimum, not a refinement: the next attempt is tried. Splitting elements
# keeps (nearly) every coarse polynomial, so t_f rises only where the coarse mesh flew
# between its nodes what the dynamics do not allow (the quadrotor's gates-4: +4 % from
# 10 x 5 to 20 x 5). paper-2's 22 x 5 from the guess stopped at 44.5 s after 18.88 s
# on 16 x 5, and the refinement spent two more meshes climbing back (2026-12-25).
WORSE_THAN_LAST = 0.10
# ... and this much above is rejected even against an uncertified last plan: five
# corpus HeLion hops at 4cdb7ac took such optima, held at the last plan's joints from
# the guess (c28: 1580 s, IPOPT's acceptable level, after 13.86 s; 2026-12-25)
FAR_WORSE_THAN_LAST = 0.5
# A failed warm round's restart from the guess may take this many times the warm round's
# seconds per iteration, over ATTEMPT_ITERATIONS, at least FROM_GUESS_MIN_S (IPOPT's
# max_wall_time, checked once per iteration). From the guess, the check-point rows make
# the Jacobian nearly rank-deficient: a quadrotor hop's 8 x 5 (+135 check points) ran
# with Hessian regularisation 1e7-1e8 and MUMPS re-allocating, 1-10 s per iteration
# against 0.03 s warm; paper-2's 22 x 5 (+36) took 231 s for one iteration (2026-12-25).
# At most FROM_GUESS_MAX_S: the one success from the guess on record took 316 iterations
# of a point mass (16-41 s); paper-2's 22 x 5 ran 14 iterations in 422 s.
FROM_GUESS_PACE = 2.0
FROM_GUESS_MIN_S = 10.0
FROM_GUESS_MAX_S = 120.0


def initial_mesh(problem: Problem) -> Mesh:
    """One element of the model's degree per its seconds of the guess's duration (degree 5
    per ~1.6 s unless the model says otherwise: the quadrotor's motor lag wants degree 8),
    at least 30 node intervals (6 elements of degree 5, 4 of degree 8: a quadrotor hop's
    7 x 8 ran 400 iterations where 4 x 8 took 288) and at most 30 elements (with
    waypoints at least two per leg between them)."""
    duration = guess_profile(problem).duration_s
    degree = problem.model.plan_degree
    per_s = problem.model.plan_seconds_per_element
    least = max(math.ceil(30 / degree), 2 * (len(problem.waypoints) + 1))
    return Mesh(int(min(max(30, least), max(least, round(duration / per_s)))), degree)


def solve(problem: Problem, method: Method | None = None,
          progress: Progress | None = None) -> Plan:
    """The plan of ``problem``: on ``method.mesh`` when given, else self-refined."""
    method = method or Method()
    t0 = time.perf_counter()
    if method.mesh is not None:
        plan = solve_on_mesh(problem, method, progress, cap_attempts=False)
        return _with_refinement(plan, [_mesh_record(plan)], None, True, t0, True)
    mesh = initial_mesh(problem)
    fractions: FloatArray | None = None
    history: list[dict[str, Any]] = []
    best: Plan | None = None
    change = math.nan  # no finer mesh compared yet
    for i in range(method.max_meshes):
        if progress is not None:
            progress(f"mesh {i + 1}: {mesh.describe()} ({mesh.node_count} nodes)")
        fresh_after: str | None = None
        try:
            plan = solve_on_mesh(problem, replace(method, mesh=mesh), progress, best,
                                 fractions, confirms=_confirms(best, method))
        except SolveError as err:
            if best is None:
                bigger = Mesh(math.ceil(1.5 * mesh.segments), mesh.degree)
                if i > 0 or bigger.node_count > method.max_nodes:
                    raise
                # the first mesh too coarse for IPOPT: once more, half as many elements
                # again, from the guess (a 11 m point-mass hop past three obstacles on
                # the line: 6 x 5 ran 1400 iterations, J at the hover ends 1e-3 off)
                if progress is not None:
                    progress(f"  the first mesh did not converge: {bigger.describe()} from "
                             "the guess")
                history.append({"mesh": mesh.describe(), "nodes": mesh.node_count,
                                "failed": str(err)})
                mesh = bigger
                continue
            # the finer mesh afresh, as a pinned one starts: from the guess, its joints at
            # the guess's switches. The last plan's element split held a 14 x 5 point-mass
            # hop's every attempt off (t_f 41.7 s, violation 26) where this split took 80
            # iterations (2026-12-22)
            if progress is not None:
                progress("  from the last plan it did not converge: the same mesh from the "
                         "guess, its joints at the guess's switches")
            try:
                plan = solve_on_mesh(problem, replace(method, mesh=mesh), progress)
            except SolveError as err2:
                history.append({"mesh": mesh.describe(), "nodes": mesh.node_count,
                                "failed": f"{err}; from the guess too: {err2}"})
                break
            if rejected_against(plan.tf_s, best, method):
                history.append({"mesh": mesh.describe(), "nodes": mesh.node_count,
                                "failed": f"{err}; from the guess: t_f {plan.tf_s:.4f} s, "
                                          f"another local optimum than the last mesh's "
                                          f"{best.tf_s:.4f} s"})
                break
            fresh_after = str(err)
        history.append(_mesh_record(plan))
        if fresh_after is not None:
            history[-1]["from_guess_after"] = fresh_after
        if method.moving_mesh and plan.solver.get("joints") == "held":
            # the joints could not move on this mesh: hold them on the finer ones too
            # rather than spend ATTEMPT_ITERATIONS on each
            method = replace(method, moving_mesh=False)
        why: str | None = None  # why this mesh's plan is no step of the refinement
        if best is not None:
            here = plan.tf_s / best.tf_s - 1.0
            history[-1]["tf_change"] = here
            why = not_taken(plan, best, method)
            if why is not None:
                history[-1]["not_taken"] = why
                if progress is not None:
                    progress(f"  {why}")
            else:
                change = here
        if why is None:
            last, best = best, plan
            if (not math.isnan(change) and abs(change) <= method.tolerances.tf_change
                    and last is not None and _dense_over(plan, method)
                    and not _dense_over(last, method)):
                # the finer mesh confirms the last mesh's t_f but its exchange failed, so
                # its plan exceeds a bound between nodes: the last, certified plan stands
                # (paper-2's 22 x 5: a failed second round left 2.17 %, where 16 x 5 held
                # 0.49 % at a t_f 0.001 % away; 2026-12-25)
                history[-1]["kept_previous"] = (f"dense {100 * _dense(plan):.2f} % here; the "
                                                f"last mesh's plan kept")
                best = last
            if not math.isnan(change) and abs(change) <= method.tolerances.tf_change:
                # t_f has settled; refine on while the exact model flies off the path (the
                # dense rows hold by the exchange; the RK check is the other tolerance)
                rk = _rk_deviation_m(best)
                history[-1]["rk_m"] = rk
                if rk is None or rk <= method.tolerances.rk_m or best is last:
                    break  # (a kept plan's finer mesh was solved already)
                if progress is not None:
                    progress(f"  t_f settled, but the exact model is {100 * rk:.1f} cm off the "
                             f"path (> {100 * method.tolerances.rk_m:g} cm): refining on")
        # from this mesh's plan: the one just taken (a kept plan stopped above), or the
        # one not taken, which is the finer
        mesh, fractions = refined_mesh(problem, plan)
        if mesh.node_count > method.max_nodes:
            history.append({"mesh": mesh.describe(), "nodes": mesh.node_count,
                            "failed": f"over max_nodes {method.max_nodes}"})
            break
    assert best is not None
    return _with_refinement(best, history, change, False, t0,
                            abs(change) <= method.tolerances.tf_change)


def _dense(plan: Plan) -> float:
    value = plan.solver.get("dense_max_excess")
    return math.inf if value is None else float(value)


def _dense_over(plan: Plan, method: Method) -> bool:
    """Whether ``plan`` exceeds a bound between its nodes by more than the tolerance."""
    return not _dense(plan) <= method.tolerances.dense_excess


# each plan's RK deviation, once: the refinement asks for the last plan's at every
# failed round, rejection and settling check (a HeLion plan's integration takes seconds)
_RK_M: weakref.WeakKeyDictionary[Plan, float | None] = weakref.WeakKeyDictionary()


def _rk_deviation_m(plan: Plan) -> float | None:
    """The validation's open-loop exact-model deviation of ``plan`` (None: no model)."""
    from planner.validate import model_for, rk_deviation

    if plan in _RK_M:
        return _RK_M[plan]
    model = model_for(plan.model)
    value = (None if model is None
             else float(rk_deviation(plan, model)["rk_max_position_deviation_m"]))
    _RK_M[plan] = value
    return value


def _mesh_record(plan: Plan) -> dict[str, Any]:
    s = plan.solver
    return {"mesh": plan.problem["method"]["mesh"], "nodes": plan.node_count,
            "tf_s": plan.tf_s, "iterations": s["iterations"], "wall_time_s": s["wall_time_s"],
            "exchange_rounds": s.get("exchange_rounds", 0),
            "check_points": s.get("check_points", 0),
            "dense_max_excess": s.get("dense_max_excess"),
            # each IPOPT run: its t_f and seconds (build + solve), for the trade-off
            "stages": [{"stage": st["stage"], "success": st["success"], "tf_s": st["tf_s"],
                        "seconds": st.get("build_s", 0.0) + st.get("solve_s", 0.0)}
                       for st in s.get("stages", [])]}


def _with_refinement(plan: Plan, history: list[dict[str, Any]], change: float | None,
                     pinned: bool, t0: float, converged: bool) -> Plan:
    """``converged``: pinned, or t_f settled within its tolerance on the last mesh. The
    stops' dwells are inserted here (planner.plan.with_dwells), after the meshes."""
    plan = with_dwells(plan)
    solver = dict(plan.solver)
    solver["refinement"] = {"pinned": pinned, "meshes": history,
                            "tf_change": None if change is None or math.isnan(change)
                            else change, "converged": bool(converged)}
    solver["total_wall_time_s"] = time.perf_counter() - t0
    return plan.replace(solver=solver)


def refined_mesh(problem: Problem, plan: Plan) -> tuple[Mesh, FloatArray]:
    """The next mesh and its elements' shares of t_f: the third of the plan's elements
    with the largest dynamics residual between their nodes each split in two (degrees
    kept). Splitting inside elements keeps every joint, so each waypoint's too: the
    legs between them count the halves."""
    residual = element_residuals(problem, plan)
    k = len(plan.segments)
    worst = set(np.argsort(residual)[::-1][:max(1, math.ceil(k / 3))].tolist())
    degrees: list[int] = []
    shares: list[float] = []
    for i, seg in enumerate(plan.segments):
        n = 2 if i in worst else 1
        degrees += [seg.tau.size - 1] * n
        shares += [(seg.t1_s - seg.t0_s) / n] * n
    mesh = (Mesh.of_degrees(degrees) if len(set(degrees)) > 1
            else Mesh(len(degrees), degrees[0]))
    if plan.waypoints:
        cuts = [0] + [w.joint for w in plan.waypoints] + [k]
        legs = tuple(sum(2 if i in worst else 1 for i in range(a, b))
                     for a, b in itertools.pairwise(cuts))
        mesh = replace(mesh, legs=legs)
    d = np.asarray(shares)
    return mesh, np.asarray(d / d.sum())


def element_residuals(problem: Problem, plan: Plan, per_interval: int = 4) -> FloatArray:
    """Per element: the largest |x' - f(x, u)| between its nodes, each state scaled by the
    largest |x'| of the plan (the collocation defect an element leaves unresolved)."""
    import casadi as ca

    from planner.validate import sample_points

    model = problem.model
    _, X, U, seg_of, _ = sample_points(plan, per_interval)
    xs = ca.SX.sym("x", X[0].shape[1])
    us = ca.SX.sym("u", U[0].shape[1])
    f = ca.Function("f", [xs, us], [model.f(xs, us, ca.DM(list(problem.wind_ned_m_s)),
                                            0.02)]).map(X[0].shape[0])
    fx = np.asarray(f(X[0].T, U[0].T)).T
    scale = np.maximum(np.max(np.abs(X[1]), axis=0), 1e-3)
    err = np.max(np.abs(X[1] - fx) / scale, axis=1)
    return np.array([float(np.max(err[seg_of == k], initial=0.0))
                     for k in range(len(plan.segments))])


def solve_on_mesh(problem: Problem, method: Method, progress: Progress | None = None,
                  warm: Plan | None = None, fractions: FloatArray | None = None,
                  cap_attempts: bool = True,
                  confirms: Callable[[float], bool] | None = None) -> Plan:
    """One mesh, with the bound exchange (module doc); ``warm``: the last mesh's plan
    (the start of its first attempts, :func:`_first_solve`); ``confirms(t_f)``: whether
    a t_f settles the refinement on a certified last plan, which then stands, so a
    failed exchange round ends the mesh without its restarts; ``fractions``: the
    elements' initial shares of t_f; ``cap_attempts``: a first-solve attempt with a
    fallback behind it stops at ATTEMPT_ITERATIONS (off for a pinned mesh, whose
    moving-joint solves in tests/planner/test_refine.py need more than 400)."""
    assert method.mesh is not None
    t0 = time.perf_counter()
    plugin, opts = solver_options(method)
    if fractions is None:
        fractions = _fractions(problem, method)
    stages: list[dict[str, Any]] = []
    checks: list[list[FloatArray]] = []
    tr = Transcription(problem, method, fractions)
    sol, moving = _first_solve(problem, method, tr, plugin, opts, stages, progress, warm,
                               ATTEMPT_ITERATIONS if cap_attempts else method.max_iterations)
    plan = _plan(problem, method, tr, sol, stages, plugin, t0, moving)
    rounds = 0
    failed = False
    for _ in range(method.exchange_rounds):
        excess = _excess(plan)
        new = exchange_points(plan, excess, method.exchange_threshold, checks)
        if progress is not None:
            progress(f"  worst excess between nodes: {_worst_line(excess[2])}")
        if not any(p.size for p in new):
            break
        checks.append(new)
        rounds += 1
        tr2 = tr.extended(new)  # the last round's NLP and its derivatives, + these rows
        lbg, ubg = _bounds(tr2, moving)
        lam_g = np.concatenate([np.asarray(sol["lam_g"]).reshape(-1),
                                np.zeros(tr2.lbg.size - tr.lbg.size)])
        name = f"exchange round {rounds} (+{sum(p.size for p in new)} check points)"
        warm_opts = _capped({**opts, **WARM_START_OPTIONS}, plugin, WARM_ROUND_ITERATIONS)
        sol2, report = run_stage(name, tr2, tr2.nlp, plugin, warm_opts, lbg, ubg, progress,
                                 sol["x"], sol["lam_x"], lam_g)
        stages.append(report)
        if not report["success"] and confirms is not None and confirms(plan.tf_s):
            # this mesh's t_f settles the refinement on the last, certified plan, which
            # stands (solve): its restarts would buy nothing (paper-2's 22 x 5 spent
            # 9 of 12.5 minutes on them, 2026-12-25)
            if progress is not None:
                progress(f"  t_f {plan.tf_s:.4f} s confirms the last mesh's; the "
                         f"restarts skipped")
            break
        if not report["success"]:
            # afresh from the guess, IPOPT's own start: on a diagonal point-mass hop's
            # 10 x 5 (+65 check points) every warm start (multipliers at mu 1e-6, 1e-4,
            # 1e-3, monotone; the point alone from mu 1e-2) ran 600 iterations without
            # converging, this took 316 to a t_f 0.4 % below the warm one (2026-12-22)
            budget_s = _restart_budget_s(report)
            sol2, report = run_stage(f"{name}, from the guess", tr2, tr2.nlp, plugin,
                                     _budgeted(_capped(opts, plugin, ATTEMPT_ITERATIONS),
                                               plugin, budget_s),
                                     lbg, ubg, progress, tr2.w0)
            stages.append(report)
            if not report["success"]:
                failed = True
                break
        tr, sol = tr2, sol2
        plan = _plan(problem, method, tr, sol, stages, plugin, t0, moving)
    if failed and method.dense_points < FALLBACK_DENSE_POINTS:
        if progress is not None:
            progress(f"  the exchange failed: {method.mesh.describe()} again with "
                     f"{FALLBACK_DENSE_POINTS} check points per interval from the start")
        # each of its stages held to the pace of this mesh's first solve, as the restart
        # from the guess is: on the quadrotor hop's 8 x 5 its first attempt ran 10-20 s
        # per iteration against 0.015 s (2026-12-25)
        budget_s = _restart_budget_s(stages[0])
        if method.max_wall_time_s:
            budget_s = min(budget_s, method.max_wall_time_s)
        try:
            again = solve_on_mesh(problem, replace(method, dense_points=FALLBACK_DENSE_POINTS,
                                                   max_wall_time_s=budget_s),
                                  progress, warm, fractions, cap_attempts)
        except SolveError:
            again = None  # keep the last certified plan; its verdict says what it exceeds
        if again is not None:
            solver = dict(again.solver)
            solver["stages"] = stages + list(solver.get("stages", []))
            solver["wall_time_s"] = time.perf_counter() - t0
            return again.replace(solver=solver)
    if plan.tf_s > problem.tf_max_s * (1 + 1e-9):
        raise SolveError(f"the plan of {problem.name} takes {plan.tf_s:.3f} s, more than "
                         f"tf_max_s {problem.tf_max_s:g} s: infeasible within it; no plan "
                         f"written", {"status": "tf_max_s exceeded"})
    solver = dict(plan.solver)
    solver["exchange_rounds"] = rounds
    solver["check_points"] = int(sum(p.size for c in checks for p in c))
    _, _, each = _excess(plan)
    solver["dense_max_excess"] = max((float(np.max(v, initial=0.0)) for v in each.values()),
                                     default=0.0)
    return plan.replace(solver=solver)


def not_taken(plan: Plan, best: Plan, method: Method) -> str | None:
    """Why a finer mesh's ``plan`` is no step of the refinement after ``best`` (None: it
    is): its exchange failed, so it exceeds a bound between nodes where ``best`` does
    not, and its t_f does not confirm ``best``'s (then :func:`solve` keeps ``best`` and
    stops). The next mesh is refined from ``plan`` but starts from ``best`` and is
    compared with it: a HeLion hop's 10 x 5 left J 31466 % over between nodes at a t_f
    0.28 % below 7 x 5's, and 14 x 5, warm from it and compared with it, failed its
    attempts and did not settle (2026-12-25)."""
    if abs(plan.tf_s / best.tf_s - 1.0) <= method.tolerances.tf_change:
        return None
    if not _dense_over(plan, method) or _dense_over(best, method):
        return None
    return (f"dense {100 * _dense(plan):.2f} % between nodes (its exchange failed): the "
            f"last mesh's plan kept")


def _confirms(last: Plan | None, method: Method) -> Callable[[float], bool] | None:
    """Whether a finer mesh's t_f settles the refinement on ``last``, certified."""
    if last is None:
        return None
    return lambda tf_s: (abs(tf_s / last.tf_s - 1.0) <= method.tolerances.tf_change
                         and certified(last, method))


def _restart_budget_s(paced_by: dict[str, Any]) -> float:
    """Seconds a restart may take: FROM_GUESS_PACE times the pace (seconds per
    iteration) of the stage ``paced_by`` over ATTEMPT_ITERATIONS, within the limits."""
    pace_s = paced_by.get("solve_s", 0.0) / max(1, paced_by.get("iterations", 1))
    return min(FROM_GUESS_MAX_S, max(FROM_GUESS_MIN_S,
                                     FROM_GUESS_PACE * pace_s * ATTEMPT_ITERATIONS))


def rejected_against(tf_s: float, last: Plan, method: Method) -> bool:
    """Whether a finer mesh's ``tf_s`` is another local optimum than ``last``'s, not its
    refinement: WORSE_THAN_LAST above a certified plan, FAR_WORSE_THAN_LAST above any."""
    return ((tf_s > last.tf_s * (1.0 + WORSE_THAN_LAST) and certified(last, method))
            or tf_s > last.tf_s * (1.0 + FAR_WORSE_THAN_LAST))


def certified(plan: Plan, method: Method) -> bool:
    """Whether ``plan`` holds its bounds between nodes and the exact model follows it
    (RK): only then is a finer mesh far above its t_f another optimum, not the coarse
    mesh's optimism (a pointed quadrotor hop: 6 x 5 at 5.006 s flew 14.6 cm off its path
    open loop, and 8 x 5's 5.531 s was rejected against it; 2026-12-25)."""
    if _dense_over(plan, method):
        return False
    rk = _rk_deviation_m(plan)
    return rk is None or rk <= method.tolerances.rk_m


def _capped(opts: dict[str, Any], plugin: str, iterations: int) -> dict[str, Any]:
    """``opts`` with IPOPT's iteration limit lowered to ``iterations`` (never raised)."""
    if plugin != "ipopt":
        return opts
    return {**opts, "ipopt.max_iter": min(int(opts.get("ipopt.max_iter", iterations)),
                                          iterations)}


def _budgeted(opts: dict[str, Any], plugin: str, seconds: float) -> dict[str, Any]:
    """``opts`` with IPOPT's wall-time limit lowered to ``seconds`` (never raised)."""
    if plugin != "ipopt":
        return opts
    limit = opts.get("ipopt.max_wall_time")
    return {**opts, "ipopt.max_wall_time": min(float(limit), seconds) if limit else seconds}


def _fractions(problem: Problem, method: Method) -> FloatArray | None:
    """Initial element split: the guess's jerk switches (align_joints), else equal."""
    assert method.mesh is not None
    if method.align_joints:
        return phase_fractions(guess_profile(problem), method.mesh.segments, method.mesh.legs)
    return None


def _bounds(tr: Transcription, moving: bool) -> tuple[FloatArray, FloatArray]:
    lbg, ubg = tr.lbg.copy(), tr.ubg.copy()
    if not moving:
        lbg[tr.fix_slice] = ubg[tr.fix_slice] = 0.0
    return lbg, ubg


def _first_solve(problem: Problem, method: Method, tr: Transcription, plugin: str,
                 opts: dict[str, Any], stages: list[dict[str, Any]],
                 progress: Progress | None, warm: Plan | None,
                 cap: int) -> tuple[Any, bool]:
    """The mesh's first NLP: joints moving (if the method says so), else held; from the
    warm plan or the guess; with c1_states, a C0 pass then the full NLP warm from it."""
    # Each attempt but the last stops at ``cap`` iterations: a failed one costs at most
    # that, not the 1000-iteration limit (96 s on a 15 x 5 HeLion mesh).
    attempts: list[tuple[str, bool, Any, dict[str, Any]]] = []
    point = warm_start(tr, warm) if warm is not None else None
    warm_opts = {**opts, **WARM_POINT_OPTIONS} if plugin == "ipopt" else opts
    if method.moving_mesh:
        # the joints free first: the switches of a bang-bang plan move with the mesh, and
        # held joints left t_f 1-1.5 % above the moving ones' on a HeLion hop (2026-12-22)
        if point is not None:
            attempts.append(("joints moving, warm from the last plan", True, point,
                             _capped(warm_opts, plugin, cap)))
        else:
            attempts.append(("joints moving", True, tr.w0, _capped(opts, plugin, cap)))
    if point is not None:
        attempts.append(("joints held at the last plan's", False, tr.w0,
                         _capped(opts, plugin, cap)))
        # capped too: the refinement starts the mesh afresh from the guess after it
        attempts.append(("joints held, warm from the last plan", False, point,
                         _capped(warm_opts, plugin, cap)))
    else:
        attempts.append(("joints held", False, tr.w0, opts))
    for name, moving, x0, o in attempts:
        sol = _solve_c0_c1(name, tr, plugin, o, opts, stages, progress, moving, x0)
        report = stages[-1]
        if (report["success"] and warm is not None
                and rejected_against(report["tf_s"], warm, method)):
            report["success"] = False
            report["rejected"] = (f"t_f {report['tf_s']:.4f} s, "
                                  f"{100 * (report['tf_s'] / warm.tf_s - 1):.0f} % above the "
                                  f"last mesh's {warm.tf_s:.4f} s: another local optimum")
            if progress is not None:
                progress(f"  rejected: {report['rejected']}")
        if report["success"]:
            return sol, moving
    raise not_converged(method, f"on {problem.name}, mesh {tr.method.mesh.describe()}"
                        if tr.method.mesh else f"on {problem.name}", stages)


def _solve_c0_c1(name: str, tr: Transcription, plugin: str, opts: dict[str, Any],
                 base_opts: dict[str, Any], stages: list[dict[str, Any]],
                 progress: Progress | None, moving: bool, x0: Any) -> Any:
    lbg, ubg = _bounds(tr, moving)
    if not (tr.c0_mask.size and not tr.c0_mask.all()):
        sol, report = run_stage(name, tr, tr.nlp, plugin, opts, lbg, ubg, progress, x0)
        stages.append(report)
        return sol
    mask = tr.c0_mask
    sol0, report = run_stage(f"{name}, C0 joints", tr, tr.nlp_c0, plugin, opts, lbg[mask],
                             ubg[mask], progress, x0)
    stages.append(report)
    if not report["success"]:
        return sol0
    lam_g = np.zeros(lbg.size)
    lam_g[mask] = np.asarray(sol0["lam_g"]).reshape(-1)
    warm_opts = {**base_opts, **WARM_START_OPTIONS} if plugin == "ipopt" else base_opts
    sol, report = run_stage(f"{name}, C1 joints", tr, tr.nlp, plugin, warm_opts, lbg, ubg,
                            progress, sol0["x"], sol0["lam_x"], lam_g)
    stages.append(report)
    if report["success"]:
        return sol
    # the full NLP from the start point, IPOPT's own start (on paper-1's 8 x 5 the warm
    # C1 pass took 1472 iterations where this takes 501; on 16 x 5 only the two passes
    # converged, 2026-12-15)
    sol, report = run_stage(f"{name}, C1 joints from the guess", tr, tr.nlp, plugin,
                            base_opts, lbg, ubg, progress, x0)
    stages.append(report)
    return sol


def _plan(problem: Problem, method: Method, tr: Transcription, sol: Any,
          stages: list[dict[str, Any]], plugin: str, t0: float, moving: bool) -> Plan:
    values = tr.decode(np.asarray(sol["x"]).reshape(-1))
    build = sum(s.get("build_s", 0.0) for s in stages)
    info = solver_info(method, plugin, stages, tr, sol, build, time.perf_counter() - t0 - build)
    info["joints"] = "moving" if moving else "held"
    return package(problem, method, tr, values, info)


def _worst_line(each: dict[str, FloatArray]) -> str:
    name, worst = max(((k, float(np.max(v, initial=0.0))) for k, v in each.items()),
                      key=lambda kv: kv[1], default=("-", 0.0))
    return f"{100 * worst:.2f} % ({name})"


def _excess(plan: Plan) -> Any:
    from planner.validate import excess_at_samples

    return excess_at_samples(plan, EXCHANGE_GRID)


def exchange_points(plan: Plan, excess: Any, threshold: float,
                    have: Sequence[Sequence[FloatArray]]) -> list[FloatArray]:
    """Per element, the tau of each local peak where a bound is exceeded by more than
    ``threshold`` on the dense grid (``excess``: planner.validate.excess_at_samples of
    ``plan``) and no check point is yet (within 1e-3 in tau)."""
    seg_of, tau, each = excess
    k = len(plan.segments)
    new: list[list[float]] = [[] for _ in range(k)]
    for values in each.values():
        over = values > threshold
        if not over.any():
            continue
        for e in range(k):
            idx = np.flatnonzero(seg_of == e)
            v = values[idx]
            for j in np.flatnonzero(over[idx]):
                left = v[j - 1] if j > 0 else -np.inf
                right = v[j + 1] if j + 1 < v.size else -np.inf
                if v[j] >= left and v[j] >= right:
                    t = float(tau[idx][j])
                    if abs(t) > 0.999:
                        # a peak at the element's end: a check point at the end node
                        # itself, this element's side of the joint (at 0.999 a degree-5
                        # velocity's J stayed 2.4 % over at three joints, 2026-12-22);
                        # none at the hover ends, whose rows hold them already
                        t = math.copysign(1.0, t)
                        if (e == 0 and t < 0) or (e == k - 1 and t > 0):
                            continue
                    new[e].append(t)
    out = []
    for e in range(k):
        known = np.concatenate([np.asarray(c[e]) for c in have] + [np.zeros(0)])
        candidates = sorted(set(new[e]))
        if candidates and known.size == 0:
            # an element's first excess: check points all along it (the excess moves to
            # a neighbouring point when only its peak is held), then the peaks
            nodes = plan.segments[e].tau
            s = np.arange(1, ELEMENT_POINTS + 1) / (ELEMENT_POINTS + 1)
            candidates = sorted(set(candidates) | set(
                (nodes[:-1, None] + s[None, :] * np.diff(nodes)[:, None]).ravel().tolist()))
        pts: list[float] = []
        for t in candidates:
            if np.all(np.abs(known - t) > 1e-3) and all(abs(p - t) > 1e-3 for p in pts):
                pts.append(t)
        out.append(np.asarray(pts, dtype=float))
    return out
