import os
import sys
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

from tests.hostwatch import HostReport, HostWatch

os.environ.setdefault("MAVLINK20", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

# the environment the tests run `mintraj` subprocesses in (tests/e2e uses it too)
SUBPROCESS_ENV = {**os.environ, "MAVLINK20": "1", "OMP_NUM_THREADS": "1",
                  "PYTHONUNBUFFERED": "1"}


ROOT = Path(__file__).resolve().parent.parent
# Every test module says what kind it is, with a marker (pyproject.toml registers them):
# ``pytestmark = pytest.mark.offline`` (no wall-clock limit in it: solves, matrices,
# encoders, synthetic logs, lockstep flights, UDP peers that only wait for answers) or
# ``pytest.mark.realtime`` (it flies or paces something against the wall clock). A test
# with neither or both stops the collection. `make test` runs the two kinds side by side:
# the real-time ones in one process, the offline ones on two workers under SCHED_IDLE
# (below), as a flight beside a solve of the same priority misses its limits on a slow
# host. The slowest offline modules are also ``pytest.mark.slow(rank=N)``: `make
# test-fast` leaves them out, and `make test`'s workers take them first, rank 1 first
# (the longest), so that a long one taken last does not leave a worker idle at the end.
KINDS = ("offline", "realtime")
# A real-time test that fails while the host itself was disturbed (tests/hostwatch.py:
# a stalled wake-up or the hypervisor taking CPU) gets up to this many more attempts; on
# a quiet host, or after the last attempt, its failure stands.
REALTIME_RERUNS = 2
HOST_REPORT = pytest.StashKey[HostReport]()


def _host_was_disturbed(item: pytest.Item) -> Callable[[], bool]:
    def disturbed() -> bool:
        report = item.stash.get(HOST_REPORT, None)
        return report is not None and report.disturbed
    return disturbed


def _kinds(item: pytest.Item) -> list[str]:
    return [kind for kind in KINDS if item.get_closest_marker(kind) is not None]


def unclassified(items: list[pytest.Item]) -> list[str]:
    """Test ids with neither or both of the two kinds, and the kinds they have."""
    return [f"{item.nodeid}: {' and '.join(_kinds(item)) or 'neither'}"
            for item in items if len(_kinds(item)) != 1]


def _slow_rank(item: pytest.Item) -> int | None:
    mark = item.get_closest_marker("slow")
    return None if mark is None else int(mark.kwargs.get("rank", 99))


@pytest.hookimpl(tryfirst=True)
def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    wrong = unclassified(items)
    if wrong:
        raise pytest.UsageError(
            "every test module needs exactly one of pytest.mark.offline and "
            "pytest.mark.realtime (tests/conftest.py): " + "; ".join(wrong[:10]))
    for item in items:
        if item.get_closest_marker("realtime") is not None:
            item.add_marker(pytest.mark.flaky(reruns=REALTIME_RERUNS,
                                              condition=_host_was_disturbed(item)))
            if "paper2_plan_path" in item.fixturenames:
                item.add_marker(pytest.mark.plan_flight)

    # The offline files, the slow ones first by rank: `make test`'s two workers take
    # whole files in this order. The real-time tests that fly the paper-2 plan run last
    # (alone, in make test).
    def rank(item: pytest.Item) -> tuple[int, int]:
        if item.get_closest_marker("offline") is not None:
            slow = _slow_rank(item)
            return (0, 99 if slow is None else slow)
        return (1, 1 if "paper2_plan_path" in item.fixturenames else 0)

    items.sort(key=rank)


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


# The plans the flights fly: stored outputs of `mintraj plan` (paper-2 on 12 x 5, gates-4
# on its 12 x 8, survey-point on its 10 x 10), made by scripts/regen_stored_plans.py,
# which records how beside each (*.source.json). The solves themselves are
# tests/planner's; tests/test_stored_plan.py checks that these files still load and
# validate.
PAPER2_PLAN = ROOT / "tests" / "data" / "paper2-12x5.json"
GATES4_PLAN = ROOT / "tests" / "data" / "gates4-12x8.json"
SURVEY_POINT_PLAN = ROOT / "tests" / "data" / "survey-point-10x10.json"


@pytest.fixture(scope="session")
def paper2_plan_path() -> Path:
    """The stored paper-2 plan; a real-time test that takes it is a ``plan_flight``."""
    return PAPER2_PLAN
