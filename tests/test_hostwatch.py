"""The host watch sees a machine that stops (the suite's reruns rest on it)."""

import os
import signal
import time

import pytest

from tests.hostwatch import STALL_S, HostReport, HostWatch

pytestmark = pytest.mark.offline


def test_a_stopped_watcher_reports_the_stall_and_calls_the_host_disturbed():
    watch = HostWatch().start()
    try:
        time.sleep(0.1)
        calm = watch.report()
        assert calm.wakeups > 20  # it watches, every 2 ms
        watch.mark()
        assert watch._proc is not None
        os.kill(watch._proc.pid, signal.SIGSTOP)  # what a hypervisor's steal does to it
        time.sleep(0.08)
        os.kill(watch._proc.pid, signal.SIGCONT)
        time.sleep(0.05)
        report = watch.report()
    finally:
        watch.close()
    assert report.worst_late_s >= 0.07, report.describe()
    assert report.stalls >= 1 and report.disturbed, report.describe()


def test_a_report_is_quiet_below_both_limits():
    quiet = HostReport(wall_s=10.0, wakeups=4000, worst_late_s=STALL_S / 2, stalls=0,
                       steal_s=0.5, cores=2)
    assert not quiet.disturbed and "quiet" in quiet.describe()
    stolen = HostReport(wall_s=10.0, wakeups=4000, worst_late_s=0.001, stalls=0,
                        steal_s=3.0, cores=2)  # 15 % of two cores
    assert stolen.disturbed and "disturbed" in stolen.describe()
    tick = HostReport(wall_s=0.02, wakeups=10, worst_late_s=0.001, stalls=0,
                      steal_s=0.01, cores=2)  # one 10 ms tick of the counter, in 20 ms
    assert not tick.disturbed
