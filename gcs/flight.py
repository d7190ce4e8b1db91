"""The flight procedure: fly a plan on a PX4 or ArduPilot vehicle over MAVLink.

``fly_plan(plan, FlightConfig(...)) -> FlightResult`` is the library call; the
``mintraj upload`` command and the end-to-end flight test wrap it. Steps (pymavlink
backend):

1. check the plan (converged, inside the fence) before anything is sent;
2. open the link (own heartbeat from the start), wait for an autopilot's heartbeat and
   identify PX4 or ArduPilot from it;
3. wait for a valid local position (LOCAL_POSITION_NED, finite, arriving);
4. map the plan's start onto the vehicle (its position, ``takeoff_altitude_m`` above it if
   it is on the ground, or a given offset) and sample the plan (gcs.setpoints);
5. PX4: pre-stream the start point (>= 1 s), arm if needed, switch to OFFBOARD and
   confirm it from the heartbeat; a vehicle on the ground climbs to the start point in
   OFFBOARD, which is PX4's offboard take-off (PX4 user guide, "Offboard Mode": the
   vehicle must be receiving setpoints before the switch, and follows them once armed).
   ArduPilot: GUIDED confirmed, arm, MAV_CMD_NAV_TAKEOFF to the start altitude if on the
   ground (ArduCopter ignores position targets until it has taken off, ArduPilot docs
   "Copter Commands in Guided Mode"), then pre-stream the start point;
6. wait to be at the start, then stream the plan on absolute deadlines (gcs.stream)
   while watching LOCAL_POSITION_NED against the plan: abort to hold on a tracking error
   over ``abort_error_m``, on leaving the mode, or on telemetry silence;
7. hold the final point, then land (``land=True``) or switch to the autopilot's hold
   mode, and only then stop streaming: the vehicle is never left in OFFBOARD/GUIDED
   without a stream.

All durations are vehicle seconds on ``config.clock`` (a SITL at ``--speed F``). With
``lockstep`` the clock is the vehicle's own, advanced by the flight (gcs/lockstep.py, a
SITL at ``--speed 0 --strict-lockstep``): the procedure's decisions then fall at the same
vehicle times however loaded the machine is.
"""

from __future__ import annotations

import contextlib
import math
import sys
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from gcs.checks import Fence, check_plan
from gcs.clock import Clock
from gcs.latency import MAX_LEAD_S, LatencyProbe
from gcs.link import Link, LinkConfig, LinkError, LinkTimeout
from gcs.setpoints import Setpoint, hold_at, origin_offset_ned_m, sample_plan
from gcs.stream import SetpointStreamer
from gcs.telemetry import (
    MAX_PLAUSIBLE_POSITION_M,
    MAX_PLAUSIBLE_SPEED_M_S,
    Autopilot,
    LocalPosition,
    VehicleStatus,
    mode_name,
    pilot_or_safety_mode,
    same_mode,
)
from mavio.protocol import (
    CopterMode,
    MavCmd,
    MavComponent,
    MavLandedState,
    Px4Mode,
    message_id,
    set_mode_params,
)
from mavio.vehicle_clock import VehicleClock
from planner.plan import Plan

PROOF_ATTEMPTS = 2  # a command whose heartbeat proof does not come is sent once more
# After Ctrl-C the vehicle is left holding in one attempt of at most this (vehicle
# seconds) for the command and as much for its heartbeat proof; a second Ctrl-C ends it.
INTERRUPTED_STEP_S = 2.0


class FlightError(LinkError):
    """The flight could not start (refusal, bad state): exit code 2."""


PHASES = ("connect", "arm", "takeoff", "climb", "settle", "stream", "mission", "hold", "land",
          "done", "abort")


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


NO_POSITION = (math.nan, math.nan, math.nan)


@dataclass(frozen=True)
class FlightConfig:
    """How to fly. Distances in m, times in vehicle seconds, rates in Hz."""

    connect: str
    backend: str = "pymavlink"
    rate_hz: float = 50.0
    abort_error_m: float = 2.0
    land: bool = False
    speed: float = 1.0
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
    log_sinks: tuple[Any, ...] = ()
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
        for name in ("rate_hz", "abort_error_m", "speed", "prestream_s", "telemetry_timeout_s"):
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
        return Clock(self.speed)


