"""Campaigns on Dask: throughput on 1 and 2 workers, the engine's per-task cost, and the
trajectory library's warm start against a cold solve.

The campaign is the issue's 3 plans x 4 seeds x 2 gust levels at full size: three 50 m
hover-to-hover hops (north, east, south; point mass, paper-2's |V|, |a|, |J| limits, the
planner's default 12 x 5 mesh), each flown by the quadrotor in lockstep in calm air and
in 2 m/s gusts with seeds 0..3, landing, replayed with plots: 24 runs, the whole graph
(solves and flights) on an embedded LocalCluster of 1 and then 2 workers, each from an
empty output folder. The same runs on 1 and 2 workers must give the same figures
(lockstep), which is checked here too.
"""

from __future__ import annotations

import os
import statistics
import tempfile
import time
from pathlib import Path
from typing import Any

CAMPAIGN = """
[campaign]
name = "bench"
run_timeout_s = 900
plan_timeout_s = 1800

[[plans]]
name = "hops"
model = "point-mass"
start_ned_m = [0.0, 0.0, -10.0]
displacements_ned_m = [[50.0, 0.0, 0.0], [0.0, 50.0, 0.0], [-50.0, 0.0, 0.0]]
limits = ["paper2"]
method = { segments = 12, degree = 5 }

[limits.paper2]
speed_max_m_s = 3.8
accel_max_m_s2 = 0.8
jerk_max_m_s3 = 0.85

[flights]
vehicles = ["quadrotor"]
gust_m_s = [0.0, 2.0]
seeds = 4
"""

LIBRARY_BASE = {"model": "point-mass", "start_ned_m": [0.0, 0.0, -5.0],
                "goal_ned_m": [20.0, 0.0, -5.0], "speed_max_m_s": 3.8,
                "accel_max_m_s2": 0.8, "jerk_max_m_s3": 0.85,
                "method": {"segments": 6, "degree": 5}}
QUERIES = ([21.0, 0.0, -5.0], [22.0, 0.0, -5.0], [20.0, 2.0, -5.0], [23.0, 2.0, -5.0])


def _load() -> str:
    try:
        one, five, fifteen = os.getloadavg()
        return f"{one:.1f} / {five:.1f} / {fifteen:.1f}"
    except OSError:
        return "?"


def _campaign(root: Path, workers: int) -> tuple[float, list[dict[str, Any]]]:
    import pyarrow.parquet as pq

    from campaign.config import load_campaign
    from campaign.engine import run_campaign

    path = root / "bench.toml"
    path.write_text(CAMPAIGN)
    out = root / f"w{workers}"
    started = time.perf_counter()
    report = run_campaign(load_campaign(path), out, workers=workers)
    wall = time.perf_counter() - started
    assert report.complete, report
    return wall, pq.read_table(out / "results.parquet").to_pylist()


def _engine_round_trip(n: int = 200) -> float:
    """Seconds per no-op task through a 2-worker LocalCluster (submit to result)."""
    from distributed import Client, LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                      dashboard_address=None) as cluster, Client(cluster) as client:
        client.gather(client.map(abs, range(10), pure=False))  # warm up
        started = time.perf_counter()
        client.gather(client.map(abs, range(n), pure=False))
        return (time.perf_counter() - started) / n


def _library() -> list[str]:
    from campaign import planning

    base = planning.cold_solve(LIBRARY_BASE)
    lines = ["| query goal (N, E, D m) | solve | t_f (s) | iterations | wall (s) |",
             "|---|---|---|---|---|"]
    for goal in QUERIES:
        problem = {**LIBRARY_BASE, "goal_ned_m": goal}
        for label, how in (("cold", None), ("warm, joints free", "free"),
                           ("warm, joints held", "plan")):
            started = time.perf_counter()
            try:
                solved = (planning.cold_solve(problem) if how is None else
                          planning.warm_solve(problem, base.plan_json, how))  # type: ignore[arg-type]
                cells = f"{solved.tf_s:.4f} | {solved.iterations}"
            except Exception as err:
                if not planning.is_solve_error(err):
                    raise
                cells = "did not converge | -"
            lines.append(f"| {', '.join(f'{v:g}' for v in goal)} | {label} | {cells} | "
                         f"{time.perf_counter() - started:.2f} |")
    return lines


def run() -> str:
    load_before = _load()
    with tempfile.TemporaryDirectory(prefix="mintraj-campaign-bench-") as tmp:
        root = Path(tmp)
        wall1, rows1 = _campaign(root, 1)
        wall2, rows2 = _campaign(root, 2)
    load_after = _load()
    ok1 = sum(r["status"] == "ok" for r in rows1)
    ok2 = sum(r["status"] == "ok" for r in rows2)
    by_id = {r["run_id"]: r for r in rows1}
    diffs = [abs(r["rms_error_m"] - by_id[r["run_id"]]["rms_error_m"]) for r in rows2
             if r["rms_error_m"] is not None and by_id.get(r["run_id"], {}).get("rms_error_m")
             is not None]
    flights = [r for r in rows2 if r["flight_wall_s"] is not None]
    task_wall = statistics.fmean(r["wall_time_s"] for r in flights)
    flight_wall = statistics.fmean(r["flight_wall_s"] for r in flights)
    round_trip = _engine_round_trip()
    solve = statistics.fmean({r["plan_id"]: r["solve_time_s"] for r in rows2}.values())
    ratio = wall1 / wall2
    lines = [
        "## Campaigns on Dask: 3 plans x 4 seeds x 2 gust levels, 1 and 2 workers",
        "",
        "24 runs (three 50 m point-mass hops on the default 12 x 5 mesh, paper-2's limits; "
        "the quadrotor in lockstep, calm and 2 m/s gusts, seeds 0..3, landing, plots), the "
        "whole graph from an empty folder on an embedded LocalCluster (process workers, one "
        f"thread each). Host shared with other work: load average {load_before} before, "
        f"{load_after} after.",
        "",
        "| workers | wall (s) | runs ok | throughput (runs/min) |",
        "|---|---|---|---|",
        f"| 1 | {wall1:.1f} | {ok1}/24 | {24 / wall1 * 60:.2f} |",
        f"| 2 | {wall2:.1f} | {ok2}/24 | {24 / wall2 * 60:.2f} |",
        "",
        f"- Throughput 2 workers / 1 worker: **{ratio:.2f}x** (goal >= 1.8x on 2 cores).",
        f"- Same runs on 1 and 2 workers: largest RMS difference {max(diffs, default=0):.2e} m "
        f"over {len(diffs)} runs (lockstep: the goal is <= 1 mm).",
        f"- Per run (2 workers): task {task_wall:.2f} s on the worker, of which the flight "
        f"itself (runner.fly in the child process) {flight_wall:.2f} s; the child process and "
        f"sending the files back {task_wall - flight_wall:.2f} s "
        f"({100 * (task_wall - flight_wall) / task_wall:.0f} %). Dask's own cost per task "
        f"(a no-op task, submit to result, 2 workers): {1000 * round_trip:.1f} ms, "
        f"{100 * round_trip / task_wall:.2f} % of a run. Mean solve {solve:.1f} s.",
        "",
        "### Trajectory library: warm start from a neighbour against a cold solve",
        "",
        "The neighbour: 20 m north, point mass, paper-2's limits, 6 x 5 mesh. Each query is "
        "solved cold (the planner's own guess) and warm from the neighbour's plan bent onto "
        "the new goal (campaign/planning.py), with the joints free and held.",
        "",
        *_library(),
    ]
    return "\n".join(lines)
