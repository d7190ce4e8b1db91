"""Planner benchmark: convergence in the node budget, and mintraj against rockit.

Run with OMP_NUM_THREADS=1 (the Makefile sets it). Each solve is capped in wall time
(``CAP_S``) so the whole module stays within ~15 minutes on a loaded 2-core machine; a
capped or failed solve is reported with its status, never as a result.
"""

from __future__ import annotations

import math
import time
from dataclasses import replace
from typing import Any

import casadi as ca
import numpy as np

from planner.examples import EXAMPLES
from planner.problem import Mesh, Method, Problem
from planner.solve import SolveError, solve
from planner.transcription import guess_profile, kinematic_guess, mesh_matrices
from planner.validate import validate_plan

NODE_BUDGETS = (20, 40, 60, 80, 120)
DEGREE = 5
CAP_S = 120.0


def _capped(method: Method) -> Method:
    return replace(method, max_iterations=1000, max_wall_time_s=CAP_S)


def _mintraj_row(name: str, nodes: int) -> list[str]:
    ex = EXAMPLES[name]
    base = Method(mesh=Mesh(max(1, math.ceil(nodes / DEGREE)), DEGREE), **ex.method)
    t0 = time.perf_counter()
    try:
        plan = solve(ex.build(), _capped(base))
    except SolveError as err:
        wall = time.perf_counter() - t0
        return [name, str(nodes), "-", f"{wall:.1f}", str(err.stats.get("iterations", "?")),
                "-", "-", "-", f"not converged ({err.stats.get('status', '?')})"]
    wall = time.perf_counter() - t0
    v = validate_plan(plan)
    worst = max(v["dense_excess"].items(), key=lambda kv: kv[1])
    return [name, str(plan.node_count - 1), f"{plan.tf_s:.4f}", f"{wall:.1f}",
            str(plan.solver["iterations"]), f"{100 * v['rk_max_position_deviation_m']:.1f}",
            f"{100 * v['rk_cubic_spline_deviation_m']:.1f}",
            f"{100 * worst[1]:.2f} ({worst[0]})", str(plan.solver.get("plan_from_stage"))]


