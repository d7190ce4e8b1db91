"""A seeded corpus of user problems, and the command that runs them through `mintraj plan`.

``problems(seed, count)`` draws what a user would ask for, in the problem-file format
(docs/problem-files.md): a hover-to-hover hop of up to 60 m horizontally in any
direction with a climb or descent of up to 10 m, HeLion or the point mass (half each),
0-3 keep-out spheres and vertical cylinders (radius 1-4 m) on or near the straight line,
never within radius + 2 m of either end, and varied limits: |V| 2-6 m/s, a 0.5-1.5
m/s^2, J 0.5-2 m/s^3 (the point mass always has all three, as it has no bounds of its
own); a third of the HeLion items have none of them, only Table 3 (as paper-1), and
about a third have control-rate bounds around paper-2's. No ``method`` table: the
planner's defaults, as a user would leave them.

Item ``i`` is drawn from its own generator seeded by (seed, i), so an item does not
depend on ``count``; the model alternates by pairs (one HeLion and one point mass in
every pair, which first drawn), so a corpus is half of each.

``python -m bench.corpus --seed 2026 --count 40 --out DIR`` runs them
(bench/corpus_runner.py) and prints the table.
"""

from __future__ import annotations

import argparse
import json
import math
import signal
import sys
import threading
from collections.abc import Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ThreadPoolExecutor, wait
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

HELION = "helion"
POINT_MASS = "point-mass"
MAX_HORIZONTAL_M = 60.0
MIN_HORIZONTAL_M = 5.0
MAX_CLIMB_M = 10.0
END_CLEARANCE_M = 2.0       # an end is at least radius + this from an obstacle's centre
PAPER_2_RATES = {"delta_col": 0.1, "delta_lat": 0.12, "delta_lon": 0.12, "delta_ped": 0.12}
HELION_YAW_MAX_RAD = 0.15   # Table 3 holds psi to +-0.18 rad at both hovers
PLACEMENT_TRIES = 40


@dataclass(frozen=True)
class CorpusItem:
    """One user problem: ``problem`` is the problem file's content (JSON-able)."""

    name: str
    model: str
    problem: dict[str, Any]
    description: str

    @property
    def start(self) -> np.ndarray:
        return np.asarray(self.problem["start_ned_m"], dtype=float)

    @property
    def goal(self) -> np.ndarray:
        return np.asarray(self.problem["goal_ned_m"], dtype=float)

    @property
    def distance_m(self) -> float:
        return float(np.linalg.norm(self.goal - self.start))

    @property
    def climb_m(self) -> float:
        """Up is positive (NED down decreases)."""
        return float(self.start[2] - self.goal[2])

    @property
    def obstacles(self) -> list[dict[str, Any]]:
        return list(self.problem.get("obstacles", []))

    @property
    def obstacles_on_line(self) -> int:
        """How many obstacles have their centre on the straight start-goal segment."""
        return sum(line_distance_m(ob, self.start, self.goal) < 1e-6 for ob in self.obstacles)


def _round(x: float, digits: int = 1) -> float:
    return float(round(float(x), digits))


def line_distance_m(ob: dict[str, Any], start: np.ndarray, goal: np.ndarray) -> float:
    """Distance from an obstacle's centre to the straight start-goal segment (3-D for a
    sphere, horizontal for a vertical cylinder)."""
    if ob["type"] == "sphere":
        c, a, b = np.asarray(ob["centre_ned_m"], float), start, goal
    else:
        c, a, b = np.asarray(ob["centre_ne_m"], float), start[:2], goal[:2]
    ab = b - a
    s = float(np.clip(np.dot(c - a, ab) / max(float(np.dot(ab, ab)), 1e-12), 0.0, 1.0))
    return float(np.linalg.norm(c - (a + s * ab)))


def _end_distance_m(ob: dict[str, Any], end: np.ndarray) -> float:
    if ob["type"] == "sphere":
        return float(np.linalg.norm(end - np.asarray(ob["centre_ned_m"], float)))
    return float(np.linalg.norm(end[:2] - np.asarray(ob["centre_ne_m"], float)))


def _obstacle(rng: np.random.Generator, start: np.ndarray, goal: np.ndarray
              ) -> tuple[dict[str, Any], str] | None:
    """One obstacle on (half of them exactly) or near the straight line, with its
    one-phrase description; None if no placement keeps both ends clear."""
    kind = "sphere" if rng.random() < 0.5 else "vertical-cylinder"
    on_line = rng.random() < 0.5
    d = goal - start
    horizontal = d[:2] / max(float(np.linalg.norm(d[:2])), 1e-9)
    lateral = np.array([-horizontal[1], horizontal[0], 0.0])
    for _ in range(PLACEMENT_TRIES):
        r = _round(rng.uniform(1.0, 4.0))
        # s on a 1/20 grid: the ends are on a 0.1 m grid, so a centre on the line is
        # exactly representable to 3 decimals (on the line to rounding, 1e-15 m)
        s = int(rng.integers(4, 17)) / 20.0
        offset = 0.0 if on_line else _round(rng.choice((-1.0, 1.0)) * rng.uniform(0.2, 1.5) * r)
        c = start + s * d + offset * lateral
        if kind == "sphere" and not on_line:
            c[2] += rng.uniform(-0.5, 0.5) * r
        c = np.round(c, 3)
        ob: dict[str, Any] = {"type": kind}
        if kind == "sphere":
            ob["centre_ned_m"] = [float(v) for v in c]
        else:
            ob["centre_ne_m"] = [float(v) for v in c[:2]]
        ob["radius_m"] = r
        if min(_end_distance_m(ob, start), _end_distance_m(ob, goal)) >= r + END_CLEARANCE_M:
            where = "on the line" if on_line else f"{abs(offset):.1f} m off"
            return ob, f"{'sphere' if kind == 'sphere' else 'cylinder'} r {r:g} {where}"
    return None


