"""What a flight takes and gives: its configuration, progress, timings and result.

The value types every part of the ground station shares (the flight procedure, both
backends, the mission flight, the command line); they import nothing of those, so the
backends are peers that both import this module and never each other.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Literal, get_args

from gcs.clock import Clock
from gcs.latency import MAX_LEAD_S
from gcs.link import LinkError
from mavio.protocol import MavComponent

if TYPE_CHECKING:
    from gcs.checks import Fence
    from gcs.recording import MessageSink

# After Ctrl-C the vehicle is left holding in one attempt of at most this (vehicle
# seconds) for the command and as much for its heartbeat proof; a second Ctrl-C ends it.
INTERRUPTED_STEP_S = 2.0


class FlightError(LinkError):
    """The flight could not start (refusal, bad state): exit code 2."""


Phase = Literal["connect", "arm", "takeoff", "climb", "settle", "stream", "mission", "hold",
                "land", "done", "abort"]
PHASES: tuple[Phase, ...] = get_args(Phase)
NO_POSITION = (math.nan, math.nan, math.nan)


@dataclass(frozen=True)
class Progress:
    """Live progress: the procedure's ``phase`` (one of PHASES) and where the vehicle is.

    Streaming (``phase`` "stream" or "mission"): ``t_s`` is plan time (of ``duration_s``;
    0 when a mission has none) and ``error_m`` the tracking error. Other phases: ``t_s``
    is the time spent in the phase, ``error_m`` the distance to where it is going
    (the plan's start while climbing and settling, the ground while landing; NaN when
    there is none), ``detail`` what it waits for. Position NaN until one is known.
    """

    t_s: float
    duration_s: float
    error_m: float
    position_ned_m: tuple[float, float, float]
    mode: str
    phase: str = "stream"
    detail: str = ""

    def line(self) -> str:
        """One terminal line, phase first."""
        n, e, d = self.position_ned_m
        where = "" if math.isnan(n) else f"   NED ({n:7.2f}, {e:7.2f}, {d:7.2f})"
        if self.phase in ("stream", "mission") and not math.isnan(self.error_m):
            of = f" / {self.duration_s:.2f}" if self.duration_s > 0 else ""
            return (f"{self.phase:<8} t {self.t_s:6.2f}{of} s   tracking error "
                    f"{self.error_m:5.2f} m{where}   {self.mode}")
        to_go = "" if math.isnan(self.error_m) else f"   {self.error_m:6.2f} m to go"
        return f"{self.phase:<8} {self.t_s:6.1f} s{to_go}{where}   {self.mode}   {self.detail}"


@dataclass(frozen=True)
class FlightConfig:
    """How to fly. Distances in m, times in vehicle seconds, rates in Hz."""

    connect: str
    backend: str = "pymavlink"
    rate_hz: float = 50.0
    abort_error_m: float = 2.0
    land: bool = False
    clock_factor: float = 1.0  # vehicle seconds per wall second (a SITL at --speed F)
    origin_offset_ned_m: tuple[float, float, float] | None = None
    takeoff_altitude_m: float = 5.0
    prestream_s: float = 1.0
    start_tolerance_m: float = 0.5
    # ... and slower than this: streaming from a vehicle still climbing to the start
    # carried its overshoot into the plan (calm air: 0.18 m down error over 3 s)
    start_settle_m_s: float = 0.1
    # Setpoints leave this much early to arrive current; None: the measured one-way link
    # delay (gcs.latency, TIMESYNC), 0: each at its own time, as MAVSDK's offboard does.
    lead_s: float | None = None
    final_hold_s: float = 1.0
    telemetry_timeout_s: float = 1.0
    connect_timeout_s: float = 15.0
    position_timeout_s: float = 15.0
    command_timeout_s: float = 1.0
    mode_timeout_s: float = 3.0
    reach_start_timeout_s: float = 60.0
    land_timeout_s: float = 60.0
    signing_key: bytes | None = None
    fence: Fence | None = None
    log_path: str | None = None
    progress: Callable[[Progress], None] | None = None  # while streaming (or on a mission)
    phase_progress: Callable[[Progress], None] | None = None  # before and after it
    progress_period_s: float = 0.5
    # further sinks for the flight recorder's messages (logs/live.py: the live view); with
    # these and no log_path, the recorder writes to them alone
    log_sinks: tuple[MessageSink, ...] = ()
    # more metadata records for the flight log, name -> {key: value} (e.g. the flight
    # test's "conditions": wind, gusts, seed, link faults, which a replay reports)
    log_metadata: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    system_id: int = 255
    realtime: bool = True  # stream thread at SCHED_RR when permitted (gcs.stream)
    # the vehicle's component whose heartbeat is the autopilot's (gcs.link.LinkConfig);
    # None: the first that names a real autopilot
    autopilot_component: int | None = MavComponent.AUTOPILOT1
    lockstep: bool = False  # the vehicle's clock, advanced by the flight (gcs.lockstep)

    def __post_init__(self) -> None:
        if self.backend not in ("pymavlink", "mavsdk"):
            raise FlightError(f"backend {self.backend!r}: expected pymavlink or mavsdk")
        for name in ("rate_hz", "abort_error_m", "clock_factor", "prestream_s",
                     "telemetry_timeout_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise FlightError(f"{name} must be a positive number, got {value}")
        if self.lead_s is not None and not (math.isfinite(self.lead_s)
                                            and 0.0 <= self.lead_s <= MAX_LEAD_S):
            raise FlightError(f"lead_s must be in [0, {MAX_LEAD_S:g}] s or None (measure "
                              f"it), got {self.lead_s}")
        if self.lockstep and self.backend != "pymavlink":
            raise FlightError("lockstep needs the pymavlink backend (MAVSDK paces its own "
                              "offboard stream on the wall clock)")
        if self.lockstep and self.lead_s not in (None, 0.0):
            raise FlightError(f"lockstep: the link has no delay in vehicle time, so no "
                              f"setpoint lead; got lead_s {self.lead_s}")
        if self.prestream_s < 1.0:
            raise FlightError(f"prestream_s must be >= 1 s (PX4 needs setpoints before "
                              f"OFFBOARD), got {self.prestream_s}")

    def clock(self) -> Clock:
        if self.lockstep:
            from gcs.lockstep import STEP_S, LockstepClock

            return LockstepClock(step_s=min(STEP_S, 1.0 / self.rate_hz))
        return Clock(self.clock_factor)


@dataclass(frozen=True)
class FlightTimings:
    """Vehicle-time stamps (s, on the flight's clock) of the procedure's steps."""

    connected_s: float | None = None
    position_valid_s: float | None = None
    mission_verified_s: float | None = None
    mode_confirmed_s: float | None = None
    armed_s: float | None = None
    at_start_s: float | None = None
    stream_start_s: float | None = None
    stream_end_s: float | None = None
    abort_detected_s: float | None = None
    hold_commanded_s: float | None = None
    hold_confirmed_s: float | None = None
    landed_s: float | None = None

    def stamped(self, step: Step, now_s: float, first_only: bool = False) -> FlightTimings:
        """These timings with ``step`` at ``now_s`` (kept if ``first_only`` and set)."""
        if first_only and getattr(self, step) is not None:
            return self
        return dataclasses.replace(self, **{step: now_s})


#: The names of FlightTimings' steps (a test holds them equal to its fields).
Step = Literal["connected_s", "position_valid_s", "mission_verified_s", "mode_confirmed_s",
               "armed_s", "at_start_s", "stream_start_s", "stream_end_s", "abort_detected_s",
               "hold_commanded_s", "hold_confirmed_s", "landed_s"]


@dataclass(frozen=True)
class FlightResult:
    """What happened. ``aborted`` with ``reason`` when the procedure had to stop."""

    completed: bool
    aborted: bool
    reason: str
    autopilot: str
    backend: str
    offset_ned_m: tuple[float, float, float]
    setpoints_sent: int
    setpoints_skipped: int
    stream_duration_s: float
    max_error_m: float
    rms_error_m: float
    max_lateness_s: float
    final_position_ned_m: tuple[float, float, float] | None
    final_mode: str
    timings: FlightTimings = field(default_factory=FlightTimings)
    lead_s: float = 0.0  # how early each setpoint left (the link delay it made up for)

    def summary(self) -> str:
        state = "aborted: " + self.reason if self.aborted else (
            "completed" if self.completed else self.reason)
        what = (f"{self.setpoints_sent} setpoints" if self.setpoints_sent else "mission")
        lead = f" (led by {1000 * self.lead_s:.1f} ms)" if self.lead_s > 0 else ""
        return (f"{state}; {what}{lead} over {self.stream_duration_s:.2f} s, "
                f"tracking error RMS {self.rms_error_m:.3f} m max {self.max_error_m:.3f} m; "
                f"vehicle {self.autopilot} in {self.final_mode}")
