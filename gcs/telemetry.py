"""What the vehicle says about itself: autopilot, armed state, flight mode, position.

The numbers (PX4 and ArduCopter custom modes, HEARTBEAT flags, landed states) are
mavio.protocol's; this module decodes them into what the flight procedure asks.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from mavio.protocol import (
    CopterMode,
    MavAutopilot,
    MavModeFlag,
    Px4AutoMode,
    Px4MainMode,
    copter_mode_name,
    px4_main_sub,
    px4_mode_name,
    px4_same_mode,
)


class Autopilot:
    PX4 = "px4"
    ARDUPILOT = "ardupilot"


def autopilot_name(heartbeat: Any) -> str:
    if heartbeat.autopilot == MavAutopilot.PX4:
        return Autopilot.PX4
    if heartbeat.autopilot == MavAutopilot.ARDUPILOTMEGA:
        return Autopilot.ARDUPILOT
    raise ValueError(f"autopilot {heartbeat.autopilot} in the heartbeat: expected PX4 "
                     f"({int(MavAutopilot.PX4)}) or ArduPilot ({int(MavAutopilot.ARDUPILOTMEGA)})")


def mode_name(autopilot: str, custom_mode: int) -> str:
    if autopilot == Autopilot.PX4:
        return px4_mode_name(custom_mode)
    return copter_mode_name(custom_mode)


def same_mode(autopilot: str, a: int, b: int) -> bool:
    """PX4 compares main and (for AUTO) sub mode; lower bits are unused there."""
    if autopilot == Autopilot.PX4:
        return px4_same_mode(a, b)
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
        return cls(ap, bool(hb.base_mode & MavModeFlag.SAFETY_ARMED), int(hb.custom_mode),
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


_PX4_PILOT_MAINS = {Px4MainMode.MANUAL, Px4MainMode.ALTCTL, Px4MainMode.POSCTL,
                    Px4MainMode.ACRO, Px4MainMode.STABILIZED, Px4MainMode.RATTITUDE}
_PX4_SAFE_AUTO_SUBS = {Px4AutoMode.LOITER, Px4AutoMode.RTL, Px4AutoMode.LAND, Px4AutoMode.RTGS,
                       Px4AutoMode.PRECLAND}
_ARDU_PILOT = {CopterMode.STABILIZE, CopterMode.ACRO, CopterMode.ALT_HOLD, CopterMode.DRIFT,
               CopterMode.SPORT, CopterMode.POSHOLD}
_ARDU_SAFE = {CopterMode.LOITER, CopterMode.RTL, CopterMode.LAND, CopterMode.BRAKE,
              CopterMode.SMART_RTL}


def pilot_or_safety_mode(autopilot: str, custom_mode: int) -> bool:
    """A mode a ground station must not override after an abort: the pilot took over
    (a manual mode), or the autopilot is already holding, landing or returning (its own
    failsafe, or someone's deliberate choice)."""
    if autopilot == Autopilot.PX4:
        main, sub = px4_main_sub(custom_mode)
        return main in _PX4_PILOT_MAINS or (main == Px4MainMode.AUTO
                                            and sub in _PX4_SAFE_AUTO_SUBS)
    return custom_mode in _ARDU_PILOT or custom_mode in _ARDU_SAFE
