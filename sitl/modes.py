"""Flight modes: one internal set, two dialects on the wire (PX4 and ArduCopter).

The wire numbers (PX4's packed main/sub modes, ArduCopter's mode numbers) are
mavio.protocol's; this module says which of them the SITL flies and how it maps a
requested mode onto its own set.
"""

from __future__ import annotations

import enum

from mavio.protocol import (
    PX4_SUB_MODE_NONE,
    CopterMode,
    Px4AutoMode,
    Px4MainMode,
    Px4Mode,
    px4_main_sub,
)


class Mode(enum.Enum):
    POSCTL = "POSCTL"      # hold where you are (no sticks in a SITL)
    HOLD = "HOLD"          # AUTO.LOITER / LOITER
    OFFBOARD = "OFFBOARD"  # OFFBOARD / GUIDED
    TAKEOFF = "TAKEOFF"
    LAND = "LAND"
    RTL = "RTL"
    MISSION = "MISSION"


PX4_MODES = {
    Mode.POSCTL: Px4Mode.POSCTL,
    Mode.HOLD: Px4Mode.HOLD,
    Mode.OFFBOARD: Px4Mode.OFFBOARD,
    Mode.TAKEOFF: Px4Mode.TAKEOFF,
    Mode.LAND: Px4Mode.LAND,
    Mode.RTL: Px4Mode.RTL,
    Mode.MISSION: Px4Mode.MISSION,
}

ARDUCOPTER_MODES = {
    Mode.POSCTL: CopterMode.POSHOLD,
    Mode.HOLD: CopterMode.LOITER,
    Mode.OFFBOARD: CopterMode.GUIDED,
    Mode.TAKEOFF: CopterMode.GUIDED,  # ArduCopter takes off in GUIDED
    Mode.LAND: CopterMode.LAND,
    Mode.RTL: CopterMode.RTL,
    Mode.MISSION: CopterMode.AUTO,
}

# Modes a ground station may ask for, by the number it sends.
_PX4_MAIN: dict[int, Mode] = {Px4MainMode.MANUAL: Mode.POSCTL, Px4MainMode.ALTCTL: Mode.POSCTL,
             Px4MainMode.POSCTL: Mode.POSCTL, Px4MainMode.OFFBOARD: Mode.OFFBOARD,
             Px4MainMode.STABILIZED: Mode.POSCTL}
_PX4_AUTO_SUB: dict[int, Mode] = {PX4_SUB_MODE_NONE: Mode.HOLD, Px4AutoMode.READY: Mode.HOLD,
                 Px4AutoMode.TAKEOFF: Mode.TAKEOFF, Px4AutoMode.LOITER: Mode.HOLD,
                 Px4AutoMode.MISSION: Mode.MISSION, Px4AutoMode.RTL: Mode.RTL,
                 Px4AutoMode.LAND: Mode.LAND}
_ARDUCOPTER: dict[int, Mode] = {CopterMode.STABILIZE: Mode.POSCTL, CopterMode.ALT_HOLD: Mode.POSCTL,
               CopterMode.AUTO: Mode.MISSION, CopterMode.GUIDED: Mode.OFFBOARD,
               CopterMode.LOITER: Mode.HOLD, CopterMode.RTL: Mode.RTL,
               CopterMode.LAND: Mode.LAND, CopterMode.POSHOLD: Mode.POSCTL,
               CopterMode.BRAKE: Mode.HOLD}


def custom_mode(mode: Mode, ardupilot: bool) -> int:
    return int((ARDUCOPTER_MODES if ardupilot else PX4_MODES)[mode])


def requested_mode(main: float, sub: float, ardupilot: bool) -> Mode | None:
    """The mode a DO_SET_MODE (param2, param3) asks for, or None if not one we fly."""
    if ardupilot:
        return _ARDUCOPTER.get(int(main))
    if int(main) == Px4MainMode.AUTO:
        return _PX4_AUTO_SUB.get(int(sub))
    return _PX4_MAIN.get(int(main))


def requested_custom_mode(custom: int, ardupilot: bool) -> Mode | None:
    """The mode a SET_MODE's (or a heartbeat's) custom_mode names, or None."""
    if ardupilot:
        return _ARDUCOPTER.get(custom)
    return requested_mode(*px4_main_sub(custom), False)