@dataclass(frozen=True)
class FlightTimings:
    """Vehicle-time stamps (s, on the flight's clock) of the procedure's steps."""

    connected_s: float | None = None
    position_valid_s: float | None = None
    mode_confirmed_s: float | None = None
    armed_s: float | None = None
    at_start_s: float | None = None
    stream_start_s: float | None = None
    stream_end_s: float | None = None
    abort_detected_s: float | None = None
    hold_commanded_s: float | None = None
    hold_confirmed_s: float | None = None
    landed_s: float | None = None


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


def fly_plan(plan: Plan, config: FlightConfig, recorder: Any | None = None) -> FlightResult:
    """Fly ``plan`` with the configured backend. Raises errors with ``exit_code`` 2 for
    bad input and refusals (the vehicle left holding if it was flying)."""
    check_plan(plan, config.fence)
    if config.backend == "mavsdk":
        from gcs.mavsdk_backend import fly_plan_mavsdk
        return fly_plan_mavsdk(plan, config, recorder)
    return run_on_link(plan, config, recorder, lambda link, rec: _Flight(
        plan, config, link, rec).run())


def run_on_link(plan: Plan, config: FlightConfig, recorder: Any | None,
                procedure: Callable[[Link, Any], FlightResult]) -> FlightResult:
    """Open the link (and the recorder, if ``config.log_path`` asks for one we were not
    given), wire them together, run ``procedure(link, recorder)``, close both."""
    owned = None
    if recorder is None and (config.log_path or config.log_sinks):
        owned = recorder = _open_recorder(config, plan)
    try:
        with Link(LinkConfig(config.connect, system_id=config.system_id,
                             signing_key=config.signing_key, clock=config.clock(),
                             realtime=config.realtime,
                             autopilot_component=config.autopilot_component)) as link:
            if recorder is not None:
                _wire_recorder(link, recorder, plan)
            try:
                return procedure(link, recorder)
            finally:
                _note_other_components(link, recorder)
    finally:
        if owned is not None:
            owned.close()


def _open_recorder(config: FlightConfig, plan: Plan) -> Any:
    from logs.recorder import FlightRecorder  # optional: logs/ may be absent

    rec = FlightRecorder(config.log_path or None, metadata={"setup": {
        "tool": "mintraj upload", "backend": config.backend, "connect": config.connect,
        "rate_hz": config.rate_hz, "speed": config.speed,
        "abort_error_m": config.abort_error_m}, **config.log_metadata},
        vehicle_clock_rate=config.speed,
        sinks=config.log_sinks, realtime=config.realtime)
    rec.attach_plan(plan)
    return rec


def _note_other_components(link: Link, recorder: Any) -> None:
    """One log event per other component of the vehicle that the link ignored."""
    if recorder is None:
        return
    for seen in link.other_components:
        with contextlib.suppress(Exception):
            recorder.event("info", f"also heard the vehicle's {seen.describe()}")


def _wire_recorder(link: Link, recorder: Any, plan: Plan) -> None:
    def on_message(msg: Any, direction: str, wall_ns: int) -> None:
        recorder.mavlink(msg, direction, log_time_ns=wall_ns)
    link.add_listener(on_message)


