"""What the hostile vehicle (mavio/hostile.py) does wrong, and when: its script."""

from __future__ import annotations

import enum
from dataclasses import dataclass


class Phase(enum.IntEnum):
    """How far a flight has come, as the vehicle sees it (ordered)."""

    BOOT = 0        # before any ground station was heard
    CONNECTED = 1   # a ground station's heartbeat arrived
    ARMED = 2
    OFFBOARD = 3    # in OFFBOARD (or AUTO.MISSION)
    STREAMING = 4   # a moving setpoint (the plan itself) arrived
    HOLDING = 5     # back in hold (or landing) after OFFBOARD


COMMAND_BEHAVIOURS = ("answer", "in_progress", "wrong_command", "deny", "ignore")
TELEMETRY = ("true", "nan", "huge")
MISSION_REQUESTS = ("answer", "absurd", "repeat_first", "count_lies")


@dataclass(frozen=True)
class Script:
    """Where the vehicle misbehaves. The defaults fly a plan as a good vehicle would.

    ``commands``: "answer" (ACCEPTED, and act), "in_progress" (IN_PROGRESS every 0.2 s,
    never a final answer), "wrong_command" (ACCEPTED, but for another command id),
    "deny" (DENIED) or "ignore" (no ACK at all), for ``command_ids`` (None: every command
    that is not a message request or interval), from phase ``commands_from`` on.
    ``telemetry`` from ``telemetry_from`` on: "true", "nan" (every LOCAL_POSITION_NED
    field NaN) or "huge" (1e30 m, m/s).
    ``silent_from``: from this phase on the vehicle sends nothing at all. ``companion_hz``:
    heartbeats of a companion computer (component 191, MAV_TYPE_ONBOARD_CONTROLLER,
    MAV_AUTOPILOT_INVALID). ``mission_requests``: "absurd" answers MISSION_COUNT with
    requests for items that do not exist (and the legacy MISSION_REQUEST), forever;
    "repeat_first" requests item 0 again and again; "count_lies" takes an upload as a
    good vehicle would, then reports 65535 items when asked. ``noise_datagrams``: random
    datagrams (some starting like MAVLink 2 frames) sent from the vehicle's own socket
    once the plan streams.
    """

    commands: str = "answer"
    command_ids: frozenset[int] | None = None
    commands_from: Phase = Phase.BOOT
    telemetry: str = "true"
    telemetry_from: Phase = Phase.BOOT
    silent_from: Phase | None = None
    companion_hz: float = 0.0
    mission_requests: str = "answer"
    noise_datagrams: int = 0
    seed: int = 0

    def __post_init__(self) -> None:
        for name, allowed in (("commands", COMMAND_BEHAVIOURS), ("telemetry", TELEMETRY),
                              ("mission_requests", MISSION_REQUESTS)):
            if getattr(self, name) not in allowed:
                raise ValueError(f"Script.{name} {getattr(self, name)!r}: expected one of "
                                 f"{', '.join(allowed)}")
