"""Damaged logs: flipped bytes anywhere in a real MCAP file, with and without its summary.

The oracle is the mcap library reading the undamaged file: each chunk's byte range (its
ChunkIndex) and how many messages it holds (its MessageIndex records). A chunk with a
flipped byte inside its record is lost (its CRC says so); every other chunk's messages
should come back, and the reader should say what it skipped.
"""

from __future__ import annotations

import io
import random
import statistics
from pathlib import Path

import pytest
from mcap.data_stream import ReadDataStream
from mcap.reader import make_reader
from mcap.records import MessageIndex

from logs.reader import read_flight
from logs.replay import replay

pytestmark = pytest.mark.offline

COPIES = 50


def _chunks(path: Path) -> list[tuple[int, int, int]]:
    """(start, end, messages) of every chunk record, by the mcap library's summary."""
    data = path.read_bytes()
    with path.open("rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    out = []
    for ci in summary.chunk_indexes:
        messages = 0
        for offset in ci.message_index_offsets.values():
            length = int.from_bytes(data[offset + 1:offset + 9], "little")
            index = MessageIndex.read(ReadDataStream(io.BytesIO(
                data[offset + 9:offset + 9 + length])))
            messages += len(index.records)
        out.append((ci.chunk_start_offset, ci.chunk_start_offset + ci.chunk_length, messages))
    return out


def _damaged_copies(data: bytes, seed: int, cut: int | None = None):  # type: ignore[no-untyped-def]
    """COPIES copies of ``data[:cut]``, each with 1-20 bytes flipped (XOR 1..255)."""
    rng = random.Random(seed)
    body = data if cut is None else data[:cut]
    for _ in range(COPIES):
        copy = bytearray(body)
        flips = rng.sample(range(len(copy)), rng.randint(1, 20))
        for p in flips:
            copy[p] ^= rng.randrange(1, 256)
        yield bytes(copy), flips


@pytest.mark.parametrize("cut_fraction", [None, 0.8], ids=["with-summary", "cut-no-summary"])
def test_fifty_damaged_copies_recover_what_their_intact_chunks_hold(
        flight_mcap: Path, tmp_path: Path, cut_fraction: float | None) -> None:
    data = flight_mcap.read_bytes()
    chunks = _chunks(flight_mcap)
    cut = None if cut_fraction is None else int(len(data) * cut_fraction)
    ratios = []
    for k, (copy, flips) in enumerate(_damaged_copies(data, 20261224, cut)):
        path = tmp_path / f"damaged_{k}.mcap"
        path.write_bytes(copy)
        whole = [(s, e, n) for s, e, n in chunks if cut is None or e <= cut]
        intact = [n for s, e, n in whole if not any(s <= p < e for p in flips)]
        flight = read_flight(path)  # never raises on damage
        expected = sum(intact)
        assert flight.message_count <= sum(n for _, _, n in whole), k  # nothing invented
        ratios.append(flight.message_count / expected if expected else 1.0)
        if len(intact) < len(whole):  # a chunk was hit: the reader says what it skipped
            notes = [w for w in flight.warnings if "damaged: skipped" in w]
            assert len(notes) == 1, (k, flight.warnings)
            assert "bytes " in notes[0] and "recovered" in notes[0]
    median = statistics.median(ratios)
    print(f"{'cut at 80 %, no summary' if cut else 'whole file'}: {COPIES} copies with 1-20 "
          f"flipped bytes: median {100 * median:.1f} %, worst {100 * min(ratios):.1f} % of the "
          f"messages in their intact chunks")
    assert median >= 0.90, ratios
    assert min(ratios) >= 0.5, ratios


def test_a_damaged_chunk_is_named_in_the_replay_report(flight_mcap: Path, tmp_path: Path) -> None:
    data = bytearray(flight_mcap.read_bytes())
    start, end, messages = _chunks(flight_mcap)[len(_chunks(flight_mcap)) // 2]
    data[(start + end) // 2] ^= 0x40
    path = tmp_path / "one_flip.mcap"
    path.write_bytes(bytes(data))
    full = read_flight(flight_mcap)
    flight = read_flight(path)
    assert flight.message_count == full.message_count - messages
    warnings: list[str] = []
    result = replay(path, tmp_path / "out", plots=False, warn=warnings.append)
    note = next(w for w in warnings if "damaged" in w)
    assert f"bytes {start}-{end} (chunk " in note and f", {messages} messages)" in note, note
    assert note in result.report_path.read_text()


def test_a_damaged_record_length_without_a_summary_resyncs_on_the_next_record(
        flight_mcap: Path, tmp_path: Path) -> None:
    """A chunk's length field hit (its top byte: the walk would jump past the end) in a
    file cut before its footer: the scan picks up at the next intact record."""
    data = bytearray(flight_mcap.read_bytes())
    chunks = _chunks(flight_mcap)
    start, _, lost = chunks[3]
    data[start + 8] ^= 0x01  # top byte of the u64 length: 2^56 bytes more
    cut = chunks[-2][1]  # before the last chunk, the summary and the footer
    path = tmp_path / "bad_length.mcap"
    path.write_bytes(bytes(data[:cut]))
    flight = read_flight(path)
    expected = sum(n for s, e, n in chunks if e <= cut) - lost
    assert flight.message_count == expected
    assert not flight.complete
    assert any("damaged: skipped 1 unreadable stretch" in w for w in flight.warnings)
    assert len(flight.skipped) == 1 and flight.skipped[0].start == start
