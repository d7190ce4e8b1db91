"""Offboard setpoints: which are taken, what they mean, and the setpoint-loss failsafe.

``Offboard(autopilot)`` takes SET_POSITION_TARGET_LOCAL_NED as PX4 does (its type_mask
bit by bit, local and body frames, offsets), refuses the impossible with a STATUSTEXT,
drops a setpoint older than one already taken from the same sender (docs/sitl.md, "A new
setpoint stream is a new stream"), and runs the loss failsafe: PX4's COM_OF_LOSS_T and
COM_OBL_RC_ACT, ArduCopter's GUID_TIMEOUT stop.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from mavio.protocol import MavFrame, MavSeverity
from mavio.protocol import PositionTargetIgnore as _I
from sitl.modes import Mode

if TYPE_CHECKING:
    from sitl.autopilot import Autopilot

# A setpoint stamped this much (its sender's time_boot_ms) before the newest from the same
# sender, or arriving this long after it, starts a new stream instead of being dropped as
# reordered: link jitter reorders by tens of ms, a restarted sender jumps back seconds.
RESTART_MARGIN_MS = 1000
MAX_SETPOINT_SENDERS = 64  # (system, component) pairs remembered for that ordering
MAX_POSITION_M = 1.0e5
MAX_SPEED_M_S = 100.0
MAX_ACCEL_M_S2 = 50.0
FRAMES = (MavFrame.LOCAL_NED, MavFrame.LOCAL_OFFSET_NED, MavFrame.BODY_NED,
          MavFrame.BODY_OFFSET_NED)
# PX4's COM_OBL_RC_ACT (offboard loss action): 3 Return, 4 Land, 6 Terminate, 7 Disarm;
# anything else holds (PX4 commander_params.c)
LOSS_ACTION_TARGETS = {3: Mode.RTL, 4: Mode.LAND}
LOSS_ACTIONS_DISARMING = (6, 7)


@dataclass(frozen=True)
class Setpoint:
    """An accepted offboard setpoint, NED, with its arrival time on the vehicle clock."""

    position_ned_m: np.ndarray | None
    velocity_ned_m_s: np.ndarray | None
    accel_ned_m_s2: np.ndarray | None
    yaw_rad: float | None
    yaw_rate_rad_s: float | None
    received_s: float

    @property
    def needs_stream(self) -> bool:
        return self.velocity_ned_m_s is not None or self.accel_ned_m_s2 is not None


class Offboard:
    def __init__(self, ap: Autopilot) -> None:
        self.ap = ap
        # Per sender, the time_boot_ms of the newest setpoint taken and when (vehicle s):
        # an older one that arrives after it (a link that reorders) is dropped, not flown.
        self._stamps_ms: dict[tuple[int, int], tuple[int, float]] = {}

    def fresh(self, now: float) -> bool:
        """Is there a setpoint newer than the loss time (what entering OFFBOARD needs)?"""
        sp = self.ap.setpoint
        return sp is not None and now - sp.received_s <= self.ap.loss_s()

    def entered(self, previous: Mode, now: float) -> None:
        """The autopilot switched to OFFBOARD (GUIDED) from ``previous``."""
        ap = self.ap
        if previous != Mode.OFFBOARD:
            ap.offboard_started_s = now
        ap.guided_stopped = False
        if self.fresh(now) and ap.setpoint is not None:
            self.apply(ap.setpoint)
        elif previous != Mode.OFFBOARD:
            ap.modes.hold_here()  # GUIDED without a target: stay

    def hold_target(self, target_ned_m: np.ndarray) -> None:
        """A position-only setpoint of the autopilot's own (ArduCopter's GUIDED take-off)."""
        v = self.ap.vehicle
        self.ap.setpoint = Setpoint(target_ned_m, None, None, v.euler_rad()[2], None, v.time_s)

    # ---- taking a setpoint -------------------------------------------------------------
    def stale(self, msg: Any, src: tuple[int, int]) -> bool:
        """Is this setpoint older than one already taken from the same sender?

        A deliberate difference from PX4, which flies whatever arrived last: over a link
        with 50 ms of jitter a reordered setpoint is ~40 ms stale, 15 cm at 3.8 m/s. The
        sender's own time_boot_ms orders them; one more than RESTART_MARGIN_MS older, or
        arriving that long after the newest, starts a new stream (docs/sitl.md).
        """
        ap = self.ap
        stamp = int(msg.time_boot_ms)
        now = ap.vehicle.time_s
        last = self._stamps_ms.get(src)
        if last is not None and last[0] - RESTART_MARGIN_MS <= stamp < last[0] and \
                now - last[1] <= RESTART_MARGIN_MS / 1000.0:
            ap.counters["stale_setpoints"] += 1
            return True
        if last is not None and stamp < last[0]:
            ap.counters["setpoint_streams_restarted"] += 1
        if len(self._stamps_ms) >= MAX_SETPOINT_SENDERS and src not in self._stamps_ms:
            del self._stamps_ms[next(iter(self._stamps_ms))]  # a flood of ids: the oldest
        self._stamps_ms.pop(src, None)
        self._stamps_ms[src] = (stamp, now)
        return False

    def accept(self, msg: Any) -> None:
        """SET_POSITION_TARGET_LOCAL_NED: refused with a STATUSTEXT, or the new setpoint
        (flown at once in OFFBOARD)."""
        ap = self.ap
        mask, frame = int(msg.type_mask), int(msg.coordinate_frame)
        use_p = not mask & (_I.X | _I.Y | _I.Z)
        use_v = not mask & (_I.VX | _I.VY | _I.VZ)
        use_a = not mask & (_I.AX | _I.AY | _I.AZ) and not mask & _I.FORCE_SET
        use_yaw, use_rate = not mask & _I.YAW, not mask & _I.YAW_RATE
        p = np.array([msg.x, msg.y, msg.z], dtype=float)
        v = np.array([msg.vx, msg.vy, msg.vz], dtype=float)
        a = np.array([msg.afx, msg.afy, msg.afz], dtype=float)
        reject = _refusal(msg, frame, (use_p, p), (use_v, v), (use_a, a), use_yaw, use_rate)
        if reject is not None:
            ap.counters["rejected_setpoints"] += 1
            ap.text(MavSeverity.WARNING, f"setpoint rejected: {reject}", "sp", 1.0)
            return
        yaw_now = ap.vehicle.euler_rad()[2]
        if frame in (MavFrame.BODY_NED, MavFrame.BODY_OFFSET_NED):
            c, s = math.cos(yaw_now), math.sin(yaw_now)
            rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
            p, v, a = rot @ p, rot @ v, rot @ a
        if frame != MavFrame.LOCAL_NED and use_p:
            p = p + ap.vehicle.position_ned_m()
        yaw = float(msg.yaw) if use_yaw else None
        rate = float(msg.yaw_rate) if use_rate else None
        if yaw is None and rate is None:  # neither: hold the heading (as PX4)
            yaw = (ap.setpoint.yaw_rad if ap.setpoint is not None
                   and ap.setpoint.yaw_rad is not None else yaw_now)
        sp = Setpoint(p if use_p else None, v if use_v else None, a if use_a else None, yaw,
                      rate, ap.vehicle.time_s)
        ap.setpoint = sp
        ap.newest_setpoint_ms = int(msg.time_boot_ms)
        ap.newest_setpoint_wall_s = time.monotonic()
        if ap.mode == Mode.OFFBOARD:
            ap.guided_stopped = False
            self.apply(sp)
            if ap.feed_forward is not None:
                ap.feed_forward.observe(sp.received_s, sp.velocity_ned_m_s, sp.accel_ned_m_s2)

    def apply(self, sp: Setpoint) -> None:
        """Fly ``sp``: the tracker's reference, aged by the time since it arrived."""
        ap = self.ap
        ap.shaper = None
        if ap.armed and ap.idle_on_ground:
            wants_up = (sp.position_ned_m is not None and sp.position_ned_m[2] < -0.2) or \
                (sp.velocity_ned_m_s is not None and sp.velocity_ned_m_s[2] < -0.1) or \
                (sp.accel_ned_m_s2 is not None and sp.accel_ned_m_s2[2] < -0.5)
            if wants_up:
                ap.idle_on_ground = False
        ap.vehicle.set_reference(sp.position_ned_m, sp.velocity_ned_m_s, sp.accel_ned_m_s2,
                                 sp.yaw_rad, sp.yaw_rate_rad_s)
        ap.vehicle.reference_age_s(ap.vehicle.time_s - sp.received_s)

    # ---- every tick in OFFBOARD --------------------------------------------------------
    def tick(self, now: float) -> None:
        ap = self.ap
        sp = ap.setpoint
        age = now - sp.received_s if sp is not None else math.inf
        if ap.config.ardupilot:
            if sp is not None and sp.needs_stream and age > ap.loss_s() and \
                    not ap.guided_stopped and ap.shaper is None:
                ap.guided_stopped = True
                ap.text(MavSeverity.WARNING, "GUIDED: target timed out, stopping")
                ap.modes.hold_here()
            if ap.shaper is not None:
                ap.modes.follow_shaper()  # ArduCopter flies take-off and stop in GUIDED
            return
        if age > ap.loss_s():
            self._lost(now, age)
            return
        if ap.feed_forward is not None:
            ff = ap.feed_forward.at(now)
            if ff is None:
                ap.vehicle.set_feed_forward(None)
            else:
                ap.vehicle.set_feed_forward(ff[0], ff[1])

    def _lost(self, now: float, age: float) -> None:
        """PX4's offboard-loss failsafe, by COM_OBL_RC_ACT."""
        ap = self.ap
        action = int(ap.params["COM_OBL_RC_ACT"])
        target = LOSS_ACTION_TARGETS.get(action, Mode.HOLD)
        ap.failsafe_at_s = now
        ap.text(MavSeverity.CRITICAL, f"Failsafe: offboard lost {age:.1f} s, {target.value}")
        if action in LOSS_ACTIONS_DISARMING:
            ap.modes.set_mode(Mode.HOLD)
            ap.modes.disarm("Failsafe: disarmed (offboard lost)")
        else:
            ap.modes.set_mode(target)


