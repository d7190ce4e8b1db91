"""What Foxglove sees of a flight: one SITL flight-test of a short line beside obstacles,
served live (``--live``) to a real WebSocket client speaking the Foxglove protocol while a
second client subscribes and never reads, and its MCAP read back with the `mcap` library
alone."""

from __future__ import annotations

import asyncio
import json
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from mcap.reader import make_reader

from mintraj.ports import free_tcp_port
from planner.kinematics import straight_line_plan
from planner.plan import Plan
from planner.validate import validate_plan
from tests.e2e.conftest import ENV, mintraj
from tests.foxglove_client import Watched, watch

pytestmark = [pytest.mark.realtime, pytest.mark.timeout(300)]

# Beside the 12 m line north at 10 m up in the plan's frame (flown at 5 m: the vehicle
# takes off to 5 m, so local_ned = plan_ned + (0, 0, 5)): a sphere 2 m east of it with a
# 0.5 m margin, a pole 3 m west, a box 3 m below. The line does not swerve: it passes them.
OBSTACLES = [
    {"type": "sphere", "centre_ned_m": [6.0, 2.0, -10.0], "radius_m": 1.0, "clearance_m": 0.5},
    {"type": "vertical-cylinder", "centre_ne_m": [9.0, -3.0], "radius_m": 0.5},
    {"type": "box", "centre_ned_m": [3.0, 0.0, -7.0], "size_ned_m": [1.0, 1.0, 1.0],
     "clearance_m": 0.3},
]


def line_plan() -> Plan:
    plan = straight_line_plan((0.0, 0.0, -10.0), (12.0, 0.0, -10.0), 3.8, 0.8, 0.85)
    # Validated as a line, as `mintraj plan` writes a plan (a flight test flies only a
    # plan fit to fly); the obstacles are the scene's, the box one the planner lacks.
    plan = plan.replace(validation=validate_plan(plan))
    return plan.replace(problem={**plan.problem, "obstacles": OBSTACLES})


def _watch(url: str, deadline_s: float, reading: bool) -> tuple[threading.Thread, Watched]:
    seen = Watched()
    thread = threading.Thread(target=asyncio.run,
                              args=(watch(url, deadline_s, reading, seen),), daemon=True)
    thread.start()
    return thread, seen


