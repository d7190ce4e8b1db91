"""Fly a plan as a mission: downsample, upload, read back and compare, start, follow.

For vehicles that fly missions rather than offboard streams; the pymavlink backend's
link, checks and mode handling, the flight procedure's phases, timings and result. A
vehicle on the ground gets a MAV_CMD_NAV_TAKEOFF item first. Start: PX4 AUTO.MISSION by
DO_SET_MODE (what MAVSDK sends); ArduPilot AUTO then MAV_CMD_MISSION_START. Progress:
MISSION_ITEM_REACHED up to the last item; the tracking error shown is the distance to the
planned path (a mission keeps the path, not the plan's timing). It is reported, not a
reason to abort: an autopilot flying waypoints climbs and turns in its own way (PX4 and
ArduPilot blend altitude and corners), so the path promise of a stream does not hold;
aborts come from the mode being left, telemetry stopping, or a timeout.
"""

from __future__ import annotations

import contextlib
import dataclasses

import numpy as np

from gcs.checks import check_plan
from gcs.flight_types import FlightConfig, FlightResult, Progress
from gcs.link import LinkError, LinkTimeout
from gcs.mission import GeoOrigin, MissionClient, MissionItem, plan_to_mission
from gcs.procedure import FlightProcedure, start_offset
from gcs.pymavlink_backend import PymavlinkBackend, fly_on_link
from gcs.recording import FlightLog, open_log
from gcs.telemetry import Autopilot, LocalPosition, mode_name, same_mode
from mavio.protocol import CopterMode, MavCmd, MavFrame, Px4Mode, message_id
from planner.plan import Plan


def fly_mission(plan: Plan, config: FlightConfig, log: FlightLog | None = None
                ) -> FlightResult:
    check_plan(plan, config.fence)
    with open_log(config, plan, log) as flight_log:
        return fly_on_link(config, flight_log, lambda backend: MissionFlight(
            plan, config, backend, flight_log).run())


