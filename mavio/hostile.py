"""A scripted fake vehicle on real UDP that misbehaves on purpose: a ground station's test.

Beside the fault relay (which moves datagrams and knows no MAVLink), this one speaks it:
a minimal PX4 on component 1 (HEARTBEAT with PX4 custom modes, LOCAL_POSITION_NED,
ATTITUDE, EXTENDED_SYS_STATE, SYS_STATUS, HOME_POSITION, AUTOPILOT_VERSION, TIMESYNC,
COMMAND_ACK, the mission protocol) that flies every setpoint at once (its position *is*
the last setpoint's), with a :class:`Script` saying where it lies, stalls or goes quiet::

    with HostileVehicle("udpout://127.0.0.1:14540", Script(commands="in_progress")) as v:
        ...   # point a ground station at udpin://127.0.0.1:14540; v.phase, v.log

Everything it sends is built by pymavlink, its numbers named by mavio.protocol (pymavlink's
own enums; the PX4 mode packing there is checked against pymavlink's decoder), none of it
from mintraj's ground station or SITL, so it is an independent party to whatever it tests.
Vehicle time runs ``clock_factor`` times the wall clock, as a SITL started with ``--speed``. Only
loopback and test addresses should be targets.
"""

from __future__ import annotations

import contextlib
import math
import random
import select
import socket
import threading
import time
from dataclasses import dataclass, field
from typing import Any

from pymavlink.dialects.v20 import common as mavlink  # after mavio/__init__: MAVLINK20

from mavio import hostile_mission
from mavio.connection import ConnectionSpec, parse_connection
from mavio.hostile_script import Phase, Script
from mavio.protocol import (
    IGNORE_POSITION,
    IGNORE_VELOCITY,
    NO_CUSTOM_MODE,
    NO_MODE_FLAGS,
    MavAutopilot,
    MavCmd,
    MavComponent,
    MavLandedState,
    MavMissionType,
    MavModeFlag,
    MavProtocolCapability,
    MavResult,
    MavState,
    MavType,
    MavVtolState,
    Px4Mode,
    message_id,
    px4_custom_mode,
)

__all__ = ["COMPANION_COMPONENT", "HostileVehicle", "Phase", "Script"]

_PX4_LOITER = Px4Mode.HOLD
_PX4_MISSION = Px4Mode.MISSION
_PX4_LAND = Px4Mode.LAND
_PX4_OFFBOARD = Px4Mode.OFFBOARD
_MISSION = MavMissionType.MISSION
COMPANION_COMPONENT = MavComponent.ONBOARD_COMPUTER
OFFBOARD_LOSS_S = 1.0  # PX4's COM_OF_LOSS_T default
_RATES_HZ = {"heartbeat": 1.0, "position": 30.0, "attitude": 10.0, "extended": 2.0,
             "status": 1.0, "home": 0.5}


@dataclass
class _State:
    position_ned_m: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    velocity_ned_m_s: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    yaw_rad: float = 0.0
    armed: bool = False
    custom_mode: int = _PX4_LOITER
    setpoint_s: float = -math.inf
    mission: list[Any] = field(default_factory=list)
    upload_count: int = 0
    uploader: tuple[int, int] = (0, 0)  # (system, component) of the last MISSION_COUNT
    mission_seq: int = 0


