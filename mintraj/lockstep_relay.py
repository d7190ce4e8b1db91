"""Link faults for lockstep flights: loss and cuts decided by vehicle time, not wall time.

mavio.relay.FaultRelay draws one random number per datagram from one generator for both
ways and times cuts on the wall clock: under lockstep, how the datagrams of the two ways
interleave at the relay, and how much wall time a vehicle second takes, vary from run to
run, and so would the faults. This relay, put where FaultRelay goes (the SITL sends to
it, it forwards to the ground station), decides instead:

- by direction: one generator per way, seeded from the flight's seed, drawn once per
  datagram of the flight (each way's datagrams come in an order lockstep fixes);
- by vehicle time: the newest ATTITUDE/LOCAL_POSITION_NED stamp the vehicle sent through
  it, so a cut (``cut_vehicle``) lasts vehicle seconds;
- never on the lockstep clock's own traffic (SYSTEM_TIME, TIMESYNC: the simulation's
  clock, not the radio link), nor before the ground station's first datagram (the
  vehicle's hellos while it waits to be found, as many as the wall time allowed).

Delay, jitter, duplication and reordering are wall-clock faults and are not offered.
"""

from __future__ import annotations

import heapq
import random
import struct
import threading
from typing import Any

from mavio.protocol import message_id
from mavio.relay import FaultRelay, Faults, Tap

CLOCK_TRAFFIC = (message_id("SYSTEM_TIME"), message_id("TIMESYNC"))
# messages whose payload begins with the vehicle's uint32 time_boot_ms
STAMPED = (message_id("ATTITUDE"), message_id("LOCAL_POSITION_NED"))
_V2, _V1 = 0xFD, 0xFE


def _header(data: bytes) -> tuple[int, int] | None:
    """(message id, payload offset) of a MAVLink datagram's first frame, or None."""
    if len(data) >= 10 and data[0] == _V2:
        return data[7] | data[8] << 8 | data[9] << 16, 10
    if len(data) >= 6 and data[0] == _V1:
        return data[5], 6
    return None


class LockstepFaultRelay(FaultRelay):
    """A FaultRelay whose losses and cuts repeat from one lockstep run to the next."""

    def __init__(self, target: tuple[str, int], loss_to_target: float,
                 loss_to_source: float, seed: int, tap: Tap | None = None) -> None:
        super().__init__(target, Faults(), Faults(), seed=seed, tap=tap)
        self._loss = {"to_target": loss_to_target, "to_source": loss_to_source}
        self._rngs = {way: random.Random(f"{seed}/{way}") for way in self._loss}
        self._vehicle_ms = 0
        self._link_up = False
        self._cut_ms: tuple[int, int] | None = None
        self._cut_lock = threading.Lock()

    def cut_vehicle(self, duration_s: float) -> None:
        """Drop everything but the clock's traffic, both ways, for ``duration_s`` of vehicle
        time from the vehicle's newest stamp."""
        with self._cut_lock:
            start = self._vehicle_ms
            self._cut_ms = (start, start + round(duration_s * 1000))

    def _admit(self, direction: str, data: bytes, now: float) -> None:
        stats: Any = getattr(self.stats, direction)
        stats.received += 1
        if self._tap is not None:
            self._tap(direction, data, now)
        head = _header(data)
        msgid = head[0] if head else -1
        if direction == "to_target" and head and msgid in STAMPED:
            # MAVLink 2 drops a payload's trailing zero bytes (its length is byte 1):
            # what is missing of the stamp is zeros, never the checksum that follows
            payload = data[head[1]:head[1] + data[1]] + bytes(4)
            stamp = struct.unpack_from("<I", payload)[0]
            self._vehicle_ms = max(self._vehicle_ms, int(stamp))
        if msgid not in CLOCK_TRAFFIC:
            if direction == "to_source":
                self._link_up = True
            if self._link_up and self._dropped(direction, stats):
                return
        with self._lock:
            self._seq += 1
            heapq.heappush(self._queue, (now, self._seq, direction, data))  # at once

    def _dropped(self, direction: str, stats: Any) -> bool:
        with self._cut_lock:
            cut = self._cut_ms
        if cut is not None and cut[0] <= self._vehicle_ms < cut[1]:
            stats.cut += 1
            return True
        if self._rngs[direction].random() < self._loss[direction]:
            stats.dropped += 1
            return True
        return False