class MissionFlight(FlightProcedure):
    backend: PymavlinkBackend

    def home(self) -> GeoOrigin:
        link = self.backend.link
        with contextlib.suppress(LinkError):
            link.command_long(MavCmd.REQUEST_MESSAGE, (message_id("HOME_POSITION"),),
                              "HOME_POSITION request", self.config.command_timeout_s, retries=1)
        try:
            home = link.latest("HOME_POSITION")
            msg = home[1] if home else link.wait_message(["HOME_POSITION"], "HOME_POSITION",
                                                         3.0)
            return GeoOrigin(msg.latitude * 1e-7, msg.longitude * 1e-7,
                             (float(msg.x), float(msg.y), float(msg.z)))
        except LinkTimeout:
            pass
        gpi = link.wait_message(["GLOBAL_POSITION_INT"], "HOME_POSITION or GLOBAL_POSITION_INT "
                                "(a mission needs the vehicle's global position)", 3.0)
        p = self.backend.latest_position()
        assert p is not None
        # home := here, at the vehicle's current altitude above home
        return GeoOrigin(gpi.lat * 1e-7, gpi.lon * 1e-7,
                         (p.north_m, p.east_m, p.down_m + gpi.relative_alt / 1000.0))

    def _items(self, grounded: bool) -> tuple[list[MissionItem], int]:
        """The mission, and the item whose arrival puts the vehicle at the plan's start
        (the take-off's; -1: at once)."""
        ardupilot = self.backend.autopilot == Autopilot.ARDUPILOT
        items = plan_to_mission(self.plan, self.home(), self.offset,
                                autopilot=self.backend.autopilot)
        if not grounded:
            return items, -1
        first = next(i for i in items if i.frame == MavFrame.GLOBAL_RELATIVE_ALT_INT)
        takeoff = MissionItem(0, MavCmd.NAV_TAKEOFF, MavFrame.GLOBAL_RELATIVE_ALT_INT,
                              param4=first.param4, x=first.x, y=first.y, z=first.z)
        at = 1 if ardupilot else 0
        items = [*items[:at], takeoff, *items[at:]]
        return [dataclasses.replace(it, seq=k) for k, it in enumerate(items)], at

    def run(self) -> FlightResult:
        cfg, backend = self.config, self.backend
        self.phase("connect", backend.connect_detail())
        backend.connect(self)
        self.stamp("connected_s")
        here = backend.wait_valid_position()
        grounded = backend.on_ground()
        self.offset = start_offset(self.plan, cfg, here, grounded)
        self.log.origin_offset(self.offset)
        items, start_seq = self._items(grounded)
        MissionClient(backend.link, item_timeout_s=cfg.command_timeout_s).upload_and_verify(
            items)
        self.stamp("mission_verified_s")
        px4 = backend.autopilot == Autopilot.PX4
        mission_mode = Px4Mode.MISSION if px4 else CopterMode.AUTO
        self.phase("arm", f"arming and switching to {mode_name(backend.autopilot, mission_mode)}")
        if not backend.status().armed:
            backend.arm(self)
        backend.set_mode(mission_mode)
        if not px4:
            backend.link.command_long(MavCmd.MISSION_START, (0, len(items) - 1),
                                      "mission start", cfg.command_timeout_s)
        self.stamp("mode_confirmed_s")
        self.stamp("stream_start_s")
        if grounded:
            self.phase("takeoff", f"the mission's take-off (item {start_seq})")
        reason = self._follow(len(items) - 1, mission_mode, start_seq)
        if reason:
            return self._abort(reason)
        self.stamp("stream_end_s")
        if cfg.land:
            self.phase("land", "landing; done when the vehicle disarms")
            backend.set_mode(Px4Mode.LAND if px4 else CopterMode.LAND)
            backend.wait_landed(self)
            self.stamp("landed_s")
        self.phase("done", "the mission was flown")
        return self.result(completed=True, aborted=False, reason="mission completed")

    def _follow(self, last_seq: int, mission_mode: int, start_seq: int) -> str:
        """Watch the mission to its last item. Phase "mission" (the replay's plan time 0)
        begins once item ``start_seq`` is reached (at once for -1)."""
        cfg, backend = self.config, self.backend
        t = np.linspace(0.0, self.plan.tf_s, max(int(self.plan.tf_s * 10), 2))
        path = self.plan.position_ned_m(t) + np.asarray(self.offset)[None, :]
        start_s = self.clock.now_s()
        deadline = start_s + 3.0 * self.plan.tf_s + cfg.reach_start_timeout_s
        next_progress = start_s
        reached = -1
        with backend.link.subscribe(["MISSION_ITEM_REACHED", "LOCAL_POSITION_NED"]) as q:
            while reached < last_seq:
                if reached >= start_seq:
                    self.phase("mission", f"following the plan's {last_seq - start_seq} "
                               "remaining items")
                now = self.clock.now_s()
                if now > deadline:
                    return (f"mission not finished: item {reached} of {last_seq} reached after "
                            f"{now - start_s:.1f} s")
                msg = backend.link.next_message(q, now + 0.1)
                if msg is not None and msg.get_type() == "MISSION_ITEM_REACHED":
                    reached = max(reached, int(msg.seq))
                elif msg is not None:
                    p = LocalPosition.from_message(msg)
                    err = float(np.min(np.linalg.norm(path - np.asarray(p.position_ned_m),
                                                      axis=1)))
                    self.errors.append(err)
                    if cfg.progress is not None and now >= next_progress:
                        next_progress = now + cfg.progress_period_s
                        cfg.progress(Progress(now - start_s, 0.0, err, p.position_ned_m,
                                              mode_name(backend.autopilot, mission_mode),
                                              self.phase_name or "mission"))
                reason = backend.check_flight(mission_mode)
                # PX4 switches to AUTO.LOITER by itself after the last item
                if reason and reached < last_seq and not same_mode(
                        backend.autopilot, backend.status().custom_mode, mission_mode):
                    return reason
        return ""

