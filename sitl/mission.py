"""The mission protocol (upload, download, clear, set current), vehicle side.

Upload: MISSION_COUNT -> we ask MISSION_REQUEST_INT(seq) for each item, re-asking after
``RETRY_S`` (wall clock) up to ``RETRIES`` times -> MISSION_ITEM_INT (or the legacy
MISSION_ITEM) -> MISSION_ACK. A repeat of the last item after the ACK (the ACK was lost
and the ground station sent the item again) is answered with the ACK again, as PX4's
mavlink_mission.cpp does (handle_mission_item_both, state IDLE, seq == transfer seq - 1);
without it a lost final ACK fails the upload. Download: MISSION_REQUEST_LIST -> MISSION_COUNT ->
MISSION_REQUEST_INT / MISSION_REQUEST -> MISSION_ITEM_INT -> (their) MISSION_ACK.
Fence and rally plans (MAV_MISSION_TYPE_FENCE, _RALLY) are accepted and kept empty.
MAVLink mission protocol: https://mavlink.io/en/services/mission.html
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from mavio.protocol import (
    GLOBAL_FRAMES,
    MavFrame,
    MavMissionResult,
    MavMissionType,
)

RETRY_S = 0.25
RETRIES = 8
MAX_ITEMS = 1000
LOCAL_FRAMES = frozenset({MavFrame.LOCAL_NED})
_MISSION = MavMissionType.MISSION


@dataclass(frozen=True)
class MissionItem:
    """One item as uploaded; x, y in degrees (global frames) or metres (local NED)."""

    seq: int
    frame: int
    command: int
    autocontinue: int
    param1: float
    param2: float
    param3: float
    param4: float
    x: float
    y: float
    z: float


def item_from_message(msg: Any) -> MissionItem | str:
    """A MissionItem from MISSION_ITEM_INT or MISSION_ITEM, or a one-line refusal."""
    is_int = msg.get_type() == "MISSION_ITEM_INT"
    frame = int(msg.frame)
    if frame in GLOBAL_FRAMES:
        x = msg.x / 1e7 if is_int else float(msg.x)
        y = msg.y / 1e7 if is_int else float(msg.y)
    elif frame in LOCAL_FRAMES:
        x = msg.x / 1e4 if is_int else float(msg.x)
        y = msg.y / 1e4 if is_int else float(msg.y)
    elif frame == MavFrame.MISSION:
        x, y = float("nan"), float("nan")
    else:
        return f"item {msg.seq}: frame {frame} not supported (expected 0, 1, 2, 3, 5, 6)"
    values = (msg.param1, msg.param2, msg.param3, msg.param4, float(msg.z))
    bad = any(math.isinf(v) for v in values) or (frame != MavFrame.MISSION and not (
        math.isfinite(x) and math.isfinite(y) and math.isfinite(float(msg.z))))
    if bad and int(msg.command) in (16, 17, 19, 21, 22):  # items that fly to a place
        return f"item {msg.seq}: non-finite position"
    if frame in GLOBAL_FRAMES and not (-90 <= x <= 90 and -180 <= y <= 180):
        return f"item {msg.seq}: latitude/longitude out of range"
    return MissionItem(int(msg.seq), frame, int(msg.command), int(msg.autocontinue),
                       float(msg.param1), float(msg.param2), float(msg.param3),
                       float(msg.param4), float(x), float(y), float(msg.z))


class MissionProtocol:
    """Holds the uploaded mission and runs the transfer sub-protocols."""

    def __init__(self, mav: Any, send: Callable[[Any], None],
                 on_new_mission: Callable[[], None]) -> None:
        self.mav = mav
        self.send = send
        self.on_new_mission = on_new_mission
        self.items: list[MissionItem] = []
        self._incoming: list[MissionItem] = []
        self._count = 0
        self._partner: tuple[int, int] = (0, 0)
        self._upload_type = int(_MISSION)
        self._next_seq = -1
        self._asked_at = 0.0
        self._retries = 0
        # The partner and item count of the last finished upload, to re-ACK its last item.
        self._finished: tuple[tuple[int, int], int] | None = None

    @property
    def uploading(self) -> bool:
        return self._next_seq >= 0

    def handle(self, msg: Any, src: tuple[int, int]) -> bool:
        """Process a mission message; True if it was one."""
        kind = msg.get_type()
        mission_type = int(getattr(msg, "mission_type", _MISSION) or _MISSION)
        if kind == "MISSION_COUNT":
            self._start_upload(int(msg.count), mission_type, src)
        elif kind in ("MISSION_ITEM_INT", "MISSION_ITEM"):
            self._item(msg, src)
        elif kind == "MISSION_REQUEST_LIST":
            count = len(self.items) if mission_type == _MISSION else 0
            self.send(self.mav.mission_count_encode(src[0], src[1], count, mission_type))
        elif kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            self._send_item(int(msg.seq), src, mission_type)
        elif kind == "MISSION_CLEAR_ALL":
            if mission_type == _MISSION:
                self.items = []
                self._next_seq = -1
                self._finished = None
                self.on_new_mission()
            self._ack(src, MavMissionResult.ACCEPTED, mission_type)
        elif kind == "MISSION_ACK":
            pass  # the end of a download: nothing to do
        else:
            return False
        return True

    def _ack(self, dst: tuple[int, int], result: int, mission_type: int = _MISSION) -> None:
        self.send(self.mav.mission_ack_encode(dst[0], dst[1], result, mission_type))

    def _start_upload(self, count: int, mission_type: int, src: tuple[int, int]) -> None:
        if count < 0 or count > MAX_ITEMS:
            self._ack(src, MavMissionResult.NO_SPACE, mission_type)
            return
        if mission_type != _MISSION or count == 0:
            if mission_type == _MISSION:
                self.items = []
                self._finished = None
                self.on_new_mission()
            self._next_seq = -1
            self._ack(src, MavMissionResult.ACCEPTED, mission_type)
            return
        self._incoming = []
        self._finished = None
        self._count = count
        self._partner = src
        self._upload_type = mission_type
        self._next_seq = 0
        self._retries = 0
        self._request()

    def _request(self) -> None:
        self._asked_at = time.monotonic()
        self.send(self.mav.mission_request_int_encode(
            self._partner[0], self._partner[1], self._next_seq, self._upload_type))

    def _item(self, msg: Any, src: tuple[int, int]) -> None:
        seq = int(msg.seq)
        if not self.uploading and self._finished == (src, seq + 1):
            self._ack(src, MavMissionResult.ACCEPTED)  # our ACK was lost; they sent the last again
            return
        if not self.uploading or src != self._partner:
            return
        if seq != self._next_seq:
            return  # a duplicate or an old item; the timer asks again for the right one
        item = item_from_message(msg)
        if isinstance(item, str):
            self._next_seq = -1
            self._ack(src, MavMissionResult.UNSUPPORTED_FRAME if "frame" in item
                      else MavMissionResult.ERROR)
            return
        self._incoming.append(item)
        self._next_seq += 1
        self._retries = 0
        if self._next_seq >= self._count:
            self.items = self._incoming
            self._incoming = []
            self._next_seq = -1
            self._finished = (src, self._count)
            self._ack(src, MavMissionResult.ACCEPTED)
            self.on_new_mission()
        else:
            self._request()

    def _send_item(self, seq: int, dst: tuple[int, int], mission_type: int) -> None:
        if mission_type != _MISSION or not 0 <= seq < len(self.items):
            self._ack(dst, MavMissionResult.INVALID_SEQUENCE, mission_type)
            return
        it = self.items[seq]
        if it.frame in GLOBAL_FRAMES:
            x, y = round(it.x * 1e7), round(it.y * 1e7)
        elif it.frame in LOCAL_FRAMES:
            x, y = round(it.x * 1e4), round(it.y * 1e4)
        else:
            x = y = 0
        self.send(self.mav.mission_item_int_encode(
            dst[0], dst[1], seq, it.frame, it.command, 0, it.autocontinue, it.param1,
            it.param2, it.param3, it.param4, x, y, it.z, _MISSION))

    def poll(self) -> None:
        """Re-ask for the awaited item when the partner went quiet."""
        if self.uploading and time.monotonic() - self._asked_at > RETRY_S:
            self._retries += 1
            if self._retries > RETRIES:
                self._next_seq = -1
                self._ack(self._partner, MavMissionResult.ERROR)
            else:
                self._request()
