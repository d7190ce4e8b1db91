"""Replay against the plan: metrics checked by an independent computation from raw bytes."""

from __future__ import annotations

import base64
import dataclasses
import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from mcap.reader import make_reader
from pymavlink.dialects.v20 import common as mavlink2

from logs import synthetic
from logs.recorder import FlightRecorder
from logs.replay import replay
from mavio.protocol import (
    MASK_POSITION_YAW,
    MASK_TRAJECTORY,
    MavFrame,
)
from mintraj import cli
from planner.plan import Plan, plan_from_dict

from .conftest import FLIGHT, record_flight

pytestmark = pytest.mark.offline


def _raw_frames(path: Path) -> tuple[list[tuple[int, tuple[str, Any]]], Plan]:
    """(publish_time, (direction, pymavlink message)) of every raw frame; the attached plan."""
    parser = mavlink2.MAVLink(None)
    frames = []
    with path.open("rb") as f:
        reader = make_reader(f)
        plan = plan_from_dict(json.loads(next(iter(reader.iter_attachments())).data))
        for _, _, msg in reader.iter_messages(topics=["/mavlink/raw"]):
            body = json.loads(msg.data)
            decoded = parser.parse_char(base64.b64decode(body["data_base64"]))
            frames.append((msg.publish_time, body["direction"], decoded))
    return [(t, (d, m)) for t, d, m in frames], plan


def _independent(path: Path) -> dict[str, float]:
    """The metrics computed here from the raw MAVLink frames, sample by sample."""
    frames, plan = _raw_frames(path)
    t0 = min(t for t, (d, m) in frames
             if d == "tx" and m.get_type() == "SET_POSITION_TARGET_LOCAL_NED") / 1e9
    samples = sorted((m.time_boot_ms / 1000.0, (m.x, m.y, m.z), (m.vx, m.vy, m.vz))
                     for _, (d, m) in frames if d == "rx" and m.get_type() == "LOCAL_POSITION_NED")
    sq_p, sq_v, max_p = [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], 0.0
    count = 0
    for t, p, v in samples:
        tp = t - t0
        if not 0.0 <= tp <= plan.tf_s:
            continue
        ref_p = plan.position_ned_m(tp)[0]
        ref_v = plan.position_ned_m(tp, 1)[0]
        ep = [p[i] - ref_p[i] for i in range(3)]
        ev = [v[i] - ref_v[i] for i in range(3)]
        for i in range(3):
            sq_p[i] += ep[i] ** 2
            sq_v[i] += ev[i] ** 2
        max_p = max(max_p, math.sqrt(sum(x * x for x in ep)))
        count += 1
    return {
        "rms_position_error_m": math.sqrt(sum(sq_p) / count),
        "max_position_error_m": max_p,
        "rms_position_error_x_m": math.sqrt(sq_p[0] / count),
        "rms_position_error_y_m": math.sqrt(sq_p[1] / count),
        "rms_position_error_z_m": math.sqrt(sq_p[2] / count),
        "rms_velocity_error_m_s": math.sqrt(sum(sq_v) / count),
        "rms_velocity_error_z_m_s": math.sqrt(sq_v[2] / count),
        "flight_duration_s": samples[-1][0] - samples[0][0],
        "compared_samples": count,
        "plan_start_vehicle_s": t0,
    }


def test_metrics_equal_an_independent_computation_from_the_raw_messages(
        flight_mcap: Path, tmp_path: Path) -> None:
    result = replay(flight_mcap, tmp_path / "out", plots=False)
    written = json.loads(result.metrics_path.read_text())
    expected = _independent(flight_mcap)
    for key, value in expected.items():
        assert written[key] == pytest.approx(value, rel=1e-9, abs=1e-12), key
    assert written["plan_start_vehicle_s"] == pytest.approx(FLIGHT.boot_at_start_s)
    assert written["alignment"] == "setpoints" and written["complete"] is True


