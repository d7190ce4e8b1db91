"""Read a flight back: a mintraj MCAP file (finished, cut short or still being written) or a
MAVLink telemetry log (``.tlog``).

``read_flight(path) -> FlightLog`` (logs/flight_log.py). All times are the vehicle's clock
in seconds (``time_boot_ms`` / 1000); positions and velocities local NED (m, m/s). A whole
MCAP file is read by its summary; one without (cut short, still being written, or its
summary damaged) record by record, past damage (logs/mcap_walk.py); FlightLog.skipped and
one warning say what was skipped (docs/damaged-logs.md). tlogs: logs/tlog.py.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from logs import topics as T
from logs.flight_log import (
    Event,
    FlightLog,
    LogReadError,
    ModeChange,
    Phase,
    Setpoints,
    Track,
)
from logs.mcap_recover import Skipped, read_summary
from logs.mcap_walk import MCAP_MAGIC, Collector, read_by_summary, walk_file
from logs.tlog import looks_like_tlog, read_tlog
from logs.tracks import Rows, loads_all, setpoints_from_json, track_from_json
from planner.plan import PlanFileError, plan_from_dict

__all__ = ["Event", "FlightLog", "LogReadError", "ModeChange", "Phase", "Setpoints", "Track",
           "read_flight"]


def read_flight(path: str | Path) -> FlightLog:
    """Read ``path`` (MCAP or tlog, told apart by content). Raises LogReadError (one line)."""
    p = Path(path)
    try:
        data = p.read_bytes()
    except OSError as err:
        raise LogReadError(f"cannot read {p}: {err.strerror or err}") from None
    if _mcap_magic(data):
        return _read_mcap(p, data)
    if looks_like_tlog(data):
        return read_tlog(p)
    raise LogReadError(f"{p} is neither an MCAP file (starts with \\x89MCAP0) nor a MAVLink "
                       "telemetry log (.tlog: 8-byte timestamp, then a MAVLink frame); "
                       "expected a flight log written by mintraj, MAVProxy or QGroundControl")


# ---- MCAP --------------------------------------------------------------------------
def _mcap_magic(data: bytes) -> bool:
    """MCAP by its leading magic; or, a byte or two of it damaged, by most of it, or by
    the magic at the end of a whole file."""
    if data.startswith(MCAP_MAGIC) or (len(data) > 16 and data.endswith(MCAP_MAGIC)):
        return True
    return len(data) >= 8 and sum(a == b for a, b in zip(data[:8], MCAP_MAGIC, strict=True)) >= 6

def _read_mcap(path: Path, data: bytes) -> FlightLog:
    col = Collector()
    if not data.startswith(MCAP_MAGIC):
        col.skipped.append(Skipped(0, len(MCAP_MAGIC), "MCAP magic damaged"))
    view = memoryview(data)
    summary, no_summary = read_summary(view)
    failure = ""
    if summary is not None and summary.chunks:
        read_by_summary(view, summary, col)
    else:
        failure = walk_file(view, col)
    complete = col.complete
    warnings: list[str] = []
    if not complete:
        warnings.append(f"{path.name}: no MCAP footer ({failure or 'file ends early'}): the "
                        f"file was cut short or is still being written; recovered "
                        f"{col.count} complete messages and report on those")
    if col.skipped:
        warnings.append(_damage_warning(path, col, no_summary if summary is None else ""))
    plan = None
    if col.plan_text is not None:
        try:
            plan = plan_from_dict(json.loads(col.plan_text))
        except (PlanFileError, ValueError) as err:
            warnings.append(f"{path.name}: attached plan.json unreadable ({err}); ignored")
    anchor_rows = col.rows[T.LOCAL_POSITION.name]
    track = track_from_json(anchor_rows)
    if len(track) == 0 and col.rows[T.TRUTH.name]:
        anchor_rows = col.rows[T.TRUTH.name]
        track = track_from_json(anchor_rows)
        warnings.append(f"{path.name}: no LOCAL_POSITION_NED recorded; comparing the SITL "
                        "ground truth (/sitl/truth) instead")
    first = (anchor_rows[0][0], anchor_rows[0][1]) if anchor_rows else None
    for name in (T.SETPOINT.name, T.MODE.name, T.EVENTS.name, T.PHASE.name):
        col.rows[name] = _before_first_stamp(col.rows[name], first)
    ref = [json.loads(d) for _, _, d in col.rows[T.PLAN_REFERENCE.name]]
    ref_t = np.array([t for _, t, _ in col.rows[T.PLAN_REFERENCE.name]], dtype=float) / 1e9
    ref_plan = np.array([np.nan if r["t_plan_s"] is None else r["t_plan_s"] for r in ref], float)
    ref_lead = np.array([r.get("lead_s") or 0.0 for r in ref], float)
    ref_pos = np.array([[np.nan if v is None else v for v in r["position_ned_m"]] for r in ref],
                       float).reshape(-1, 3)
    phases = tuple(Phase(t / 1e9, str(b["phase"]), str(b["detail"])) for t, b in
                   ((t, json.loads(d)) for _, t, d in col.rows[T.PHASE.name]))
    modes = tuple(ModeChange(t / 1e9, b["mode"], bool(b["armed"])) for t, b in
                  ((t, json.loads(d)) for _, t, d in col.rows[T.MODE.name]))
    events = tuple(Event(t / 1e9, int(b["level"]), str(b["message"])) for t, b in
                   ((t, json.loads(d)) for _, t, d in col.rows[T.EVENTS.name]))
    att = col.rows[T.ATTITUDE.name]
    heading_t = np.array([t for _, t, _ in att], dtype=float) / 1e9
    heading = np.array([b["yaw_rad"] for b in loads_all(att)], dtype=float) if att \
        else np.zeros(0)
    order = np.argsort(heading_t, kind="stable")
    return FlightLog(source=path, format="mcap", complete=complete, track=track,
                     setpoints=setpoints_from_json(col.rows[T.SETPOINT.name]),
                     modes=modes, events=events, reference_t_s=ref_t,
                     reference_t_plan_s=ref_plan, plan=plan, message_count=col.count,
                     metadata=col.metadata, warnings=tuple(warnings),
                     reference_position_ned_m=ref_pos, reference_lead_s=ref_lead,
                     frame_offset_ned_m=_plan_frame_offset(col.rows[T.TF.name]),
                     phases=phases, skipped=tuple(col.skipped),
                     heading_t_s=heading_t[order], heading_yaw_rad=heading[order])


def _damage_warning(path: Path, col: Collector, no_summary: str) -> str:
    """One line: what was skipped (where, why, how many messages by the indexes)."""
    held = [s.messages for s in col.skipped if s.messages is not None]
    lost = f", {sum(held)} messages by their indexes" if held else ""
    where = "; ".join(s.describe() for s in col.skipped[:4])
    more = f"; and {len(col.skipped) - 4} more" if len(col.skipped) > 4 else ""
    how = f" (summary not used: {no_summary})" if no_summary else " (read by the summary)"
    size = sum(s.end - s.start for s in col.skipped)
    return (f"{path.name}: damaged: skipped {len(col.skipped)} unreadable "
            f"{'stretch' if len(col.skipped) == 1 else 'stretches'} ({size} bytes{lost}) "
            f"and read on{how}: {where}{more}; recovered {col.count} messages")


def _plan_frame_offset(rows: Rows) -> tuple[float, float, float] | None:
    """The last local_ned -> plan_ned translation on /tf (logs/topics.py), if any."""
    for _, _, data in reversed(rows):
        if T.FRAME_PLAN_NED.encode() not in data:  # the body transforms, most of /tf
            continue
        for t in json.loads(data).get("transforms", []):
            if (t.get("parent_frame_id"), t.get("child_frame_id")) == (T.FRAME_LOCAL_NED,
                                                                        T.FRAME_PLAN_NED):
                v = t["translation"]
                return (float(v["x"]), float(v["y"]), float(v["z"]))
    return None


def _before_first_stamp(rows: Rows,
                        first: tuple[int, int] | None) -> Rows:
    """Vehicle time of messages recorded before the first vehicle stamp.

    The recorder could only guess those (host time since it opened); now that the first
    stamp is known, count back from it by host time.
    """
    if first is None:
        return rows
    log0, vehicle0 = first
    return [(log, vehicle0 + (log - log0) if log <= log0 else pub, data)
            for log, pub, data in rows]