class _Flight:
    def __init__(self, plan: Plan, config: FlightConfig, link: Link, recorder: Any) -> None:
        self.plan, self.config, self.link, self.recorder = plan, config, link, recorder
        self.clock = link.clock
        self.autopilot = "?"
        self.streamer: SetpointStreamer | None = None
        self.t: dict[str, float | None] = {}
        self.errors: list[float] = []
        self.offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
        self.lead_s = 0.0
        self.probe: LatencyProbe | None = None
        self.phase_name = ""
        self.phase_s = 0.0
        self.next_progress_s = -math.inf

    # ---- helpers ------------------------------------------------------------------
    def _event(self, level: str, text: str) -> None:
        if self.recorder is not None:
            with contextlib.suppress(Exception):
                self.recorder.event(level, text, log_time_ns=self.clock.log_time_ns())

    def _phase(self, name: str, detail: str) -> None:
        """Enter a phase: in the log (/flight/phase) and on the terminal (phase_progress)."""
        if name == self.phase_name:
            return
        self.phase_name, self.phase_s = name, self.clock.now_s()
        if self.recorder is not None:
            with contextlib.suppress(Exception):
                self.recorder.phase(name, detail)
        self.next_progress_s = -math.inf
        self._phase_progress(math.nan, None, detail)

    def _phase_progress(self, to_go_m: float, pos: LocalPosition | None, detail: str = "") -> None:
        """Progress outside the stream, at most every ``progress_period_s``."""
        now = self.clock.now_s()
        show = self.config.phase_progress
        if show is None or now < self.next_progress_s:
            return
        self.next_progress_s = now + self.config.progress_period_s
        try:
            mode = self.status().mode
        except LinkError:
            mode = "-"
        show(Progress(now - self.phase_s, 0.0, to_go_m,
                      pos.position_ned_m if pos else NO_POSITION, mode, self.phase_name, detail))

    def _offset_measured(self) -> None:
        if self.recorder is not None:
            with contextlib.suppress(Exception):
                self.recorder.origin_offset(self.offset)

    def status(self) -> VehicleStatus:
        latest = self.link.latest("HEARTBEAT")
        if latest is None:
            raise LinkTimeout(f"no HEARTBEAT from the vehicle on {self.link.spec}")
        return self.decode(latest[1])

    def decode(self, hb: Any) -> VehicleStatus:
        """The autopilot's heartbeat decoded; one that stops naming PX4 or ArduPilot is a
        FlightError (exit 2), never a traceback."""
        try:
            return VehicleStatus.from_heartbeat(hb)
        except ValueError as err:
            raise FlightError(f"vehicle on {self.link.spec}: {err}") from None

    def position(self) -> tuple[float, LocalPosition] | None:
        latest = self.link.latest("LOCAL_POSITION_NED")
        if latest is None:
            return None
        return latest[0], LocalPosition.from_message(latest[1])

    def wait_status(self, what: str, ok: Callable[[VehicleStatus], bool], timeout_s: float
                    ) -> VehicleStatus:
        """Wait for a heartbeat whose decoded status passes ``ok`` (the proof of a mode or
        arming change: an ACK alone is not)."""
        now = self.status()
        if ok(now):
            return now
        msg = self.link.wait_message(["HEARTBEAT"], what, timeout_s,
                                     lambda m: ok(self.decode(m)))
        return self.decode(msg)

    def set_mode(self, custom_mode: int, timeout_s: float | None = None,
                 also_accept: tuple[int, ...] = (), hurry: bool = False) -> VehicleStatus:
        """DO_SET_MODE, then wait for the heartbeat to show ``custom_mode`` (or one of
        ``also_accept``); ``hurry`` (after Ctrl-C): once, INTERRUPTED_STEP_S each."""
        ap = self.autopilot
        name = mode_name(ap, custom_mode)
        accepted = (custom_mode, *also_accept)
        params = set_mode_params(ap == Autopilot.ARDUPILOT, custom_mode)
        return self._command_with_proof(
            MavCmd.DO_SET_MODE, params, f"mode change to {name}",
            f"HEARTBEAT showing mode {name}",
            lambda s: any(same_mode(ap, s.custom_mode, m) for m in accepted),
            timeout_s or self.config.mode_timeout_s, hurry)

    def arm(self) -> None:
        self._command_with_proof(MavCmd.COMPONENT_ARM_DISARM, (1.0,), "arm",
                                 "HEARTBEAT showing the vehicle armed", lambda s: s.armed,
                                 self.config.mode_timeout_s)
        self.t["armed_s"] = self.clock.now_s()

    def _command_with_proof(self, command: int, params: tuple[float, ...], label: str,
                            proof: str, ok: Callable[[VehicleStatus], bool],
                            timeout_s: float, hurry: bool = False) -> VehicleStatus:
        """The command (ACKed, with the link's retries), then a heartbeat showing it took.

        A vehicle heartbeats at 1 Hz and once or twice right after a change, so over a
        link losing 20 % each way the 3 s wait sees about four, all lost 0.2 % of the
        time (it happened: tests/e2e, 2026-12-16). If none shows it, the command goes once
        more (it is idempotent; the vehicle answers it with a fresh heartbeat) before the
        flight gives up. ``hurry`` (after Ctrl-C): once, INTERRUPTED_STEP_S each."""
        attempts = 1 if hurry else PROOF_ATTEMPTS
        if hurry:
            timeout_s = min(timeout_s, INTERRUPTED_STEP_S)
        for attempt in range(attempts):
            if hurry:
                self.link.command_long(command, params, label, self.config.command_timeout_s,
                                       retries=1, deadline_s=INTERRUPTED_STEP_S)
            else:
                self.link.command_long(command, params, label, self.config.command_timeout_s)
            try:
                return self.wait_status(proof, ok, timeout_s)
            except LinkTimeout:
                if attempt + 1 == attempts:
                    raise
                self._event("warning", f"no {proof} within {timeout_s:g} s after the ACK; "
                            f"sending the {label} again")
        raise AssertionError("unreachable")

    def on_ground(self) -> bool:
        ext = self.link.latest("EXTENDED_SYS_STATE")
        if ext is not None and ext[1].landed_state != MavLandedState.UNDEFINED:
            return bool(ext[1].landed_state == MavLandedState.ON_GROUND)
        return not self.status().armed

    def offboard_mode(self) -> int:
        return Px4Mode.OFFBOARD if self.autopilot == Autopilot.PX4 else CopterMode.GUIDED

    # ---- the procedure ------------------------------------------------------------
    def run(self) -> FlightResult:
        cfg, link = self.config, self.link
        self._phase("connect", f"waiting for the vehicle's heartbeat on {link.spec}")
        hb = link.wait_vehicle(cfg.connect_timeout_s)
        self.t["connected_s"] = self.clock.now_s()
        self.autopilot = self.decode(hb).autopilot
        self._event("info", f"connected to a {self.autopilot} vehicle on {link.spec}")
        with contextlib.suppress(LinkError):  # a vehicle may stream at its own rate
            link.command_long(MavCmd.SET_MESSAGE_INTERVAL,
                              (message_id("LOCAL_POSITION_NED"), 20_000), "LOCAL_POSITION_NED "
                              "at 50 Hz", cfg.command_timeout_s, retries=1)
        start_pos = self._wait_local_position()
        self.t["position_valid_s"] = self.clock.now_s()
        grounded = self.on_ground()
        if cfg.origin_offset_ned_m is not None:
            self.offset = tuple(float(v) for v in cfg.origin_offset_ned_m)  # type: ignore[assignment]
        else:
            anchor_down = start_pos.down_m - (cfg.takeoff_altitude_m if grounded else 0.0)
            self.offset = origin_offset_ned_m(self.plan, (start_pos.north_m, start_pos.east_m,
                                                          anchor_down))
        self._offset_measured()
        stream = sample_plan(self.plan, cfg.rate_hz, self.offset)
        if cfg.lead_s is None and not cfg.lockstep:  # round trips timed from here to the
            # stream's start
            self.probe = LatencyProbe(link).start()
        try:
            return self._fly(stream, grounded)
        except BaseException as err:
            self._leave_safe(hurry=isinstance(err, KeyboardInterrupt))
            raise
        finally:
            if self.probe is not None:
                self.probe.stop()
            if self.streamer is not None:
                self.streamer.stop()

    def _wait_local_position(self) -> LocalPosition:
        self._event("info", "waiting for a valid local position")
        deadline = self.clock.now_s() + self.config.position_timeout_s
        good = 0
        with self.link.subscribe(["LOCAL_POSITION_NED"]) as q:
            while good < 5:
                msg = self.link.next_message(q, deadline)
                if msg is None:
                    raise LinkTimeout(
                        f"no valid local position (LOCAL_POSITION_NED: finite, within "
                        f"{MAX_PLAUSIBLE_POSITION_M:g} m and {MAX_PLAUSIBLE_SPEED_M_S:g} m/s) "
                        f"from the vehicle on {self.link.spec} within "
                        f"{self.config.position_timeout_s:g} s: is its position estimate ready?")
                pos = LocalPosition.from_message(msg)
                good = good + 1 if pos.is_plausible() else 0
        return pos

    def _start_streamer(self, first: Setpoint) -> SetpointStreamer:
        on_sent = None
        if self.recorder is not None:
            rec = self.recorder

            clock = self.clock

            def on_sent(sp: Setpoint, now_s: float) -> None:
                # The setpoint itself is recorded from the wire (tx); this is the plan
                # sample behind it. Vehicle time: the recorder's estimate from rx stamps,
                # unless this clock is the vehicle's.
                with contextlib.suppress(Exception):
                    rec.reference(sp.t_s, sp.position_ned_m,
                                  (sp.north_m_s, sp.east_m_s, sp.down_m_s),
                                  (sp.north_m_s2, sp.east_m_s2, sp.down_m_s2), sp.yaw_rad,
                                  now_s if clock.is_vehicle_clock else None,
                                  log_time_ns=clock.log_time_ns(), lead_s=self.lead_s)
        self.streamer = SetpointStreamer(self.link, self.config.rate_hz, on_sent,
                                         realtime=self.config.realtime)
        return self.streamer.start(first)

    def _fly(self, stream: Any, grounded: bool) -> FlightResult:
        cfg = self.config
        start = stream.start_hold
        target_mode = self.offboard_mode()
        offboard = mode_name(self.autopilot, target_mode)
        self._phase("arm", f"arming and switching to {offboard}")
        if self.autopilot == Autopilot.PX4:
            self._start_streamer(start)
            self.clock.sleep(cfg.prestream_s)
            if not self.status().armed:
                self.arm()
            self.set_mode(target_mode)
        else:
            if grounded:
                self.set_mode(target_mode)
                if not self.status().armed:
                    self.arm()
                takeoff_alt = -(start.down_m - self._home_down())
                self._phase("takeoff", f"MAV_CMD_NAV_TAKEOFF to {takeoff_alt:.1f} m")
                self.link.command_long(MavCmd.NAV_TAKEOFF, (0, 0, 0, math.nan, math.nan,
                                                             math.nan, takeoff_alt),
                                       f"take-off to {takeoff_alt:.1f} m",
                                       cfg.command_timeout_s)
                self._wait_until(lambda p: p.down_m <= start.down_m + cfg.start_tolerance_m,
                                 f"the take-off to {takeoff_alt:.1f} m", cfg.reach_start_timeout_s)
            self._start_streamer(start)
            self.clock.sleep(cfg.prestream_s)
            self.set_mode(target_mode)
        self.t["mode_confirmed_s"] = self.clock.now_s()
        self._event("info", f"{mode_name(self.autopilot, target_mode)} confirmed; going to the "
                    "plan's start")
        def at_start(p: LocalPosition) -> bool:
            to_go = _dist(p.position_ned_m, start.position_ned_m)
            # climb until within the tolerance; an overshoot while settling stays "settle"
            if to_go > (3.0 if self.phase_name == "settle" else 1.0) * cfg.start_tolerance_m:
                self._phase("climb", "going to the plan's start")
            else:
                self._phase("settle", f"within {cfg.start_tolerance_m:g} m of the start, "
                            f"waiting for < {cfg.start_settle_m_s:g} m/s")
            self._phase_progress(to_go, p)
            speed = math.hypot(p.north_m_s, p.east_m_s, p.down_m_s)
            return to_go <= cfg.start_tolerance_m and speed <= cfg.start_settle_m_s

        self._wait_until(at_start,
                         f"the vehicle settled at the plan's start (within "
                         f"{cfg.start_tolerance_m:g} m, below {cfg.start_settle_m_s:g} m/s)",
                         cfg.reach_start_timeout_s, watch_mode=target_mode)
        self.t["at_start_s"] = self.clock.now_s()
        stream = self._lead(stream)
        reason = self._stream(stream, target_mode)
        if reason:
            return self._abort(reason)
        self.t["stream_end_s"] = self.clock.now_s()
        self._finish()
        self._phase("done", "the plan was flown")
        return self._result(completed=True, aborted=False, reason="completed")

    def _lead(self, stream: Any) -> Any:
        """The stream resampled to leave early by the link delay (config, or measured)."""
        cfg = self.config
        if cfg.lead_s is not None or cfg.lockstep:
            self.lead_s = cfg.lead_s or 0.0
            how = "as configured"
        else:
            assert self.probe is not None
            self.probe.stop()
            estimate = self.probe.estimate()
            self.probe = None
            if estimate is None:
                self._event("warning", "no TIMESYNC answer from the vehicle: setpoints are "
                            "not led by the link delay")
                return stream
            self.lead_s, how = estimate.one_way_s, "measured: " + estimate.describe()
        if self.lead_s > 0.5 * self.plan.tf_s:  # a plan shorter than its link delay
            self.lead_s, how = 0.5 * self.plan.tf_s, how + "; capped at half the plan"
        if self.lead_s <= 0.0:
            return stream
        self._event("info", f"setpoints lead the plan by {1000 * self.lead_s:.1f} ms ({how})")
        return sample_plan(self.plan, cfg.rate_hz, self.offset, self.lead_s)

    def _home_down(self) -> float:
        home = self.link.latest("HOME_POSITION")
        return float(home[1].z) if home is not None else 0.0

    def _here_hold(self) -> Setpoint:
        """Hold where the vehicle is; where it was last sent, if what it reports is not a
        possible position (NaN, 1e30 m: nothing to hold at)."""
        pos = self.position()
        yaw = 0.0
        att = self.link.latest("ATTITUDE")
        if att is not None and math.isfinite(att[1].yaw):
            yaw = float(att[1].yaw)
        if pos is None or not pos[1].is_plausible():
            last = self.streamer.last_sent if self.streamer is not None else None
            if last is None:
                raise FlightError("no position to hold at: the vehicle reports none that "
                                  "is possible, and no setpoint was sent yet")
            return last
        p = pos[1]
        return hold_at(p.north_m, p.east_m, p.down_m, yaw)

    def _check_flight(self, target_mode: int) -> str:
        """A reason to abort, or ''."""
        now = self.clock.now_s()
        pos = self.position()
        if pos is None or self.clock.silent_too_long(now - pos[0],
                                                     self.config.telemetry_timeout_s):
            return (f"telemetry lost: no LOCAL_POSITION_NED for "
                    f"{self.config.telemetry_timeout_s:g} s")
        hb = self.link.latest("HEARTBEAT")
        # Positions at 30-50 Hz already prove the link; the 1 Hz heartbeat only keeps the
        # mode current. Five missed in a row: 20 % loss does that once in ~3000 windows,
        # three in a row (what this was) once in 125, which aborted lossy flights.
        heartbeat_timeout_s = max(5.0, 5 * self.config.telemetry_timeout_s)
        if hb is None or self.clock.silent_too_long(now - hb[0], heartbeat_timeout_s):
            return f"telemetry lost: no HEARTBEAT for {heartbeat_timeout_s:g} s"
        status = self.decode(hb[1])
        if not same_mode(self.autopilot, status.custom_mode, target_mode):
            return f"vehicle left {mode_name(self.autopilot, target_mode)} for {status.mode}"
        if self.streamer is not None and self.streamer.error is not None:
            return f"setpoint stream failed: {self.streamer.error}"
        return ""

    def _wait_until(self, ok: Callable[[LocalPosition], bool], what: str, timeout_s: float,
                    watch_mode: int | None = None) -> None:
        deadline = self.clock.now_s() + timeout_s
        with self.link.subscribe(["LOCAL_POSITION_NED"]) as q:
            while True:
                msg = self.link.next_message(q, deadline)
                if msg is None:
                    raise LinkTimeout(f"waited {timeout_s:g} s on {self.link.spec} for {what}")
                if watch_mode is not None:
                    reason = self._check_flight(watch_mode)
                    if reason:
                        raise FlightError(f"while waiting for {what}: {reason}")
                if ok(LocalPosition.from_message(msg)):
                    return

    def _stream(self, stream: Any, target_mode: int) -> str:
        """Play the stream and watch it; '' when done, else the abort reason."""
        cfg, plan = self.config, self.plan
        assert self.streamer is not None
        offset = np.asarray(self.offset)
        self._phase("stream", f"{len(stream)} setpoints at {cfg.rate_hz:g} Hz")
        start_s = self.streamer.play(stream)
        self.t["stream_start_s"] = start_s
        self._event("info", f"streaming {len(stream)} setpoints at {cfg.rate_hz:g} Hz")
        end_s = start_s + stream.duration_s + cfg.final_hold_s
        next_progress = start_s
        mode = mode_name(self.autopilot, target_mode)
        # Each position is judged against the plan at the moment it was measured: its
        # time_boot_ms, mapped to this clock through the least-delayed arrival. The time
        # it is dequeued is late by the link delay, its jitter and any time this thread
        # spent descheduled (under load a 0.3 s stall at x2 read as a 2.3 m error).
        stamps = VehicleClock(rate=1.0)  # self.clock already runs at the vehicle's speed
        with self.link.subscribe(["LOCAL_POSITION_NED"]) as q:
            while True:
                now = self.clock.now_s()
                if now >= end_s:
                    return ""
                entry = self.link.next_entry(q, min(end_s, now + 0.05 * cfg.telemetry_timeout_s))
                if entry is not None:
                    received_s, msg = entry
                    stamp_ns = int(msg.time_boot_ms) * 1_000_000
                    stamps.observe(round(received_s * 1e9), stamp_ns)
                    t_plan = stamps.host_at(stamp_ns) / 1e9 - start_s
                    if t_plan >= 0:
                        expected = plan.position_ned_m(t_plan)[0] + offset
                        p = LocalPosition.from_message(msg)
                        if not p.is_plausible():
                            return f"vehicle reported an impossible state: {p.describe()}"
                        err_ned = np.asarray(p.position_ned_m) - expected
                        err = float(np.linalg.norm(err_ned))
                        self.errors.append(err)
                        if self.recorder is not None:
                            with contextlib.suppress(Exception):
                                self.recorder.tracking_error(
                                    stamp_ns / 1e9, err_ned,
                                    log_time_ns=self.clock.log_time_ns())
                        if err > cfg.abort_error_m:
                            return (f"tracking error {err:.2f} m over the {cfg.abort_error_m:g} m "
                                    f"threshold at t = {t_plan:.2f} s")
                        if cfg.progress is not None and now >= next_progress:
                            next_progress = now + cfg.progress_period_s
                            cfg.progress(Progress(min(t_plan, stream.duration_s),
                                                  stream.duration_s, err, p.position_ned_m, mode,
                                                  "stream"))
                reason = self._check_flight(target_mode)
                if reason:
                    return reason

    def _hold_mode(self) -> list[int]:
        if self.autopilot == Autopilot.PX4:
            return [Px4Mode.HOLD]
        return [CopterMode.BRAKE, CopterMode.LOITER]

    def _command_hold(self, hurry: bool = False) -> bool:
        """Command the autopilot's hold mode; True once the heartbeat shows it. ``hurry``
        (after Ctrl-C): the first hold mode only, once, INTERRUPTED_STEP_S each."""
        holds = tuple(self._hold_mode())
        for mode in holds[:1] if hurry else holds:
            if self.t.get("hold_commanded_s") is None:
                self.t["hold_commanded_s"] = self.clock.now_s()
            try:
                # ArduCopter's BRAKE ends in LOITER by itself; either one is holding.
                self.set_mode(mode, also_accept=holds, hurry=hurry)
                self.t["hold_confirmed_s"] = self.clock.now_s()
                return True
            except LinkError as err:
                self._event("warning", f"hold ({mode_name(self.autopilot, mode)}) failed: {err}")
        return False

    def _abort(self, reason: str) -> FlightResult:
        self.t["abort_detected_s"] = self.clock.now_s()
        self._event("error", f"abort: {reason}")
        self._phase("abort", reason)
        if self.streamer is not None:
            with contextlib.suppress(AssertionError, LinkError):
                # keep a stream alive (at where the vehicle is) until the hold is confirmed
                self.streamer.hold(self._here_hold())
        held = False
        try:
            status = self.status()
            if pilot_or_safety_mode(self.autopilot, status.custom_mode):
                held = True  # a pilot or the autopilot's own failsafe has it: do not fight
                reason += f"; vehicle left in {status.mode}"
            else:
                held = self._command_hold()
        except LinkError as err:
            reason += f"; hold not confirmed ({err})"
        if not held and "hold not confirmed" not in reason:
            reason += "; hold not confirmed by the vehicle"
        return self._result(completed=False, aborted=True, reason=reason)

    def _finish(self) -> None:
        cfg = self.config
        if cfg.land:
            self._phase("land", "landing; done when the vehicle disarms")
            self.set_mode(Px4Mode.LAND if self.autopilot == Autopilot.PX4 else CopterMode.LAND)
            assert self.streamer is not None
            self.streamer.stop()
            self._wait_landed()
            self.t["landed_s"] = self.clock.now_s()
            return
        self._phase("hold", "switching to the autopilot's hold mode")
        if not self._command_hold():
            raise FlightError("the vehicle did not confirm its hold mode after the plan; it was "
                              "streamed the final point until now, and its offboard-loss "
                              "failsafe takes over")

    def _wait_landed(self) -> None:
        """Until a heartbeat shows the vehicle disarmed, showing the descent meanwhile."""
        cfg = self.config
        what = "HEARTBEAT showing the vehicle landed and disarmed"
        if not self.status().armed:
            return
        deadline = self.clock.now_s() + cfg.land_timeout_s
        home_down = self._home_down()
        with self.link.subscribe(["HEARTBEAT", "LOCAL_POSITION_NED"]) as q:
            while True:
                msg = self.link.next_message(q, deadline)
                if msg is None:
                    raise LinkTimeout(f"waited {cfg.land_timeout_s:g} s on {self.link.spec} "
                                      f"for {what}")
                if msg.get_type() == "LOCAL_POSITION_NED":
                    p = LocalPosition.from_message(msg)
                    self._phase_progress(max(0.0, home_down - p.down_m), p)
                elif not self.decode(msg).armed:
                    return

    def _leave_safe(self, hurry: bool = False) -> None:
        """After an error: a flying vehicle in our offboard mode is put into hold while the
        stream still runs; a vehicle armed on the ground by us is disarmed. ``hurry``
        (Ctrl-C): bounded by INTERRUPTED_STEP_S per step, one attempt each."""
        if self.streamer is None or not self.streamer.running:
            return
        try:
            status = self.status()
            if same_mode(self.autopilot, status.custom_mode, self.offboard_mode()):
                with contextlib.suppress(Exception):
                    self.streamer.hold(self._here_hold())
                self._command_hold(hurry)
            elif status.armed and self.on_ground() and self.t.get("armed_s") is not None:
                with contextlib.suppress(LinkError):
                    self.link.command_long(MavCmd.COMPONENT_ARM_DISARM, (0.0,), "disarm",
                                           self.config.command_timeout_s,
                                           retries=1 if hurry else 3,
                                           deadline_s=INTERRUPTED_STEP_S if hurry else None)
        except LinkError as err:
            print(f"mintraj: could not leave the vehicle holding: {err}", file=sys.stderr)

    def _result(self, completed: bool, aborted: bool, reason: str) -> FlightResult:
        stats = self.streamer.stats() if self.streamer is not None else None
        pos = self.position()
        try:
            final_mode = self.status().mode
        except LinkError:
            final_mode = "unknown"
        errors = np.asarray(self.errors)
        return FlightResult(
            completed=completed, aborted=aborted, reason=reason, autopilot=self.autopilot,
            backend="pymavlink", offset_ned_m=self.offset,
            setpoints_sent=stats.sent if stats else 0,
            setpoints_skipped=stats.skipped if stats else 0,
            stream_duration_s=_elapsed(self.clock.now_s(), self.t.get("stream_start_s")),
            max_error_m=float(errors.max()) if errors.size else 0.0,
            rms_error_m=float(np.sqrt(np.mean(errors**2))) if errors.size else 0.0,
            max_lateness_s=stats.max_lateness_s if stats else 0.0,
            final_position_ned_m=pos[1].position_ned_m if pos else None,
            final_mode=final_mode, lead_s=self.lead_s,
            timings=FlightTimings(**{k: v for k, v in self.t.items()
                                     if k in FlightTimings.__dataclass_fields__}))


def _dist(a: tuple[float, ...], b: tuple[float, ...]) -> float:
    return math.sqrt(sum((x - y) ** 2 for x, y in zip(a, b, strict=True)))


def _elapsed(now_s: float, since_s: float | None) -> float:
    return 0.0 if since_s is None else now_s - since_s
