"""Fly a plan as a mission: downsample, upload, read back and compare, start, follow.

For vehicles that fly missions rather than offboard streams. Uses the pymavlink link and
the same checks and mode handling as ``gcs.flight``. A vehicle on the ground gets a
MAV_CMD_NAV_TAKEOFF item first. Start: PX4 AUTO.MISSION by DO_SET_MODE (what MAVSDK
sends); ArduPilot AUTO then MAV_CMD_MISSION_START.
Progress: MISSION_ITEM_REACHED up to the last item; the tracking error shown is the
distance to the planned path (a mission keeps the path, not the plan's timing). It is
reported, not a reason to abort: an autopilot flying waypoints climbs and turns in its own
way (PX4 and ArduPilot blend altitude and corners), so the path promise of a stream does
not hold; aborts come from the mode being left, telemetry stopping, or a timeout.
"""

from __future__ import annotations

import contextlib
import dataclasses

import numpy as np

from gcs.checks import check_plan
from gcs.flight import (
    FlightConfig,
    FlightResult,
    Progress,
    _Flight,
    run_on_link,
)
from gcs.link import LinkError, LinkTimeout
from gcs.mission import (
    GeoOrigin,
    MissionClient,
    MissionItem,
    plan_to_mission,
)
from gcs.setpoints import origin_offset_ned_m
from gcs.telemetry import Autopilot, LocalPosition, mode_name, same_mode
from mavio.protocol import CopterMode, MavCmd, MavFrame, Px4Mode, message_id
from planner.plan import Plan


def fly_mission(plan: Plan, config: FlightConfig, recorder: object | None = None
                ) -> FlightResult:
    check_plan(plan, config.fence)
    return run_on_link(plan, config, recorder, lambda link, rec: _MissionFlight(
        plan, config, link, rec).fly())


class _MissionFlight(_Flight):
    def home(self) -> GeoOrigin:
        link = self.link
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
        pos = self.position()
        assert pos is not None
        p = pos[1]
        # home := here, at the vehicle's current altitude above home
        return GeoOrigin(gpi.lat * 1e-7, gpi.lon * 1e-7,
                         (p.north_m, p.east_m, p.down_m + gpi.relative_alt / 1000.0))

    def fly(self) -> FlightResult:
        cfg, link = self.config, self.link
        self._phase("connect", f"waiting for the vehicle's heartbeat on {link.spec}")
        hb = link.wait_vehicle(cfg.connect_timeout_s)
        self.autopilot = self.decode(hb).autopilot
        self.t["connected_s"] = self.clock.now_s()
        start_pos = self._wait_local_position()
        grounded = self.on_ground()
        if cfg.origin_offset_ned_m is not None:
            self.offset = cfg.origin_offset_ned_m
        else:
            self.offset = origin_offset_ned_m(self.plan, (
                start_pos.north_m, start_pos.east_m,
                start_pos.down_m - (cfg.takeoff_altitude_m if grounded else 0.0)))
        self._offset_measured()
        origin = self.home()
        items = plan_to_mission(self.plan, origin, self.offset, autopilot=self.autopilot)
        if grounded:
            first = next(i for i in items if i.frame == MavFrame.GLOBAL_RELATIVE_ALT_INT)
            takeoff = MissionItem(0, MavCmd.NAV_TAKEOFF, MavFrame.GLOBAL_RELATIVE_ALT_INT,
                                  param4=first.param4, x=first.x, y=first.y, z=first.z)
            at = 1 if self.autopilot == Autopilot.ARDUPILOT else 0
            items = [*items[:at], takeoff, *items[at:]]
            items = [dataclasses.replace(it, seq=k) for k, it in enumerate(items)]
        # the item whose arrival puts the vehicle at the plan's start: the take-off's
        start_seq = at if grounded else -1
        client = MissionClient(link, item_timeout_s=cfg.command_timeout_s)
        client.upload_and_verify(items)
        self.t["mission_verified_s"] = self.clock.now_s()
        mission_mode = Px4Mode.MISSION if self.autopilot == Autopilot.PX4 else CopterMode.AUTO
        self._phase("arm", f"arming and switching to {mode_name(self.autopilot, mission_mode)}")
        if not self.status().armed:
            self.arm()
        self.set_mode(mission_mode)
        if self.autopilot == Autopilot.ARDUPILOT:
            link.command_long(MavCmd.MISSION_START, (0, len(items) - 1), "mission start",
                              cfg.command_timeout_s)
        self.t["mode_confirmed_s"] = self.t["stream_start_s"] = self.clock.now_s()
        if grounded:
            self._phase("takeoff", f"the mission's take-off (item {start_seq})")
        reason = self._follow(len(items) - 1, mission_mode, start_seq)
        if reason:
            return self._abort(reason)
        self.t["stream_end_s"] = self.clock.now_s()
        if cfg.land:
            self._phase("land", "landing; done when the vehicle disarms")
            self.set_mode(Px4Mode.LAND if self.autopilot == Autopilot.PX4 else CopterMode.LAND)
            self._wait_landed()
            self.t["landed_s"] = self.clock.now_s()
        self._phase("done", "the mission was flown")
        return self._result(completed=True, aborted=False, reason="mission completed")

    def _follow(self, last_seq: int, mission_mode: int, start_seq: int) -> str:
        """Watch the mission to its last item. Phase "mission" (the replay's plan time 0)
        begins once item ``start_seq`` is reached (at once for -1)."""
        cfg = self.config
        t = np.linspace(0.0, self.plan.tf_s, max(int(self.plan.tf_s * 10), 2))
        path = self.plan.position_ned_m(t) + np.asarray(self.offset)[None, :]
        start_s = self.clock.now_s()
        deadline = start_s + 3.0 * self.plan.tf_s + cfg.reach_start_timeout_s
        next_progress = self.clock.now_s()
        reached = -1
        with self.link.subscribe(["MISSION_ITEM_REACHED", "LOCAL_POSITION_NED"]) as q:
            while reached < last_seq:
                if reached >= start_seq:
                    self._phase("mission", f"following the plan's {last_seq - start_seq} "
                                "remaining items")
                now = self.clock.now_s()
                if now > deadline:
                    return (f"mission not finished: item {reached} of {last_seq} reached after "
                            f"{now - start_s:.1f} s")
                msg = self.link.next_message(q, now + 0.1)
                if msg is not None and msg.get_type() == "MISSION_ITEM_REACHED":
                    reached = max(reached, int(msg.seq))
                elif msg is not None:
                    p = LocalPosition.from_message(msg)
                    err = float(np.min(np.linalg.norm(path - np.asarray(p.position_ned_m),
                                                      axis=1)))
                    self.errors.append(err)
                    if cfg.progress is not None and now >= next_progress:
                        next_progress = now + cfg.progress_period_s
                        cfg.progress(Progress(now - start_s, 0.0, err,
                                              p.position_ned_m, mode_name(self.autopilot,
                                                                          mission_mode),
                                              self.phase_name or "mission"))
                reason = self._check_flight(mission_mode)
                if reason and not (reached >= last_seq):
                    # PX4 switches to AUTO.LOITER by itself after the last item
                    status = self.status()
                    if not same_mode(self.autopilot, status.custom_mode, mission_mode):
                        return reason
        return ""
