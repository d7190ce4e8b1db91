"""Flying the uploaded mission: each item's target, when it counts as reached, what follows.

``MissionRunner(autopilot)`` walks the mission the protocol (sitl/mission.py) holds:
waypoints, loiter-time and take-off items fly to their target (global, relative or local
frames) and count as reached inside their acceptance radius after their hold time; land
and return items descend; DO_CHANGE_SPEED sets the cruise speed; other items pass at once.
MISSION_CURRENT and MISSION_ITEM_REACHED say where it is.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from mavio.protocol import GLOBAL_FRAMES, RELATIVE_ALT_FRAMES, MavCmd, MavSeverity
from sitl.guidance import finite, global_to_ned
from sitl.mission import LOCAL_FRAMES
from sitl.modes import Mode

if TYPE_CHECKING:
    from sitl.autopilot import Autopilot

FLOWN = (MavCmd.NAV_WAYPOINT, MavCmd.NAV_LOITER_TIME, MavCmd.NAV_TAKEOFF)
DESCENDING = (MavCmd.NAV_LAND, MavCmd.NAV_RETURN_TO_LAUNCH)
CRUISE_M_S = (0.2, 20.0)  # the DO_CHANGE_SPEED a mission may set


class MissionRunner:
    def __init__(self, ap: Autopilot) -> None:
        self.ap = ap

    def changed(self) -> None:
        """A new mission was uploaded (or the old one cleared)."""
        ap = self.ap
        ap.mission_seq = 0
        ap.mission_done = False
        if ap.mode == Mode.MISSION:
            ap.modes.set_mode(Mode.HOLD)
        ap.send(ap.telemetry.build("MISSION_CURRENT"))

    def set_current(self, seq: int) -> None:
        ap = self.ap
        if 0 <= seq < len(ap.mission.items):
            ap.mission_seq = seq
            ap.mission_done = False
            if ap.mode == Mode.MISSION:
                self.item_start()
            ap.send(ap.telemetry.build("MISSION_CURRENT"))

    def entered(self, previous: Mode) -> None:
        """The autopilot switched to MISSION: start (again, if it had finished)."""
        ap = self.ap
        if previous != Mode.MISSION or ap.mission_done:
            if ap.mission_done:
                ap.mission_seq = 0
            ap.mission_done = False
            ap.mission_wait_until = None
            self.item_start()

    def _target(self, item: Any) -> np.ndarray:
        ap = self.ap
        pos = ap.shaper.target.copy() if ap.shaper is not None else ap.vehicle.position_ned_m()
        if item.frame in GLOBAL_FRAMES and finite(item.x, item.y) and \
                not (item.x == 0 and item.y == 0):
            pos[0], pos[1] = global_to_ned(item.x, item.y, ap.config.home_lat_deg,
                                           ap.config.home_lon_deg)
        elif item.frame in LOCAL_FRAMES and finite(item.x, item.y):
            pos[0], pos[1] = item.x, item.y
        if finite(item.z):
            if item.frame in RELATIVE_ALT_FRAMES:
                pos[2] = ap.home_ned[2] - item.z
            elif item.frame in LOCAL_FRAMES:
                pos[2] = item.z
            elif item.frame in GLOBAL_FRAMES:
                pos[2] = ap.config.home_alt_m - item.z
        return pos

    def item_start(self) -> None:
        ap = self.ap
        items = ap.mission.items
        ap.mission_wait_until = None
        if ap.mission_seq >= len(items):
            ap.mission_done = True
            ap.modes.goto(ap.shaper.target if ap.shaper is not None
                          else ap.vehicle.position_ned_m())
            ap.text(MavSeverity.INFO, "Mission finished, loitering")
            ap.send(ap.telemetry.build("MISSION_CURRENT"))
            return
        item = items[ap.mission_seq]
        ap.send(ap.telemetry.build("MISSION_CURRENT"))
        if item.command in FLOWN:
            target = self._target(item)
            if not ap.modes.reachable(target):
                ap.text(MavSeverity.WARNING, f"mission item {item.seq} out of range: skipped")
                self.reached()
                return
            if ap.armed:
                ap.idle_on_ground = False
            if item.command == MavCmd.NAV_TAKEOFF:
                target[0:2] = ap.vehicle.position_ned_m()[0:2]
            ap.modes.goto(target)
        elif item.command == MavCmd.NAV_LAND:
            target = self._target(item)
            ap.modes.goto(np.array([target[0], target[1], ap.vehicle.position_ned_m()[2]]))
        elif item.command == MavCmd.NAV_RETURN_TO_LAUNCH:
            ap.modes.goto(np.array([ap.home_ned[0], ap.home_ned[1],
                                    ap.vehicle.position_ned_m()[2]]))
        elif item.command == MavCmd.DO_CHANGE_SPEED and finite(item.param2) and \
                CRUISE_M_S[0] <= item.param2 <= CRUISE_M_S[1]:
            ap.set_cruise(item.param2)

    def reached(self) -> None:
        ap = self.ap
        ap.send(ap.mav.mission_item_reached_encode(ap.mission_seq))
        ap.mission_seq += 1
        self.item_start()

    def tick(self) -> None:
        ap = self.ap
        if ap.mission_done or not ap.armed:
            return
        items = ap.mission.items
        if ap.mission_seq >= len(items):
            return
        item = items[ap.mission_seq]
        pos = ap.vehicle.position_ned_m()
        if item.command in FLOWN:
            radius = item.param2 if item.command == MavCmd.NAV_WAYPOINT and \
                finite(item.param2) and item.param2 > 0 else self.acceptance_m()
            if ap.shaper is not None and ap.shaper.arrived(pos, radius):
                hold = item.param1 if finite(item.param1) and item.command != \
                    MavCmd.NAV_TAKEOFF else 0.0
                if ap.mission_wait_until is None:
                    ap.mission_wait_until = ap.vehicle.time_s + max(0.0, hold)
                if ap.vehicle.time_s >= ap.mission_wait_until:
                    self.reached()
        elif item.command in DESCENDING:
            if ap.shaper is not None and ap.shaper.arrived(pos, 0.5):
                ap.modes.start_land()
            if ap.shaper is None and ap.idle_on_ground:
                self.reached()
        else:
            self.reached()  # DO_* items and unknown ones: done at once

    def acceptance_m(self) -> float:
        if self.ap.config.ardupilot:
            return float(self.ap.params["WPNAV_RADIUS"]) / 100.0
        return float(self.ap.params["NAV_ACC_RAD"])
