"""A trajectory library: a grid of solved plans, and the nearest one for a new flight.

``mintraj library build GRID.toml --out lib/`` solves the plans of a campaign file (its
grids and problem files; [flights] is not needed and not flown) on Dask, as a campaign
does, and leaves ``lib/plans/PLAN_ID.json`` and the index ``lib/library.json``.

``mintraj library query lib/ --start N,E,D --goal N,E,D [--out plan.json]`` answers with
the nearest stored plan, or, when none is within ``--tolerance-m``, with a plan solved
warm from the nearest one (campaign/planning.py: the neighbour's plan bent onto the new
start and goal, then the planner's own warm solve); should that not converge, from the
planner's own guess (exit 3 if neither does).

The metric: the distance (m) between the query's displacement (goal - start, NED) and a
stored plan's. A hover-to-hover plan does not depend on where it starts, only on where
it goes from there (ground stations fly it from where the vehicle stands: the origin
offset of gcs.setpoints), so two problems with the same displacement have the same plan.
Only plans of the same limit set (``--limits``, needed when the library has several)
and model are compared.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from campaign import planning
from campaign.config import CampaignError, PlanSpec, load_campaign

FORMAT = "mintraj-library/1"
METRIC = ("Euclidean distance (m) between displacements goal - start (NED); plans are "
          "flown from where the vehicle stands")
DEFAULT_TOLERANCE_M = 0.5


class LibraryError(ValueError):
    """A library or query that cannot be used as given (exit 2)."""

    exit_code = 2


@dataclass(frozen=True)
class Entry:
    plan_id: str
    name: str
    limits: str
    model: str
    start_ned_m: tuple[float, float, float]
    goal_ned_m: tuple[float, float, float]
    tf_s: float
    problem: dict[str, Any]
    file: str

    @property
    def displacement_ned_m(self) -> tuple[float, float, float]:
        s, g = self.start_ned_m, self.goal_ned_m
        return (g[0] - s[0], g[1] - s[1], g[2] - s[2])


def _entry_problem(spec: PlanSpec) -> dict[str, Any]:
    if spec.problem is None:
        raise CampaignError(f"plan {spec.name!r}: a library holds problems with a start and a "
                            "goal (grids, problem files), not named examples")
    return spec.problem


def build_library(grid: Path, out: Path, scheduler: str | None = None,
                  workers: int | None = None, say: Any = None) -> tuple[int, int]:
    """Solve what ``out`` does not hold yet; (plans stored, plans that failed)."""
    from campaign.engine import solve_plans

    tell = say or (lambda text: None)
    campaign = load_campaign(grid)
    for spec in campaign.plans:
        _entry_problem(spec)
    plans_dir = out / "plans"
    plans_dir.mkdir(parents=True, exist_ok=True)
    todo = [p for p in campaign.plans if not (plans_dir / f"{p.plan_id}.json").exists()]
    failed = 0

    def keep(spec: PlanSpec, outcome: dict[str, Any]) -> None:
        nonlocal failed
        if outcome.get("status") != "ok":
            failed += 1
            tell(f"  plan {spec.name}: {outcome.get('status')}")
            return
        tmp = plans_dir / f".tmp-{spec.plan_id}.json"
        tmp.write_text(outcome["plan_json"])
        os.replace(tmp, plans_dir / f"{spec.plan_id}.json")
        tell(f"  plan {spec.name}: t_f {outcome['tf_s']:.3f} s, {outcome['iterations']} "
             f"iterations, {outcome['solve_time_s']:.1f} s")

    if todo:
        solve_plans(campaign, todo, scheduler, workers, keep, tell)
    entries = []
    for spec in campaign.plans:
        path = plans_dir / f"{spec.plan_id}.json"
        if not path.exists():
            continue
        plan = planning.load(path.read_text())
        problem = _entry_problem(spec)
        entries.append({"plan_id": spec.plan_id, "name": spec.name,
                        "limits": spec.limits or spec.group, "model": plan.model,
                        "start_ned_m": problem["start_ned_m"],
                        "goal_ned_m": problem["goal_ned_m"], "tf_s": plan.tf_s,
                        "problem": problem, "file": f"plans/{spec.plan_id}.json"})
    index = {"format": FORMAT, "metric": METRIC, "source": str(grid), "entries": entries}
    tmp = out / ".tmp-library.json"
    tmp.write_text(json.dumps(index, indent=1))
    os.replace(tmp, out / "library.json")
    return len(entries), failed


def load_library(lib: Path) -> list[Entry]:
    try:
        index = json.loads((lib / "library.json").read_text())
    except (OSError, json.JSONDecodeError) as err:
        raise LibraryError(f"{lib}: no readable library.json ({err}); build one with "
                           "`mintraj library build GRID.toml --out DIR`") from None
    if index.get("format") != FORMAT:
        raise LibraryError(f"{lib}/library.json: expected format {FORMAT!r}")
    return [Entry(plan_id=e["plan_id"], name=e["name"], limits=e["limits"], model=e["model"],
                  start_ned_m=tuple(e["start_ned_m"]),
                  goal_ned_m=tuple(e["goal_ned_m"]),
                  tf_s=e["tf_s"], problem=e["problem"], file=e["file"])
            for e in index["entries"]]


def distance_m(entry: Entry, start: tuple[float, float, float],
               goal: tuple[float, float, float]) -> float:
    """The library's metric (module docstring)."""
    d = entry.displacement_ned_m
    return math.dist(d, (goal[0] - start[0], goal[1] - start[1], goal[2] - start[2]))


