"""Flight modes as the autopilot flies them: arming, mode changes, goto, take-off, land, RTL.

``FlightModes(autopilot)`` is the autopilot's behaviour between setpoints: where a mode
puts the vehicle (a hold, a climb, a return, a descent), shaped by ``GotoShaper`` at the
autopilot's auto-mode speeds, and the guidance that advances it every tick. The state it
works on is the autopilot's (mode, armed, shaper, home); the wire numbers are
sitl/modes.py's and mavio/protocol.py's.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from mavio.protocol import MavResult, MavSeverity
from sitl.guidance import GotoShaper, finite, global_to_ned
from sitl.modes import Mode

if TYPE_CHECKING:
    from sitl.autopilot import Autopilot

TICK_S = 0.02  # the autopilot's tick, vehicle seconds
MAX_POSITION_M = 1.0e5  # targets further from home than this are refused
ARRIVED_M = 0.3  # a shaped goto that ends in another mode switches within this of its end


class FlightModes:
    def __init__(self, ap: Autopilot) -> None:
        self.ap = ap

    # ---- arming ------------------------------------------------------------------------
    def arm(self, arm: bool, force: bool) -> int:
        ap = self.ap
        if arm == ap.armed:
            return MavResult.ACCEPTED
        if arm:
            ap.armed = True
            ap.idle_on_ground = ap.vehicle.on_ground
            ap.vehicle.reset_integrators()
            ap.landed_since_s = None
            if ap.mode in (Mode.HOLD, Mode.POSCTL):
                self.hold_here()
            ap.text(MavSeverity.INFO, "Armed by external command")
        else:
            if not (ap.vehicle.on_ground or ap.idle_on_ground) and not force:
                ap.text(MavSeverity.CRITICAL, "Disarming denied: not landed")
                return MavResult.DENIED
            self.disarm("Disarmed by external command")
        ap.heartbeat_now()
        return MavResult.ACCEPTED

    def disarm(self, why: str) -> None:
        ap = self.ap
        ap.armed = False
        ap.idle_on_ground = True
        ap.text(MavSeverity.INFO, why)
        ap.heartbeat_now()

    # ---- mode changes ------------------------------------------------------------------
    def set_mode(self, mode: Mode) -> int:
        ap = self.ap
        now = ap.vehicle.time_s
        if mode == Mode.OFFBOARD and not ap.config.ardupilot and not ap.offboard.fresh(now):
            ap.text(MavSeverity.WARNING, f"Offboard denied: no setpoint in "
                    f"{ap.loss_s():g} s", "ob", 1.0)
            return MavResult.DENIED
        if mode == Mode.MISSION and not ap.mission.items:
            ap.text(MavSeverity.WARNING, "Mission denied: no mission uploaded", "mis", 1.0)
            return MavResult.DENIED
        previous = ap.mode
        ap.mode = mode
        if mode == Mode.OFFBOARD:
            ap.offboard.entered(previous, now)
        elif mode in (Mode.HOLD, Mode.POSCTL):
            self.hold_here()
        elif mode == Mode.LAND:
            self.start_land()
        elif mode == Mode.RTL:
            ap.rtl_phase = 0
            self.rtl_leg()
        elif mode == Mode.MISSION:
            ap.missions.entered(previous)
        if mode != Mode.OFFBOARD and ap.feed_forward is not None:
            ap.vehicle.set_feed_forward(None)
            ap.feed_forward.reset()
        ap.heartbeat_now()
        ap.telemetry.soon("HEARTBEAT", now + 0.1)  # a second heartbeat soon after a change
        return MavResult.ACCEPTED

    # ---- where a mode goes -------------------------------------------------------------
    def speeds(self) -> tuple[float, float, float, float]:
        """(horizontal, up, down m/s, acceleration m/s^2) for auto modes."""
        ap, pr = self.ap, self.ap.params
        if ap.config.ardupilot:
            h = pr["WPNAV_SPEED"] / 100.0
            return (ap.cruise_m_s or h, pr["WPNAV_SPEED_UP"] / 100.0,
                    pr["WPNAV_SPEED_DN"] / 100.0, pr["WPNAV_ACCEL"] / 100.0)
        return (ap.cruise_m_s or pr["MPC_XY_CRUISE"], pr["MPC_Z_V_AUTO_UP"],
                pr["MPC_Z_V_AUTO_DN"], pr["MPC_ACC_HOR"])

    def goto(self, target_ned_m: np.ndarray, then: Mode | None = None) -> None:
        ap = self.ap
        h, up, dn, acc = self.speeds()
        start = ap.vehicle.position_ned_m()
        if ap.shaper is not None:
            start = ap.shaper.position  # keep the reference continuous
            vel = ap.shaper.velocity
        else:
            vel = ap.vehicle.velocity_ned_m_s()
        ap.shaper = GotoShaper(start, vel, np.asarray(target_ned_m, dtype=float), h, up, dn,
                               acc)
        ap.after_shaper = then

    def hold_here(self) -> None:
        """Hold where the vehicle comes to rest: its position plus the braking distance at
        the auto-mode acceleration, so that it stops without turning back."""
        ap = self.ap
        pos = ap.vehicle.position_ned_m()
        vel = ap.vehicle.velocity_ned_m_s()
        if ap.vehicle.on_ground:
            pos[2] = 0.0
            vel[:] = 0.0
        accel = self.speeds()[3]
        speed = float(np.linalg.norm(vel))
        target = pos + vel * speed / (2.0 * accel)
        target[2] = min(target[2], 0.0)
        ap.shaper = None
        self.goto(target)

    def reachable(self, target_ned_m: np.ndarray) -> bool:
        """Within MAX_POSITION_M of home horizontally, 0..1 km up: else refused."""
        home = self.ap.home_ned
        return bool(np.all(np.isfinite(target_ned_m))
                    and math.hypot(target_ned_m[0], target_ned_m[1]) < MAX_POSITION_M
                    and -1000.0 <= target_ned_m[2] - home[2] <= 1.0)

    def takeoff(self, alt_amsl_m: float) -> int:
        ap = self.ap
        if not ap.armed:
            ap.text(MavSeverity.WARNING, "Takeoff denied: disarmed", "to", 1.0)
            return MavResult.DENIED
        if ap.config.ardupilot and ap.mode != Mode.OFFBOARD:
            ap.text(MavSeverity.WARNING, "Takeoff denied: not in GUIDED", "to", 1.0)
            return MavResult.DENIED
        pos = ap.vehicle.position_ned_m()
        target = np.array([pos[0], pos[1], ap.home_ned[2] - self._takeoff_altitude_m(
            alt_amsl_m)])
        ap.idle_on_ground = False
        ap.landed_since_s = None
        ap.shaper = None
        if ap.config.ardupilot:
            ap.offboard.hold_target(target)
            self.goto(target)
        else:
            ap.mode = Mode.TAKEOFF
            self.goto(target, then=Mode.HOLD)
        ap.heartbeat_now()
        return MavResult.ACCEPTED

    def _takeoff_altitude_m(self, alt_amsl_m: float) -> float:
        """Above home: ArduCopter's param7 (else PILOT_TKOFF_ALT); PX4's AMSL param7 (else,
        or outside 0.5..200 m, MIS_TAKEOFF_ALT)."""
        ap = self.ap
        if ap.config.ardupilot:
            return alt_amsl_m if finite(alt_amsl_m) and alt_amsl_m > 0 else \
                ap.params["PILOT_TKOFF_ALT"] / 100.0
        home_amsl_m = ap.config.home_alt_m - ap.home_ned[2]
        alt = alt_amsl_m - home_amsl_m if finite(alt_amsl_m) else ap.params["MIS_TAKEOFF_ALT"]
        return alt if 0.5 <= alt <= 200.0 else ap.params["MIS_TAKEOFF_ALT"]

    def reposition(self, p: list[float]) -> int:
        ap = self.ap
        if not ap.armed:
            return MavResult.DENIED
        target = ap.vehicle.position_ned_m()
        if finite(p[4], p[5]):
            if not (-90 <= p[4] <= 90 and -180 <= p[5] <= 180):
                return MavResult.DENIED
            target[0], target[1] = global_to_ned(p[4], p[5], ap.config.home_lat_deg,
                                                 ap.config.home_lon_deg)
        if finite(p[6]):
            target[2] = ap.config.home_alt_m - p[6]
        if not self.reachable(target):
            ap.text(MavSeverity.WARNING, "reposition denied: target out of range", "rep", 1.0)
            return MavResult.DENIED
        if finite(p[0]) and p[0] > 0:
            ap.cruise_m_s = min(p[0], 20.0)
        ap.mode = Mode.HOLD
        ap.idle_on_ground = False
        self.goto(target)
        ap.heartbeat_now()
        return MavResult.ACCEPTED

    def start_land(self) -> None:
        ap = self.ap
        pos = ap.vehicle.position_ned_m()
        ap.land_xy = pos[0:2].copy()
        ap.land_z = float(ap.shaper.position[2]) if ap.shaper is not None else pos[2]
        ap.shaper = None

    def rtl_leg(self) -> None:
        """Climb to the return altitude, fly home at it, then land."""
        ap = self.ap
        pos = ap.vehicle.position_ned_m()
        alt = (ap.params["RTL_ALT"] / 100.0 if ap.config.ardupilot
               else ap.params["RTL_RETURN_ALT"])
        safe_z = min(pos[2], ap.home_ned[2] - alt)
        if ap.rtl_phase == 0:
            self.goto(np.array([pos[0], pos[1], safe_z]))
        elif ap.rtl_phase == 1:
            self.goto(np.array([ap.home_ned[0], ap.home_ned[1], pos[2]]))
        else:
            self.start_land()

    # ---- every tick --------------------------------------------------------------------
    def guidance_tick(self, now: float) -> None:
        ap = self.ap
        ap.mission.poll()
        if ap.mode == Mode.OFFBOARD:
            ap.offboard.tick(now)
        elif ap.mode == Mode.MISSION:
            ap.missions.tick()
        if ap.mode == Mode.LAND or (ap.shaper is None and ap.mode in (Mode.RTL, Mode.MISSION)):
            self.land_tick()
        if ap.shaper is not None and ap.mode != Mode.OFFBOARD:
            self.follow_shaper()
            if ap.after_shaper is not None and ap.shaper.arrived(ap.vehicle.position_ned_m(),
                                                                 ARRIVED_M):
                nxt, ap.after_shaper = ap.after_shaper, None
                if ap.mode == Mode.TAKEOFF:
                    ap.text(MavSeverity.INFO, "Takeoff complete")
                ap.mode = nxt
                ap.heartbeat_now()
            if ap.mode == Mode.RTL and ap.rtl_phase < 2 and ap.shaper.arrived(
                    ap.vehicle.position_ned_m(), 0.5):
                ap.rtl_phase += 1
                self.rtl_leg()

    def follow_shaper(self) -> None:
        """The vehicle's reference one tick further along the shaped goto."""
        ap = self.ap
        assert ap.shaper is not None
        p, v, a = ap.shaper.advance(TICK_S)
        ap.vehicle.set_reference(p, v, a, ap.vehicle.held_yaw_rad())

    def land_tick(self) -> None:
        ap = self.ap
        now = ap.vehicle.time_s
        if ap.idle_on_ground:
            if ap.armed and ap.landed_since_s is not None:
                delay = (ap.params["DISARM_DELAY"] if ap.config.ardupilot
                         else ap.params["COM_DISARM_LAND"])
                if delay > 0 and now - ap.landed_since_s >= delay:
                    self.disarm("Disarmed after landing")
            return
        speed = (ap.params["LAND_SPEED"] / 100.0 if ap.config.ardupilot
                 else ap.params["MPC_LAND_SPEED"])
        ap.land_z = min(ap.land_z + speed * TICK_S, 0.3)
        ap.vehicle.set_reference(np.array([ap.land_xy[0], ap.land_xy[1], ap.land_z]),
                                 np.array([0.0, 0.0, speed]), None, ap.vehicle.held_yaw_rad())
        if ap.vehicle.state[2] >= -0.01:
            if ap.landed_since_s is None:
                ap.landed_since_s = now
            elif now - ap.landed_since_s > 0.5:
                ap.idle_on_ground = True
                ap.landed_since_s = now
                ap.text(MavSeverity.INFO, "Landing detected")
        else:
            ap.landed_since_s = None
