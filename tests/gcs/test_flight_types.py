"""The flight's value types and its log seam: typed timings, a log that cannot stop a flight."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import get_args

import pytest

from gcs.flight_types import PHASES, FlightTimings, Step
from gcs.recording import GuardedLog, NullLog
from logs.recorder import FlightRecorder

pytestmark = pytest.mark.offline


def test_every_timing_step_is_a_field_and_every_field_a_step():
    assert set(get_args(Step)) == {f.name for f in dataclasses.fields(FlightTimings)}


def test_a_step_is_stamped_by_name_and_a_wrong_name_is_an_error():
    t = FlightTimings().stamped("armed_s", 3.0)
    assert t.armed_s == 3.0 and t.stamped("armed_s", 4.0, first_only=True).armed_s == 3.0
    with pytest.raises(TypeError):
        t.stamped("armd_s", 1.0)  # type: ignore[arg-type]


def test_the_phases_are_the_procedures_steps_in_order():
    assert PHASES[0] == "connect" and PHASES[-2:] == ("done", "abort")


def test_a_log_that_fails_is_reported_once_and_the_flight_goes_on(tmp_path: Path, capsys):
    recorder = FlightRecorder(tmp_path / "flight.mcap")
    log = GuardedLog(recorder)
    log.event("info", "before")
    recorder.close()  # the disk is gone, or someone closed it: every write now raises
    log.phase("stream", "after")
    log.tracking_error(1.0, (0.1, 0.2, 0.3))
    log.event("info", "still after")
    err = capsys.readouterr().err
    assert err.count("the flight log stopped") == 1
    assert "phase: RecorderClosedError" in err and log.failure is not None


def test_the_null_log_takes_everything():
    log = NullLog()
    log.event("error", "x")
    log.reference(0.0, (0, 0, 0), (0, 0, 0), (0, 0, 0), 0.0, None, lead_s=0.1)
    log.mavlink(object(), "tx")