def _limits(rng: np.random.Generator, model: str) -> tuple[dict[str, Any], str]:
    kinematic = model == POINT_MASS or rng.random() >= 1.0 / 3.0
    out: dict[str, Any] = {}
    words = []
    if kinematic:
        out["speed_max_m_s"] = _round(rng.uniform(2.0, 6.0), 2)
        out["accel_max_m_s2"] = _round(rng.uniform(0.5, 1.5), 2)
        out["jerk_max_m_s3"] = _round(rng.uniform(0.5, 2.0), 2)
        words.append(f"|V| {out['speed_max_m_s']:g}, a {out['accel_max_m_s2']:g}, "
                     f"J {out['jerk_max_m_s3']:g}")
    else:
        words.append("Table 3 only")
    if model == HELION and rng.random() < 0.4:
        scale = rng.uniform(0.8, 1.5)
        out["control_rate_bounds"] = {k: [-_round(v * scale, 3), _round(v * scale, 3)]
                                      for k, v in PAPER_2_RATES.items()}
        words.append(f"control rates x{scale:.2f} paper-2's")
    return out, ", ".join(words)


def item(seed: int, index: int) -> CorpusItem:
    """Item ``index`` of the corpus of ``seed`` (independent of how many are drawn)."""
    pair = np.random.default_rng([seed, index // 2, 1])
    helion_first = pair.random() < 0.5
    model = HELION if (index % 2 == 0) == helion_first else POINT_MASS
    rng = np.random.default_rng([seed, index])
    horizontal = _round(rng.uniform(MIN_HORIZONTAL_M, MAX_HORIZONTAL_M))
    bearing = rng.uniform(0.0, 2.0 * math.pi)
    climb = 0.0 if rng.random() < 0.2 else _round(rng.uniform(-MAX_CLIMB_M, MAX_CLIMB_M))
    altitude = _round(rng.uniform(12.0, 30.0))
    start = np.array([_round(rng.uniform(-40, 40)), _round(rng.uniform(-40, 40)), -altitude])
    goal = start + np.array([horizontal * math.cos(bearing), horizontal * math.sin(bearing),
                             -climb])
    goal = np.array([_round(v) for v in goal])
    if model == HELION:
        yaw = 0.0 if rng.random() < 0.5 else _round(rng.uniform(-HELION_YAW_MAX_RAD,
                                                                HELION_YAW_MAX_RAD), 3)
    else:
        yaw = _round(rng.uniform(-math.pi, math.pi), 3)
    limits, limit_words = _limits(rng, model)
    obstacles, ob_words = [], []
    for _ in range(int(rng.integers(0, 4))):
        placed = _obstacle(rng, start, goal)
        if placed is not None:
            obstacles.append(placed[0])
            ob_words.append(placed[1])
    name = f"c{seed}-{index:02d}-{'helion' if model == HELION else 'pm'}"
    d = goal - start
    description = (f"{'HeLion' if model == HELION else 'point mass'}, "
                   f"{float(np.linalg.norm(d)):.1f} m ({float(np.linalg.norm(d[:2])):.1f} m "
                   f"at {math.degrees(math.atan2(d[1], d[0])) % 360:.0f} deg, "
                   f"climb {start[2] - goal[2]:+.1f} m), {limit_words}; "
                   + (f"{len(obstacles)} obstacle(s): {'; '.join(ob_words)}" if obstacles
                      else "no obstacles"))
    problem: dict[str, Any] = {"model": model, "name": name, "description": description,
                               "start_ned_m": [float(v) for v in start],
                               "goal_ned_m": [float(v) for v in goal], "yaw_rad": yaw,
                               **limits}
    if obstacles:
        problem["obstacles"] = obstacles
    return CorpusItem(name, model, problem, description)


def problems(seed: int = 2026, count: int = 40) -> list[CorpusItem]:
    """The first ``count`` items of the corpus of ``seed``."""
    return [item(seed, i) for i in range(count)]


def _indices(text: str | None, count: int) -> list[int]:
    if text is None:
        return list(range(count))
    try:
        out = [int(t) for t in text.split(",") if t.strip()]
    except ValueError:
        raise SystemExit(f"--items expects comma-separated indices such as 0,3,5, "
                         f"got {text!r}") from None
    wrong = [i for i in out if not 0 <= i < count]
    if wrong:
        raise SystemExit(f"--items {wrong}: outside 0..{count - 1} (--count {count})")
    return out


def _interrupt(signum: int, frame: Any) -> None:
    raise KeyboardInterrupt


def _write(out: Path, args: argparse.Namespace, results: dict[int, Any],
           done: bool) -> None:
    import platform

    records = [{"index": i, **r.to_dict()} for i, r in sorted(results.items())]
    body = {"seed": args.seed, "count": args.count, "timeout_s": args.timeout_s,
            "jobs": args.jobs, "complete": done, "host": platform.node(),
            "python": sys.executable, "records": records}
    tmp = out / "corpus.json.tmp"
    tmp.write_text(json.dumps(body, indent=1) + "\n")
    tmp.replace(out / "corpus.json")


def _resumed(out: Path, args: argparse.Namespace) -> dict[int, Any]:
    """The records of an earlier run into ``out`` of the same corpus and timeout."""
    from bench.corpus_runner import CorpusResult

    path = out / "corpus.json"
    if not path.exists():
        return {}
    body = json.loads(path.read_text())
    same = (body.get("seed"), body.get("count"), body.get("timeout_s"))
    if same != (args.seed, args.count, args.timeout_s):
        raise SystemExit(f"--resume: {path} is of seed, count, timeout {same}, not "
                         f"{(args.seed, args.count, args.timeout_s)}")
    return {int(r["index"]): CorpusResult.from_dict(r) for r in body["records"]
            if r["status"] != "interrupted"}


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="python -m bench.corpus", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seed", type=int, default=2026)
    ap.add_argument("--count", type=int, default=40)
    ap.add_argument("--out", required=True, help="directory: one folder per item and "
                                                 "corpus.json")
    ap.add_argument("--jobs", type=int, default=1, help="solves at a time (default 1)")
    ap.add_argument("--only", choices=(HELION, POINT_MASS))
    ap.add_argument("--items", help="comma-separated indices (default: all)")
    ap.add_argument("--timeout-s", type=float, default=600.0)
    ap.add_argument("--resume", action="store_true",
                    help="keep the records of DIR/corpus.json (same seed, count and "
                         "timeout) and run only the items it lacks")
    return ap


def main(argv: Sequence[str] | None = None) -> int:
    from bench.corpus_runner import kill_all, run_one, table_lines

    args = _parser().parse_args(argv)
    if args.jobs < 1:
        raise SystemExit(f"--jobs must be >= 1, got {args.jobs}")
    corpus = problems(args.seed, args.count)
    todo = [i for i in _indices(args.items, args.count)
            if args.only is None or corpus[i].model == args.only]
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "problems.json").write_text(json.dumps(
        [{"index": i, "name": c.name, "problem": c.problem} for i, c in enumerate(corpus)],
        indent=1) + "\n")
    results: dict[int, Any] = _resumed(out, args) if args.resume else {}
    todo = [i for i in todo if i not in results]
    resumed = len(results)
    lock = threading.Lock()
    signal.signal(signal.SIGTERM, _interrupt)
    pool = ThreadPoolExecutor(max_workers=args.jobs)
    try:
        futures: dict[Future[Any], int] = {
            pool.submit(run_one, corpus[i], out, args.timeout_s): i for i in todo}
        pending = set(futures)
        while pending:
            finished, pending = wait(pending, timeout=1.0, return_when=FIRST_COMPLETED)
            for fut in finished:
                i = futures[fut]
                r = fut.result()
                with lock:
                    results[i] = r
                    _write(out, args, results, done=False)
                print(f"[{len(results) - resumed}/{len(todo)}] {r.name}: {r.status} "
                      f"{r.wall_s:.1f} s" + (f", t_f {r.tf_s:.3f} s" if r.tf_s else "")
                      + ("" if r.recheck_valid is None else
                         f", re-check {'valid' if r.recheck_valid else 'INVALID'}"),
                      file=sys.stderr, flush=True)
    except KeyboardInterrupt:
        kill_all()
        pool.shutdown(wait=True, cancel_futures=True)
        _write(out, args, results, done=False)
        print(f"interrupted: {len(results) - resumed} of {len(todo)} items done, children killed; "
              f"{out / 'corpus.json'} holds those", file=sys.stderr)
        return 130
    pool.shutdown()
    _write(out, args, results, done=True)
    n = len(results)
    what = f"{n} of {args.count}" if n < args.count else f"{args.count}"
    if resumed:
        what += f" ({resumed} of them from an earlier run, resumed)"
    text = "\n".join(table_lines([results[i] for i in sorted(results)],
                                 f"Corpus: seed {args.seed}, {what} items, timeout "
                                 f"{args.timeout_s:.0f} s, {args.jobs} at a time")) + "\n"
    (out / "corpus.md").write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
