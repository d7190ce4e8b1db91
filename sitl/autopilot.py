"""The MAVLink face: what a PX4 (or ArduCopter) autopilot says and does on the wire.

One ``Autopilot`` owns the vehicle's state above the tracker (mode, armed, setpoint,
mission progress, home) and dispatches what arrives to the part that handles it: commands
(sitl/commands.py), offboard setpoints and their loss failsafe (sitl/offboard.py), flight
modes and their guidance (sitl/flight_modes.py), the mission (sitl/mission.py, the
protocol; sitl/missions.py, flying it), parameters (sitl/params.py) and telemetry
(sitl/telemetry.py, from a snapshot of this state). It is driven by two calls:
``handle_datagram(bytes)`` for every UDP datagram and ``tick()`` every ``TICK_S`` of vehicle
time. Nothing that arrives can raise out of ``handle_datagram``: every frame is parsed on
its own and every handler is guarded (docs/sitl.md).
"""

from __future__ import annotations

import math
import struct
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from mavio.protocol import (
    BROADCAST,
    FTP_DATA_OFFSET,
    FTP_HEADER,
    FTP_PAYLOAD_LEN,
    FtpError,
    FtpOpcode,
    MavComponent,
    MavSeverity,
)
from mavio.signing import enable_signing_mav, holds_a_fresh_signed_frame
from sitl.commands import Commands
from sitl.flight_modes import TICK_S, FlightModes
from sitl.guidance import GotoShaper
from sitl.mission import MissionProtocol
from sitl.missions import MissionRunner
from sitl.modes import Mode, requested_custom_mode
from sitl.offboard import RESTART_MARGIN_MS, Offboard, Setpoint
from sitl.params import ARDUPILOT_PARAMS, PX4_PARAMS, ParamStore
from sitl.telemetry import Telemetry, VehicleSnapshot
from sitl.vehicles import SimVehicle

__all__ = ["RESTART_MARGIN_MS", "TICK_S", "Autopilot", "AutopilotConfig", "Setpoint"]


@dataclass(frozen=True)
class AutopilotConfig:
    ardupilot: bool = False
    system_id: int = 1
    test_hooks: bool = False
    home_lat_deg: float = 47.397742   # PX4 SITL's default home (Zurich)
    home_lon_deg: float = 8.545594
    home_alt_m: float = 488.0
    signing_key: bytes | None = None


