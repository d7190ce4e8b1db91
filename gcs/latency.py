"""The link's one-way delay, measured by TIMESYNC round trips, so setpoints can lead it.

A setpoint flown as if current is late by the uplink delay: at 3.8 m/s, 25 ms of delay
is 9.5 cm of along-track lag, the whole difference between a clean link and one with
50 ms of jitter. ``LatencyProbe`` sends TIMESYNC requests (tc1 = 0, ts1 = our clock in
ns; MAVLink common.xml, the protocol PX4's and MAVROS's time synchronisation use) and
times the answers (tc1 != 0, ts1 echoed). Half the round trip is the one-way delay if
the link is symmetric, the same assumption NTP makes; the median over a window keeps a
descheduled receive thread or a reordered answer from moving it.

Times are vehicle seconds on the link's clock (``gcs.clock``), so at ``--speed F`` a
relay's wall-clock delay reads as F times longer, as the vehicle experiences it.
"""

from __future__ import annotations

import contextlib
import statistics
import threading
from collections import deque
from dataclasses import dataclass
from typing import Any

from gcs.link import Link, LinkError

#: Largest lead the ground station will apply: a median round trip beyond a second is a
#: link no trajectory should be streamed over; leading by it would fly a guess.
MAX_LEAD_S = 0.5


@dataclass(frozen=True)
class LatencyEstimate:
    """Median one-way delay (half the round trip) over ``samples`` answers, in vehicle s."""

    one_way_s: float
    round_trip_min_s: float
    round_trip_max_s: float
    samples: int
    requests: int

    def describe(self) -> str:
        return (f"{1000 * self.one_way_s:.1f} ms one way (median TIMESYNC round trip / 2 of "
                f"{self.samples} answers to {self.requests} requests; round trips "
                f"{1000 * self.round_trip_min_s:.1f}..{1000 * self.round_trip_max_s:.1f} ms)")


class LatencyProbe:
    """Times TIMESYNC round trips to the link's vehicle at ``rate_hz`` until ``stop()``."""

    def __init__(self, link: Link, rate_hz: float = 10.0, window: int = 40) -> None:
        if not rate_hz > 0:
            raise ValueError(f"TIMESYNC probe rate must be positive, got {rate_hz} Hz")
        self.link = link
        self.period_s = 1.0 / rate_hz
        self._round_trips_s: deque[float] = deque(maxlen=window)
        self._pending: dict[int, float] = {}
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.requests = 0

    def start(self) -> LatencyProbe:
        self._thread = threading.Thread(target=self._run, name="timesync-probe", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None

    def __enter__(self) -> LatencyProbe:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def estimate(self) -> LatencyEstimate | None:
        """The present estimate, or None before any answer."""
        with self._lock:
            rtts = list(self._round_trips_s)
            requests = self.requests
        if not rtts:
            return None
        return LatencyEstimate(min(statistics.median(rtts) / 2.0, MAX_LEAD_S), min(rtts),
                               max(rtts), len(rtts), requests)

    def _run(self) -> None:
        clock = self.link.clock
        with self.link.subscribe(["TIMESYNC"]) as q:
            next_send = clock.now_s()
            while not self._stop.is_set():
                now = clock.now_s()
                if now >= next_send:
                    self._send(now)
                    next_send += self.period_s
                    if next_send < now:  # descheduled for whole periods: do not burst
                        next_send = now + self.period_s
                entry = self.link.next_entry(q, min(next_send, now + 0.1))
                if entry is not None:
                    self._answer(*entry)

    def _send(self, now_s: float) -> None:
        stamp_ns = max(1, round(now_s * 1e9))
        with self._lock:
            # Answers older than a few seconds will not come: forget them.
            for old in [k for k, t in self._pending.items() if now_s - t > 5.0]:
                del self._pending[old]
            self._pending[stamp_ns] = now_s
            self.requests += 1
        with contextlib.suppress(LinkError):
            self.link.send(self.link.mav.timesync_encode(0, stamp_ns))

    def _answer(self, received_s: float, msg: Any) -> None:
        if int(msg.tc1) == 0:  # a request from the other side, not an answer
            return
        with self._lock:
            sent_s = self._pending.pop(int(msg.ts1), None)
            if sent_s is not None and received_s >= sent_s:
                self._round_trips_s.append(received_s - sent_s)
