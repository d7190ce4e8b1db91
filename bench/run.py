"""`make bench`: run every benchmark module and rewrite BENCHMARKS.md in one go.

Each module ``bench/<name>.py`` has ``run() -> str`` returning its Markdown section
(figures it measured in this run, with ratios against a peer measured in the same run).
Sections are also kept in ``bench/results/<name>.md`` so that one module can be re-run
alone (`mintraj bench stream`) without losing the others' figures.
"""

from __future__ import annotations

import datetime as _dt
import importlib
import os
import platform
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "bench" / "results"
MODULES = ("planner_bench", "planner_gap_bench", "linear_bound_bench", "examples_bench",
           "sitl_bench",
           "stream_bench", "live_bench", "logs_bench", "e2e_bench", "campaign_bench")
# run only by name (`python -m bench.run refine`: about 40 min); their last results are
# kept in BENCHMARKS.md after the planner's
BY_NAME = ("refine_bench", "planner_budget_bench")
ORDER = MODULES[:3] + BY_NAME + MODULES[3:]  # the examples after the planner's


def machine() -> str:
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    try:
        mem_kb = int(Path("/proc/meminfo").read_text().split()[1])
        mem = f"{mem_kb / 1024 / 1024:.0f} GiB"
    except (OSError, ValueError, IndexError):
        mem = "?"
    return (f"{cpu}, {os.cpu_count()} cores, {mem} RAM; {platform.system()} "
            f"{platform.release()}; Python {platform.python_version()}")


def main(names: list[str] | None = None) -> int:
    RESULTS.mkdir(parents=True, exist_ok=True)
    wanted = names or list(MODULES)
    for name in wanted:
        mod_name = name if name.endswith("_bench") else f"{name}_bench"
        try:
            module = importlib.import_module(f"bench.{mod_name}")
        except ModuleNotFoundError as err:
            if err.name == f"bench.{mod_name}":
                print(f"bench: no module bench/{mod_name}.py, skipped", file=sys.stderr)
                continue
            raise
        print(f"bench: running {mod_name} ...", flush=True)
        section = module.run()
        stamp = _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%d %H:%M UTC")
        (RESULTS / f"{mod_name}.md").write_text(
            f"{section.rstrip()}\n\n_Measured {stamp} on {machine()}._\n")
    try:
        commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT,
                                capture_output=True, text=True, timeout=10).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        commit = "?"
    parts = [
        "# mintraj benchmarks",
        "",
        "Written by `make bench` (bench/run.py; `python -m bench.run NAME` reruns one",
        "section); every figure below was measured by the benchmark that wrote it, in the",
        "run and on the machine its section's last line names. Peers are measured in the",
        "same run and compared as ratios.",
        "",
        f"- Last written on: {machine()}",
        f"- Date: {_dt.datetime.now(_dt.UTC).strftime('%Y-%m-%d')}, commit {commit or '?'}",
        f"- OMP_NUM_THREADS={os.environ.get('OMP_NUM_THREADS', 'unset')}",
        "",
    ]
    for name in ORDER:
        path = RESULTS / f"{name}.md"
        if path.exists():
            parts += [path.read_text().rstrip(), ""]
    (ROOT / "BENCHMARKS.md").write_text("\n".join(parts))
    print(f"bench: wrote {ROOT / 'BENCHMARKS.md'}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