@dataclass(frozen=True)
class Answer:
    entry: Entry
    distance_m: float
    plan_json: str
    solved: planning.SolvedPlan | None  # None: the stored plan itself
    warm_failed: str = ""  # why the warm solve gave no plan (then ``solved`` is cold)


def query(lib: Path, start: tuple[float, float, float], goal: tuple[float, float, float],
          limits: str | None = None, tolerance_m: float = DEFAULT_TOLERANCE_M,
          free_joints: bool = True) -> Answer:
    entries = load_library(lib)
    sets = sorted({e.limits for e in entries})
    if not entries:
        raise LibraryError(f"{lib}: the library is empty")
    if limits is None and len(sets) > 1:
        raise LibraryError(f"{lib} holds plans for several limit sets ({', '.join(sets)}): "
                           "choose one with --limits")
    pool = [e for e in entries if limits is None or e.limits == limits]
    if not pool:
        raise LibraryError(f"--limits {limits!r}: the library has {', '.join(sets)}")
    nearest = min(pool, key=lambda e: (distance_m(e, start, goal), e.name))
    dist = distance_m(nearest, start, goal)
    stored = (lib / nearest.file).read_text()
    if dist <= tolerance_m:
        return Answer(nearest, dist, stored, None)
    problem = {**nearest.problem, "start_ned_m": list(start), "goal_ned_m": list(goal),
               "name": f"query from {nearest.name}"}
    try:
        solved = planning.warm_solve(problem, stored, "free" if free_joints else "plan")
    except Exception as err:
        if not planning.is_solve_error(err):
            raise
        # The warm start is a guess; a guess that leads IPOPT astray is no answer. The
        # planner's own start gets its chance (a SolveError, exit 3, if it fails too).
        return _cold(nearest, dist, problem, str(err))
    return Answer(nearest, dist, solved.plan_json, solved)


def _cold(nearest: Entry, dist: float, problem: dict[str, Any], why: str) -> Answer:
    solved = planning.cold_solve(problem)
    return Answer(nearest, dist, solved.plan_json, solved, warm_failed=why)


# ---- the command line ---------------------------------------------------------------
def _triple(text: str, what: str) -> tuple[float, float, float]:
    try:
        values = tuple(float(v) for v in text.split(","))
    except ValueError:
        values = ()
    if len(values) != 3 or not all(math.isfinite(v) for v in values):
        raise LibraryError(f"{what}: expected N,E,D in m (three numbers), got {text!r}")
    return (values[0], values[1], values[2])


