"""Flight-log benchmarks: recorder throughput against plain mcap writing, and replay time.

1. Recorder: the messages of a 50 Hz flight (setpoint tx, LOCAL_POSITION_NED and ATTITUDE
   rx, HEARTBEAT 1 Hz), real packed MAVLink 2, through ``FlightRecorder.mavlink``; peer:
   the very MCAP messages the recorder wrote (read back from its file) written again with
   ``mcap.writer.Writer`` alone, same chunk size and compression, in the same run. The
   recorder does more (decoding, JSON encoding, base64 of the raw frame, the lock, the
   flush policy) but writes through logs/mcap_file.py, whose message path is leaner than
   mcap's. Best of five interleaved runs for each.
2. Replay: a synthesized 10-minute 50 Hz flight recorded through the recorder, then
   ``logs.replay.replay`` in process (read, metrics, plots, report) with its phases timed,
   and ``mintraj replay`` as a fresh process (imports included) as the peer. Best of
   three runs each (the machine is shared; the best run is the one least disturbed).
"""

from __future__ import annotations

import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

import logs  # noqa: F401  (MAVLINK20 before pymavlink)
from logs import synthetic
from logs.metrics import align, compare
from logs.reader import read_flight
from logs.recorder import FlightRecorder
from planner.kinematics import straight_line_plan

CALLS = 30_000
ROUNDS = 5
ROUNDS_REPLAY = 3
FLIGHT_50HZ_MSG_S = 50 * 3 * 2 + 50  # setpoint, position, attitude: raw + decoded; pose


def _flight_messages(count: int) -> list[synthetic.TimedMessage]:
    plan = straight_line_plan(np.zeros(3), np.array([900.0, 300.0, -20.0]), 3.0, 1.0, 1.0)
    out = []
    for item in synthetic.messages(plan, synthetic.SyntheticFlight(rate_hz=50.0)):
        out.append(item)
        if len(out) == count:
            break
    return out


def _time_recorder(items: list[synthetic.TimedMessage], path: Path) -> tuple[float, int]:
    t0 = time.perf_counter()
    with FlightRecorder(path) as rec:
        for item in items:
            rec.mavlink(item.message, item.direction)
        count = rec.message_count
    return time.perf_counter() - t0, count


