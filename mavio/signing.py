"""MAVLink 2 message signing, with pymavlink's replay-lockout defect closed.

Key convention: SHA-256 of a passphrase (MAVProxy's ``signing setup``), 32 bytes; a key
file holds either the passphrase (text) or 32 raw bytes / 64 hex digits.

The defect (pymavlink 2.4.x ``MAVLink.check_signature``): it records the stream's
timestamp *before* it verifies the HMAC, so one forged packet stamped in the future
makes every genuine packet after it look like a replay. ``enable_signing`` installs a
check that verifies first and only then stores the timestamp.

Replay protection across restarts (``SigningState``): the newest timestamp of every
stream (link id, system, component) and our own are kept in a file beside the key
(``KEY.timestamps``), written every ``STATE_SAVE_PERIOD_S`` while they change and on
exit, and read back at start, as ArduPilot keeps its signing timestamp in storage
(GCS_Signing.cpp: every 30 s and on GPS time; ArduPilot keeps one timestamp, not one per
stream, so a packet less than a minute old passes its new-stream rule after a reboot).
"""

from __future__ import annotations

import hashlib
import hmac
import json
import os
import struct
import time
import types
from collections.abc import Callable
from pathlib import Path
from typing import Any

# Signing timestamps count 10 us ticks since 2015-01-01 00:00:00 UTC (MAVLink spec,
# "Message signing").
_EPOCH_2015_S = 1420070400
_ONE_MINUTE_TICKS = 6000 * 1000
_UNPACK_TS = struct.Struct("<IH")
STATE_SAVE_PERIOD_S = 1.0  # wall seconds between writes of the timestamps, while they change
STATE_FORMAT = "mintraj-signing-timestamps/1"


class SigningKeyError(ValueError):
    """A key file that cannot be read or holds no usable key."""

    exit_code = 2


def key_from_passphrase(passphrase: str) -> bytes:
    return hashlib.sha256(passphrase.encode()).digest()


def load_key(path: str | Path) -> bytes:
    """Read a signing key file: 32 raw bytes, 64 hex digits, or a passphrase."""
    p = Path(path)
    try:
        raw = p.read_bytes()
    except OSError as err:
        raise SigningKeyError(f"cannot read signing key {p}: {err.strerror or err}") from None
    if len(raw) == 32:
        return raw
    text = raw.decode("utf-8", errors="strict").strip() if raw else ""
    if not text:
        raise SigningKeyError(f"signing key file {p} is empty; expected a passphrase, "
                              "64 hex digits or 32 raw bytes")
    if len(text) == 64 and all(c in "0123456789abcdefABCDEF" for c in text):
        return bytes.fromhex(text)
    return key_from_passphrase(text)


def now_ticks() -> int:
    return int((max(time.time(), _EPOCH_2015_S) - _EPOCH_2015_S) * 100_000)


def _fresh(signing: Any, frame: bytes | bytearray, src_system: int,
           src_component: int) -> int | None:
    """The frame's signing timestamp if its HMAC verifies and it is no replay, else None.

    ``frame`` is one whole signed MAVLink 2 frame (header to signature). Stores nothing.
    """
    if signing.secret_key is None:
        return None
    digest = hashlib.sha256(signing.secret_key + bytes(frame[:-6])).digest()[:6]
    if not hmac.compare_digest(digest, bytes(frame[-6:])):
        return None
    tlow, thigh = _UNPACK_TS.unpack(bytes(frame[-12:-6]))
    timestamp = tlow + (thigh << 32)
    last = signing.stream_timestamps.get((frame[-13], src_system, src_component))
    if last is not None:
        if timestamp <= last:
            return None  # a replay, or a packet reordered behind a newer one
    elif timestamp + _ONE_MINUTE_TICKS < signing.timestamp:
        return None  # a new stream must be no more than a minute old
    return int(timestamp)


def _verified_first(self: Any, msgbuf: bytearray, src_system: int, src_component: int) -> bool:
    """pymavlink's signature check, reordered: HMAC first, replay window second."""
    signing = self.signing
    timestamp = _fresh(signing, msgbuf, src_system, src_component)
    if timestamp is None:
        return False
    signing.stream_timestamps[(msgbuf[-13], src_system, src_component)] = timestamp
    signing.timestamp = max(signing.timestamp, timestamp)
    return True


def holds_a_fresh_signed_frame(mav: Any, datagram: bytes) -> bool:
    """Could any frame in ``datagram`` pass ``mav``'s signature check? (Nothing stored.)

    A cheap gate before pymavlink's pure-Python parser (about 40 us a datagram on a 2 GHz
    Xeon against a few us here), so that a flood of unsigned, wrong-key or replayed
    packets costs a signed vehicle little CPU: without it, 9000 such datagrams a second
    took the SITL's clock 0.2-0.5 s behind real time. Every 0xFD byte is tried as the
    start of a MAVLink 2 frame (10-byte header, payload, 2-byte CRC, then the 13-byte
    signature when incompat flag 0x01 is set), so whatever frame pymavlink's robust
    parser could find and accept is found here too; MAVLink 1 frames are never signed.
    pymavlink also hands back frames of message ids its dialect lacks (MAVLink_unknown,
    before any CRC or signature check); they carry nothing a vehicle acts on, and this
    gate turns them away with the rest.
    """
    n = len(datagram)
    i = datagram.find(0xFD)
    while i >= 0:
        if i + 10 <= n and datagram[i + 2] & 0x01:
            end = i + 25 + datagram[i + 1]
            if end <= n and _fresh(mav.signing, datagram[i:end], datagram[i + 5],
                                   datagram[i + 6]) is not None:
                return True
        i = datagram.find(0xFD, i + 1)
    return False


