"""Campaign test helpers: campaign files, `mintraj campaign` as a real process, the table,
and the processes a campaign starts (found in /proc, as a person would with ps)."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pyarrow.parquet as pq

from tests.conftest import SUBPROCESS_ENV

HOP = """
[[plans]]
name = "{name}"
model = "point-mass"
start_ned_m = [0.0, 0.0, -5.0]
displacements_ned_m = {displacements}
limits = ["brisk"]
method = {{ segments = 6, degree = 5{extra} }}
"""
LIMITS = """
[limits.brisk]
speed_max_m_s = 3.8
accel_max_m_s2 = 0.8
jerk_max_m_s3 = 0.85
"""


def campaign_file(tmp: Path, *, plans: str, seeds: int = 2, gusts: str = "[2.0]",
                  run_timeout_s: float = 600, name: str = "test", land: bool = False
                  ) -> Path:
    """Lean flights for tests: no replay plots, no landing (hold at the end) unless asked."""
    path = tmp / f"{name}.toml"
    path.write_text(f"""
[campaign]
name = "{name}"
run_timeout_s = {run_timeout_s}
plan_timeout_s = 600
plots = false
{plans}
{LIMITS}
[flights]
vehicles = ["quadrotor"]
gust_m_s = {gusts}
seeds = {seeds}
land = {"true" if land else "false"}
""")
    return path


def hop(name: str, displacements: str = "[[12.0, 0.0, 0.0]]", extra: str = "") -> str:
    return HOP.format(name=name, displacements=displacements, extra=extra)


def mintraj_argv(*args: str) -> list[str]:
    return [sys.executable, "-m", "mintraj", *args]


def run_mintraj(*args: str, timeout_s: float = 900) -> subprocess.CompletedProcess[str]:
    return subprocess.run(mintraj_argv(*args), env=SUBPROCESS_ENV, capture_output=True,
                          text=True, timeout=timeout_s)


# A process inherits an ignored SIGINT (pytest-xdist's workers ignore it, as does a
# shell's background job); `mintraj` here must take Ctrl-C as a terminal's would.
_SIGINT_AS_A_TERMINAL = ("import os, signal, sys\n"
                         "signal.signal(signal.SIGINT, signal.SIG_DFL)\n"
                         "os.execv(sys.executable, [sys.executable, '-m', 'mintraj', "
                         "*sys.argv[1:]])\n")


def start_mintraj(*args: str) -> subprocess.Popen[str]:
    return subprocess.Popen([sys.executable, "-c", _SIGINT_AS_A_TERMINAL, *args],
                            env=SUBPROCESS_ENV, text=True, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE)


def rows(out: Path) -> list[dict[str, Any]]:
    table = out / "results.parquet"
    return pq.read_table(table).to_pylist() if table.exists() else []


def _cmdline(pid: int) -> list[str]:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes().decode(errors="replace").split("\0")
    except OSError:
        return []


def _ppid(pid: int) -> int:
    try:
        return int(Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[1])
    except (OSError, IndexError, ValueError):
        return -1


def descendants(root: int) -> list[int]:
    """Every live process under ``root`` (from /proc)."""
    children: dict[int, list[int]] = {}
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            children.setdefault(_ppid(int(entry)), []).append(int(entry))
    out, todo = [], [root]
    while todo:
        for c in children.get(todo.pop(), []):
            out.append(c)
            todo.append(c)
    return out


def flight_children(root: int | None = None) -> list[int]:
    """`python -m campaign.child fly` processes (under ``root``, or anywhere)."""
    pids = descendants(root) if root is not None else [int(e) for e in os.listdir("/proc")
                                                        if e.isdigit()]
    return [p for p in pids if "campaign.child" in _cmdline(p) and "fly" in _cmdline(p)]


def parent_of(pid: int) -> int:
    return _ppid(pid)


def alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def wait_for(what: str, condition: Any, timeout_s: float, poll_s: float = 0.2) -> Any:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        value = condition()
        if value:
            return value
        time.sleep(poll_s)
    raise AssertionError(f"waited {timeout_s:g} s for {what}")
