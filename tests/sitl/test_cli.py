"""The command line: a ready line, a clean exit on SIGTERM/SIGINT, one-line errors (exit 2),
and the ground-truth log."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from mintraj.ports import free_udp_port
from tests.sitl.helpers import REPO, sitl_process

pytestmark = pytest.mark.realtime

ENV = dict(os.environ, MAVLINK20="1", OMP_NUM_THREADS="1")


def _run(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "sitl", *args], capture_output=True,
                          text=True, timeout=60, env=ENV, cwd=REPO)


@pytest.mark.parametrize("args, expected", [
    (["--mavlink", "nonsense"], "expected udpin://"),
    (["--mavlink", "tcpout://127.0.0.1:5760"], "the SITL speaks UDP"),
    (["--speed", "-1"], "speed must be"),
    (["--signing-key", "/nonexistent/key"], "cannot read signing key"),
    (["--plan", "/nonexistent/plan.json"], "cannot read plan file"),
    (["--gust-m-s", "-2"], "must be >= 0"),
])
def test_bad_input_is_one_line_on_stderr_and_exit_code_2(
        args: list[str], expected: str, capsys: pytest.CaptureFixture[str]) -> None:
    from sitl.cli import main

    port = free_udp_port()
    base = ["--mavlink", f"udpout://127.0.0.1:{port}"]
    assert main(base + args if args[0] != "--mavlink" else args) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and expected in lines[0], lines


def test_bad_input_as_a_process_is_one_line_and_exit_code_2() -> None:
    done = _run("--mavlink", "udpout://127.0.0.1:0")
    assert done.returncode == 2, done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and "port 0 out of range" in lines[0], done.stderr


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_runs_until_a_signal_and_exits_cleanly(sig: int) -> None:
    with sitl_process("--speed", "5") as (proc, _port):
        time.sleep(0.5)
        proc.send_signal(sig)
        assert proc.wait(10) == 0
        assert proc.stderr is not None
        assert "sitl: stopped" in proc.stderr.read()


def test_mintraj_sitl_is_the_same_command() -> None:
    done = subprocess.run([sys.executable, "-m", "mintraj", "sitl", "--help"],
                          capture_output=True, text=True, timeout=60, env=ENV, cwd=REPO)
    assert done.returncode == 0 and "--test-hooks" in done.stdout


def test_truth_log_holds_ground_truth_samples(tmp_path: Path) -> None:
    pytest.importorskip("logs.recorder")
    from mcap.reader import make_reader

    log = tmp_path / "truth.mcap"
    with sitl_process("--speed", "10", "--log", str(log)) as (proc, _port):
        time.sleep(1.0)  # about 10 s of vehicle time
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(10) == 0
    with log.open("rb") as f:
        messages = [json.loads(m.data) for _s, ch, m in make_reader(f).iter_messages()
                    if ch.topic == "/sitl/truth"]
    assert len(messages) > 100  # 50 Hz of vehicle time
    assert all(len(m["position_ned_m"]) == 3 for m in messages[:10])
