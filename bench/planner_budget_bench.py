"""Planner benchmark: convergence in the node budget, and mintraj against rockit.

Run with OMP_NUM_THREADS=1 (the Makefile sets it). Each IPOPT stage is capped in
iterations (``ITERATIONS``; at N = 120 ``FINE_ITERATIONS``), so that the table says the
same on a slow host as on a fast one; the wall-time caps (``SAFETY_S``, ``FINE_SAFETY_S``)
are only there against a stalled host. The module took 51 min on a 2-core AMD EPYC
host (2026-12-17), most of it the N = 120 rows. A capped or failed solve is reported with
its status, never as a result.
"""

from __future__ import annotations

import math
import time
from dataclasses import replace
from typing import Any

from bench.rockit_peer import CAP_S as PEER_CAP_S  # the same for both tools there
from planner.examples import EXAMPLES
from planner.plan import Plan
from planner.problem import Mesh, Method, Problem
from planner.refine import refine
from planner.solve import SolveError, solve
from planner.validate import validate_plan

NODE_BUDGETS = (20, 40, 60, 80, 120)
DEGREE = 5
ITERATIONS = 1000
# The wall-time cap per stage only guards against a stalled host: in the run of
# 2026-12-17 a 120 s cap stopped paper-2 at N = 80 on a host 2-2.7x slower than the one
# before, where alone it converges in 483 iterations (117 s).
SAFETY_S = 900.0
# N = 120 from the guess needs more than the cap: paper-1's C0 pass took 2854 iterations
# and its C1 pass 272 (t_f 19.0825 s, 674 s alone, measured 2026-12-17), so it gets
# FINE_SAFETY_S and FINE_ITERATIONS. paper-2's moving-joint solve had not converged after
# 3000 iterations (18 min; its fixed-joint fallback then stalls in IPOPT's inertia
# correction, regularization 1e16, MUMPS reallocating), so its cold row is a short probe
# (COLD_PROBE_S, below) and a second row refines its own N = 60 plan, every element
# halved, the joints held (GPOPS-II's route to a finer mesh; planner/refine.py).
FINE_NODES = 120
FINE_SAFETY_S = 1800.0
FINE_ITERATIONS = 4000
REFINED_FROM = {"paper-2": 60}
# paper-2's cold solve at N = 120 is kept in the table to show that it fails there; it
# runs up to four stages (moving and fixed joints, each with its restart from the guess)
# and the fixed-joint ones stall, so it keeps a short wall cap (a row that says "not
# converged" either way).
COLD_PROBE_S = 120.0


def _capped(method: Method, cap_s: float, iterations: int = ITERATIONS) -> Method:
    return replace(method, max_iterations=iterations, max_wall_time_s=cap_s)


def _row(name: str, plan: Plan, wall: float, how: str) -> list[str]:
    v = validate_plan(plan)
    worst = max(v["dense_excess"].items(), key=lambda kv: kv[1])
    return [name, str(plan.node_count - 1), f"{plan.tf_s:.4f}", f"{wall:.1f}",
            str(plan.solver["iterations"]), f"{100 * v['rk_max_position_deviation_m']:.1f}",
            f"{100 * v['rk_cubic_spline_deviation_m']:.1f}",
            f"{100 * worst[1]:.2f} ({worst[0]})", how]


def _failed_row(name: str, nodes: int, wall: float, err: SolveError) -> list[str]:
    return [name, str(nodes), "-", f"{wall:.1f}", str(err.stats.get("iterations", "?")),
            "-", "-", "-", f"not converged ({err.stats.get('status', '?')})"]


def _mesh(nodes: int) -> Mesh:
    return Mesh(max(1, math.ceil(nodes / DEGREE)), DEGREE)


