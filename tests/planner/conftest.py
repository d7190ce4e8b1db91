import subprocess
import sys

import pytest

from planner.plan import Plan, load_plan
from tests.conftest import SUBPROCESS_ENV


@pytest.fixture(scope="session")
def paper2_plan(tmp_path_factory: pytest.TempPathFactory) -> Plan:
    """paper-2 solved in this run, `mintraj plan --example paper-2` as a user runs it,
    pinned to the first mesh the planner picks (12 x 5, a third of the time of the plain
    command's two meshes; bench/planner_bench.py times the plain command). The flights
    fly a stored output of the same command instead (tests/conftest.py's PAPER2_PLAN)."""
    out = tmp_path_factory.mktemp("plan") / "paper-2.json"
    done = subprocess.run([sys.executable, "-m", "mintraj", "plan", "--example", "paper-2",
                           "--segments", "12", "--degree", "5", "--quiet", "--out", str(out)],
                          env=SUBPROCESS_ENV, capture_output=True, text=True, timeout=900)
    assert done.returncode == 0, done.stderr[-2000:]
    return load_plan(out)
