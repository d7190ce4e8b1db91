"""COMMAND_LONG and COMMAND_INT: each command's checks, its effect and its COMMAND_ACK.

``Commands(autopilot).handle(msg, src)`` reads the seven parameters (COMMAND_INT's
global x, y in degrees * 1e7), runs the command and answers ACCEPTED, DENIED or
UNSUPPORTED as PX4 and ArduPilot do; a requested message follows its ACK, as in PX4.
Commands that change the vehicle's mode go through sitl/flight_modes.py.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np

from mavio.protocol import (
    ARM_DISARM_FORCE,
    GLOBAL_FRAMES,
    MavCmd,
    MavResult,
    MavSeverity,
    message_id,
)
from sitl.guidance import finite, global_to_ned
from sitl.modes import Mode, requested_mode
from sitl.telemetry import NAMES_BY_ID

if TYPE_CHECKING:
    from sitl.autopilot import Autopilot

Params = list[float]
MAX_TEST_PUSH_M = 1e3  # the test hook's teleport, each axis


class Commands:
    def __init__(self, ap: Autopilot) -> None:
        self.ap = ap
        self._after_ack: list[Any] = []
        self._table: dict[int, Callable[[Params], int]] = {
            MavCmd.COMPONENT_ARM_DISARM: self._arm, MavCmd.DO_SET_MODE: self._set_mode,
            MavCmd.NAV_TAKEOFF: lambda p: ap.modes.takeoff(p[6]),
            MavCmd.NAV_LAND: self._land, MavCmd.NAV_RETURN_TO_LAUNCH: self._rtl,
            MavCmd.MISSION_START: self._mission_start,
            MavCmd.DO_REPOSITION: lambda p: ap.modes.reposition(p),
            MavCmd.DO_CHANGE_SPEED: self._change_speed, MavCmd.DO_SET_HOME: self._set_home,
            MavCmd.SET_MESSAGE_INTERVAL: lambda p: ap.telemetry.set_interval(p[0], p[1]),
            MavCmd.REQUEST_MESSAGE: self._request_message,
            MavCmd.REQUEST_AUTOPILOT_CAPABILITIES: self._capabilities,
            MavCmd.GET_HOME_POSITION: self._home, MavCmd.USER_1: self._test_push,
        }

    def handle(self, msg: Any, src: tuple[int, int]) -> None:
        cmd = int(msg.command)
        p = [float(msg.param1), float(msg.param2), float(msg.param3), float(msg.param4)]
        if msg.get_type() == "COMMAND_INT":
            if int(msg.frame) in GLOBAL_FRAMES and cmd in (MavCmd.DO_REPOSITION,
                                                           MavCmd.DO_SET_HOME):
                p += [msg.x / 1e7, msg.y / 1e7, float(msg.z)]
            else:
                p += [float(msg.x), float(msg.y), float(msg.z)]
        else:
            p += [float(msg.param5), float(msg.param6), float(msg.param7)]
        self._after_ack = []
        run = self._table.get(cmd)
        result = MavResult.UNSUPPORTED if run is None else run(p)
        self.ap.send(self.ap.mav.command_ack_encode(cmd, result, 0, 0, src[0], src[1]))
        for reply in self._after_ack:  # requested messages follow their ACK, as in PX4
            self.ap.send(reply)

    # ---- the commands ------------------------------------------------------------------
    def _arm(self, p: Params) -> int:
        if not finite(p[0]):
            return MavResult.DENIED
        return self.ap.modes.arm(p[0] > 0.5, force=abs(p[1] - ARM_DISARM_FORCE) < 0.5)

    def _set_mode(self, p: Params) -> int:
        ap = self.ap
        if not finite(p[1]):
            return MavResult.DENIED
        mode = requested_mode(p[1], p[2] if finite(p[2]) else 0.0, ap.config.ardupilot)
        if mode is None:
            ap.text(MavSeverity.WARNING, f"mode {p[1]:g}/{p[2]:g} not supported", "mode", 1.0)
            return MavResult.DENIED
        return ap.modes.set_mode(mode)

    def _land(self, p: Params) -> int:
        return self.ap.modes.set_mode(Mode.LAND) if self.ap.armed else MavResult.DENIED

    def _rtl(self, p: Params) -> int:
        return self.ap.modes.set_mode(Mode.RTL) if self.ap.armed else MavResult.DENIED

    def _mission_start(self, p: Params) -> int:
        ap = self.ap
        if not ap.mission.items:
            return MavResult.DENIED
        if finite(p[0]) and 0 <= p[0] < len(ap.mission.items):
            ap.mission_seq = int(p[0])
        return ap.modes.set_mode(Mode.MISSION)

    def _change_speed(self, p: Params) -> int:
        if finite(p[1]) and 0.2 <= p[1] <= 20.0:
            self.ap.set_cruise(p[1])
            return MavResult.ACCEPTED
        return MavResult.DENIED

    def _set_home(self, p: Params) -> int:
        ap, c = self.ap, self.ap.config
        if p[0] > 0.5:
            ap.home_ned = ap.vehicle.position_ned_m()
        elif finite(p[4], p[5], p[6]) and abs(p[4]) <= 90 and abs(p[5]) <= 180 and \
                abs(p[6] - c.home_alt_m) < 1e4:
            n, e = global_to_ned(p[4], p[5], c.home_lat_deg, c.home_lon_deg)
            ap.home_ned = np.array([n, e, c.home_alt_m - p[6]])
        else:
            return MavResult.DENIED
        ap.send(ap.telemetry.build("HOME_POSITION"))
        return MavResult.ACCEPTED

    def _request_message(self, p: Params) -> int:
        """REQUEST_MESSAGE: a telemetry message, or PARAM_VALUE of parameter index param2."""
        ap = self.ap
        if not finite(p[0]):
            return MavResult.DENIED
        if int(p[0]) == message_id("PARAM_VALUE") and finite(p[1]) and \
                0 <= p[1] < len(ap.params):
            self._after_ack.append(ap.param_value(ap.params.specs[int(p[1])].name))
            return MavResult.ACCEPTED
        name = NAMES_BY_ID.get(int(p[0]))
        if name is None:
            return MavResult.UNSUPPORTED
        self._after_ack.append(ap.telemetry.build(name))
        return MavResult.ACCEPTED

    def _capabilities(self, p: Params) -> int:
        self._after_ack.append(self.ap.telemetry.build("AUTOPILOT_VERSION"))
        return MavResult.ACCEPTED

    def _home(self, p: Params) -> int:
        self._after_ack.append(self.ap.telemetry.build("HOME_POSITION"))
        return MavResult.ACCEPTED

    def _test_push(self, p: Params) -> int:
        """The --test-hooks teleport: MAV_CMD_USER_1 moves the vehicle by param1..3 m."""
        ap = self.ap
        if not ap.config.test_hooks:
            return MavResult.UNSUPPORTED
        if not finite(p[0], p[1], p[2]) or max(abs(p[0]), abs(p[1]), abs(p[2])) > \
                MAX_TEST_PUSH_M:
            ap.text(MavSeverity.WARNING, "test hook: displacement must be finite", "hook", 1.0)
            return MavResult.DENIED
        ap.vehicle.teleport([p[0], p[1], p[2]])
        ap.text(MavSeverity.NOTICE, f"test hook: moved by {p[0]:.2f} {p[1]:.2f} {p[2]:.2f} m")
        return MavResult.ACCEPTED