class Autopilot:
    def __init__(self, vehicle: SimVehicle, send_bytes: Callable[[bytes], None],
                 config: AutopilotConfig, feed_forward: Any = None) -> None:
        from pymavlink.dialects.v20 import ardupilotmega as mavlink

        self.mavlink = mavlink
        self.vehicle = vehicle
        self.config = config
        self._send_bytes = send_bytes
        self.feed_forward = feed_forward
        self.mav = mavlink.MAVLink(None, srcSystem=config.system_id,
                                   srcComponent=MavComponent.AUTOPILOT1)
        self.mav.robust_parsing = True
        if config.signing_key is not None:
            enable_signing_mav(self.mav, config.signing_key)
        self.params = ParamStore(ARDUPILOT_PARAMS if config.ardupilot else PX4_PARAMS,
                                 bytewise_ints=not config.ardupilot)
        # ---- the vehicle's state above the tracker ----
        self.mode = Mode.HOLD
        self.armed = False
        self.idle_on_ground = True
        self.setpoint: Setpoint | None = None
        self.offboard_started_s = 0.0
        self.shaper: GotoShaper | None = None
        self.after_shaper: Mode | None = None
        self.land_xy = np.zeros(2)
        self.land_z = 0.0
        self.landed_since_s: float | None = None
        self.guided_stopped = False
        self.home_ned = np.zeros(3)
        self.mission_seq = 0
        self.mission_done = False
        self.mission_wait_until: float | None = None
        self.rtl_phase = 0
        self.cruise_m_s: float | None = None
        self.failsafe_at_s = math.nan  # vehicle time of the last offboard-loss failsafe
        # For the runner's lockstep: the newest accepted setpoint's own time_boot_ms, and
        # when (wall clock, monotonic) it came.
        self.newest_setpoint_ms = 0
        self.newest_setpoint_wall_s = -math.inf
        # For the runner's strict lockstep: how far the ground station lets the clock run
        # (SYSTEM_TIME.time_boot_ms it sent), and how many such releases came.
        self.release_ms = 0
        self.releases = 0
        self._last_text: dict[str, float] = {}
        self.counters = {"datagrams": 0, "messages": 0, "bad_data": 0, "rejected_setpoints": 0,
                         "handler_errors": 0, "ignored_target": 0, "stale_setpoints": 0,
                         "setpoint_streams_restarted": 0, "telemetry_errors": 0}
        # ---- the parts that act on it ----
        self.modes = FlightModes(self)
        self.offboard = Offboard(self)
        self.commands = Commands(self)
        self.missions = MissionRunner(self)
        self.mission = MissionProtocol(self.mav, self.send, self.missions.changed)
        self.telemetry = Telemetry(self.mav, self.snapshot, self.send, self.counters)
        self.modes.hold_here()

    # ---- output -----------------------------------------------------------------------
    def send(self, msg: Any) -> None:
        try:
            self._send_bytes(bytes(msg.pack(self.mav)))
        finally:
            self.mav.seq = (self.mav.seq + 1) % 256

    def text(self, severity: int, message: str, key: str | None = None,
             min_interval_s: float = 0.0) -> None:
        """STATUSTEXT (50 characters), at most once per ``min_interval_s`` per ``key``."""
        now = self.vehicle.time_s
        if key is not None:
            last = self._last_text.get(key)
            if last is not None and now - last < min_interval_s:
                return
            self._last_text[key] = now
        self.send(self.mav.statustext_encode(severity, message[:50].encode()))

    def heartbeat_now(self) -> None:
        """A heartbeat now, outside the schedule (a change of mode or arming shows at once)."""
        self.send(self.telemetry.build("HEARTBEAT"))

    def announce(self) -> None:
        """A heartbeat now, outside the telemetry schedule (a paused vehicle's hello)."""
        self.heartbeat_now()

    def snapshot(self) -> VehicleSnapshot:
        """The state telemetry reports, frozen at this instant."""
        v, c = self.vehicle, self.config
        noise = v.noise
        velocity = v.velocity_ned_m_s()
        control = v.control
        return VehicleSnapshot(
            time_s=v.time_s, system_id=c.system_id, ardupilot=c.ardupilot,
            mav_type=v.spec.mav_type, mode=self.mode, armed=self.armed,
            on_ground=not self.armed or self.idle_on_ground,
            descending=self.mode == Mode.LAND or (self.mode in (Mode.RTL, Mode.MISSION)
                                                  and self.shaper is None),
            measured_position_ned_m=v.position_ned_m() + noise[0:3],
            measured_velocity_ned_m_s=velocity + noise[3:6], velocity_ned_m_s=velocity,
            euler_rad=v.euler_rad(), body_rates_rad_s=v.body_rates_rad_s(),
            altitude_m=-float(v.state[2]), throttle=sum(control.tolist()) / len(control),
            home_ned_m=self.home_ned, home_lat_deg=c.home_lat_deg,
            home_lon_deg=c.home_lon_deg, home_alt_m=c.home_alt_m,
            mission_items=len(self.mission.items), mission_seq=self.mission_seq,
            mission_done=self.mission_done)

    # ---- state the parts share --------------------------------------------------------
    def loss_s(self) -> float:
        """How long a setpoint lasts: PX4's COM_OF_LOSS_T, ArduCopter's GUID_TIMEOUT."""
        return float(self.params["GUID_TIMEOUT" if self.config.ardupilot else "COM_OF_LOSS_T"])

    def set_cruise(self, speed_m_s: float) -> None:
        """The auto modes' horizontal speed (DO_CHANGE_SPEED), the present goto's too."""
        self.cruise_m_s = speed_m_s
        if self.shaper is not None:
            self.shaper.speed_h = speed_m_s

    # ---- input ------------------------------------------------------------------------
    def handle_datagram(self, data: bytes) -> None:
        self.counters["datagrams"] += 1
        mav = self.mav
        if self.config.signing_key is not None and not holds_a_fresh_signed_frame(mav, data):
            self.counters["bad_data"] += 1  # unsigned, wrong key or replayed: not parsed
            return
        mav.buf = bytearray()  # one datagram, one parse: no leftovers between datagrams
        mav.buf_index = 0
        mav.expected_length = self.mavlink.HEADER_LEN_V1 + 2
        mav.have_prefix_error = False
        try:
            messages = mav.parse_buffer(data) or []
        except Exception:  # whatever pymavlink makes of garbage: counted, not raised
            self.counters["bad_data"] += 1
            return
        for msg in messages:
            if msg.get_type() == "BAD_DATA":
                self.counters["bad_data"] += 1
                continue
            self.counters["messages"] += 1
            try:
                self._dispatch(msg)
            except Exception as err:  # a handler bug must not stop the vehicle
                self.counters["handler_errors"] += 1
                self.text(MavSeverity.WARNING, f"error handling {msg.get_type()}: {err}"[:50],
                          key="handler", min_interval_s=1.0)

    def _for_us(self, msg: Any) -> bool:
        ts = getattr(msg, "target_system", BROADCAST)
        tc = getattr(msg, "target_component", BROADCAST)
        ok = ts in (BROADCAST, self.config.system_id) and tc in (BROADCAST,
                                                                MavComponent.AUTOPILOT1)
        if not ok:
            self.counters["ignored_target"] += 1
        return bool(ok)

    def _dispatch(self, msg: Any) -> None:
        kind = msg.get_type()
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        if kind == "SYSTEM_TIME":
            self.release_ms = int(msg.time_boot_ms)
            self.releases += 1
            return
        if kind in ("HEARTBEAT", "PING", "RADIO_STATUS"):
            return
        if kind == "TIMESYNC":
            if msg.tc1 == 0:
                # tc1 = 0 would read as a request: at boot (t = 0) answer 1 ns instead.
                now_ns = max(1, int(self.vehicle.time_s * 1e9))
                self.send(self.mav.timesync_encode(now_ns, msg.ts1))
            return
        if hasattr(msg, "target_system") and not self._for_us(msg):
            return
        if kind in ("COMMAND_LONG", "COMMAND_INT"):
            self.commands.handle(msg, src)
        elif kind == "SET_POSITION_TARGET_LOCAL_NED":
            if not self.offboard.stale(msg, src):
                self.offboard.accept(msg)
        elif kind.startswith("PARAM_"):
            self._param(msg)
        elif kind == "MISSION_SET_CURRENT":
            self.missions.set_current(int(msg.seq))
        elif kind.startswith("MISSION_"):
            self.mission.handle(msg, src)
        elif kind == "FILE_TRANSFER_PROTOCOL":
            self._ftp_nak(msg, src)
        elif kind == "SET_MODE":
            mode = requested_custom_mode(int(msg.custom_mode), self.config.ardupilot)
            if mode is not None:
                self.modes.set_mode(mode)

    # ---- the periodic part ------------------------------------------------------------
    def tick(self) -> None:
        """Guidance, failsafes and telemetry; call every TICK_S of vehicle time.

        A fault in guidance must not silence the telemetry (the heartbeat above all), and
        one message that cannot be encoded must not hold back the others: both guarded.
        """
        now = self.vehicle.time_s
        try:
            self.modes.guidance_tick(now)
        except Exception as err:  # a guidance bug: hold, say so, keep the telemetry going
            self.counters["handler_errors"] += 1
            self.text(MavSeverity.WARNING, f"guidance error: {err}"[:50], "guid", 1.0)
            self.modes.hold_here()
        self.vehicle.armed[0] = 1.0 if self.armed and not self.idle_on_ground else 0.0
        self.telemetry.tick(now)

    # ---- parameters -------------------------------------------------------------------
    def param_value(self, name: str) -> Any:
        spec = self.params.spec(name)
        assert spec is not None
        return self.mav.param_value_encode(name.encode(), self.params.encode(name), spec.type,
                                           len(self.params), self.params.index(name))

    def _param(self, msg: Any) -> None:
        kind = msg.get_type()
        if kind == "PARAM_REQUEST_LIST":
            for spec in self.params.specs:
                self.send(self.param_value(spec.name))
            return
        if kind == "PARAM_REQUEST_READ":
            index = int(msg.param_index)
            if 0 <= index < len(self.params):
                self.send(self.param_value(self.params.specs[index].name))
                return
            name = _param_name(msg.param_id)
            if self.params.spec(name) is not None:
                self.send(self.param_value(name))
            return
        if kind == "PARAM_SET":
            name = _param_name(msg.param_id)
            if self.params.spec(name) is None:
                self.text(MavSeverity.WARNING, f"no parameter {name}"[:50], "param", 0.5)
                return
            value = self.params.decode(name, float(msg.param_value), int(msg.param_type))
            refused = self.params.set(name, value)
            if refused is not None:
                self.text(MavSeverity.WARNING, refused, "param", 0.5)
            self.send(self.param_value(name))

    def _ftp_nak(self, msg: Any, src: tuple[int, int]) -> None:
        """Answer MAVLink FTP with NAK "unknown command": we keep no files. MAVProxy then
        falls back to the parameter protocol at once."""
        payload = bytes(msg.payload)
        if len(payload) < FTP_DATA_OFFSET:
            return
        seq = struct.unpack_from("<H", payload, 0)[0]
        session, opcode = payload[2], payload[3]
        reply = bytearray(FTP_PAYLOAD_LEN)
        struct.pack_into(FTP_HEADER, reply, 0, (seq + 1) & 0xFFFF, session, FtpOpcode.NAK, 1,
                         opcode, 0, 0)
        reply[FTP_DATA_OFFSET] = FtpError.UNKNOWN_COMMAND
        self.send(self.mav.file_transfer_protocol_encode(0, src[0], src[1], bytes(reply)))


def _param_name(raw: Any) -> str:
    if isinstance(raw, bytes):
        raw = raw.decode("ascii", errors="replace")
    return str(raw).split("\x00", 1)[0].strip()