@pytest.fixture(scope="module")
def flown_live(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[Path, Watched]]:
    out = tmp_path_factory.mktemp("foxglove")
    plan_path = out / "line.json"
    line_plan().save(plan_path)
    port = free_tcp_port()
    proc = subprocess.Popen(
        [sys.executable, "-m", "mintraj", "flight-test", "--plan", str(plan_path), "--out",
         str(out / "run"), "--speed", "4", "--seed", "3", "--wind-m-s", "1.5", "--gust-m-s",
         "1", "--live", f"127.0.0.1:{port}"],
        env=ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    reader, seen = _watch(f"ws://127.0.0.1:{port}", deadline, reading=True)
    _, stalled = _watch(f"ws://127.0.0.1:{port}", deadline, reading=False)
    try:
        stdout, stderr = proc.communicate(timeout=150)
    finally:
        if proc.poll() is None:
            proc.kill()
    reader.join(10)
    (out / "output.txt").write_text(stdout + stderr)
    assert proc.returncode == 0, stdout + stderr[-3000:]
    assert "/vehicle/pose" in stalled.advertised  # it subscribed to the poses, then stopped
    yield out / "run", seen


@pytest.fixture(scope="module")
def flown(flown_live: tuple[Path, Watched]) -> Path:
    return flown_live[0]


def _messages(path: Path) -> tuple[Any, list[tuple[str, Any, Any]]]:
    with path.open("rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        rows = [(ch.topic, json.loads(msg.data), msg)
                for _, ch, msg in reader.iter_messages(log_time_order=False)]
    return summary, rows


def _frames_named(topic: str, body: dict[str, Any]) -> list[str]:
    """Every frame a message places something in."""
    if topic == "/tf":
        return [x for t in body["transforms"] for x in (t["parent_frame_id"],
                                                         t["child_frame_id"])]
    if "entities" in body:
        return [e["frame_id"] for e in body["entities"]]
    return [body["frame_id"]] if "frame_id" in body else []


def _tree(rows: list[tuple[str, Any, Any]]) -> dict[str, tuple[str, Any]]:
    """child -> (parent, last transform) from every /tf message."""
    parents: dict[str, tuple[str, Any]] = {}
    for topic, body, _ in rows:
        if topic == "/tf":
            for t in body["transforms"]:
                child = t["child_frame_id"]
                assert parents.get(child, (t["parent_frame_id"],))[0] == t["parent_frame_id"], (
                    f"{child} has two parents")
                parents[child] = (t["parent_frame_id"], t)
    return parents


def _xyz(v: dict[str, float]) -> np.ndarray:
    return np.array([v["x"], v["y"], v["z"]], dtype=float)


def _rotate(q: dict[str, float], v: np.ndarray) -> np.ndarray:
    u = np.array([q["x"], q["y"], q["z"]])
    w = q["w"]
    return np.asarray(v + 2 * w * np.cross(u, v) + 2 * np.cross(u, np.cross(u, v)))


@pytest.mark.parametrize("name", ["flight.mcap", "truth.mcap"])
def test_every_channel_declared_has_messages(flown: Path, name: str) -> None:
    summary, _ = _messages(flown / name)
    counts = summary.statistics.channel_message_counts
    for channel in summary.channels.values():
        if channel.schema_id != 0:
            assert counts.get(channel.id, 0) > 0, f"{name}: {channel.topic} has no messages"


def test_one_frame_tree_names_every_frame_and_puts_the_plan_on_the_setpoints(
        flown: Path) -> None:
    _, rows = _messages(flown / "flight.mcap")
    tree = _tree(rows)
    roots = {parent for parent, _ in tree.values()} - set(tree)
    assert roots == {"world"}, roots
    assert {"local_ned", "plan_ned", "body_frd"} <= set(tree)
    known = set(tree) | roots
    spatial = {"/plan/path", "/scene/plan", "/scene/vehicle", "/scene/trail", "/vehicle/pose",
               "/vehicle/local_position", "/vehicle/attitude", "/setpoint", "/plan/reference",
               "/tracking_error"}
    seen = set()
    for topic, body, _ in rows:
        frames = _frames_named(topic, body)
        assert set(frames) <= known, f"{topic}: frame {set(frames) - known} not on /tf"
        if frames:
            seen.add(topic)
    assert spatial <= seen, f"no frame named on {spatial - seen}"

    # the plan's first point, carried from plan_ned into local_ned by /tf alone
    parent, t = tree["plan_ned"]
    assert parent == "local_ned"
    first_plan = _xyz(next(b for topic, b, _ in rows if topic == "/plan/path")
                      ["poses"][0]["position"])
    shift = _xyz(t["translation"])
    in_local = _rotate(t["rotation"], first_plan) + shift
    first_sp = next(b for topic, b, _ in rows if topic == "/setpoint" and b["direction"] == "tx")
    sent = np.array([first_sp["x"], first_sp["y"], first_sp["z"]])
    assert np.linalg.norm(in_local - sent) < 0.01, (in_local, sent)
    assert np.linalg.norm(first_plan - sent) > 4.0  # the frames do differ (by the take-off)


def test_the_scene_draws_path_ends_obstacles_margins_vehicle_and_trail(flown: Path) -> None:
    _, rows = _messages(flown / "flight.mcap")
    plan_ids = {e["id"] for topic, b, _ in rows if topic == "/scene/plan" for e in b["entities"]}
    assert {"plan/path", "plan/start", "plan/goal", "obstacle/0", "obstacle/0/clearance",
            "obstacle/1", "obstacle/2", "obstacle/2/clearance"} <= plan_ids
    assert "obstacle/1/clearance" not in plan_ids  # no margin given, no shell drawn
    entities = {e["id"]: e for topic, b, _ in rows if topic == "/scene/plan"
                for e in b["entities"]}
    assert entities["obstacle/0"]["spheres"][0]["size"]["x"] == pytest.approx(2.0)
    assert entities["obstacle/0/clearance"]["spheres"][0]["size"]["x"] == pytest.approx(3.0)
    assert entities["obstacle/1"]["cylinders"][0]["size"]["x"] == pytest.approx(1.0)
    assert entities["obstacle/2/clearance"]["cubes"][0]["size"]["z"] == pytest.approx(1.6)
    vehicle = [e for topic, b, _ in rows if topic == "/scene/vehicle" for e in b["entities"]]
    assert vehicle and vehicle[0]["frame_locked"] and vehicle[0]["frame_id"] == "body_frd"
    trail = [e for topic, b, _ in rows if topic == "/scene/trail" for e in b["entities"]]
    assert len({e["id"] for e in trail}) >= 5  # one segment a second of flight
    points = np.array([[p["x"], p["y"], p["z"]] for e in trail for p in e["lines"][0]["points"]])
    # the trail is where the vehicle was: its northmost point is near the line's end
    _, tf = _tree(rows)["plan_ned"]
    assert points[:, 0].max() - tf["translation"]["x"] == pytest.approx(12.0, abs=0.5)
    errors = [b["error_norm_m"] for topic, b, _ in rows if topic == "/tracking_error"]
    assert len(errors) > 50 and max(errors) < 1.0


def test_the_report_says_what_was_flown_and_how_close_it_came_to_each_obstacle(
        flown: Path) -> None:
    report = (flown / "report.md").read_text()
    metrics = json.loads((flown / "metrics.json").read_text())
    assert metrics["conditions"]["wind_m_s"] == 1.5 and metrics["conditions"]["seed"] == 3
    assert metrics["conditions"]["link_faults"] == "none"
    assert "steady wind (m/s) 1.5" in report and "Dryden gusts (m/s) 1" in report
    assert f"from --plan {flown.parent / 'line.json'}" in report
    assert "from given" not in report
    # The flown clearance, computed again from the raw positions and the /tf offset.
    _, rows = _messages(flown / "flight.mcap")
    _, tf = _tree(rows)["plan_ned"]
    shift = _xyz(tf["translation"])
    flown_ned = np.array([b["position_ned_m"] for topic, b, _ in rows
                          if topic == "/vehicle/local_position"]) - shift
    t_plan = np.array([m.publish_time for topic, _, m in rows
                       if topic == "/vehicle/local_position"]) / 1e9 - metrics[
        "plan_start_vehicle_s"]
    inside = (t_plan >= 0) & (t_plan <= metrics["plan_duration_s"])
    sphere = np.linalg.norm(flown_ned[inside] - OBSTACLES[0]["centre_ned_m"], axis=1) - 1.0
    pole = np.hypot(*(flown_ned[inside, :2] - OBSTACLES[1]["centre_ne_m"]).T) - 0.5
    listed = {o["index"]: o for o in metrics["obstacles"]}
    assert set(listed) == {0, 1, 2}
    assert listed[0]["min_distance_m"] == pytest.approx(sphere.min(), abs=1e-6)
    assert listed[1]["min_distance_m"] == pytest.approx(pole.min(), abs=1e-6)
    assert 0.7 < listed[0]["min_distance_m"] < 1.3 and listed[0]["kept_margin"]
    assert "## Obstacles" in report
    for o in listed.values():
        assert f"| {o['min_distance_m']:.3f} |" in report
    assert "path_horizontal.png" in report


def test_a_replay_against_a_plan_that_was_not_flown_says_by_how_much(flown: Path) -> None:
    other = straight_line_plan((0.0, 3.0, -10.0), (20.0, 3.0, -10.0), 3.8, 0.8, 0.85)
    other.save(flown / "other.json")
    done = mintraj("replay", str(flown / "flight.mcap"), "--plan", str(flown / "other.json"),
                   "--out", str(flown / "other-replay"), "--no-plots")
    assert done.returncode == 0, done.stderr
    flown_tf = line_plan().tf_s
    assert "the plan starts 3.0" in done.stderr  # 3 m east of where the flight began
    assert (f"the plan lasts {other.tf_s:.2f} s but the flight streamed {flown_tf:.2f} s of "
            f"plan ({other.tf_s - flown_tf:+.2f} s)") in done.stderr
    assert "not the one attached to the log" in done.stderr
    report = (flown / "other-replay" / "report.md").read_text()
    assert "Warning: the plan starts 3.0" in report
    # the plan that was flown raises none of these
    assert not [w for w in json.loads((flown / "metrics.json").read_text())["warnings"]]


def test_a_live_client_gets_the_logs_channels_and_poses_at_20_hz_beside_a_stalled_one(
        flown_live: tuple[Path, Watched]) -> None:
    run, seen = flown_live
    summary, rows = _messages(run / "flight.mcap")
    in_file = {ch.topic: summary.schemas[ch.schema_id] for ch in summary.channels.values()}
    # the same channels as the log: topics, schema names, schemas
    assert set(seen.advertised) == set(in_file)
    for topic, channel in seen.advertised.items():
        assert channel["schemaName"] == in_file[topic].name, topic
        assert json.loads(channel["schema"]) == json.loads(in_file[topic].data), topic
        assert channel["encoding"] == "json"
    # latched: a client that joined after them still got the frames and the plan's scene
    assert {"/tf", "/plan/path", "/scene/plan"} <= set(seen.received)
    poses = seen.received["/vehicle/pose"]
    stamps = np.array([b["timestamp"]["sec"] + 1e-9 * b["timestamp"]["nsec"] for _, b in poses])
    streamed = [b for topic, b, _ in rows if topic == "/flight/phase"]
    start = next(b["timestamp"] for b in streamed if b["phase"] == "stream")
    end = next(b["timestamp"] for b in streamed if b["phase"] in ("land", "done"))
    t0, t1 = (x["sec"] + 1e-9 * x["nsec"] for x in (start, end))
    during = stamps[(stamps >= t0) & (stamps <= t1)]
    rate_hz = (len(during) - 1) / (t1 - t0)  # vehicle time: the SITL ran at x4
    assert rate_hz >= 20.0, rate_hz
    in_log = sum(1 for topic, b, _ in rows if topic == "/vehicle/pose"
                 and t0 <= b["timestamp"]["sec"] + 1e-9 * b["timestamp"]["nsec"] <= t1)
    assert len(during) >= 0.95 * in_log  # nothing lost to the client that stalled
    output = (run.parent / "output.txt").read_text()
    assert "live view on ws://127.0.0.1:" in output and " 0 dropped" in output, output
