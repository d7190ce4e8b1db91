"""One corpus item through the real command line: `mintraj plan`, then an independent
re-check of its plan by `mintraj validate --json` and planner.verdict.judge.

The plan's exit code says what happened (docs/cli.md): 0 solved and valid, 2 bad input
(for a generated problem, a generator bug), 3 did not converge, 4 solved but invalid,
130 interrupted; anything else, or death by a signal, is a crash. A run past its
timeout has its whole process group killed and is a "timeout".

The re-check judges ``mintraj validate --json``'s figures with planner.verdict.judge. A
validation without ``clearances`` (main's, before the planner states its obstacle
margins) still has each obstacle's penetration in ``dense_excess["obstacle_k"]``
(depth / radius, at the dense points), which judge leaves to ``clearances``: the
re-check turns those into clearances of margin 0, so that a plan through an obstacle is
not judged valid. The mesh criterion (t_f change between the planner's last two meshes)
is the solve's own history, not in the plan's figures: it is taken from the plan's
stored verdict when there is one.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import threading
import time
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:  # bench.corpus runs this module (its command), not the other way
    from bench.corpus import CorpusItem

STATUS_BY_EXIT = {0: "solved", 2: "bad-input", 3: "not-converged", 4: "invalid",
                  130: "interrupted"}
STATUSES = ("solved", "invalid", "not-converged", "timeout", "bad-input", "crash",
            "interrupted")
RECHECK_TIMEOUT_S = 300.0
POLL_S = 0.05  # how often a run is polled for its exit
CHILD_ENV = {"OMP_NUM_THREADS": "1", "PYTHONUNBUFFERED": "1"}

# the process groups running now, so that an interrupt can kill them all
_RUNNING: dict[int, subprocess.Popen[bytes]] = {}
_LOCK = threading.Lock()
_STOPPING = threading.Event()


@dataclass(frozen=True)
class CorpusResult:
    """What one item's `mintraj plan` did, and the re-check of its plan."""

    name: str
    model: str
    description: str
    distance_m: float
    climb_m: float
    obstacles: int
    obstacles_on_line: int
    status: str                    # one of STATUSES
    exit_code: int | None          # None on a timeout
    wall_s: float                  # the `mintraj plan` process, start to exit
    cpu_s: float | None            # its CPU time (user + system); None: not measured
    load_1min: tuple[float, float] | None  # the host's 1-min load at its start and end
    tf_s: float | None             # from the plan file, when one was written
    gap_to_bound: float | None     # t_f / the jerk-limited straight-line bound - 1
    solver_status: str | None
    iterations: int | None
    verdict_line: str | None       # the plan's own verdict (validation.verdict.line)
    last_line: str                 # the last line of stderr, or else of stdout
    recheck_valid: bool | None     # the independent re-check (exit-0 plans only)
    recheck_line: str | None
    recheck_s: float | None

    @property
    def success(self) -> bool:
        """Exit 0 and valid by the re-check."""
        return self.status == "solved" and self.recheck_valid is True

    @property
    def exit0_invalid(self) -> bool:
        """Exit 0, but the re-check did not judge it valid (or could not run)."""
        return self.status == "solved" and self.recheck_valid is not True

    def to_dict(self) -> dict[str, Any]:
        return {**asdict(self), "success": self.success, "exit0_invalid": self.exit0_invalid}

    @staticmethod
    def from_dict(data: dict[str, Any]) -> CorpusResult:
        """A record of corpus.json (one written before CPU times were kept has None)."""
        names = {f.name for f in fields(CorpusResult)}
        values = {k: v for k, v in data.items() if k in names}
        values.setdefault("cpu_s", None)
        load = values.get("load_1min")
        values["load_1min"] = None if load is None else (float(load[0]), float(load[1]))
        return CorpusResult(**values)


def mintraj_command() -> list[str]:
    """`mintraj` as this interpreter runs it (the same dispatcher as the console script)."""
    return [sys.executable, "-m", "mintraj"]


_ACCEPT_INVALID: list[bool] = []


def accepts_invalid() -> bool:
    """Whether `mintraj plan --help` lists --accept-invalid (asked once)."""
    if not _ACCEPT_INVALID:
        out = subprocess.run([*mintraj_command(), "plan", "--help"], capture_output=True,
                             text=True, timeout=120, env=_env())
        _ACCEPT_INVALID.append("--accept-invalid" in out.stdout)
    return _ACCEPT_INVALID[0]


def _env() -> dict[str, str]:
    return {**os.environ, **CHILD_ENV}


def kill_all() -> None:
    """Stop starting new runs and kill every running process group (an interrupt)."""
    _STOPPING.set()
    with _LOCK:
        procs = list(_RUNNING.values())
    for proc in procs:
        _kill_group(proc)


def _kill_group(proc: subprocess.Popen[bytes]) -> None:
    """SIGKILL to the group; the thread running it reaps it."""
    with contextlib.suppress(ProcessLookupError, PermissionError):  # already gone
        os.killpg(proc.pid, signal.SIGKILL)