def test_lag_is_the_delay_the_vehicle_flew_with(plan: Plan, tmp_path: Path) -> None:
    for lag in (0.0, 0.13, 0.5):
        flight = synthetic.SyntheticFlight(lag_s=lag, noise_m=0.005, seed=3)
        path = record_flight(tmp_path / f"lag{lag}.mcap", plan, flight)
        metrics = json.loads(replay(path, tmp_path / f"lag{lag}", plots=False)
                             .metrics_path.read_text())
        assert metrics["lag_s"] == pytest.approx(lag, abs=0.01)
        # the error of a pure delay: |p(t) - p(t - lag)| <= v_max * lag, met at cruise
        assert metrics["max_position_error_m"] <= 3.0 * lag + 0.03


def test_a_plan_flown_from_another_origin_compares_in_the_vehicle_frame(
        plan: Plan, tmp_path: Path) -> None:
    base = record_flight(tmp_path / "here.mcap", plan)
    moved_flight = dataclasses.replace(FLIGHT, origin_ned_m=(5.0, -3.0, -1.5))
    moved = record_flight(tmp_path / "there.mcap", plan, moved_flight)
    a = replay(base, tmp_path / "a", plots=False).metrics
    b = replay(moved, tmp_path / "b", plots=False).metrics
    assert b.origin_offset_ned_m == pytest.approx((5.0, -3.0, -1.5), abs=1e-5)
    assert a.origin_offset_ned_m == pytest.approx((0.0, 0.0, 0.0), abs=1e-6)
    for key in ("rms_position_error_m", "max_position_error_m", "rms_path_distance_m",
                "lag_s", "rms_velocity_error_m_s"):
        assert getattr(b, key) == pytest.approx(getattr(a, key), rel=1e-4, abs=1e-5), key
    given = replay(moved, tmp_path / "c", plots=False, origin_offset_ned_m=(0.0, 0.0, 0.0))
    assert given.metrics.rms_position_error_m > 5.0  # the shift itself, when told it is none


def test_path_distance_matches_a_brute_force_nearest_point(flight_mcap: Path,
                                                           tmp_path: Path) -> None:
    frames, plan = _raw_frames(flight_mcap)
    points = np.array([(m.x, m.y, m.z) for _, (d, m) in frames
                       if d == "rx" and m.get_type() == "LOCAL_POSITION_NED"
                       and 0 <= m.time_boot_ms / 1000 - FLIGHT.boot_at_start_s <= plan.tf_s])
    dense = plan.position_ned_m(np.linspace(0.0, plan.tf_s, 40001))
    nearest = np.array([np.min(np.linalg.norm(dense - p, axis=1)) for p in points])
    metrics = json.loads(replay(flight_mcap, tmp_path / "o", plots=False)
                         .metrics_path.read_text())
    # 40001 samples of a 14 m path: brute force overestimates by at most ~0.2 mm
    assert metrics["max_path_distance_m"] == pytest.approx(nearest.max(), abs=5e-4)
    assert metrics["rms_path_distance_m"] == pytest.approx(
        math.sqrt(np.mean(nearest**2)), abs=5e-4)


