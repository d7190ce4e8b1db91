"""Read a flight back: a mintraj MCAP file (finished, cut short or still being written) or a
MAVLink telemetry log (``.tlog``, as MAVProxy and QGroundControl write them).

``read_flight(path) -> FlightLog``. All times are the vehicle's clock in seconds
(``time_boot_ms`` / 1000); positions and velocities local NED (m, m/s).

MCAP: a whole file is read by its summary (each chunk where its ChunkIndex says); a file
without one (cut short, still being written, or its summary damaged) record by record
(records decoded with mcap's own record classes, chunks decompressed and CRC-checked), so
it still yields every message of every complete chunk. Damage (a flipped byte: a chunk
that fails its CRC, a length that leads nowhere) costs the records it hits: the reader
goes on at the next intact record (logs.mcap_recover) and FlightLog.skipped and one
warning say what was skipped (bytes, why, how many messages by the indexes).
(mcap's own ``make_reader`` reads garbage as the footer of a cut file.)

tlog: each MAVLink frame is preceded by the host's receive time, 8-byte big-endian
microseconds since the Unix epoch (the format MAVProxy and QGroundControl write);
``pymavlink.mavutil.mavlink_connection`` parses it. Messages that carry no vehicle time
(setpoints, heartbeats) get it from the host clock through the last LOCAL_POSITION_NED
received before them, as the recorder does.
"""

from __future__ import annotations

import dataclasses
import io
import json
import struct
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.records import (
    Attachment,
    AttachmentIndex,
    Channel,
    Chunk,
    ChunkIndex,
    Footer,
    Message,
    Metadata,
    MetadataIndex,
)
from numpy.typing import NDArray

from logs import topics as T
from logs.mcap_recover import (
    ChunkDamaged,
    Skipped,
    Summary,
    attachment_intact,
    chunk_records,
    intact_at,
    next_intact_record,
    read_summary,
    record_at,
)
from mavio.protocol import MavType
from mavio.protocol import PositionTargetIgnore as _I
from planner.plan import Plan, PlanFileError, plan_from_dict

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

MCAP_MAGIC = b"\x89MCAP0\r\n"
# The type_mask bit that voids each setpoint column (x y z vx vy vz afx afy afz yaw).
_IGNORED_BY = (_I.X, _I.Y, _I.Z, _I.VX, _I.VY, _I.VZ, _I.AX, _I.AY, _I.AZ, _I.YAW)


class LogReadError(ValueError):
    """A file that is neither a readable MCAP nor a tlog, or holds nothing to replay."""

    exit_code = 2


@dataclass(frozen=True, eq=False)
class Track:
    """Vehicle states: ``t_s`` (n,) increasing; ``position_ned_m``, ``velocity_ned_m_s`` (n, 3)."""

    t_s: FloatArray
    position_ned_m: FloatArray
    velocity_ned_m_s: FloatArray

    def __len__(self) -> int:
        return int(self.t_s.size)


@dataclass(frozen=True, eq=False)
class Setpoints:
    """Setpoints as sent: (n,) times, (n, 3) NED vectors; NaN where ``type_mask`` ignores."""

    t_s: FloatArray
    position_ned_m: FloatArray
    velocity_ned_m_s: FloatArray
    accel_ned_m_s2: FloatArray
    yaw_rad: FloatArray
    type_mask: IntArray
    sequence: IntArray

    def __len__(self) -> int:
        return int(self.t_s.size)


@dataclass(frozen=True)
class ModeChange:
    t_s: float
    mode: str
    armed: bool


@dataclass(frozen=True)
class Event:
    t_s: float
    level: int
    text: str


@dataclass(frozen=True)
class Phase:
    """The flight procedure entering ``name`` at vehicle time ``t_s`` (/flight/phase)."""

    t_s: float
    name: str
    detail: str