class HostileVehicle:
    """The fake vehicle (system 1, component 1). Context manager; a thread of its own."""

    def __init__(self, connect: str | ConnectionSpec, script: Script | None = None,
                 clock_factor: float = 1.0) -> None:
        spec = parse_connection(connect) if isinstance(connect, str) else connect
        if spec.scheme != "udpout":
            raise ValueError(f"the hostile vehicle sends to a ground station: expected "
                             f"udpout://HOST:PORT, got {spec}")
        self.script = script or Script()
        self.clock_factor = clock_factor
        self.destination = (spec.host, spec.port)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.setblocking(False)
        self.mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=MavComponent.AUTOPILOT1)
        self.companion = mavlink.MAVLink(None, srcSystem=1, srcComponent=COMPANION_COMPONENT)
        self.parser = mavlink.MAVLink(None)
        self.parser.robust_parsing = True
        self.state = _State()
        self.phase = Phase.BOOT
        self.log: list[str] = []  # what it did, one line each (for a test's message)
        self.received: dict[str, int] = {}
        self.noise_sent = 0
        self.rng = random.Random(self.script.seed)
        self._pending: dict[int, tuple[int, int]] = {}  # in-progress command -> requester
        self._due: dict[str, float] = dict.fromkeys(_RATES_HZ, 0.0)
        self._due["companion"] = 0.0
        self._due["in_progress"] = 0.0
        self._due["mission"] = 0.0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="hostile-vehicle", daemon=True)
        self._t0 = time.monotonic()

    # ---- life cycle ---------------------------------------------------------------
    @property
    def port(self) -> int:
        return int(self.sock.getsockname()[1])

    def now_s(self) -> float:
        """Vehicle time (s since start, ``clock_factor`` x the wall clock)."""
        return (time.monotonic() - self._t0) * self.clock_factor

    def __enter__(self) -> HostileVehicle:
        self._t0 = time.monotonic()
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join(3.0)
        self.sock.close()

    # ---- output -------------------------------------------------------------------
    def _silent(self) -> bool:
        after = self.script.silent_from
        return after is not None and self.phase >= after

    def send(self, msg: Any, mav: Any = None) -> None:
        if self._silent():
            return
        self._raw(bytes(msg.pack(mav or self.mav)))

    def _raw(self, data: bytes) -> None:
        with contextlib.suppress(OSError):  # nobody listening yet: UDP drops
            self.sock.sendto(data, self.destination)

    def _reach(self, phase: Phase) -> None:
        if phase > self.phase:
            self.phase = phase
            self.log.append(f"t {self.now_s():.2f} s: phase {phase.name}")

    # ---- the loop -----------------------------------------------------------------
    def _run(self) -> None:
        while not self._stop.is_set():
            select.select([self.sock], [], [], 0.002)
            for _ in range(256):
                try:
                    data = self.sock.recv(65535)
                except (BlockingIOError, InterruptedError):
                    break
                except OSError:
                    break
                self._datagram(data)
            now = self.now_s()
            self._periodic(now)
            self._offboard_loss(now)
            if self.script.noise_datagrams and self.phase >= Phase.STREAMING and \
                    self.noise_sent < self.script.noise_datagrams:
                for _ in range(min(50, self.script.noise_datagrams - self.noise_sent)):
                    self._raw(self._noise())
                    self.noise_sent += 1

    def _noise(self) -> bytes:
        rng = self.rng
        data = bytes(rng.getrandbits(8) for _ in range(rng.randrange(0, 280)))
        if data and rng.random() < 0.5:
            data = b"\xfd" + data[1:]  # looks like a MAVLink 2 frame start
        return data

    def _datagram(self, data: bytes) -> None:
        p = self.parser
        p.buf, p.buf_index = bytearray(), 0
        p.expected_length = mavlink.HEADER_LEN_V1 + 2
        try:
            messages = p.parse_buffer(data) or []
        except Exception:
            return
        for msg in messages:
            kind = msg.get_type()
            if kind == "BAD_DATA":
                continue
            self.received[kind] = self.received.get(kind, 0) + 1
            try:
                self._handle(msg, (msg.get_srcSystem(), msg.get_srcComponent()))
            except Exception as err:  # a bug here must not end the vehicle
                self.log.append(f"error handling {kind}: {err}")

    def _periodic(self, now: float) -> None:
        for name, rate in _RATES_HZ.items():
            if now >= self._due[name]:
                self._due[name] = now + 1.0 / rate
                if name == "heartbeat":
                    self.send(self._heartbeat())
                elif name == "position":
                    self.send(self._local_position(now))
                elif name == "attitude":
                    self.send(self.mav.attitude_encode(self._boot_ms(now), 0.0, 0.0,
                                                        self.state.yaw_rad, 0.0, 0.0, 0.0))
                elif name == "extended":
                    self.send(self.mav.extended_sys_state_encode(
                        MavVtolState.UNDEFINED, self._landed_state()))
                elif name == "status":
                    sensors = 0x3FFFFFFF
                    self.send(self.mav.sys_status_encode(sensors, sensors, sensors, 300,
                                                          12000, -1, -1, 0, 0, 0, 0, 0, 0))
                elif name == "home":
                    self.send(self._home())
        if self.script.companion_hz > 0 and now >= self._due["companion"]:
            self._due["companion"] = now + 1.0 / self.script.companion_hz
            self.send(self.companion.heartbeat_encode(
                MavType.ONBOARD_CONTROLLER, MavAutopilot.INVALID, NO_MODE_FLAGS,
                NO_CUSTOM_MODE, MavState.ACTIVE), self.companion)
        if self._pending and now >= self._due["in_progress"]:
            self._due["in_progress"] = now + 0.2
            for command, dst in self._pending.items():
                self.send(self.mav.command_ack_encode(
                    command, MavResult.IN_PROGRESS, 0, 0, dst[0], dst[1]))
        if self.script.mission_requests in ("absurd", "repeat_first") and \
                self.state.upload_count and \
                now >= self._due["mission"]:
            self._due["mission"] = now + 0.05
            hostile_mission.absurd_request(self)
        if self.state.custom_mode == _PX4_MISSION and now >= self._due["mission"]:
            self._due["mission"] = now + 0.2
            hostile_mission.step(self)

    def _offboard_loss(self, now: float) -> None:
        st = self.state
        if st.custom_mode == _PX4_OFFBOARD and now - st.setpoint_s > OFFBOARD_LOSS_S:
            self.log.append(f"t {now:.2f} s: offboard lost, holding")
            self.set_mode(_PX4_LOITER)

    # ---- messages -----------------------------------------------------------------
    def _boot_ms(self, now: float) -> int:
        return int(now * 1000) & 0xFFFFFFFF

    def _heartbeat(self) -> Any:
        st = self.state
        base = MavModeFlag.CUSTOM_MODE_ENABLED | (
            MavModeFlag.SAFETY_ARMED if st.armed else 0)
        return self.mav.heartbeat_encode(
            MavType.QUADROTOR, MavAutopilot.PX4, base, st.custom_mode,
            MavState.ACTIVE if st.armed else MavState.STANDBY)

    def _local_position(self, now: float) -> Any:
        p, v = list(self.state.position_ned_m), list(self.state.velocity_ned_m_s)
        if self.phase >= self.script.telemetry_from:
            if self.script.telemetry == "nan":
                p = v = [math.nan] * 3
            elif self.script.telemetry == "huge":
                p = v = [1e30] * 3
        return self.mav.local_position_ned_encode(self._boot_ms(now), *p, *v)

    def _landed_state(self) -> int:
        if self.state.position_ned_m[2] > -0.05:
            return MavLandedState.ON_GROUND
        return MavLandedState.IN_AIR

    def _home(self) -> Any:
        return self.mav.home_position_encode(473977420, 85455940, 488000, 0.0, 0.0, 0.0,
                                             [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0)

    def set_mode(self, custom_mode: int) -> None:
        st = self.state
        was_offboard = st.custom_mode in (_PX4_OFFBOARD, _PX4_MISSION)
        st.custom_mode = custom_mode
        if custom_mode in (_PX4_OFFBOARD, _PX4_MISSION):
            self._reach(Phase.OFFBOARD)
        elif was_offboard:
            self._reach(Phase.HOLDING)
        if custom_mode == _PX4_LAND:
            st.position_ned_m[2] = 0.0
            st.velocity_ned_m_s = [0.0, 0.0, 0.0]
            st.armed = False
        if custom_mode == _PX4_MISSION:
            st.mission_seq = 0
        if custom_mode != _PX4_OFFBOARD:
            st.velocity_ned_m_s = [0.0, 0.0, 0.0]  # holding where it is
        self.send(self._heartbeat())  # the change shows at once, as PX4 does

    def _handle(self, msg: Any, src: tuple[int, int]) -> None:
        kind = msg.get_type()
        if src[0] != 1:
            self._reach(Phase.CONNECTED)  # a ground station (any other system) spoke
        if kind == "HEARTBEAT":
            return
        if kind == "TIMESYNC":
            if msg.tc1 == 0:
                self.send(self.mav.timesync_encode(max(1, int(self.now_s() * 1e9)), msg.ts1))
            return
        if getattr(msg, "target_system", 1) not in (0, 1):
            return
        if kind == "COMMAND_LONG":
            self._command(msg, src)
        elif kind == "SET_POSITION_TARGET_LOCAL_NED":
            self._setpoint(msg)
        elif kind.startswith("MISSION_"):
            hostile_mission.answer(self, msg, src)

    def _setpoint(self, msg: Any) -> None:
        st, mask = self.state, int(msg.type_mask)
        values = (msg.x, msg.y, msg.z, msg.vx, msg.vy, msg.vz)
        if not all(math.isfinite(v) and abs(v) < 1e5 for v in values):
            return
        st.setpoint_s = self.now_s()
        if st.custom_mode != _PX4_OFFBOARD or not st.armed:
            return  # PX4 flies setpoints in OFFBOARD only (they arrive before, as they must)
        if not mask & IGNORE_POSITION:
            st.position_ned_m = [float(msg.x), float(msg.y), float(msg.z)]
        st.velocity_ned_m_s = [0.0, 0.0, 0.0] if mask & IGNORE_VELOCITY else \
            [float(msg.vx), float(msg.vy), float(msg.vz)]
        if math.isfinite(msg.yaw):
            st.yaw_rad = float(msg.yaw)
        if math.hypot(*st.velocity_ned_m_s) > 1e-3:
            self._reach(Phase.STREAMING)

    def _misbehaves(self, command: int) -> bool:
        if self.phase < self.script.commands_from:
            return False
        if command in (MavCmd.REQUEST_MESSAGE, MavCmd.SET_MESSAGE_INTERVAL):
            return self.script.command_ids is not None and command in self.script.command_ids
        return self.script.command_ids is None or command in self.script.command_ids

    def _command(self, msg: Any, src: tuple[int, int]) -> None:
        command = int(msg.command)
        behaviour = self.script.commands if self._misbehaves(command) else "answer"
        if behaviour == "ignore":
            return
        if behaviour == "in_progress":
            self._pending[command] = src
            self.send(self.mav.command_ack_encode(command, MavResult.IN_PROGRESS,
                                                   0, 0, src[0], src[1]))
            return
        if behaviour == "deny":
            self._ack(command, MavResult.DENIED, src)
            return
        if behaviour == "wrong_command":
            self._ack((command + 1) & 0xFFFF, MavResult.ACCEPTED, src)
            return
        result, after = self._act(command, msg)
        self._ack(command, result, src)
        for reply in after:
            self.send(reply)

    def _ack(self, command: int, result: int, dst: tuple[int, int]) -> None:
        self.send(self.mav.command_ack_encode(command, result, 0, 0, dst[0], dst[1]))

    def _act(self, command: int, msg: Any) -> tuple[int, list[Any]]:
        st = self.state
        if command == MavCmd.COMPONENT_ARM_DISARM:
            st.armed = msg.param1 > 0.5
            if st.armed:
                self._reach(Phase.ARMED)
            return MavResult.ACCEPTED, [self._heartbeat()]
        if command == MavCmd.DO_SET_MODE:
            mode = px4_custom_mode(int(msg.param2), int(msg.param3))
            if mode == _PX4_OFFBOARD and self.now_s() - st.setpoint_s > OFFBOARD_LOSS_S:
                return MavResult.DENIED, []
            if mode == _PX4_MISSION and not st.mission:
                return MavResult.DENIED, []
            self.set_mode(mode)
            return MavResult.ACCEPTED, []
        if command == MavCmd.NAV_LAND:
            self.set_mode(_PX4_LAND)
            return MavResult.ACCEPTED, []
        if command == MavCmd.REQUEST_MESSAGE:
            if int(msg.param1) == message_id("HOME_POSITION"):
                return MavResult.ACCEPTED, [self._home()]
            if int(msg.param1) == message_id("AUTOPILOT_VERSION"):
                return MavResult.ACCEPTED, [self._version()]
            return MavResult.ACCEPTED, []
        if command == MavCmd.REQUEST_AUTOPILOT_CAPABILITIES:
            return MavResult.ACCEPTED, [self._version()]
        if command == MavCmd.SET_MESSAGE_INTERVAL:
            return MavResult.ACCEPTED, []
        return MavResult.UNSUPPORTED, []

    def _version(self) -> Any:
        caps = (MavProtocolCapability.MISSION_INT
                | MavProtocolCapability.MAVLINK2
                | MavProtocolCapability.SET_POSITION_TARGET_LOCAL_NED)
        return self.mav.autopilot_version_encode(caps, 0, 0, 0, 0, [0] * 8, [0] * 8,
                                                 [0] * 8, 0, 0, 1, [0] * 18)

    # ---- missions -------------------------------------------------------------------
