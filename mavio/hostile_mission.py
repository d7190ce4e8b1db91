"""The hostile vehicle's mission protocol: honest, or absurd requests, item 0 for ever, a
lying count, as its script says; a mission it flies at once."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

from mavio.protocol import MavCmd, MavFrame, MavMissionResult, MavMissionType, Px4Mode

if TYPE_CHECKING:
    from mavio.hostile import HostileVehicle


def answer(v: HostileVehicle, msg: Any, src: tuple[int, int]) -> None:
    """The mission protocol, honest or as the script says."""
    kind, st, m = msg.get_type(), v.state, v.mav
    honest = v.script.mission_requests in ("answer", "count_lies")
    if kind == "MISSION_COUNT":
        st.upload_count = int(msg.count)
        st.uploader = src
        st.mission = []
        if honest:
            v.send(m.mission_request_int_encode(src[0], src[1], 0, MavMissionType.MISSION))
    elif kind == "MISSION_ITEM_INT" and honest:
        if int(msg.seq) != len(st.mission) or len(st.mission) >= st.upload_count:
            return
        st.mission.append(msg)
        if len(st.mission) < st.upload_count:
            v.send(m.mission_request_int_encode(src[0], src[1], len(st.mission),
                                                  MavMissionType.MISSION))
        else:
            v.send(m.mission_ack_encode(src[0], src[1],
                                            MavMissionResult.ACCEPTED, MavMissionType.MISSION))
            st.upload_count = 0
    elif kind == "MISSION_REQUEST_LIST":
        count = 65535 if v.script.mission_requests == "count_lies" else len(st.mission)
        v.send(m.mission_count_encode(src[0], src[1], count, MavMissionType.MISSION))
    elif kind == "MISSION_REQUEST_INT" and 0 <= int(msg.seq) < len(st.mission):
        item = st.mission[int(msg.seq)]
        v.send(m.mission_item_int_encode(
            src[0], src[1], item.seq, item.frame, item.command, 0, item.autocontinue,
            item.param1, item.param2, item.param3, item.param4, item.x, item.y, item.z,
            MavMissionType.MISSION))
    elif kind == "MISSION_CLEAR_ALL":
        st.mission = []
        v.send(m.mission_ack_encode(src[0], src[1], MavMissionResult.ACCEPTED,
                                    MavMissionType.MISSION))


def absurd_request(v: HostileVehicle) -> None:
    """A request for an item that does not exist (or item 0 again)."""
    m, rng, n = v.mav, v.rng, v.state.upload_count
    to = v.state.uploader
    if v.script.mission_requests == "repeat_first":
        v.send(m.mission_request_int_encode(*to, 0, MavMissionType.MISSION))
        return
    seq = rng.choice([n, n + 1, 65535, 30000])
    if rng.random() < 0.5:
        v.send(m.mission_request_int_encode(*to, seq, rng.choice(list(MavMissionType))))
    else:
        v.send(m.mission_request_encode(*to, seq, MavMissionType.MISSION))


def step(v: HostileVehicle) -> None:
    """Fly to the next item at once (it is reached as soon as it is started)."""
    st = v.state
    if st.mission_seq >= len(st.mission):
        v.set_mode(Px4Mode.HOLD)
        return
    item = st.mission[st.mission_seq]
    if item.frame == MavFrame.GLOBAL_RELATIVE_ALT_INT and \
            item.command == MavCmd.NAV_WAYPOINT:
        lat0, lon0 = 47.397742, 8.545594
        north = math.radians(item.x * 1e-7 - lat0) * 6378137.0
        east = math.radians(item.y * 1e-7 - lon0) * 6378137.0 * math.cos(math.radians(lat0))
        st.position_ned_m = [north, east, -float(item.z)]
    v.send(v.mav.mission_current_encode(st.mission_seq))
    v.send(v.mav.mission_item_reached_encode(st.mission_seq))
    st.mission_seq += 1
