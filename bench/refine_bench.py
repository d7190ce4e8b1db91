"""paper-2 by mesh refinement: the example's plan, then finer ends, each stage warm.

Not part of `make bench` (about 40 min of one core): `python -m bench.run refine`.
Stage 0 is `mintraj plan --example paper-2`; each next stage is `mintraj plan --refine`
of the last one's plan (planner.refine): first each end element halved and raised to
degree 8 with the joints free (moving from the plan's; held where they stopped if that
does not converge), then the four end elements raised to degree 12 with the joints held,
with the hover-end V'' lifted (README, Planner, "Finer ends") and 9 dense points. Per stage: t_f
and its gap to the jerk-limited bound, IPOPT's iterations and wall time (transcription
included), the RK deviation, the dense check's worst excess and the time with no
kinematic limit active (validation.limit_slack).
"""

from __future__ import annotations

import time
from dataclasses import replace
from typing import Literal

from planner.cli import hp_mesh_arg
from planner.examples import example
from planner.plan import Plan
from planner.problem import Method
from planner.refine import refine
from planner.solve import SolveError, solve
from planner.validate import validate_plan

# (label, split of the previous plan's segments, degrees of the refined mesh, joints)
Joints = Literal["plan", "bound", "free"]
STAGES: tuple[tuple[str, tuple[int, ...], str, Joints], ...] = (
    ("ends halved, degree 8, joints free", (0, 11), "8,8,10x5,8,8", "free"),
    ("ends at degree 12, joints held", (), "12,12,10x5,12,12", "plan"),
)


def _row(label: str, plan: Plan, wall_s: float) -> str:
    v = validate_plan(plan)
    worst = max(v["dense_excess"].items(), key=lambda kv: kv[1])
    s = plan.solver
    slack = v.get("limit_slack") or {}
    return (f"| {label} | {plan.node_count} | {plan.tf_s:.4f} | {100 * s['gap_to_bound']:.3f} "
            f"| {s['iterations']} | {wall_s:.0f} | {100 * v['rk_max_position_deviation_m']:.2f} "
            f"| {100 * worst[1]:.2f} ({worst[0]}) | {slack.get('no_limit_active_s', 0.0):.2f} |")


def run() -> str:
    ex = example("paper-2")
    problem = ex.build()
    lines = [
        "### paper-2 by mesh refinement (bench/refine_bench.py)",
        "",
        "Stage 0: `mintraj plan --example paper-2`; then `mintraj plan --refine` of the last "
        "stage's plan, hover-end V'' lifted, 9 dense points. Wall: "
        "transcription and solve of that stage. Slack: time with none of |V|, a, J within "
        "1 % of its limit. Bound 18.8491 s; goal 0.1 % (18.8679 s).",
        "",
        "| stage | nodes | t_f (s) | over bound (%) | iterations | wall (s) | RK (cm) "
        "| dense worst (%) | slack (s) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    t0 = time.perf_counter()
    plan = solve(problem, Method(mesh=ex.mesh, **ex.method))
    lines.append(_row("0: the example, 12 x 5", plan, time.perf_counter() - t0))
    method = replace(Method(mesh=ex.mesh, **ex.method), dense_points=9, end_jerk_lifted=True,
                     max_iterations=2000)
    for k, (label, split, degrees, joints) in enumerate(STAGES, start=1):
        t0 = time.perf_counter()
        try:
            plan = refine(problem, replace(method, mesh=hp_mesh_arg(degrees)), plan, split,
                          joints)
        except SolveError as err:
            lines.append(f"| {k}: {label} | - | did not converge: {err} | | | "
                         f"{time.perf_counter() - t0:.0f} | | | |")
            break
        lines.append(_row(f"{k}: {label}", plan, time.perf_counter() - t0))
    return "\n".join(lines) + "\n"
