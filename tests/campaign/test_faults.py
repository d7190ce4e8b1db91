"""Campaign faults on loopback, every one real: a worker SIGKILLed mid-flight, a flight
process crashed by SIGSEGV, a solve that does not converge, a flight past its timeout,
the client interrupted with Ctrl-C and started again."""

from __future__ import annotations

import os
import signal
import time
from pathlib import Path

import pytest

from tests.campaign.conftest import (
    alive,
    campaign_file,
    descendants,
    flight_children,
    hop,
    parent_of,
    rows,
    run_mintraj,
    start_mintraj,
    wait_for,
)

pytestmark = [pytest.mark.offline, pytest.mark.slow(rank=9)]


def _finish(proc, timeout_s: float = 600) -> tuple[int, str]:  # type: ignore[no-untyped-def]
    _, err = proc.communicate(timeout=timeout_s)
    return proc.returncode, err


@pytest.mark.timeout(900)
def test_a_killed_worker_a_crashed_flight_and_a_solve_that_does_not_converge(
        tmp_path: Path) -> None:
    """One campaign, three faults: a worker SIGKILLed mid-flight (its run flies again
    elsewhere, once), a flight process killed by SIGSEGV and a plan that does not converge
    (both failed with their reasons, the campaign goes on); then --rerun-failed."""
    plans = hop("good", "[[6.0, 0.0, 0.0]]") + hop("stubborn", "[[12.0, 3.0, 0.0]]",
                                                 ", max_iterations = 3")
    path = campaign_file(tmp_path, plans=plans, seeds=3)
    out = tmp_path / "out"
    proc = start_mintraj("campaign", str(path), "--out", str(out), "--workers", "2")
    first = wait_for("a flight in progress", lambda: flight_children(proc.pid), 300)[0]
    time.sleep(1.5)  # well into the flight
    worker = parent_of(first)
    killed = descendants(worker)
    os.kill(worker, signal.SIGKILL)
    wait_for("the worker gone", lambda: not alive(worker), 10)
    second = wait_for("another flight", lambda: [p for p in flight_children(proc.pid)
                                                 if p not in killed], 300)[0]
    time.sleep(1.0)
    os.kill(second, signal.SIGSEGV)
    code, err = _finish(proc)
    assert code == 1, err[-3000:]  # failures: exit 1, the campaign went on
    table = rows(out)
    assert len(table) == 6 and len({r["run_id"] for r in table}) == 6
    good = [r for r in table if r["plan_group"] == "good"]
    crashed = [r for r in good if r["status"].startswith("crashed")]
    assert len(crashed) == 1 and "SIGSEGV" in crashed[0]["status"], [r["status"] for r in good]
    assert sum(r["status"] == "ok" for r in good) == 2  # the killed worker's run among them
    for r in table:
        if r["plan_group"] == "stubborn":
            assert r["status"].startswith("plan failed: did not converge"), r["status"]
    assert not any(alive(p) for p in killed)  # its flight and SITL died with the worker
    summary = (out / "summary.md").read_text()
    assert "## Failures" in summary and "SIGSEGV" in summary and "did not converge" in summary
    # --rerun-failed: the crashed flight flies again; the plan fails again; the ok ones stay.
    ok_before = {r["run_id"]: r["finished_unix_s"] for r in table if r["status"] == "ok"}
    again = run_mintraj("campaign", str(path), "--out", str(out), "--rerun-failed",
                        "--workers", "2")
    assert again.returncode == 1, again.stderr[-2000:]
    after = {r["run_id"]: r for r in rows(out)}
    assert len(after) == 6
    assert sum(r["status"] == "ok" for r in after.values()) == 3
    for run_id, finished in ok_before.items():
        assert after[run_id]["finished_unix_s"] == finished


@pytest.mark.timeout(600)
def test_a_flight_past_its_timeout_is_failed_and_leaves_no_process(tmp_path: Path) -> None:
    path = campaign_file(tmp_path, plans=hop("hop", "[[6.0, 0.0, 0.0]]"), seeds=1,
                         run_timeout_s=4)
    out = tmp_path / "out"
    done = run_mintraj("campaign", str(path), "--out", str(out), "--workers", "1")
    assert done.returncode == 1, done.stderr[-2000:]
    (row,) = rows(out)
    assert row["status"] == "timeout: no result within 4 s"
    assert not flight_children()


@pytest.mark.timeout(900)
def test_ctrl_c_stops_at_once_and_a_restart_resumes_without_counting_twice(
        tmp_path: Path) -> None:
    path = campaign_file(tmp_path, plans=hop("hop", "[[6.0, 0.0, 0.0]]"), seeds=2)
    out = tmp_path / "out"
    proc = start_mintraj("campaign", str(path), "--out", str(out), "--workers", "1")
    wait_for("a first result", lambda: len(rows(out)) >= 1, 300)
    wait_for("the next flight", lambda: flight_children(proc.pid), 120)
    under = descendants(proc.pid)
    proc.send_signal(signal.SIGINT)
    started = time.monotonic()
    code, err = _finish(proc, 60)
    assert code == 130, err[-2000:]
    assert time.monotonic() - started < 30
    wait_for("every process of the campaign gone", lambda: not any(alive(p) for p in under),
             20)
    first = {r["run_id"]: r["finished_unix_s"] for r in rows(out)}
    assert len(first) == 1
    assert all(r["status"] == "ok" for r in rows(out))
    again = run_mintraj("campaign", str(path), "--out", str(out), "--workers", "1")
    assert again.returncode == 0, again.stderr[-2000:]
    table = rows(out)
    assert len(table) == 2 and len({r["run_id"] for r in table}) == 2
    assert all(r["status"] == "ok" for r in table)
    assert {r["run_id"]: r["finished_unix_s"] for r in table if r["run_id"] in first} == first
