"""The MAVSDK backend: the flight procedure's steps through the ``mavsdk`` package (4.x).

``Mavsdk.add_any_connection``, ``first_autopilot``, then MAVSDK's own plugins: telemetry
(position, flight mode from the heartbeat, armed, landed state), action (arm, hold,
land), offboard (setpoints at our 50 Hz on absolute deadlines, start). MAVSDK's asyncio
API runs on a loop of its own thread (gcs/mavsdk_loop.py). PX4 only; MAVSDK's timeouts
are wall time, ours vehicle time. The log holds MAVLink re-encoded from what MAVSDK
reports (docs/ground-station.md, "Flight logs of each backend").
"""

from __future__ import annotations

import asyncio
import concurrent.futures
import contextlib
import math
import struct
import time
from collections.abc import Callable, Coroutine, Iterator
from dataclasses import dataclass
from typing import Any, TypeVar

from gcs.flight_types import INTERRUPTED_STEP_S, FlightConfig, FlightError
from gcs.link import LinkError, LinkTimeout, command_deadline_s
from gcs.mavsdk_loop import AsyncioThread, MavsdkFlightError, answer_of, mavsdk_failure
from gcs.procedure import Fix, Steps
from gcs.recording import FlightLog, NullLog
from gcs.setpoints import (
    PositionNedYaw,
    Setpoint,
    SetpointStream,
    hold_at,
    set_position_target_args,
)
from gcs.stream import StreamStats
from gcs.telemetry import (
    MAX_PLAUSIBLE_POSITION_M,
    MAX_PLAUSIBLE_SPEED_M_S,
    Autopilot,
    LocalPosition,
)
from mavio.connection import parse_connection
from mavio.protocol import MavCmd, MavComponent

AUTOPILOT_TYPE_WAIT_S = 2.5  # > one 1 Hz heartbeat period of the autopilot, wall time
# MAVSDK's own wait for a COMMAND_ACK (3 retries of 0.5 s, its Configuration defaults)
# and then some: a deadline shorter than that would pre-empt MAVSDK's own TIMEOUT result.
MAVSDK_RETRIES_S = 3.0
POLL_S = 0.01  # vehicle seconds between looks at MAVSDK's latest telemetry
T = TypeVar("T")


@dataclass
class _Latest:
    """MAVSDK's telemetry as it last came (written on the loop's thread)."""

    position: Any = None
    position_s: float = -math.inf
    mode: Any = None
    armed: bool | None = None
    landed: Any = None


class _Positions:
    """Each new position MAVSDK reports, dated by its arrival (MAVSDK gives no stamp)."""

    def __init__(self, backend: MavsdkBackend) -> None:
        self.backend = backend
        self.seen_s = -math.inf

    def next(self, deadline_s: float) -> Fix | None:
        b = self.backend
        while b.clock.now_s() < deadline_s:
            if b.latest.position_s != self.seen_s and b.latest.position is not None:
                self.seen_s = b.latest.position_s
                return Fix(self.seen_s, b.local_position())
            b.clock.sleep(POLL_S)
        return None


