"""A fault-injecting UDP relay: loss, delay, jitter, duplication, reordering and link cuts.

A small reusable test tool (no MAVLink knowledge: it moves datagrams). It sits where
one party would otherwise talk to the other directly::

    source --UDP--> [listen port]  FaultRelay  [ephemeral port] --UDP--> target
    source <------- [listen port]              [ephemeral port] <------- target

The *source* sends to ``relay.port`` (for a vehicle that is its ``udpout://`` address);
the relay forwards to ``target`` (the ground station's ``udpin://`` port) from a socket of
its own, and sends whatever comes back to the last address it heard the source from.
Each direction has its own :class:`Faults`. Everything is seeded, so a run repeats.

Only loopback and the project's own test addresses should ever be targets.
"""

from __future__ import annotations

import heapq
import random
import selectors
import socket
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field

_MAX_DATAGRAM = 65535
# (direction, datagram, time.monotonic() of arrival), before any fault is applied.
Tap = Callable[[str, bytes, float], None]


@dataclass(frozen=True)
class Faults:
    """What happens to datagrams in one direction.

    ``loss``: probability a datagram is dropped. ``delay_s``: fixed latency added.
    ``jitter_s``: extra latency drawn uniformly from [0, jitter_s) per datagram (which by
    itself reorders datagrams closer together than the jitter). ``duplicate``: probability
    a datagram is sent twice. ``reorder``: probability a datagram is held back by
    ``reorder_hold_s`` so that later ones overtake it.
    """

    loss: float = 0.0
    delay_s: float = 0.0
    jitter_s: float = 0.0
    duplicate: float = 0.0
    reorder: float = 0.0
    reorder_hold_s: float = 0.05

    def __post_init__(self) -> None:
        for name in ("loss", "duplicate", "reorder"):
            value = getattr(self, name)
            if not 0.0 <= value <= 1.0:
                raise ValueError(f"Faults.{name} is a probability in [0, 1], got {value}")
        for name in ("delay_s", "jitter_s", "reorder_hold_s"):
            if getattr(self, name) < 0.0:
                raise ValueError(f"Faults.{name} must be >= 0 s")


@dataclass
class DirectionStats:
    received: int = 0
    forwarded: int = 0
    dropped: int = 0
    cut: int = 0
    duplicated: int = 0


@dataclass
class RelayStats:
    to_target: DirectionStats = field(default_factory=DirectionStats)
    to_source: DirectionStats = field(default_factory=DirectionStats)


class FaultRelay:
    """Relay between a source (that sends to :attr:`port`) and a fixed ``target``.

    Use as a context manager, or call :meth:`start` and :meth:`stop`. Thread-safe:
    faults can be changed and cuts made while it runs. ``tap`` sees every datagram that
    arrives, in either direction, before faults are applied (a test's wiretap: it runs on
    the relay's thread, so keep it short).
    """

    def __init__(self, target: tuple[str, int], to_target: Faults | None = None,
                 to_source: Faults | None = None, seed: int = 0,
                 listen_host: str = "127.0.0.1", tap: Tap | None = None) -> None:
        self.target = target
        self._tap = tap
        to_target = to_target or Faults()
        to_source = to_source or Faults()
        self._faults = {"to_target": to_target, "to_source": to_source}
        self._rng = random.Random(seed)
        self._lock = threading.Lock()
        self._listen = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._listen.bind((listen_host, 0))
        self._upstream = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._upstream.bind((listen_host, 0))
        for s in (self._listen, self._upstream):
            s.setblocking(False)
            s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
        self._source_addr: tuple[str, int] | None = None
        self._queue: list[tuple[float, int, str, bytes]] = []
        self._seq = 0
        self._cut_until = 0.0
        self._cut_from = float("inf")
        self._running = False
        self._thread: threading.Thread | None = None
        self.stats = RelayStats()

    @property
    def port(self) -> int:
        """The port the source must send to."""
        return int(self._listen.getsockname()[1])

    # ---- control ------------------------------------------------------------------
    def set_faults(self, to_target: Faults | None = None, to_source: Faults | None = None) -> None:
        with self._lock:
            if to_target is not None:
                self._faults["to_target"] = to_target
            if to_source is not None:
                self._faults["to_source"] = to_source

    def cut(self, duration_s: float, after_s: float = 0.0) -> None:
        """Drop everything, both ways, for ``duration_s`` starting ``after_s`` from now."""
        now = time.monotonic()
        with self._lock:
            self._cut_from = now + after_s
            self._cut_until = now + after_s + duration_s

    def is_cut(self, now: float | None = None) -> bool:
        t = time.monotonic() if now is None else now
        return self._cut_from <= t < self._cut_until

    def start(self) -> FaultRelay:
        if self._thread is None:
            self._running = True
            self._thread = threading.Thread(target=self._run, name="fault-relay", daemon=True)
            self._thread.start()
        return self

    def stop(self, timeout_s: float = 2.0) -> None:
        self._running = False
        if self._thread is not None:
            self._thread.join(timeout_s)
            self._thread = None
        self._listen.close()
        self._upstream.close()

    def __enter__(self) -> FaultRelay:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    # ---- the loop -----------------------------------------------------------------
    def _admit(self, direction: str, data: bytes, now: float) -> None:
        stats = getattr(self.stats, direction)
        stats.received += 1
        if self._tap is not None:
            self._tap(direction, data, now)
        with self._lock:
            faults = self._faults[direction]
            if self.is_cut(now):
                stats.cut += 1
                return
            if self._rng.random() < faults.loss:
                stats.dropped += 1
                return
            copies = 2 if self._rng.random() < faults.duplicate else 1
            stats.duplicated += copies - 1
            for _ in range(copies):
                due = now + faults.delay_s + self._rng.random() * faults.jitter_s
                if self._rng.random() < faults.reorder:
                    due += faults.reorder_hold_s
                self._seq += 1
                heapq.heappush(self._queue, (due, self._seq, direction, data))

    def _flush(self, now: float) -> None:
        while self._queue and self._queue[0][0] <= now:
            _, _, direction, data = heapq.heappop(self._queue)
            try:
                if direction == "to_target":
                    self._upstream.sendto(data, self.target)
                elif self._source_addr is not None:
                    self._listen.sendto(data, self._source_addr)
                else:
                    continue
                getattr(self.stats, direction).forwarded += 1
            except OSError:
                getattr(self.stats, direction).dropped += 1  # nobody listening (yet)

    def _run(self) -> None:
        sel = selectors.DefaultSelector()
        sel.register(self._listen, selectors.EVENT_READ, "to_target")
        sel.register(self._upstream, selectors.EVENT_READ, "to_source")
        try:
            while self._running:
                now = time.monotonic()
                wait = 0.01
                if self._queue:
                    wait = min(wait, max(0.0, self._queue[0][0] - now))
                for key, _ in sel.select(wait):
                    sock: socket.socket = key.fileobj  # type: ignore[assignment]
                    for _ in range(256):  # drain, but keep the queue moving under a flood
                        try:
                            data, addr = sock.recvfrom(_MAX_DATAGRAM)
                        except (BlockingIOError, InterruptedError):
                            break
                        except OSError:
                            break  # e.g. ICMP port unreachable reported on Linux
                        if key.data == "to_target":
                            self._source_addr = addr
                        self._admit(key.data, data, time.monotonic())
                self._flush(time.monotonic())
        finally:
            sel.close()