def test_reference_samples_align_the_plan_when_the_stream_holds_before_and_after(
        plan: Plan, tmp_path: Path) -> None:
    """A ground station streams hold setpoints before the plan (PX4 wants a stream before
    OFFBOARD) and after it, recording t_plan = 0 and tf for them; the holds outlast the
    plan, so a plain median over all reference samples would be pulled off."""
    path = tmp_path / "holds.mcap"
    gcs = mavlink2.MAVLink(None, srcSystem=255)
    t_host = 1_800_000_000_000_000_000
    flight = synthetic.SyntheticFlight(lag_s=0.0, boot_at_start_s=20.0, pre_roll_s=3.0,
                                       post_roll_s=12.0)
    start, end = plan.position_ned_m([0.0, plan.tf_s])
    with FlightRecorder(path) as rec:
        rec.attach_plan(plan)
        for item in synthetic.messages(plan, flight):
            log_ns = t_host + round(item.vehicle_time_s * 1e9)
            tp = item.vehicle_time_s - flight.boot_at_start_s
            holding = tp < -1e-9 or tp > plan.tf_s + 1e-9
            if item.message.get_type() == "LOCAL_POSITION_NED" and holding:
                p = start if tp < 0 else end
                hold = mavlink2.MAVLink_set_position_target_local_ned_message(
                    0, 1, 1, MavFrame.LOCAL_NED, MASK_POSITION_YAW, *p, 0, 0, 0, 0, 0, 0, 0, 0)
                hold.pack(gcs)
                rec.mavlink(hold, "tx", log_time_ns=log_ns)
                t_ref = 0.0 if tp < 0 else plan.tf_s
                rec.reference(t_ref, p, [0, 0, 0], [0, 0, 0], 0.0, item.vehicle_time_s,
                              log_time_ns=log_ns)
            rec.mavlink(item.message, item.direction, log_time_ns=log_ns)
            if item.message.get_type() == "SET_POSITION_TARGET_LOCAL_NED":
                rec.reference(tp, plan.position_ned_m(tp)[0], plan.position_ned_m(tp, 1)[0],
                              plan.position_ned_m(tp, 2)[0], 0.0, item.vehicle_time_s,
                              log_time_ns=log_ns)
    result = replay(path, tmp_path / "o", plots=False)
    metrics = result.metrics
    assert metrics.alignment == "reference"
    assert metrics.plan_start_vehicle_s == pytest.approx(20.0, abs=1e-6)
    assert result.alignment.setpoint_stream_start_s == pytest.approx(17.0, abs=1e-6)
    assert metrics.rms_position_error_m < 1e-5  # lag 0, no noise, no offset
    assert metrics.origin_offset_ned_m == pytest.approx((0.0, 0.0, 0.0), abs=1e-6)


def test_replay_writes_plots_and_a_report_that_shows_them(flight_mcap: Path,
                                                          tmp_path: Path) -> None:
    result = replay(flight_mcap, tmp_path / "full")
    names = sorted(p.name for p in result.plots)
    assert names == ["error.png", "path_horizontal.png", "position.png", "velocity.png"]
    report = result.report_path.read_text()
    metrics = json.loads(result.metrics_path.read_text())
    for p in result.plots:
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and p.stat().st_size > 10_000
        assert f"]({p.name})" in report
    assert f"{metrics['rms_position_error_m']:.3f}" in report
    assert "OFFBOARD" in report and "LOITER" in report


def _cli(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str]:
    code = cli.main(argv)
    err = capsys.readouterr().err.strip()
    return code, err


