"""Rows of the log's JSON channels into arrays: the vehicle's track and the setpoints."""

from __future__ import annotations

import json
from typing import Any

import numpy as np

from logs.flight_log import FloatArray, IntArray, Setpoints, Track
from mavio.protocol import PositionTargetIgnore as _I

# The type_mask bit that voids each setpoint column (x y z vx vy vz afx afy afz yaw).
_IGNORED_BY = (_I.X, _I.Y, _I.Z, _I.VX, _I.VY, _I.VZ, _I.AX, _I.AY, _I.AZ, _I.YAW)
Rows = list[tuple[int, int, bytes]]  # (log time ns, publish time ns, JSON) per message


def track_from_json(rows: Rows) -> Track:
    if not rows:
        empty = np.zeros((0, 3))
        return Track(np.zeros(0), empty, empty.copy())
    t = np.array([stamp for _, stamp, _ in rows], dtype=float) / 1e9
    # numpy reads JSON null (None) as NaN when the dtype is float
    pv = np.array([b["position_ned_m"] + b["velocity_ned_m_s"] for b in loads_all(rows)],
                  dtype=float).reshape(-1, 6)
    return sorted_track(t, pv[:, :3], pv[:, 3:])


def loads_all(rows: Rows) -> list[Any]:
    """Decode many JSON messages in one call (one array), much faster than one by one."""
    return list(json.loads(b"[" + b",".join(data for _, _, data in rows) + b"]"))


def sorted_track(t: FloatArray, p: FloatArray, v: FloatArray) -> Track:
    """Time order, one sample per time stamp (a message heard twice counts once)."""
    order = np.argsort(t, kind="stable")
    t, p, v = t[order], p[order], v[order]
    keep = np.concatenate([[True], np.diff(t) > 0]) if t.size else np.zeros(0, bool)
    keep &= np.all(np.isfinite(p), axis=1)
    return Track(t[keep], p[keep], v[keep])


def setpoints_from_json(rows: Rows) -> Setpoints:
    bodies = loads_all(rows)
    t = np.array([stamp for _, stamp, _ in rows], dtype=float) / 1e9
    vals = np.array([[b["x"], b["y"], b["z"], b["vx"], b["vy"], b["vz"], b["afx"], b["afy"],
                      b["afz"], b["yaw"]] for b in bodies], dtype=float).reshape(-1, 10)
    mask = np.array([b["type_mask"] for b in bodies], dtype=np.int64)
    seq = np.array([b["sequence"] for b in bodies], dtype=np.int64)
    return make_setpoints(t, vals, mask, seq)


def make_setpoints(t: FloatArray, vals: FloatArray, mask: IntArray, seq: IntArray) -> Setpoints:
    for col, bit in enumerate(_IGNORED_BY):
        vals[(mask & bit) != 0, col] = np.nan
    order = np.argsort(t, kind="stable")
    vals = vals[order]
    return Setpoints(t_s=t[order], position_ned_m=vals[:, 0:3], velocity_ned_m_s=vals[:, 3:6],
                     accel_ned_m_s2=vals[:, 6:9], yaw_rad=vals[:, 9], type_mask=mask[order],
                     sequence=seq[order])
