"""Files cut short: at random byte offsets, and by SIGKILL of a recording process."""

from __future__ import annotations

import io
import os
import random
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest
from mcap.exceptions import McapError
from mcap.reader import NonSeekingReader, make_reader

from logs.reader import LogReadError, read_flight
from logs.replay import replay

pytestmark = pytest.mark.realtime

ROOT = Path(__file__).resolve().parents[2]


def _mcap_complete_messages(data: bytes) -> int:
    """What the mcap library alone yields from a cut file (every complete message)."""
    count = 0
    try:
        for _ in NonSeekingReader(io.BytesIO(data)).iter_messages(log_time_order=False):
            count += 1
    except Exception:  # EndOfFile, or the decompressor on a chunk cut mid-way
        pass
    return count


def _chunk_ends(path: Path, topic: str) -> list[int]:
    """End offsets of the chunks that hold messages on ``topic``, in file order."""
    with path.open("rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    channel = next(c.id for c in summary.channels.values() if c.topic == topic)
    return sorted(ci.chunk_start_offset + ci.chunk_length for ci in summary.chunk_indexes
                  if channel in ci.message_index_offsets)


def test_a_file_cut_at_20_random_offsets_replays_every_time(flight_mcap: Path,
                                                            tmp_path: Path) -> None:
    data = flight_mcap.read_bytes()
    full = read_flight(flight_mcap)
    # Before the second chunk with setpoints there may be no position inside the plan yet:
    # nothing to compare (that case is refused, below). Offsets are drawn after it.
    lo = _chunk_ends(flight_mcap, "/setpoint")[1]
    rng = random.Random(20261213)
    offsets = sorted(rng.randrange(lo, len(data)) for _ in range(20))
    previous = 0
    for offset in offsets:
        cut = tmp_path / f"cut_{offset}.mcap"
        cut.write_bytes(data[:offset])
        warnings: list[str] = []
        result = replay(cut, tmp_path / f"out_{offset}", plots=False, warn=warnings.append)
        flight = read_flight(cut)
        assert len(warnings) == 1 and "no MCAP footer" in warnings[0], warnings
        assert not flight.complete
        assert flight.message_count == _mcap_complete_messages(data[:offset]), offset
        assert previous <= flight.message_count <= full.message_count
        previous = flight.message_count
        assert result.metrics.compared_samples >= 1
        assert "cut short" in result.report_path.read_text()


def test_a_file_cut_before_any_position_is_refused_in_one_line(flight_mcap: Path,
                                                               tmp_path: Path) -> None:
    data = flight_mcap.read_bytes()
    for offset in (3, 200, _chunk_ends(flight_mcap, "/vehicle/local_position")[0] - 1):
        cut = tmp_path / f"early_{offset}.mcap"
        cut.write_bytes(data[:offset])
        with pytest.raises(LogReadError) as err:
            replay(cut, tmp_path / "o", plots=False, warn=lambda _: None)
        assert "\n" not in str(err.value)


RECORDING_SCRIPT = textwrap.dedent("""
    import os, sys, time
    import numpy as np
    import logs
    from logs import synthetic
    from logs.recorder import FlightRecorder
    from planner.kinematics import straight_line_plan

    path, side = sys.argv[1], sys.argv[2]
    plan = straight_line_plan(np.zeros(3), np.array([60.0, 30.0, -5.0]), 3.0, 1.5, 2.0)
    fd = os.open(side, os.O_WRONLY | os.O_CREAT | os.O_APPEND)
    rec = FlightRecorder(path)
    rec.attach_plan(plan)
    start = time.monotonic()
    first = None
    for item in synthetic.messages(plan, synthetic.SyntheticFlight(rate_hz=50.0)):
        if first is None:
            first = item.vehicle_time_s
        delay = (item.vehicle_time_s - first) - (time.monotonic() - start)
        if delay > 0:
            time.sleep(delay)
        log_ns = time.time_ns()
        rec.mavlink(item.message, item.direction, log_time_ns=log_ns)
        # unbuffered: the kernel holds it even after SIGKILL
        os.write(fd, f"{log_ns} {rec.message_count}\\n".encode())
""")


def test_sigkill_mid_flight_loses_at_most_the_last_second(tmp_path: Path) -> None:
    path, side = tmp_path / "killed.mcap", tmp_path / "written.txt"
    env = dict(os.environ, PYTHONPATH=str(ROOT), MAVLINK20="1", OMP_NUM_THREADS="1")
    proc = subprocess.Popen([sys.executable, "-c", RECORDING_SCRIPT, str(path), str(side)],
                            env=env, stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            lines = side.read_text().splitlines() if side.exists() else []
            if len(lines) > 2 and int(lines[-2].split()[0]) - int(lines[0].split()[0]) > 4.0e9:
                break
            assert proc.poll() is None, proc.stderr.read() if proc.stderr else ""
            time.sleep(0.1)
        else:
            pytest.fail("the recording process did not record 4 s within 60 s")
        kill_ns = time.time_ns()
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=10)
    assert proc.returncode == -signal.SIGKILL
    written = [tuple(map(int, line.split())) for line in side.read_text().splitlines()
               if len(line.split()) == 2]
    threshold = kill_ns - 1_000_000_000
    expected = max(count for log_ns, count in written if log_ns <= threshold)
    assert expected > 600  # about 3 s of a 50 Hz flight (setpoint, position, attitude)

    flight = read_flight(path)
    assert not flight.complete
    # the file is written in order, so what is recovered is a prefix of what was written
    assert flight.message_count >= 0.99 * expected, (flight.message_count, expected)
    with path.open("rb") as f:
        by_time = 0
        try:
            for _, _, msg in NonSeekingReader(f).iter_messages(log_time_order=False):
                by_time += msg.log_time <= threshold
        except McapError:
            pass
    assert by_time >= 0.99 * expected, (by_time, expected)
    total = written[-1][1]
    print(f"SIGKILL: {expected} messages written up to 1 s before the kill, "
          f"{by_time} of them recovered; {flight.message_count} of {total} written in all")
    result = replay(path, tmp_path / "out", plots=False, warn=lambda _: None)
    assert result.metrics.compared_samples > 100