def register(sub: Any) -> None:
    p = sub.add_parser("library", help="a library of solved plans: build it, query it",
                       description="Build a trajectory library from a grid (a campaign "
                                   "file's plans) on Dask, or query it for the nearest "
                                   "plan (docs/campaigns.md).")
    lib_sub = p.add_subparsers(dest="library_command", metavar="build|query", required=True)
    b = lib_sub.add_parser("build", help="solve a grid's plans into a library folder")
    b.add_argument("grid", type=Path, help="a campaign file whose plans are the grid")
    b.add_argument("--out", type=Path, required=True, help="the library folder")
    b.add_argument("--scheduler", default=None, metavar="tcp://HOST:8786")
    b.add_argument("--workers", type=int, default=None, metavar="N")
    b.set_defaults(handler=_build)
    q = lib_sub.add_parser("query", help="the nearest stored plan, or a warm solve from it")
    q.add_argument("library", type=Path)
    q.add_argument("--start", required=True, metavar="N,E,D", help="start, local NED (m)")
    q.add_argument("--goal", required=True, metavar="N,E,D", help="goal, local NED (m)")
    q.add_argument("--limits", default=None, help="the limit set (needed with several)")
    q.add_argument("--tolerance-m", type=float, default=DEFAULT_TOLERANCE_M,
                   help=f"a stored plan this near is the answer (default "
                        f"{DEFAULT_TOLERANCE_M:g} m)")
    q.add_argument("--held-joints", action="store_true",
                   help="warm solve with the neighbour's element joints held (faster, a "
                        "little above the optimum)")
    q.add_argument("--out", type=Path, default=None, help="write the answer's plan here")
    q.set_defaults(handler=_query)


def _build(args: argparse.Namespace) -> int:
    def say(text: str) -> None:
        print(text, file=sys.stderr, flush=True)

    started = time.monotonic()
    stored, failed = build_library(args.grid, args.out, args.scheduler, args.workers, say)
    print(f"library {args.out}: {stored} plans ({failed} failed to solve) in "
          f"{time.monotonic() - started:.1f} s")
    return 0 if failed == 0 else 1


def _query(args: argparse.Namespace) -> int:
    if not (math.isfinite(args.tolerance_m) and args.tolerance_m >= 0):
        raise LibraryError(f"--tolerance-m must be >= 0, got {args.tolerance_m}")
    start = _triple(args.start, "--start")
    goal = _triple(args.goal, "--goal")
    answer = query(args.library, start, goal, args.limits, args.tolerance_m,
                   free_joints=not args.held_joints)
    e = answer.entry
    if answer.solved is None:
        print(f"stored plan {e.name} (t_f {e.tf_s:.4f} s), {answer.distance_m:.3f} m from the "
              f"query by displacement (tolerance {args.tolerance_m:g} m)")
    elif answer.warm_failed:
        s = answer.solved
        print(f"solved cold (the warm start from {e.name}, {answer.distance_m:.3f} m away, "
              f"did not converge: {answer.warm_failed[:120]}): t_f {s.tf_s:.4f} s, "
              f"{s.iterations} iterations, {s.solve_time_s:.2f} s")
    else:
        s = answer.solved
        print(f"solved warm from {e.name} ({answer.distance_m:.3f} m away by displacement): "
              f"t_f {s.tf_s:.4f} s, {s.iterations} iterations, {s.solve_time_s:.2f} s")
    if answer.solved is not None and not answer.solved.verdict.valid:
        print(f"  its verdict: {answer.solved.verdict.line} (mintraj upload and flight-test "
              "refuse it without --accept-invalid)")
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        tmp = args.out.with_name(args.out.name + ".tmp")
        tmp.write_text(answer.plan_json)
        os.replace(tmp, args.out)
        print(f"plan written to {args.out}")
    return 0
