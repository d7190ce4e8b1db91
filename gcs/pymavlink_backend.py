"""The pymavlink backend: the flight procedure's steps on our own MAVLink link (gcs.link).

PX4: pre-stream the start point (>= 1 s), arm if needed, switch to OFFBOARD and confirm it
from the heartbeat; a vehicle on the ground climbs to the start in OFFBOARD, which is
PX4's offboard take-off (PX4 user guide, "Offboard Mode": the vehicle must be receiving
setpoints before the switch, and follows them once armed). ArduPilot: GUIDED confirmed,
arm, MAV_CMD_NAV_TAKEOFF to the start altitude if on the ground (ArduCopter ignores
position targets until it has taken off, ArduPilot docs "Copter Commands in Guided
Mode"), then pre-stream the start point. A mode or arming change counts once a heartbeat
shows it, never on its ACK alone. The link's bytes go to the flight log as they were.
"""

from __future__ import annotations

import contextlib
import math
import sys
from collections.abc import Callable, Iterator
from typing import Any

from gcs.flight_types import INTERRUPTED_STEP_S, FlightConfig, FlightError, FlightResult
from gcs.latency import LatencyProbe
from gcs.link import Link, LinkConfig, LinkError, LinkTimeout
from gcs.procedure import Fix, Steps
from gcs.recording import FlightLog
from gcs.setpoints import PositionNedYaw, Setpoint, SetpointStream, hold_at
from gcs.stream import SetpointStreamer, StreamStats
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
    MavLandedState,
    Px4Mode,
    message_id,
    set_mode_params,
)
from mavio.vehicle_clock import VehicleClock

PROOF_ATTEMPTS = 2  # a command whose heartbeat proof does not come is sent once more
GOOD_POSITIONS = 5  # plausible local positions in a row before the position counts


def fly_on_link(config: FlightConfig, log: FlightLog,
                body: Callable[[PymavlinkBackend], FlightResult]) -> FlightResult:
    """Open the link, record its traffic to ``log``, run ``body`` on a backend over it."""
    with Link(LinkConfig(config.connect, system_id=config.system_id,
                         signing_key=config.signing_key, clock=config.clock(),
                         realtime=config.realtime,
                         autopilot_component=config.autopilot_component)) as link:
        link.add_listener(lambda msg, direction, wall_ns: log.mavlink(
            msg, direction, log_time_ns=wall_ns))
        try:
            return body(PymavlinkBackend(config, link, log))
        finally:
            for seen in link.other_components:
                log.event("info", f"also heard the vehicle's {seen.describe()}")


class _Positions:
    """LOCAL_POSITION_NED as they come, each dated by its own time_boot_ms mapped to the
    flight's clock through the least-delayed arrival: the time it is dequeued is late by
    the link delay, its jitter and any time this thread spent descheduled (under load a
    0.3 s stall at x2 read as a 2.3 m error)."""

    def __init__(self, link: Link, q: Any) -> None:
        self.link, self.q = link, q
        self.stamps = VehicleClock(rate=1.0)  # the link's clock runs at the vehicle's speed

    def next(self, deadline_s: float) -> Fix | None:
        entry = self.link.next_entry(self.q, deadline_s)
        if entry is None:
            return None
        received_s, msg = entry
        stamp_ns = int(msg.time_boot_ms) * 1_000_000
        self.stamps.observe(round(received_s * 1e9), stamp_ns)
        return Fix(self.stamps.host_at(stamp_ns) / 1e9, LocalPosition.from_message(msg),
                   stamp_ns / 1e9)


