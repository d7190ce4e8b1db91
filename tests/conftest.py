import os
import subprocess
import sys
from pathlib import Path

import pytest

from planner.plan import Plan, load_plan

os.environ.setdefault("MAVLINK20", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

# the environment the tests run `mintraj` subprocesses in (tests/e2e uses it too)
SUBPROCESS_ENV = {**os.environ, "MAVLINK20": "1", "OMP_NUM_THREADS": "1",
                  "PYTHONUNBUFFERED": "1"}


# One paper-2 plan per session, `mintraj plan --example paper-2` exactly as a user runs
# it: the planner's example tests read it, and the end-to-end tests fly it.
@pytest.fixture(scope="session")
def paper2_plan_path(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("plan") / "paper-2.json"
    done = subprocess.run([sys.executable, "-m", "mintraj", "plan", "--example", "paper-2",
                           "--out", str(out)], env=SUBPROCESS_ENV, capture_output=True, text=True,
                          timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    return out


@pytest.fixture(scope="session")
def paper2_plan(paper2_plan_path: Path) -> Plan:
    return load_plan(paper2_plan_path)
