"""Missions: a plan downsampled into MISSION_ITEM_INT waypoints, and the mission protocol.

For vehicles that fly missions rather than offboard streams. A plan becomes waypoints
(MAV_CMD_NAV_WAYPOINT) where the path bends more than a tolerance, each preceded by a
speed change (MAV_CMD_DO_CHANGE_SPEED) to the plan's mean speed over the next leg. A
plan's own waypoints (stops, gates, pass-throughs) are items of their own, exactly where
the plan put them, with the hold and acceptance radius each kind asks for.

Protocol (MAVLink "Mission Protocol", mavlink.io/en/services/mission.html): upload is
MISSION_COUNT -> vehicle MISSION_REQUEST_INT(seq) -> MISSION_ITEM_INT(seq) ... -> vehicle
MISSION_ACK. The vehicle drives the upload; we answer every request (a re-request gets
the item again) and re-send our last message when nothing comes within the per-item
timeout, a bounded number of times. Download is MISSION_REQUEST_LIST -> MISSION_COUNT
-> MISSION_REQUEST_INT(seq) -> MISSION_ITEM_INT ... -> our MISSION_ACK. Clear is
MISSION_CLEAR_ALL -> MISSION_ACK.

Waypoints are global: MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, latitude and
longitude in 1e-7 degrees, altitude in metres above home; PX4 flies no local-frame
missions. Local NED is mapped to latitude/longitude around the vehicle's home with a
flat-earth approximation (error well under a centimetre over a few hundred metres).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from gcs.link import Link, LinkError, LinkTimeout
from gcs.telemetry import Autopilot
from logs.waypoints import PlannedWaypoint, planned_waypoints
from mavio.protocol import MavCmd, MavFrame, MavMissionResult, MavMissionType, enum_name
from planner.plan import Plan

EARTH_RADIUS_M = 6378137.0  # WGS-84 equatorial radius
MAX_MISSION_ITEMS = 1000  # plan_to_mission: at most 200 waypoints, a speed item each


class MissionError(LinkError):
    """The mission protocol failed: refused, or no answer after every retry."""


@dataclass(frozen=True)
class GeoOrigin:
    """Where local NED (0, 0, 0) of the mission's reference is: the vehicle's home.

    ``home_ned_m`` is home's position in the vehicle's local frame (HOME_POSITION x, y, z).
    """

    latitude_deg: float
    longitude_deg: float
    home_ned_m: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def to_global(self, north_m: float, east_m: float, down_m: float
                  ) -> tuple[int, int, float]:
        """(lat 1e-7 deg, lon 1e-7 deg, altitude above home m) of a local NED point."""
        dn = north_m - self.home_ned_m[0]
        de = east_m - self.home_ned_m[1]
        lat = self.latitude_deg + math.degrees(dn / EARTH_RADIUS_M)
        lon = self.longitude_deg + math.degrees(
            de / (EARTH_RADIUS_M * math.cos(math.radians(self.latitude_deg))))
        return round(lat * 1e7), round(lon * 1e7), float(-(down_m - self.home_ned_m[2]))

    def to_local(self, lat_e7: int, lon_e7: int, alt_m: float) -> tuple[float, float, float]:
        dn = math.radians(lat_e7 * 1e-7 - self.latitude_deg) * EARTH_RADIUS_M
        de = (math.radians(lon_e7 * 1e-7 - self.longitude_deg) * EARTH_RADIUS_M
              * math.cos(math.radians(self.latitude_deg)))
        return (dn + self.home_ned_m[0], de + self.home_ned_m[1], -alt_m + self.home_ned_m[2])


@dataclass(frozen=True)
class MissionItem:
    """One MISSION_ITEM_INT, field for field (common.xml id 73); ``seq`` is its index."""

    seq: int
    command: int
    frame: int
    param1: float = 0.0
    param2: float = 0.0
    param3: float = 0.0
    param4: float = 0.0
    x: int = 0
    y: int = 0
    z: float = 0.0
    current: int = 0
    autocontinue: int = 1
    mission_type: int = MavMissionType.MISSION

    def encode(self, mav: Any, target_system: int, target_component: int) -> Any:
        return mav.mission_item_int_encode(
            target_system, target_component, self.seq, self.frame, self.command, self.current,
            self.autocontinue, self.param1, self.param2, self.param3, self.param4, self.x,
            self.y, self.z, self.mission_type)

    @classmethod
    def from_message(cls, m: Any) -> MissionItem:
        return cls(int(m.seq), int(m.command), int(m.frame), float(m.param1), float(m.param2),
                   float(m.param3), float(m.param4), int(m.x), int(m.y), float(m.z),
                   int(m.current), int(m.autocontinue), int(_mission_type(m)))


def _mission_type(msg: Any) -> int:
    """A mission message's mission_type; a MAVLink 1 message has none: the mission."""
    return int(getattr(msg, "mission_type", MavMissionType.MISSION))


