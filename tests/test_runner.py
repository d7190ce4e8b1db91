"""The one-flight runner in lockstep: the same flight gives the same figures whether the
machine is idle or saturated (a real SITL process, real UDP, real MCAP, real replay)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from mintraj.runner import FlightSpec, RunError, fly
from planner.kinematics import straight_line_plan

# Metres: what "the same figures" means (they came out bit-identical on this machine).
SAME_M = 1e-3
BURNER = "import time\nend = time.monotonic() + 120\nwhile time.monotonic() < end: pass\n"
COMPARED = ("rms_position_error_m", "max_position_error_m", "rms_position_error_x_m",
            "rms_position_error_y_m", "rms_position_error_z_m", "max_path_distance_m",
            "rms_path_distance_m", "plan_start_vehicle_s")


def _fly(tmp: Path, name: str) -> dict[str, float]:
    plan = straight_line_plan([0, 0, -5], [20, 0, -5], 3.8, 0.8, 0.85)
    plan_path = tmp / "plan.json"
    plan.save(plan_path)
    spec = FlightSpec(lockstep=True, seed=3, gust_m_s=2.0, wind_m_s=1.0)
    out = fly(plan, plan_path, spec, tmp / name)
    assert out.passed, out.reason
    metrics: dict[str, float] = json.loads((tmp / name / "metrics.json").read_text())
    return metrics


@pytest.mark.timeout(240)
def test_a_lockstep_flight_gives_the_same_figures_on_an_idle_and_a_saturated_machine(
        tmp_path: Path) -> None:
    idle = _fly(tmp_path, "idle")
    burners = [subprocess.Popen([sys.executable, "-c", BURNER]) for _ in range(2 * (
        os.cpu_count() or 1))]
    try:
        loaded = _fly(tmp_path, "loaded")
    finally:
        for proc in burners:
            proc.kill()
            proc.wait()
    assert idle["rms_position_error_m"] > 0.005  # the gusts did push it about
    for key in COMPARED:
        assert abs(idle[key] - loaded[key]) <= SAME_M, (key, idle[key], loaded[key])


def test_lockstep_refuses_what_it_cannot_make_deterministic() -> None:
    with pytest.raises(RunError, match="pymavlink"):
        FlightSpec(lockstep=True, backend="mavsdk")
    with pytest.raises(RunError, match="lead"):
        FlightSpec(lockstep=True, lead_s=0.05)