@dataclass(frozen=True)
class _Run:
    code: int | None   # None on a timeout
    wall_s: float
    cpu_s: float       # user + system of the process (and its reaped children)


def _wait(proc: subprocess.Popen[bytes], timeout_s: float) -> tuple[int | None, float]:
    """Reap ``proc`` by wait4 (for its CPU time); (exit code or None on timeout, CPU s).
    On a timeout its process group is killed first."""
    deadline = time.monotonic() + timeout_s
    while True:
        pid, status, usage = os.wait4(proc.pid, os.WNOHANG)
        if pid:
            break
        if time.monotonic() >= deadline:
            with contextlib.suppress(ProcessLookupError, PermissionError):
                os.killpg(proc.pid, signal.SIGKILL)
            _, status, usage = os.wait4(proc.pid, 0)
            break
        time.sleep(POLL_S)
    proc.returncode = os.waitstatus_to_exitcode(status)  # Popen.wait() returns it now
    timed_out = not pid
    return None if timed_out else proc.returncode, usage.ru_utime + usage.ru_stime


def _run(cmd: list[str], cwd: Path, stdout: Path, stderr: Path, timeout_s: float) -> _Run:
    """Run ``cmd`` in its own process group, killed after ``timeout_s``."""
    if _STOPPING.is_set():
        return _Run(130, 0.0, 0.0)
    with stdout.open("wb") as out, stderr.open("wb") as err:
        t0 = time.perf_counter()
        proc = subprocess.Popen(cmd, cwd=cwd, stdout=out, stderr=err, env=_env(),
                                start_new_session=True)
        with _LOCK:
            _RUNNING[proc.pid] = proc
        try:
            code, cpu = _wait(proc, timeout_s)
        finally:
            with _LOCK:
                _RUNNING.pop(proc.pid, None)
        wall = time.perf_counter() - t0
    if _STOPPING.is_set() and code is not None and code < 0:
        code = 130  # killed by kill_all
    return _Run(code, wall, cpu)


def _last_line(*paths: Path) -> str:
    for path in paths:
        lines = [ln.strip() for ln in path.read_text(errors="replace").splitlines()
                 if ln.strip()]
        if lines:
            return lines[-1]
    return ""


def _status(code: int | None) -> str:
    if code is None:
        return "timeout"
    return STATUS_BY_EXIT.get(code, "crash")


def with_obstacle_clearances(validation: dict[str, Any],
                             obstacles: list[dict[str, Any]]) -> dict[str, Any]:
    """``validation`` with ``clearances`` from its dense obstacle excess when it has none
    (see the module doc): margin 0, clearance = -(penetration depth)."""
    if validation.get("clearances") is not None or not obstacles:
        return validation
    dense = validation.get("dense_excess") or {}
    clearances = []
    for k, ob in enumerate(obstacles):
        depth = float(dense.get(f"obstacle_{k}", 0.0)) * float(ob["radius_m"])
        clearances.append({"obstacle": f"obstacle_{k} ({ob['type']})", "margin_m": 0.0,
                           "clearance_m": -depth})
    return {**validation, "clearances": clearances}


def recheck(plan_path: Path, plan: dict[str, Any], workdir: Path
            ) -> tuple[bool | None, str, float]:
    """(valid, verdict line, wall s) of `mintraj validate --json` judged by
    planner.verdict.judge; valid None when the check itself failed."""
    from planner.verdict import judge

    out, err = workdir / "validate.json", workdir / "validate.stderr"
    run = _run([*mintraj_command(), "validate", "--json", str(plan_path)], workdir,
               out, err, RECHECK_TIMEOUT_S)
    wall = run.wall_s
    if run.code != 0:
        return None, f"re-check failed: mintraj validate exit {run.code}: " \
                     f"{_last_line(err, out)}", wall
    validation = json.loads(out.read_text())
    validation = with_obstacle_clearances(validation, plan["problem"].get("obstacles") or [])
    stored = (plan.get("validation") or {}).get("verdict") or {}
    tf_change = (stored.get("figures") or {}).get("tf_change")
    verdict = judge(validation, tf_change=tf_change)
    return verdict.valid, verdict.line, wall