@dataclass(frozen=True, eq=False)
class FlightLog:
    """What a flight file holds, in vehicle time (s) and local NED."""

    source: Path
    format: str  # "mcap" or "tlog"
    complete: bool  # False: no footer (cut short or still being written)
    track: Track
    setpoints: Setpoints
    modes: tuple[ModeChange, ...]
    events: tuple[Event, ...]
    reference_t_s: FloatArray  # vehicle time of each /plan/reference sample
    reference_t_plan_s: FloatArray  # its plan time
    plan: Plan | None
    message_count: int
    metadata: Mapping[str, Mapping[str, str]] = field(default_factory=dict)
    warnings: tuple[str, ...] = ()
    # (n, 3) local NED of each /plan/reference sample: the plan at its plan time plus the
    # origin offset the ground station flew it with
    reference_position_ned_m: FloatArray = field(default_factory=lambda: np.zeros((0, 3)))
    # (n,) how early the setpoint carrying each reference sample was sent (0 in logs
    # written before the ground station led its stream)
    reference_lead_s: FloatArray = field(default_factory=lambda: np.zeros(0))
    # local_ned = plan_ned + this, as the ground station measured it (/tf); None: not said
    frame_offset_ned_m: tuple[float, float, float] | None = None
    phases: tuple[Phase, ...] = ()
    # stretches of a damaged file that were not read (byte range, why, messages held)
    skipped: tuple[Skipped, ...] = ()


def read_flight(path: str | Path) -> FlightLog:
    """Read ``path`` (MCAP or tlog, told apart by content). Raises LogReadError (one line)."""
    p = Path(path)
    try:
        data = p.read_bytes()
    except OSError as err:
        raise LogReadError(f"cannot read {p}: {err.strerror or err}") from None
    if _mcap_magic(data):
        return _read_mcap(p, data)
    if _looks_like_tlog(data):
        return _read_tlog(p)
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

class _Collector:
    """Gathers the decoded topics replay needs; skips the rest without parsing JSON."""

    def __init__(self) -> None:
        self.topics: dict[int, str] = {}
        self.rows: dict[str, list[tuple[int, int, bytes]]] = {
            t.name: [] for t in (T.LOCAL_POSITION, T.SETPOINT, T.MODE, T.EVENTS,
                                 T.PLAN_REFERENCE, T.TRUTH, T.TF, T.PHASE)}
        self.count = 0
        self.plan_text: bytes | None = None
        self.complete = False  # the footer was read
        self.metadata: dict[str, dict[str, str]] = {}

        self.by_channel: dict[int, list[tuple[int, int, bytes]]] = {}
        self.skipped: list[Skipped] = []  # stretches of a damaged file that were not read

    def handle(self, record: object) -> None:
        if isinstance(record, Message):
            self.count += 1
            rows = self.by_channel.get(record.channel_id)
            if rows is not None:
                rows.append((record.log_time, record.publish_time, record.data))
        elif isinstance(record, Channel):
            self.topics[record.id] = record.topic
            if record.topic in self.rows:
                self.by_channel[record.id] = self.rows[record.topic]
        elif isinstance(record, Attachment):
            if record.name == T.PLAN_ATTACHMENT_NAME:
                self.plan_text = record.data
        elif isinstance(record, Metadata):
            self.metadata[record.name] = dict(record.metadata)


_RECORD_HEAD = struct.Struct("<BQ")  # every record: opcode u8, body length u64
_MESSAGE_HEAD = struct.Struct("<HIQQ")  # Message: channel_id, sequence, log_time, publish_time
_INDEX_HEAD = struct.Struct("<HI")  # MessageIndex: channel_id, byte length of its array
_OUTER_READERS: dict[int, Any] = {Opcode.CHUNK: Chunk.read, Opcode.CHANNEL: Channel.read,
                                  Opcode.ATTACHMENT: Attachment.read,
                                  Opcode.METADATA: Metadata.read, Opcode.FOOTER: Footer.read}


