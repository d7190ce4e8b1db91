"""Telemetry: what the vehicle says about itself, encoded from a frozen snapshot of it.

``VehicleSnapshot`` is the vehicle's state at one instant as telemetry tells it (the
positions as the controller measures them, GPS-like noise included; attitude as it is;
the autopilot's mode and mission); ``TelemetryEncoder`` turns one into each message and
reads nothing else. ``Telemetry`` keeps the schedule: a rate per message (vehicle time),
changed by SET_MESSAGE_INTERVAL, one snapshot per tick for every message then due.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from mavio.protocol import (
    ARDUCOPTER_BASE_MODE,
    GpsFixType,
    MavAutopilot,
    MavLandedState,
    MavModeFlag,
    MavProtocolCapability,
    MavResult,
    MavState,
    MavSysStatusSensor,
    MavVtolState,
    MissionState,
    message_id,
)
from sitl.guidance import finite, ned_to_global
from sitl.modes import Mode, custom_mode

# Message: default rate (Hz, vehicle time).
DEFAULT_RATES_HZ = {
    "HEARTBEAT": 1.0, "SYS_STATUS": 1.0, "ATTITUDE": 50.0, "LOCAL_POSITION_NED": 50.0,
    "GLOBAL_POSITION_INT": 10.0, "GPS_RAW_INT": 5.0, "EXTENDED_SYS_STATE": 5.0,
    "HOME_POSITION": 0.5, "VFR_HUD": 4.0, "MISSION_CURRENT": 1.0,
    "ATTITUDE_QUATERNION": 10.0,
}
# The messages SET_MESSAGE_INTERVAL and REQUEST_MESSAGE can ask for, by message id.
NAMES_BY_ID = {message_id(name): name for name in (*DEFAULT_RATES_HZ, "AUTOPILOT_VERSION")}
MAX_RATE_HZ = 250.0
_S = MavSysStatusSensor
# Sensors reported present, enabled and healthy in SYS_STATUS: gyro, accel, mag, baro,
# GPS, motor outputs, geofence (MAVProxy reports a breach without it), AHRS,
# pre-arm checks passed.
SENSORS = (_S.GYRO_3D | _S.ACCEL_3D | _S.MAG_3D | _S.ABSOLUTE_PRESSURE | _S.GPS
           | _S.MOTOR_OUTPUTS | _S.GEOFENCE | _S.AHRS | _S.PREARM_CHECK)
_C = MavProtocolCapability
CAPABILITIES = _C.MISSION_INT | _C.COMMAND_INT | _C.SET_POSITION_TARGET_LOCAL_NED | _C.MAVLINK2
SATELLITES = 11  # what the paper's flight test saw
FIRMWARE_VERSION = 0x01080000


@dataclass(frozen=True, slots=True)
class VehicleSnapshot:
    """The vehicle as its telemetry tells it at ``time_s`` (vehicle s). NED metres, m/s,
    rad; ``measured_*`` as the controller sees them (noise included), the rest as is."""

    time_s: float
    system_id: int
    ardupilot: bool
    mav_type: int
    mode: Mode
    armed: bool
    on_ground: bool          # disarmed, or idling on the ground armed
    descending: bool         # landing, or at the end of a return or a mission
    measured_position_ned_m: np.ndarray
    measured_velocity_ned_m_s: np.ndarray
    velocity_ned_m_s: np.ndarray
    euler_rad: tuple[float, float, float]
    body_rates_rad_s: tuple[float, float, float]
    altitude_m: float        # above the local origin
    throttle: float          # mean control, 0..1
    home_ned_m: np.ndarray
    home_lat_deg: float
    home_lon_deg: float
    home_alt_m: float
    mission_items: int
    mission_seq: int
    mission_done: bool

    @property
    def time_boot_ms(self) -> int:
        return round(self.time_s * 1000.0) & 0xFFFFFFFF


class TelemetryEncoder:
    """Each message ``NAME`` of a snapshot: ``encode("NAME", snapshot)``."""

    def __init__(self, mav: Any) -> None:
        self.mav = mav

    def encode(self, name: str, s: VehicleSnapshot) -> Any:
        return getattr(self, "_" + name.lower())(s)

    def _heartbeat(self, s: VehicleSnapshot) -> Any:
        base = MavModeFlag.CUSTOM_MODE_ENABLED
        if s.armed:
            base |= MavModeFlag.SAFETY_ARMED
        if s.ardupilot:
            base |= ARDUCOPTER_BASE_MODE
        return self.mav.heartbeat_encode(
            s.mav_type, MavAutopilot.ARDUPILOTMEGA if s.ardupilot else MavAutopilot.PX4, base,
            custom_mode(s.mode, s.ardupilot), MavState.ACTIVE if s.armed else MavState.STANDBY)

    def _sys_status(self, s: VehicleSnapshot) -> Any:
        return self.mav.sys_status_encode(SENSORS, SENSORS, SENSORS, 200, 16000, -1, 95, 0, 0,
                                          0, 0, 0, 0)

    def _attitude(self, s: VehicleSnapshot) -> Any:
        return self.mav.attitude_encode(s.time_boot_ms, *s.euler_rad, *s.body_rates_rad_s)

    def _attitude_quaternion(self, s: VehicleSnapshot) -> Any:
        phi, theta, psi = s.euler_rad
        cr, sr = math.cos(phi / 2), math.sin(phi / 2)
        cp, sp = math.cos(theta / 2), math.sin(theta / 2)
        cy, sy = math.cos(psi / 2), math.sin(psi / 2)
        return self.mav.attitude_quaternion_encode(
            s.time_boot_ms, cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy, *s.body_rates_rad_s)

    def _local_position_ned(self, s: VehicleSnapshot) -> Any:
        return self.mav.local_position_ned_encode(s.time_boot_ms, *s.measured_position_ned_m,
                                                  *s.measured_velocity_ned_m_s)

    def _global(self, s: VehicleSnapshot) -> tuple[float, float, float]:
        pos = s.measured_position_ned_m
        return ned_to_global(pos[0], pos[1], pos[2], s.home_lat_deg, s.home_lon_deg,
                             s.home_alt_m)

    def _global_position_int(self, s: VehicleSnapshot) -> Any:
        lat, lon, alt = self._global(s)
        heading = math.degrees(s.euler_rad[2]) % 360.0
        rel = -(s.measured_position_ned_m[2] - s.home_ned_m[2])
        return self.mav.global_position_int_encode(
            s.time_boot_ms, round(lat * 1e7), round(lon * 1e7), round(alt * 1000),
            round(rel * 1000),
            *(int(np.clip(round(x * 100), -32000, 32000)) for x in s.measured_velocity_ned_m_s),
            round(heading * 100) % 36000)

    def _gps_raw_int(self, s: VehicleSnapshot) -> Any:
        lat, lon, alt = self._global(s)
        vel = s.measured_velocity_ned_m_s
        speed = math.hypot(vel[0], vel[1])
        course = math.degrees(math.atan2(vel[1], vel[0])) % 360.0
        return self.mav.gps_raw_int_encode(
            int(s.time_s * 1e6), GpsFixType.FIX_3D, round(lat * 1e7), round(lon * 1e7),
            round(alt * 1000), 80, 120, min(int(speed * 100), 65534),
            round(course * 100) % 36000, SATELLITES)

    def _extended_sys_state(self, s: VehicleSnapshot) -> Any:
        if s.on_ground:
            landed = MavLandedState.ON_GROUND
        elif s.mode == Mode.TAKEOFF:
            landed = MavLandedState.TAKEOFF
        elif s.descending:
            landed = MavLandedState.LANDING
        else:
            landed = MavLandedState.IN_AIR
        return self.mav.extended_sys_state_encode(MavVtolState.UNDEFINED, landed)

    def _home_position(self, s: VehicleSnapshot) -> Any:
        h = s.home_ned_m
        lat, lon, alt = ned_to_global(float(h[0]), float(h[1]), float(h[2]), s.home_lat_deg,
                                      s.home_lon_deg, s.home_alt_m)
        return self.mav.home_position_encode(
            round(lat * 1e7), round(lon * 1e7), round(alt * 1000), *h, [1.0, 0.0, 0.0, 0.0],
            0.0, 0.0, 0.0, int(s.time_s * 1e6))

    def _vfr_hud(self, s: VehicleSnapshot) -> Any:
        vel = s.velocity_ned_m_s
        speed = float(math.hypot(vel[0], vel[1]))
        heading = round(math.degrees(s.euler_rad[2])) % 360
        throttle = int(np.clip(s.throttle * 100, 0, 100))
        return self.mav.vfr_hud_encode(speed, speed, heading, throttle, s.altitude_m, -vel[2])

    def _mission_current(self, s: VehicleSnapshot) -> Any:
        n = s.mission_items
        state = MissionState.COMPLETE if s.mission_done else (
            MissionState.ACTIVE if s.mode == Mode.MISSION else
            MissionState.NOT_STARTED if n else MissionState.NO_MISSION)
        return self.mav.mission_current_encode(min(s.mission_seq, max(n - 1, 0)), n, state, 0)

    def _autopilot_version(self, s: VehicleSnapshot) -> Any:
        caps = CAPABILITIES | (_C.PARAM_ENCODE_C_CAST if s.ardupilot
                               else _C.PARAM_ENCODE_BYTEWISE)
        return self.mav.autopilot_version_encode(
            caps, FIRMWARE_VERSION, 0, 0, 0, b"\0" * 8, b"\0" * 8, b"\0" * 8, 0, 0,
            s.system_id, b"\0" * 18)


class Telemetry:
    """The schedule: each message at its rate (vehicle time), built from one snapshot per
    tick; an encoding failure costs that message only (counted), never the others."""

    def __init__(self, mav: Any, snapshot: Callable[[], VehicleSnapshot],
                 send: Callable[[Any], None], counters: dict[str, int]) -> None:
        self.encoder = TelemetryEncoder(mav)
        self._snapshot, self._send, self._counters = snapshot, send, counters
        self.rates_hz = dict(DEFAULT_RATES_HZ)
        self._next_due = dict.fromkeys(self.rates_hz, 0.0)

    def build(self, name: str) -> Any:
        return self.encoder.encode(name, self._snapshot())

    def soon(self, name: str, at_s: float) -> None:
        """Send ``name`` again at ``at_s`` (a second heartbeat after a mode change)."""
        self._next_due[name] = at_s

    def set_interval(self, msg_id: float, interval_us: float) -> int:
        """SET_MESSAGE_INTERVAL: -1 stops a message, 0 restores its default rate."""
        if not finite(msg_id, interval_us):
            return MavResult.DENIED
        name = NAMES_BY_ID.get(int(msg_id))
        if name is None:
            return MavResult.ACCEPTED if interval_us == -1 else MavResult.UNSUPPORTED
        if interval_us < 0:
            self.rates_hz[name] = 0.0
        elif interval_us == 0:
            self.rates_hz[name] = DEFAULT_RATES_HZ.get(name, 0.0)
        else:
            self.rates_hz[name] = min(1e6 / interval_us, MAX_RATE_HZ)
        if name == "HEARTBEAT" and self.rates_hz[name] < 0.5:
            self.rates_hz[name] = 1.0  # the heartbeat never stops
        self._next_due[name] = self._snapshot().time_s
        return MavResult.ACCEPTED

    def tick(self, now: float) -> None:
        snapshot: VehicleSnapshot | None = None
        for name, rate in self.rates_hz.items():
            if rate <= 0 or now < self._next_due[name] - 1e-9:
                continue
            self._next_due[name] = max(self._next_due[name] + 1.0 / rate, now)
            try:
                snapshot = snapshot or self._snapshot()
                self._send(self.encoder.encode(name, snapshot))
            except Exception:  # one message that cannot be encoded must not stop the rest
                self._counters["telemetry_errors"] += 1
