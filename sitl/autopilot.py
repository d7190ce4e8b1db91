"""The MAVLink face: what a PX4 (or ArduCopter) autopilot says and does on the wire.

One instance owns the vehicle's behaviour above the tracker: arming, modes, takeoff,
landing, hold, return, missions, offboard setpoints and their loss failsafe, parameters,
telemetry. It is driven by two calls: ``handle_datagram(bytes)`` for every UDP datagram
and ``tick()`` every ``TICK_S`` of vehicle time. Nothing that arrives can raise out of
``handle_datagram``: every frame is parsed on its own and every handler is guarded.
What MAVSDK needs from a PX4-like vehicle: shared/reference/mavlink-notes.md.
"""

from __future__ import annotations

import math
import struct
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from mavio.protocol import (
    ARM_DISARM_FORCE,
    BROADCAST,
    FTP_DATA_OFFSET,
    FTP_HEADER,
    FTP_PAYLOAD_LEN,
    GLOBAL_FRAMES,
    RELATIVE_ALT_FRAMES,
    FtpError,
    FtpOpcode,
    MavCmd,
    MavComponent,
    MavFrame,
    MavResult,
    MavSeverity,
    message_id,
)
from mavio.protocol import PositionTargetIgnore as _I
from mavio.signing import enable_signing_mav, holds_a_fresh_signed_frame
from sitl.guidance import GotoShaper, global_to_ned
from sitl.mission import LOCAL_FRAMES, MissionProtocol
from sitl.modes import Mode, requested_custom_mode, requested_mode
from sitl.params import ARDUPILOT_PARAMS, PX4_PARAMS, ParamStore
from sitl.telemetry import Telemetry
from sitl.vehicles import SimVehicle

TICK_S = 0.02
# A setpoint stamped this much (its sender's time_boot_ms) before the newest from the same
# sender, or arriving this long after it, starts a new stream instead of being dropped as
# reordered: link jitter reorders by tens of ms, a restarted sender jumps back seconds.
RESTART_MARGIN_MS = 1000
MAX_SETPOINT_SENDERS = 64  # (system, component) pairs remembered for that ordering
MAX_POSITION_M = 1.0e5
MAX_SPEED_M_S = 100.0
MAX_ACCEL_M_S2 = 50.0

# Message: default rate (Hz, vehicle time).
DEFAULT_RATES_HZ = {
    "HEARTBEAT": 1.0, "SYS_STATUS": 1.0, "ATTITUDE": 50.0, "LOCAL_POSITION_NED": 50.0,
    "GLOBAL_POSITION_INT": 10.0, "GPS_RAW_INT": 5.0, "EXTENDED_SYS_STATE": 5.0,
    "HOME_POSITION": 0.5, "VFR_HUD": 4.0, "MISSION_CURRENT": 1.0,
    "ATTITUDE_QUATERNION": 10.0,
}
# The messages SET_MESSAGE_INTERVAL and REQUEST_MESSAGE can ask for, by message id.
NAMES_BY_ID = {message_id(name): name for name in (*DEFAULT_RATES_HZ, "AUTOPILOT_VERSION")}


@dataclass(frozen=True)
class AutopilotConfig:
    ardupilot: bool = False
    system_id: int = 1
    test_hooks: bool = False
    home_lat_deg: float = 47.397742   # PX4 SITL's default home (Zurich)
    home_lon_deg: float = 8.545594
    home_alt_m: float = 488.0
    signing_key: bytes | None = None


@dataclass(frozen=True)
class Setpoint:
    """An accepted offboard setpoint, NED, with its arrival time on the vehicle clock."""

    position_ned_m: np.ndarray | None
    velocity_ned_m_s: np.ndarray | None
    accel_ned_m_s2: np.ndarray | None
    yaw_rad: float | None
    yaw_rate_rad_s: float | None
    received_s: float

    @property
    def needs_stream(self) -> bool:
        return self.velocity_ned_m_s is not None or self.accel_ned_m_s2 is not None


def _finite(*values: float) -> bool:
    return all(math.isfinite(v) for v in values)


