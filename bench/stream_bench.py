"""Setpoint-stream timing at the receiver: jitter (p50, p99, max) and drift at 50 Hz.

Two senders in the same run, same link, same receiver:

* mintraj's ``gcs.stream.SetpointStreamer`` (absolute deadlines), and
* a naive loop, ``send(); time.sleep(dt)``, as MAVSDK's examples pace themselves.

The receiver is a separate process (its own interpreter, so it does not share the
sender's GIL) that timestamps each SET_POSITION_TARGET_LOCAL_NED datagram with
``time.monotonic_ns()`` right after a blocking ``recvfrom`` on loopback UDP. Jitter is
|inter-arrival - 20 ms|; drift is the last arrival minus where a perfect 50 Hz clock
started at the first arrival would put it. Each sender runs idle and with both cores
loaded (two busy-looping processes). Duration per case: ``MINTRAJ_STREAM_BENCH_S``
(default 60 s; drift of the naive loop grows linearly, so 10 minutes is extrapolated as
drift x 10 / duration in minutes; set it to 600 for a true 10-minute run).

Priority: the ground station's stream thread asks for SCHED_RR (gcs.stream, best effort)
and the receiver, standing in for an autopilot's link task, for SCHED_FIFO; the naive
loop gets the same priority, so the comparison is of the pacing alone. One loaded case
runs everything at normal priority to show what the priority buys.

The machine is shared: "idle" means no load of ours, not an idle machine.
"""

from __future__ import annotations

import json
import multiprocessing as mp
import os
import subprocess
import sys
import textwrap
import threading
import time

import numpy as np

from mavio.protocol import (
    message_id,
)

RATE_HZ = 50.0
MSG_ID = message_id("SET_POSITION_TARGET_LOCAL_NED")

_RECEIVER = textwrap.dedent("""
    import json, os, socket, sys, time
    port_out, duration, rt = int(sys.argv[1]), float(sys.argv[2]), sys.argv[3] == "1"
    if rt:  # the vehicle side: an autopilot's link task runs at priority
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(20))
        except OSError:
            pass
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
    s.bind(("127.0.0.1", 0))
    print(s.getsockname()[1], flush=True)
    s.settimeout(2.0)
    t = []
    end = None
    while True:
        try:
            data = s.recv(65535)
        except socket.timeout:
            if t:
                break
            continue
        now = time.monotonic_ns()
        if len(data) > 9 and data[0] == 0xFD and int.from_bytes(data[7:10], "little") == 84:
            t.append(now)
            if end is None:
                end = now + int(duration * 1e9)
            elif now > end:
                break
    sys.stdout.write(json.dumps(t))
""")


def _burn(stop_at: float) -> None:
    x = 0
    while time.monotonic() < stop_at:
        x += 1


def _link_to(port: int, realtime: bool) -> object:
    from gcs.link import Link, LinkConfig, VehicleAddress

    link = Link(LinkConfig(f"udpout://127.0.0.1:{port}", realtime=realtime))
    link.open()
    link.vehicle = VehicleAddress(1, 1)
    return link


def _raise_priority() -> bool:
    try:
        os.sched_setscheduler(0, os.SCHED_RR, os.sched_param(10))
        return True
    except (AttributeError, OSError):
        return False


def _run_case(sender: str, loaded: bool, duration_s: float, realtime: bool
              ) -> tuple[np.ndarray, int]:
    from gcs.setpoints import hold_at, set_position_target_args
    from gcs.stream import SetpointStreamer

    rx = subprocess.Popen([sys.executable, "-c", _RECEIVER, "0", str(duration_s),
                           "1" if realtime else "0"],
                          stdout=subprocess.PIPE, text=True)
    assert rx.stdout is not None
    port = int(rx.stdout.readline())
    burners = []
    if loaded:
        stop_at = time.monotonic() + duration_s + 5.0
        burners = [mp.Process(target=_burn, args=(stop_at,)) for _ in range(os.cpu_count() or 2)]
        for b in burners:
            b.start()
    link = _link_to(port, realtime)
    sp = hold_at(1.0, 2.0, -5.0, 0.0)
    end = time.monotonic() + duration_s + 1.0
    skipped = 0

    def naive() -> None:
        if realtime:
            _raise_priority()
        dt = 1.0 / RATE_HZ
        while time.monotonic() < end:
            link.send(link.mav.set_position_target_local_ned_encode(  # type: ignore[attr-defined]
                *set_position_target_args(sp, link.time_boot_ms(), 1, 1)))  # type: ignore[attr-defined]
            time.sleep(dt)

    try:
        if sender == "mintraj":
            streamer = SetpointStreamer(link, RATE_HZ,  # type: ignore[arg-type]
                                        realtime=realtime).start(sp)
            while time.monotonic() < end:
                time.sleep(0.1)
            skipped = streamer.stop().skipped
        else:
            thread = threading.Thread(target=naive)
            thread.start()
            thread.join()
    finally:
        link.close()  # type: ignore[attr-defined]
        out, _ = rx.communicate(timeout=30)
        for b in burners:
            b.terminate()
            b.join()
    return np.asarray(json.loads(out), dtype=np.int64) / 1e9, skipped