def test_bad_input_ends_in_one_line_and_exit_code_2(
        flight_mcap: Path, plan: Plan, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    text = tmp_path / "notes.txt"
    text.write_text("not a flight log\n" * 10)
    no_plan = tmp_path / "noplan.mcap"
    veh = mavlink2.MAVLink(None, srcSystem=1)
    with FlightRecorder(no_plan) as rec:
        lp = mavlink2.MAVLink_local_position_ned_message(1000, 0, 0, 0, 0, 0, 0)
        lp.pack(veh)
        rec.mavlink(lp, "rx")
    no_positions = tmp_path / "nopos.mcap"
    with FlightRecorder(no_positions) as rec:
        rec.attach_plan(plan)
        rec.event("info", "nothing flew")
    bad_plan = tmp_path / "plan.json"
    bad_plan.write_text('{"format": "something-else"}')
    cases = {
        str(text): "neither an MCAP file",
        str(tmp_path / "missing.mcap"): "cannot read",
        str(no_plan): "no plan found",
        str(no_positions): "no position messages",
    }
    for path, phrase in cases.items():
        code, err = _cli(["replay", path, "--out", str(tmp_path / "o")], capsys)
        assert code == 2 and phrase in err and len(err.splitlines()) == 1, (path, err)
    code, err = _cli(["replay", str(flight_mcap), "--plan", str(bad_plan), "--out",
                      str(tmp_path / "o")], capsys)
    assert code == 2 and "mintraj-plan/1" in err and len(err.splitlines()) == 1


def test_cli_replay_prints_a_summary_and_writes_the_report(
        flight_mcap: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code = cli.main(["replay", str(flight_mcap), "--out", str(tmp_path / "r"), "--no-plots"])
    out = capsys.readouterr().out
    assert code == 0 and "RMS position error" in out
    assert (tmp_path / "r" / "metrics.json").exists() and (tmp_path / "r" / "report.md").exists()


def test_a_file_written_by_the_mcap_library_itself_replays_the_same(
        flight_mcap: Path, tmp_path: Path) -> None:
    """Other writers put channels inside chunks and order records their own way."""
    from mcap.writer import CompressionType, Writer

    copy = tmp_path / "by_mcap.mcap"
    with flight_mcap.open("rb") as f, copy.open("wb") as out:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None
        w = Writer(out, chunk_size=8 * 1024, compression=CompressionType.LZ4)
        w.start()
        ids = {s.id: w.register_schema(s.name, s.encoding, s.data)
               for s in summary.schemas.values()}
        channels = {c.id: w.register_channel(c.topic, c.message_encoding, ids[c.schema_id])
                    for c in summary.channels.values()}
        for a in reader.iter_attachments():
            w.add_attachment(a.create_time, a.log_time, a.name, a.media_type, a.data)
        for _, _, m in reader.iter_messages(log_time_order=False):
            w.add_message(channels[m.channel_id], m.log_time, m.data, m.publish_time)
        w.finish()
    a = json.loads(replay(flight_mcap, tmp_path / "a", plots=False).metrics_path.read_text())
    b = json.loads(replay(copy, tmp_path / "b", plots=False).metrics_path.read_text())
    for key in ("rms_position_error_m", "max_position_error_m", "lag_s", "setpoints",
                "position_samples", "message_count", "plan_start_vehicle_s"):
        assert a[key] == b[key], key


def test_a_stream_led_by_the_link_delay_replays_without_a_false_offset(
        plan: Plan, tmp_path: Path) -> None:
    """A ground station that leads its setpoints by the link delay (gcs.latency) sends,
    at vehicle time t, the plan at t + lead, and logs the sample as due at t + lead. The
    vehicle here flies the plan exactly; a replay that took the origin offset from the
    setpoints at their send time would read v * lead (8 cm at 3.8 m/s) of error."""
    lead_s, origin = 0.04, (3.0, -2.0, -1.0)
    path = tmp_path / "led.mcap"
    gcs = mavlink2.MAVLink(None, srcSystem=255)
    t_host = 1_800_000_000_000_000_000
    flight = synthetic.SyntheticFlight(lag_s=0.0, boot_at_start_s=20.0, origin_ned_m=origin)
    with FlightRecorder(path) as rec:
        rec.attach_plan(plan)
        for item in synthetic.messages(plan, flight):
            log_ns = t_host + round(item.vehicle_time_s * 1e9)
            msg = item.message
            if msg.get_type() == "SET_POSITION_TARGET_LOCAL_NED":
                tp = min(item.vehicle_time_s - flight.boot_at_start_s + lead_s, plan.tf_s)
                p = plan.position_ned_m(tp)[0] + np.asarray(origin)
                v, a = plan.position_ned_m(tp, 1)[0], plan.position_ned_m(tp, 2)[0]
                msg = mavlink2.MAVLink_set_position_target_local_ned_message(
                    msg.time_boot_ms, 1, 1, MavFrame.LOCAL_NED, MASK_TRAJECTORY, *p, *v, *a,
                    0.0, 0.0)
                msg.pack(gcs)
                rec.reference(tp, p, v, a, 0.0, item.vehicle_time_s, log_time_ns=log_ns,
                              lead_s=lead_s)
            rec.mavlink(msg, item.direction, log_time_ns=log_ns)
    result = replay(path, tmp_path / "o", plots=False)
    assert result.alignment.offset_source == "reference"
    assert result.metrics.origin_offset_ned_m == pytest.approx(origin, abs=1e-6)
    assert result.metrics.plan_start_vehicle_s == pytest.approx(20.0, abs=1e-3)
    assert result.metrics.rms_position_error_m < 2e-3  # the last lead_s holds tf
    # each setpoint matches the plan at the time it was due, not at its send time
    assert result.alignment.setpoint_lead_s == pytest.approx(lead_s)
    assert result.metrics.max_setpoint_deviation_m < 1e-6