def _time_plain_mcap(source: Path, path: Path) -> tuple[float, int]:
    from mcap.reader import make_reader
    from mcap.writer import CompressionType, Writer

    with source.open("rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None
        rows = [(m.channel_id, m.log_time, m.data, m.publish_time)
                for _, _, m in reader.iter_messages(log_time_order=False)]
    t0 = time.perf_counter()
    with path.open("wb") as out:
        w = Writer(out, chunk_size=32 * 1024, compression=CompressionType.ZSTD)
        w.start()
        for sch in summary.schemas.values():
            w.register_schema(sch.name, sch.encoding, sch.data)
        for ch in summary.channels.values():
            w.register_channel(ch.topic, ch.message_encoding, ch.schema_id)
        for channel, log_time, data, publish_time in rows:
            w.add_message(channel, log_time, data, publish_time)
        w.finish()
    return time.perf_counter() - t0, len(rows)


def _recorder_section(tmp: Path) -> list[str]:
    items = _flight_messages(CALLS)
    # interleaved, so that both see the same load from whatever else runs on the machine
    rec_runs, raw_runs = [], []
    for k in range(ROUNDS):
        rec_runs.append(_time_recorder(items, tmp / f"rec{k}.mcap"))
        raw_runs.append(_time_plain_mcap(tmp / "rec0.mcap", tmp / f"raw{k}.mcap"))
    rec_s, rec_msgs = min(rec_runs)
    raw_s, raw_msgs = min(raw_runs)
    rec_rate, raw_rate = rec_msgs / rec_s, raw_msgs / raw_s
    calls_rate = len(items) / rec_s
    return [
        "### Recorder throughput",
        "",
        f"{len(items)} MAVLink messages of a 50 Hz flight -> {rec_msgs} MCAP messages "
        f"(raw frame + decoded topics), best of {ROUNDS} interleaved runs:",
        "",
        "| writer | MCAP messages/s | MAVLink messages/s |",
        "|---|---|---|",
        f"| `FlightRecorder.mavlink` | {rec_rate:,.0f} | {calls_rate:,.0f} |",
        f"| plain `mcap.writer.Writer`, same messages | {raw_rate:,.0f} | - |",
        "",
        f"- Recorder / plain mcap: **{rec_rate / raw_rate:.2f}x** (goal >= 100k messages/s: "
        f"{'met' if rec_rate >= 100_000 else 'not met'})",
        f"- A 50 Hz flight writes about {FLIGHT_50HZ_MSG_S} MCAP messages/s: the recorder "
        f"has {rec_rate / FLIGHT_50HZ_MSG_S:,.0f}x headroom.",
        "",
    ]


def _mcap_peer_read(path: Path) -> int:
    import json

    from mcap.reader import make_reader

    topics = ["/vehicle/local_position", "/setpoint", "/vehicle/mode", "/events",
              "/plan/reference", "/sitl/truth"]
    count = 0
    with path.open("rb") as f:
        for _, _, msg in make_reader(f).iter_messages(topics=topics, log_time_order=False):
            json.loads(msg.data)
            count += 1
    return count


def _replay_section(tmp: Path) -> list[str]:
    plan = straight_line_plan(np.zeros(3), np.array([480.0, 320.0, -30.0]), 1.0, 0.5, 0.5)
    flight = synthetic.SyntheticFlight(rate_hz=50.0, lag_s=0.3, noise_m=0.02,
                                       pre_roll_s=2.0, post_roll_s=600.0 - plan.tf_s - 2.0)
    path = tmp / "ten_minutes.mcap"
    with FlightRecorder(path) as rec:
        calls = synthetic.record(rec, plan, flight, host_start_ns=1_800_000_000_000_000_000)
    size_mb = path.stat().st_size / 1e6

    import matplotlib  # noqa: F401  (imports outside the timing)

    from logs.replay import replay

    def best(step: Callable[[], object]) -> float:
        times = []
        for _ in range(ROUNDS_REPLAY):
            start = time.perf_counter()
            step()
            times.append(time.perf_counter() - start)
        return min(times)

    flight_log = read_flight(path)
    alignment = align(flight_log, plan)
    read_s = best(lambda: read_flight(path))
    peer_s = best(lambda: _mcap_peer_read(path))
    metrics_s = best(lambda: compare(flight_log, plan, alignment))
    result = replay(path, tmp / "out_nofig", plots=False, warn=lambda _: None)
    nofig_s = best(lambda: replay(path, tmp / "out_nofig", plots=False, warn=lambda _: None))
    full_s = best(lambda: replay(path, tmp / "out", warn=lambda _: None))
    cli_runs = []
    for _ in range(ROUNDS_REPLAY):
        start = time.perf_counter()
        subprocess.run([sys.executable, "-m", "mintraj", "replay", str(path), "--out",
                        str(tmp / "cli")], check=True, capture_output=True)
        cli_runs.append(time.perf_counter() - start)
    cli_s = min(cli_runs)
    duration = result.metrics.flight_duration_s
    return [
        "### Replay of a 10-minute 50 Hz flight",
        "",
        f"{duration:.0f} s of flight, {calls} MAVLink messages, "
        f"{flight_log.message_count} MCAP messages, {size_mb:.1f} MB; best of "
        f"{ROUNDS_REPLAY} runs each:",
        "",
        "| step | s |",
        "|---|---|",
        f"| read the MCAP file (logs.reader) | {read_s:.2f} |",
        f"| peer: `mcap.reader.make_reader`, the same topics, `json.loads` each "
        f"| {peer_s:.2f} |",
        f"| metrics | {metrics_s:.2f} |",
        f"| replay without plots (read, metrics, metrics.json, report.md) | {nofig_s:.2f} |",
        f"| **replay with the four PNG plots** | **{full_s:.2f}** |",
        f"| `mintraj replay` as a new process (Python start-up and imports included) "
        f"| {cli_s:.2f} |",
        "",
        f"- logs.reader / mcap reader: **{peer_s / read_s:.1f}x** faster (it jumps to the "
        "wanted messages through the chunks' message indexes).",
        f"- Goal <= 2 s: {'met' if full_s <= 2.0 else 'not met'} in process "
        f"({full_s:.2f} s); the new process adds {cli_s - full_s:.2f} s of start-up.",
        "",
    ]


def run() -> str:
    with tempfile.TemporaryDirectory(prefix="logs_bench_") as name:
        tmp = Path(name)
        lines = ["## Flight logs (logs/)", ""]
        lines += _recorder_section(tmp)
        lines += _replay_section(tmp)
    return "\n".join(lines)


if __name__ == "__main__":
    print(run())