def _refusal(msg: Any, frame: int, *parts: Any) -> str | None:
    """Why a setpoint is refused (frame, non-finite or absurd values, nothing to follow),
    or None. ``parts``: (used, position), (used, velocity), (used, acceleration), then
    whether yaw and yaw rate are used."""
    (use_p, p), (use_v, v), (use_a, a), use_yaw, use_rate = parts
    if frame not in FRAMES:
        expected = ", ".join(str(int(f)) for f in FRAMES[:-1])
        return f"frame {frame} (expected {expected} or {int(FRAMES[-1])})"
    for used, values, limit, name in ((use_p, p, MAX_POSITION_M, "position"),
                                      (use_v, v, MAX_SPEED_M_S, "velocity"),
                                      (use_a, a, MAX_ACCEL_M_S2, "acceleration")):
        if used and not np.all(np.isfinite(values)):
            return f"non-finite {name}"
        if used and np.max(np.abs(values)) > limit:
            return f"{name} beyond {limit:g}"
    if use_yaw and not (math.isfinite(msg.yaw) and abs(msg.yaw) < 100):
        return "non-finite yaw"
    if use_rate and not (math.isfinite(msg.yaw_rate) and abs(msg.yaw_rate) < 20):
        return "non-finite yaw rate"
    if not (use_p or use_v or use_a):
        return "type_mask ignores position, velocity and acceleration"
    return None
