"""The same flight procedure on the ``mavsdk`` package (4.x API, no mavsdk_server).

``fly_plan_mavsdk(plan, config)`` connects with ``Mavsdk.add_any_connection``, finds the
autopilot with ``first_autopilot``, and flies through MAVSDK's own plugins:
``TelemetryAsync`` (position, flight mode, armed, landed state), ``ActionAsync`` (arm,
hold, land) and ``OffboardAsync`` (setpoints, start/stop). Setpoints go out with
``set_position_velocity_acceleration_ned`` on our absolute-deadline clock, one per tick
(MAVSDK also re-sends the latest at 20 Hz on its own; that only adds copies).

MAVSDK's flight-mode telemetry is decoded from the vehicle's HEARTBEAT, so the OFFBOARD
check is the heartbeat's word, as in the pymavlink backend. MAVSDK flies PX4 offboard;
for ArduPilot use the pymavlink backend.

MAVSDK keeps its own timeouts in wall time; ours are vehicle time on ``config.clock()``.

Recording: MAVSDK does not hand out the bytes it sends and receives, so a flight log of
this backend is fed with MAVLink messages *re-encoded* by pymavlink from what MAVSDK
reports (LOCAL_POSITION_NED from position_velocity_ned, HEARTBEAT-free) and from the
setpoints we hand to MAVSDK (SET_POSITION_TARGET_LOCAL_NED, type_mask as we asked, which
need not be MAVSDK's own): enough for replay, but not a wire capture; an event at the
start of the log says so. The pymavlink backend records the real bytes.
"""

from __future__ import annotations

import asyncio
import contextlib
import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from gcs.flight import (
    INTERRUPTED_STEP_S,
    NO_POSITION,
    FlightConfig,
    FlightError,
    FlightResult,
    FlightTimings,
    Progress,
)
from gcs.link import LinkError, LinkTimeout, command_deadline_s
from gcs.setpoints import (
    Setpoint,
    SetpointStream,
    origin_offset_ned_m,
    sample_plan,
    set_position_target_args,
)
from gcs.telemetry import MAX_PLAUSIBLE_POSITION_M, MAX_PLAUSIBLE_SPEED_M_S, plausible_ned
from mavio.connection import parse_connection
from mavio.protocol import MavCmd, MavComponent
from planner.plan import Plan

AUTOPILOT_TYPE_WAIT_S = 2.5  # > one 1 Hz heartbeat period of the autopilot, wall time
# MAVSDK's own wait for a COMMAND_ACK (3 retries of 0.5 s, its Configuration defaults)
# and then some: a deadline shorter than that would pre-empt MAVSDK's own TIMEOUT result.
MAVSDK_RETRIES_S = 3.0


class MavsdkFlightError(LinkError):
    """A MAVSDK call failed; carries MAVSDK's result name and the call (exit code 2)."""


@dataclass
class _Latest:
    position: Any = None
    position_s: float = -math.inf
    mode: Any = None
    mode_s: float = -math.inf
    armed: bool | None = None
    landed: Any = None
    times: dict[str, float] = field(default_factory=dict)


def fly_plan_mavsdk(plan: Plan, config: FlightConfig, recorder: Any | None = None) -> FlightResult:
    if config.autopilot_component not in (None, MavComponent.AUTOPILOT1):
        raise FlightError(f"the mavsdk backend follows MAVSDK's own autopilot (component "
                          f"{int(MavComponent.AUTOPILOT1)}); for component "
                          f"{config.autopilot_component} use --backend pymavlink")
    owned = None
    if recorder is None and (config.log_path or config.log_sinks):
        from gcs.flight import _open_recorder
        owned = recorder = _open_recorder(config, plan)
    try:
        return asyncio.run(_MavsdkFlight(plan, config, recorder).run())
    finally:
        if owned is not None:
            owned.close()


