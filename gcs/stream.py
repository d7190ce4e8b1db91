"""The setpoint stream: SET_POSITION_TARGET_LOCAL_NED at a fixed rate on absolute deadlines.

A ``SetpointStreamer`` runs one thread that sends a setpoint every period. Tick k is due
at ``t0 + k / rate_hz`` (vehicle time, ``gcs.clock``): the time the loop body takes, and
the scheduler's lateness, never accumulate, so over a flight the rate is exact; a
``sleep(dt)`` loop adds both every period and drifts. A tick missed by more than a whole
period (or 4 ms of wall time, if longer) is skipped (counted in ``skipped``), not sent in
a burst.

Priority: with ``realtime=True`` the stream thread asks Linux for SCHED_RR at a low
real-time priority (10 of 1..99), best effort: without the privilege (CAP_SYS_NICE) it
stays an ordinary thread and ``realtime_active`` says so. A 50 Hz thread that works ~0.1
ms per tick costs others nothing, but no longer waits behind CPU-bound processes for its
wake-up (bench/stream_bench.py measures both).

What it sends is switched by the flight procedure while it runs: ``hold(setpoint)``
repeats one point (pre-stream, final hold, abort hold); ``play(stream)`` walks a
``SetpointStream`` sample by sample, one per tick, and then holds its final point.
"""

from __future__ import annotations

import os
import threading
from collections.abc import Callable
from dataclasses import dataclass

from gcs.link import Link, LinkError
from gcs.setpoints import Setpoint, SetpointStream, set_position_target_args

SKIP_AFTER_WALL_S = 0.004


@dataclass(frozen=True)
class StreamStats:
    sent: int
    skipped: int
    max_lateness_s: float
    played_samples: int


class SetpointStreamer:
    """Sends setpoints to the link's vehicle at ``rate_hz`` until ``stop()``."""

    def __init__(self, link: Link, rate_hz: float,
                 on_sent: Callable[[Setpoint, float], None] | None = None,
                 realtime: bool = False) -> None:
        if not rate_hz > 0:
            raise ValueError(f"stream rate must be positive, got {rate_hz} Hz")
        self.link = link
        self.rate_hz = rate_hz
        self.period_s = 1.0 / rate_hz
        self._on_sent = on_sent
        self._lock = threading.Lock()
        self._hold: Setpoint | None = None
        self._stream: SetpointStream | None = None
        self._play_tick = 0
        self._tick = 0
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.sent = 0
        self.skipped = 0
        self.played_samples = 0
        self.max_lateness_s = 0.0
        self.play_started_s: float | None = None
        self.error: Exception | None = None
        self.last_sent: Setpoint | None = None
        self.realtime = realtime
        self.realtime_active = False
        # A tick is skipped once it is a whole period late, or SKIP_AFTER_WALL_S of wall
        # time if that is longer: below a few wall milliseconds the lateness is the OS's
        # wake-up granularity (it matters with a SITL at --speed 10, where one 50 Hz
        # period is 2 ms of wall time), and the tick is sent late instead.
        self._skip_after_s = max(self.period_s, link.clock.factor * SKIP_AFTER_WALL_S)

    # ---- control ------------------------------------------------------------------
    def hold(self, setpoint: Setpoint) -> None:
        with self._lock:
            self._hold = setpoint.holding()
            self._stream = None

    def play(self, stream: SetpointStream) -> float:
        """Start ``stream`` at the next tick; returns the vehicle time that tick is due."""
        if abs(stream.rate_hz - self.rate_hz) > 1e-9:
            raise ValueError(f"stream sampled at {stream.rate_hz} Hz, streamer runs at "
                             f"{self.rate_hz} Hz")
        with self._lock:
            self._stream = stream
            self._play_tick = self._tick + 1
            start = self._t0 + self._play_tick * self.period_s
            self.play_started_s = start
            return start

    @property
    def playing(self) -> bool:
        with self._lock:
            return self._stream is not None

    def stream_time_s(self) -> float | None:
        """Plan time now, or None when not playing."""
        if self.play_started_s is None or not self.playing:
            return None
        return self.link.clock.now_s() - self.play_started_s

    def finished(self) -> bool:
        """True once the played stream's last sample has gone out."""
        with self._lock:
            return self._stream is not None and self.played_samples >= len(self._stream)

    def start(self, first: Setpoint) -> SetpointStreamer:
        self.hold(first)
        self._t0 = self.link.clock.now_s()
        self._thread = threading.Thread(target=self._run, name="setpoint-stream", daemon=True)
        self.link.clock.adopt(self._thread)
        self._thread.start()
        return self

    def stop(self) -> StreamStats:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None
        return self.stats()

    def stats(self) -> StreamStats:
        return StreamStats(self.sent, self.skipped, self.max_lateness_s, self.played_samples)

    @property
    def running(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    # ---- the loop -----------------------------------------------------------------
    def _choose(self, tick: int) -> Setpoint:
        with self._lock:
            self._tick = tick
            stream, hold = self._stream, self._hold
            if stream is None:
                assert hold is not None
                return hold
            k = tick - self._play_tick
            if k < 0:
                assert hold is not None
                return hold
            if k >= len(stream):
                self.played_samples = len(stream)
                return stream.final_hold
            self.played_samples = k + 1
            return stream[k]

    def _raise_priority(self) -> None:
        try:  # pid 0 is the calling thread on Linux
            os.sched_setscheduler(0, os.SCHED_RR, os.sched_param(10))
            self.realtime_active = True
        except (AttributeError, OSError):
            self.realtime_active = False

    def _run(self) -> None:
        if self.realtime:
            self._raise_priority()
        clock, link = self.link.clock, self.link
        vehicle = link.target()
        tick = 0
        while not self._stop.is_set():
            deadline = self._t0 + tick * self.period_s
            lateness = clock.sleep_until(deadline, self._stop)
            if self._stop.is_set():
                break
            if lateness > self._skip_after_s:  # overslept whole periods: skip, not burst
                missed = int(lateness / self.period_s)
                self.skipped += missed
                tick += missed
                lateness -= missed * self.period_s
            self.max_lateness_s = max(self.max_lateness_s, lateness)
            sp = self._choose(tick)
            try:
                link.send(link.mav.set_position_target_local_ned_encode(
                    *set_position_target_args(sp, link.time_boot_ms(), vehicle.system_id,
                                              vehicle.component_id)))
            except LinkError as err:
                self.error = err
                return
            self.sent += 1
            self.last_sent = sp
            if self._on_sent is not None:
                self._on_sent(sp, clock.now_s())
            tick += 1
