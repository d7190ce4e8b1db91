"""A plan with a stop and a gate (issue 23), flown on the real SITL over real UDP.

The plan is a real solve: the point mass on a pinned 6 x 5 mesh, a stop with a 1 s dwell
and a gate with a normal (on the line from the stop to the goal, so that the optimum goes
through its centre, not along its rim). It is flown twice by the one-flight runner in
lockstep (a SITL process, the flight recorded to MCAP, the log replayed): (a) as a
setpoint stream, (b) as a mission (upload --as-mission's mission). The replay reports
each waypoint's flown miss; the mission the vehicle sent back (its MISSION_ITEM_INT
frames in the log) has each waypoint's item at the planned position with its params.
"""

from __future__ import annotations

import base64
import itertools
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from mcap.reader import make_reader
from pymavlink.dialects.v20 import common as mavlink2

from gcs.mission import WAYPOINT_ACCEPTANCE_M, GeoOrigin, plan_to_mission
from logs.reader import read_flight
from mavio.protocol import MavCmd, MavFrame
from mintraj.runner import FlightSpec, fly
from planner.models.point_mass import PointMassModel
from planner.plan import Plan
from planner.problem import Mesh, Method, Waypoint, hover_to_hover
from planner.solve import solve
from planner.validate import validate_plan

pytestmark = [pytest.mark.offline, pytest.mark.slow(rank=16)]

STOP = Waypoint((6.0, 3.0, -10.0), "stop", dwell_s=1.0)
GATE = Waypoint((11.0, 1.5, -10.0), "gate", radius_m=0.5, normal_ned=(10.0, -3.0, 0.0))
ORIGIN = GeoOrigin(47.397742, 8.545594)
WIRE_M = 0.02  # 1e-7 degree of latitude/longitude is ~1 cm


@pytest.fixture(scope="module")
def plan_path(tmp_path_factory: pytest.TempPathFactory) -> Path:
    problem = hover_to_hover(PointMassModel(), (0.0, 0.0, -10.0), (16.0, 0.0, -10.0),
                             speed_max_m_s=3.0, accel_max_m_s2=1.0, jerk_max_m_s3=1.0,
                             state_bounds={}, control_bounds={}, waypoints=(STOP, GATE))
    plan = solve(problem, Method(mesh=Mesh(6, 5)))
    plan = plan.replace(validation=validate_plan(plan))
    assert plan.validation["verdict"]["valid"], plan.validation["verdict"]["line"]
    path: Path = tmp_path_factory.mktemp("plan") / "plan.json"
    plan.save(path)
    return path


def _plan(path: Path) -> Plan:
    from planner.plan import load_plan
    return load_plan(path)


def _waypoint_items(items: list[Any], origin: GeoOrigin, plan: Plan,
                    offset: tuple[float, float, float]) -> dict[str, Any]:
    """The NAV_WAYPOINT item at each of the plan's waypoints, by kind."""
    found = {}
    for w in plan.waypoints:
        want = np.asarray(w.position_ned_m) + np.asarray(offset)
        near = [i for i in items if i.command == MavCmd.NAV_WAYPOINT and np.linalg.norm(
            np.asarray(origin.to_local(i.x, i.y, i.z)) - want) <= WIRE_M]
        assert len(near) == 1, (w, [origin.to_local(i.x, i.y, i.z) for i in items])
        found[w.kind] = near[0]
    return found


def _check_params(found: dict[str, Any]) -> None:
    stop, gate = found["stop"], found["gate"]
    assert (stop.param1, stop.param2, stop.param3) == pytest.approx(
        (STOP.dwell_s, WAYPOINT_ACCEPTANCE_M, 0.0))
    assert (gate.param1, gate.param2, gate.param3) == pytest.approx((0.0, GATE.radius_m, 0.0))