class _MavsdkFlight:
    def __init__(self, plan: Plan, config: FlightConfig, recorder: Any) -> None:
        self.plan, self.config, self.recorder = plan, config, recorder
        self.clock = config.clock()
        self.lead_s = 0.0
        self.latest = _Latest()
        self.errors: list[float] = []
        self.sent = 0
        self.last_sent: Setpoint | None = None
        self.hold_sp: Setpoint  # what the pump sends between streams (set before it runs)
        self.stream_obj: SetpointStream | None = None
        self.skipped = 0
        self.max_lateness_s = 0.0
        self.offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
        self.t: dict[str, float] = {}
        from pymavlink.dialects.v20 import common  # re-encoding for the flight log only
        self._mav_rx = common.MAVLink(None, srcSystem=1, srcComponent=MavComponent.AUTOPILOT1)
        self._mav_tx = common.MAVLink(None, srcSystem=config.system_id,
                                      srcComponent=MavComponent.MISSIONPLANNER)
        if recorder is not None:
            self._event("warning", "mavsdk backend: MAVLink in this log is re-encoded from "
                        "MAVSDK's telemetry and our setpoints, not captured from the wire")

    def _phase(self, name: str, detail: str) -> None:
        """Enter a phase: in the log (/flight/phase) and on the terminal (phase_progress)."""
        if self.recorder is not None:
            with contextlib.suppress(Exception):
                self.recorder.phase(name, detail)
        show = self.config.phase_progress
        if show is not None:
            pos = self._pos() if self.latest.position is not None else NO_POSITION
            mode = getattr(self.latest.mode, "name", "-") if self.latest.mode else "-"
            show(Progress(0.0, 0.0, math.nan, pos, mode, name, detail))

    def _event(self, level: str, text: str) -> None:
        if self.recorder is not None:
            with contextlib.suppress(Exception):
                self.recorder.event(level, text)

    async def _call(self, what: str, plugin: Any, command: int, hurry: bool = False) -> None:
        """One MAVSDK action (``what``: "action.arm()"...) that the vehicle must answer,
        awaited up to the command's deadline (gcs.link.command_deadline_s, vehicle time,
        and never less than MAVSDK's own ~2 s of retries; ``hurry``, after Ctrl-C:
        INTERRUPTED_STEP_S); failures become one line.

        Through the C library's ``*_async`` form (``plugin`` is the asyncio wrapper's
        synchronous plugin): the asyncio wrappers of MAVSDK 4.1 run the blocking call in
        the loop's executor, and a vehicle answering IN_PROGRESS for ever kept that
        thread, and with it the exit of ``asyncio.run``, waiting for ever (measured: no
        exit in 90 s). An abandoned ``*_async`` call holds no thread.
        """
        loop = asyncio.get_running_loop()
        answer: asyncio.Future[Any] = loop.create_future()

        def settle(result: Any) -> None:
            if not answer.done():
                answer.set_result(result)

        def done(result: Any, _user_data: Any) -> None:  # on a MAVSDK thread
            with contextlib.suppress(RuntimeError):  # the loop is gone: nobody waits
                loop.call_soon_threadsafe(settle, result)

        getattr(plugin._plugin, what.split(".")[1].removesuffix("()") + "_async")(done)
        deadline_s = INTERRUPTED_STEP_S if hurry else command_deadline_s(command)
        timeout_s = self.clock.wall_s(deadline_s) if hurry else \
            max(self.clock.wall_s(deadline_s), MAVSDK_RETRIES_S)
        try:
            result = await asyncio.wait_for(answer, timeout_s)
        except TimeoutError:
            raise LinkTimeout(f"MAVSDK {what} got no final answer within its {deadline_s:g} s "
                              f"deadline on {self.config.connect} (a vehicle answering "
                              "IN_PROGRESS for ever, or none)") from None
        if result.name != "SUCCESS":
            raise MavsdkFlightError(mavsdk_failure(what, result))

    def _record(self, msg: Any, direction: str) -> None:
        if self.recorder is None:
            return
        with contextlib.suppress(Exception):
            msg.pack(self._mav_rx if direction == "rx" else self._mav_tx)
            self.recorder.mavlink(msg, direction)

    async def _watch(self, tel: Any) -> list[asyncio.Task[None]]:
        async def positions() -> None:
            async for pv in tel.subscribe_position_velocity_ned():
                self.latest.position, self.latest.position_s = pv, self.clock.now_s()
                if self.recorder is not None:
                    p, v = pv.position, pv.velocity
                    self._record(self._mav_rx.local_position_ned_encode(
                        int(self.clock.now_s() * 1000) & 0xFFFFFFFF, p.north_m, p.east_m,
                        p.down_m, v.north_m_s, v.east_m_s, v.down_m_s), "rx")

        async def modes() -> None:
            async for m in tel.subscribe_flight_mode():
                self.latest.mode, self.latest.mode_s = m, self.clock.now_s()

        async def armed() -> None:
            async for a in tel.subscribe_armed():
                self.latest.armed = bool(a)

        async def landed() -> None:
            async for s in tel.subscribe_landed_state():
                self.latest.landed = s

        return [asyncio.create_task(f()) for f in (positions, modes, armed, landed)]

    async def _wait(self, what: str, ok: Any, timeout_s: float) -> None:
        deadline = self.clock.now_s() + timeout_s
        while not ok():
            if self.clock.now_s() > deadline:
                raise LinkTimeout(f"waited {timeout_s:g} s on {self.config.connect} (MAVSDK) "
                                  f"for {what}")
            await asyncio.sleep(self.clock.wall_s(0.02))

    def _pos(self) -> tuple[float, float, float]:
        p = self.latest.position.position
        return (float(p.north_m), float(p.east_m), float(p.down_m))

    def _vel(self) -> tuple[float, float, float]:
        v = self.latest.position.velocity
        return (float(v.north_m_s), float(v.east_m_s), float(v.down_m_s))

    def _speed_m_s(self) -> float:
        return math.hypot(*self._vel())

    def _hold_here(self, yaw_rad: float) -> None:
        """The pump holds where the vehicle is; where it was last sent, if what it reports
        is not a possible position (NaN, 1e30 m: nothing to hold at)."""
        if self._plausible():
            self.hold_sp = Setpoint(0.0, *self._pos(), 0, 0, 0, 0, 0, 0, yaw_rad, 0.0).holding()
        elif self.last_sent is not None:
            self.hold_sp = self.last_sent.holding()
        self.stream_obj = None

    def _plausible(self) -> bool:
        """The latest position is finite and possible (gcs.telemetry.plausible_ned)."""
        return self.latest.position is not None and plausible_ned(self._pos(), self._vel())

    async def run(self) -> FlightResult:
        import mavsdk
        from mavsdk.asyncio import Autopilot as MavsdkAutopilot
        from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
        from mavsdk.asyncio.plugins.action import ActionAsync
        from mavsdk.asyncio.plugins.offboard import OffboardAsync
        from mavsdk.asyncio.plugins.telemetry import FlightMode, LandedState, TelemetryAsync

        # MAVSDK prints its log to stdout unless a subscriber takes it: keep warnings.
        def log(level: Any, message: str, _file: Any, _line: int) -> bool:
            if int(level) >= 2:  # warnings and errors
                self._event("warning", f"MAVSDK: {message}")
            return True
        mavsdk.log_subscribe(log)
        cfg = self.config
        spec = parse_connection(cfg.connect)
        conf = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
        async with Mavsdk(conf) as sdk:
            try:
                await sdk.add_any_connection(str(spec))
            except Exception as err:
                raise LinkError(f"MAVSDK cannot open {spec}: {err}") from None
            self._phase("connect", f"waiting for an autopilot on {spec} (MAVSDK)")
            system = await sdk.first_autopilot(timeout_s=self.clock.wall_s(cfg.connect_timeout_s))
            if system is None:
                raise LinkTimeout(f"no autopilot heartbeat on {spec} within "
                                  f"{cfg.connect_timeout_s:g} s (MAVSDK)")
            self.t["connected_s"] = self.clock.now_s()
            kind = await self._autopilot_type(system)
            if kind != MavsdkAutopilot.PX4:
                raise FlightError(f"the mavsdk backend flies PX4 offboard; this vehicle is "
                                  f"{getattr(kind, 'name', kind)}: use --backend pymavlink")
            tel, action, off = TelemetryAsync(system), ActionAsync(system), OffboardAsync(system)
            with contextlib.suppress(Exception):
                await asyncio.wait_for(tel.set_rate_position_velocity_ned(50.0), 3.0)
            tasks = await self._watch(tel)
            self.FlightMode, self.LandedState = FlightMode, LandedState
            try:
                return await self._procedure(action, off)
            finally:
                for task in tasks:
                    task.cancel()
                await asyncio.gather(*tasks, return_exceptions=True)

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

    def _on_ground(self) -> bool:
        if self.latest.landed is not None and self.latest.landed != self.LandedState.UNKNOWN:
            return bool(self.latest.landed == self.LandedState.ON_GROUND)
        return not self.latest.armed

    async def _procedure(self, action: Any, off: Any) -> FlightResult:
        from mavsdk.asyncio.plugins.offboard import (
            AccelerationNed,
            PositionNedYaw,
            VelocityNedYaw,
        )
        cfg = self.config
        await self._wait(f"a valid local position (position_velocity_ned: finite, within "
                         f"{MAX_PLAUSIBLE_POSITION_M:g} m and {MAX_PLAUSIBLE_SPEED_M_S:g} m/s)",
                         self._plausible, cfg.position_timeout_s)
        await self._wait("armed and landed state", lambda: self.latest.armed is not None, 5.0)
        self.t["position_valid_s"] = self.clock.now_s()
        grounded = self._on_ground()
        here = self._pos()
        if cfg.origin_offset_ned_m is not None:
            self.offset = cfg.origin_offset_ned_m
        else:
            self.offset = origin_offset_ned_m(self.plan, (
                here[0], here[1], here[2] - (cfg.takeoff_altitude_m if grounded else 0.0)))
        if self.recorder is not None:
            with contextlib.suppress(Exception):
                self.recorder.origin_offset(self.offset)
        stream = sample_plan(self.plan, cfg.rate_hz, self.offset)
        start = stream.start_hold

        async def send(sp: Setpoint) -> None:
            yaw_deg = math.degrees(sp.yaw_rad)
            await off.set_position_velocity_acceleration_ned(
                PositionNedYaw(sp.north_m, sp.east_m, sp.down_m, yaw_deg),
                VelocityNedYaw(sp.north_m_s, sp.east_m_s, sp.down_m_s, yaw_deg),
                AccelerationNed(sp.north_m_s2, sp.east_m_s2, sp.down_m_s2))
            self.sent += 1
            self.last_sent = sp
            if self.recorder is not None:
                self._record(self._mav_tx.set_position_target_local_ned_encode(
                    *set_position_target_args(sp, int(self.clock.now_s() * 1000), 1, 1)), "tx")
                with contextlib.suppress(Exception):
                    self.recorder.reference(sp.t_s, sp.position_ned_m,
                                            (sp.north_m_s, sp.east_m_s, sp.down_m_s),
                                            (sp.north_m_s2, sp.east_m_s2, sp.down_m_s2),
                                            sp.yaw_rad, None, lead_s=self.lead_s)

        self.hold_sp = start
        self.stream_obj = None
        self.play_tick: int | None = None
        self.tick = 0
        self.play_start_s: float | None = None
        pump = asyncio.create_task(self._pump(send))
        try:
            self._phase("arm", "arming and offboard.start()")
            await asyncio.sleep(self.clock.wall_s(cfg.prestream_s))
            if not self.latest.armed:
                await self._call("action.arm()", action, MavCmd.COMPONENT_ARM_DISARM)
                await self._wait("armed in telemetry", lambda: bool(self.latest.armed),
                                 cfg.mode_timeout_s)
                self.t["armed_s"] = self.clock.now_s()
            await self._call("offboard.start()", off, MavCmd.DO_SET_MODE)
            await self._wait("flight mode OFFBOARD in the heartbeat",
                             lambda: self.latest.mode == self.FlightMode.OFFBOARD,
                             cfg.mode_timeout_s)
            self.t["mode_confirmed_s"] = self.clock.now_s()
            self._phase("climb", "going to the plan's start and settling there")
            await self._wait("the vehicle settled at the plan's start",
                             lambda: (_dist(self._pos(), start.position_ned_m)
                                      <= cfg.start_tolerance_m
                                      and self._speed_m_s() <= cfg.start_settle_m_s)
                             or self._abort_reason() != "",
                             cfg.reach_start_timeout_s)
            if self._abort_reason():
                raise FlightError(f"while going to the start: {self._abort_reason()}")
            self.t["at_start_s"] = self.clock.now_s()
            # MAVSDK answers the vehicle's TIMESYNC itself and exposes no round trip, so
            # this backend leads only by a configured lead_s (None: 0), see gcs.latency.
            self.lead_s = min(cfg.lead_s or 0.0, 0.5 * self.plan.tf_s)
            if self.lead_s > 0.0:
                stream = sample_plan(self.plan, cfg.rate_hz, self.offset, self.lead_s)
            self._phase("stream", f"{len(stream)} setpoints at {cfg.rate_hz:g} Hz")
            reason = await self._stream(stream)
            if reason:
                self._phase("abort", reason)
                return await self._abort(action, reason)
            self.t["stream_end_s"] = self.clock.now_s()
            if cfg.land:
                self._phase("land", "landing; done when the vehicle disarms")
                await self._call("action.land()", action, MavCmd.NAV_LAND)
                await self._wait("flight mode LAND", lambda: self.latest.mode
                                 == self.FlightMode.LAND, cfg.mode_timeout_s)
                pump.cancel()
                await self._wait("the vehicle landed and disarmed",
                                 lambda: self.latest.armed is False, cfg.land_timeout_s)
                self.t["landed_s"] = self.clock.now_s()
            else:
                self._phase("hold", "switching to the autopilot's hold mode")
                await self._hold(action)
            self._phase("done", "the plan was flown")
            return self._result(True, False, "completed")
        except BaseException as err:
            if self.latest.mode == self.FlightMode.OFFBOARD:
                with contextlib.suppress(Exception):
                    self._hold_here(start.yaw_rad)
                    # Ctrl-C (asyncio.run cancels us): one bounded try, as gcs.flight does
                    await self._hold(action, hurry=isinstance(err, asyncio.CancelledError))
            raise
        finally:
            pump.cancel()
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await pump

    async def _hold(self, action: Any, hurry: bool = False) -> None:
        self.t.setdefault("hold_commanded_s", self.clock.now_s())
        await self._call("action.hold()", action, MavCmd.DO_SET_MODE, hurry)
        await self._wait("flight mode HOLD in the heartbeat",
                         lambda: self.latest.mode == self.FlightMode.HOLD,
                         min(self.config.mode_timeout_s, INTERRUPTED_STEP_S) if hurry
                         else self.config.mode_timeout_s)
        self.t["hold_confirmed_s"] = self.clock.now_s()

    async def _pump(self, send: Any) -> None:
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
            stream, play_tick = self.stream_obj, self.play_tick
            if stream is not None and play_tick is not None and tick >= play_tick:
                k = tick - play_tick
                sp = stream[k] if k < len(stream) else stream.final_hold
            else:
                sp = self.hold_sp
            await send(sp)
            tick += 1

    def _abort_reason(self) -> str:
        now = self.clock.now_s()
        if self.clock.silent_too_long(now - self.latest.position_s,
                                      self.config.telemetry_timeout_s):
            return f"telemetry lost: no position for {self.config.telemetry_timeout_s:g} s"
        if self.latest.mode != self.FlightMode.OFFBOARD and "mode_confirmed_s" in self.t:
            return f"vehicle left OFFBOARD for {getattr(self.latest.mode, 'name', '?')}"
        return ""

    async def _stream(self, stream: SetpointStream) -> str:
        cfg = self.config
        period = 1.0 / cfg.rate_hz
        self.play_tick = self.tick + 1
        # the pump's t0 is not exposed; the tick due time is now rounded up a period
        self.play_start_s = self.clock.now_s() + period
        self.stream_obj = stream
        self.t["stream_start_s"] = self.play_start_s
        offset = np.asarray(self.offset)
        end_s = self.play_start_s + stream.duration_s + cfg.final_hold_s
        last_seen = -math.inf
        next_progress = self.play_start_s
        while self.clock.now_s() < end_s:
            await asyncio.sleep(self.clock.wall_s(0.01))
            reason = self._abort_reason()
            if reason:
                return reason
            if self.latest.position_s == last_seen:
                continue
            last_seen = self.latest.position_s
            t_plan = last_seen - self.play_start_s
            if t_plan < 0:
                continue
            if not self._plausible():
                p, v = self._pos(), self._vel()
                return (f"vehicle reported an impossible state: NED ({p[0]:.4g}, {p[1]:.4g}, "
                        f"{p[2]:.4g}) m, ({v[0]:.4g}, {v[1]:.4g}, {v[2]:.4g}) m/s")
            err_ned = np.asarray(self._pos()) - (self.plan.position_ned_m(t_plan)[0] + offset)
            err = float(np.linalg.norm(err_ned))
            self.errors.append(err)
            if self.recorder is not None:
                with contextlib.suppress(Exception):
                    self.recorder.tracking_error(None, err_ned)
            if err > cfg.abort_error_m:
                return (f"tracking error {err:.2f} m over the {cfg.abort_error_m:g} m threshold "
                        f"at t = {t_plan:.2f} s")
            if cfg.progress is not None and last_seen >= next_progress:
                next_progress = last_seen + cfg.progress_period_s
                cfg.progress(Progress(min(t_plan, stream.duration_s), stream.duration_s, err,
                                      self._pos(), "OFFBOARD"))
        return ""

    async def _abort(self, action: Any, reason: str) -> FlightResult:
        self.t["abort_detected_s"] = self.clock.now_s()
        self._event("error", f"abort: {reason}")
        self.stream_obj = None
        with contextlib.suppress(Exception):
            self._hold_here(0.0)
        try:
            if self.latest.mode != self.FlightMode.HOLD:
                await self._hold(action)
        except LinkError as err:
            reason += f"; hold not confirmed ({err})"
        return self._result(False, True, reason)

    def _result(self, completed: bool, aborted: bool, reason: str) -> FlightResult:
        errors = np.asarray(self.errors)
        pos = self._pos() if self.latest.position is not None else None
        start = self.t.get("stream_start_s")
        return FlightResult(
            completed=completed, aborted=aborted, reason=reason, autopilot="px4",
            backend="mavsdk", offset_ned_m=self.offset, setpoints_sent=self.sent,
            setpoints_skipped=self.skipped,
            stream_duration_s=0.0 if start is None else self.clock.now_s() - start,
            max_error_m=float(errors.max()) if errors.size else 0.0,
            rms_error_m=float(np.sqrt(np.mean(errors**2))) if errors.size else 0.0,
            max_lateness_s=self.max_lateness_s, final_position_ned_m=pos,
            final_mode=getattr(self.latest.mode, "name", "unknown"), lead_s=self.lead_s,
            timings=FlightTimings(**{k: v for k, v in self.t.items()
                                     if k in FlightTimings.__dataclass_fields__}))


# What each MAVSDK call does, for the one line that says it failed.
_DOING = {"action.arm()": "arming", "action.hold()": "switching to HOLD",
          "action.land()": "landing", "offboard.start()": "switching to OFFBOARD"}


def mavsdk_failure(what: str, result: Any) -> str:
    """One line for a failed MAVSDK call: the call, its result enum's name, and what it
    was doing ("action.arm() failed: COMMAND_DENIED (arming)"). The result is MAVSDK's
    ActionResult/OffboardResult (an IntEnum, which formats as a bare number: hence the
    name), or a MavsdkError carrying one."""
    result = getattr(result, "result", result)
    name = getattr(result, "name", None) or str(result) or type(result).__name__
    doing = _DOING.get(what)
    return f"MAVSDK {what} failed: {name}" + (f" ({doing})" if doing else "")


def _dist(a: tuple[float, ...], b: tuple[float, ...]) -> float:
    return math.sqrt(sum((x - y) ** 2 for x, y in zip(a, b, strict=True)))


