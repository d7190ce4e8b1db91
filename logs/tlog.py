"""Reading a MAVLink telemetry log (``.tlog``, as MAVProxy and QGroundControl write them).

Each MAVLink frame is preceded by the host's receive time, 8-byte big-endian microseconds
since the Unix epoch; ``pymavlink.mavutil.mavlogfile`` parses it. Messages that carry no
vehicle time (setpoints, heartbeats) get it from the host clock through the last
LOCAL_POSITION_NED received before them, as the recorder does.
"""

from __future__ import annotations

import struct
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from logs.flight_log import Event, FlightLog, FloatArray, ModeChange, Track
from logs.topics import LOG_LEVELS, SEVERITY_TO_LOG_LEVEL
from logs.tracks import make_setpoints, sorted_track
from mavio.protocol import MavModeFlag, MavType


def looks_like_tlog(data: bytes) -> bool:
    """A timestamp within 1990..2100 in µs, then a MAVLink 1 (0xFE) or 2 (0xFD) frame."""
    if len(data) < 8 + 8:
        return False
    (stamp_us,) = struct.unpack(">Q", data[:8])
    return data[8] in (0xFD, 0xFE) and 631_152_000_000_000 < stamp_us < 4_102_444_800_000_000


def read_tlog(path: Path) -> FlightLog:
    from pymavlink import mavutil

    # mavlogfile directly: mavlink_connection() picks its reader by file extension.
    conn: Any = mavutil.mavlogfile(str(path), robust_parsing=True)
    positions: dict[int, list[tuple[float, float, list[float]]]] = {}
    setpoints: list[tuple[float, list[float], int, int]] = []
    beats: list[tuple[float, int, Any]] = []
    texts: list[tuple[float, int, int, str]] = []
    attitudes: dict[int, list[tuple[float, float]]] = {}  # sysid -> (boot s, yaw rad)
    count = 0
    try:
        while True:
            msg = conn.recv_msg()
            if msg is None:
                break
            count += 1
            host_s = float(getattr(msg, "_timestamp", 0.0))
            name = msg.get_type()
            if name == "LOCAL_POSITION_NED":
                positions.setdefault(msg.get_srcSystem(), []).append(
                    (host_s, msg.time_boot_ms / 1000.0,
                     [msg.x, msg.y, msg.z, msg.vx, msg.vy, msg.vz]))
            elif name == "ATTITUDE":
                attitudes.setdefault(msg.get_srcSystem(), []).append(
                    (msg.time_boot_ms / 1000.0, float(msg.yaw)))
            elif name == "SET_POSITION_TARGET_LOCAL_NED":
                setpoints.append((host_s, [msg.x, msg.y, msg.z, msg.vx, msg.vy, msg.vz, msg.afx,
                                           msg.afy, msg.afz, msg.yaw], msg.type_mask,
                                  msg.get_seq()))
            elif name == "HEARTBEAT" and msg.type != MavType.GCS:
                beats.append((host_s, msg.get_srcSystem(), msg))
            elif name == "STATUSTEXT":
                texts.append((host_s, msg.get_srcSystem(), msg.severity, str(msg.text)))
    finally:
        conn.close()
    if not positions:
        empty = np.zeros((0, 3))
        track = Track(np.zeros(0), empty, empty.copy())
        to_vehicle: Callable[[FloatArray], FloatArray] = lambda h: h  # noqa: E731
        vehicle = -1
    else:
        vehicle = max(positions, key=lambda s: len(positions[s]))
        rows = positions[vehicle]
        host = np.array([r[0] for r in rows])
        boot = np.array([r[1] for r in rows])
        pv = np.array([r[2] for r in rows], dtype=float)
        track = sorted_track(boot.copy(), pv[:, :3], pv[:, 3:])
        to_vehicle = _host_to_vehicle(host, boot)
    sp_t = to_vehicle(np.array([s[0] for s in setpoints], dtype=float))
    sp = make_setpoints(sp_t, np.array([s[1] for s in setpoints], dtype=float).reshape(-1, 10),
                         np.array([s[2] for s in setpoints], dtype=np.int64),
                         np.array([s[3] for s in setpoints], dtype=np.int64))
    modes: list[ModeChange] = []
    last: tuple[int, int] | None = None
    for host_s, sysid, hb in beats:
        if vehicle != -1 and sysid != vehicle:
            continue
        key = (int(hb.base_mode), int(hb.custom_mode))
        if key != last:
            last = key
            t_v = float(to_vehicle(np.array([host_s]))[0])
            modes.append(ModeChange(t_v, mavutil.mode_string_v10(hb),
                                     bool(key[0] & MavModeFlag.SAFETY_ARMED)))
    events = tuple(Event(float(to_vehicle(np.array([h]))[0]),
                         SEVERITY_TO_LOG_LEVEL.get(s, LOG_LEVELS["unknown"]), txt)
                   for h, _, s, txt in texts)
    heading = sorted(attitudes.get(vehicle, []))
    return FlightLog(source=path, format="tlog", complete=True, track=track, setpoints=sp,
                     modes=tuple(modes), events=events, reference_t_s=np.zeros(0),
                     reference_t_plan_s=np.zeros(0), plan=None, message_count=count,
                     heading_t_s=np.array([h[0] for h in heading], dtype=float),
                     heading_yaw_rad=np.array([h[1] for h in heading], dtype=float))


def _host_to_vehicle(host_s: FloatArray, boot_s: FloatArray) -> Callable[[FloatArray], FloatArray]:
    """Host time -> vehicle time: last vehicle stamp at or before, plus host time since."""
    order = np.argsort(host_s, kind="stable")
    h, b = host_s[order], boot_s[order]

    def convert(t: FloatArray) -> FloatArray:
        k = np.clip(np.searchsorted(h, t, side="right") - 1, 0, max(h.size - 1, 0))
        return np.asarray(b[k] + (t - h[k]))

    return convert