def _scan(data: bytes | memoryview, col: _Collector, outer: bool) -> None:
    """Walk the records of one decompressed chunk (or of an unchunked file, ``outer``).

    MCAP spec: every record is opcode u8 + length u64 + body; a Message body starts with
    channel_id u16, sequence u32, log_time u64, publish_time u64, then the data. Messages
    are parsed only on the channels replay reads. A record that runs past the end raises
    EOFError: the data was cut there.
    """
    size = len(data)
    pos = len(MCAP_MAGIC) if outer else 0
    head, msg_head = _RECORD_HEAD.unpack_from, _MESSAGE_HEAD.unpack_from
    wanted = col.by_channel
    count = 0
    try:
        while pos < size:
            if pos + 9 > size:
                raise EOFError(f"record header cut at byte {pos}")
            opcode, length = head(data, pos)
            body = pos + 9
            end = body + length
            if end > size:
                raise EOFError(f"record at byte {pos} ({length} bytes) runs past the end")
            if opcode == Opcode.MESSAGE:
                count += 1
                channel, _, log_time, publish_time = msg_head(data, body)
                rows = wanted.get(channel)
                if rows is not None:
                    rows.append((log_time, publish_time, bytes(data[body + 22:end])))
            elif opcode == Opcode.CHANNEL:
                col.handle(Channel.read(ReadDataStream(io.BytesIO(data[body:end]))))
            pos = end
    finally:
        col.count += count


def _take_indexed(chunk: bytes, indexes: dict[int, tuple[int, int]],
                  file_data: bytes | memoryview, col: _Collector) -> None:
    """The wanted messages of a chunk, found through its MessageIndex records.

    MessageIndex (spec): channel_id u16, then an array (u32 byte length) of (log_time u64,
    offset u64), offset into the decompressed chunk. Jumping to the wanted messages skips
    the loop over the raw-frame and pose messages, most of a flight. A chunk whose index
    names a channel not seen yet (channels written inside chunks), or whose index does not
    match it (a damaged index: the chunk itself is CRC-checked), is walked in full.
    """
    if not indexes or any(ch not in col.topics for ch in indexes):
        _scan(chunk, col, outer=False)
        return
    head, msg_head = _RECORD_HEAD.unpack_from, _MESSAGE_HEAD.unpack_from
    taken: list[tuple[list[tuple[int, int, bytes]], tuple[int, int, bytes]]] = []
    count = 0
    try:
        for channel, (start, n) in indexes.items():
            count += n
            rows = col.by_channel.get(channel)
            if rows is None:
                continue
            entries = struct.unpack_from(f"<{2 * n}Q", file_data, start)
            for offset in entries[1::2]:
                opcode, length = head(chunk, offset)
                ch, _, log_time, publish_time = msg_head(chunk, offset + 9)
                if opcode != Opcode.MESSAGE or ch != channel or \
                        offset + 9 + length > len(chunk):
                    raise ValueError(f"message index of channel {channel} points at byte "
                                     f"{offset}, which holds no message of that channel")
                taken.append((rows, (log_time, publish_time,
                                     chunk[offset + 31:offset + 9 + length])))
    except (ValueError, struct.error, OverflowError):  # a damaged index: walk the chunk
        _scan(chunk, col, outer=False)
        return
    col.count += count
    for rows, row in taken:
        rows.append(row)


