"""Regenerate tests/data/paper2-12x5.json, the paper-2 plan the flight tests fly.

    nice -n 19 .venv/bin/python scripts/regen_paper2_plan.py      (or: make paper2-plan)

Runs the real ``mintraj plan --example paper-2 --segments 12 --degree 5`` of this
checkout (pinned to the first mesh the planner picks: a third of the time of the plain
command's refinement) and writes, beside the plan, ``paper2-12x5.source.json``: the
command, the commit it was run at, the last commit that changed planner/ and planner/'s
git tree (which a rebase keeps), the files of planner/ and mintraj/ changed but not
committed (if any), the date, t_f and the verdict. The planner's solve is tested on its own by
tests/planner/test_examples.py; the flights only need a valid plan, so they load this file
instead of solving one per test run. tests/test_stored_plan.py checks that it still
loads and that `mintraj validate` still passes it.
"""

from __future__ import annotations

import datetime
import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PLAN = ROOT / "tests" / "data" / "paper2-12x5.json"
SOURCE = PLAN.with_name("paper2-12x5.source.json")
ARGS = ("plan", "--example", "paper-2", "--segments", "12", "--degree", "5")


def _git(*args: str) -> str:
    return subprocess.run(["git", *args], cwd=ROOT, capture_output=True, text=True,
                          check=True).stdout.rstrip()


def main() -> int:
    env = {**os.environ, "MAVLINK20": "1", "OMP_NUM_THREADS": "1"}
    commit = _git("rev-parse", "HEAD")
    # the planner's code by content (a rebase keeps it) and the last commit that changed it
    planner_tree = _git("rev-parse", "HEAD:planner")
    planner_commit = _git("log", "-1", "--format=%H", "--", "planner")
    # the code that makes the plan: anything changed there and not committed is named
    changed = _git("status", "--porcelain", "--", "planner", "mintraj").splitlines()
    started = datetime.datetime.now(datetime.UTC)
    # mintraj plan writes only a valid plan, and atomically: a failed run leaves the old one
    done = subprocess.run([sys.executable, "-m", "mintraj", *ARGS, "--out",
                           str(PLAN.relative_to(ROOT))], cwd=ROOT, env=env)
    if done.returncode != 0:
        print(f"regen_paper2_plan: mintraj plan exited {done.returncode}; "
              f"{PLAN.name} left as it was", file=sys.stderr)
        return done.returncode
    plan = json.loads(PLAN.read_text())
    source = {
        "command": "mintraj " + " ".join(ARGS) + f" --out {PLAN.relative_to(ROOT)}",
        "commit": commit,
        "planner_last_changed_in": planner_commit,
        "planner_tree": planner_tree,
        "uncommitted_in_planner_or_mintraj": [line[3:] for line in changed],
        "date": started.strftime("%Y-%m-%d"),
        "tf_s": plan["tf_s"],
        "verdict": plan["validation"]["verdict"],
        "solver_wall_time_s": plan["solver"].get("total_wall_time_s"),
    }
    SOURCE.write_text(json.dumps(source, indent=2) + "\n")
    print(f"regen_paper2_plan: {PLAN.relative_to(ROOT)} t_f {plan['tf_s']:.4f} s at "
          f"{commit[:7]}" + (f", uncommitted: {', '.join(changed)}" if changed else ""))
    return 0


if __name__ == "__main__":
    sys.exit(main())
