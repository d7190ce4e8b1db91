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

import numpy as np

from planner.examples import EXAMPLES
from planner.problem import Mesh, Method, Problem
from planner.solve import SolveError, solve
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
    """The same HeLion problem in rockit (bench/rockit_peer.py): multiple shooting, RK4,
    the same dynamics, pinned ends, boxes, control rates, |V|, a and J limits, guess and
    IPOPT options; tf_s, wall_s, status, iterations and the dense validation."""
    from bench.rockit_peer import rockit_solve as peer_solve

    return peer_solve(problem, intervals, smoothing, max_wall_time_s=CAP_S)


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
              "### mintraj against rockit (same problem, guess, node budget and IPOPT "
              "options)", ""]
    from bench.rockit_peer import comparison, comparison_lines

    lines += ["rockit (bench/rockit_peer.py): multiple shooting, one RK4 step per interval, "
              "the same smoothed HeLion f, pinned hover ends, Table 3 boxes; controls "
              "piecewise linear (rockit states driven by piecewise-constant rates) as "
              "mintraj's are continuous on both examples; paper-2's rate bounds on the "
              "rates, |V|, a = d|V|/dt and J = da/dt (division by |V| multiplied out) at "
              "the shooting nodes, J = |V''| at the hover ends; mintraj's guess, scales, "
              "IPOPT options, 1000 iterations and "
              f"{CAP_S:.0f} s. Wall times include building. rockit's dense excess: every "
              "interval re-integrated from rockit's node state under its own controls "
              "(20 RK4 substeps), worst relative excess over all bounds at the substep "
              "points; at nodes: the same at the shooting nodes only (what rockit "
              "imposes). mintraj's: planner.validate, 20 points per node interval.", ""]
    lines += comparison_lines(comparison(("paper-1", "paper-2"), CAP_S))
    lines += ["", "Goal: ratio <= 0.5 for a t_f as good; a ratio means little where either "
              "side did not converge."]
    return "\n".join(lines)


if __name__ == "__main__":
    print(run())
    _ = np  # numpy kept for callers that extend the tables