def _refusal(result: int) -> str:
    return f"MAV_MISSION_RESULT {enum_name(MavMissionResult, result)}"


def _nan_equal(a: float, b: float, tol: float) -> bool:
    if math.isnan(a) or math.isnan(b):
        return math.isnan(a) and math.isnan(b)
    return abs(a - b) <= tol


def compare_missions(sent: Sequence[MissionItem], read: Sequence[MissionItem]) -> list[str]:
    """Differences between two missions, one line each; empty when they are equal.

    Parameters compare to 1e-5 (float32 on the wire), x/y exactly, z to 1e-3 m. The
    ``current`` flag is not compared: the vehicle sets it as it flies.
    """
    problems = []
    if len(sent) != len(read):
        problems.append(f"mission has {len(read)} items on the vehicle, {len(sent)} sent")
    for a, b in zip(sent, read, strict=False):
        for name in ("seq", "command", "frame", "x", "y", "autocontinue"):
            if getattr(a, name) != getattr(b, name):
                problems.append(f"item {a.seq}: {name} sent {getattr(a, name)}, "
                                f"read back {getattr(b, name)}")
        for name, tol in (("param1", 1e-5), ("param2", 1e-5), ("param3", 1e-5),
                          ("param4", 1e-5), ("z", 1e-3)):
            if not _nan_equal(getattr(a, name), getattr(b, name), tol):
                problems.append(f"item {a.seq}: {name} sent {getattr(a, name)}, "
                                f"read back {getattr(b, name)}")
    return problems


# ---- plan -> mission ------------------------------------------------------------------

def _simplify(points: np.ndarray, tolerance_m: float) -> list[int]:
    """Indices kept by Douglas-Peucker: every dropped point lies within ``tolerance_m``
    of the chord between its kept neighbours (3-D)."""
    keep = {0, len(points) - 1}
    stack = [(0, len(points) - 1)]
    while stack:
        i, j = stack.pop()
        if j <= i + 1:
            continue
        a, b = points[i], points[j]
        ab = b - a
        length2 = float(ab @ ab)
        seg = points[i + 1:j] - a
        if length2 > 0:
            s = np.clip(seg @ ab / length2, 0.0, 1.0)
            d = np.linalg.norm(seg - s[:, None] * ab[None, :], axis=1)
        else:
            d = np.linalg.norm(seg, axis=1)
        k = int(np.argmax(d))
        if d[k] > tolerance_m:
            keep.add(i + 1 + k)
            stack += [(i, i + 1 + k), (i + 1 + k, j)]
    return sorted(keep)


# MAV_CMD_NAV_WAYPOINT's params, as PX4 reads them (PX4-Autopilot msg/vehicle_command.msg,
# VEHICLE_CMD_NAV_WAYPOINT: param1 hold time in decimal seconds, rotary wing; param2
# acceptance radius m, "if the sphere with this radius is hit, the MISSION counts as
# reached"; param3 0 to pass through the waypoint, > 0 a radius to pass by it; param4 yaw)
# and ArduPilot ("Mission Commands", ardupilot.org/planner/docs/common-mavlink-mission-
# command-messages-mav_cmd.html: Copter takes param1 as the delay at the waypoint in s; its
# acceptance radius is WPNAV_RADIUS, param2 only Plane's). A gate's radius goes in param2:
# PX4 (and our SITL) count it reached inside that sphere; pass-through (param3 0) for all.
WAYPOINT_ACCEPTANCE_M = 0.25  # a stop's and a pass-through waypoint's acceptance radius


