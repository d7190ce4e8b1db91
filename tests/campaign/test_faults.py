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


def _finish(proc, timeout_s: float = 600) -> tuple[int, str]:  # type: ignore[no-untyped-def]
    _, err = proc.communicate(timeout=timeout_s)
    return proc.returncode, err


@pytest.mark.timeout(900)
def test_a_worker_killed_mid_flight_has_its_run_flown_elsewhere_once(tmp_path: Path) -> None:
    path = campaign_file(tmp_path, plans=hop("hop"), seeds=3)
    out = tmp_path / "out"
    proc = start_mintraj("campaign", str(path), "--out", str(out), "--workers", "2")
    child = wait_for("a flight in progress", lambda: flight_children(proc.pid), 300)[0]
    time.sleep(2.0)  # well into the flight
    worker = parent_of(child)
    worker_children = descendants(worker)
    os.kill(worker, signal.SIGKILL)
    wait_for("the worker gone", lambda: not alive(worker), 10)
    code, err = _finish(proc)
    assert code == 0, err[-3000:]
    table = rows(out)
    assert len(table) == 3 and len({r["run_id"] for r in table}) == 3
    assert all(r["status"] == "ok" for r in table), [r["status"] for r in table]
    # the killed worker's flight and its SITL did not outlive it
    assert not any(alive(p) for p in worker_children)


@pytest.mark.timeout(900)
def test_a_crashed_flight_and_a_solve_that_does_not_converge_are_failed_with_reasons(
        tmp_path: Path) -> None:
    plans = hop("good") + hop("stubborn", "[[12.0, 3.0, 0.0]]", ", max_iterations = 3")
    path = campaign_file(tmp_path, plans=plans, seeds=2)
    out = tmp_path / "out"
    proc = start_mintraj("campaign", str(path), "--out", str(out), "--workers", "2")
    child = wait_for("a flight in progress", lambda: flight_children(proc.pid), 300)[0]
    time.sleep(1.0)
    os.kill(child, signal.SIGSEGV)
    code, err = _finish(proc)
    assert code == 1, err[-3000:]  # failures: exit 1, the campaign went on
    table = {r["plan_name"].split("[")[0] + str(r["seed"]): r for r in rows(out)}
    assert len(table) == 4
    crashed = [r for r in table.values() if r["status"].startswith("crashed")]
    assert len(crashed) == 1 and "SIGSEGV" in crashed[0]["status"], \
        [r["status"] for r in table.values()]
    assert sum(r["status"] == "ok" for r in table.values()) == 1
    for seed in (0, 1):
        status = table[f"stubborn{seed}"]["status"]
        assert status.startswith("plan failed: did not converge"), status
    summary = (out / "summary.md").read_text()
    assert "## Failures" in summary and "SIGSEGV" in summary and "did not converge" in summary
    # --rerun-failed: the crashed flight flies again; the plan fails again; the ok one stays.
    ok_before = {r["run_id"]: r["finished_unix_s"] for r in rows(out) if r["status"] == "ok"}
    again = run_mintraj("campaign", str(path), "--out", str(out), "--rerun-failed",
                        "--workers", "2")
    assert again.returncode == 1, again.stderr[-2000:]
    after = {r["run_id"]: r for r in rows(out)}
    assert len(after) == 4
    assert sum(r["status"] == "ok" for r in after.values()) == 2
    for run_id, finished in ok_before.items():
        assert after[run_id]["finished_unix_s"] == finished


@pytest.mark.timeout(600)
def test_a_flight_past_its_timeout_is_failed_and_leaves_no_process(tmp_path: Path) -> None:
    path = campaign_file(tmp_path, plans=hop("hop"), seeds=1, run_timeout_s=4)
    out = tmp_path / "out"
    done = run_mintraj("campaign", str(path), "--out", str(out), "--workers", "1")
    assert done.returncode == 1, done.stderr[-2000:]
    (row,) = rows(out)
    assert row["status"] == "timeout: no result within 4 s"
    assert not flight_children()


@pytest.mark.timeout(900)
def test_ctrl_c_stops_at_once_and_a_restart_resumes_without_counting_twice(
        tmp_path: Path) -> None:
    path = campaign_file(tmp_path, plans=hop("hop"), seeds=3)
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
    assert 1 <= len(first) < 3
    assert all(r["status"] == "ok" for r in rows(out))
    again = run_mintraj("campaign", str(path), "--out", str(out), "--workers", "1")
    assert again.returncode == 0, again.stderr[-2000:]
    table = rows(out)
    assert len(table) == 3 and len({r["run_id"] for r in table}) == 3
    assert all(r["status"] == "ok" for r in table)
    assert {r["run_id"]: r["finished_unix_s"] for r in table if r["run_id"] in first} == first
