"""Planner benchmark: the plain `mintraj plan` on the paper's examples against a rockit
reference solve timed in the same run, the trade-off of gap against wall time along
the planner's own stages, and the seeded corpus of user problems (bench/corpus.py).

Every solve runs as a user runs it, `mintraj plan --example NAME --out FILE` in a
subprocess (imports, build, solve, refinement and validation in the wall time), one at a
time. The reference is issue 19's: rockit, multiple shooting, 60 intervals, paper-2's
point mass (triple integrator, |V| <= 3.8, per-axis |a| <= 0.8, |jerk| <= 0.85, free
t_f, IPOPT, build included), the median of three runs.
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
PAPER_2_BOUND_S = 18.8490712
TIMEOUT_S = 3600.0
CORPUS_TIMEOUT_S = 900.0


def plain_plan(example: str, extra: tuple[str, ...] = ()) -> dict[str, Any]:
    """`mintraj plan --example NAME` in a subprocess: exit code, wall, the plan file."""
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "plan.json"
        t0 = time.perf_counter()
        done = subprocess.run([sys.executable, "-m", "mintraj", "plan", "--example", example,
                               "--quiet", "--accept-invalid", *extra, "--out", str(out)],
                              capture_output=True, text=True, timeout=TIMEOUT_S, cwd=ROOT,
                              env={**os.environ, "OMP_NUM_THREADS": "1"})
        wall = time.perf_counter() - t0
        plan = json.loads(out.read_text()) if out.exists() else None
    return {"exit": done.returncode, "wall_s": wall, "plan": plan,
            "last_line": (done.stderr or done.stdout).strip().splitlines()[-1:]}


def reference() -> dict[str, Any]:
    """The rockit reference, three runs: median wall and its t_f."""
    from bench.rockit_peer import rockit_reference_s

    runs = [rockit_reference_s() for _ in range(3)]
    return {"tf_s": runs[0][0], "wall_s": statistics.median(w for _, w in runs),
            "walls_s": [w for _, w in runs]}


def _verdict(plan: dict[str, Any] | None) -> str:
    if plan is None:
        return "no plan"
    return str(plan["validation"]["verdict"]["line"])


def example_lines(name: str, run: dict[str, Any], ref_wall_s: float) -> list[str]:
    plan = run["plan"]
    if plan is None:
        return [f"- `{name}`: exit {run['exit']} after {run['wall_s']:.0f} s, no plan "
                f"({' '.join(run['last_line'])})"]
    solver = plan["solver"]
    ref = solver.get("refinement") or {}
    gap = solver.get("gap_to_bound")
    meshes = " -> ".join(f"{m['mesh']} ({m['nodes']} nodes)" for m in ref.get("meshes", []))
    change = ref.get("tf_change")
    return [f"- `mintraj plan --example {name}`: exit {run['exit']}, **{run['wall_s']:.0f} s** "
            f"wall ({run['wall_s'] / ref_wall_s:.0f}x the reference), t_f "
            f"{plan['tf_s']:.4f} s" + (f" ({100 * gap:+.3f} % over the jerk-limited bound)"
                                       if gap is not None else "")
            + f"; meshes {meshes}"
            + (f", t_f moved {100 * abs(change):.3f} % on the last" if change is not None
               else ""),
            f"  - verdict: {_verdict(plan)}"]


def tradeoff_lines(plan: dict[str, Any], bound_s: float | None) -> list[str]:
    """One row per IPOPT stage of the plain command: cumulative solver seconds, t_f and
    gap (build and solve of the stages; imports and validation are outside)."""
    rows = ["| mesh | stage | cumulative s | t_f (s) | gap (%) |", "|---|---|---|---|---|"]
    total = 0.0
    for mesh in (plan["solver"].get("refinement") or {}).get("meshes", []):
        for st in mesh.get("stages", []):
            total += float(st["seconds"])
            gap = "" if bound_s is None else f"{100 * (st['tf_s'] / bound_s - 1):+.3f}"
            ok = "" if st["success"] else " (not converged)"
            rows.append(f"| {mesh['mesh']} | {st['stage']}{ok} | {total:.1f} | "
                        f"{st['tf_s']:.4f} | {gap} |")
    return rows


def corpus_lines() -> list[str]:
    """The corpus (bench/corpus.py) through the real CLI, two items at a time; or the
    finished run in ``$MINTRAJ_BENCH_CORPUS`` (a `python -m bench.corpus --out` folder),
    said so."""
    given = os.environ.get("MINTRAJ_BENCH_CORPUS")
    if given and (Path(given) / "corpus.md").exists():
        table = (Path(given) / "corpus.md").read_text()
        stamp = time.strftime("%Y-%m-%d %H:%M UTC",
                              time.gmtime((Path(given) / "corpus.md").stat().st_mtime))
        return [f"(the corpus run finished {stamp}, `python -m bench.corpus --jobs 1`, "
                f"beside other jobs on this host)", "", *table.splitlines()]
    with tempfile.TemporaryDirectory() as tmp:
        subprocess.run([sys.executable, "-m", "bench.corpus", "--jobs", "2", "--timeout-s",
                        str(CORPUS_TIMEOUT_S), "--out", tmp], cwd=ROOT, check=False,
                       timeout=40 * CORPUS_TIMEOUT_S, capture_output=True)
        path = Path(tmp) / "corpus.md"
        return path.read_text().splitlines() if path.exists() else ["(the corpus did not "
                                                                    "finish)"]


def run() -> str:
    ref = reference()
    lines = ["## Planner", "",
             f"Reference (issue 19): rockit, multiple shooting, 60 intervals, paper-2's point "
             f"mass, IPOPT, build included: t_f {ref['tf_s']:.4f} s, median wall "
             f"**{ref['wall_s']:.2f} s** of three "
             f"({', '.join(f'{w:.2f}' for w in ref['walls_s'])})."
             f" The planner's runs are the plain command in a subprocess (imports, build, "
             f"solve, refinement, validation), one at a time.", ""]
    runs = {name: plain_plan(name) for name in ("paper-2", "paper-1")}
    for name, run_ in runs.items():
        lines += example_lines(name, run_, ref["wall_s"])
    p2 = runs["paper-2"]["plan"]
    if p2 is not None:
        lines += ["", "paper-2's trade-off, gap over the bound against solver time, one "
                  "row per IPOPT stage of the plain command (each exchange round adds "
                  "check points where a bound was exceeded; the second mesh starts from "
                  "the guess):", "", *tradeoff_lines(p2, PAPER_2_BOUND_S)]
    lines += ["", "### Corpus", "", *corpus_lines()]
    return "\n".join(lines)


if __name__ == "__main__":
    print(run())