@dataclass(frozen=True)
class _Kept:
    """A point of the mission's polyline: grid index of arrival and of departure (they
    differ at a stop with a dwell), and the plan's waypoint it is, if one."""

    arrive: int
    leave: int
    waypoint: PlannedWaypoint | None = None


def _kept_points(t: np.ndarray, points: np.ndarray, waypoints: Sequence[PlannedWaypoint],
                 tolerance_m: float) -> list[_Kept]:
    """The plan's start, each waypoint, its end, and between each two of them the points
    Douglas-Peucker keeps (from the first's departure to the second's arrival)."""
    def at(time_s: float) -> int:
        return int(np.argmin(np.abs(t - time_s)))
    fixed = [_Kept(0, 0), *(_Kept(at(w.time_s), at(w.leave_s), w) for w in waypoints),
             _Kept(len(t) - 1, len(t) - 1)]
    kept = [fixed[0]]
    for a, b in itertools.pairwise(fixed):
        span = _simplify(points[a.leave:b.arrive + 1], tolerance_m) if b.arrive > a.leave \
            else [0]
        kept += [_Kept(a.leave + k, a.leave + k) for k in span[1:-1]]
        kept.append(b)
    return kept


def _nav_params(w: PlannedWaypoint | None, acceptance_radius_m: float, yaw_deg: float
                ) -> tuple[float, float, float, float]:
    """(hold s, acceptance radius m, pass radius 0 = fly through, yaw deg) of one item."""
    if w is None:
        return (0.0, acceptance_radius_m, 0.0, yaw_deg)
    if w.kind == "gate" and w.radius_m is not None:
        return (0.0, w.radius_m, 0.0, yaw_deg)
    return (w.dwell_s if w.kind == "stop" else 0.0, WAYPOINT_ACCEPTANCE_M, 0.0, yaw_deg)


def plan_to_mission(plan: Plan, origin: GeoOrigin,
                    offset_ned_m: tuple[float, float, float] = (0.0, 0.0, 0.0),
                    tolerance_m: float = 0.5, acceptance_radius_m: float = 0.5,
                    autopilot: str = Autopilot.PX4, max_waypoints: int = 200
                    ) -> list[MissionItem]:
    """Waypoints along ``plan`` (shifted by ``offset_ned_m`` into the vehicle's frame).

    The first waypoint is the plan's start, the last its end; the plan's own waypoints
    (its file's ``"waypoints"``) are items of their own, at their positions (a gate's
    centre) shifted by the offset: a stop holds its dwell (param1), a gate's acceptance
    radius is its radius (param2), a pass-through is accepted within
    WAYPOINT_ACCEPTANCE_M. Between them, the fewest points (Douglas-Peucker on a 20 Hz
    sampling) that keep the polyline within ``tolerance_m`` of the plan. Before each leg
    a DO_CHANGE_SPEED (ground speed, param1 = 1) sets the plan's mean speed over that
    leg (a stop's dwell not counted), so a mission flies roughly the plan's timing.
    ArduPilot reserves item 0 for home, so there a home item leads. A gate's normal has
    no place in a mission item: the points either side of it set the approach.
    """
    waypoints = planned_waypoints(plan)
    marks = [w.time_s for w in waypoints] + [w.leave_s for w in waypoints if w.dwell_s > 0]
    t = np.unique(np.concatenate([np.linspace(0.0, plan.tf_s,
                                              max(int(plan.tf_s * 20) + 1, 2)), marks]))
    shift = np.asarray(offset_ned_m, dtype=float)
    points = plan.position_ned_m(t) + shift[None, :]
    kept = _kept_points(t, points, waypoints, tolerance_m)
    if len(kept) > max_waypoints:
        raise ValueError(f"plan needs {len(kept)} waypoints at {tolerance_m} m tolerance; "
                         f"at most {max_waypoints}: raise the tolerance")
    items: list[MissionItem] = []

    def add(command: int, frame: int, p: tuple[float, ...], xyz: tuple[int, int, float]
            ) -> None:
        items.append(MissionItem(len(items), command, frame, p[0], p[1], p[2], p[3],
                                 x=xyz[0], y=xyz[1], z=xyz[2]))

    if autopilot == Autopilot.ARDUPILOT:
        add(MavCmd.NAV_WAYPOINT, MavFrame.GLOBAL, (0.0, 0.0, 0.0, 0.0),
            origin.to_global(*origin.home_ned_m))
    yaw = plan.yaw_rad(t)
    for n, k in enumerate(kept):
        if n > 0:
            before = kept[n - 1].leave
            leg_s = t[k.arrive] - t[before]
            length = float(np.sum(np.linalg.norm(np.diff(points[before:k.arrive + 1], axis=0),
                                                 axis=1)))
            speed = max(length / leg_s, 0.1) if leg_s > 0 else 0.1
            add(MavCmd.DO_CHANGE_SPEED, MavFrame.MISSION, (1.0, round(speed, 3), -1.0, 0.0),
                (0, 0, 0.0))
        p = points[k.arrive] if k.waypoint is None else \
            np.asarray(k.waypoint.position_ned_m) + shift
        yaw_deg = round(math.degrees(float(yaw[k.arrive])), 3)
        add(MavCmd.NAV_WAYPOINT, MavFrame.GLOBAL_RELATIVE_ALT_INT,
            _nav_params(k.waypoint, acceptance_radius_m, yaw_deg),
            origin.to_global(float(p[0]), float(p[1]), float(p[2])))
    return items


