"""Reading past damage in an MCAP file: the summary's indexes, and resync on the next
intact record. Bytes only; what is collected from them is logs.reader's business.

MCAP (mcap.dev/spec) frames every record as opcode u8 + body length u64 + body, with no
marker between records and no checksum on most of them; a Chunk carries a CRC-32 of its
uncompressed records, an Attachment one of its own fields, the summary one over itself
and the footer's fields. So:

* ``read_summary(data)``: the summary (schemas, channels, chunk, attachment and metadata
  indexes) when the footer and the summary check out (CRC, when one was written); then
  every chunk is read where its ChunkIndex says, and a damaged one costs that chunk only.
* ``next_intact_record(data, start)``: without a usable summary, the offset of the next
  record that is whole: its opcode known, its length inside the file, a chunk's CRC or an
  attachment's CRC verified, any other record followed by a plausible record header. A
  random byte passes the header test with odds of about 2^-40 (a u64 length's top bytes
  must be zero), a chunk's with 2^-32 more.
* ``chunk_records(data, pos)``: the decompressed, CRC-checked records of the chunk at
  ``pos``, or ``ChunkDamaged`` saying why not.
"""

from __future__ import annotations

import io
import re
import struct
import zlib
from dataclasses import dataclass, field

from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.records import (
    AttachmentIndex,
    Channel,
    Chunk,
    ChunkIndex,
    Footer,
    MetadataIndex,
    Schema,
)

MAGIC = b"\x89MCAP0\r\n"
_HEAD = struct.Struct("<BQ")  # opcode, body length
_FOOTER_BODY = 8 + 8 + 4
_KNOWN = frozenset(int(op) for op in Opcode)
# where a scan may pick up again (Message records outside chunks are not written by
# mintraj's writer and, unchecked, could not be told from noise)
_RESYNC = frozenset(int(op) for op in (
    Opcode.CHUNK, Opcode.MESSAGE_INDEX, Opcode.CHANNEL, Opcode.SCHEMA, Opcode.ATTACHMENT,
    Opcode.METADATA, Opcode.DATA_END, Opcode.FOOTER, Opcode.MESSAGE))
MAX_UNCOMPRESSED = 1 << 28  # 256 MiB: a larger declared chunk is a damaged size field


class ChunkDamaged(ValueError):
    """A chunk record that cannot be used: bad structure, compression or CRC."""


@dataclass(frozen=True)
class Skipped:
    """A stretch of the file that was not read: bytes [start, end), why, and how many
    messages it held when an index says (None: unknown)."""

    start: int
    end: int
    reason: str
    messages: int | None = None

    def describe(self) -> str:
        held = "" if self.messages is None else f", {self.messages} messages"
        return f"bytes {self.start}-{self.end} ({self.reason}{held})"


@dataclass(frozen=True)
class Summary:
    schemas: tuple[Schema, ...]
    channels: tuple[Channel, ...]
    chunks: tuple[ChunkIndex, ...]
    attachments: tuple[AttachmentIndex, ...]
    metadata: tuple[MetadataIndex, ...]
    message_count: int | None = None
    notes: tuple[str, ...] = field(default=())


def record_at(data: bytes | memoryview, pos: int) -> tuple[int, int, int] | None:
    """(opcode, body start, end) of a record whose header is at ``pos`` and whose body
    lies inside ``data``; None if it cannot be one."""
    if pos + 9 > len(data):
        return None
    opcode, length = _HEAD.unpack_from(data, pos)
    end = pos + 9 + length
    if opcode not in _KNOWN or end > len(data):
        return None
    return opcode, pos + 9, end


def _plausible_next(data: bytes | memoryview, pos: int) -> bool:
    return pos == len(data) or record_at(data, pos) is not None or \
        bytes(data[pos:pos + 8]) == MAGIC


def chunk_records(data: bytes | memoryview, pos: int) -> bytes:
    """The records inside the chunk at ``pos``, decompressed and CRC-checked."""
    found = record_at(data, pos)
    if found is None or found[0] != Opcode.CHUNK:
        raise ChunkDamaged(f"no chunk record at byte {pos}")
    _, body, end = found
    try:
        chunk = Chunk.read(ReadDataStream(io.BytesIO(data[body:end])))
    except Exception as err:
        raise ChunkDamaged(f"chunk fields unreadable ({type(err).__name__})") from None
    if chunk.uncompressed_size > MAX_UNCOMPRESSED:
        raise ChunkDamaged(f"chunk declares {chunk.uncompressed_size} bytes")
    try:
        if chunk.compression == "zstd":
            import zstandard

            raw = zstandard.ZstdDecompressor().decompress(
                chunk.data, max_output_size=chunk.uncompressed_size)
        elif chunk.compression == "lz4":
            import lz4.frame

            raw = lz4.frame.decompress(chunk.data)
        elif chunk.compression == "":
            raw = bytes(chunk.data)
        else:
            raise ChunkDamaged(f"unknown compression {chunk.compression[:20]!r}")
    except ChunkDamaged:
        raise
    except Exception as err:
        raise ChunkDamaged(f"chunk does not decompress ({type(err).__name__})") from None
    if len(raw) != chunk.uncompressed_size:
        raise ChunkDamaged(f"chunk decompresses to {len(raw)} bytes, "
                           f"{chunk.uncompressed_size} declared")
    if chunk.uncompressed_crc != 0 and zlib.crc32(raw) != chunk.uncompressed_crc:
        raise ChunkDamaged("chunk CRC mismatch")
    return raw