def _mintraj_row(name: str, nodes: int) -> tuple[list[str], Plan | None]:
    ex = EXAMPLES[name]
    base = Method(mesh=_mesh(nodes), **ex.method)
    if nodes < FINE_NODES:
        method = _capped(base, SAFETY_S)
    elif name in REFINED_FROM:
        method = _capped(base, COLD_PROBE_S)
    else:
        method = _capped(base, FINE_SAFETY_S, FINE_ITERATIONS)
    t0 = time.perf_counter()
    try:
        plan = solve(ex.build(), method)
    except SolveError as err:
        return _failed_row(name, nodes, time.perf_counter() - t0, err), None
    wall = time.perf_counter() - t0
    return _row(name, plan, wall, str(plan.solver.get("plan_from_stage"))), plan


def _refined_row(name: str, nodes: int, parent: Plan) -> list[str]:
    """``parent`` refined to ``nodes`` intervals: every element halved, joints held."""
    ex = EXAMPLES[name]
    method = _capped(Method(mesh=_mesh(nodes), **ex.method), FINE_SAFETY_S,
                      FINE_ITERATIONS)
    split = tuple(range(len(parent.segments)))
    t0 = time.perf_counter()
    try:
        plan = refine(ex.build(), method, parent, split, joints="plan")
    except SolveError as err:
        return _failed_row(name, nodes, time.perf_counter() - t0, err)
    wall = time.perf_counter() - t0
    return _row(name, plan, wall, f"refined from N = {parent.node_count - 1} (its wall "
                f"time not counted), every element halved, joints held "
                f"({plan.solver['status']})")


def rockit_solve(problem: Problem, intervals: int, smoothing: float) -> dict[str, Any]:
    """The same HeLion problem in rockit (bench/rockit_peer.py): multiple shooting, RK4,
    the same dynamics, pinned ends, boxes, control rates, |V|, a and J limits, guess and
    IPOPT options; tf_s, wall_s, status, iterations and the dense validation."""
    from bench.rockit_peer import rockit_solve as peer_solve

    return peer_solve(problem, intervals, smoothing, max_wall_time_s=PEER_CAP_S)


def run() -> str:
    lines = ["## Planner", "",
             "HeLion (planner/models/helion.py), hover to hover north at 10 m, Table 3 "
             "bounds; paper-2 adds the control-rate, |V|, a and J limits. Mesh: "
             f"ceil(N/{DEGREE}) LGL elements of degree {DEGREE} (N intervals, N + 1 nodes), "
             "Galerkin, IPOPT (MUMPS), moving joints with the fixed-joint fallback, "
             f"{ITERATIONS} IPOPT iterations per stage at most ({SAFETY_S:.0f} s of wall "
             f"time only against a stalled host; N = {FINE_NODES}: {FINE_ITERATIONS} "
             f"iterations, {FINE_SAFETY_S:.0f} s; paper-2's cold N = {FINE_NODES} solve, "
             f"which does not converge, {ITERATIONS} or {COLD_PROBE_S:.0f} s, and a second "
             f"row refines its N = {REFINED_FROM['paper-2']} plan, every element halved, "
             "the joints held). Wall time "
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
        plans: dict[int, Plan | None] = {}
        for nodes in NODE_BUDGETS:
            row, plans[nodes] = _mintraj_row(name, nodes)
            lines.append("| " + " | ".join(row) + " |")
            parent = plans.get(REFINED_FROM.get(name, -1))
            if nodes >= FINE_NODES and parent is not None:
                lines.append("| " + " | ".join(_refined_row(name, nodes, parent)) + " |")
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
              f"{PEER_CAP_S:.0f} s. Wall times include building. rockit's dense excess: every "
              "interval re-integrated from rockit's node state under its own controls "
              "(20 RK4 substeps), worst relative excess over all bounds at the substep "
              "points; at nodes: the same at the shooting nodes only (what rockit "
              "imposes). mintraj's: planner.validate, 20 points per node interval.", ""]
    lines += comparison_lines(comparison(("paper-1", "paper-2"), PEER_CAP_S))
    lines += ["", "Goal: ratio <= 0.5 for a t_f as good; a ratio means little where either "
              "side did not converge."]
    return "\n".join(lines)


if __name__ == "__main__":
    print(run())
