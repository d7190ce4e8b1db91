"""The replay's flown miss at each planned waypoint and gate, and a gate missed in flight
as a failed check (real MCAP files of synthesized flights: logs/synthetic.py)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from logs import synthetic
from logs.replay import replay
from logs.waypoints import WINDOW_S, PlannedWaypoint, flown_misses
from mintraj.flight_test import FlightTestResult, gate_check
from mintraj.runner import RunError
from planner.kinematics import straight_line_plan
from planner.plan import Plan, WaypointPassage

from .conftest import record_flight

pytestmark = pytest.mark.offline

CLEAN = synthetic.SyntheticFlight(lag_s=0.0, noise_m=0.0, seed=3)


def _course(normal: tuple[float, float, float] | None = (1.0, 0.0, 0.0)) -> Plan:
    """12 m north, a stop-free straight line with a pass-through at 4 m and a gate of
    radius 0.5 m at 8 m (its centre on the path), normal along the flight."""
    plan = straight_line_plan(np.array([0.0, 0.0, -5.0]), np.array([12.0, 0.0, -5.0]),
                              3.0, 1.5, 2.0)
    t = np.linspace(0.0, plan.tf_s, 4001)
    north = plan.position_ned_m(t)[:, 0]
    passages, spec = [], []
    for k, (kind, at_m) in enumerate((("pass", 4.0), ("gate", 8.0))):
        t_s = float(t[np.argmin(np.abs(north - at_m))])
        p = tuple(float(v) for v in plan.position_ned_m(t_s)[0])
        passages.append(WaypointPassage(k, kind, t_s, p, p, k + 1))
        entry = {"kind": kind, "position_ned_m": list(p)}
        if kind == "gate":
            entry |= {"radius_m": 0.5, **({"normal_ned": list(normal)} if normal else {})}
        spec.append(entry)
    return plan.replace(waypoints=tuple(passages),
                        problem={**plan.problem, "waypoints": spec})


def _replayed(tmp_path: Path, plan: Plan, flight: synthetic.SyntheticFlight):
    log = record_flight(tmp_path / "flight.mcap", plan, flight)
    return replay(log, tmp_path / "replay", plan, plots=False)


def test_a_flight_on_the_plan_passes_its_gate_and_misses_each_waypoint_by_its_error(
        tmp_path):
    plan = _course()
    offset = (0.0, 0.3, 0.0)  # 0.3 m east of the path all along: inside the 0.5 m gate
    result = _replayed(tmp_path, plan, synthetic.SyntheticFlight(lag_s=0.0, offset_ned_m=offset))
    assert [m.waypoint.kind for m in result.waypoints] == ["pass", "gate"]
    for m in result.waypoints:
        assert m.miss_m == pytest.approx(0.3, abs=2e-3)  # 50 Hz samples, 6 cm apart
        assert m.at_t_s == pytest.approx(m.waypoint.time_s, abs=0.03)
    gate = result.waypoints[1]
    assert gate.passed and gate.plane_miss_m == pytest.approx(0.3, abs=1e-6)
    assert result.gates_missed == ()
    body = json.loads(result.metrics_path.read_text())
    assert body["gates_missed"] == []
    assert [w["kind"] for w in body["waypoints"]] == ["pass", "gate"]
    assert body["waypoints"][1]["radius_m"] == 0.5 and body["waypoints"][1]["passed"] is True
    report = result.report_path.read_text()
    assert "## Waypoints and gates" in report and "| 1 | gate r 0.5 m" in report


def test_a_gate_flown_past_outside_its_radius_is_missed_and_fails_the_flight_test(
        tmp_path, capsys):
    result = _replayed(tmp_path, _course(), synthetic.SyntheticFlight(
        lag_s=0.0, offset_ned_m=(0.0, 0.7, 0.0)))
    (line,) = result.gates_missed
    assert line.startswith("gate 1 (radius 0.5 m at 7.99") and "passed 0.700 m from" in line
    assert "**Missed**: gate 1" in result.report_path.read_text()
    res = FlightTestResult(tmp_path, tmp_path, tmp_path, None, None, None, 1.0, True, False,
                           "", 0.01, 0.02, 1.0, gates_missed=result.gates_missed)
    assert gate_check(res) == 1
    assert f"mintraj flight-test: {line}" in capsys.readouterr().err
    assert gate_check(FlightTestResult(tmp_path, tmp_path, tmp_path, None, None, None, 1.0,
                                       True, False, "", 0.01, 0.02, 1.0)) == 0


def test_a_gate_crossed_against_its_normal_is_missed(tmp_path):
    result = _replayed(tmp_path, _course(normal=(-1.0, 0.0, 0.0)), CLEAN)
    gate = result.waypoints[1]
    assert gate.miss_m == pytest.approx(0.0, abs=0.04) and gate.plane_miss_m is None
    assert not gate.passed
    assert "never crossed its plane along the normal" in result.gates_missed[0]


def test_a_gate_without_a_normal_is_judged_by_the_miss_alone(tmp_path):
    result = _replayed(tmp_path, _course(normal=None), CLEAN)
    assert result.waypoints[1].passed and result.waypoints[1].plane_miss_m is None


def test_the_window_is_two_seconds_either_side_cut_at_the_neighbours():
    a = PlannedWaypoint(0, "pass", 5.0, (0.0, 0.0, 0.0))
    b = PlannedWaypoint(1, "stop", 6.0, (1.0, 0.0, 0.0), dwell_s=1.5)
    c = PlannedWaypoint(2, "pass", 20.0, (2.0, 0.0, 0.0))
    t = np.linspace(0.0, 30.0, 3001)
    flown = np.zeros((len(t), 3))  # a vehicle that sat at waypoint a's point throughout
    ma, mb, mc = flown_misses([a, b, c], t, flown)
    assert ma.window_s == (5.0 - WINDOW_S, 6.0)  # cut at b's arrival
    assert mb.window_s == (5.0, 7.5 + WINDOW_S)  # from a's time to b's departure + 2 s
    assert mc.window_s == (20.0 - WINDOW_S, 20.0 + WINDOW_S)
    assert (ma.miss_m, mb.miss_m, mc.miss_m) == (0.0, 1.0, 2.0)
    # in order (a mission): each window opens where the previous waypoint was passed
    far = np.column_stack([np.clip(t / 10.0, 0.0, 2.0), np.zeros_like(t), np.zeros_like(t)])
    ia, ib, ic = flown_misses([a, b, c], t, far, in_order=True)
    assert ia.at_t_s == 0.0 and ib.at_t_s == pytest.approx(10.0)
    assert ic.window_s[0] == ib.at_t_s and ic.miss_m == pytest.approx(0.0)


def test_a_plan_without_waypoints_reports_none(tmp_path, plan):
    result = _replayed(tmp_path, plan, CLEAN)
    assert result.waypoints == () and result.gates_missed == ()
    assert "Waypoints and gates" not in result.report_path.read_text()


def test_a_mission_flight_test_is_judged_by_its_distance_from_the_path(tmp_path):
    # flight-test --as-mission: the mission flies PX4's own timing between its items, so
    # --max-rms-m holds the flown path's distance from the planned path, which the
    # summary shows beside the (meaningless for it) time-aligned error
    from mintraj.flight_test import FlightTestConfig, summary

    cfg = FlightTestConfig(mission=True, plan_path=tmp_path / "plan.json")
    assert cfg.flight_spec().mission is True
    with pytest.raises(RunError, match="pymavlink backend"):
        FlightTestConfig(mission=True, backend="mavsdk")
    res = FlightTestResult(tmp_path, tmp_path, tmp_path, None, None, None, 8.3, True, False,
                           "", 8.15, 11.5, 19.4, mission=True, rms_path_distance_m=0.278)
    assert res.judged_rms_m == 0.278
    text = summary(res)
    assert "path        RMS 0.278 m from the planned path" in text
    assert "time-aligned: a mission keeps its own timing" in text
    stream = FlightTestResult(tmp_path, tmp_path, tmp_path, None, None, None, 8.3, True,
                              False, "", 0.06, 0.15, 9.0, rms_path_distance_m=0.05)
    assert stream.judged_rms_m == 0.06 and "path        RMS" not in summary(stream)


def test_the_replay_measures_the_flown_nose_against_the_plan_s_point_of_interest(tmp_path):
    # a straight 12 m north at heading 0 with a target 100 m north, 10 m east: the nose
    # is off the line of sight by atan(10 / (100 - north)), worst at the end; flown
    # through ATTITUDE and LOCAL_POSITION_NED of a recorded log, in the plan's frame
    # (the ground station's origin offset taken off)
    plan = straight_line_plan(np.array([0.0, 0.0, -5.0]), np.array([12.0, 0.0, -5.0]),
                              3.0, 1.5, 2.0)
    pointed = plan.replace(problem={**plan.problem, "point_at_ned_m": [100.0, 10.0, 0.0]})
    result = _replayed(tmp_path, pointed, synthetic.SyntheticFlight(
        lag_s=0.0, origin_ned_m=(3.0, -2.0, 0.0)))
    body = json.loads(result.metrics_path.read_text())
    got = body["pointing"]
    assert got["samples"] > 100
    assert got["max_error_rad"] == pytest.approx(np.arctan2(10.0, 88.0), abs=2e-3)
    assert got["max_error_t_s"] == pytest.approx(plan.tf_s, abs=0.05)
    assert np.arctan2(10.0, 100.0) < got["rms_error_rad"] < np.arctan2(10.0, 88.0)
    assert "## Pointing (flown)" in result.report_path.read_text()
    # without a target, no figure
    (tmp_path / "plain").mkdir()
    plain = _replayed(tmp_path / "plain", plan, synthetic.SyntheticFlight(lag_s=0.0))
    assert json.loads(plain.metrics_path.read_text())["pointing"] is None
