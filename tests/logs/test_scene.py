"""Obstacles, the 3-D scene and the Foxglove layout, without a flight."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest

from logs import topics as T
from logs.layout import layout_json
from logs.live import LiveAddressError, parse_address
from logs.obstacles import clearances, plan_obstacles
from logs.scene import plan_scene
from planner.kinematics import straight_line_plan

pytestmark = pytest.mark.offline

OBSTACLES = [
    {"type": "sphere", "centre_ned_m": [5.0, 0.0, -5.0], "radius_m": 1.0},
    {"type": "vertical-cylinder", "centre_ne_m": [0.0, 3.0], "radius_m": 0.5,
     "clearance_m": 0.25},
    {"type": "box", "min_ned_m": [-1.0, -1.0, -1.0], "max_ned_m": [1.0, 3.0, 0.0]},
    {"type": "cone", "radius_m": 1.0},
    {"type": "sphere", "centre_ned_m": [0.0, 0.0], "radius_m": 1.0},
]


def test_obstacles_are_read_with_margins_and_the_unknown_are_named_not_guessed() -> None:
    found, notes = plan_obstacles({"obstacles": OBSTACLES})
    assert [o.kind for o in found] == ["sphere", "vertical-cylinder", "box"]
    assert [o.index for o in found] == [0, 1, 2]
    assert found[1].clearance_m == 0.25 and found[0].clearance_m == 0.0
    assert found[2].centre_ned_m == (0.0, 1.0, -0.5) and found[2].size_ned_m == (2.0, 4.0, 1.0)
    assert len(notes) == 2 and "cone" in notes[0] and "obstacle 4 (sphere)" in notes[1]


def test_signed_distance_to_each_shape() -> None:
    sphere, pole, box = plan_obstacles({"obstacles": OBSTACLES})[0]
    p = np.array([[5.0, 0.0, -7.0], [5.0, 0.0, -5.5], [0.0, 0.0, 100.0], [3.0, 1.0, -0.5],
                  [3.0, 6.0, -0.5], [0.0, 1.0, -0.5]])
    assert sphere.distance_m(p[:2]) == pytest.approx([1.0, -0.5])
    assert pole.distance_m(p[2:3]) == pytest.approx([2.5])  # height does not matter
    # outside past a face, outside past an edge, at the centre (half the smallest side in)
    assert box.distance_m(p[3:]) == pytest.approx([2.0, np.hypot(2.0, 3.0), -0.5])


def test_clearance_is_the_closest_approach_and_says_whether_the_margin_held() -> None:
    _, pole, _ = plan_obstacles({"obstacles": OBSTACLES})[0]
    t = np.linspace(0.0, 1.0, 101)
    path = np.column_stack([np.zeros_like(t), 2.0 + 0.6 * t, np.zeros_like(t)])  # towards it
    (c,) = clearances([pole], t, path)
    assert c.min_distance_m == pytest.approx(abs(3.0 - 2.6) - 0.5)
    assert c.at_t_s == 1.0 and not c.kept_margin  # inside the pole: no margin kept


def test_the_plan_scene_draws_every_obstacle_and_shells_only_where_a_margin_is_asked() -> None:
    plan = straight_line_plan((0.0, 0.0, -10.0), (10.0, 0.0, -10.0), 3.8, 0.8, 0.85)
    plan = plan.replace(problem={**plan.problem, "obstacles": OBSTACLES, "waypoints": [
        {"index": 0, "kind": "gate", "time": 2.0, "position": [4.0, 0.0, -10.0]},
        {"index": 1, "kind": "waypoint", "time": 3.0}]})
    text, notes = plan_scene(plan)
    body = json.loads(text)
    ids = [e["id"] for e in body["entities"]]
    assert ids == ["plan/path", "plan/start", "plan/goal", "plan/gate/0", "obstacle/0",
                   "obstacle/1", "obstacle/1/clearance", "obstacle/2"]
    assert all(e["frame_id"] == T.FRAME_PLAN_NED for e in body["entities"])
    assert len(notes) == 3 and "waypoint 1" in notes[0]
    pole = body["entities"][5]["cylinders"][0]
    shell = body["entities"][6]["cylinders"][0]
    assert shell["size"]["x"] == pytest.approx(pole["size"]["x"] + 0.5)
    assert shell["color"]["a"] < pole["color"]["a"]  # translucent


def test_the_layout_names_only_topics_and_fields_the_log_has() -> None:
    text = layout_json()
    json.loads(text)
    topics = {t.name: t for t in T.ALL_TOPICS}
    named = set(re.findall(r'"(/[a-z_/]+)', text))
    assert named and named <= set(topics), named - set(topics)
    for topic, field in re.findall(r'"(/[a-z_/]+)(?:\{[^}]*\})?\.([a-z_]+)', text):
        assert field in topics[topic].schema["properties"], (topic, field)


@pytest.mark.parametrize("text, host, port", [("8765", "127.0.0.1", 8765),
                                              ("0.0.0.0:9000", "0.0.0.0", 9000),
                                              (":0", "127.0.0.1", 0)])
def test_live_addresses(text: str, host: str, port: int) -> None:
    a = parse_address(text)
    assert (a.host, a.port) == (host, port) and a.url == f"ws://{host}:{port}"


@pytest.mark.parametrize("text", ["", "soon", "70000", "host name:80"])
def test_a_bad_live_address_is_one_line(text: str) -> None:
    with pytest.raises(LiveAddressError, match=r"expected \[HOST:\]PORT"):
        parse_address(text)
