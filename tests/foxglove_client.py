"""A Foxglove WebSocket client for tests and bench/live_bench.py, as the Foxglove app
connects: ``websockets`` with subprotocol ``foxglove.sdk.v1``, subscribe to every channel
advertised, then binary message frames (op 0x01, subscription id u32 LE, log time u64 LE,
the message).

``python -m tests.foxglove_client URL READING STALLED SECONDS`` runs READING clients that
read everything and STALLED ones that subscribe and then never read, and prints how many
``/vehicle/pose`` messages each reading client got (JSON list).
"""

from __future__ import annotations

import asyncio
import json
import sys
import time
from dataclasses import dataclass, field
from typing import Any

SUBPROTOCOL = "foxglove.sdk.v1"  # what foxglove-sdk's server speaks (and the app offers)


@dataclass
class Watched:
    """What a client saw: channels advertised, and per topic each message's arrival
    (monotonic s) and JSON body."""

    advertised: dict[str, dict[str, Any]] = field(default_factory=dict)
    received: dict[str, list[tuple[float, Any]]] = field(default_factory=dict)


async def watch(url: str, deadline_s: float, reading: bool = True,
                seen: Watched | None = None) -> Watched:
    """Connect (retrying until the server is up or ``deadline_s``, monotonic), subscribe
    to every channel advertised, then read until the server closes or the deadline
    (``reading``), or stop reading once the poses are subscribed (not ``reading``)."""
    import websockets

    seen = Watched() if seen is None else seen
    while True:
        try:
            ws = await websockets.connect(url, subprotocols=[SUBPROTOCOL], max_queue=4,
                                          open_timeout=2)
            break
        except OSError:
            if time.monotonic() > deadline_s:
                raise
            await asyncio.sleep(0.05)
    channels: dict[int, str] = {}
    async with ws:
        assert ws.subprotocol == SUBPROTOCOL
        try:
            while time.monotonic() < deadline_s:
                frame = await asyncio.wait_for(ws.recv(), deadline_s - time.monotonic())
                if isinstance(frame, str):
                    body = json.loads(frame)
                    if body["op"] == "advertise":
                        for c in body["channels"]:
                            channels[c["id"]] = c["topic"]
                            seen.advertised[c["topic"]] = c
                        await ws.send(json.dumps({"op": "subscribe", "subscriptions": [
                            {"id": c["id"], "channelId": c["id"]} for c in body["channels"]]}))
                        if not reading and "/vehicle/pose" in seen.advertised:
                            await asyncio.sleep(max(0.0, deadline_s - time.monotonic()))
                            break
                    continue
                op = frame[0]
                assert op == 1, op
                topic = channels[int.from_bytes(frame[1:5], "little")]
                seen.received.setdefault(topic, []).append((time.monotonic(),
                                                            json.loads(frame[13:])))
        except (websockets.ConnectionClosed, TimeoutError):
            pass
    return seen


async def _main(url: str, reading: int, stalled: int, seconds: float) -> None:
    deadline = time.monotonic() + seconds
    seen = await asyncio.gather(*[watch(url, deadline, True) for _ in range(reading)],
                                *[watch(url, deadline, False) for _ in range(stalled)])
    print(json.dumps([len(s.received.get("/vehicle/pose", [])) for s in seen[:reading]]),
          flush=True)


if __name__ == "__main__":
    asyncio.run(_main(sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), float(sys.argv[4])))
