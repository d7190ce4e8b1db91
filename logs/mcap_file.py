"""The recorder's MCAP writer: mcap's own record classes, with a lean path for messages.

Every record except Message is built by the ``mcap`` library's record classes
(``mcap.records``) and its ``RecordBuilder``, so headers, chunks, indexes, summary and
footer are laid out by the library's code. Messages, the only record written tens of
thousands of times a second, are packed straight into the open chunk's buffer (MCAP spec,
Message record: opcode 0x05, u64 length, channel_id u16, sequence u32, log_time u64,
publish_time u64, data), with the per-channel message index kept as plain tuples and
packed in one call per chunk.
``mcap.writer.Writer`` builds a record object per message and writes it field by field;
that alone costs more than the whole recorder does here (bench/logs_bench.py compares).

Layout: magic, Header, then Schema and Channel records in the data section (before any
chunk, so a file cut anywhere after them still names its channels), chunks each followed
by their MessageIndex records, Attachment and Metadata records between chunks, DataEnd,
then the summary (schemas, channels, statistics, chunk/attachment/metadata indexes,
summary offsets), Footer and magic, as ``mcap.writer.Writer.finish`` writes them.
"""

from __future__ import annotations

import struct
import zlib
from collections import defaultdict
from collections.abc import Callable
from typing import IO

from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (
    Attachment,
    AttachmentIndex,
    Channel,
    Chunk,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    McapRecord,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
    SummaryOffset,
)

MAGIC = b"\x89MCAP0\r\n"
_MESSAGE = struct.Struct("<BQHIQQ")  # opcode, record length, channel, sequence, times


def _compressor(name: str) -> Callable[[bytes], bytes] | None:
    if name == "zstd":
        import zstandard

        return zstandard.ZstdCompressor().compress
    if name == "lz4":
        import lz4.frame

        return lz4.frame.compress
    if name == "":
        return None
    raise ValueError(f"compression must be zstd, lz4 or none, got {name!r}")


