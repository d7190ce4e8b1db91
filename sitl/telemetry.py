"""Telemetry: the messages the vehicle sends about itself, built from its state.

A mixin of ``Autopilot`` (sitl/autopilot.py), which owns the schedule (rates per message
in vehicle time, SET_MESSAGE_INTERVAL, REQUEST_MESSAGE); each ``_name`` method here builds
the message ``NAME``. Position and velocity go out as the controller sees them (with the
GPS-like noise when it is on), attitude as it is.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np

from mavio.protocol import (
    ARDUCOPTER_BASE_MODE,
    GpsFixType,
    MavAutopilot,
    MavLandedState,
    MavModeFlag,
    MavProtocolCapability,
    MavState,
    MavSysStatusSensor,
    MavVtolState,
    MissionState,
)
from sitl.guidance import ned_to_global
from sitl.modes import Mode, custom_mode

if TYPE_CHECKING:
    from sitl.autopilot import AutopilotConfig
    from sitl.mission import MissionProtocol
    from sitl.vehicles import SimVehicle

_S = MavSysStatusSensor
# Sensors reported present, enabled and healthy in SYS_STATUS: gyro, accel, mag, baro,
# GPS, motor outputs, geofence (MAVProxy reports a breach without it), AHRS,
# pre-arm checks passed.
SENSORS = (_S.GYRO_3D | _S.ACCEL_3D | _S.MAG_3D | _S.ABSOLUTE_PRESSURE | _S.GPS
           | _S.MOTOR_OUTPUTS | _S.GEOFENCE | _S.AHRS | _S.PREARM_CHECK)
_C = MavProtocolCapability
CAPABILITIES = _C.MISSION_INT | _C.COMMAND_INT | _C.SET_POSITION_TARGET_LOCAL_NED | _C.MAVLINK2


class Telemetry:
    vehicle: SimVehicle
    config: AutopilotConfig
    mav: Any
    mode: Mode
    armed: bool
    idle_on_ground: bool
    shaper: Any
    home_ned: np.ndarray
    mission: MissionProtocol
    mission_seq: int
    mission_done: bool

    @property
    def time_boot_ms(self) -> int:
        return round(self.vehicle.time_s * 1000.0) & 0xFFFFFFFF

    def _heartbeat(self) -> Any:
        base = MavModeFlag.CUSTOM_MODE_ENABLED
        if self.armed:
            base |= MavModeFlag.SAFETY_ARMED
        if self.config.ardupilot:
            base |= ARDUCOPTER_BASE_MODE
        return self.mav.heartbeat_encode(
            self.vehicle.spec.mav_type,
            MavAutopilot.ARDUPILOTMEGA if self.config.ardupilot else MavAutopilot.PX4,
            base, custom_mode(self.mode, self.config.ardupilot),
            MavState.ACTIVE if self.armed else MavState.STANDBY)

    def _sys_status(self) -> Any:
        return self.mav.sys_status_encode(SENSORS, SENSORS, SENSORS, 200, 16000, -1, 95, 0, 0,
                                          0, 0, 0, 0)

    def _attitude(self) -> Any:
        phi, theta, psi = self.vehicle.euler_rad()
        p, q, r = self.vehicle.body_rates_rad_s()
        return self.mav.attitude_encode(self.time_boot_ms, phi, theta, psi, p, q, r)

    def _attitude_quaternion(self) -> Any:
        phi, theta, psi = self.vehicle.euler_rad()
        p, q, r = self.vehicle.body_rates_rad_s()
        cr, sr = math.cos(phi / 2), math.sin(phi / 2)
        cp, sp = math.cos(theta / 2), math.sin(theta / 2)
        cy, sy = math.cos(psi / 2), math.sin(psi / 2)
        return self.mav.attitude_quaternion_encode(
            self.time_boot_ms, cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy, p, q, r)

    def _measured(self) -> tuple[np.ndarray, np.ndarray]:
        noise = self.vehicle.noise
        return (self.vehicle.position_ned_m() + noise[0:3],
                self.vehicle.velocity_ned_m_s() + noise[3:6])

    def _local_position_ned(self) -> Any:
        pos, vel = self._measured()
        return self.mav.local_position_ned_encode(self.time_boot_ms, *pos, *vel)

    def _global(self) -> tuple[float, float, float]:
        pos, _ = self._measured()
        c = self.config
        return ned_to_global(pos[0], pos[1], pos[2], c.home_lat_deg, c.home_lon_deg,
                             c.home_alt_m)

    def _global_position_int(self) -> Any:
        lat, lon, alt = self._global()
        _, vel = self._measured()
        heading = math.degrees(self.vehicle.euler_rad()[2]) % 360.0
        rel = -(self._measured()[0][2] - self.home_ned[2])
        return self.mav.global_position_int_encode(
            self.time_boot_ms, round(lat * 1e7), round(lon * 1e7), round(alt * 1000),
            round(rel * 1000), *(int(np.clip(round(x * 100), -32000, 32000)) for x in vel),
            round(heading * 100) % 36000)

    def _gps_raw_int(self) -> Any:
        lat, lon, alt = self._global()
        _, vel = self._measured()
        speed = math.hypot(vel[0], vel[1])
        course = math.degrees(math.atan2(vel[1], vel[0])) % 360.0
        return self.mav.gps_raw_int_encode(
            int(self.vehicle.time_s * 1e6), GpsFixType.FIX_3D, round(lat * 1e7), round(lon * 1e7),
            round(alt * 1000), 80, 120, min(int(speed * 100), 65534),
            round(course * 100) % 36000, 11)  # the flight test saw 11 satellites (seed)

    def _extended_sys_state(self) -> Any:
        if not self.armed or self.idle_on_ground:
            landed = MavLandedState.ON_GROUND
        elif self.mode == Mode.TAKEOFF:
            landed = MavLandedState.TAKEOFF
        elif self.mode == Mode.LAND or (self.mode in (Mode.RTL, Mode.MISSION)
                                        and self.shaper is None):
            landed = MavLandedState.LANDING
        else:
            landed = MavLandedState.IN_AIR
        return self.mav.extended_sys_state_encode(MavVtolState.UNDEFINED, landed)

    def _home_position(self) -> Any:
        c = self.config
        h = self.home_ned
        lat, lon, alt = ned_to_global(float(h[0]), float(h[1]), float(h[2]), c.home_lat_deg,
                                      c.home_lon_deg, c.home_alt_m)
        return self.mav.home_position_encode(
            round(lat * 1e7), round(lon * 1e7), round(alt * 1000), *self.home_ned,
            [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, int(self.vehicle.time_s * 1e6))

    def _vfr_hud(self) -> Any:
        vel = self.vehicle.velocity_ned_m_s()
        speed = float(math.hypot(vel[0], vel[1]))
        heading = round(math.degrees(self.vehicle.euler_rad()[2])) % 360
        throttle = int(np.clip(np.mean(self.vehicle.control) * 100, 0, 100))
        return self.mav.vfr_hud_encode(speed, speed, heading, throttle,
                                       -self.vehicle.state[2], -vel[2])

    def _mission_current(self) -> Any:
        n = len(self.mission.items)
        state = MissionState.COMPLETE if self.mission_done else (
            MissionState.ACTIVE if self.mode == Mode.MISSION else
            MissionState.NOT_STARTED if n else MissionState.NO_MISSION)
        return self.mav.mission_current_encode(min(self.mission_seq, max(n - 1, 0)), n, state,
                                               0)

    def _autopilot_version(self) -> Any:
        caps = CAPABILITIES | (_C.PARAM_ENCODE_C_CAST if self.config.ardupilot
                               else _C.PARAM_ENCODE_BYTEWISE)
        return self.mav.autopilot_version_encode(
            caps, 0x01080000, 0, 0, 0, b"\0" * 8, b"\0" * 8, b"\0" * 8, 0, 0,
            self.config.system_id, b"\0" * 18)

