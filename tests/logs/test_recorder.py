"""The recorder's file, read back with the `mcap` library alone (and pymavlink for bytes)."""

from __future__ import annotations

import base64
import itertools
import json
import math
import threading
from pathlib import Path
from typing import Any

import pytest
from mcap.reader import make_reader
from pymavlink.dialects.v20 import common as mavlink2

from logs.recorder import FlightRecorder, RecorderClosedError
from logs.topics import LOG_LEVELS
from mavio.protocol import (
    IGNORE_ACCELERATION,
    IGNORE_VELOCITY,
    MASK_POSITION_YAW,
    NO_CUSTOM_MODE,
    NO_MODE_FLAGS,
    MavAutopilot,
    MavFrame,
    MavModeFlag,
    MavSeverity,
    MavState,
    MavType,
    PositionTargetIgnore,
    Px4Mode,
)
from planner.plan import Plan, plan_from_dict

pytestmark = pytest.mark.offline

WELL_KNOWN = {
    "/tf": "foxglove.FrameTransforms",
    "/plan/path": "foxglove.PosesInFrame",
    "/scene/plan": "foxglove.SceneUpdate",
    "/vehicle/pose": "foxglove.PoseInFrame",
    "/events": "foxglove.Log",
}

# position only: velocity, acceleration (as a force too), yaw and yaw rate ignored
POSITION_ONLY = (IGNORE_VELOCITY | IGNORE_ACCELERATION | PositionTargetIgnore.FORCE_SET
                 | PositionTargetIgnore.YAW | PositionTargetIgnore.YAW_RATE)


def _strict_json(data: bytes) -> Any:
    def refuse(name: str) -> None:
        raise AssertionError(f"non-JSON constant {name} in {data[:120]!r}")
    return json.loads(data, parse_constant=refuse)


def _file_order(path: Path) -> list[tuple[str, Any, Any]]:
    with path.open("rb") as f:
        reader = make_reader(f)
        return [(ch.topic, sch, msg) for sch, ch, msg in reader.iter_messages(log_time_order=False)]