def run_one(item: CorpusItem, workdir: Path, timeout_s: float) -> CorpusResult:
    """Write ``item``'s problem file in ``workdir``/``item.name``, run `mintraj plan` on
    it (killed after ``timeout_s``), classify, and re-check an exit-0 plan."""
    d = Path(workdir) / item.name
    d.mkdir(parents=True, exist_ok=True)
    problem_path, plan_path = d / "problem.json", d / "plan.json"
    problem_path.write_text(json.dumps(item.problem, indent=2) + "\n")
    plan_path.unlink(missing_ok=True)
    # not --quiet: plan.stderr keeps the stage trace, and a timeout's last line says
    # which stage it was in
    cmd = [*mintraj_command(), "plan", "--problem", str(problem_path),
           "--out", str(plan_path)]
    if accepts_invalid():
        cmd.append("--accept-invalid")
    stdout, stderr = d / "plan.stdout", d / "plan.stderr"
    load_before = os.getloadavg()[0]
    run = _run(cmd, d, stdout, stderr, timeout_s)
    code, wall = run.code, run.wall_s
    status = _status(code)
    plan: dict[str, Any] | None = None
    if code in (0, 4) and plan_path.exists():
        plan = json.loads(plan_path.read_text())
    solver = (plan or {}).get("solver") or {}
    verdict = ((plan or {}).get("validation") or {}).get("verdict") or {}
    valid: bool | None = None
    line: str | None = None
    recheck_s: float | None = None
    if status == "solved" and plan is not None:
        valid, line, recheck_s = recheck(plan_path, plan, d)
    elif status == "solved":
        line = "re-check not run: exit 0 but no plan file"
    last = _last_line(stderr, stdout)
    if code is None:
        last = f"killed after {timeout_s:.0f} s" + (f" ({last})" if last else "")
    return CorpusResult(
        name=item.name, model=item.model, description=item.description,
        distance_m=item.distance_m, climb_m=item.climb_m, obstacles=len(item.obstacles),
        obstacles_on_line=item.obstacles_on_line, status=status, exit_code=code, wall_s=wall,
        cpu_s=run.cpu_s, load_1min=(load_before, os.getloadavg()[0]),
        tf_s=None if plan is None else float(plan["tf_s"]),
        gap_to_bound=solver.get("gap_to_bound"), solver_status=solver.get("status"),
        iterations=solver.get("iterations"), verdict_line=verdict.get("line"),
        last_line=last, recheck_valid=valid, recheck_line=line,
        recheck_s=recheck_s)


def _pct(values: list[float], q: float) -> str:
    return f"{float(np.percentile(values, q)):.1f}" if values else "-"


def _rate(results: list[CorpusResult]) -> str:
    ok = sum(r.success for r in results)
    return f"{ok}/{len(results)} ({100 * ok / len(results):.0f} %)" if results else "-"


def table_lines(results: list[CorpusResult], title: str) -> list[str]:
    """The Markdown summary and the per-item table."""
    walls = [r.wall_s for r in results]
    lines = [f"## {title}", "",
             f"- success (exit 0 and valid by the re-check): {_rate(results)}"]
    for model in sorted({r.model for r in results}):
        mine = [r for r in results if r.model == model]
        w = [r.wall_s for r in mine]
        c = [r.cpu_s for r in mine if r.cpu_s is not None]
        lines.append(f"  - {model}: {_rate(mine)}; wall median {_pct(w, 50)} s, "
                     f"p90 {_pct(w, 90)} s" + (f"; CPU median {_pct(c, 50)} s, p90 "
                                              f"{_pct(c, 90)} s" if c else ""))
    cpus = [r.cpu_s for r in results if r.cpu_s is not None]
    loads = [x for r in results for x in r.load_1min or ()]
    cpu_note = (f" (CPU of {len(cpus)} items: the others' runs did not record it)"
                if len(cpus) < len(results) else "")
    lines.append(f"- wall (all items, a timeout counted at its timeout): median "
                 f"{_pct(walls, 50)} s, p90 {_pct(walls, 90)} s, total "
                 f"{sum(walls) / 60:.1f} min" + (f"; CPU median {_pct(cpus, 50)} s, p90 "
                                                 f"{_pct(cpus, 90)} s{cpu_note}" if cpus else ""))
    if loads:
        lines.append(f"- host load (1-min average at each start and end): median "
                     f"{_pct(loads, 50)}, max {max(loads):.1f} (on {os.cpu_count()} cores)")
    counts = {s: sum(r.status == s for r in results) for s in STATUSES}
    lines.append("- status: " + ", ".join(f"{s} {n}" for s, n in counts.items() if n))
    lines.append(f"- exit 0 but judged invalid by the re-check: "
                 f"{sum(r.exit0_invalid for r in results)}")
    bad = [r.name for r in results if r.status == "bad-input"]
    if bad:
        lines.append(f"- **GENERATOR BUG: exit 2 (bad input) on {', '.join(bad)}**")
    lines += ["", "| item | model | distance (m) | obstacles (on line) | status | t_f (s) "
              "| gap to bound | wall (s) | CPU (s) | verdict |", "|---" * 10 + "|"]
    for r in results:
        verdict = (r.verdict_line or (f"re-check: {r.recheck_line}" if r.recheck_line
                                      else r.last_line)).replace("|", "/")
        tf = "-" if r.tf_s is None else f"{r.tf_s:.3f}"
        cpu = "-" if r.cpu_s is None else f"{r.cpu_s:.1f}"
        gap = "-" if r.gap_to_bound is None else f"{100 * r.gap_to_bound:+.2f} %"
        lines.append(f"| {r.name} | {r.model} | {r.distance_m:.1f} | {r.obstacles} "
                     f"({r.obstacles_on_line}) | {r.status} | {tf} | {gap} | {r.wall_s:.1f} "
                     f"| {cpu} | {verdict[:160]} |")
    return lines