def test_the_mission_has_an_item_at_each_waypoint_with_its_hold_and_radius(plan_path):
    plan = _plan(plan_path)
    offset = (2.0, -1.0, -3.0)
    items = plan_to_mission(plan, ORIGIN, offset)
    found = _waypoint_items(items, ORIGIN, plan, offset)
    _check_params(found)
    # a speed change before every waypoint but the first, none after the last
    kinds = [i.command for i in items]
    assert kinds[0] == MavCmd.NAV_WAYPOINT and kinds[-1] == MavCmd.NAV_WAYPOINT
    assert all(a != b for a, b in itertools.pairwise(kinds))
    # the leg leaving the stop is timed from its departure, not its arrival (the dwell)
    after = items[found["stop"].seq + 1]
    assert after.command == MavCmd.DO_CHANGE_SPEED and after.param2 > 0.5


def _flown(plan_path: Path, out: Path, mission: bool) -> Any:
    spec = FlightSpec(lockstep=True, seed=2, gust_m_s=0.5, mission=mission)
    outcome = fly(_plan(plan_path), plan_path, spec, out, plots=False)
    assert outcome.passed, outcome.reason
    metrics = json.loads((out / "metrics.json").read_text())
    kinds = [w["kind"] for w in metrics["waypoints"]]
    assert kinds == ["stop", "gate"]
    assert metrics["gates_missed"] == [] and not outcome.gates_missed
    assert "## Waypoints and gates" in (out / "report.md").read_text()
    for w in metrics["waypoints"]:
        print(f"{'mission' if mission else 'stream'}: {w['kind']} flown miss "
              f"{w['flown_miss_m']:.3f} m at plan time {w['flown_at_t_s']:.2f} s (planned "
              f"{w['planned_time_s']:.2f} s), plane crossing {w['plane_miss_m']}")
    return outcome, metrics


@pytest.mark.timeout(300)
def test_a_streamed_waypoint_plan_is_flown_through_its_stop_and_gate(plan_path, tmp_path):
    outcome, metrics = _flown(plan_path, tmp_path, mission=False)
    flight = read_flight(outcome.flight_log)
    assert len(flight.setpoints) > 0
    stop, gate = metrics["waypoints"]
    assert stop["flown_miss_m"] < 0.2
    assert gate["passed"] and gate["plane_miss_m"] < 0.2
    # the stream keeps the plan's clock: each waypoint within 0.5 s of its planned time
    for w in (stop, gate):
        lo, hi = w["planned_time_s"] - 0.5, w["planned_time_s"] + w["dwell_s"] + 0.5
        assert lo <= w["flown_at_t_s"] <= hi, w


def _read_back(log: Path) -> tuple[list[Any], GeoOrigin]:
    """The MISSION_ITEM_INT the vehicle sent (the ground station's read-back), and home."""
    parser = mavlink2.MAVLink(None)
    items, home = {}, None
    with log.open("rb") as f:
        for _, _, msg in make_reader(f).iter_messages(topics=["/mavlink/raw"]):
            body = json.loads(msg.data)
            if body["direction"] != "rx":
                continue
            m = parser.parse_char(base64.b64decode(body["data_base64"]))
            if m is not None and m.get_type() == "MISSION_ITEM_INT":
                items[m.seq] = m
            elif m is not None and m.get_type() == "HOME_POSITION":
                home = GeoOrigin(m.latitude * 1e-7, m.longitude * 1e-7, (m.x, m.y, m.z))
    assert home is not None and items
    return [items[k] for k in sorted(items)], home


@pytest.mark.timeout(300)
def test_a_waypoint_plan_flown_as_a_mission_reads_back_its_waypoint_items(plan_path,
                                                                         tmp_path):
    outcome, metrics = _flown(plan_path, tmp_path, mission=True)
    plan = _plan(plan_path)
    items, home = _read_back(outcome.flight_log)
    assert items[0].command == MavCmd.NAV_TAKEOFF
    assert all(i.frame == MavFrame.GLOBAL_RELATIVE_ALT_INT for i in items
               if i.command == MavCmd.NAV_WAYPOINT)
    _check_params(_waypoint_items(items, home, plan, outcome.flight.offset_ned_m))
    stop, gate = metrics["waypoints"]
    # the autopilot flies to the stop's item and holds there within its acceptance radius
    assert stop["flown_miss_m"] <= WAYPOINT_ACCEPTANCE_M + 0.05
    assert gate["passed"]
