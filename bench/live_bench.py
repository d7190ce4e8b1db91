"""Does a live Foxglove view touch the setpoint stream? Jitter p99 with 0, 3 and stalled
viewers.

Each case streams SET_POSITION_TARGET_LOCAL_NED at 50 Hz with ``gcs.stream.
SetpointStreamer`` over loopback UDP to a receiver in its own process, which timestamps
every datagram (bench/stream_bench.py's receiver and statistics: jitter = |inter-arrival
- 20 ms|). The sending process records as a flight does: a FlightRecorder on the link
(every frame sent), a plan reference per setpoint, and a telemetry thread feeding it
LOCAL_POSITION_NED, ATTITUDE and the tracking error at 50 Hz, as a vehicle's would, at
the priorities gcs gives them (link threads SCHED_RR 5, the recorder's flush thread and
the live view's publisher 4, the stream 10; best effort).

Cases: the recorder alone (file only); with a live view (logs/live.py) and no client;
with 3 clients reading everything; with 1 reading and 1 that subscribes to every channel
and then never reads (its socket fills, the server drops for it). The clients are real
WebSocket clients (tests/foxglove_client.py: ``websockets``, subprotocol
``foxglove.sdk.v1``, every message decoded) in another process, as the Foxglove app
would be. Duration per case: ``MINTRAJ_LIVE_BENCH_S`` (default 15 s);
the four cases run in turn, ``MINTRAJ_LIVE_BENCH_ROUNDS`` times (default 3), so that a
disturbance of the shared host falls on every case alike; the table gives each case's
median over the rounds and the range of its p99.
The machine is shared with other engineers' jobs: figures are of this run, on that host.
"""

from __future__ import annotations

import contextlib
import json
import os
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

from bench.stream_bench import _RECEIVER, RATE_HZ, _link_to, _stats
from mavio.protocol import (
    MavComponent,
)
from mintraj.ports import free_tcp_port

ROOT = Path(__file__).resolve().parent.parent  # the clients: tests/foxglove_client.py


def _telemetry(rec: object, stop: threading.Event) -> None:
    """A vehicle's share of the recording: position, attitude and tracking error at 50 Hz,
    from a thread at the priority of the link's receive thread (SCHED_RR 5, gcs/link.py)."""
    from pymavlink.dialects.v20 import common

    with contextlib.suppress(AttributeError, OSError):
        os.sched_setscheduler(0, os.SCHED_RR, os.sched_param(5))
    mav = common.MAVLink(None, srcSystem=1, srcComponent=MavComponent.AUTOPILOT1)
    t0 = time.monotonic()
    k = 0
    while not stop.is_set():
        boot_ms = int((time.monotonic() - t0) * 1000)
        x = 0.01 * k
        pos = mav.local_position_ned_encode(boot_ms, x, 0.0, -5.0, 0.5, 0.0, 0.0)
        att = mav.attitude_encode(boot_ms, 0.01, -0.02, 0.3, 0.0, 0.0, 0.0)
        for m in (pos, att):
            m.pack(mav)
            rec.mavlink(m, "rx")  # type: ignore[attr-defined]
        rec.tracking_error(boot_ms / 1000.0, (0.01, -0.02, 0.03))  # type: ignore[attr-defined]
        k += 1
        stop.wait(max(0.0, t0 + k / RATE_HZ - time.monotonic()))