def test_recorded_flight_reads_back_with_mcap_alone(flight_mcap: Path, plan: Plan) -> None:
    with flight_mcap.open("rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None
        for channel in summary.channels.values():
            assert channel.schema_id != 0, channel.topic
            schema = summary.schemas[channel.schema_id]
            assert schema.encoding == "jsonschema" and channel.message_encoding == "json"
            json.loads(schema.data)
        names = {ch.topic: summary.schemas[ch.schema_id].name for ch in summary.channels.values()}
        for topic, schema_name in WELL_KNOWN.items():
            assert names[topic] == schema_name
        attachments = list(reader.iter_attachments())
        metadata = {m.name: m.metadata for m in reader.iter_metadata()}
    assert [a.name for a in attachments] == ["plan.json"]
    attached = plan_from_dict(json.loads(attachments[0].data))
    assert attached.tf_s == plan.tf_s
    assert metadata["setup"] == {"vehicle": "synthetic", "rate_hz": "50"}
    assert metadata["planner"]["model"] == plan.model
    assert json.loads(metadata["planner"]["problem"]) == json.loads(json.dumps(plan.problem))

    rows = _file_order(flight_mcap)
    log_times = [msg.log_time for _, _, msg in rows]
    assert all(b >= a for a, b in itertools.pairwise(log_times))
    assert len(rows) == summary.statistics.message_count
    for topic, _, msg in rows:
        body = _strict_json(msg.data)
        if topic in ("/tf", "/scene/plan", "/scene/vehicle", "/scene/trail"):
            continue  # stamped per transform and per entity, not at the top
        stamp = body["timestamp"]
        assert stamp["sec"] * 1_000_000_000 + stamp["nsec"] == msg.publish_time, topic
    pose = next(_strict_json(m.data) for t, _, m in rows if t == "/vehicle/pose")
    assert set(pose) == {"timestamp", "frame_id", "pose"}
    assert set(pose["pose"]) == {"position", "orientation"}
    tf = next(_strict_json(m.data) for t, _, m in rows if t == "/tf")["transforms"]
    assert [(x["parent_frame_id"], x["child_frame_id"]) for x in tf] == [("world", "local_ned")]
    q = tf[0]["rotation"]
    assert math.isclose(q["x"] ** 2 + q["y"] ** 2 + q["z"] ** 2 + q["w"] ** 2, 1.0)


def _foxglove_readable(schema: dict[str, Any], where: str) -> None:
    """The JSON Schema subset Foxglove reads (foxglove/studio, packages/mcap-support/src/
    parseJsonSchema.ts): an object's fields each have one "type" among boolean, string
    (contentEncoding absent or base64), number, integer, object (with "properties") and
    array (whose "items" has one of the first five), or a "oneOf" of numeric consts."""
    assert schema.get("type") == "object", where
    assert isinstance(schema.get("properties"), dict), where
    for name, field in schema["properties"].items():
        path = f"{where}.{name}"
        if "oneOf" in field:
            assert all(isinstance(alt.get("const"), int | float) for alt in field["oneOf"]), path
            continue
        kind = field.get("type")
        assert kind in ("boolean", "string", "number", "integer", "object", "array"), path
        if kind == "string":
            assert field.get("contentEncoding") in (None, "base64"), path
        elif kind == "object":
            _foxglove_readable(field, path)
        elif kind == "array":
            item = field.get("items", {})
            assert item.get("type") in ("boolean", "string", "number", "integer", "object"), path
            if item["type"] == "object":
                _foxglove_readable(item, path)


def test_every_schema_is_one_foxglove_can_read(flight_mcap: Path) -> None:
    with flight_mcap.open("rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    for channel in summary.channels.values():
        schema = summary.schemas[channel.schema_id]
        _foxglove_readable(json.loads(schema.data), f"{channel.topic} ({schema.name})")


def test_setpoints_are_recorded_exactly_as_on_the_wire(flight_mcap: Path) -> None:
    rows = _file_order(flight_mcap)
    parser = mavlink2.MAVLink(None)
    raw_tx = []
    for topic, _, msg in rows:
        if topic == "/mavlink/raw":
            body = _strict_json(msg.data)
            if body["direction"] == "tx":
                decoded = parser.parse_char(base64.b64decode(body["data_base64"]))
                assert decoded is not None and decoded.get_type() == body["name"]
                raw_tx.append(decoded)
    setpoints = [_strict_json(m.data) for t, _, m in rows if t == "/setpoint"]
    assert len(setpoints) == len(raw_tx) > 100
    fields = ("time_boot_ms", "type_mask", "coordinate_frame", "x", "y", "z", "vx", "vy", "vz",
              "afx", "afy", "afz", "yaw", "yaw_rate", "target_system", "target_component")
    for wire, rec in zip(raw_tx, setpoints, strict=True):
        assert rec["sequence"] == wire.get_seq()
        assert rec["system_id"] == wire.get_srcSystem() == 255
        for name in fields:
            assert rec[name] == pytest.approx(getattr(wire, name), rel=0, abs=0), name


def test_nan_fields_become_null(tmp_path: Path) -> None:
    path = tmp_path / "nan.mcap"
    nan = float("nan")
    sp = mavlink2.MAVLink_set_position_target_local_ned_message(
        5, 1, 1, MavFrame.LOCAL_NED, POSITION_ONLY, 1.0, 2.0, 3.0, nan, nan, nan, nan, nan, nan,
        nan, nan)
    sp.pack(mavlink2.MAVLink(None, srcSystem=255))
    with FlightRecorder(path) as rec:
        rec.mavlink(sp, "tx")
        rec.tracking_error(1.0, [nan, 0.5, math.inf])
        rec.truth(2.0, [1, 2, 3], [0, 0, nan], [0, 0, 0], extra={"thrust_n": nan})
    rows = _file_order(path)
    setpoint = next(_strict_json(m.data) for t, _, m in rows if t == "/setpoint")
    assert setpoint["vx"] is None and setpoint["yaw"] is None and setpoint["x"] == 1.0
    assert setpoint["type_mask"] == POSITION_ONLY
    err = next(_strict_json(m.data) for t, _, m in rows if t == "/tracking_error")
    assert err["error_ned_m"] == [None, 0.5, None] and err["error_norm_m"] is None
    truth = next(_strict_json(m.data) for t, _, m in rows if t == "/sitl/truth")
    assert truth["extra"] == {"thrust_n": None} and truth["velocity_ned_m_s"][2] is None


def test_log_time_never_decreases_even_when_the_caller_goes_back(tmp_path: Path) -> None:
    path = tmp_path / "back.mcap"
    mav = mavlink2.MAVLink(None, srcSystem=1)
    with FlightRecorder(path) as rec:
        for k, log_ns in enumerate([5_000, 9_000, 7_000, 12_000, 1_000]):
            msg = mavlink2.MAVLink_local_position_ned_message(k * 10, 0, 0, 0, 0, 0, 0)
            msg.pack(mav)
            rec.mavlink(msg, "rx", log_time_ns=1_800_000_000_000_000_000 + log_ns)
    times = [m.log_time for t, _, m in _file_order(path) if t == "/vehicle/local_position"]
    assert times == sorted(times) and len(times) == 5
    assert times[2] == times[1]


def test_messages_without_vehicle_time_get_the_vehicle_clock_estimate(tmp_path: Path) -> None:
    path = tmp_path / "clock.mcap"
    veh = mavlink2.MAVLink(None, srcSystem=1)
    gcs = mavlink2.MAVLink(None, srcSystem=255)
    t0 = 1_800_000_000_000_000_000
    with FlightRecorder(path) as rec:
        lp = mavlink2.MAVLink_local_position_ned_message(40_000, 0, 0, 0, 0, 0, 0)
        lp.pack(veh)
        rec.mavlink(lp, "rx", log_time_ns=t0)
        sp = mavlink2.MAVLink_set_position_target_local_ned_message(
            0, 1, 1, MavFrame.LOCAL_NED, MASK_POSITION_YAW, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0)
        sp.pack(gcs)
        rec.mavlink(sp, "tx", log_time_ns=t0 + 250_000_000)
    setpoint = next(m for t, _, m in _file_order(path) if t == "/setpoint")
    assert setpoint.publish_time == 40_250_000_000  # 40 s boot + 0.25 s host time since


def test_mode_changes_are_written_once_per_change(tmp_path: Path) -> None:
    path = tmp_path / "modes.mcap"
    veh = mavlink2.MAVLink(None, srcSystem=1)
    gcs = mavlink2.MAVLink(None, srcSystem=255)
    armed = MavModeFlag.CUSTOM_MODE_ENABLED | MavModeFlag.SAFETY_ARMED
    sequence = [(MavModeFlag.CUSTOM_MODE_ENABLED, Px4Mode.POSCTL)] * 3 + \
        [(armed, Px4Mode.POSCTL)] * 2 + [(armed, Px4Mode.OFFBOARD)] * 4
    with FlightRecorder(path) as rec:
        for base, custom in sequence:
            hb = mavlink2.MAVLink_heartbeat_message(MavType.QUADROTOR, MavAutopilot.PX4, base,
                                                    custom,
                                                    MavState.ACTIVE, 3)
            hb.pack(veh)
            rec.mavlink(hb, "rx")
            own = mavlink2.MAVLink_heartbeat_message(MavType.GCS, MavAutopilot.INVALID,
                                                     NO_MODE_FLAGS,
                                                     NO_CUSTOM_MODE, MavState.UNINIT, 3)
            own.pack(gcs)
            rec.mavlink(own, "rx")
        st = mavlink2.MAVLink_statustext_message(MavSeverity.WARNING, b"low battery")
        st.pack(veh)
        rec.mavlink(st, "rx")
    rows = _file_order(path)
    modes = [_strict_json(m.data)["text"] for t, _, m in rows if t == "/vehicle/mode"]
    assert modes == ["POSCTL disarmed", "POSCTL armed", "OFFBOARD armed"]
    log = next(_strict_json(m.data) for t, _, m in rows if t == "/events")
    assert (log["level"], log["message"]) == (LOG_LEVELS["warning"], "low battery")


def test_threads_share_one_recorder(tmp_path: Path) -> None:
    path = tmp_path / "threads.mcap"
    per_thread = 2000

    def worker(rec: FlightRecorder, sysid: int) -> None:
        mav = mavlink2.MAVLink(None, srcSystem=sysid)
        for k in range(per_thread):
            msg = mavlink2.MAVLink_attitude_message(k, 0.1, 0.2, 0.3, 0, 0, 0)
            msg.pack(mav)
            rec.mavlink(msg, "rx")
            if k % 100 == 0:
                rec.event("debug", f"{sysid} {k}")

    with FlightRecorder(path, chunk_size=4096) as rec:
        threads = [threading.Thread(target=worker, args=(rec, s)) for s in (1, 2, 3, 4)]
        for th in threads:
            th.start()
        for th in threads:
            th.join()
    rows = _file_order(path)
    assert sum(t == "/vehicle/attitude" for t, _, _ in rows) == 4 * per_thread
    assert sum(t == "/events" for t, _, _ in rows) == 4 * per_thread // 100
    times = [m.log_time for _, _, m in rows]
    assert times == sorted(times)


def test_a_closed_recorder_refuses_more_and_bad_directions_are_refused(tmp_path: Path) -> None:
    rec = FlightRecorder(tmp_path / "c.mcap")
    msg = mavlink2.MAVLink_attitude_message(1, 0, 0, 0, 0, 0, 0)
    msg.pack(mavlink2.MAVLink(None))
    with pytest.raises(ValueError, match='"tx" or "rx"'):
        rec.mavlink(msg, "up")
    rec.close()
    rec.close()
    with pytest.raises(RecorderClosedError):
        rec.mavlink(msg, "rx")


def test_truth_from_a_mapping_keeps_numbers_and_leaves_out_text(tmp_path: Path) -> None:
    path = tmp_path / "truth.mcap"
    with FlightRecorder(path) as rec:
        rec.write_truth({"time_s": 1.5, "position_ned_m": (1.0, 2.0, -3.0),
                         "velocity_ned_m_s": (0.1, 0.2, 0.3), "euler_rad": (0.01, 0.02, 0.5),
                         "body_rates_rad_s": (0.0, 0.1, 0.0), "wind_ned_m_s": (1.0, 0.0, 0.0),
                         "control": (0.5, 0.25), "mode": "OFFBOARD", "armed": True})
        with pytest.raises(KeyError, match="position_ned_m"):
            rec.write_truth({"time_s": 2.0})
    msg = next(m for t, _, m in _file_order(path) if t == "/sitl/truth")
    body = _strict_json(msg.data)
    assert msg.publish_time == 1_500_000_000
    assert body["attitude_rpy_rad"] == [0.01, 0.02, 0.5]
    assert body["angular_rate_frd_rad_s"] == [0.0, 0.1, 0.0]
    assert body["extra"] == {"wind_ned_m_s_0": 1.0, "wind_ned_m_s_1": 0.0,
                             "wind_ned_m_s_2": 0.0, "control_0": 0.5, "control_1": 0.25,
                             "armed": 1.0}


def test_bad_data_and_unpacked_messages_are_still_recorded_raw(tmp_path: Path) -> None:
    path = tmp_path / "raw.mcap"
    with FlightRecorder(path) as rec:
        rec.mavlink(mavlink2.MAVLink_bad_data(bytearray(b"\xfd\x01garbage"), "bad crc"), "rx")
        never_sent = mavlink2.MAVLink_heartbeat_message(MavType.GCS, MavAutopilot.INVALID,
                                                        NO_MODE_FLAGS, NO_CUSTOM_MODE,
                                                        MavState.UNINIT, 3)
        rec.mavlink(never_sent, "tx")
    raws = [_strict_json(m.data) for t, _, m in _file_order(path) if t == "/mavlink/raw"]
    assert [(r["name"], r["msgid"]) for r in raws] == [("BAD_DATA", -1), ("HEARTBEAT", 0)]
    assert base64.b64decode(raws[0]["data_base64"]) == b"\xfd\x01garbage"
    frame = mavlink2.MAVLink(None).parse_char(base64.b64decode(raws[1]["data_base64"]))
    assert frame is not None and frame.get_type() == "HEARTBEAT" and frame.type == 6
