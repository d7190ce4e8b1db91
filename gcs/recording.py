"""The flight log as the ground station sees it: a typed seam, a null log, one guard.

``FlightLog`` is what the flight procedure and both backends write (logs.recorder's
FlightRecorder is the one real implementation); ``NullLog`` stands in when nothing is
recorded, so no caller tests for None. A flight never stops for its log: ``GuardedLog``
wraps a real recorder, and the first call that fails (a full disk, a closed file) is
reported once on stderr, after which the log is dropped and the flight goes on.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any, Protocol

if TYPE_CHECKING:
    from gcs.flight_types import FlightConfig
    from logs.recorder import MessageSink as MessageSink
    from planner.plan import Plan

Vector3 = Sequence[float]


class FlightLog(Protocol):
    """What a flight writes to its log. Times: vehicle seconds (None: the recorder's own
    estimate), log times in ns (None: now)."""

    def event(self, level: str, text: str, *, log_time_ns: int | None = None) -> None: ...

    def phase(self, name: str, detail: str = "") -> None: ...

    def origin_offset(self, offset_ned_m: Vector3) -> None: ...

    def tracking_error(self, vehicle_time_s: float | None, error_ned_m: Vector3, *,
                       log_time_ns: int | None = None) -> None: ...

    def reference(self, t_plan_s: float, position_ned_m: Vector3, velocity_ned_m_s: Vector3,
                  accel_ned_m_s2: Vector3, yaw_rad: float, vehicle_time_s: float | None, *,
                  log_time_ns: int | None = None, lead_s: float = 0.0) -> None: ...

    def mavlink(self, msg: Any, direction: str, *, log_time_ns: int | None = None) -> None: ...


class NullLog:
    """Records nothing: the log of a flight without ``--log`` or a live view."""

    recording = False

    def event(self, level: str, text: str, *, log_time_ns: int | None = None) -> None:
        pass

    def phase(self, name: str, detail: str = "") -> None:
        pass

    def origin_offset(self, offset_ned_m: Vector3) -> None:
        pass

    def tracking_error(self, vehicle_time_s: float | None, error_ned_m: Vector3, *,
                       log_time_ns: int | None = None) -> None:
        pass

    def reference(self, t_plan_s: float, position_ned_m: Vector3, velocity_ned_m_s: Vector3,
                  accel_ned_m_s2: Vector3, yaw_rad: float, vehicle_time_s: float | None, *,
                  log_time_ns: int | None = None, lead_s: float = 0.0) -> None:
        pass

    def mavlink(self, msg: Any, direction: str, *, log_time_ns: int | None = None) -> None:
        pass


class GuardedLog:
    """A real log that cannot stop the flight: its first failure is said once on stderr
    ("the flight log stopped: ...") and everything after it goes nowhere."""

    recording = True

    def __init__(self, log: FlightLog) -> None:
        self._log: FlightLog = log
        self.failure: str | None = None

    def _call(self, name: str, *args: Any, **kwargs: Any) -> None:
        if self.failure is not None:
            return
        try:
            getattr(self._log, name)(*args, **kwargs)
        except Exception as err:  # any failure of the log; the flight goes on without it
            self.failure = f"{type(err).__name__}: {err}"
            self._log = NullLog()
            print(f"mintraj: the flight log stopped ({name}: {self.failure}); the flight "
                  "goes on unrecorded", file=sys.stderr)

    def event(self, level: str, text: str, *, log_time_ns: int | None = None) -> None:
        self._call("event", level, text, log_time_ns=log_time_ns)

    def phase(self, name: str, detail: str = "") -> None:
        self._call("phase", name, detail)

    def origin_offset(self, offset_ned_m: Vector3) -> None:
        self._call("origin_offset", offset_ned_m)

    def tracking_error(self, vehicle_time_s: float | None, error_ned_m: Vector3, *,
                       log_time_ns: int | None = None) -> None:
        self._call("tracking_error", vehicle_time_s, error_ned_m, log_time_ns=log_time_ns)

    def reference(self, t_plan_s: float, position_ned_m: Vector3, velocity_ned_m_s: Vector3,
                  accel_ned_m_s2: Vector3, yaw_rad: float, vehicle_time_s: float | None, *,
                  log_time_ns: int | None = None, lead_s: float = 0.0) -> None:
        self._call("reference", t_plan_s, position_ned_m, velocity_ned_m_s, accel_ned_m_s2,
                   yaw_rad, vehicle_time_s, log_time_ns=log_time_ns, lead_s=lead_s)

    def mavlink(self, msg: Any, direction: str, *, log_time_ns: int | None = None) -> None:
        self._call("mavlink", msg, direction, log_time_ns=log_time_ns)


class OpenedLog:
    """The flight's log and what to close after it: the recorder this module opened (for
    ``config.log_path`` or ``config.log_sinks``), none for a log the caller owns."""

    def __init__(self, log: FlightLog, owned: Any = None) -> None:
        self.log = log
        self._owned = owned

    def __enter__(self) -> FlightLog:
        return self.log

    def __exit__(self, *exc: object) -> None:
        if self._owned is not None:
            self._owned.close()


def open_log(config: FlightConfig, plan: Plan, given: FlightLog | None) -> OpenedLog:
    """The log a flight writes to: ``given`` (the caller's, guarded), a recorder opened for
    the config's ``log_path`` and ``log_sinks``, or a NullLog."""
    if given is not None:
        return OpenedLog(_guarded(given))
    if not (config.log_path or config.log_sinks):
        return OpenedLog(NullLog())
    from logs.recorder import FlightRecorder  # only a recorded flight loads MCAP and Foxglove

    rec = FlightRecorder(config.log_path or None, metadata={"setup": {
        "tool": "mintraj upload", "backend": config.backend, "connect": config.connect,
        "rate_hz": config.rate_hz, "speed": config.clock_factor,
        "abort_error_m": config.abort_error_m}, **config.log_metadata},
        vehicle_clock_rate=config.clock_factor, sinks=config.log_sinks, realtime=config.realtime)
    rec.attach_plan(plan)
    return OpenedLog(GuardedLog(rec), owned=rec)


def _guarded(log: FlightLog) -> FlightLog:
    return log if isinstance(log, NullLog | GuardedLog) else GuardedLog(log)
