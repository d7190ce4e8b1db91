"""Regenerate the stored plans the flight tests fly (tests/data/README.md).

    nice -n 19 .venv/bin/python scripts/regen_stored_plans.py [NAME ...]   (make stored-plans)

NAME is a key of STORED (default: all). Each runs the real ``mintraj plan`` of this
checkout on a pinned mesh and writes, beside the plan, ``<plan>.source.json``: the
command, the commit it was run at, the last commit that changed planner/ and planner/'s
git tree (which a rebase keeps), the files of planner/ and mintraj/ changed but not
committed (if any), the date, t_f and the verdict. The planner's solves are tested on
their own (tests/planner); the flights only need a valid plan, so they load these files
instead of solving one per test run. tests/test_stored_plan.py checks that each still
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
DATA = ROOT / "tests" / "data"
# name -> (plan file, mintraj arguments): each pinned to a mesh that is valid
STORED: dict[str, tuple[Path, tuple[str, ...]]] = {
    # paper-2 on the first mesh the plain command picks: a third of its refinement's time
    "paper-2": (DATA / "paper2-12x5.json",
                ("plan", "--example", "paper-2", "--segments", "12", "--degree", "5")),
    # gates-4 on its example mesh (12 x 8, 3/2/2/2/3 elements per leg): about 2 minutes
    "gates-4": (DATA / "gates4-12x8.json", ("plan", "--example", "gates-4", "--example-mesh")),
    # survey-point on its example mesh (10 x 10, joints held): about 1.5 minutes
    "survey-point": (DATA / "survey-point-10x10.json",
                     ("plan", "--example", "survey-point", "--example-mesh")),
}


def _git(*args: str) -> str:
    return subprocess.run(["git", *args], cwd=ROOT, capture_output=True, text=True,
                          check=True).stdout.rstrip()


def regen(name: str) -> int:
    plan_path, args = STORED[name]
    source_path = plan_path.with_name(plan_path.stem + ".source.json")
    env = {**os.environ, "MAVLINK20": "1", "OMP_NUM_THREADS": "1"}
    commit = _git("rev-parse", "HEAD")
    # the planner's code by content (a rebase keeps it) and the last commit that changed it
    planner_tree = _git("rev-parse", "HEAD:planner")
    planner_commit = _git("log", "-1", "--format=%H", "--", "planner")
    # the code that makes the plan: anything changed there and not committed is named
    changed = _git("status", "--porcelain", "--", "planner", "mintraj").splitlines()
    started = datetime.datetime.now(datetime.UTC)
    # mintraj plan writes only a valid plan, and atomically: a failed run leaves the old one
    done = subprocess.run([sys.executable, "-m", "mintraj", *args, "--out",
                           str(plan_path.relative_to(ROOT))], cwd=ROOT, env=env)
    if done.returncode != 0:
        print(f"regen_stored_plans: mintraj plan exited {done.returncode}; "
              f"{plan_path.name} left as it was", file=sys.stderr)
        return done.returncode
    plan = json.loads(plan_path.read_text())
    source = {
        "command": "mintraj " + " ".join(args) + f" --out {plan_path.relative_to(ROOT)}",
        "commit": commit,
        "planner_last_changed_in": planner_commit,
        "planner_tree": planner_tree,
        "uncommitted_in_planner_or_mintraj": [line[3:] for line in changed],
        "date": started.strftime("%Y-%m-%d"),
        "tf_s": plan["tf_s"],
        "verdict": plan["validation"]["verdict"],
        "solver_wall_time_s": plan["solver"].get("total_wall_time_s"),
    }
    source_path.write_text(json.dumps(source, indent=2) + "\n")
    print(f"regen_stored_plans: {plan_path.relative_to(ROOT)} t_f {plan['tf_s']:.4f} s at "
          f"{commit[:7]}" + (f", uncommitted: {', '.join(changed)}" if changed else ""))
    return 0


def main(argv: list[str]) -> int:
    names = argv or list(STORED)
    unknown = [n for n in names if n not in STORED]
    if unknown:
        print(f"regen_stored_plans: unknown {', '.join(unknown)}; expected names of "
              f"{', '.join(STORED)}", file=sys.stderr)
        return 2
    for name in names:
        code = regen(name)
        if code != 0:
            return code
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
