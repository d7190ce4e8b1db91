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

pytestmark = pytest.mark.offline

# Metres: what "the same figures" means (they came out bit-identical on this machine).
SAME_M = 1e-3
BURNER = "import time\nend = time.monotonic() + 120\nwhile time.monotonic() < end: pass\n"
COMPARED = ("rms_position_error_m", "max_position_error_m", "rms_position_error_x_m",
            "rms_position_error_y_m", "rms_position_error_z_m", "max_path_distance_m",
            "rms_path_distance_m", "plan_start_vehicle_s")


def _fly(tmp: Path, name: str) -> dict[str, float]:
    plan = straight_line_plan([0, 0, -5], [12, 0, -5], 3.8, 0.8, 0.85)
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


def _faults(note: str) -> list[int]:
    """Lost and cut counts of the relay's note, both ways (forwarded and received counts
    include the lockstep clock's own traffic, which no fault touches)."""
    import re

    return [int(n) for n in re.findall(r"(\d+) (?:lost|cut)", note)]


@pytest.mark.timeout(300)
def test_a_lossy_lockstep_flight_with_a_cut_loses_the_same_datagrams_every_time(
        tmp_path: Path) -> None:
    from mavio.relay import Faults
    from mintraj.runner import LinkFaults

    plan = straight_line_plan([0, 0, -5], [12, 0, -5], 3.8, 0.8, 0.85)
    plan_path = tmp_path / "plan.json"
    plan.save(plan_path)
    each_way = Faults(loss=0.1)
    spec = FlightSpec(lockstep=True, seed=5, gust_m_s=1.0, link_faults=LinkFaults(
        to_vehicle=each_way, to_gcs=each_way, cut_at_s=3.0, cut_duration_s=0.4, seed=5))
    runs = [fly(plan, plan_path, spec, tmp_path / name) for name in ("one", "two")]
    notes = [next(n for n in r.notes if n.startswith("fault relay")) for r in runs]
    lost_and_cut = [_faults(n) for n in notes]
    assert lost_and_cut[0] == lost_and_cut[1], notes
    assert min(lost_and_cut[0][0], lost_and_cut[0][2]) > 10, notes  # lost, both ways
    assert lost_and_cut[0][1] > 0 and lost_and_cut[0][3] > 0, notes  # and cut
    assert all(r.passed for r in runs), [r.reason for r in runs]
    metrics = [json.loads((tmp_path / name / "metrics.json").read_text())
               for name in ("one", "two")]
    for key in COMPARED:
        assert abs(metrics[0][key] - metrics[1][key]) <= SAME_M, (key, metrics)
