"""The named examples beyond the paper at full size (issue 23), each with its witness.

Each example is solved by the real command line on its own mesh (`mintraj plan --example
NAME --example-mesh`, transcription and validation included in the wall time), and
judged by the same verdict as any plan. Witnesses measured in the same run:

* forest: the same problem without its trunks, same mesh and method (what the trees
  cost; Table 3 gives no straight-line bound);
* gates-4: flown on the SITL quadrotor in 2 m/s gusts (lockstep, so the figures do not
  depend on the host's load), tracking RMS and each gate's flown crossing.
"""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

from planner.examples import EXAMPLES, example
from planner.plan import load_plan
from planner.problem import Method
from planner.solve import SolveError, solve

ROOT = Path(__file__).resolve().parent.parent
NAMES = tuple(n for n in EXAMPLES if not n.startswith("paper-"))
FLIGHT_SEEDS = (0, 1, 2)


def _plan(name: str, out: Path) -> tuple[dict[str, Any] | None, float, str]:
    """(plan file's dict or None, wall s, the verdict line or the failure's last line)."""
    t0 = time.perf_counter()
    done = subprocess.run([sys.executable, "-m", "mintraj", "plan", "--example", name,
                           "--example-mesh", "--quiet", "--out", str(out)], cwd=ROOT,
                          capture_output=True, text=True, timeout=3600)
    wall = time.perf_counter() - t0
    if done.returncode != 0 or not out.exists():
        tail = (done.stdout + done.stderr).strip().splitlines()
        return None, wall, f"exit {done.returncode}: {tail[-1] if tail else ''}"
    data = json.loads(out.read_text())
    return data, wall, data["validation"]["verdict"]["line"]


def _clearance(validation: dict[str, Any]) -> str:
    rows = validation.get("clearances") or []
    if not rows:
        return "-"
    worst = min(rows, key=lambda r: r.get("clearance_m", float("inf")))
    return f"{worst.get('clearance_m', float('nan')):.3f}"


def _without_obstacles(name: str, tf_s: float) -> str:
    ex = example(name)
    problem = ex.build()
    bare = replace(problem, obstacles=())
    t0 = time.perf_counter()
    try:
        plan = solve(bare, Method(mesh=ex.mesh, **ex.method))
    except SolveError as err:
        return f"no obstacles: did not solve ({err})"
    wall = time.perf_counter() - t0
    return (f"no obstacles, same mesh and method: t_f {plan.tf_s:.4f} s ({wall:.0f} s); "
            f"with them {tf_s:.4f} s, {tf_s / plan.tf_s:.3f}x")


def _flown_miss(w: dict[str, Any]) -> str:
    """A gate with a normal: where its plane was crossed, from its centre; any other
    waypoint: the closest flown approach ("none": no flown sample in its window)."""
    value = w.get("plane_miss_m") if w.get("normal_ned") is not None else w.get("flown_miss_m")
    return "none" if value is None else f"{value:.2f}"


def _fly(plan_path: Path, root: Path) -> list[str]:
    from mintraj.runner import FlightSpec, fly

    rows = []
    plan = load_plan(plan_path)
    for seed in FLIGHT_SEEDS:
        out = root / f"flight-{seed}"
        spec = FlightSpec(vehicle="quadrotor", lockstep=True, seed=seed, gust_m_s=2.0)
        outcome = fly(plan, plan_path, spec, out, plots=False)
        metrics = json.loads((out / "metrics.json").read_text()) \
            if (out / "metrics.json").exists() else {"waypoints": []}
        crossings = ", ".join(_flown_miss(w) for w in metrics["waypoints"])
        rms = outcome.rms_position_error_m
        rows.append(f"| {seed} | {'flown' if outcome.passed else 'NOT FLOWN: ' + outcome.reason} "
                    f"| {rms if rms is None else f'{rms:.3f}'} | {crossings} "
                    f"| {'none' if not outcome.gates_missed else len(outcome.gates_missed)} |")
    return rows


def run() -> str:
    root = Path(tempfile.mkdtemp(prefix="mintraj-examples-bench-"))
    lines = [
        "## Named examples at full size (bench/examples_bench.py)",
        "",
        "`mintraj plan --example NAME --example-mesh`, wall time including transcription "
        "and validation; the verdict is the plan file's own.",
        "",
        "| example | mesh | t_f (s) | wall (s) | RK (cm) | min clearance (m) | verdict |",
        "|---|---|---|---|---|---|---|",
    ]
    notes: list[str] = []
    flights: list[str] = []
    for name in NAMES:
        ex = example(name)
        data, wall, verdict = _plan(name, root / f"{name}.json")
        if data is None:
            lines.append(f"| {name} | {ex.mesh.describe()} | - | {wall:.0f} | - | - | {verdict} |")
            continue
        v = data["validation"]
        lines.append(f"| {name} | {ex.mesh.describe()} | {data['tf_s']:.4f} | {wall:.0f} "
                     f"| {100 * v['rk_max_position_deviation_m']:.1f} | {_clearance(v)} "
                     f"| {verdict} |")
        if example(name).build().obstacles:
            notes.append(f"- {name}, {_without_obstacles(name, data['tf_s'])}")
        if data["model"] == "quadrotor" and v["verdict"]["valid"]:
            flights.append(f"{name} ({data['tf_s']:.4f} s), lockstep, 2 m/s gusts:")
            flights += ["", "| seed | flight | RMS (m) | per waypoint: flown miss, a gate's "
                        "plane crossing from its centre (m) | gates missed |",
                        "|---|---|---|---|---|"]
            flights += _fly(root / f"{name}.json", root / name)
            flights.append("")
    return "\n".join([*lines, "", *notes, "", *flights])