def enable_signing(conn: Any, key: bytes, sign_outgoing: bool = True,
                   allow_unsigned: Callable[[Any, int], bool] | None = None,
                   link_id: int = 0) -> None:
    """Sign what ``conn`` sends and reject unsigned, wrong-key and replayed packets."""
    if len(key) != 32:
        raise SigningKeyError(f"a MAVLink signing key has 32 bytes, got {len(key)}")
    conn.setup_signing(key, sign_outgoing=sign_outgoing, allow_unsigned_callback=allow_unsigned,
                       initial_timestamp=now_ticks(), link_id=link_id)
    conn.mav.check_signature = types.MethodType(_verified_first, conn.mav)


def enable_signing_mav(mav: Any, key: bytes, sign_outgoing: bool = True,
                       allow_unsigned: Callable[[Any, int], bool] | None = None,
                       link_id: int = 0) -> None:
    """``enable_signing`` for a bare pymavlink ``MAVLink`` protocol object (no mavfile),
    as the SITL uses it: same key rules, same verify-first replay check."""
    if len(key) != 32:
        raise SigningKeyError(f"a MAVLink signing key has 32 bytes, got {len(key)}")
    mav.signing.secret_key = key
    mav.signing.sign_outgoing = sign_outgoing
    mav.signing.allow_unsigned_callback = allow_unsigned
    mav.signing.link_id = link_id
    mav.signing.timestamp = now_ticks()
    mav.check_signature = types.MethodType(_verified_first, mav)


def signing_state_path(key_path: str | Path) -> Path:
    """Where the timestamps of ``key_path``'s links are kept: beside it, ``KEY.timestamps``."""
    p = Path(key_path)
    return p.with_name(p.name + ".timestamps")


class SigningState:
    """The replay state of one signed MAVLink object, kept in a file across restarts.

    ``load()`` at start (a missing file is a first start; an unreadable one is refused:
    starting without it would let old packets replay), ``maybe_save()`` as often as
    convenient (it writes at most every STATE_SAVE_PERIOD_S, and only when something
    changed), ``save()`` on exit. Writes go to a temporary file renamed over the old one,
    so a crash leaves the previous state whole. What is not protected: a stream first
    heard, or packets taken, in the last save period before a crash (SIGKILL, power
    loss) may be replayed after the restart, within the MAVLink new-stream minute.
    """

    def __init__(self, mav: Any, path: str | Path) -> None:
        self.mav = mav
        self.path = Path(path)
        self._saved: tuple[int, tuple[tuple[int, int, int, int], ...]] | None = None
        self._last_save_s = -float("inf")

    def _snapshot(self) -> tuple[int, tuple[tuple[int, int, int, int], ...]]:
        signing = self.mav.signing
        streams = tuple(sorted((int(k[0]), int(k[1]), int(k[2]), int(v))
                               for k, v in signing.stream_timestamps.items()))
        return int(signing.timestamp), streams

    def load(self) -> int:
        """Restore the timestamps (ours: never behind the wall clock); returns how many
        streams came back. SigningKeyError (exit 2) for a file that cannot be read."""
        try:
            raw = self.path.read_text()
        except FileNotFoundError:
            return 0
        except OSError as err:
            raise SigningKeyError(f"cannot read signing timestamps {self.path}: "
                                  f"{err.strerror or err}") from None
        try:
            data = json.loads(raw)
            if data.get("format") != STATE_FORMAT:
                raise ValueError(f"format {data.get('format')!r}")
            stored = int(data["timestamp"])
            streams = {(int(a), int(b), int(c)): int(t) for a, b, c, t in data["streams"]}
        except (ValueError, KeyError, TypeError) as err:
            raise SigningKeyError(
                f"signing timestamps {self.path} unreadable ({err}): expected "
                f"{STATE_FORMAT}; remove the file only if replays of old packets are "
                "acceptable") from None
        signing = self.mav.signing
        signing.timestamp = max(int(signing.timestamp), stored, now_ticks())
        for key, stamp in streams.items():
            signing.stream_timestamps[key] = max(stamp, signing.stream_timestamps.get(key, 0))
        self._saved = self._snapshot()
        return len(streams)

    def save(self) -> None:
        """Write the timestamps now (atomically: a temporary file, then a rename)."""
        snapshot = self._snapshot()
        self._last_save_s = time.monotonic()
        if snapshot == self._saved:
            return
        text = json.dumps({"format": STATE_FORMAT, "timestamp": snapshot[0],
                           "streams": [list(s) for s in snapshot[1]]})
        tmp = self.path.with_name(self.path.name + ".tmp")
        tmp.write_text(text)
        os.replace(tmp, self.path)
        self._saved = snapshot

    def maybe_save(self) -> None:
        if time.monotonic() - self._last_save_s >= STATE_SAVE_PERIOD_S:
            self.save()
