import fcntl
import os
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

from planner.plan import Plan, load_plan
from tests.hostwatch import HostReport, HostWatch

os.environ.setdefault("MAVLINK20", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

# the environment the tests run `mintraj` subprocesses in (tests/e2e uses it too)
SUBPROCESS_ENV = {**os.environ, "MAVLINK20": "1", "OMP_NUM_THREADS": "1",
                  "PYTHONUNBUFFERED": "1"}


ROOT = Path(__file__).resolve().parent.parent
# Files with no wall-clock limit in them: solves, matrices, encoders, synthetic logs,
# UDP peers that only wait for answers. Every other test flies or paces something against
# the wall clock and is marked ``realtime``. `make test` runs the two sets side by side:
# the real-time ones in one process, the offline ones on two workers under SCHED_IDLE
# (below), as a flight beside a solve of the same priority misses its limits on a slow
# host. A new file is real-time until it is listed here.
OFFLINE = ("tests/planner/", "tests/test_rockit_peer.py", "tests/test_mavio.py", "tests/mavio/",
           "tests/test_supervise.py", "tests/test_ports.py", "tests/test_vehicle_clock.py",
           "tests/logs/test_recorder.py",
           "tests/logs/test_replay.py", "tests/logs/test_tlog.py", "tests/logs/test_mcap_file.py",
           "tests/logs/test_damage.py", "tests/test_corpus.py",
           "tests/logs/test_scene.py",
           "tests/gcs/test_setpoints.py", "tests/gcs/test_telemetry.py",
           "tests/gcs/test_flight_types.py", "tests/test_layout.py", "tests/test_docs.py",
           "tests/gcs/test_clock_silence.py", "tests/sitl/test_models.py",
           "tests/sitl/test_type_mask.py", "tests/test_hostwatch.py",
           # lockstep flights: no wall-clock pacing; one loads the machine on purpose
           "tests/test_runner.py", "tests/campaign/")
# The slowest offline files, longest first (clean-clone run of 2026-12-16, beside the
# real-time run): paper-2's solve 226 s, paper-1's 178, the rest of the transcription
# tests about 230 in all, the obstacles 130, rockit 62, the CLI's solves 60; the
# campaign's 2-worker campaign and its fault tests about 100 each (2026-12-21).
SLOWEST_OFFLINE = ("tests/planner/test_examples.py", "tests/planner/test_transcription.py",
                   "tests/planner/test_example_paper1.py", "tests/planner/test_obstacles.py",
                   "tests/test_rockit_peer.py", "tests/planner/test_cli.py",
                   "tests/planner/test_helion.py", "tests/campaign/test_campaign.py",
                   "tests/campaign/test_faults.py", "tests/planner/test_refinement.py")
# A real-time test that fails while the host itself was disturbed (tests/hostwatch.py:
# a stalled wake-up or the hypervisor taking CPU) gets up to this many more attempts; on
# a quiet host, or after the last attempt, its failure stands.
REALTIME_RERUNS = 2
HOST_REPORT = pytest.StashKey[HostReport]()
PLAN_WAIT_S = 900.0  # another worker's paper-2 solve (600 s subprocess timeout) and then some
# `make test` points its three pytest runs here, so that the paper-2 plan the offline run
# solves is the one the plan flights fly.
SHARED_ENV = "MINTRAJ_TEST_SHARED"
FAST_ENV = "MINTRAJ_TEST_FAST"  # set by `make test-fast`


def _host_was_disturbed(item: pytest.Item) -> Callable[[], bool]:
    def disturbed() -> bool:
        report = item.stash.get(HOST_REPORT, None)
        return report is not None and report.disturbed
    return disturbed


@pytest.hookimpl(tryfirst=True)
def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    offline: set[int] = set()
    rel_path = {id(item): Path(str(item.fspath)).resolve().relative_to(ROOT).as_posix()
                for item in items}
    for item in items:
        if rel_path[id(item)].startswith(OFFLINE):
            offline.add(id(item))
        else:
            item.add_marker(pytest.mark.realtime)
            item.add_marker(pytest.mark.flaky(reruns=REALTIME_RERUNS,
                                              condition=_host_was_disturbed(item)))
            if "paper2_plan_path" in item.fixturenames:
                item.add_marker(pytest.mark.plan_flight)
    # The offline files longest first: `make test`'s two workers take whole files in this
    # order, and a long one taken last leaves the other worker idle at the end. The
    # real-time tests that fly the paper-2 plan run last (alone, in make test).
    def rank(item: pytest.Item) -> tuple[int, int]:
        rel = rel_path[id(item)]
        if id(item) in offline:
            return (0, SLOWEST_OFFLINE.index(rel) if rel in SLOWEST_OFFLINE else 99)
        return (1, 1 if "paper2_plan_path" in item.fixturenames else 0)

    items.sort(key=rank)
    if os.environ.get(FAST_ENV):
        # `make test-fast`: the offline tests but the slowest files (the developers'
        # loop; `make test` runs everything)
        slow = [item for item in items if rel_path[id(item)] in SLOWEST_OFFLINE]
        if slow:
            config.hook.pytest_deselected(items=slow)
            items[:] = [item for item in items if rel_path[id(item)] not in SLOWEST_OFFLINE]


# `make test` sets this to "idle" for the offline run: SCHED_IDLE (Linux), inherited by
# its xdist workers and their solver subprocesses, runs them only on CPU time that nothing
# else wants. nice 19 is not enough on this kernel (6.18, EEVDF): the signed e2e flight
# beside two nice-19 solves lagged 0.07 and 0.22 s behind real time (its limit is 0.2),
# and 0.025, 0.009 and 0.004 s beside two SCHED_IDLE ones (alone: 0.013-0.033 s).
SCHED_ENV = "MINTRAJ_TEST_SCHED"


def pytest_configure(config: pytest.Config) -> None:
    if os.environ.get(SCHED_ENV) == "idle" and hasattr(os, "SCHED_IDLE"):
        try:
            os.sched_setscheduler(0, os.SCHED_IDLE, os.sched_param(0))
        except OSError as err:  # not Linux-like: run at the normal priority, and say so
            print(f"tests: could not switch to SCHED_IDLE ({err}); offline tests at normal "
                  "priority", file=sys.stderr)


_WATCH: list[HostWatch] = []  # one watcher process for the session, started on demand


def _host_watch() -> HostWatch:
    if not _WATCH:
        _WATCH.append(HostWatch().start())
    return _WATCH[0]


@pytest.hookimpl(wrapper=True)
def pytest_runtest_setup(item: pytest.Item) -> Iterator[None]:
    if item.get_closest_marker("realtime") is not None:
        if HOST_REPORT in item.stash:  # an earlier attempt's
            del item.stash[HOST_REPORT]
        _host_watch().mark()  # the window covers the fixtures (a SITL starting) and the call
    return (yield)


@pytest.hookimpl(wrapper=True)
def pytest_runtest_call(item: pytest.Item) -> Iterator[None]:
    """For a real-time test, the host's own record over it (tests/hostwatch.py), kept for
    the rerun condition and shown with the test's report."""
    try:
        return (yield)
    finally:
        if item.get_closest_marker("realtime") is not None:
            report = _host_watch().report()
            item.stash[HOST_REPORT] = report
            item.add_report_section("call", "host", report.describe())


def pytest_sessionfinish(session: pytest.Session) -> None:
    while _WATCH:
        _WATCH.pop().close()


_RERUNS: list[tuple[str, str]] = []


def pytest_runtest_logreport(report: pytest.TestReport) -> None:
    if report.outcome == "rerun":
        host = next((text for name, text in report.sections if name.endswith("host call")),
                    "no host record")
        _RERUNS.append((report.nodeid, host))


def pytest_terminal_summary(terminalreporter: pytest.TerminalReporter) -> None:
    """Every rerun, and what the host did during the attempt that failed."""
    if _RERUNS:
        terminalreporter.section("real-time tests run again after a disturbed host")
        for nodeid, host in _RERUNS:
            terminalreporter.line(f"{nodeid}: {host}")


def _plan_paper2(out: Path) -> None:
    # pinned to the first mesh the planner picks (12 x 5, a third of the time of the
    # plain command's two meshes; bench/planner_bench.py times the plain command)
    done = subprocess.run([sys.executable, "-m", "mintraj", "plan", "--example", "paper-2",
                           "--segments", "12", "--degree", "5", "--quiet", "--out", str(out)],
                          env=SUBPROCESS_ENV, capture_output=True, text=True, timeout=900)
    assert done.returncode == 0, done.stderr[-2000:]


# One paper-2 plan per run, `mintraj plan --example paper-2` as a user runs it (on 12 x 5):
# the planner's example tests read it, and the end-to-end tests fly it. Under xdist, or
# in `make test`'s three runs, the first to ask solves it and the others wait for the file
# (under a lock).
@pytest.fixture(scope="session")
def paper2_plan_path(request: pytest.FixtureRequest,
                     tmp_path_factory: pytest.TempPathFactory) -> Path:
    if os.environ.get(SHARED_ENV):
        shared = Path(os.environ[SHARED_ENV])
    elif hasattr(request.config, "workerinput"):
        shared = tmp_path_factory.getbasetemp().parent / "shared-plan"
    else:  # one process, nobody to share with
        out = tmp_path_factory.mktemp("plan") / "paper-2.json"
        _plan_paper2(out)
        return out
    shared.mkdir(parents=True, exist_ok=True)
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