class McapFileWriter:
    """Append-only MCAP writer (not thread-safe: the recorder holds its lock around it)."""

    def __init__(self, stream: IO[bytes], chunk_size: int = 32 * 1024,
                 compression: str = "zstd") -> None:
        self._out = stream
        self._pos = 0
        self._builder = RecordBuilder()
        self._chunk_size = chunk_size
        self._compression = compression
        self._compress = _compressor(compression)
        self._chunk = bytearray()
        self._chunk_messages = 0
        self._chunk_start = 0
        self._chunk_end = 0
        self._index: defaultdict[int, list[tuple[int, int]]] = defaultdict(list)
        self._schemas: list[Schema] = []
        self._channels: list[Channel] = []
        self._chunk_indexes: list[ChunkIndex] = []
        self._attachment_indexes: list[AttachmentIndex] = []
        self._metadata_indexes: list[MetadataIndex] = []
        self._per_channel: defaultdict[int, int] = defaultdict(int)
        self._message_count = 0
        self._start_time: int | None = None
        self._end_time = 0

    # ---- low level --------------------------------------------------------------------
    def _raw(self, data: bytes | bytearray) -> None:
        self._out.write(data)
        self._pos += len(data)

    def _record(self, record: McapRecord) -> tuple[int, int]:
        """Write one record now; returns (offset, length)."""
        record.write(self._builder)
        data = self._builder.end()
        offset = self._pos
        self._raw(data)
        return offset, len(data)

    # ---- API ----------------------------------------------------------------------
    def start(self, profile: str, library: str) -> None:
        self._raw(MAGIC)
        self._record(Header(profile=profile, library=library))

    def register_schema(self, name: str, encoding: str, data: bytes) -> int:
        schema = Schema(id=len(self._schemas) + 1, name=name, encoding=encoding, data=data)
        self._schemas.append(schema)
        self._record(schema)
        return schema.id

    def register_channel(self, topic: str, message_encoding: str, schema_id: int,
                         metadata: dict[str, str] | None = None) -> int:
        channel = Channel(id=len(self._channels) + 1, topic=topic, schema_id=schema_id,
                          message_encoding=message_encoding, metadata=dict(metadata or {}))
        self._channels.append(channel)
        self._record(channel)
        return channel.id

    def add_message(self, channel_id: int, log_time: int, data: bytes, publish_time: int,
                    sequence: int = 0) -> None:
        chunk = self._chunk
        if self._chunk_messages == 0:
            self._chunk_start = self._chunk_end = log_time
        elif log_time < self._chunk_start:
            self._chunk_start = log_time
        if log_time > self._chunk_end:
            self._chunk_end = log_time
        self._index[channel_id].append((log_time, len(chunk)))
        chunk += _MESSAGE.pack(Opcode.MESSAGE, 22 + len(data), channel_id, sequence, log_time,
                               publish_time)
        chunk += data
        self._chunk_messages += 1
        self._per_channel[channel_id] += 1
        if len(chunk) >= self._chunk_size:
            self._finish_chunk()

    def add_attachment(self, create_time: int, log_time: int, name: str, media_type: str,
                       data: bytes) -> None:
        self._finish_chunk()  # keep the data section in log-time order
        offset, length = self._record(Attachment(create_time=create_time, log_time=log_time,
                                                 name=name, media_type=media_type, data=data))
        self._attachment_indexes.append(AttachmentIndex(
            offset=offset, length=length, log_time=log_time, create_time=create_time,
            data_size=len(data), name=name, media_type=media_type))

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        self._finish_chunk()
        offset, length = self._record(Metadata(name=name, metadata=dict(data)))
        self._metadata_indexes.append(MetadataIndex(offset=offset, length=length, name=name))

    def flush(self) -> None:
        """Close the open chunk and hand everything to the operating system."""
        self._finish_chunk()
        self._out.flush()

    def _finish_chunk(self) -> None:
        if self._chunk_messages == 0:
            return
        raw = bytes(self._chunk)
        packed = raw if self._compress is None else self._compress(raw)
        chunk_offset, chunk_length = self._record(Chunk(
            compression=self._compression, data=packed, message_start_time=self._chunk_start,
            message_end_time=self._chunk_end, uncompressed_crc=zlib.crc32(raw),
            uncompressed_size=len(raw)))
        offsets: dict[int, int] = {}
        index_start = self._pos
        for channel_id, records in self._index.items():
            # MessageIndex (spec): opcode 0x07, length, channel_id u16, then an array
            # (u32 byte length) of (log_time u64, offset u64); packed in one call.
            offsets[channel_id] = self._pos
            flat = [v for pair in records for v in pair]
            size = 16 * len(records)
            self._raw(struct.pack(f"<BQHI{2 * len(records)}Q", Opcode.MESSAGE_INDEX,
                                  2 + 4 + size, channel_id, size, *flat))
        self._chunk_indexes.append(ChunkIndex(
            message_start_time=self._chunk_start, message_end_time=self._chunk_end,
            chunk_start_offset=chunk_offset, chunk_length=chunk_length,
            message_index_offsets=offsets, message_index_length=self._pos - index_start,
            compression=self._compression, compressed_size=len(packed),
            uncompressed_size=len(raw)))
        self._message_count += self._chunk_messages
        if self._start_time is None or self._chunk_start < self._start_time:
            self._start_time = self._chunk_start
        self._end_time = max(self._end_time, self._chunk_end)
        self._chunk = bytearray()
        self._chunk_messages = 0
        self._index = defaultdict(list)

    def finish(self) -> None:
        """Last chunk, DataEnd, summary, footer, magic (as mcap.writer.Writer.finish)."""
        self._finish_chunk()
        self._record(DataEnd(data_section_crc=0))
        summary_start = self._pos
        builder = RecordBuilder()
        offsets: list[SummaryOffset] = []

        def group(opcode: Opcode, records: list[McapRecord]) -> None:
            if not records:
                return
            start = builder.count
            for record in records:
                record.write(builder)
            offsets.append(SummaryOffset(group_opcode=opcode, group_start=summary_start + start,
                                         group_length=builder.count - start))

        group(Opcode.SCHEMA, list(self._schemas))
        group(Opcode.CHANNEL, list(self._channels))
        group(Opcode.STATISTICS, [Statistics(
            message_count=self._message_count, schema_count=len(self._schemas),
            channel_count=len(self._channels),
            attachment_count=len(self._attachment_indexes),
            metadata_count=len(self._metadata_indexes), chunk_count=len(self._chunk_indexes),
            message_start_time=self._start_time or 0, message_end_time=self._end_time,
            channel_message_counts=dict(self._per_channel))])
        group(Opcode.CHUNK_INDEX, list(self._chunk_indexes))
        group(Opcode.ATTACHMENT_INDEX, list(self._attachment_indexes))
        group(Opcode.METADATA_INDEX, list(self._metadata_indexes))
        summary_offset_start = summary_start + builder.count
        for offset in offsets:
            offset.write(builder)
        summary = builder.end()
        # Footer CRC: the summary section and the footer's fields before the CRC (spec).
        crc = zlib.crc32(struct.pack("<BQQQ", Opcode.FOOTER, 8 + 8 + 4, summary_start,
                                     summary_offset_start), zlib.crc32(summary))
        self._raw(summary)
        self._record(Footer(summary_start=summary_start,
                            summary_offset_start=summary_offset_start, summary_crc=crc))
        self._raw(MAGIC)
        self._out.flush()
