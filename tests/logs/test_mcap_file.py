"""The recorder's MCAP writer, checked with the mcap library's readers and the spec."""

from __future__ import annotations

import io
import struct
import zlib

import pytest
from mcap.data_stream import ReadDataStream
from mcap.reader import make_reader
from mcap.records import MessageIndex

from logs.mcap_file import McapFileWriter

pytestmark = pytest.mark.offline


@pytest.mark.parametrize("compression", ["zstd", "lz4", ""])
def test_a_written_file_has_a_summary_the_mcap_reader_trusts(compression: str) -> None:
    out = io.BytesIO()
    w = McapFileWriter(out, chunk_size=2048, compression=compression)
    w.start("", "test")
    schema = w.register_schema("s", "jsonschema", b"{}")
    a = w.register_channel("/a", "json", schema)
    b = w.register_channel("/b", "json", schema, {"k": "v"})
    sent = []
    for k in range(500):
        channel = a if k % 3 else b
        data = f'{{"k":{k}}}'.encode()
        w.add_message(channel, 1000 + k, data, 5000 + k, sequence=k)
        sent.append((channel, 1000 + k, 5000 + k, k, data))
        if k == 250:
            w.add_attachment(1, 1250, "x.json", "application/json", b'{"x":1}')
            w.add_metadata("setup", {"a": "b"})
    w.finish()
    raw = out.getvalue()

    reader = make_reader(io.BytesIO(raw))
    summary = reader.get_summary()
    assert summary is not None and summary.statistics is not None
    stats = summary.statistics
    assert stats.message_count == 500 and stats.chunk_count == len(summary.chunk_indexes) > 5
    assert stats.channel_message_counts == {a: 333, b: 167}
    assert (stats.message_start_time, stats.message_end_time) == (1000, 1499)
    assert summary.channels[b].metadata == {"k": "v"}
    got = [(m.channel_id, m.log_time, m.publish_time, m.sequence, m.data)
           for _, _, m in make_reader(io.BytesIO(raw)).iter_messages()]
    assert got == sent
    only_b = [m.log_time for _, _, m in make_reader(io.BytesIO(raw)).iter_messages(topics=["/b"])]
    assert only_b == [t for c, t, _, _, _ in sent if c == b]
    assert [x.name for x in make_reader(io.BytesIO(raw)).iter_attachments()] == ["x.json"]
    assert [m.metadata for m in make_reader(io.BytesIO(raw)).iter_metadata()] == [{"a": "b"}]

    # every chunk's message indexes sit where the chunk index says, and point at messages
    for ci in summary.chunk_indexes:
        for channel, offset in ci.message_index_offsets.items():
            opcode, length = struct.unpack_from("<BQ", raw, offset)
            assert opcode == 0x07
            index = MessageIndex.read(ReadDataStream(io.BytesIO(raw[offset + 9:offset + 9
                                                                     + length])))
            assert index.channel_id == channel and index.records
    # footer CRC over the summary and the footer's leading fields (MCAP spec)
    footer = raw[-8 - 29:-8]
    opcode, length, summary_start, offset_start, crc = struct.unpack("<BQQQI", footer)
    assert opcode == 0x02 and length == 20 and summary_start < offset_start < len(raw)
    assert crc == zlib.crc32(raw[summary_start:len(raw) - 8 - 4])
