"""End-to-end fixtures: one paper-2 plan per session, solved by the real planner."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from planner.plan import Plan, load_plan

ENV = {**os.environ, "MAVLINK20": "1", "OMP_NUM_THREADS": "1", "PYTHONUNBUFFERED": "1"}


@pytest.fixture(scope="session")
def paper2_plan_path(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """`mintraj plan --example paper-2`, exactly as a user runs it."""
    out = tmp_path_factory.mktemp("plan") / "paper-2.json"
    done = subprocess.run([sys.executable, "-m", "mintraj", "plan", "--example", "paper-2",
                           "--out", str(out)], env=ENV, capture_output=True, text=True,
                          timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    return out


@pytest.fixture(scope="session")
def paper2_plan(paper2_plan_path: Path) -> Plan:
    return load_plan(paper2_plan_path)


def mintraj(*args: str, timeout_s: float = 300.0) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "mintraj", *args], env=ENV,
                          capture_output=True, text=True, timeout=timeout_s)


def pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    # A zombie is dead for our purposes; /proc says which.
    try:
        state = Path(f"/proc/{pid}/stat").read_text().split(")")[-1].split()[0]
    except OSError:
        return False
    return state != "Z"