class Autopilot(Telemetry):
    def __init__(self, vehicle: SimVehicle, send_bytes: Callable[[bytes], None],
                 config: AutopilotConfig,
                 feed_forward: Any = None) -> None:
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
        self.mission = MissionProtocol(self.mav, self.send, self._mission_changed)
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
        self._after_ack: list[Any] = []
        self.failsafe_at_s = math.nan  # vehicle time of the last offboard-loss failsafe
        # For the runner's lockstep: the newest accepted setpoint's own time_boot_ms, and
        # when (wall clock, monotonic) it came.
        self.newest_setpoint_ms = 0
        self.newest_setpoint_wall_s = -math.inf
        # For the runner's strict lockstep: how far the ground station lets the clock run
        # (SYSTEM_TIME.time_boot_ms it sent), and how many such releases came.
        self.release_ms = 0
        self.releases = 0
        # Per sender, the time_boot_ms of the newest setpoint taken and when (vehicle s):
        # an older one that arrives after it (a link that reorders) is dropped, not flown.
        self._setpoint_stamp_ms: dict[tuple[int, int], tuple[int, float]] = {}
        self.rates_hz = dict(DEFAULT_RATES_HZ)
        self._next_due = dict.fromkeys(self.rates_hz, 0.0)
        self._last_text: dict[str, float] = {}
        self.counters = {"datagrams": 0, "messages": 0, "bad_data": 0, "rejected_setpoints": 0,
                         "handler_errors": 0, "ignored_target": 0, "stale_setpoints": 0,
                         "setpoint_streams_restarted": 0, "telemetry_errors": 0}
        self._hold_here()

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
        except Exception:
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
            self._command(msg, src)
        elif kind == "SET_POSITION_TARGET_LOCAL_NED":
            if not self._stale_setpoint(msg, src):
                self._setpoint(msg)
        elif kind.startswith("PARAM_"):
            self._param(msg, src)
        elif kind.startswith("MISSION_"):
            if kind == "MISSION_SET_CURRENT":
                self._set_current(int(msg.seq))
            else:
                self.mission.handle(msg, src)
        elif kind == "FILE_TRANSFER_PROTOCOL":
            self._ftp_nak(msg, src)
        elif kind == "SET_MODE":
            mode = requested_custom_mode(int(msg.custom_mode), self.config.ardupilot)
            if mode is not None:
                self._set_mode(mode)

    # ---- commands ---------------------------------------------------------------------
    def _ack(self, command: int, result: int, dst: tuple[int, int]) -> None:
        self.send(self.mav.command_ack_encode(command, result, 0, 0, dst[0], dst[1]))

    def _command(self, msg: Any, src: tuple[int, int]) -> None:
        cmd = int(msg.command)
        p = [float(msg.param1), float(msg.param2), float(msg.param3), float(msg.param4)]
        if msg.get_type() == "COMMAND_INT":
            frame = int(msg.frame)
            if frame in GLOBAL_FRAMES and cmd in (MavCmd.DO_REPOSITION, MavCmd.DO_SET_HOME):
                p += [msg.x / 1e7, msg.y / 1e7, float(msg.z)]
            else:
                p += [float(msg.x), float(msg.y), float(msg.z)]
        else:
            p += [float(msg.param5), float(msg.param6), float(msg.param7)]
        self._after_ack = []
        result = self._run_command(cmd, p)
        self._ack(cmd, result, src)
        for reply in self._after_ack:  # requested messages follow their ACK, as in PX4
            self.send(reply)

    def _run_command(self, cmd: int, p: list[float]) -> int:
        if cmd == MavCmd.COMPONENT_ARM_DISARM:
            if not _finite(p[0]):
                return MavResult.DENIED
            return self._arm(p[0] > 0.5, force=abs(p[1] - ARM_DISARM_FORCE) < 0.5)
        if cmd == MavCmd.DO_SET_MODE:
            if not _finite(p[1]):
                return MavResult.DENIED
            mode = requested_mode(p[1], p[2] if _finite(p[2]) else 0.0, self.config.ardupilot)
            if mode is None:
                self.text(MavSeverity.WARNING, f"mode {p[1]:g}/{p[2]:g} not supported", "mode", 1.0)
                return MavResult.DENIED
            return self._set_mode(mode)
        if cmd == MavCmd.NAV_TAKEOFF:
            return self._takeoff(p[6])
        if cmd == MavCmd.NAV_LAND:
            if not self.armed:
                return MavResult.DENIED
            return self._set_mode(Mode.LAND)
        if cmd == MavCmd.NAV_RETURN_TO_LAUNCH:
            return self._set_mode(Mode.RTL) if self.armed else MavResult.DENIED
        if cmd == MavCmd.MISSION_START:
            if not self.mission.items:
                return MavResult.DENIED
            if _finite(p[0]) and 0 <= p[0] < len(self.mission.items):
                self.mission_seq = int(p[0])
            return self._set_mode(Mode.MISSION)
        if cmd == MavCmd.DO_REPOSITION:
            return self._reposition(p)
        if cmd == MavCmd.DO_CHANGE_SPEED:
            if _finite(p[1]) and 0.2 <= p[1] <= 20.0:
                self.cruise_m_s = p[1]
                if self.shaper is not None:
                    self.shaper.speed_h = p[1]
                return MavResult.ACCEPTED
            return MavResult.DENIED
        if cmd == MavCmd.DO_SET_HOME:
            if p[0] > 0.5:
                self.home_ned = self.vehicle.position_ned_m()
            elif _finite(p[4], p[5], p[6]) and abs(p[4]) <= 90 and abs(p[5]) <= 180 and \
                    abs(p[6] - self.config.home_alt_m) < 1e4:
                n, e = global_to_ned(p[4], p[5], self.config.home_lat_deg,
                                     self.config.home_lon_deg)
                self.home_ned = np.array([n, e, self.config.home_alt_m - p[6]])
            else:
                return MavResult.DENIED
            self.send(self._home_position())
            return MavResult.ACCEPTED
        if cmd == MavCmd.SET_MESSAGE_INTERVAL:
            return self._set_interval(p[0], p[1])
        if cmd == MavCmd.REQUEST_MESSAGE:
            return self._request_message(p[0], p[1])
        if cmd == MavCmd.REQUEST_AUTOPILOT_CAPABILITIES:
            self._after_ack.append(self._autopilot_version())
            return MavResult.ACCEPTED
        if cmd == MavCmd.GET_HOME_POSITION:
            self._after_ack.append(self._home_position())
            return MavResult.ACCEPTED
        if cmd == MavCmd.USER_1:
            if not self.config.test_hooks:
                return MavResult.UNSUPPORTED
            if not _finite(p[0], p[1], p[2]) or max(abs(p[0]), abs(p[1]), abs(p[2])) > 1e3:
                self.text(MavSeverity.WARNING, "test hook: displacement must be finite", "hook",
                          1.0)
                return MavResult.DENIED
            self.vehicle.teleport([p[0], p[1], p[2]])
            self.text(MavSeverity.NOTICE, f"test hook: moved by {p[0]:.2f} {p[1]:.2f} {p[2]:.2f} m")
            return MavResult.ACCEPTED
        return MavResult.UNSUPPORTED

    def _arm(self, arm: bool, force: bool) -> int:
        if arm == self.armed:
            return MavResult.ACCEPTED
        if arm:
            self.armed = True
            self.idle_on_ground = self.vehicle.on_ground
            self.vehicle.reset_integrators()
            self.landed_since_s = None
            if self.mode in (Mode.HOLD, Mode.POSCTL):
                self._hold_here()
            self.text(MavSeverity.INFO, "Armed by external command")
        else:
            if not (self.vehicle.on_ground or self.idle_on_ground) and not force:
                self.text(MavSeverity.CRITICAL, "Disarming denied: not landed")
                return MavResult.DENIED
            self._disarm("Disarmed by external command")
        self.send(self._heartbeat())
        return MavResult.ACCEPTED

    def announce(self) -> None:
        """A heartbeat now, outside the telemetry schedule (a paused vehicle's hello)."""
        self.send(self._heartbeat())

    def _disarm(self, why: str) -> None:
        self.armed = False
        self.idle_on_ground = True
        self.text(MavSeverity.INFO, why)
        self.send(self._heartbeat())

    def _set_mode(self, mode: Mode) -> int:
        now = self.vehicle.time_s
        if mode == Mode.OFFBOARD and not self.config.ardupilot:
            sp = self.setpoint
            if sp is None or now - sp.received_s > self.params_loss_s():
                self.text(MavSeverity.WARNING, f"Offboard denied: no setpoint in "
                          f"{self.params_loss_s():g} s", "ob", 1.0)
                return MavResult.DENIED
        if mode == Mode.MISSION and not self.mission.items:
            self.text(MavSeverity.WARNING, "Mission denied: no mission uploaded", "mis", 1.0)
            return MavResult.DENIED
        previous = self.mode
        self.mode = mode
        if mode == Mode.OFFBOARD:
            if previous != Mode.OFFBOARD:
                self.offboard_started_s = now
            self.guided_stopped = False
            fresh = self.setpoint is not None and \
                now - self.setpoint.received_s <= self.params_loss_s()
            if fresh and self.setpoint is not None:
                self._apply_setpoint(self.setpoint)
            elif previous != Mode.OFFBOARD:
                self._hold_here()  # GUIDED without a target: stay
        elif mode in (Mode.HOLD, Mode.POSCTL):
            self._hold_here()
        elif mode == Mode.LAND:
            self._start_land()
        elif mode == Mode.RTL:
            self.rtl_phase = 0
            self._rtl_leg()
        elif mode == Mode.MISSION:
            if previous != Mode.MISSION or self.mission_done:
                if self.mission_done:
                    self.mission_seq = 0
                self.mission_done = False
                self.mission_wait_until = None
                self._mission_item_start()
        elif mode == Mode.TAKEOFF:
            pass  # set up by _takeoff
        if mode != Mode.OFFBOARD and self.feed_forward is not None:
            self.vehicle.set_feed_forward(None)
            self.feed_forward.reset()
        self.send(self._heartbeat())
        self._next_due["HEARTBEAT"] = now + 0.1  # a second heartbeat soon after a change
        return MavResult.ACCEPTED

    def params_loss_s(self) -> float:
        if self.config.ardupilot:
            return float(self.params["GUID_TIMEOUT"])
        return float(self.params["COM_OF_LOSS_T"])

    def _speeds(self) -> tuple[float, float, float, float]:
        """(horizontal, up, down m/s, acceleration m/s^2) for auto modes."""
        if self.config.ardupilot:
            pr = self.params
            h = pr["WPNAV_SPEED"] / 100.0
            return (self.cruise_m_s or h, pr["WPNAV_SPEED_UP"] / 100.0,
                    pr["WPNAV_SPEED_DN"] / 100.0, pr["WPNAV_ACCEL"] / 100.0)
        pr = self.params
        return (self.cruise_m_s or pr["MPC_XY_CRUISE"], pr["MPC_Z_V_AUTO_UP"],
                pr["MPC_Z_V_AUTO_DN"], pr["MPC_ACC_HOR"])

    def _goto(self, target_ned_m: np.ndarray, then: Mode | None = None) -> None:
        h, up, dn, acc = self._speeds()
        start = self.vehicle.position_ned_m()
        if self.shaper is not None:
            start = self.shaper.position  # keep the reference continuous
            vel = self.shaper.velocity
        else:
            vel = self.vehicle.velocity_ned_m_s()
        self.shaper = GotoShaper(start, vel, np.asarray(target_ned_m, dtype=float), h, up, dn,
                                 acc)
        self.after_shaper = then

    def _hold_here(self) -> None:
        """Hold where the vehicle comes to rest: its position plus the braking distance at
        the auto-mode acceleration, so that it stops without turning back."""
        pos = self.vehicle.position_ned_m()
        vel = self.vehicle.velocity_ned_m_s()
        if self.vehicle.on_ground:
            pos[2] = 0.0
            vel[:] = 0.0
        accel = self._speeds()[3]
        speed = float(np.linalg.norm(vel))
        target = pos + vel * speed / (2.0 * accel)
        target[2] = min(target[2], 0.0)
        self.shaper = None
        self._goto(target)

    def _takeoff(self, alt_amsl_m: float) -> int:
        if not self.armed:
            self.text(MavSeverity.WARNING, "Takeoff denied: disarmed", "to", 1.0)
            return MavResult.DENIED
        if self.config.ardupilot:
            if self.mode != Mode.OFFBOARD:
                self.text(MavSeverity.WARNING, "Takeoff denied: not in GUIDED", "to", 1.0)
                return MavResult.DENIED
            alt = alt_amsl_m if _finite(alt_amsl_m) and alt_amsl_m > 0 else \
                self.params["PILOT_TKOFF_ALT"] / 100.0
        else:
            home_amsl_m = self.config.home_alt_m - self.home_ned[2]
            alt = alt_amsl_m - home_amsl_m if _finite(alt_amsl_m) \
                else self.params["MIS_TAKEOFF_ALT"]
            if not (0.5 <= alt <= 200.0):
                alt = self.params["MIS_TAKEOFF_ALT"]
        pos = self.vehicle.position_ned_m()
        target = np.array([pos[0], pos[1], self.home_ned[2] - alt])
        self.idle_on_ground = False
        self.landed_since_s = None
        if self.config.ardupilot:
            self.setpoint = Setpoint(target, None, None, self.vehicle.euler_rad()[2], None,
                                     self.vehicle.time_s)
            self.shaper = None
            self._goto(target)
            self.send(self._heartbeat())
            return MavResult.ACCEPTED
        self.mode = Mode.TAKEOFF
        self.shaper = None
        self._goto(target, then=Mode.HOLD)
        self.send(self._heartbeat())
        return MavResult.ACCEPTED

    def _reposition(self, p: list[float]) -> int:
        if not self.armed:
            return MavResult.DENIED
        pos = self.vehicle.position_ned_m()
        target = pos.copy()
        if _finite(p[4], p[5]):
            if not (-90 <= p[4] <= 90 and -180 <= p[5] <= 180):
                return MavResult.DENIED
            target[0], target[1] = global_to_ned(p[4], p[5], self.config.home_lat_deg,
                                                 self.config.home_lon_deg)
        if _finite(p[6]):
            target[2] = self.config.home_alt_m - p[6]
        if not self._reachable(target):
            self.text(MavSeverity.WARNING, "reposition denied: target out of range", "rep", 1.0)
            return MavResult.DENIED
        if _finite(p[0]) and p[0] > 0:
            self.cruise_m_s = min(p[0], 20.0)
        self.mode = Mode.HOLD
        self.idle_on_ground = False
        self._goto(target)
        self.send(self._heartbeat())
        return MavResult.ACCEPTED

    def _reachable(self, target_ned_m: np.ndarray) -> bool:
        """Within MAX_POSITION_M of home horizontally, 0..1 km up: else refused."""
        return bool(np.all(np.isfinite(target_ned_m))
                    and math.hypot(target_ned_m[0], target_ned_m[1]) < MAX_POSITION_M
                    and -1000.0 <= target_ned_m[2] - self.home_ned[2] <= 1.0)

    def _start_land(self) -> None:
        pos = self.vehicle.position_ned_m()
        self.land_xy = pos[0:2].copy()
        self.land_z = float(self.shaper.position[2]) if self.shaper is not None else pos[2]
        self.shaper = None

    def _rtl_leg(self) -> None:
        pos = self.vehicle.position_ned_m()
        alt = (self.params["RTL_ALT"] / 100.0 if self.config.ardupilot
               else self.params["RTL_RETURN_ALT"])
        safe_z = min(pos[2], self.home_ned[2] - alt)
        if self.rtl_phase == 0:
            self._goto(np.array([pos[0], pos[1], safe_z]))
        elif self.rtl_phase == 1:
            self._goto(np.array([self.home_ned[0], self.home_ned[1], pos[2]]))
        else:
            self._start_land()

    # ---- offboard setpoints -----------------------------------------------------------
    def _stale_setpoint(self, msg: Any, src: tuple[int, int]) -> bool:
        """Is this setpoint older than one already taken from the same sender?

        A deliberate difference from PX4, which flies whatever arrived last: over a link
        with 50 ms of jitter a reordered setpoint is ~40 ms stale, 15 cm at 3.8 m/s. The
        sender's own time_boot_ms orders them. A reordered setpoint is late by the link's
        jitter; one stamped more than RESTART_MARGIN_MS before the newest, or arriving
        more than RESTART_MARGIN_MS (vehicle time) after it, is none: it is a new stream
        (a ground station that restarted, its clock begun again; another program with
        the same ids), and starts the order afresh, so no leftover stamp locks a fresh
        ground station out.
        """
        stamp = int(msg.time_boot_ms)
        now = self.vehicle.time_s
        last = self._setpoint_stamp_ms.get(src)
        if last is not None and last[0] - RESTART_MARGIN_MS <= stamp < last[0] and \
                now - last[1] <= RESTART_MARGIN_MS / 1000.0:
            self.counters["stale_setpoints"] += 1
            return True
        if last is not None and stamp < last[0]:
            self.counters["setpoint_streams_restarted"] += 1
        if len(self._setpoint_stamp_ms) >= MAX_SETPOINT_SENDERS and src not in \
                self._setpoint_stamp_ms:  # a flood of sender ids: forget the oldest
            del self._setpoint_stamp_ms[next(iter(self._setpoint_stamp_ms))]
        self._setpoint_stamp_ms.pop(src, None)
        self._setpoint_stamp_ms[src] = (stamp, now)
        return False

    def _setpoint(self, msg: Any) -> None:
        mask = int(msg.type_mask)
        frame = int(msg.coordinate_frame)
        reject = None
        if frame not in (MavFrame.LOCAL_NED, MavFrame.LOCAL_OFFSET_NED, MavFrame.BODY_NED,
                         MavFrame.BODY_OFFSET_NED):
            reject = f"frame {frame} (expected 1, 7, 8 or 9)"
        use_p = not mask & (_I.X | _I.Y | _I.Z)
        use_v = not mask & (_I.VX | _I.VY | _I.VZ)
        use_a = not mask & (_I.AX | _I.AY | _I.AZ) and not mask & _I.FORCE_SET
        use_yaw = not mask & _I.YAW
        use_rate = not mask & _I.YAW_RATE
        p = np.array([msg.x, msg.y, msg.z], dtype=float)
        v = np.array([msg.vx, msg.vy, msg.vz], dtype=float)
        a = np.array([msg.afx, msg.afy, msg.afz], dtype=float)
        checks = ((use_p, p, MAX_POSITION_M, "position"), (use_v, v, MAX_SPEED_M_S, "velocity"),
                  (use_a, a, MAX_ACCEL_M_S2, "acceleration"))
        for used, values, limit, name in checks:
            if reject is None and used:
                if not np.all(np.isfinite(values)):
                    reject = f"non-finite {name}"
                elif np.max(np.abs(values)) > limit:
                    reject = f"{name} beyond {limit:g}"
        if reject is None and use_yaw and not (math.isfinite(msg.yaw) and abs(msg.yaw) < 100):
            reject = "non-finite yaw"
        if reject is None and use_rate and not (math.isfinite(msg.yaw_rate)
                                                and abs(msg.yaw_rate) < 20):
            reject = "non-finite yaw rate"
        if reject is None and not (use_p or use_v or use_a):
            reject = "type_mask ignores position, velocity and acceleration"
        if reject is not None:
            self.counters["rejected_setpoints"] += 1
            self.text(MavSeverity.WARNING, f"setpoint rejected: {reject}", "sp", 1.0)
            return
        yaw_now = self.vehicle.euler_rad()[2]
        if frame in (MavFrame.BODY_NED, MavFrame.BODY_OFFSET_NED):
            c, s = math.cos(yaw_now), math.sin(yaw_now)
            rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
            p, v, a = rot @ p, rot @ v, rot @ a
        if frame != MavFrame.LOCAL_NED and use_p:
            p = p + self.vehicle.position_ned_m()
        yaw = float(msg.yaw) if use_yaw else None
        rate = float(msg.yaw_rate) if use_rate else None
        if yaw is None and rate is None:
            yaw = (self.setpoint.yaw_rad if self.setpoint is not None
                   and self.setpoint.yaw_rad is not None else yaw_now)
        sp = Setpoint(p if use_p else None, v if use_v else None, a if use_a else None, yaw,
                      rate, self.vehicle.time_s)
        self.setpoint = sp
        self.newest_setpoint_ms = int(msg.time_boot_ms)
        self.newest_setpoint_wall_s = time.monotonic()
        if self.mode == Mode.OFFBOARD:
            self.guided_stopped = False
            self._apply_setpoint(sp)
            if self.feed_forward is not None:
                self.feed_forward.observe(sp.received_s, sp.velocity_ned_m_s, sp.accel_ned_m_s2)

    def _apply_setpoint(self, sp: Setpoint) -> None:
        self.shaper = None
        if self.armed and self.idle_on_ground:
            wants_up = (sp.position_ned_m is not None and sp.position_ned_m[2] < -0.2) or \
                (sp.velocity_ned_m_s is not None and sp.velocity_ned_m_s[2] < -0.1) or \
                (sp.accel_ned_m_s2 is not None and sp.accel_ned_m_s2[2] < -0.5)
            if wants_up:
                self.idle_on_ground = False
        self.vehicle.set_reference(sp.position_ned_m, sp.velocity_ned_m_s, sp.accel_ned_m_s2,
                                   sp.yaw_rad, sp.yaw_rate_rad_s)
        self.vehicle.reference_age_s(self.vehicle.time_s - sp.received_s)

    # ---- parameters -------------------------------------------------------------------
    def _param_value(self, name: str) -> Any:
        spec = self.params.spec(name)
        assert spec is not None
        return self.mav.param_value_encode(name.encode(), self.params.encode(name), spec.type,
                                           len(self.params), self.params.index(name))

    def _param(self, msg: Any, src: tuple[int, int]) -> None:
        kind = msg.get_type()
        if kind == "PARAM_REQUEST_LIST":
            for spec in self.params.specs:
                self.send(self._param_value(spec.name))
            return
        if kind == "PARAM_REQUEST_READ":
            index = int(msg.param_index)
            if 0 <= index < len(self.params):
                self.send(self._param_value(self.params.specs[index].name))
                return
            name = _param_name(msg.param_id)
            if self.params.spec(name) is not None:
                self.send(self._param_value(name))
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
            self.send(self._param_value(name))

    # ---- missions ---------------------------------------------------------------------
    def _mission_changed(self) -> None:
        self.mission_seq = 0
        self.mission_done = False
        if self.mode == Mode.MISSION:
            self._set_mode(Mode.HOLD)
        self.send(self._mission_current())

    def _set_current(self, seq: int) -> None:
        if 0 <= seq < len(self.mission.items):
            self.mission_seq = seq
            self.mission_done = False
            if self.mode == Mode.MISSION:
                self._mission_item_start()
            self.send(self._mission_current())

    def _item_target(self, item: Any) -> np.ndarray:
        pos = self.shaper.target.copy() if self.shaper is not None else \
            self.vehicle.position_ned_m()
        if item.frame in GLOBAL_FRAMES and _finite(item.x, item.y) and \
                not (item.x == 0 and item.y == 0):
            pos[0], pos[1] = global_to_ned(item.x, item.y, self.config.home_lat_deg,
                                           self.config.home_lon_deg)
        elif item.frame in LOCAL_FRAMES and _finite(item.x, item.y):
            pos[0], pos[1] = item.x, item.y
        if _finite(item.z):
            if item.frame in RELATIVE_ALT_FRAMES:
                pos[2] = self.home_ned[2] - item.z
            elif item.frame in LOCAL_FRAMES:
                pos[2] = item.z
            elif item.frame in GLOBAL_FRAMES:
                pos[2] = self.config.home_alt_m - item.z
        return pos

    def _mission_item_start(self) -> None:
        items = self.mission.items
        self.mission_wait_until = None
        if self.mission_seq >= len(items):
            self.mission_done = True
            self._goto(self.shaper.target if self.shaper is not None
                       else self.vehicle.position_ned_m())
            self.text(MavSeverity.INFO, "Mission finished, loitering")
            self.send(self._mission_current())
            return
        item = items[self.mission_seq]
        self.send(self._mission_current())
        if item.command in (MavCmd.NAV_WAYPOINT, MavCmd.NAV_LOITER_TIME, MavCmd.NAV_TAKEOFF):
            target = self._item_target(item)
            if not self._reachable(target):
                self.text(MavSeverity.WARNING, f"mission item {item.seq} out of range: skipped")
                self.send(self.mav.mission_item_reached_encode(self.mission_seq))
                self.mission_seq += 1
                self._mission_item_start()
                return
            if self.armed:
                self.idle_on_ground = False
            if item.command == MavCmd.NAV_TAKEOFF:
                pos = self.vehicle.position_ned_m()
                target[0:2] = pos[0:2]
            self._goto(target)
        elif item.command == MavCmd.NAV_LAND:
            target = self._item_target(item)
            self._goto(np.array([target[0], target[1], self.vehicle.position_ned_m()[2]]))
        elif item.command == MavCmd.NAV_RETURN_TO_LAUNCH:
            self._goto(np.array([self.home_ned[0], self.home_ned[1],
                                 self.vehicle.position_ned_m()[2]]))
        elif item.command == MavCmd.DO_CHANGE_SPEED and _finite(item.param2) and \
                0.2 <= item.param2 <= 20:
            self.cruise_m_s = item.param2
            if self.shaper is not None:
                self.shaper.speed_h = item.param2

    def _mission_reached(self) -> None:
        self.send(self.mav.mission_item_reached_encode(self.mission_seq))
        self.mission_seq += 1
        self._mission_item_start()

    def _mission_tick(self) -> None:
        if self.mission_done or not self.armed:
            return
        items = self.mission.items
        if self.mission_seq >= len(items):
            return
        item = items[self.mission_seq]
        pos = self.vehicle.position_ned_m()
        if item.command in (MavCmd.NAV_WAYPOINT, MavCmd.NAV_LOITER_TIME, MavCmd.NAV_TAKEOFF):
            radius = item.param2 if item.command == MavCmd.NAV_WAYPOINT and \
                _finite(item.param2) and item.param2 > 0 else self._acceptance_m()
            if self.shaper is not None and self.shaper.arrived(pos, radius):
                hold = item.param1 if _finite(item.param1) and item.command != \
                    MavCmd.NAV_TAKEOFF else 0.0
                if self.mission_wait_until is None:
                    self.mission_wait_until = self.vehicle.time_s + max(0.0, hold)
                if self.vehicle.time_s >= self.mission_wait_until:
                    self._mission_reached()
        elif item.command in (MavCmd.NAV_LAND, MavCmd.NAV_RETURN_TO_LAUNCH):
            if self.shaper is not None and self.shaper.arrived(pos, 0.5):
                self._start_land()
            if self.shaper is None and self.idle_on_ground:
                self._mission_reached()
        else:
            self._mission_reached()  # DO_* items and unknown ones: done at once

    def _acceptance_m(self) -> float:
        if self.config.ardupilot:
            return float(self.params["WPNAV_RADIUS"]) / 100.0
        return float(self.params["NAV_ACC_RAD"])

    # ---- the periodic part ------------------------------------------------------------
    def tick(self) -> None:
        """Guidance, failsafes and telemetry; call every TICK_S of vehicle time.

        A fault in guidance must not silence the telemetry (the heartbeat above all), and
        one message that cannot be encoded must not hold back the others: both guarded.
        """
        now = self.vehicle.time_s
        try:
            self._guidance_tick(now)
        except Exception as err:
            self.counters["handler_errors"] += 1
            self.text(MavSeverity.WARNING, f"guidance error: {err}"[:50], "guid", 1.0)
            self._hold_here()
        self.vehicle.armed[0] = 1.0 if self.armed and not self.idle_on_ground else 0.0
        self._telemetry(now)

    def _guidance_tick(self, now: float) -> None:
        self.mission.poll()
        if self.mode == Mode.OFFBOARD:
            self._offboard_tick(now)
        elif self.mode == Mode.MISSION:
            self._mission_tick()
        if self.mode == Mode.LAND or (self.shaper is None and self.mode in (Mode.RTL,
                                                                            Mode.MISSION)):
            self._land_tick()
        if self.shaper is not None and self.mode != Mode.OFFBOARD:
            p, v, a = self.shaper.advance(TICK_S)
            self.vehicle.set_reference(p, v, a, self.vehicle.held_yaw_rad())
            if self.after_shaper is not None and self.shaper.arrived(
                    self.vehicle.position_ned_m(), 0.3):
                nxt, self.after_shaper = self.after_shaper, None
                if self.mode == Mode.TAKEOFF:
                    self.text(MavSeverity.INFO, "Takeoff complete")
                self.mode = nxt
                self.send(self._heartbeat())
            if self.mode == Mode.RTL and self.rtl_phase < 2 and self.shaper.arrived(
                    self.vehicle.position_ned_m(), 0.5):
                self.rtl_phase += 1
                self._rtl_leg()

    def _offboard_tick(self, now: float) -> None:
        sp = self.setpoint
        age = now - sp.received_s if sp is not None else math.inf
        if self.config.ardupilot:
            if sp is not None and sp.needs_stream and age > self.params_loss_s() and \
                    not self.guided_stopped and self.shaper is None:
                self.guided_stopped = True
                self.text(MavSeverity.WARNING, "GUIDED: target timed out, stopping")
                self._hold_here()
            if self.shaper is not None:
                self.shaper_in_guided()
            return
        if age > self.params_loss_s():
            action = int(self.params["COM_OBL_RC_ACT"])
            target = {3: Mode.RTL, 4: Mode.LAND}.get(action, Mode.HOLD)
            self.failsafe_at_s = now
            self.text(MavSeverity.CRITICAL, f"Failsafe: offboard lost {age:.1f} s, {target.value}")
            if action in (6, 7):
                self._set_mode(Mode.HOLD)
                self._disarm("Failsafe: disarmed (offboard lost)")
            else:
                self._set_mode(target)
            return
        if self.feed_forward is not None:
            ff = self.feed_forward.at(now)
            if ff is None:
                self.vehicle.set_feed_forward(None)
            else:
                self.vehicle.set_feed_forward(ff[0], ff[1])

    def shaper_in_guided(self) -> None:
        """ArduCopter flies takeoff and stop targets in GUIDED from the shaper."""
        assert self.shaper is not None
        p, v, a = self.shaper.advance(TICK_S)
        self.vehicle.set_reference(p, v, a, self.vehicle.held_yaw_rad())

    def _land_tick(self) -> None:
        now = self.vehicle.time_s
        if self.idle_on_ground:
            if self.armed and self.landed_since_s is not None:
                delay = (self.params["DISARM_DELAY"] if self.config.ardupilot
                         else self.params["COM_DISARM_LAND"])
                if delay > 0 and now - self.landed_since_s >= delay:
                    self._disarm("Disarmed after landing")
            return
        speed = (self.params["LAND_SPEED"] / 100.0 if self.config.ardupilot
                 else self.params["MPC_LAND_SPEED"])
        self.land_z = min(self.land_z + speed * TICK_S, 0.3)
        self.vehicle.set_reference(np.array([self.land_xy[0], self.land_xy[1], self.land_z]),
                                   np.array([0.0, 0.0, speed]), None,
                                   self.vehicle.held_yaw_rad())
        if self.vehicle.state[2] >= -0.01:
            if self.landed_since_s is None:
                self.landed_since_s = now
            elif now - self.landed_since_s > 0.5:
                self.idle_on_ground = True
                self.landed_since_s = now
                self.text(MavSeverity.INFO, "Landing detected")
        else:
            self.landed_since_s = None

    # ---- telemetry --------------------------------------------------------------------
    def _set_interval(self, msg_id: float, interval_us: float) -> int:
        if not _finite(msg_id, interval_us):
            return MavResult.DENIED
        name = NAMES_BY_ID.get(int(msg_id))
        if name is None:
            return MavResult.ACCEPTED if interval_us == -1 else MavResult.UNSUPPORTED
        if interval_us < 0:
            self.rates_hz[name] = 0.0
        elif interval_us == 0:
            self.rates_hz[name] = DEFAULT_RATES_HZ.get(name, 0.0)
        else:
            self.rates_hz[name] = min(1e6 / interval_us, 250.0)
        if name == "HEARTBEAT" and self.rates_hz[name] < 0.5:
            self.rates_hz[name] = 1.0  # the heartbeat never stops
        self._next_due[name] = self.vehicle.time_s
        return MavResult.ACCEPTED

    def _request_message(self, msg_id: float, param2: float) -> int:
        if not _finite(msg_id):
            return MavResult.DENIED
        mid = int(msg_id)
        if mid == message_id("PARAM_VALUE") and _finite(param2) and 0 <= param2 < len(self.params):
            self._after_ack.append(self._param_value(self.params.specs[int(param2)].name))
            return MavResult.ACCEPTED
        name = NAMES_BY_ID.get(mid)
        if name is None:
            return MavResult.UNSUPPORTED
        self._after_ack.append(self._build(name))
        return MavResult.ACCEPTED

    def _telemetry(self, now: float) -> None:
        for name, rate in self.rates_hz.items():
            if rate <= 0:
                continue
            if now >= self._next_due[name] - 1e-9:
                self._next_due[name] = max(self._next_due[name] + 1.0 / rate, now)
                try:
                    self.send(self._build(name))
                except Exception:
                    self.counters["telemetry_errors"] += 1

    def _build(self, name: str) -> Any:
        return getattr(self, "_" + name.lower())()

    def _ftp_nak(self, msg: Any, src: tuple[int, int]) -> None:
        """Answer MAVLink FTP with NAK "unknown command": we keep no files. MAVProxy then
        falls back to the parameter protocol at once ."""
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