def _stats(t: np.ndarray, on_grid: bool) -> dict[str, float]:
    dt = 1.0 / RATE_HZ
    gaps = np.diff(t)
    jitter = np.abs(gaps - dt)
    n = len(t)
    span = t[-1] - t[0]
    # Drift: where the arrivals sit against an ideal 50 Hz grid, at the end minus at the
    # start (medians over the first and last 5 %, so one late packet is not a drift).
    # The naive loop sends once per iteration, so its k-th message is its k-th tick; the
    # streamer may skip a tick it missed entirely, so its ticks are the nearest grid points.
    k = np.round((t - t[0]) / dt) if on_grid else np.arange(n)
    phase = t - t[0] - k * dt
    m = max(n // 20, 1)
    drift = float(np.median(phase[-m:]) - np.median(phase[:m]))
    return {
        "n": n, "duration_s": span,
        "rate_hz": (n - 1) / span,
        "p50_ms": float(np.percentile(jitter, 50) * 1e3),
        "p99_ms": float(np.percentile(jitter, 99) * 1e3),
        "max_ms": float(jitter.max() * 1e3),
        "drift_ms": drift * 1e3,
    }


def run() -> str:
    duration_s = float(os.environ.get("MINTRAJ_STREAM_BENCH_S", "60"))
    rows = []
    results = {}
    only = os.environ.get("MINTRAJ_STREAM_BENCH_CASES")  # e.g. "mintraj:1:1" for one case
    cases = [("mintraj", False, True), ("naive", False, True), ("mintraj", True, True),
             ("naive", True, True), ("mintraj", True, False)]
    if only:
        cases = [(c.split(":")[0], c.split(":")[1] == "1", c.split(":")[2] == "1")
                 for c in only.split(",")]
    for sender, loaded, realtime in cases:
        t, skipped = _run_case(sender, loaded, duration_s, realtime)
        s = _stats(t, on_grid=sender == "mintraj")
        results[(sender, loaded, realtime)] = s
        ten_min = s["drift_ms"] * 600.0 / s["duration_s"]
        rows.append(
            f"| {sender} | {'both cores loaded' if loaded else 'idle'} | "
            f"{'SCHED_RR' if realtime else 'normal'} | {s['n']} | {skipped} | "
            f"{s['rate_hz']:.3f} | {s['p50_ms']:.3f} | {s['p99_ms']:.3f} | "
            f"{s['max_ms']:.2f} | {s['drift_ms']:.2f} | {ten_min:.1f} |")
    if only:
        return "\n".join(rows)
    ours_idle, naive_idle = results[("mintraj", False, True)], results[("naive", False, True)]
    ours_load = results[("mintraj", True, True)]
    met = "met" if max(ours_idle["p99_ms"], ours_load["p99_ms"]) <= 2 else "NOT met"
    lines = [
        "## Setpoint stream timing (bench/stream_bench.py)",
        "",
        f"SET_POSITION_TARGET_LOCAL_NED at {RATE_HZ:g} Hz over loopback UDP, timestamped at a "
        "receiver in its own process; jitter = |inter-arrival - 20 ms|; drift = change of the "
        "arrivals' phase against a perfect 50 Hz grid, last 5 % minus first 5 % (medians); "
        f"10-min drift extrapolated linearly from {duration_s:g} s per case. 'naive' is "
        "`send(); sleep(dt)` on the same link in the same run, at the same priority. "
        "SCHED_RR: the stream thread at real-time priority, the link's threads just below "
        "it (gcs' default when permitted) and the receiver (the autopilot's side) at "
        "SCHED_FIFO; 'normal': both ordinary. The machine is shared with other jobs; "
        "'idle' means no load of ours.",
        "",
        "| sender | load | priority | messages | ticks skipped | rate Hz | p50 ms | p99 ms | "
        "max ms | drift ms | drift over 10 min ms |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
        *rows,
        "",
        f"Goal p99 <= 2 ms: idle {ours_idle['p99_ms']:.3f} ms, loaded "
        f"{ours_load['p99_ms']:.3f} ms ({met}). "
        f"Drift: mintraj {ours_idle['drift_ms']:.1f} ms vs naive {naive_idle['drift_ms']:.1f} ms "
        f"over {duration_s:g} s idle.",
    ]
    return "\n".join(lines)


if __name__ == "__main__":
    print(run())
