"""The quadrotor's examples flown (issue 23): each one's own plan, streamed to the SITL
quadrotor over real UDP in 2 m/s gusts. gates-4 tracks within 0.10 m RMS and passes every
gate in flight; survey-point keeps its nose on its point of interest in flight.

The plans are tests/data/gates4-12x8.json and survey-point-10x10.json (real `mintraj plan
--example NAME --example-mesh`, scripts/regen_stored_plans.py; tests/test_stored_plan.py
keeps them valid). Each flight is the one-flight runner in lockstep (a SITL process, the
flight recorded to MCAP, the log replayed), so its figures do not depend on the
machine's load. Before the SITL fed a quadrotor plan's own attitude and thrust forward,
gates-4 aborted at 2 m of error 1.9 s in (2026-12-25).
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from mintraj.runner import FlightSpec, fly
from planner.plan import load_plan
from tests.conftest import GATES4_PLAN, SURVEY_POINT_PLAN

pytestmark = [pytest.mark.offline, pytest.mark.slow(rank=14)]

MAX_RMS_M = 0.10  # the figure


@pytest.mark.parametrize("seed", [0, 1])
def test_gates_4_flies_its_plan_in_gusts_within_10_cm_and_through_every_gate(
        seed: int, tmp_path: Path) -> None:
    plan = load_plan(GATES4_PLAN)
    assert plan.model == "quadrotor" and plan.validation["verdict"]["valid"]
    spec = FlightSpec(vehicle="quadrotor", lockstep=True, seed=seed, gust_m_s=2.0)
    outcome = fly(plan, GATES4_PLAN, spec, tmp_path, plots=False)
    assert outcome.passed, outcome.reason
    assert outcome.rms_position_error_m is not None
    assert outcome.rms_position_error_m <= MAX_RMS_M, outcome.rms_position_error_m
    assert outcome.gates_missed == ()
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    gates = [w for w in metrics["waypoints"] if w["kind"] == "gate"]
    assert len(gates) == 4
    for w in gates:
        # crossed each gate's plane, inside its 1 m radius, in the planned order
        assert w["plane_miss_m"] is not None and w["plane_miss_m"] <= 1.0, w
    print(f"seed {seed}: RMS {outcome.rms_position_error_m:.3f} m, gates crossed "
          + ", ".join(f"{w['plane_miss_m']:.2f}" for w in gates) + " m from their centres")
    times = [w["flown_at_t_s"] for w in gates]
    assert times == sorted(times)
    sitl_log = (tmp_path / "sitl.log")
    if sitl_log.exists():
        assert "no feed-forward" not in sitl_log.read_text()


POINTING_FLOWN_RAD = 0.087  # 5 deg: the plan holds 0.003 deg, gusts turn the nose


def test_survey_point_keeps_its_nose_on_the_point_in_gusts(tmp_path: Path) -> None:
    # flown (lockstep, seeds 0-2 on 2026-12-25): worst 1.9-3.6 deg, RMS 0.6-1.0 deg
    plan = load_plan(SURVEY_POINT_PLAN)
    assert plan.problem.get("point_at_ned_m") is not None
    spec = FlightSpec(vehicle="quadrotor", lockstep=True, seed=0, gust_m_s=2.0)
    outcome = fly(plan, SURVEY_POINT_PLAN, spec, tmp_path, plots=False)
    assert outcome.passed, outcome.reason
    assert outcome.rms_position_error_m is not None
    assert outcome.rms_position_error_m <= MAX_RMS_M, outcome.rms_position_error_m
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    pointing = metrics["pointing"]
    print(f"survey-point: RMS {outcome.rms_position_error_m:.3f} m, nose worst "
          f"{pointing['max_error_rad']:.3f} rad, RMS {pointing['rms_error_rad']:.3f} rad")
    assert pointing["samples"] > 300
    assert pointing["max_error_rad"] <= POINTING_FLOWN_RAD, pointing
    # each corner of the circuit passed within 15 cm
    assert [w["kind"] for w in metrics["waypoints"]] == ["pass"] * 4
    assert all(w["flown_miss_m"] <= 0.15 for w in metrics["waypoints"]), metrics["waypoints"]