def _scan_file(data: bytes | memoryview, col: _Collector) -> str:
    """Walk the file's top-level records; chunks through their indexes where complete.

    A chunk is read through its MessageIndex records only once the record after them has
    been read whole (so the index run is complete); a chunk at the very end of a cut file
    is walked in full instead. A record that cannot be read (a damaged chunk, a length
    that runs past the end) is skipped to the next intact record (logs.mcap_recover), and
    the stretch goes to ``col.skipped``; when no intact record follows, the file was cut
    there and the reason is returned ("" when the footer was read).
    """
    size = len(data)
    pos = len(MCAP_MAGIC)
    pending: bytes | None = None  # a decompressed chunk waiting for its message indexes
    indexes: dict[int, tuple[int, int]] = {}
    lost: Skipped | None = None  # a damaged chunk whose message indexes may follow

    def flush_pending(complete_index: bool) -> None:
        """The pending chunk's messages: through its indexes once the record after them
        was read whole, else (a cut or damaged index run) by walking the chunk."""
        nonlocal pending
        if pending is not None:
            if complete_index:
                _take_indexed(pending, indexes, data, col)
            else:
                _scan(pending, col, outer=False)
            pending = None

    while pos < size:
        found = record_at(data, pos)
        try:
            if found is None:
                raise EOFError(f"record at byte {pos} runs past the end" if pos + 9 <= size
                               else f"record header cut at byte {pos}")
            opcode, body, end = found
            if opcode != Opcode.CHUNK and not intact_at(data, pos):
                # No record begins where this one ends: this one's length is damaged (and
                # would carry the walk into the middle of what follows) if an intact
                # record starts inside it; else the damage is in the next one.
                resumed = next_intact_record(data, pos + 1)
                if resumed is not None and resumed < end:
                    raise ValueError(f"record at byte {pos} runs over the next intact one")
            if opcode == Opcode.MESSAGE_INDEX:
                channel, array_bytes = _INDEX_HEAD.unpack_from(data, body)
                if 6 + array_bytes > end - body or array_bytes % 16:
                    raise ValueError(f"malformed message index at byte {pos}")
                if pending is not None:
                    indexes[channel] = (body + 6, array_bytes // 16)
                elif lost is not None:  # the index of a chunk that was skipped
                    lost = dataclasses.replace(lost, messages=(lost.messages or 0)
                                               + array_bytes // 16)
                    col.skipped[-1] = lost
                pos = end
                continue
            flush_pending(complete_index=True)
            lost = None
            if opcode == Opcode.CHUNK:
                try:
                    pending, indexes = chunk_records(data, pos), {}
                except ChunkDamaged as err:
                    pos = _resync(data, pos, str(err), col)
                    lost = col.skipped[-1] if col.skipped else None
                    continue
            elif opcode == Opcode.MESSAGE:
                col.count += 1
                channel, _, log_time, publish_time = _MESSAGE_HEAD.unpack_from(data, body)
                rows = col.by_channel.get(channel)
                if rows is not None:
                    rows.append((log_time, publish_time, bytes(data[body + 22:end])))
            elif opcode == Opcode.ATTACHMENT and not attachment_intact(data, body, end):
                raise ValueError("attachment CRC mismatch")
            elif opcode in _OUTER_READERS:
                record = _OUTER_READERS[opcode](ReadDataStream(io.BytesIO(data[body:end])))
                if isinstance(record, Footer):
                    col.complete = True
                    return ""
                col.handle(record)
            pos = end
        except Exception as err:  # this record is unreadable: damage, or the cut
            flush_pending(complete_index=False)
            why = f"{type(err).__name__}: {err}" if str(err) else type(err).__name__
            resumed = next_intact_record(data, pos + 1)
            if resumed is None:
                return why
            pos = _resync(data, pos, why, col, resumed)
    flush_pending(complete_index=False)
    return "file ends early"


def _resync(data: bytes | memoryview, pos: int, why: str, col: _Collector,
            resumed: int | None = None) -> int:
    """Skip from the damaged record at ``pos`` to the next intact one (or the end)."""
    if resumed is None:
        resumed = next_intact_record(data, pos + 1)
    end = len(data) if resumed is None else resumed
    col.skipped.append(Skipped(pos, end, why))
    return end


def _read_by_summary(data: bytes | memoryview, summary: Summary, col: _Collector) -> None:
    """Read what the summary indexes, each chunk where its ChunkIndex says: damage in one
    costs that one only (and its messages are counted from its MessageIndex records)."""
    for channel in summary.channels:
        col.handle(channel)
    indexed: tuple[AttachmentIndex | MetadataIndex, ...] = (*summary.attachments,
                                                            *summary.metadata)
    for index in indexed:
        found = record_at(data, index.offset)
        kind = "attachment" if isinstance(index, AttachmentIndex) else "metadata"
        try:
            if found is None or found[2] - index.offset != index.length:
                raise ValueError(f"no {kind} record where the summary says")
            opcode, body, end = found
            if opcode == Opcode.ATTACHMENT and not attachment_intact(data, body, end):
                raise ValueError("attachment CRC mismatch")
            if opcode not in (Opcode.ATTACHMENT, Opcode.METADATA):
                raise ValueError(f"no {kind} record where the summary says")
            col.handle(_OUTER_READERS[opcode](ReadDataStream(io.BytesIO(data[body:end]))))
        except Exception as err:
            col.skipped.append(Skipped(index.offset, index.offset + index.length,
                                       f"{kind} {index.name!r}: {err}"))
    for chunk in summary.chunks:
        start, end = chunk.chunk_start_offset, chunk.chunk_start_offset + chunk.chunk_length
        indexes = _chunk_indexes(data, chunk)
        try:
            found = record_at(data, start)
            if found is None or found[2] != end:
                raise ChunkDamaged("chunk record not where the summary says")
            raw = chunk_records(data, start)
        except ChunkDamaged as err:
            held = None if indexes is None else sum(n for _, n in indexes.values())
            col.skipped.append(Skipped(start, end, str(err), held))
            continue
        if indexes is None:
            _scan(raw, col, outer=False)
        else:
            _take_indexed(raw, indexes, data, col)
    col.complete = True


def _chunk_indexes(data: bytes | memoryview, chunk: ChunkIndex
                   ) -> dict[int, tuple[int, int]] | None:
    """The chunk's MessageIndex arrays, {channel: (array start, entries)}; None when one
    of them is not where the ChunkIndex says, or not whole."""
    out = {}
    for channel, offset in chunk.message_index_offsets.items():
        found = record_at(data, offset)
        if found is None or found[0] != Opcode.MESSAGE_INDEX:
            return None
        _, body, end = found
        ch, array_bytes = _INDEX_HEAD.unpack_from(data, body)
        if ch != channel or 6 + array_bytes != end - body or array_bytes % 16:
            return None
        out[channel] = (body + 6, array_bytes // 16)
    return out


def _read_mcap(path: Path, data: bytes) -> FlightLog:
    col = _Collector()
    if not data.startswith(MCAP_MAGIC):
        col.skipped.append(Skipped(0, len(MCAP_MAGIC), "MCAP magic damaged"))
    view = memoryview(data)
    summary, no_summary = read_summary(view)
    failure = ""
    if summary is not None and summary.chunks:
        _read_by_summary(view, summary, col)
    else:
        failure = _scan_file(view, col)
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
    track = _track_from_json(anchor_rows)
    if len(track) == 0 and col.rows[T.TRUTH.name]:
        anchor_rows = col.rows[T.TRUTH.name]
        track = _track_from_json(anchor_rows)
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
    return FlightLog(source=path, format="mcap", complete=complete, track=track,
                     setpoints=_setpoints_from_json(col.rows[T.SETPOINT.name]),
                     modes=modes, events=events, reference_t_s=ref_t,
                     reference_t_plan_s=ref_plan, plan=plan, message_count=col.count,
                     metadata=col.metadata, warnings=tuple(warnings),
                     reference_position_ned_m=ref_pos, reference_lead_s=ref_lead,
                     frame_offset_ned_m=_plan_frame_offset(col.rows[T.TF.name]),
                     phases=phases, skipped=tuple(col.skipped))


def _damage_warning(path: Path, col: _Collector, no_summary: str) -> str:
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


def _plan_frame_offset(rows: list[tuple[int, int, bytes]]) -> tuple[float, float, float] | None:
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


def _before_first_stamp(rows: list[tuple[int, int, bytes]],
                        first: tuple[int, int] | None) -> list[tuple[int, int, bytes]]:
    """Vehicle time of messages recorded before the first vehicle stamp.

    The recorder could only guess those (host time since it opened); now that the first
    stamp is known, count back from it by host time.
    """
    if first is None:
        return rows
    log0, vehicle0 = first
    return [(log, vehicle0 + (log - log0) if log <= log0 else pub, data)
            for log, pub, data in rows]


def _track_from_json(rows: list[tuple[int, int, bytes]]) -> Track:
    if not rows:
        empty = np.zeros((0, 3))
        return Track(np.zeros(0), empty, empty.copy())
    t = np.array([stamp for _, stamp, _ in rows], dtype=float) / 1e9
    # numpy reads JSON null (None) as NaN when the dtype is float
    pv = np.array([b["position_ned_m"] + b["velocity_ned_m_s"] for b in _loads_all(rows)],
                  dtype=float).reshape(-1, 6)
    return _sorted_track(t, pv[:, :3], pv[:, 3:])


def _loads_all(rows: list[tuple[int, int, bytes]]) -> list[Any]:
    """Decode many JSON messages in one call (one array), much faster than one by one."""
    return list(json.loads(b"[" + b",".join(data for _, _, data in rows) + b"]"))


def _sorted_track(t: FloatArray, p: FloatArray, v: FloatArray) -> Track:
    """Time order, one sample per time stamp (a message heard twice counts once)."""
    order = np.argsort(t, kind="stable")
    t, p, v = t[order], p[order], v[order]
    keep = np.concatenate([[True], np.diff(t) > 0]) if t.size else np.zeros(0, bool)
    keep &= np.all(np.isfinite(p), axis=1)
    return Track(t[keep], p[keep], v[keep])


def _setpoints_from_json(rows: list[tuple[int, int, bytes]]) -> Setpoints:
    bodies = _loads_all(rows)
    t = np.array([stamp for _, stamp, _ in rows], dtype=float) / 1e9
    vals = np.array([[b["x"], b["y"], b["z"], b["vx"], b["vy"], b["vz"], b["afx"], b["afy"],
                      b["afz"], b["yaw"]] for b in bodies], dtype=float).reshape(-1, 10)
    mask = np.array([b["type_mask"] for b in bodies], dtype=np.int64)
    seq = np.array([b["sequence"] for b in bodies], dtype=np.int64)
    return _make_setpoints(t, vals, mask, seq)


def _make_setpoints(t: FloatArray, vals: FloatArray, mask: IntArray, seq: IntArray) -> Setpoints:
    for col, bit in enumerate(_IGNORED_BY):
        vals[(mask & bit) != 0, col] = np.nan
    order = np.argsort(t, kind="stable")
    vals = vals[order]
    return Setpoints(t_s=t[order], position_ned_m=vals[:, 0:3], velocity_ned_m_s=vals[:, 3:6],
                     accel_ned_m_s2=vals[:, 6:9], yaw_rad=vals[:, 9], type_mask=mask[order],
                     sequence=seq[order])


# ---- tlog --------------------------------------------------------------------------
def _looks_like_tlog(data: bytes) -> bool:
    """A timestamp within 1990..2100 in µs, then a MAVLink 1 (0xFE) or 2 (0xFD) frame."""
    if len(data) < 8 + 8:
        return False
    (stamp_us,) = struct.unpack(">Q", data[:8])
    return data[8] in (0xFD, 0xFE) and 631_152_000_000_000 < stamp_us < 4_102_444_800_000_000


def _read_tlog(path: Path) -> FlightLog:
    from pymavlink import mavutil

    # mavlogfile directly: mavlink_connection() picks its reader by file extension.
    conn: Any = mavutil.mavlogfile(str(path), robust_parsing=True)
    positions: dict[int, list[tuple[float, float, list[float]]]] = {}
    setpoints: list[tuple[float, list[float], int, int]] = []
    beats: list[tuple[float, int, Any]] = []
    texts: list[tuple[float, int, int, str]] = []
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
        track = _sorted_track(boot.copy(), pv[:, :3], pv[:, 3:])
        to_vehicle = _host_to_vehicle(host, boot)
    sp_t = to_vehicle(np.array([s[0] for s in setpoints], dtype=float))
    sp = _make_setpoints(sp_t, np.array([s[1] for s in setpoints], dtype=float).reshape(-1, 10),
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
            modes.append(ModeChange(t_v, mavutil.mode_string_v10(hb), bool(key[0] & 128)))
    sev = {0: 5, 1: 5, 2: 5, 3: 4, 4: 3, 5: 2, 6: 2, 7: 1}
    events = tuple(Event(float(to_vehicle(np.array([h]))[0]), sev.get(s, 0), txt)
                   for h, _, s, txt in texts)
    return FlightLog(source=path, format="tlog", complete=True, track=track, setpoints=sp,
                     modes=tuple(modes), events=events, reference_t_s=np.zeros(0),
                     reference_t_plan_s=np.zeros(0), plan=None, message_count=count)


def _host_to_vehicle(host_s: FloatArray, boot_s: FloatArray) -> Callable[[FloatArray], FloatArray]:
    """Host time -> vehicle time: last vehicle stamp at or before, plus host time since."""
    order = np.argsort(host_s, kind="stable")
    h, b = host_s[order], boot_s[order]

    def convert(t: FloatArray) -> FloatArray:
        k = np.clip(np.searchsorted(h, t, side="right") - 1, 0, max(h.size - 1, 0))
        return np.asarray(b[k] + (t - h[k]))

    return convert