# ---- the protocol ---------------------------------------------------------------------

@dataclass(frozen=True)
class TransferStats:
    items: int
    resends: int
    duration_s: float


class MissionClient:
    """Mission upload, download and clear over a ``Link`` bound to a vehicle."""

    def __init__(self, link: Link, item_timeout_s: float = 1.0, retries: int = 5) -> None:
        self.link = link
        self.item_timeout_s = item_timeout_s
        self.retries = retries

    def upload(self, items: Sequence[MissionItem]) -> TransferStats:
        link, v = self.link, self.link.target()
        mav = link.mav
        start = link.clock.now_s()
        resends = 0
        if not items:
            self.clear()
            return TransferStats(0, 0, 0.0)
        count_msg = mav.mission_count_encode(v.system_id, v.component_id, len(items),
                                             MavMissionType.MISSION)
        last_sent = count_msg
        last_out = False  # the last item has been sent: only then is ACCEPTED ours
        silent = 0
        requests = ignored = 0
        overall_s = self.overall_s(len(items))
        give_up = start + overall_s
        with link.subscribe(["MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"]) as q:
            link.send(count_msg)
            deadline = link.clock.now_s() + self.item_timeout_s
            while True:
                if link.clock.now_s() >= give_up:
                    raise MissionError(
                        f"mission upload to {link.spec} not done within its {overall_s:g} s "
                        f"deadline ({len(items)} items): the vehicle requested items "
                        f"{requests} times ({ignored} for items that do not exist)")
                msg = link.next_message(q, min(deadline, give_up))
                if msg is None:
                    if link.clock.now_s() >= give_up:
                        continue
                    silent += 1
                    if silent > self.retries:
                        seq = getattr(last_sent, "seq", None)
                        raise MissionError(
                            f"mission upload to {link.spec}: no MISSION_REQUEST_INT or "
                            f"MISSION_ACK after {self.retries} re-sends of "
                            f"{self.item_timeout_s:g} s each ({last_sent.get_type()}"
                            f"{'' if seq is None else f' {seq}'} was the last sent; "
                            f"{ignored} requests for items that do not exist ignored)")
                    link.send(last_sent)
                    resends += 1
                    deadline = link.clock.now_s() + self.item_timeout_s
                    continue
                if _mission_type(msg) != MavMissionType.MISSION:
                    ignored += msg.get_type() != "MISSION_ACK"
                    continue
                if msg.get_type() == "MISSION_ACK":
                    if msg.type != MavMissionResult.ACCEPTED:
                        raise MissionError(
                            f"mission upload refused by the vehicle: {_refusal(msg.type)}")
                    if not last_out:
                        continue  # stale (an earlier transfer or clear): ours follows the last item
                    return TransferStats(len(items), resends, link.clock.now_s() - start)
                seq = int(msg.seq)
                requests += 1
                if not 0 <= seq < len(items):
                    ignored += 1
                    continue
                silent = 0
                last_sent = items[seq].encode(mav, v.system_id, v.component_id)
                last_out = last_out or seq == len(items) - 1
                link.send(last_sent)
                deadline = link.clock.now_s() + self.item_timeout_s

    def overall_s(self, items: int) -> float:
        """A transfer's overall deadline, vehicle seconds: three item timeouts per item
        and the retries (a vehicle that requests item 0 for ever cannot hold it open)."""
        return (3 * items + self.retries + 1) * self.item_timeout_s

    def _request(self, make: Any, kinds: list[str], accept: Any, what: str) -> Any:
        link = self.link
        with link.subscribe(kinds) as q:
            for _ in range(self.retries + 1):
                link.send(make())
                deadline = link.clock.now_s() + self.item_timeout_s
                while True:
                    msg = link.next_message(q, deadline)
                    if msg is None:
                        break
                    if accept(msg):
                        return msg
        raise LinkTimeout(f"no {what} from {link.spec} after {self.retries + 1} tries of "
                          f"{self.item_timeout_s:g} s")

    def download(self) -> list[MissionItem]:
        link, v = self.link, self.link.target()
        mav = link.mav
        count = self._request(
            lambda: mav.mission_request_list_encode(v.system_id, v.component_id,
                                                    MavMissionType.MISSION),
            ["MISSION_COUNT"], lambda m: _mission_type(m) == MavMissionType.MISSION,
            "MISSION_COUNT answering MISSION_REQUEST_LIST").count
        if count > MAX_MISSION_ITEMS:
            raise MissionError(f"mission download from {link.spec}: the vehicle reports "
                               f"{count} items, more than the {MAX_MISSION_ITEMS} a mission "
                               "of ours can hold")
        give_up = link.clock.now_s() + self.overall_s(count)
        items = []
        for seq in range(count):
            if link.clock.now_s() >= give_up:
                raise MissionError(f"mission download from {link.spec} not done within its "
                                   f"{self.overall_s(count):g} s deadline ({count} items)")
            msg = self._request(
                lambda s=seq: mav.mission_request_int_encode(v.system_id, v.component_id, s,
                                                             MavMissionType.MISSION),
                ["MISSION_ITEM_INT"], lambda m, s=seq: m.seq == s,
                f"MISSION_ITEM_INT {seq} of {count}")
            items.append(MissionItem.from_message(msg))
        link.send(mav.mission_ack_encode(v.system_id, v.component_id, MavMissionResult.ACCEPTED,
                                         MavMissionType.MISSION))
        return items

    def clear(self) -> None:
        link, v = self.link, self.link.target()
        ack = self._request(
            lambda: link.mav.mission_clear_all_encode(v.system_id, v.component_id,
                                                      MavMissionType.MISSION),
            ["MISSION_ACK"], lambda m: _mission_type(m) == MavMissionType.MISSION,
            "MISSION_ACK answering MISSION_CLEAR_ALL")
        if ack.type != MavMissionResult.ACCEPTED:
            raise MissionError(f"mission clear refused: {_refusal(ack.type)}")

    def upload_and_verify(self, items: Sequence[MissionItem]) -> TransferStats:
        stats = self.upload(items)
        problems = compare_missions(items, self.download())
        if problems:
            raise MissionError("mission read back differs from what was sent: "
                               + "; ".join(problems[:3]))
        return stats
