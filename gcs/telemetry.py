"""What the vehicle says about itself: autopilot, armed state, flight mode, position.

Mode encodings (facts, with sources):

* PX4: ``custom_mode = (main << 16) | (sub << 24)``; main MANUAL 1, ALTCTL 2, POSCTL 3,
  AUTO 4, ACRO 5, OFFBOARD 6, STABILIZED 7; AUTO sub READY 1, TAKEOFF 2, LOITER 3,
  MISSION 4, RTL 5, LAND 6 (PX4 ``px4_custom_mode.h``; reference/mavlink-notes.md).
* ArduCopter: ``custom_mode`` is the mode number (ArduCopter ``mode.h``, enum
  ``Mode::Number``): STABILIZE 0, ACRO 1, ALT_HOLD 2, AUTO 3, GUIDED 4, LOITER 5, RTL 6,
  CIRCLE 7, LAND 9, POSHOLD 16, BRAKE 17, SMART_RTL 21.
* HEARTBEAT.base_mode bit 128 is MAV_MODE_FLAG_SAFETY_ARMED, bit 1
  MAV_MODE_FLAG_CUSTOM_MODE_ENABLED (MAVLink common).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

MAV_AUTOPILOT_ARDUPILOTMEGA = 3
MAV_AUTOPILOT_PX4 = 12
MAV_MODE_FLAG_CUSTOM_MODE_ENABLED = 1
MAV_MODE_FLAG_SAFETY_ARMED = 128

PX4_MAIN = {1: "MANUAL", 2: "ALTCTL", 3: "POSCTL", 4: "AUTO", 5: "ACRO", 6: "OFFBOARD",
            7: "STABILIZED", 8: "RATTITUDE"}
PX4_AUTO_SUB = {1: "READY", 2: "TAKEOFF", 3: "LOITER", 4: "MISSION", 5: "RTL", 6: "LAND",
                7: "RTGS", 8: "FOLLOW_TARGET", 9: "PRECLAND"}
ARDUCOPTER_MODES = {0: "STABILIZE", 1: "ACRO", 2: "ALT_HOLD", 3: "AUTO", 4: "GUIDED",
                    5: "LOITER", 6: "RTL", 7: "CIRCLE", 9: "LAND", 11: "DRIFT", 13: "SPORT",
                    15: "AUTOTUNE", 16: "POSHOLD", 17: "BRAKE", 18: "THROW", 20: "GUIDED_NOGPS",
                    21: "SMART_RTL"}


def px4_custom_mode(main: int, sub: int = 0) -> int:
    return (main << 16) | (sub << 24)


PX4_OFFBOARD = px4_custom_mode(6)
PX4_HOLD = px4_custom_mode(4, 3)
PX4_MISSION = px4_custom_mode(4, 4)
PX4_LAND = px4_custom_mode(4, 6)
PX4_RTL = px4_custom_mode(4, 5)
ARDU_GUIDED = 4
ARDU_LOITER = 5
ARDU_BRAKE = 17
ARDU_AUTO = 3
ARDU_LAND = 9


class Autopilot:
    PX4 = "px4"
    ARDUPILOT = "ardupilot"


def autopilot_name(heartbeat: Any) -> str:
    if heartbeat.autopilot == MAV_AUTOPILOT_PX4:
        return Autopilot.PX4
    if heartbeat.autopilot == MAV_AUTOPILOT_ARDUPILOTMEGA:
        return Autopilot.ARDUPILOT
    raise ValueError(f"autopilot {heartbeat.autopilot} in the heartbeat: expected PX4 (12) "
                     "or ArduPilot (3)")


def mode_name(autopilot: str, custom_mode: int) -> str:
    if autopilot == Autopilot.PX4:
        main, sub = (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF
        name = PX4_MAIN.get(main, f"MAIN{main}")
        if main == 4:
            name += "." + PX4_AUTO_SUB.get(sub, f"SUB{sub}")
        return name
    return ARDUCOPTER_MODES.get(custom_mode, f"MODE{custom_mode}")


def same_mode(autopilot: str, a: int, b: int) -> bool:
    """PX4 compares main and (for AUTO) sub mode; lower bits are unused there."""
    if autopilot == Autopilot.PX4:
        ma, mb = (a >> 16) & 0xFF, (b >> 16) & 0xFF
        if ma != mb:
            return False
        return ma != 4 or ((a >> 24) & 0xFF) == ((b >> 24) & 0xFF)
    return a == b


@dataclass(frozen=True)
class VehicleStatus:
    """Decoded HEARTBEAT of the vehicle."""

    autopilot: str
    armed: bool
    custom_mode: int
    mode: str
    system_status: int

    @classmethod
    def from_heartbeat(cls, hb: Any) -> VehicleStatus:
        ap = autopilot_name(hb)
        return cls(ap, bool(hb.base_mode & MAV_MODE_FLAG_SAFETY_ARMED), int(hb.custom_mode),
                   mode_name(ap, int(hb.custom_mode)), int(hb.system_status))


@dataclass(frozen=True)
class LocalPosition:
    """LOCAL_POSITION_NED: NED metres and m/s, vehicle boot time in ms."""

    time_boot_ms: int
    north_m: float
    east_m: float
    down_m: float
    north_m_s: float
    east_m_s: float
    down_m_s: float

    @classmethod
    def from_message(cls, m: Any) -> LocalPosition:
        return cls(int(m.time_boot_ms), float(m.x), float(m.y), float(m.z), float(m.vx),
                   float(m.vy), float(m.vz))

    @property
    def position_ned_m(self) -> tuple[float, float, float]:
        return (self.north_m, self.east_m, self.down_m)

    def is_finite(self) -> bool:
        return all(math.isfinite(v) for v in (self.north_m, self.east_m, self.down_m,
                                              self.north_m_s, self.east_m_s, self.down_m_s))

    def is_plausible(self) -> bool:
        """Finite, and inside what a local frame and a multirotor can hold
        (``plausible_ned``): a vehicle reporting 1e30 m is lying or broken."""
        return plausible_ned(self.position_ned_m, (self.north_m_s, self.east_m_s,
                                                    self.down_m_s))

    def describe(self) -> str:
        return (f"NED ({self.north_m:.4g}, {self.east_m:.4g}, {self.down_m:.4g}) m, "
                f"({self.north_m_s:.4g}, {self.east_m_s:.4g}, {self.down_m_s:.4g}) m/s")


# A local NED position further than this from its origin, or a speed above this, is not
# a measurement: no local frame spans 100 km, no multirotor flies 300 m/s.
MAX_PLAUSIBLE_POSITION_M = 1.0e5
MAX_PLAUSIBLE_SPEED_M_S = 300.0


def plausible_ned(position_ned_m: tuple[float, float, float],
                  velocity_ned_m_s: tuple[float, float, float]) -> bool:
    return (all(math.isfinite(v) and abs(v) <= MAX_PLAUSIBLE_POSITION_M for v in position_ned_m)
            and all(math.isfinite(v) and abs(v) <= MAX_PLAUSIBLE_SPEED_M_S
                    for v in velocity_ned_m_s))


# MAV_LANDED_STATE (MAVLink common): EXTENDED_SYS_STATE.landed_state.
LANDED_ON_GROUND = 1
LANDED_IN_AIR = 2


_PX4_PILOT_MAINS = {1, 2, 3, 5, 7, 8}      # MANUAL ALTCTL POSCTL ACRO STABILIZED RATTITUDE
_PX4_SAFE_AUTO_SUBS = {3, 5, 6, 7, 9}      # LOITER RTL LAND RTGS PRECLAND
_ARDU_PILOT = {0, 1, 2, 11, 13, 16}        # STABILIZE ACRO ALT_HOLD DRIFT SPORT POSHOLD
_ARDU_SAFE = {5, 6, 9, 17, 21}             # LOITER RTL LAND BRAKE SMART_RTL


def pilot_or_safety_mode(autopilot: str, custom_mode: int) -> bool:
    """A mode a ground station must not override after an abort: the pilot took over
    (a manual mode), or the autopilot is already holding, landing or returning (its own
    failsafe, or someone's deliberate choice)."""
    if autopilot == Autopilot.PX4:
        main, sub = (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF
        return main in _PX4_PILOT_MAINS or (main == 4 and sub in _PX4_SAFE_AUTO_SUBS)
    return custom_mode in _ARDU_PILOT or custom_mode in _ARDU_SAFE
