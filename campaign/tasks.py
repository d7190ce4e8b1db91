"""What a Dask worker runs: one solve or one flight, each in a child process of its own
(campaign/child.py), bounded by a timeout; the outcome travels back to the client whole,
the run's files as bytes (no shared file system is assumed).

Both tasks are pure functions of their arguments: a task retried on another worker (its
first worker died) does the same work again and returns the same kind of outcome, and the
client keys what it keeps by run_id, so nothing counts twice.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from collections import deque
from pathlib import Path
from typing import Any

from mintraj.supervise import dying_with_parent

POLL_S = 0.25
KEEP = (".json", ".md", ".mcap", ".png", ".log")  # a run's files sent back
NOT_SENT = ("spec.json", "result.json")


def _stop_requested(stop_event: str | None) -> bool:
    """Has the client asked the campaign's tasks to stop (distributed.Event)?"""
    if stop_event is None:
        return False
    try:
        from distributed import Event

        return bool(Event(stop_event).is_set())
    except Exception:  # not on a worker (a direct call): nobody can ask
        return False


def _where() -> str:
    try:
        from distributed import get_worker

        return str(get_worker().address)
    except Exception:
        return socket.gethostname()


def run_child(kind: str, workdir: Path, spec: dict[str, Any], timeout_s: float,
              stop_event: str | None = None) -> tuple[dict[str, Any] | None, str]:
    """Run ``python -m campaign.child KIND WORKDIR``; (its result, or None, and why not)."""
    (workdir / "spec.json").write_text(json.dumps(spec, allow_nan=False))
    argv = dying_with_parent([sys.executable, "-m", "campaign.child", kind, str(workdir)])
    env = {**os.environ, "OMP_NUM_THREADS": "1", "MAVLINK20": "1", "PYTHONUNBUFFERED": "1",
           "MPLBACKEND": "Agg"}
    tail: deque[str] = deque(maxlen=12)
    with open(workdir / f"{kind}-child.log", "w+") as log:
        proc = subprocess.Popen(argv, stdin=subprocess.DEVNULL, stdout=log,
                                stderr=subprocess.STDOUT, env=env, start_new_session=True)
        deadline = time.monotonic() + timeout_s
        why = ""
        next_stop_check = 0.0
        while proc.poll() is None:
            now = time.monotonic()
            if now > deadline:
                why = f"timeout: no result within {timeout_s:g} s"
            elif now > next_stop_check:
                next_stop_check = now + 1.0
                if _stop_requested(stop_event):
                    why = "stopped: the campaign was interrupted"
            if why:
                with contextlib.suppress(ProcessLookupError, PermissionError):
                    os.killpg(proc.pid, signal.SIGKILL)
                proc.wait(10)
                break
            time.sleep(POLL_S)
        log.seek(0)
        tail.extend(line.rstrip() for line in log.read().splitlines()[-12:])
    result_path = workdir / "result.json"
    if why:
        return None, why
    if result_path.exists():
        return json.loads(result_path.read_text()), ""
    code = proc.returncode
    how = (f"killed by {signal.Signals(-code).name}" if code < 0 else f"exit code {code}")
    last = " | ".join(line for line in tail if line)[-400:]
    return None, f"crashed: {kind} process {how}: {last or '(no output)'}"


def solve_task(plan: dict[str, Any], timeout_s: float, stop_event: str | None = None
               ) -> dict[str, Any]:
    """Solve one plan; {"plan_id", "status" ("ok" or why not), "plan_json", ...}."""
    started = time.time()
    with tempfile.TemporaryDirectory(prefix="mintraj-plan-") as tmp:
        workdir = Path(tmp)
        result, why = run_child("plan", workdir, plan, timeout_s, stop_event)
        out: dict[str, Any] = {"status": why or "failed: no result", "plan_json": None}
        if result is not None:
            out.update(result)
            status = str(result.get("status"))
            # an invalid plan travels too: its runs' folders hold it, unflown
            if status == "ok" or status.startswith("invalid: "):
                out["plan_json"] = (workdir / "plan.json").read_text()
    out.update(worker=_where(), started_unix_s=started, ended_unix_s=time.time())
    return out


def fly_task(run: dict[str, Any], solved: dict[str, Any], timeout_s: float,
             stop_event: str | None = None) -> dict[str, Any]:
    """Fly one run of a solved plan; the outcome with the run folder's files as bytes."""
    started = time.time()
    out: dict[str, Any] = {"run_id": run["run_id"], "files": {}, "worker": _where()}
    status = str(solved.get("status"))
    if status != "ok":  # not flown; an invalid plan's status is its verdict ("invalid: ...")
        out.update(status=status if status.startswith("invalid: ") else
                   f"plan failed: {status}", started_unix_s=started, ended_unix_s=time.time())
        return out
    with tempfile.TemporaryDirectory(prefix="mintraj-run-") as tmp:
        workdir = Path(tmp)
        (workdir / "plan.json").write_text(solved["plan_json"])
        spec = {k: v for k, v in run.items() if k != "run_id"}
        result, why = run_child("fly", workdir, spec, timeout_s, stop_event)
        out["status"] = why or "failed: no result"
        if result is not None:
            out.update(result)
        out["files"] = {p.name: p.read_bytes() for p in sorted(workdir.iterdir())
                        if p.is_file() and p.suffix in KEEP and p.name not in NOT_SENT}
    out.update(started_unix_s=started, ended_unix_s=time.time())
    return out