class MavsdkBackend:
    """The vehicle behind MAVSDK; ``with MavsdkBackend(config, log) as backend``."""

    name = "mavsdk"

    def __init__(self, config: FlightConfig, log: FlightLog) -> None:
        if config.autopilot_component not in (None, MavComponent.AUTOPILOT1):
            raise FlightError(f"the mavsdk backend follows MAVSDK's own autopilot (component "
                              f"{int(MavComponent.AUTOPILOT1)}); for component "
                              f"{config.autopilot_component} use --backend pymavlink")
        self.config, self.log = config, log
        self.spec = parse_connection(config.connect)
        self.clock = config.clock()
        self.autopilot = Autopilot.PX4
        self.latest = _Latest()
        self.sent = self.skipped = self.tick = 0
        self.max_lateness_s = 0.0
        self.last_sent: Setpoint | None = None
        self.hold_sp: Setpoint | None = None  # what the pump sends between streams
        self.stream: SetpointStream | None = None
        self.play_tick: int | None = None
        self.lead_s = 0.0
        self.offboard_confirmed = False
        self.start_yaw_rad = 0.0
        self._loop: AsyncioThread | None = None
        self._sdk: Any = None
        self._plugins: Any = None
        self._tasks: list[asyncio.Task[None]] = []
        self._pump: concurrent.futures.Future[None] | None = None
        self._recording = not isinstance(log, NullLog)
        from pymavlink.dialects.v20 import common  # re-encoding for the flight log only

        self._mav_rx = common.MAVLink(None, srcSystem=1, srcComponent=MavComponent.AUTOPILOT1)
        self._mav_tx = common.MAVLink(None, srcSystem=config.system_id,
                                      srcComponent=MavComponent.MISSIONPLANNER)

    def __enter__(self) -> MavsdkBackend:
        self._loop = AsyncioThread()
        if self._recording:
            self.log.event("warning", "mavsdk backend: MAVLink in this log is re-encoded from "
                           "MAVSDK's telemetry and our setpoints, not captured from the wire")
        return self

    def __exit__(self, *exc: object) -> None:
        assert self._loop is not None
        with contextlib.suppress(TimeoutError):
            self._loop.run(asyncio.wait_for(self._shut_down(), 5.0))
        self._loop.close()

    async def _shut_down(self) -> None:
        for task in self._tasks:
            task.cancel()
        await asyncio.gather(*self._tasks, return_exceptions=True)
        if self._sdk is not None:
            self._sdk.destroy()

    def _run(self, coro: Coroutine[Any, Any, T]) -> T:
        assert self._loop is not None, "use the backend in a with-statement"
        return self._loop.run(coro)

    # ---- what the vehicle says -----------------------------------------------------------
    def _pos(self) -> tuple[float, float, float]:
        p = self.latest.position.position
        return (float(p.north_m), float(p.east_m), float(p.down_m))

    def _vel(self) -> tuple[float, float, float]:
        v = self.latest.position.velocity
        return (float(v.north_m_s), float(v.east_m_s), float(v.down_m_s))

    def local_position(self) -> LocalPosition:
        (n, e, d), (vn, ve, vd) = self._pos(), self._vel()
        return LocalPosition(round(self.latest.position_s * 1000), n, e, d, vn, ve, vd)

    def latest_position(self) -> LocalPosition | None:
        return self.local_position() if self.latest.position is not None else None

    def _plausible(self) -> bool:
        position = self.latest_position()
        return position is not None and position.is_plausible()

    def mode(self) -> str:
        return getattr(self.latest.mode, "name", "-") if self.latest.mode else "-"

    def final_mode(self) -> str:
        return str(getattr(self.latest.mode, "name", "unknown"))

    def offboard_mode_name(self) -> str:
        return "OFFBOARD"

    def _in_mode(self, name: str) -> bool:
        return getattr(self.latest.mode, "name", None) == name

    def on_ground(self) -> bool:
        landed = getattr(self.latest.landed, "name", "UNKNOWN")
        if landed != "UNKNOWN":
            return bool(landed == "ON_GROUND")
        return not self.latest.armed

    @contextlib.contextmanager
    def positions(self) -> Iterator[_Positions]:
        yield _Positions(self)

    def waited(self, timeout_s: float, what: str) -> LinkTimeout:
        return LinkTimeout(f"waited {timeout_s:g} s on {self.config.connect} (MAVSDK) for "
                           f"{what}")

    def _wait(self, what: str, ok: Callable[[], bool], timeout_s: float) -> None:
        deadline = self.clock.now_s() + timeout_s
        while not ok():
            if self.clock.now_s() > deadline:
                raise self.waited(timeout_s, what)
            self.clock.sleep(2 * POLL_S)

    # ---- connecting ----------------------------------------------------------------------
    def connect_detail(self) -> str:
        return f"waiting for an autopilot on {self.spec} (MAVSDK)"

    def connect(self, steps: Steps) -> None:
        self._run(self._connect())

    async def _connect(self) -> None:
        import mavsdk
        from mavsdk.asyncio import Autopilot as MavsdkAutopilot
        from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
        from mavsdk.asyncio.plugins.action import ActionAsync
        from mavsdk.asyncio.plugins.offboard import OffboardAsync
        from mavsdk.asyncio.plugins.telemetry import TelemetryAsync

        # MAVSDK prints its log to stdout unless a subscriber takes it: keep warnings.
        def log(level: Any, message: str, _file: Any, _line: int) -> bool:
            if int(level) >= 2:  # warnings and errors
                self.log.event("warning", f"MAVSDK: {message}")
            return True

        mavsdk.log_subscribe(log)
        cfg = self.config
        conf = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
        self._sdk = sdk = Mavsdk(conf)
        try:
            await sdk.add_any_connection(str(self.spec))
        except Exception as err:  # MAVSDK raises its own kinds for a connection it refuses
            raise LinkError(f"MAVSDK cannot open {self.spec}: {err}") from None
        system = await sdk.first_autopilot(timeout_s=self.clock.wall_s(cfg.connect_timeout_s))
        if system is None:
            raise LinkTimeout(f"no autopilot heartbeat on {self.spec} within "
                              f"{cfg.connect_timeout_s:g} s (MAVSDK)")
        kind = await self._autopilot_type(system)
        if kind != MavsdkAutopilot.PX4:
            raise FlightError(f"the mavsdk backend flies PX4 offboard; this vehicle is "
                              f"{getattr(kind, 'name', kind)}: use --backend pymavlink")
        tel = TelemetryAsync(system)
        self._plugins = (ActionAsync(system), OffboardAsync(system))
        with contextlib.suppress(Exception):  # a vehicle may stream at its own rate
            await asyncio.wait_for(tel.set_rate_position_velocity_ned(50.0), 3.0)
        self._tasks = self._watch(tel)

    async def _autopilot_type(self, system: Any) -> Any:
        """MAVSDK's autopilot type, once the autopilot's own heartbeat has set it.

        A companion computer's heartbeat (MAV_AUTOPILOT_INVALID) heard first makes MAVSDK
        4.1 report GENERIC until the autopilot's next heartbeat (seen here: component 191
        at 5 Hz, GENERIC for the first second): wait up to AUTOPILOT_TYPE_WAIT_S (wall
        time, MAVSDK's clock) for PX4 or ArduPilot before judging."""
        from mavsdk.asyncio import Autopilot as MavsdkAutopilot

        deadline = time.monotonic() + AUTOPILOT_TYPE_WAIT_S
        kind = await system.autopilot_type()
        while kind not in (MavsdkAutopilot.PX4, MavsdkAutopilot.ARDUPILOT) and \
                time.monotonic() < deadline:
            await asyncio.sleep(0.05)
            kind = await system.autopilot_type()
        return kind

    def _watch(self, tel: Any) -> list[asyncio.Task[None]]:
        async def positions() -> None:
            async for pv in tel.subscribe_position_velocity_ned():
                self.latest.position, self.latest.position_s = pv, self.clock.now_s()
                if self._recording:
                    p, v = pv.position, pv.velocity
                    self._record(self._mav_rx.local_position_ned_encode(
                        int(self.clock.now_s() * 1000) & 0xFFFFFFFF, p.north_m, p.east_m,
                        p.down_m, v.north_m_s, v.east_m_s, v.down_m_s), "rx")

        async def modes() -> None:
            async for m in tel.subscribe_flight_mode():
                self.latest.mode = m

        async def armed() -> None:
            async for a in tel.subscribe_armed():
                self.latest.armed = bool(a)

        async def landed() -> None:
            async for s in tel.subscribe_landed_state():
                self.latest.landed = s

        return [asyncio.create_task(f()) for f in (positions, modes, armed, landed)]

    def _record(self, msg: Any, direction: str) -> None:
        with contextlib.suppress(struct.error, OverflowError):  # not encodable: not logged
            msg.pack(self._mav_rx if direction == "rx" else self._mav_tx)
            self.log.mavlink(msg, direction)

    def wait_valid_position(self) -> LocalPosition:
        self._wait(f"a valid local position (position_velocity_ned: finite, within "
                   f"{MAX_PLAUSIBLE_POSITION_M:g} m and {MAX_PLAUSIBLE_SPEED_M_S:g} m/s)",
                   self._plausible, self.config.position_timeout_s)
        self._wait("armed and landed state", lambda: self.latest.armed is not None, 5.0)
        return self.local_position()

    def start_latency_probe(self) -> None:
        pass  # MAVSDK answers the vehicle's TIMESYNC itself and exposes no round trip

    def link_delay(self) -> tuple[float, str]:
        return 0.0, "MAVSDK measures no link delay"

    # ---- MAVSDK actions ------------------------------------------------------------------
    def _call(self, what: str, command: int, hurry: bool = False) -> None:
        """One MAVSDK action (``what``: "action.arm()"...) the vehicle must answer, awaited
        up to the command's deadline (gcs.link.command_deadline_s, vehicle time, and never
        less than MAVSDK's own ~2 s of retries; ``hurry``, after Ctrl-C:
        INTERRUPTED_STEP_S); a failure is one line."""
        deadline_s = INTERRUPTED_STEP_S if hurry else command_deadline_s(command)
        timeout_s = self.clock.wall_s(deadline_s) if hurry else \
            max(self.clock.wall_s(deadline_s), MAVSDK_RETRIES_S)
        result = self._run(self._answer(what, timeout_s, deadline_s))
        if result.name != "SUCCESS":
            raise MavsdkFlightError(mavsdk_failure(what, result))

    async def _answer(self, what: str, timeout_s: float, deadline_s: float) -> Any:
        plugin_name, call = what.removesuffix("()").split(".")
        action, offboard = self._plugins
        plugin = action if plugin_name == "action" else offboard
        try:
            return await answer_of(plugin, call, timeout_s)
        except TimeoutError:
            raise LinkTimeout(f"MAVSDK {what} got no final answer within its {deadline_s:g} s "
                              f"deadline on {self.config.connect} (a vehicle answering "
                              "IN_PROGRESS for ever, or none)") from None

    # ---- into the offboard mode and the stream -------------------------------------------
    def enter_offboard(self, start: Setpoint, grounded: bool, steps: Steps) -> None:
        cfg = self.config
        self.hold_sp, self.start_yaw_rad = start, start.position.yaw_rad
        self._pump = asyncio.run_coroutine_threadsafe(self._pumping(), self._loop_of())
        self.clock.sleep(cfg.prestream_s)
        if not self.latest.armed:
            self._call("action.arm()", MavCmd.COMPONENT_ARM_DISARM)
            self._wait("armed in telemetry", lambda: bool(self.latest.armed), cfg.mode_timeout_s)
            steps.stamp("armed_s")
        self._call("offboard.start()", MavCmd.DO_SET_MODE)
        self._wait("flight mode OFFBOARD in the heartbeat", lambda: self._in_mode("OFFBOARD"),
                   cfg.mode_timeout_s)
        self.offboard_confirmed = True

    def _loop_of(self) -> asyncio.AbstractEventLoop:
        assert self._loop is not None
        return self._loop.loop

    async def _send(self, sp: Setpoint) -> None:
        from mavsdk.asyncio.plugins import offboard as mavsdk_offboard

        p, v, a = sp.position, sp.velocity, sp.acceleration
        yaw_deg = math.degrees(p.yaw_rad)
        await self._plugins[1].set_position_velocity_acceleration_ned(
            mavsdk_offboard.PositionNedYaw(p.north_m, p.east_m, p.down_m, yaw_deg),
            mavsdk_offboard.VelocityNedYaw(v.north_m_s, v.east_m_s, v.down_m_s, yaw_deg),
            mavsdk_offboard.AccelerationNed(a.north_m_s2, a.east_m_s2, a.down_m_s2))
        self.sent += 1
        self.last_sent = sp
        if self._recording:
            self._record(self._mav_tx.set_position_target_local_ned_encode(
                *set_position_target_args(sp, int(self.clock.now_s() * 1000), 1, 1)), "tx")
            self.log.reference(sp.t_s, p.ned_m, v.ned_m_s, a.ned_m_s2, p.yaw_rad, None,
                               lead_s=self.lead_s)

    async def _pumping(self) -> None:
        """One setpoint per tick on absolute deadlines (see gcs.stream)."""
        period = 1.0 / self.config.rate_hz
        t0 = self.clock.now_s()
        tick = 0
        while True:
            deadline = t0 + tick * period
            delay = deadline - self.clock.now_s()
            if delay > 0:
                await asyncio.sleep(self.clock.wall_s(delay))
            late = self.clock.now_s() - deadline
            if late > period:
                missed = int(late / period)
                self.skipped += missed
                tick += missed
                late -= missed * period
            self.max_lateness_s = max(self.max_lateness_s, late)
            self.tick = tick
            stream, play_tick = self.stream, self.play_tick
            if stream is not None and play_tick is not None and tick >= play_tick:
                k = tick - play_tick
                sp = stream[k] if k < len(stream) else stream.final_hold
            else:
                assert self.hold_sp is not None
                sp = self.hold_sp
            await self._send(sp)
            tick += 1

    def play(self, stream: SetpointStream) -> float:
        self.lead_s = stream.lead_s
        self.play_tick = self.tick + 1
        # the pump's t0 is not exposed; the tick due time is now rounded up a period
        start_s = self.clock.now_s() + 1.0 / self.config.rate_hz
        self.stream = stream
        return start_s

    def abort_reason(self) -> str:
        now = self.clock.now_s()
        if self.clock.silent_too_long(now - self.latest.position_s,
                                      self.config.telemetry_timeout_s):
            return f"telemetry lost: no position for {self.config.telemetry_timeout_s:g} s"
        if self.offboard_confirmed and not self._in_mode("OFFBOARD"):
            return f"vehicle left OFFBOARD for {getattr(self.latest.mode, 'name', '?')}"
        return ""

    def stream_stats(self) -> StreamStats:
        return StreamStats(self.sent, self.skipped, self.max_lateness_s, 0)

    # ---- holding, landing, leaving -------------------------------------------------------
    def _hold_here(self, yaw_rad: float) -> None:
        """The pump holds where the vehicle is; where it was last sent, if what it reports
        is not a possible position (NaN, 1e30 m: nothing to hold at)."""
        if self._plausible():
            n, e, d = self._pos()
            self.hold_sp = hold_at(PositionNedYaw(north_m=n, east_m=e, down_m=d, yaw_rad=yaw_rad))
        elif self.last_sent is not None:
            self.hold_sp = self.last_sent.holding()
        self.stream = None

    def hold_where_it_is(self) -> None:
        self._hold_here(0.0)

    def command_hold(self, steps: Steps, hurry: bool = False) -> bool:
        steps.stamp("hold_commanded_s", first_only=True)
        self._call("action.hold()", MavCmd.DO_SET_MODE, hurry)
        self._wait("flight mode HOLD in the heartbeat", lambda: self._in_mode("HOLD"),
                   min(self.config.mode_timeout_s, INTERRUPTED_STEP_S) if hurry
                   else self.config.mode_timeout_s)
        steps.stamp("hold_confirmed_s")
        return True

    def hold_after_abort(self, steps: Steps) -> tuple[bool, str]:
        if not self._in_mode("HOLD"):
            self.command_hold(steps)
        return True, ""

    def land(self, steps: Steps) -> None:
        cfg = self.config
        self._call("action.land()", MavCmd.NAV_LAND)
        self._wait("flight mode LAND", lambda: self._in_mode("LAND"), cfg.mode_timeout_s)
        self.stop()
        self._wait("the vehicle landed and disarmed", lambda: self.latest.armed is False,
                   cfg.land_timeout_s)

    def leave_safe(self, steps: Steps, hurry: bool) -> None:
        """After an error in OFFBOARD: hold where it is (one bounded try after Ctrl-C)."""
        if self._in_mode("OFFBOARD"):
            with contextlib.suppress(LinkError):
                self._hold_here(self.start_yaw_rad)
                self.command_hold(steps, hurry=hurry)

    def stop(self) -> None:
        if self._pump is not None:
            self._pump.cancel()
            # the pump's own end: cancelled, or failed (a MAVSDK error ends the stream)
            with contextlib.suppress(Exception, concurrent.futures.CancelledError):
                self._pump.result(timeout=2.0)
            self._pump = None