class PymavlinkBackend:
    """The vehicle behind one ``Link``; see the module docstring for the sequence."""

    name = "pymavlink"

    def __init__(self, config: FlightConfig, link: Link, log: FlightLog) -> None:
        self.config, self.link, self.log = config, link, log
        self.clock = link.clock
        self.autopilot = "?"
        self.streamer: SetpointStreamer | None = None
        self.probe: LatencyProbe | None = None
        self.lead_s = 0.0
        self.armed_by_us = False

    # ---- what the vehicle says ---------------------------------------------------------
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

    def latest_position(self) -> LocalPosition | None:
        pos = self.position()
        return None if pos is None else pos[1]

    def mode(self) -> str:
        try:
            return self.status().mode
        except LinkError:
            return "-"

    def final_mode(self) -> str:
        try:
            return self.status().mode
        except LinkError:
            return "unknown"

    def offboard_mode(self) -> int:
        return Px4Mode.OFFBOARD if self.autopilot == Autopilot.PX4 else CopterMode.GUIDED

    def offboard_mode_name(self) -> str:
        return mode_name(self.autopilot, self.offboard_mode())

    def on_ground(self) -> bool:
        ext = self.link.latest("EXTENDED_SYS_STATE")
        if ext is not None and ext[1].landed_state != MavLandedState.UNDEFINED:
            return bool(ext[1].landed_state == MavLandedState.ON_GROUND)
        return not self.status().armed

    def home_down_m(self) -> float:
        home = self.link.latest("HOME_POSITION")
        return float(home[1].z) if home is not None else 0.0

    @contextlib.contextmanager
    def positions(self) -> Iterator[_Positions]:
        with self.link.subscribe(["LOCAL_POSITION_NED"]) as q:
            yield _Positions(self.link, q)

    def waited(self, timeout_s: float, what: str) -> LinkTimeout:
        return LinkTimeout(f"waited {timeout_s:g} s on {self.link.spec} for {what}")

    # ---- connecting ----------------------------------------------------------------------
    def connect_detail(self) -> str:
        return f"waiting for the vehicle's heartbeat on {self.link.spec}"

    def connect(self, steps: Steps) -> None:
        hb = self.link.wait_vehicle(self.config.connect_timeout_s)
        self.autopilot = self.decode(hb).autopilot
        steps.event("info", f"connected to a {self.autopilot} vehicle on {self.link.spec}")
        with contextlib.suppress(LinkError):  # a vehicle may stream at its own rate
            self.link.command_long(MavCmd.SET_MESSAGE_INTERVAL,
                                   (message_id("LOCAL_POSITION_NED"), 20_000),
                                   "LOCAL_POSITION_NED at 50 Hz", self.config.command_timeout_s,
                                   retries=1)

    def wait_valid_position(self) -> LocalPosition:
        cfg = self.config
        self.log.event("info", "waiting for a valid local position")
        deadline = self.clock.now_s() + cfg.position_timeout_s
        good = 0
        with self.link.subscribe(["LOCAL_POSITION_NED"]) as q:
            while good < GOOD_POSITIONS:
                msg = self.link.next_message(q, deadline)
                if msg is None:
                    raise LinkTimeout(
                        f"no valid local position (LOCAL_POSITION_NED: finite, within "
                        f"{MAX_PLAUSIBLE_POSITION_M:g} m and {MAX_PLAUSIBLE_SPEED_M_S:g} m/s) "
                        f"from the vehicle on {self.link.spec} within "
                        f"{cfg.position_timeout_s:g} s: is its position estimate ready?")
                pos = LocalPosition.from_message(msg)
                good = good + 1 if pos.is_plausible() else 0
        return pos

    def start_latency_probe(self) -> None:
        self.probe = LatencyProbe(self.link).start()

    def link_delay(self) -> tuple[float, str] | None:
        assert self.probe is not None
        self.probe.stop()
        estimate = self.probe.estimate()
        self.probe = None
        return None if estimate is None else (estimate.one_way_s,
                                              "measured: " + estimate.describe())

    # ---- commands with their heartbeat proof ---------------------------------------------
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
        return self._command_with_proof(
            MavCmd.DO_SET_MODE, set_mode_params(ap == Autopilot.ARDUPILOT, custom_mode),
            f"mode change to {name}", f"HEARTBEAT showing mode {name}",
            lambda s: any(same_mode(ap, s.custom_mode, m) for m in accepted),
            timeout_s or self.config.mode_timeout_s, hurry)

    def arm(self, steps: Steps) -> None:
        self._command_with_proof(MavCmd.COMPONENT_ARM_DISARM, (1.0,), "arm",
                                 "HEARTBEAT showing the vehicle armed", lambda s: s.armed,
                                 self.config.mode_timeout_s)
        self.armed_by_us = True
        steps.stamp("armed_s")

    def _command_with_proof(self, command: int, params: tuple[float, ...], label: str,
                            proof: str, ok: Callable[[VehicleStatus], bool],
                            timeout_s: float, hurry: bool = False) -> VehicleStatus:
        """The command (ACKed, with the link's retries), then a heartbeat showing it took.

        A vehicle heartbeats at 1 Hz and once or twice right after a change, so over a link
        losing 20 % each way the 3 s wait sees about four, all lost 0.2 % of the time (it
        happened in the end-to-end tests). If none shows it, the command goes once more (it
        is idempotent; the vehicle answers it with a fresh heartbeat) before the flight
        gives up. ``hurry`` (after Ctrl-C): once, INTERRUPTED_STEP_S each."""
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
                self.log.event("warning", f"no {proof} within {timeout_s:g} s after the ACK; "
                               f"sending the {label} again")
        raise AssertionError("unreachable")

    # ---- into the offboard mode ----------------------------------------------------------
    def _start_streamer(self, first: Setpoint) -> None:
        rec, clock = self.log, self.clock

        def on_sent(sp: Setpoint, now_s: float) -> None:
            # The setpoint itself is recorded from the wire (tx); this is the plan sample
            # behind it. Vehicle time: the recorder's estimate from rx stamps, unless this
            # clock is the vehicle's.
            rec.reference(sp.t_s, sp.position.ned_m, sp.velocity.ned_m_s,
                          sp.acceleration.ned_m_s2, sp.position.yaw_rad,
                          now_s if clock.is_vehicle_clock else None,
                          log_time_ns=clock.log_time_ns(), lead_s=self.lead_s)

        self.streamer = SetpointStreamer(self.link, self.config.rate_hz, on_sent,
                                         realtime=self.config.realtime).start(first)

    def enter_offboard(self, start: Setpoint, grounded: bool, steps: Steps) -> None:
        cfg, target = self.config, self.offboard_mode()
        if self.autopilot == Autopilot.PX4:
            self._start_streamer(start)
            self.clock.sleep(cfg.prestream_s)
            if not self.status().armed:
                self.arm(steps)
            self.set_mode(target)
            return
        if grounded:
            self.set_mode(target)
            if not self.status().armed:
                self.arm(steps)
            self._take_off(start, steps)
        self._start_streamer(start)
        self.clock.sleep(cfg.prestream_s)
        self.set_mode(target)

    def _take_off(self, start: Setpoint, steps: Steps) -> None:
        """ArduCopter's MAV_CMD_NAV_TAKEOFF to the start's altitude, and the climb to it."""
        cfg = self.config
        altitude_m = -(start.position.down_m - self.home_down_m())
        steps.phase("takeoff", f"MAV_CMD_NAV_TAKEOFF to {altitude_m:.1f} m")
        self.link.command_long(MavCmd.NAV_TAKEOFF, (0, 0, 0, math.nan, math.nan, math.nan,
                                                    altitude_m),
                               f"take-off to {altitude_m:.1f} m", cfg.command_timeout_s)
        what = f"the take-off to {altitude_m:.1f} m"
        deadline = self.clock.now_s() + cfg.reach_start_timeout_s
        with self.link.subscribe(["LOCAL_POSITION_NED"]) as q:
            while True:
                msg = self.link.next_message(q, deadline)
                if msg is None:
                    raise self.waited(cfg.reach_start_timeout_s, what)
                if msg.z <= start.position.down_m + cfg.start_tolerance_m:
                    return

    # ---- streaming -----------------------------------------------------------------------
    def play(self, stream: SetpointStream) -> float:
        assert self.streamer is not None
        self.lead_s = stream.lead_s
        return self.streamer.play(stream)

    def check_flight(self, target_mode: int) -> str:
        """A reason to abort, or ''."""
        cfg = self.config
        now = self.clock.now_s()
        pos = self.position()
        if pos is None or self.clock.silent_too_long(now - pos[0], cfg.telemetry_timeout_s):
            return f"telemetry lost: no LOCAL_POSITION_NED for {cfg.telemetry_timeout_s:g} s"
        hb = self.link.latest("HEARTBEAT")
        # Positions at 30-50 Hz already prove the link; the 1 Hz heartbeat only keeps the
        # mode current. Five missed in a row: 20 % loss does that once in ~3000 windows,
        # three in a row (what this was) once in 125, which aborted lossy flights.
        heartbeat_timeout_s = max(5.0, 5 * cfg.telemetry_timeout_s)
        if hb is None or self.clock.silent_too_long(now - hb[0], heartbeat_timeout_s):
            return f"telemetry lost: no HEARTBEAT for {heartbeat_timeout_s:g} s"
        status = self.decode(hb[1])
        if not same_mode(self.autopilot, status.custom_mode, target_mode):
            return f"vehicle left {mode_name(self.autopilot, target_mode)} for {status.mode}"
        if self.streamer is not None and self.streamer.error is not None:
            return f"setpoint stream failed: {self.streamer.error}"
        return ""

    def abort_reason(self) -> str:
        return self.check_flight(self.offboard_mode())

    def stream_stats(self) -> StreamStats:
        return self.streamer.stats() if self.streamer is not None else StreamStats(0, 0, 0.0, 0)

    # ---- holding, landing, leaving -------------------------------------------------------
    def _here_hold(self) -> Setpoint:
        """Hold where the vehicle is; where it was last sent, if what it reports is not a
        possible position (NaN, 1e30 m: nothing to hold at)."""
        pos = self.position()
        att = self.link.latest("ATTITUDE")
        yaw = float(att[1].yaw) if att is not None and math.isfinite(att[1].yaw) else 0.0
        if pos is None or not pos[1].is_plausible():
            last = self.streamer.last_sent if self.streamer is not None else None
            if last is None:
                raise FlightError("no position to hold at: the vehicle reports none that "
                                  "is possible, and no setpoint was sent yet")
            return last
        p = pos[1]
        return hold_at(PositionNedYaw(north_m=p.north_m, east_m=p.east_m, down_m=p.down_m,
                                      yaw_rad=yaw))

    def hold_where_it_is(self) -> None:
        if self.streamer is not None:
            self.streamer.hold(self._here_hold())

    def hold_modes(self) -> tuple[int, ...]:
        # ArduCopter's BRAKE ends in LOITER by itself; either one is holding.
        if self.autopilot == Autopilot.PX4:
            return (Px4Mode.HOLD,)
        return (CopterMode.BRAKE, CopterMode.LOITER)

    def command_hold(self, steps: Steps, hurry: bool = False) -> bool:
        """Command the autopilot's hold mode; True once the heartbeat shows it. ``hurry``
        (after Ctrl-C): the first hold mode only, once, INTERRUPTED_STEP_S each."""
        holds = self.hold_modes()
        for mode in holds[:1] if hurry else holds:
            steps.stamp("hold_commanded_s", first_only=True)
            try:
                self.set_mode(mode, also_accept=holds, hurry=hurry)
                steps.stamp("hold_confirmed_s")
                return True
            except LinkError as err:
                self.log.event("warning",
                               f"hold ({mode_name(self.autopilot, mode)}) failed: {err}")
        return False

    def hold_after_abort(self, steps: Steps) -> tuple[bool, str]:
        status = self.status()
        if pilot_or_safety_mode(self.autopilot, status.custom_mode):
            # a pilot or the autopilot's own failsafe has it: do not fight
            return True, f"; vehicle left in {status.mode}"
        return self.command_hold(steps), ""

    def land(self, steps: Steps) -> None:
        self.set_mode(Px4Mode.LAND if self.autopilot == Autopilot.PX4 else CopterMode.LAND)
        if self.streamer is not None:
            self.streamer.stop()
        self.wait_landed(steps)

    def wait_landed(self, steps: Steps) -> None:
        """Until a heartbeat shows the vehicle disarmed, showing the descent meanwhile."""
        cfg = self.config
        if not self.status().armed:
            return
        deadline = self.clock.now_s() + cfg.land_timeout_s
        home_down = self.home_down_m()
        with self.link.subscribe(["HEARTBEAT", "LOCAL_POSITION_NED"]) as q:
            while True:
                msg = self.link.next_message(q, deadline)
                if msg is None:
                    raise LinkTimeout(f"waited {cfg.land_timeout_s:g} s on {self.link.spec} "
                                      "for HEARTBEAT showing the vehicle landed and disarmed")
                if msg.get_type() == "LOCAL_POSITION_NED":
                    p = LocalPosition.from_message(msg)
                    steps.phase_progress(max(0.0, home_down - p.down_m), p)
                elif not self.decode(msg).armed:
                    return

    def leave_safe(self, steps: Steps, hurry: bool) -> None:
        """After an error: a flying vehicle in our offboard mode is put into hold while the
        stream still runs; a vehicle armed on the ground by us is disarmed. ``hurry``
        (Ctrl-C): bounded by INTERRUPTED_STEP_S per step, one attempt each."""
        if self.streamer is None or not self.streamer.running:
            return
        try:
            status = self.status()
            if same_mode(self.autopilot, status.custom_mode, self.offboard_mode()):
                with contextlib.suppress(LinkError, AssertionError):
                    self.hold_where_it_is()
                self.command_hold(steps, hurry)
            elif status.armed and self.on_ground() and self.armed_by_us:
                with contextlib.suppress(LinkError):
                    self.link.command_long(MavCmd.COMPONENT_ARM_DISARM, (0.0,), "disarm",
                                           self.config.command_timeout_s,
                                           retries=1 if hurry else 3,
                                           deadline_s=INTERRUPTED_STEP_S if hurry else None)
        except LinkError as err:
            print(f"mintraj: could not leave the vehicle holding: {err}", file=sys.stderr)

    def stop(self) -> None:
        if self.probe is not None:
            self.probe.stop()
        if self.streamer is not None:
            self.streamer.stop()
