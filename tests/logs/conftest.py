"""Shared flights for the log tests: a real plan, real MAVLink bytes, a real MCAP file."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import logs  # noqa: F401  (MAVLINK20 before pymavlink)
from logs import synthetic
from logs.recorder import FlightRecorder
from planner.kinematics import straight_line_plan
from planner.plan import Plan

FLIGHT = synthetic.SyntheticFlight(rate_hz=50.0, lag_s=0.24, offset_ned_m=(0.1, -0.05, 0.02),
                                   noise_m=0.01, pre_roll_s=1.0, post_roll_s=1.5,
                                   boot_at_start_s=30.0, seed=7)
HOST_START_NS = 1_800_000_000_000_000_000


@pytest.fixture(scope="session")
def plan() -> Plan:
    return straight_line_plan(np.zeros(3), np.array([12.0, 6.0, -4.0]), 3.0, 1.5, 2.0)


def record_flight(path: Path, plan: Plan,
                  flight: synthetic.SyntheticFlight = FLIGHT) -> Path:
    with FlightRecorder(path, metadata={"setup": {"vehicle": "synthetic", "rate_hz": 50}}) as rec:
        synthetic.record(rec, plan, flight, host_start_ns=HOST_START_NS)
        rec.event("info", "flight done", vehicle_time_s=None)
    return path


@pytest.fixture(scope="session")
def flight_mcap(tmp_path_factory: pytest.TempPathFactory, plan: Plan) -> Path:
    return record_flight(tmp_path_factory.mktemp("flight") / "flight.mcap", plan)
