"""Where paper-2's time over the jerk-limited bound goes, and what its control rates cost.

The bound (18.8491 s) is the point mass's: it switches jerk instantly. For each variant
of paper-2 this solves the example's mesh and method and splits t_f - bound into what
the first metres cost (the lag, against the bound's profile, with which the plan passes
10 m north), what the middle costs (lag at 40 m minus lag at 10 m: ~0 when the plan runs
at the bound's pace there) and what the arrival into the goal's hover trim costs.
Variants: the point mass under the same limits; HeLion as the example poses it; HeLion
with every control-rate bound widened 3x and 10x, nothing else changed; and HeLion with
only the longitudinal cyclic's rate widened 1.3x, which the multipliers of the posed
solve (``solver.limit_sensitivity_s``: 0.87 ms per 1 % of it, 2026-12-16) say should
close about 26 ms to first order. Each row also gives the multipliers' account: what 1 %
more of speed, a, J and of the costliest control rate would save.
"""

from __future__ import annotations

import dataclasses
import time

from planner.examples import example
from planner.kinematics import jerk_limited_profile, lag_behind_profile_s
from planner.models.point_mass import PointMassModel
from planner.plan import Plan
from planner.problem import Method, Problem, hover_to_hover
from planner.solve import SolveError, solve
from planner.validate import validate_plan

DISTANCE_M, V_M_S, A_M_S2, J_M_S3 = 50.0, 3.8, 0.8, 0.85  # paper-2's limits


def _lag_s(plan: Plan, s_m: float) -> float:
    return lag_behind_profile_s(plan, jerk_limited_profile(DISTANCE_M, V_M_S, A_M_S2, J_M_S3),
                                s_m)


def _variants() -> list[tuple[str, Problem]]:
    p2 = example("paper-2").build()
    out = [("point mass, same limits",
            hover_to_hover(PointMassModel(), (0.0, 0.0, -10.0), (DISTANCE_M, 0.0, -10.0),
                           speed_max_m_s=V_M_S, accel_max_m_s2=A_M_S2, jerk_max_m_s3=J_M_S3,
                           state_bounds={}, control_bounds={}, name="paper-2-point-mass")),
           ("HeLion, paper-2 as posed", p2)]
    for factor in (3.0, 10.0):
        wide = {k: (factor * lo, factor * hi) for k, (lo, hi) in p2.control_rate_bounds.items()}
        out.append((f"HeLion, control rates x{factor:g}",
                    dataclasses.replace(p2, control_rate_bounds=wide)))
    lon = dict(p2.control_rate_bounds)
    lo, hi = lon["delta_lon"]
    lon["delta_lon"] = (1.3 * lo, 1.3 * hi)
    out.append(("HeLion, d(delta_lon)/dt x1.3 only",
                dataclasses.replace(p2, control_rate_bounds=lon)))
    return out


def _costliest(plan: Plan) -> str:
    """speed, a, J, then the costliest control rate (they are 10-100x smaller)."""
    sens = plan.solver.get("limit_sensitivity_s") or {}
    parts = [f"{n} {-10.0 * sens[n]:.2f}" for n in ("speed", "a", "J") if n in sens]
    rates = {n: x for n, x in sens.items() if n.startswith("d(")}
    if rates:
        n = min(rates, key=lambda k: rates[k])
        parts.append(f"{n} {-10.0 * rates[n]:.2f}")
    return ", ".join(parts)


def run() -> str:
    ex = example("paper-2")
    bound_s = jerk_limited_profile(DISTANCE_M, V_M_S, A_M_S2, J_M_S3).duration_s
    rows = []
    for label, problem in _variants():
        t0 = time.perf_counter()
        try:
            plan = solve(problem, Method(mesh=ex.mesh, max_wall_time_s=300.0, **ex.method))
        except SolveError as err:
            rows.append(f"| {label} | not converged ({err.stats.get('status')}) | | | | | | | "
                        f"{time.perf_counter() - t0:.1f} |")
            continue
        wall = time.perf_counter() - t0
        v = validate_plan(plan)
        start, middle = _lag_s(plan, 10.0), _lag_s(plan, 40.0) - _lag_s(plan, 10.0)
        end = plan.tf_s - bound_s - _lag_s(plan, 40.0)
        worst = max(v["dense_excess"].items(), key=lambda kv: kv[1], default=("-", 0.0))
        rows.append(f"| {label} | {plan.tf_s:.4f} | {100 * (plan.tf_s / bound_s - 1):.3f} | "
                    f"{1000 * start:.1f} | {1000 * middle:.1f} | {1000 * end:.1f} | "
                    f"{100 * worst[1]:.2f} ({worst[0]}) | {_costliest(plan)} | {wall:.1f} |")
    return "\n".join([
        "### Where paper-2's time over the bound goes",
        "",
        f"paper-2's mesh and method ({ex.mesh.describe()}, "
        f"{', '.join(f'{k}={v}' for k, v in ex.method.items())}); bound {bound_s:.4f} s. "
        "Start: lag behind the bound's profile at 10 m north; middle: its change from 10 m "
        "to 40 m; end: the rest (arriving into the goal's hover trim). Dense: worst excess "
        "over every bound at 20 points per node interval. 1 % more saves: t_f saved per "
        "1 % more of speed, a, J and of the costliest control rate, first order, from the "
        "solve's multipliers (solver.limit_sensitivity_s).",
        "",
        "| variant | t_f (s) | over bound (%) | start (ms) | middle (ms) | end (ms) "
        "| dense (%) | 1 % more saves (ms) | wall (s) |",
        "|---|---|---|---|---|---|---|---|---|",
        *rows,
    ])
