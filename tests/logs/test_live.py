"""The recorder's sinks and the live view, without a flight: a synthetic flight recorded,
served by the real foxglove-sdk server, read by a real WebSocket client."""

from __future__ import annotations

import asyncio
import time
from pathlib import Path

import pytest
from mcap.reader import make_reader

from logs import synthetic
from logs import topics as T
from logs.live import LiveAddress, LiveView
from logs.recorder import FlightRecorder
from planner.plan import Plan
from tests.foxglove_client import watch
from tests.logs.conftest import FLIGHT, HOST_START_NS

pytestmark = [pytest.mark.realtime, pytest.mark.timeout(60)]


class Collect:
    def __init__(self) -> None:
        self.got: list[tuple[str, int, bytes, str | None]] = []

    def write(self, topic: T.Topic, log_time_ns: int, data: bytes, latch: str | None) -> None:
        self.got.append((topic.name, log_time_ns, data, latch))


def test_a_sink_gets_exactly_what_the_file_gets_and_a_fileless_recorder_the_same(
        tmp_path: Path, plan: Plan) -> None:
    with_file, fileless = Collect(), Collect()
    for path, sink in ((tmp_path / "f.mcap", with_file), (None, fileless)):
        with FlightRecorder(path, sinks=[sink]) as rec:
            rec.origin_offset((1.0, 2.0, 3.0), log_time_ns=HOST_START_NS)
            synthetic.record(rec, plan, FLIGHT, host_start_ns=HOST_START_NS)
    with (tmp_path / "f.mcap").open("rb") as f:
        in_file = [(ch.topic, m.log_time, m.data) for _, ch, m in
                   make_reader(f).iter_messages(log_time_order=False)]
    assert [g[:3] for g in with_file.got] == in_file
    # without a file: the same messages, topic by topic (stamps taken before the first
    # vehicle time, such as the plan's, are host time since the recorder opened)
    assert [t for t, _, _, _ in fileless.got] == [t for t, _, _ in in_file]
    assert [d for t, _, d, _ in fileless.got if t == "/setpoint"] == [
        d for t, _, d in in_file if t == "/setpoint"]
    assert list(tmp_path.iterdir()) == [tmp_path / "f.mcap"]
    latched = {latch for _, _, _, latch in with_file.got if latch}
    assert {"tf/static", "/plan/path", "/scene/plan", "/scene/vehicle", "trail/0"} <= latched


def test_a_viewer_joining_after_the_flight_began_gets_the_frames_and_the_scene(
        plan: Plan) -> None:
    with LiveView(LiveAddress("127.0.0.1", 0)) as view:
        with FlightRecorder(None, sinks=[view]) as rec:
            rec.attach_plan(plan)
            rec.origin_offset((1.0, 2.0, 3.0))
            time.sleep(0.3)  # published, to nobody
            seen = asyncio.run(watch(view.address.url, time.monotonic() + 1.5))
            got = {topic: [body for _, body in rows] for topic, rows in seen.received.items()}
        stats = view.stats()
    assert got["/plan/path"][0]["frame_id"] == "plan_ned"
    assert {e["id"] for e in got["/scene/plan"][0]["entities"]} >= {"plan/path", "plan/goal"}
    (tf,) = got["/tf"][-1:]
    pairs = {(t["parent_frame_id"], t["child_frame_id"]) for t in tf["transforms"]}
    assert pairs == {("world", "local_ned"), ("local_ned", "plan_ned")}
    assert stats.dropped == 0 and stats.subscriptions >= 3


def test_a_full_queue_drops_the_oldest_and_counts_it() -> None:
    with LiveView(LiveAddress("127.0.0.1", 0), queue_size=10, publish_period_s=60.0) as view:
        time.sleep(0.1)  # the publisher has drained once and sleeps
        for k in range(25):
            view.write(T.EVENTS, k, b"{}", None)
        assert view.stats().dropped == 15 and view.stats().queued == 25
