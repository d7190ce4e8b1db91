"""`mintraj flight-test` end to end: real planner output, SITL process, UDP, MCAP, replay."""

from __future__ import annotations

import json
import re
import signal
import subprocess
import sys
import threading

import pytest
from mcap.reader import make_reader

from tests.e2e.conftest import ENV, mintraj, pid_alive

pytestmark = pytest.mark.realtime


def test_flight_test_leaves_every_artifact_and_a_one_screen_summary(tmp_path, paper2_plan_path):
    out = tmp_path / "run"
    done = mintraj("flight-test", "--plan", str(paper2_plan_path), "--out", str(out),
                   "--seed", "1", "--max-rms-m", "0.3", "--quiet")
    assert done.returncode == 0, done.stdout + done.stderr[-3000:]
    for name in ("plan.json", "flight.mcap", "truth.mcap", "metrics.json", "report.md",
                 "flight-test.json"):
        assert (out / name).stat().st_size > 0, name
    assert list(out.glob("*.png")), "no plots"
    summary = done.stdout
    assert "flight test completed" in summary and "RMS" in summary and str(out) in summary
    assert len(summary.splitlines()) <= 25
    metrics = json.loads((out / "metrics.json").read_text())
    assert 0.0 < metrics["rms_position_error_m"] <= 0.3
    # The flight log is a finished MCAP with the plan attached, readable without mintraj.
    with open(out / "flight.mcap", "rb") as f:
        reader = make_reader(f)
        summary_rec = reader.get_summary()
        assert summary_rec is not None and summary_rec.statistics.message_count > 1000
        assert any(a.name.endswith(".json") for a in reader.iter_attachments())
    assert not (out / "sitl.pid").exists()
    record = json.loads((out / "flight-test.json").read_text())
    assert not pid_alive(record["result"]["sitl_pid"])
    assert record["config"]["example"] is None  # --plan was flown, not the example
    assert record["result"]["plan_source"] == f"--plan {paper2_plan_path}"


def test_flight_test_with_more_rms_than_allowed_exits_non_zero(tmp_path, paper2_plan_path):
    done = mintraj("flight-test", "--plan", str(paper2_plan_path), "--out", str(tmp_path),
                   "--max-rms-m", "0.001", "--quiet")
    assert done.returncode == 1
    assert "exceeds --max-rms-m" in done.stderr


def test_ctrl_c_mid_flight_stops_the_sitl_and_leaves_a_readable_log(tmp_path, paper2_plan_path):
    out = tmp_path / "run"
    proc = subprocess.Popen([sys.executable, "-m", "mintraj", "flight-test", "--plan",
                             str(paper2_plan_path), "--out", str(out), "--speed", "2"],
                            env=ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    lines: list[str] = []
    streaming = threading.Event()

    def read() -> None:
        assert proc.stderr is not None
        for line in proc.stderr:
            lines.append(line)
            words = line.split()
            if words[:2] == ["stream", "t"] and float(words[2]) >= 4.0:
                streaming.set()

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    log = out / "flight.mcap"
    try:
        assert streaming.wait(120), "the stream never reached plan time 4 s: " + "".join(lines)
        proc.send_signal(signal.SIGINT)
        proc.wait(60)
    finally:
        if proc.poll() is None:
            proc.kill()
    reader.join(5)
    err = "".join(lines)
    assert proc.returncode == 130, err[-2000:]
    assert "interrupted" in err
    sitl_pid = int(re.search(r"\(pid (\d+)\)", err).group(1))
    assert not pid_alive(sitl_pid)
    replayed = mintraj("replay", str(log), "--out", str(tmp_path / "replay"), "--no-plots")
    assert replayed.returncode == 0, replayed.stderr
    assert json.loads((tmp_path / "replay" / "metrics.json").read_text())["position_samples"] > 10


@pytest.mark.parametrize("bad, message", [
    (["--plan", "/nonexistent/plan.json"], "cannot read plan file"),
    (["--speed", "0"], "--speed must be a positive number"),
    (["--gust-m-s", "-1"], "--gust-m-s must be >= 0"),
    (["--link-loss", "2"], "probability"),
    (["--lead-s", "soon"], "expected 'auto' or seconds"),
])
def test_bad_input_is_one_line_and_exit_2(tmp_path, bad, message):
    done = mintraj("flight-test", "--out", str(tmp_path), *bad)
    assert done.returncode == 2
    lines = [ln for ln in done.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and message in lines[0], done.stderr
