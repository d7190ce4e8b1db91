"""Walking an MCAP file's records for what replay needs: by its summary, or record by
record past damage (logs/mcap_recover.py has the byte-level tests of "intact").

MCAP spec: every record is opcode u8 + length u64 + body; a Message body starts with
channel_id u16, sequence u32, log_time u64, publish_time u64, then the data. Messages are
parsed only on the channels replay reads; a chunk is read through its MessageIndex
records where they are whole, else walked in full. (mcap's own ``make_reader`` reads
garbage as the footer of a cut file, hence this walk.)
"""

from __future__ import annotations

import dataclasses
import io
import struct
from typing import Any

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

from logs import topics as T
from logs.mcap_recover import (
    ChunkDamaged,
    Skipped,
    Summary,
    attachment_intact,
    chunk_records,
    intact_at,
    next_intact_record,
    record_at,
)

MCAP_MAGIC = b"\x89MCAP0\r\n"


class Collector:
    """Gathers the decoded topics replay needs; skips the rest without parsing JSON."""

    def __init__(self) -> None:
        self.topics: dict[int, str] = {}
        self.rows: dict[str, list[tuple[int, int, bytes]]] = {
            t.name: [] for t in (T.LOCAL_POSITION, T.SETPOINT, T.MODE, T.EVENTS,
                                 T.PLAN_REFERENCE, T.TRUTH, T.TF, T.PHASE, T.ATTITUDE)}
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


def _scan(data: bytes | memoryview, col: Collector, outer: bool) -> None:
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
                  file_data: bytes | memoryview, col: Collector) -> None:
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


def walk_file(data: bytes | memoryview, col: Collector) -> str:
    """Walk the file's top-level records; chunks through their indexes where complete.

    A chunk is read through its MessageIndex records only once the record after them has
    been read whole (so the index run is complete); a chunk at the very end of a cut file
    is walked in full instead. A record that cannot be read (a damaged chunk, a length
    that runs past the end) is skipped to the next intact record (logs.mcap_recover), and
    the stretch goes to ``col.skipped``; when no intact record follows, the file was cut
    there and the reason is returned ("" when the footer was read).
    """
    return _FileWalk(data, col).run()


class _FileWalk:
    def __init__(self, data: bytes | memoryview, col: Collector) -> None:
        self.data, self.col = data, col
        self.pending: bytes | None = None  # a decompressed chunk waiting for its indexes
        self.indexes: dict[int, tuple[int, int]] = {}
        self.lost: Skipped | None = None  # a damaged chunk whose message indexes may follow

    def run(self) -> str:
        data, pos = self.data, len(MCAP_MAGIC)
        while pos < len(data):
            try:
                found = record_at(data, pos)
                if found is None:
                    raise EOFError(f"record at byte {pos} runs past the end"
                                   if pos + 9 <= len(data) else f"record header cut at byte {pos}")
                end = self._record(pos, *found)
                if end is None:
                    return ""  # the footer
                pos = end
            except Exception as err:  # this record is unreadable: damage, or the cut
                self._flush(complete_index=False)
                why = f"{type(err).__name__}: {err}" if str(err) else type(err).__name__
                resumed = next_intact_record(data, pos + 1)
                if resumed is None:
                    return why
                pos = _resync(data, pos, why, self.col, resumed)
        self._flush(complete_index=False)
        return "file ends early"

    def _flush(self, complete_index: bool) -> None:
        """The pending chunk's messages: through its indexes once the record after them
        was read whole, else (a cut or damaged index run) by walking the chunk."""
        if self.pending is not None:
            if complete_index:
                _take_indexed(self.pending, self.indexes, self.data, self.col)
            else:
                _scan(self.pending, self.col, outer=False)
            self.pending = None

    def _record(self, pos: int, opcode: int, body: int, end: int) -> int | None:
        """Take the record at ``pos``; where the walk goes on (None: the footer was read)."""
        data, col = self.data, self.col
        if opcode != Opcode.CHUNK and not intact_at(data, pos):
            # No record begins where this one ends: this one's length is damaged (and
            # would carry the walk into the middle of what follows) if an intact record
            # starts inside it; else the damage is in the next one.
            resumed = next_intact_record(data, pos + 1)
            if resumed is not None and resumed < end:
                raise ValueError(f"record at byte {pos} runs over the next intact one")
        if opcode == Opcode.MESSAGE_INDEX:
            self._message_index(pos, body, end)
            return end
        self._flush(complete_index=True)
        self.lost = None
        if opcode == Opcode.CHUNK:
            try:
                self.pending, self.indexes = chunk_records(data, pos), {}
            except ChunkDamaged as err:
                resumed_at = _resync(data, pos, str(err), col)
                self.lost = col.skipped[-1] if col.skipped else None
                return resumed_at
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
                return None
            col.handle(record)
        return end

    def _message_index(self, pos: int, body: int, end: int) -> None:
        channel, array_bytes = _INDEX_HEAD.unpack_from(self.data, body)
        if 6 + array_bytes > end - body or array_bytes % 16:
            raise ValueError(f"malformed message index at byte {pos}")
        if self.pending is not None:
            self.indexes[channel] = (body + 6, array_bytes // 16)
        elif self.lost is not None:  # the index of a chunk that was skipped
            self.lost = dataclasses.replace(self.lost, messages=(self.lost.messages or 0)
                                            + array_bytes // 16)
            self.col.skipped[-1] = self.lost


def _resync(data: bytes | memoryview, pos: int, why: str, col: Collector,
            resumed: int | None = None) -> int:
    """Skip from the damaged record at ``pos`` to the next intact one (or the end)."""
    if resumed is None:
        resumed = next_intact_record(data, pos + 1)
    end = len(data) if resumed is None else resumed
    col.skipped.append(Skipped(pos, end, why))
    return end


def read_by_summary(data: bytes | memoryview, summary: Summary, col: Collector) -> None:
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
