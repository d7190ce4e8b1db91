"""Flight modes: one internal set, two dialects on the wire (PX4 and ArduCopter).

PX4 custom_mode = (main << 16) | (sub << 24); main MANUAL 1, ALTCTL 2, POSCTL 3, AUTO 4,
ACRO 5, OFFBOARD 6, STABILIZED 7; AUTO sub READY 1, TAKEOFF 2, LOITER 3, MISSION 4,
RTL 5, LAND 6 (PX4 px4_custom_mode.h; shared/reference/mavlink-notes.md).
ArduCopter custom_mode is the mode number: STABILIZE 0, ALT_HOLD 2, AUTO 3, GUIDED 4,
LOITER 5, RTL 6, LAND 9, POSHOLD 16, BRAKE 17 (ArduCopter mode.h).
"""

from __future__ import annotations

import enum


class Mode(enum.Enum):
    POSCTL = "POSCTL"      # hold where you are (no sticks in a SITL)
    HOLD = "HOLD"          # AUTO.LOITER / LOITER
    OFFBOARD = "OFFBOARD"  # OFFBOARD / GUIDED
    TAKEOFF = "TAKEOFF"
    LAND = "LAND"
    RTL = "RTL"
    MISSION = "MISSION"


PX4_MODES = {
    Mode.POSCTL: 3 << 16,
    Mode.HOLD: (4 << 16) | (3 << 24),
    Mode.OFFBOARD: 6 << 16,
    Mode.TAKEOFF: (4 << 16) | (2 << 24),
    Mode.LAND: (4 << 16) | (6 << 24),
    Mode.RTL: (4 << 16) | (5 << 24),
    Mode.MISSION: (4 << 16) | (4 << 24),
}

ARDUCOPTER_MODES = {
    Mode.POSCTL: 16,   # POSHOLD
    Mode.HOLD: 5,      # LOITER
    Mode.OFFBOARD: 4,  # GUIDED
    Mode.TAKEOFF: 4,   # ArduCopter takes off in GUIDED
    Mode.LAND: 9,
    Mode.RTL: 6,
    Mode.MISSION: 3,   # AUTO
}

# Modes a ground station may ask for, by the number it sends.
_PX4_MAIN = {1: Mode.POSCTL, 2: Mode.POSCTL, 3: Mode.POSCTL, 6: Mode.OFFBOARD,
             7: Mode.POSCTL}
_PX4_AUTO_SUB = {0: Mode.HOLD, 1: Mode.HOLD, 2: Mode.TAKEOFF, 3: Mode.HOLD, 4: Mode.MISSION,
                 5: Mode.RTL, 6: Mode.LAND}
_ARDUCOPTER = {0: Mode.POSCTL, 2: Mode.POSCTL, 3: Mode.MISSION, 4: Mode.OFFBOARD,
               5: Mode.HOLD, 6: Mode.RTL, 9: Mode.LAND, 16: Mode.POSCTL, 17: Mode.HOLD}


def custom_mode(mode: Mode, ardupilot: bool) -> int:
    return (ARDUCOPTER_MODES if ardupilot else PX4_MODES)[mode]


def requested_mode(main: float, sub: float, ardupilot: bool) -> Mode | None:
    """The mode a DO_SET_MODE (param2, param3) asks for, or None if not one we fly."""
    if ardupilot:
        return _ARDUCOPTER.get(int(main))
    if int(main) == 4:
        return _PX4_AUTO_SUB.get(int(sub))
    return _PX4_MAIN.get(int(main))


def mode_from_custom(custom: int, ardupilot: bool) -> Mode | None:
    """Decode a heartbeat's custom_mode (used by tests and tools)."""
    if ardupilot:
        return _ARDUCOPTER.get(custom)
    return requested_mode((custom >> 16) & 0xFF, (custom >> 24) & 0xFF, False)
