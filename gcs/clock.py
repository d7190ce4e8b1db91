"""The ground station's clock: vehicle time, possibly running faster than wall time.

The SITL's ``--speed F`` runs the vehicle clock F times faster than the wall clock; a
ground station flying it must run its stream and its timeouts on the same time base, or
a 50 Hz stream arrives at 50/F Hz of vehicle time. Every duration in gcs/ (stream
periods, timeouts, pre-stream, abort latencies) is in *vehicle seconds* and goes through
one ``Clock``; ``factor=1`` is a real vehicle.

The link and the stream wait through their clock (``next_entry``, ``wait_until``) and
hand it their threads and their receiver (``adopt``, ``bind``): here these are the plain
waits they always were; gcs/lockstep.py's clock, whose time the flight itself advances,
uses them to run the ground station in step with a SITL in lockstep.
"""

from __future__ import annotations

import queue
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, ClassVar

# A silence shorter than this much *wall* time is not taken as a lost link: faster than
# real time, one vehicle second can be a quarter of a wall second, which a loaded machine
# can spend descheduled (seen at x4 with both cores busy: a false "telemetry lost").
MIN_WALL_SILENCE_S = 0.5


@dataclass(frozen=True)
class Clock:
    """Monotonic vehicle-time clock: ``now_s()`` advances ``factor`` vehicle seconds per
    wall second (the clock factor), from an arbitrary origin (time.monotonic's)."""

    factor: float = 1.0
    _origin_wall_s: float = field(default_factory=time.monotonic, compare=False)
    #: ``now_s()`` is the vehicle's own clock (its time_boot_ms), not a host's
    is_vehicle_clock: ClassVar[bool] = False

    def __post_init__(self) -> None:
        if not (self.factor > 0 and self.factor < 1e6):
            raise ValueError(f"the clock factor must be positive, got {self.factor}")

    def now_s(self) -> float:
        return (time.monotonic() - self._origin_wall_s) * self.factor

    def wall_s(self, vehicle_s: float) -> float:
        """A vehicle-time duration in wall seconds."""
        return vehicle_s / self.factor

    def silent_too_long(self, silence_s: float, timeout_s: float) -> bool:
        """Has a silence of ``silence_s`` vehicle seconds passed ``timeout_s``?

        True only when it also lasted MIN_WALL_SILENCE_S of wall time; at speed 1 with a
        timeout of 1 s that floor never matters.
        """
        return silence_s > timeout_s and silence_s / self.factor > MIN_WALL_SILENCE_S

    def sleep(self, vehicle_s: float) -> None:
        if vehicle_s > 0:
            time.sleep(vehicle_s / self.factor)

    def sleep_until(self, deadline_s: float, stop: threading.Event | None = None) -> float:
        """Sleep until the absolute vehicle time ``deadline_s``; returns the lateness (s).

        An absolute deadline is what keeps a stream drift-free: the time the loop body
        takes is absorbed, not added, as a sleep(dt) loop would add it every period.
        ``stop`` is for clocks that can wait forever (gcs.lockstep); this one cannot.
        """
        remaining = deadline_s - self.now_s()
        if remaining > 0:
            time.sleep(remaining / self.factor)
        return self.now_s() - deadline_s

    def wait_until(self, deadline_s: float, stop: threading.Event) -> bool:
        """Wait until ``deadline_s`` unless ``stop`` is set first; False when stopped."""
        remaining = deadline_s - self.now_s()
        if remaining > 0:
            stop.wait(remaining / self.factor)
        return not stop.is_set()

    def next_entry(self, q: queue.Queue[Any], deadline_s: float) -> Any | None:
        """The next item of ``q`` before the vehicle time ``deadline_s``, or None."""
        remaining = deadline_s - self.now_s()
        if remaining <= 0:
            try:
                return q.get_nowait()
            except queue.Empty:
                return None
        try:
            return q.get(timeout=remaining / self.factor)
        except queue.Empty:
            return None

    def log_time_ns(self) -> int:
        """The time to log a message under (ns): the host's wall clock."""
        return time.time_ns()

    def adopt(self, thread: threading.Thread) -> None:
        """``thread`` (not started yet) will wait on this clock."""

    def bind(self, link: Any, conn: Any) -> Callable[..., Any]:
        """The receive call for ``link``'s rx thread: ``conn.recv_match`` itself."""
        return conn.recv_match

    def unbind(self) -> None:
        """The link is closing."""
