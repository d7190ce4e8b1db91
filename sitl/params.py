"""The vehicle's parameters: names, defaults, types, what they mean.

PX4 names for the PX4 face, ArduCopter names for the ArduPilot face (defaults are the
autopilots' own unless marked "SITL"; meanings from the PX4 and ArduPilot parameter
references). Ranges are the autopilots' own metadata (PX4's @min/@max in its
*_params.c, ArduPilot's Range) unless marked "SITL range"; a PARAM_SET outside its
range, or not finite, is refused with a STATUSTEXT and the old value echoed in
PARAM_VALUE (PX4 answers every PARAM_SET with the value it now holds). PX4's firmware
itself does not enforce its metadata; where a value inside it would disable what it
configures, the SITL refuses it too and says so (COM_OF_LOSS_T = 0).
Parameter values travel in PARAM_VALUE's float field: PX4 packs INT32
values bytewise into it (MAVSDK expects this from PX4: MAV_PROTOCOL_CAPABILITY_PARAM_
ENCODE_BYTEWISE), ArduPilot casts them to float (PARAM_ENCODE_C_CAST).
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass

from mavio.protocol import MavParamType

REAL32 = MavParamType.REAL32
INT32 = MavParamType.INT32


@dataclass(frozen=True)
class ParamSpec:
    name: str
    default: float
    type: int
    minimum: float
    maximum: float
    doc: str


PX4_PARAMS = (
    # PX4: @min 0 @max 60 @increment 0.01. At 0 PX4 never finds a setpoint recent
    # (offboardCheck.cpp: now < timestamp + COM_OF_LOSS_T), so OFFBOARD is denied for
    # good: refused here below one increment.
    ParamSpec("COM_OF_LOSS_T", 1.0, REAL32, 0.01, 60.0,
              "s without offboard setpoints before the offboard-loss failsafe"),
    ParamSpec("COM_OBL_RC_ACT", 5, INT32, 0, 7,
              "offboard-loss action: 0 position, 1 altitude, 2 manual (all: hold here), "
              "3 return, 4 land, 5 hold, 6 terminate, 7 disarm (SITL default 5: hold)"),
    ParamSpec("COM_DISARM_LAND", 2.0, REAL32, -1.0, 20.0,
              "s on the ground after landing before auto-disarm (<= 0: never; SITL range)"),
    ParamSpec("MIS_TAKEOFF_ALT", 2.5, REAL32, 0.0, 100.0,
              "takeoff altitude above home, m (PX4 @min 0; maximum: SITL range)"),
    ParamSpec("NAV_ACC_RAD", 0.5, REAL32, 0.05, 200.0,
              "waypoint acceptance radius, m (SITL default; PX4's is 10)"),
    ParamSpec("MPC_XY_CRUISE", 5.0, REAL32, 3.0, 20.0, "cruise speed in auto modes, m/s"),
    ParamSpec("MPC_Z_V_AUTO_UP", 2.0, REAL32, 0.5, 8.0, "climb speed in auto modes, m/s"),
    ParamSpec("MPC_Z_V_AUTO_DN", 1.5, REAL32, 0.5, 4.0, "descent speed in auto modes, m/s"),
    ParamSpec("MPC_ACC_HOR", 3.0, REAL32, 2.0, 15.0, "horizontal acceleration, auto, m/s^2"),
    ParamSpec("MPC_LAND_SPEED", 0.7, REAL32, 0.6, 3.0,
              "landing descent speed, m/s (PX4 @min 0.6; maximum: SITL range)"),
    ParamSpec("RTL_RETURN_ALT", 10.0, REAL32, 0.0, 150.0,
              "return altitude above home, m (SITL default; PX4's is 60)"),
    ParamSpec("MAV_SYS_ID", 1, INT32, 1, 250, "system id (takes effect on restart)"),
)

ARDUPILOT_PARAMS = (
    ParamSpec("GUID_TIMEOUT", 3.0, REAL32, 0.1, 5.0,
              "s without a velocity/acceleration target in GUIDED before the vehicle stops"),
    ParamSpec("FS_GCS_ENABLE", 0, INT32, 0, 5, "GCS failsafe (not simulated)"),
    ParamSpec("DISARM_DELAY", 2, INT32, 0, 127, "s on the ground after landing before disarm"),
    ParamSpec("PILOT_TKOFF_ALT", 250.0, REAL32, 0.0, 1000.0, "takeoff altitude, cm"),
    ParamSpec("WPNAV_SPEED", 500.0, REAL32, 20.0, 2000.0, "waypoint speed, cm/s"),
    ParamSpec("WPNAV_SPEED_UP", 250.0, REAL32, 10.0, 1000.0, "climb speed, cm/s"),
    ParamSpec("WPNAV_SPEED_DN", 150.0, REAL32, 10.0, 500.0, "descent speed, cm/s"),
    ParamSpec("WPNAV_ACCEL", 250.0, REAL32, 50.0, 500.0, "horizontal acceleration, cm/s^2"),
    ParamSpec("WPNAV_RADIUS", 50.0, REAL32, 5.0, 1000.0,
              "waypoint radius, cm (SITL default; ArduCopter's is 200)"),
    ParamSpec("LAND_SPEED", 70.0, REAL32, 30.0, 200.0, "final landing speed, cm/s"),
    ParamSpec("RTL_ALT", 1000.0, REAL32, 200.0, 8000.0, "return altitude, cm"),
    ParamSpec("SYSID_THISMAV", 1, INT32, 1, 255, "system id (takes effect on restart)"),
)


class ParamStore:
    """Values by name, in a fixed order (PARAM_VALUE's param_index)."""

    def __init__(self, specs: tuple[ParamSpec, ...], bytewise_ints: bool) -> None:
        self.specs = specs
        self.bytewise_ints = bytewise_ints
        self._index = {s.name: i for i, s in enumerate(specs)}
        self.values = {s.name: float(s.default) for s in specs}

    def __getitem__(self, name: str) -> float:
        return self.values[name]

    def __len__(self) -> int:
        return len(self.specs)

    def spec(self, name: str) -> ParamSpec | None:
        i = self._index.get(name)
        return None if i is None else self.specs[i]

    def index(self, name: str) -> int:
        return self._index[name]

    def encode(self, name: str) -> float:
        """The float that carries ``name``'s value in PARAM_VALUE."""
        spec = self.specs[self._index[name]]
        value = self.values[name]
        if spec.type == INT32 and self.bytewise_ints:
            return float(struct.unpack("<f", struct.pack("<i", int(value)))[0])
        return value

    def decode(self, name: str, wire: float, wire_type: int) -> float:
        spec = self.specs[self._index[name]]
        if spec.type == INT32 and self.bytewise_ints and wire_type in (INT32, 5, 4, 3, 2, 1):
            return float(struct.unpack("<i", struct.pack("<f", wire))[0])
        return float(wire)

    def set(self, name: str, value: float) -> str | None:
        """Set ``name``; returns None, or a one-line reason the value was refused."""
        spec = self.spec(name)
        if spec is None:
            return f"no parameter {name}"
        if not math.isfinite(value):
            return f"{name}: expected a finite number, got {value}"
        if not spec.minimum <= value <= spec.maximum:
            return f"{name}: expected {spec.minimum:g}..{spec.maximum:g}, got {value:g}"
        self.values[name] = float(round(value)) if spec.type == INT32 else float(value)
        return None