def _case(live: bool, reading: int, stalled: int, duration_s: float) -> dict[str, object]:
    from gcs.setpoints import PositionNedYaw, hold_at
    from gcs.stream import SetpointStreamer
    from logs.live import LiveAddress, LiveView
    from logs.recorder import FlightRecorder
    from planner.kinematics import straight_line_plan

    rx = subprocess.Popen([sys.executable, "-c", _RECEIVER, "0", str(duration_s), "1"],
                          stdout=subprocess.PIPE, text=True)
    assert rx.stdout is not None
    port = int(rx.stdout.readline())
    view = LiveView(LiveAddress("127.0.0.1", free_tcp_port())) if live else None
    clients = None
    if view is not None and reading + stalled:
        clients = subprocess.Popen([sys.executable, "-m", "tests.foxglove_client",
                                    view.address.url, str(reading), str(stalled),
                                    str(duration_s + 2.0)],
                                   stdout=subprocess.PIPE, text=True, cwd=ROOT)
    tmp = tempfile.mkdtemp(prefix="live-bench-")
    rec = FlightRecorder(Path(tmp) / "flight.mcap", sinks=() if view is None else (view,),
                         realtime=True)  # as gcs.flight opens it
    rec.attach_plan(straight_line_plan((0, 0, -5), (30, 0, -5), 3.8, 0.8, 0.85))
    rec.origin_offset((0.0, 0.0, 0.0))
    link = _link_to(port, True)
    link.add_listener(lambda m, d, ns: rec.mavlink(m, d, log_time_ns=ns))  # type: ignore[attr-defined]
    sp = hold_at(PositionNedYaw(north_m=1.0, east_m=2.0, down_m=-5.0, yaw_rad=0.0))
    stop = threading.Event()
    feeder = threading.Thread(target=_telemetry, args=(rec, stop), daemon=True)
    time.sleep(1.0)  # the clients connected and subscribed before the stream starts
    feeder.start()

    def on_sent(s: object, now_s: float) -> None:
        rec.reference(0.0, (1.0, 2.0, -5.0), (0, 0, 0), (0, 0, 0), 0.0, None)

    try:
        streamer = SetpointStreamer(link, RATE_HZ, on_sent, realtime=True).start(sp)  # type: ignore[arg-type]
        time.sleep(duration_s + 1.0)
        skipped = streamer.stop().skipped
    finally:
        stop.set()
        feeder.join(5)
        link.close()  # type: ignore[attr-defined]
        out, _ = rx.communicate(timeout=30)
        rec.close()
        poses = json.loads(clients.communicate(timeout=60)[0]) if clients else []
        stats = view.stats() if view is not None else None
        if view is not None:
            view.close()
    s = _stats(np.asarray(json.loads(out), dtype=np.int64) / 1e9, on_grid=True)
    return {**s, "skipped": skipped, "poses": poses, "messages": rec.message_count,
            "dropped": stats.dropped if stats else 0}


def run() -> str:
    duration_s = float(os.environ.get("MINTRAJ_LIVE_BENCH_S", "15"))
    rounds = int(os.environ.get("MINTRAJ_LIVE_BENCH_ROUNDS", "3"))
    cases = [("recorder only, no live view", False, 0, 0),
             ("live view, 0 clients", True, 0, 0),
             ("live view, 3 clients reading", True, 3, 0),
             ("live view, 1 reading + 1 never reading", True, 1, 1)]
    runs: dict[str, list[dict[str, object]]] = {c[0]: [] for c in cases}
    for _ in range(rounds):
        for label, live, reading, stalled in cases:
            runs[label].append(_case(live, reading, stalled, duration_s))
    rows = []
    p99 = {}
    for label, _, reading, _ in cases:
        rs = runs[label]

        def med(key: str, rs: list[dict[str, object]] = rs) -> float:
            return float(np.median([float(r[key]) for r in rs]))  # type: ignore[arg-type]

        p99s = [float(r["p99_ms"]) for r in rs]  # type: ignore[arg-type]
        p99[label] = med("p99_ms")
        rates = [n / duration_s for r in rs for n in r["poses"][:reading]]  # type: ignore[index]
        rate = f"{min(rates):.1f}-{max(rates):.1f}" if rates else "-"
        rows.append(f"| {label} | {med('n'):.0f} | {sum(int(r['skipped']) for r in rs)} | "  # type: ignore[call-overload]
                    f"{med('rate_hz'):.3f} | {med('p50_ms'):.3f} | {p99[label]:.3f} "
                    f"({min(p99s):.3f}-{max(p99s):.3f}) | {med('max_ms'):.2f} | "
                    f"{med('messages'):.0f} | {sum(int(r['dropped']) for r in rs)} | {rate} |")  # type: ignore[call-overload]
    base = p99[cases[0][0]]
    worst = max(p99.values())
    return "\n".join([
        "## Live view and the setpoint stream (bench/live_bench.py)",
        "",
        f"SET_POSITION_TARGET_LOCAL_NED at {RATE_HZ:g} Hz (SetpointStreamer, SCHED_RR when "
        "permitted) to a receiver in its own process over loopback UDP, while the sending "
        "process records as in flight (every frame sent, a reference per setpoint, "
        f"position, attitude and tracking error at {RATE_HZ:g} Hz) and serves it live to "
        "Foxglove WebSocket clients in another process (websockets, foxglove.sdk.v1). "
        f"{duration_s:g} s per case, the four cases in turn, {rounds} rounds; medians over "
        "the rounds (p99: median, and its range). Jitter = |inter-arrival - 20 ms| at the "
        "receiver. The host was shared with other engineers' solves and tests.",
        "",
        "| case | setpoints | ticks skipped (all rounds) | rate Hz | p50 ms | p99 ms (range) | "
        "max ms | messages recorded | dropped by the view (all rounds) | "
        "poses/s per reading client (range) |",
        "|---|---|---|---|---|---|---|---|---|---|",
        *rows,
        "",
        f"Median p99 jitter with a live view, at worst {worst:.3f} ms, against {base:.3f} ms "
        "for the recorder alone, in the same rounds.",
    ])


if __name__ == "__main__":
    print(run())