def attachment_intact(data: bytes | memoryview, body: int, end: int) -> bool:
    """An Attachment record's own CRC (spec: of every field before it), when written."""
    if end - body < 4:
        return False
    (crc,) = struct.unpack_from("<I", data, end - 4)
    return crc == 0 or zlib.crc32(data[body:end - 4]) == crc


def intact_at(data: bytes | memoryview, pos: int, resync: bool = False) -> bool:
    """Is there a whole record at ``pos`` (see the module's note on the odds)? ``resync``:
    only of the kinds a scan may pick up again at."""
    found = record_at(data, pos)
    if found is None or (resync and found[0] not in _RESYNC):
        return False
    opcode, body, end = found
    if opcode == Opcode.CHUNK:
        try:
            chunk_records(data, pos)
        except ChunkDamaged:
            return False
        return True
    if opcode == Opcode.ATTACHMENT:
        return attachment_intact(data, body, end) and _plausible_next(data, end)
    if opcode == Opcode.FOOTER:
        return end - body == _FOOTER_BODY and bytes(data[end:end + 8]) == MAGIC
    if opcode == Opcode.MESSAGE_INDEX:
        if end - body < 6:
            return False
        (array_bytes,) = struct.unpack_from("<I", data, body + 2)
        if array_bytes % 16 or 6 + array_bytes != end - body:
            return False
    return _plausible_next(data, end)


_RESYNC_BYTE = re.compile(b"[" + b"".join(re.escape(bytes([op])) for op in sorted(_RESYNC))
                          + b"]")


def next_intact_record(data: bytes | memoryview, start: int) -> int | None:
    """The offset of the first whole record at or after ``start`` (None: none left)."""
    whole = isinstance(data, memoryview) and isinstance(data.obj, bytes) and \
        len(data.obj) == len(data)
    view = data.obj if whole else bytes(data)  # type: ignore[union-attr]
    for match in _RESYNC_BYTE.finditer(view, start):
        if intact_at(data, match.start(), resync=True):
            return match.start()
    return None


def read_summary(data: bytes | memoryview) -> tuple[Summary | None, str]:
    """The summary section if the file has a whole one; else (None, why not)."""
    size = len(data)
    footer_pos = size - len(MAGIC) - 9 - _FOOTER_BODY
    if footer_pos < len(MAGIC) or bytes(data[size - len(MAGIC):]) != MAGIC:
        return None, "no footer"
    found = record_at(data, footer_pos)
    if found is None or found[0] != Opcode.FOOTER or found[2] != size - len(MAGIC):
        return None, "footer damaged"
    footer = Footer.read(ReadDataStream(io.BytesIO(data[found[1]:found[2]])))
    if footer.summary_start == 0:
        return None, "no summary section"
    if not len(MAGIC) <= footer.summary_start <= footer_pos:
        return None, "footer damaged (summary offset)"
    if footer.summary_crc != 0 and zlib.crc32(
            data[footer.summary_start:footer_pos + 1 + 8 + 8 + 8]) != footer.summary_crc:
        return None, "summary CRC mismatch"
    readers = {Opcode.SCHEMA: Schema.read, Opcode.CHANNEL: Channel.read,
               Opcode.CHUNK_INDEX: ChunkIndex.read,
               Opcode.ATTACHMENT_INDEX: AttachmentIndex.read,
               Opcode.METADATA_INDEX: MetadataIndex.read}
    found_records: dict[int, list[object]] = {op: [] for op in readers}
    message_count = None
    pos = footer.summary_start
    try:
        while pos < footer_pos:
            rec = record_at(data, pos)
            if rec is None or rec[2] > footer_pos:
                return None, f"summary record at byte {pos} unreadable"
            opcode, body, end = rec
            stream = ReadDataStream(io.BytesIO(data[body:end]))
            if opcode in readers:
                found_records[opcode].append(readers[Opcode(opcode)](stream))
            elif opcode == Opcode.STATISTICS:
                (message_count,) = struct.unpack_from("<Q", data, body)
            pos = end
    except Exception as err:
        return None, f"summary unreadable ({type(err).__name__})"
    chunks = sorted((c for c in found_records[Opcode.CHUNK_INDEX]
                     if isinstance(c, ChunkIndex)), key=lambda c: c.chunk_start_offset)
    return Summary(
        schemas=tuple(r for r in found_records[Opcode.SCHEMA] if isinstance(r, Schema)),
        channels=tuple(r for r in found_records[Opcode.CHANNEL] if isinstance(r, Channel)),
        chunks=tuple(chunks),
        attachments=tuple(r for r in found_records[Opcode.ATTACHMENT_INDEX]
                          if isinstance(r, AttachmentIndex)),
        metadata=tuple(r for r in found_records[Opcode.METADATA_INDEX]
                       if isinstance(r, MetadataIndex)),
        message_count=message_count), ""
