import fcntl
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from planner.plan import Plan, load_plan

os.environ.setdefault("MAVLINK20", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

# the environment the tests run `mintraj` subprocesses in (tests/e2e uses it too)
SUBPROCESS_ENV = {**os.environ, "MAVLINK20": "1", "OMP_NUM_THREADS": "1",
                  "PYTHONUNBUFFERED": "1"}


ROOT = Path(__file__).resolve().parent.parent
# Tests that only compute (solves, matrices), as opposed to the ones that fly a vehicle
# in real time over UDP. With two xdist workers (`make test TEST_WORKERS=2`), each group
# runs on one worker: a solve beside a flight, never two flights beside each other.
COMPUTE_ONLY = ("tests/planner/", "tests/test_rockit_peer.py")
PLAN_WAIT_S = 900.0  # another worker's paper-2 solve (600 s subprocess timeout) and then some


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    if not config.pluginmanager.hasplugin("xdist"):
        return
    compute: set[int] = set()
    for item in items:
        rel = Path(str(item.fspath)).resolve().relative_to(ROOT).as_posix()
        group = "compute" if rel.startswith(COMPUTE_ONLY) else "realtime"
        item.add_marker(pytest.mark.xdist_group(group))
        if group == "compute":
            compute.add(id(item))
    # The compute worker solves the paper-2 plan first (its planner tests that read it
    # run first) and the real-time worker flies it last (tests/e2e), by when it is on
    # disk: the solve is compute, and a flight beside it should not wait at the lock. In
    # one process (the default) this only moves those tests; the plan is solved once
    # either way.
    def rank(item: pytest.Item) -> int:
        uses_plan = "paper2_plan_path" in item.fixturenames
        if id(item) in compute:
            return 0 if uses_plan else 1
        return 3 if uses_plan else 2

    items.sort(key=rank)


def _plan_paper2(out: Path) -> None:
    done = subprocess.run([sys.executable, "-m", "mintraj", "plan", "--example", "paper-2",
                           "--out", str(out)], env=SUBPROCESS_ENV, capture_output=True, text=True,
                          timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]


# One paper-2 plan per run, `mintraj plan --example paper-2` exactly as a user runs it:
# the planner's example tests read it, and the end-to-end tests fly it. Under xdist the
# first worker to ask solves it and the other waits for the file (under a lock).
@pytest.fixture(scope="session")
def paper2_plan_path(request: pytest.FixtureRequest,
                     tmp_path_factory: pytest.TempPathFactory) -> Path:
    if not hasattr(request.config, "workerinput"):  # no xdist workers: this process
        out = tmp_path_factory.mktemp("plan") / "paper-2.json"
        _plan_paper2(out)
        return out
    shared = tmp_path_factory.getbasetemp().parent / "shared-plan"
    shared.mkdir(exist_ok=True)
    out = shared / "paper-2.json"
    deadline = time.monotonic() + PLAN_WAIT_S
    with open(shared / "lock", "w") as lock:
        while True:
            try:
                fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
                break
            except BlockingIOError:
                if time.monotonic() > deadline:
                    pytest.fail(f"waited {PLAN_WAIT_S:.0f} s for another worker's paper-2 plan")
                time.sleep(0.5)
        try:
            if not out.exists():
                _plan_paper2(out)
        finally:
            fcntl.flock(lock, fcntl.LOCK_UN)
    return out


@pytest.fixture(scope="session")
def paper2_plan(paper2_plan_path: Path) -> Plan:
    return load_plan(paper2_plan_path)
