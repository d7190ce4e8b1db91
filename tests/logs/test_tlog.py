"""MAVLink telemetry logs (.tlog) replay like MCAP files, with the plan given."""

from __future__ import annotations

import json
import struct
from pathlib import Path

import numpy as np
import pytest
from pymavlink import mavutil

from logs import synthetic
from logs.replay import replay
from mintraj import cli
from planner.plan import Plan

from .conftest import FLIGHT, HOST_START_NS

pytestmark = pytest.mark.offline


def write_tlog(path: Path, plan: Plan, flight: synthetic.SyntheticFlight) -> int:
    """The flight as MAVProxy logs it: 8-byte big-endian host µs, then the frame's bytes.

    Written through pymavlink's own tlog file object (``mavutil.mavlogfile(write=True)``;
    ``mavlink_connection`` would take a path that does not exist yet for a serial port),
    each frame stamped the way mavutil.mavfile.recv_msg stamps what it logs.
    """
    log = mavutil.mavlogfile(str(path), write=True)
    count = 0
    first = None
    for item in synthetic.messages(plan, flight):
        first = item.vehicle_time_s if first is None else first
        usec = HOST_START_NS // 1000 + round((item.vehicle_time_s - first) * 1e6)
        log.write(struct.pack(">Q", usec) + item.message.get_msgbuf())
        count += 1
    log.close()
    return count


def test_a_tlog_replays_to_the_same_metrics_as_the_mcap_of_that_flight(
        flight_mcap: Path, plan: Plan, tmp_path: Path) -> None:
    tlog = tmp_path / "flight.tlog"
    count = write_tlog(tlog, plan, FLIGHT)
    plan_file = plan.save(tmp_path / "plan.json")
    from_tlog = replay(tlog, tmp_path / "tlog", plan_file, plots=False)
    from_mcap = replay(flight_mcap, tmp_path / "mcap", plots=False)
    a = json.loads(from_tlog.metrics_path.read_text())
    b = json.loads(from_mcap.metrics_path.read_text())
    assert a["source_format"] == "tlog" and a["message_count"] == count
    assert a["plan_start_vehicle_s"] == pytest.approx(b["plan_start_vehicle_s"], abs=2e-6)
    for key in ("rms_position_error_m", "max_position_error_m", "rms_position_error_x_m",
                "rms_velocity_error_m_s", "lag_s", "rms_path_distance_m",
                "flight_duration_s", "compared_samples", "setpoints"):
        assert a[key] == pytest.approx(b[key], rel=1e-6, abs=1e-9), key
    modes = [line for line in from_tlog.report_path.read_text().splitlines() if "| yes |" in line]
    assert [m.split("|")[2].strip() for m in modes] == ["POSCTL", "OFFBOARD", "LOITER"]


def test_a_tlog_without_plan_is_refused_in_one_line(plan: Plan, tmp_path: Path,
                                                    capsys: pytest.CaptureFixture[str]) -> None:
    tlog = tmp_path / "flight.tlog"
    write_tlog(tlog, plan, FLIGHT)
    code = cli.main(["replay", str(tlog), "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err.strip()
    assert code == 2 and "no plan found" in err and "--plan" in err
    assert len(err.splitlines()) == 1


def test_a_tlog_gives_the_flown_pointing_as_the_mcap_of_that_flight(tmp_path: Path) -> None:
    # ATTITUDE read from both formats on the vehicle's clock: the same flown nose angle
    from logs.synthetic import SyntheticFlight
    from planner.kinematics import straight_line_plan
    from tests.logs.conftest import record_flight

    line = straight_line_plan(np.array([0.0, 0.0, -5.0]), np.array([12.0, 0.0, -5.0]),
                              3.0, 1.5, 2.0)
    plan = line.replace(problem={**line.problem, "point_at_ned_m": [100.0, 10.0, 0.0]})
    flight = SyntheticFlight(lag_s=0.0)
    tlog = tmp_path / "flight.tlog"
    write_tlog(tlog, plan, flight)
    mcap = record_flight(tmp_path / "flight.mcap", plan, flight)
    plan_file = plan.save(tmp_path / "plan.json")
    a = json.loads(replay(tlog, tmp_path / "tlog", plan_file, plots=False)
                   .metrics_path.read_text())["pointing"]
    b = json.loads(replay(mcap, tmp_path / "mcap", plan_file, plots=False)
                   .metrics_path.read_text())["pointing"]
    assert a["samples"] == b["samples"] > 100
    assert a["max_error_rad"] == pytest.approx(b["max_error_rad"], abs=1e-6)
    assert a["max_error_rad"] == pytest.approx(np.arctan2(10.0, 88.0), abs=2e-3)