def rockit_solve(problem: Problem, intervals: int, smoothing: float) -> dict[str, Any]:
    """The same HeLion problem in rockit: multiple shooting, RK4, same bounds, same guess.

    Only the Table 3 box bounds and the pinned hover ends (paper-1): rockit's controls are
    piecewise constant, so the control-rate, a and J limits of paper-2 have no direct
    counterpart there.
    """
    from rockit import FreeTime, MultipleShooting, Ocp

    t0 = time.perf_counter()
    m = problem.model
    prof = guess_profile(problem)
    mm = mesh_matrices(intervals // 2, 2, 0)
    g = kinematic_guess(problem, mm, prof)
    ocp = Ocp(T=FreeTime(g.tf_s))
    x = ocp.state(len(m.state_names))
    u = ocp.control(len(m.control_names))
    ocp.set_der(x, m.f(x, u, None, smoothing))
    ocp.subject_to(ocp.at_t0(x) == problem.start_state)
    ocp.subject_to(ocp.at_tf(x) == problem.goal_state)
    if problem.start_control is not None:
        ocp.subject_to(ocp.at_t0(u) == problem.start_control)
    for i, n in enumerate(m.state_names):
        lo, hi = problem.state_bounds.get(n, (-math.inf, math.inf))
        if math.isfinite(lo):
            ocp.subject_to(lo <= x[i])
        if math.isfinite(hi):
            ocp.subject_to(x[i] <= hi)
    for i, n in enumerate(m.control_names):
        lo, hi = problem.control_bounds[n]
        ocp.subject_to(lo <= (u[i] <= hi))
    ocp.add_objective(ocp.T)
    tg = mm.node_fraction * g.tf_s
    ocp.set_initial(x, ca.vertcat(*[ca.interpolant(f"g{i}", "linear", [tg], g.states[i])(ocp.t)
                                    for i in range(len(m.state_names))]))
    if problem.start_control is not None:
        ocp.set_initial(u, ca.DM(problem.start_control))
    ocp.solver("ipopt", {"expand": True, "print_time": False, "ipopt.print_level": 0,
                         "ipopt.sb": "yes", "ipopt.max_iter": 400,
                         "ipopt.max_wall_time": CAP_S})
    ocp.method(MultipleShooting(N=intervals, M=1, intg="rk"))
    try:
        sol = ocp.solve()
        tf, status = float(sol.value(ocp.T)), "Solve_Succeeded"
    except RuntimeError as err:
        tf = math.nan
        status = str(err).split("return_status is")[-1].strip(" '.") if "return_status" in \
            str(err) else "failed"
    return {"tf_s": tf, "wall_s": time.perf_counter() - t0, "status": status}


def run() -> str:
    lines = ["## Planner", "",
             "HeLion (planner/models/helion.py), hover to hover north at 10 m, Table 3 "
             "bounds; paper-2 adds the control-rate, |V|, a and J limits. Mesh: "
             f"ceil(N/{DEGREE}) LGL elements of degree {DEGREE} (N intervals, N + 1 nodes), "
             "Galerkin, IPOPT (MUMPS), moving joints with the fixed-joint fallback, "
             f"1000 iterations or {CAP_S:.0f} s of IPOPT per stage at most. Wall time "
             "includes building the NLP. RK: open-loop "
             "exact-model integration under the plan's own control polynomials (RK "
             "cubic: under a cubic spline through the node controls, the seed's choice); "
             "dense: "
             "worst relative excess over all bounds at 20 points per node interval.", "",
             "### Convergence in the node budget", "",
             "| example | N | t_f (s) | wall (s) | iterations | RK dev (cm) | RK cubic (cm) "
             "| dense excess (%) | joints |",
             "|---|---|---|---|---|---|---|---|---|"]
    bound = EXAMPLES["paper-2"].build().kinematic_bound_s()
    for name in ("paper-2", "paper-1"):
        for nodes in NODE_BUDGETS:
            lines.append("| " + " | ".join(_mintraj_row(name, nodes)) + " |")
    lines += ["", f"paper-2 lower bound (jerk-limited rest-to-rest, 50 m, 3.8/0.8/0.85): "
              f"{bound:.4f} s.", "",
              "### mintraj against rockit (same model, bounds, guess and node budget)", ""]
    problem = EXAMPLES["paper-1"].build()
    t0 = time.perf_counter()
    try:
        ours = solve(problem, _capped(Method(mesh=Mesh(16, 5), **EXAMPLES["paper-1"].method)))
        ours_txt = (f"{ours.tf_s:.4f} s, {time.perf_counter() - t0:.1f} s wall, "
                    f"{ours.solver['status']}")
        ours_wall = time.perf_counter() - t0
    except SolveError as err:
        ours_wall = time.perf_counter() - t0
        ours_txt = f"not converged ({err.stats.get('status')}), {ours_wall:.1f} s wall"
    theirs = rockit_solve(problem, 80, Method().smoothing_m_s)
    lines += ["| tool | paper-1, 80 intervals | ", "|---|---|",
              f"| mintraj (16 x 5 Galerkin) | {ours_txt} |",
              f"| rockit (multiple shooting, RK4) | {theirs['tf_s']:.4f} s, "
              f"{theirs['wall_s']:.1f} s wall, {theirs['status']} |", "",
              f"Wall-time ratio mintraj / rockit: {ours_wall / theirs['wall_s']:.2f} "
              "(goal <= 0.5 for a t_f as good; a ratio means little where either did not "
              "converge)."]
    return "\n".join(lines)


if __name__ == "__main__":
    print(run())
    _ = np  # numpy kept for callers that extend the tables
