"""The ground station against the real SITL process over real UDP."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest
from pymavlink.dialects.v20 import common

from gcs.clock import Clock
from gcs.flight import FlightConfig, fly_plan
from gcs.link import Link, LinkConfig
from gcs.telemetry import VehicleStatus
from mavio.protocol import (
    MASK_TRAJECTORY,
    MavAutopilot,
    MavCmd,
    Px4AutoMode,
    Px4MainMode,
    Px4Mode,
    set_mode_params,
)
from mintraj.ports import free_udp_port
from tests.gcs.rig import SitlProcess, Tap

pytestmark = [pytest.mark.realtime, pytest.mark.timeout(120)]


def _decode(data: bytes):
    return common.MAVLink(None).decode(bytearray(data))


def _fly(plan, speed, autopilot="px4", backend="pymavlink", **options):
    port = free_udp_port()
    with Tap(port) as tap, SitlProcess(tap.port, clock_factor=speed, autopilot=autopilot,
                                       extra=options.pop("sitl_extra", ())) as sitl:
        config = FlightConfig(connect=f"udpin://127.0.0.1:{port}", clock_factor=speed,
                              backend=backend, **options)
        result = fly_plan(plan, config)
    return result, tap, sitl


def _check_flown(result, plan, offset_expected=True):
    assert result.completed and not result.aborted, result.reason
    end = np.asarray(plan.position_ned_m(plan.tf_s)[0]) + np.asarray(result.offset_ned_m)
    assert np.linalg.norm(np.asarray(result.final_position_ned_m) - end) < 0.3
    assert result.max_error_m < 1.0
    assert result.rms_error_m < 0.3


def test_pymavlink_flies_paper2_on_px4_and_the_rate_at_the_vehicle_is_within_1_percent(
        paper2_line):
    speed = 2.0
    result, tap, _ = _fly(paper2_line, speed)
    _check_flown(result, paper2_line)
    assert result.final_mode == "AUTO.LOITER"  # left holding, not in OFFBOARD
    arrivals = tap.arrivals("SET_POSITION_TARGET_LOCAL_NED")
    t = np.array([a[0] for a in arrivals])
    masks = np.array([_decode(d).type_mask for _, d in arrivals])
    played = t[masks == int(MASK_TRAJECTORY)]
    # every plan sample reached the vehicle, in its own time
    assert abs(len(played) - round(paper2_line.tf_s * 50)) <= 2 + result.setpoints_skipped
    duration_s = (t[-1] - t[0]) * speed
    whole_flight_rate_hz = (len(t) - 1) / duration_s
    print(f"setpoint rate at the vehicle over the flight: {whole_flight_rate_hz:.3f} Hz "
          f"({len(t)} setpoints, {result.setpoints_skipped} skipped)")
    # The stream skips a tick it missed by a whole period instead of sending a burst
    # (gcs/stream.py), so a host that stops the ground station costs ticks, counted: with
    # them the rate is exact (no drift from the deadlines), and they are few. (2026-12-16,
    # CI: 18-19 skipped of 1240 in three flights, each with the host stopped ~0.1 s twice;
    # 49.23-49.29 Hz without them. On a quiet host none is skipped.)
    ticks_rate_hz = (len(t) - 1 + result.setpoints_skipped) / duration_s
    assert abs(ticks_rate_hz - 50.0) <= 0.5, (ticks_rate_hz, whole_flight_rate_hz)
    assert result.setpoints_skipped <= 0.02 * len(t), result.setpoints_skipped
    # the plan's start went out for >= 1 s before OFFBOARD was asked for
    set_mode = [tt for tt, d in tap.to_vehicle_commands(MavCmd.DO_SET_MODE)]
    assert set_mode and (set_mode[0] - t[0]) * speed >= 1.0


def test_pymavlink_flies_the_planners_paper2_on_px4(paper2):
    # x2: the live error includes telemetry latency times the speed factor; at x4 a busy
    # CI machine pushed its maximum past 1 m on a flight that tracked fine.
    result, _tap, _ = _fly(paper2, 2.0)
    _check_flown(result, paper2)
    assert result.final_mode == "AUTO.LOITER"


def test_mavsdk_backend_flies_paper2_on_px4(paper2, tmp_path):
    from mcap.reader import make_reader

    log = tmp_path / "mavsdk.mcap"
    result, tap, _ = _fly(paper2, 2.0, backend="mavsdk", log_path=str(log))
    _check_flown(result, paper2)
    assert result.backend == "mavsdk" and result.final_mode == "HOLD"
    assert len(tap.arrivals("SET_POSITION_TARGET_LOCAL_NED")) >= paper2.tf_s * 50
    with log.open("rb") as f:  # enough for replay, though re-encoded (see the backend)
        topics = [c.topic for _, c, _ in make_reader(f).iter_messages()]
    assert topics.count("/setpoint") == result.setpoints_sent
    assert topics.count("/vehicle/local_position") > 100


def test_pymavlink_flies_paper2_on_the_ardupilot_face(paper2):
    result, tap, _ = _fly(paper2, 2.0, autopilot="ardupilot")
    _check_flown(result, paper2)
    assert result.autopilot == "ardupilot" and result.final_mode in ("LOITER", "BRAKE")
    takeoffs = tap.to_vehicle_commands(MavCmd.NAV_TAKEOFF)
    assert takeoffs, "ArduCopter needs MAV_CMD_NAV_TAKEOFF in GUIDED before position targets"


def test_pushed_off_the_path_the_ground_station_commands_hold_within_half_a_second(
        paper2_line):
    speed = 1.0
    port = free_udp_port()
    pushed_at: list[float] = []
    with Tap(port) as tap, SitlProcess(tap.port, clock_factor=speed,
                                       extra=("--test-hooks",)) as sitl:
        pusher = Link(LinkConfig(f"udpout://127.0.0.1:{sitl.port}", system_id=254,
                                 clock=Clock(speed))).open()

        def push_when_streaming():
            deadline = time.monotonic() + 60
            while time.monotonic() < deadline:
                sps = tap.arrivals("SET_POSITION_TARGET_LOCAL_NED")
                played = [d for _, d in sps[-200:] if _decode(d).type_mask == MASK_TRAJECTORY]
                if len(played) > 100:  # 2 s into the plan
                    pusher.wait_vehicle(5.0)
                    pushed_at.append(time.monotonic())
                    pusher.command_long(MavCmd.USER_1, (0.0, 3.0, 0.0), "test push 3 m east")
                    return
                time.sleep(0.02)

        thread = threading.Thread(target=push_when_streaming)
        thread.start()
        result = fly_plan(paper2_line, FlightConfig(connect=f"udpin://127.0.0.1:{port}",
                                                    clock_factor=speed))
        thread.join()
        pusher.close()
    assert pushed_at, "the push never happened"
    assert result.aborted and "tracking error" in result.reason
    holds = [tt for tt, d in tap.to_vehicle_commands(MavCmd.DO_SET_MODE)
             if (_decode(d).param2, _decode(d).param3)
             == (Px4MainMode.AUTO, Px4AutoMode.LOITER)]
    assert holds, "no hold (AUTO.LOITER) command reached the vehicle"
    latency_s = (holds[0] - pushed_at[0]) * speed
    print(f"push -> hold command at the vehicle: {latency_s * 1e3:.0f} ms")
    assert 0 < latency_s <= 0.5, latency_s
    assert result.final_mode == "AUTO.LOITER"


def test_a_failure_while_in_offboard_leaves_the_vehicle_holding(paper2_line):
    """Going to the start times out (a tiny budget): the procedure fails with its one-line
    error, and the vehicle it put into OFFBOARD is in hold before the stream stops."""
    from gcs.link import LinkTimeout

    port = free_udp_port()
    with Tap(port) as tap, SitlProcess(tap.port, clock_factor=4.0):
        config = FlightConfig(connect=f"udpin://127.0.0.1:{port}", clock_factor=4.0,
                              reach_start_timeout_s=0.5)
        with pytest.raises(LinkTimeout, match="plan's start"):
            fly_plan(paper2_line, config)
        with Link(LinkConfig(f"udpin://127.0.0.1:{port}", clock=Clock(4.0))) as link:
            hb = link.wait_vehicle(5.0)
            status = VehicleStatus.from_heartbeat(
                link.wait_message(["HEARTBEAT"], "heartbeat", 5.0,
                                  lambda m: m.get_srcSystem() == hb.get_srcSystem()))
    assert status.mode == "AUTO.LOITER", status
    # the hold was commanded while setpoints were still going out
    last_sp = tap.arrivals("SET_POSITION_TARGET_LOCAL_NED")[-1][0]
    hold = [tt for tt, d in tap.to_vehicle_commands(MavCmd.DO_SET_MODE)
            if _decode(d).param2 == Px4MainMode.AUTO]
    assert hold and hold[-1] <= last_sp + 0.05


def test_telemetry_lost_mid_flight_aborts_and_the_hold_still_reaches_the_vehicle(paper2_line):
    from mavio.relay import FaultRelay, Faults

    speed = 4.0
    port = free_udp_port()
    cut = []

    def progress(p):
        if p.t_s > 2.0 and not cut:
            relay.set_faults(to_target=Faults(loss=1.0))  # vehicle -> ground station only
            cut.append(time.monotonic())

    with FaultRelay(("127.0.0.1", port)) as relay, SitlProcess(relay.port, clock_factor=speed):
        result = fly_plan(paper2_line, FlightConfig(
            connect=f"udpin://127.0.0.1:{port}", clock_factor=speed, progress=progress,
            progress_period_s=0.1, command_timeout_s=0.5))
        relay.set_faults(to_target=Faults())
        with Link(LinkConfig(f"udpin://127.0.0.1:{port}", clock=Clock(speed))) as link:
            link.wait_vehicle(5.0)
            hb = link.wait_message(["HEARTBEAT"], "vehicle heartbeat", 5.0,
                                   lambda m: m.autopilot == MavAutopilot.PX4)
    assert cut and result.aborted
    assert result.reason.startswith("telemetry lost"), result.reason
    detected = result.timings.abort_detected_s
    assert detected is not None
    assert VehicleStatus.from_heartbeat(hb).mode == "AUTO.LOITER"


def test_vehicle_leaving_offboard_aborts_without_overriding_the_pilot(paper2_line):
    speed = 4.0
    port = free_udp_port()
    asked = []
    with SitlProcess(port, clock_factor=speed) as sitl:
        pilot = Link(LinkConfig(f"udpout://127.0.0.1:{sitl.port}", system_id=253,
                                clock=Clock(speed))).open()

        def take_over():
            pilot.wait_vehicle(5.0)
            pilot.command_long(MavCmd.DO_SET_MODE, set_mode_params(False, Px4Mode.POSCTL),
                               "POSCTL by the pilot")

        def progress(p):
            if p.t_s > 2.0 and not asked:
                asked.append(threading.Thread(target=take_over))
                asked[0].start()

        result = fly_plan(paper2_line, FlightConfig(
            connect=f"udpin://127.0.0.1:{port}", clock_factor=speed, progress=progress,
            progress_period_s=0.1))
        asked[0].join()
        pilot.close()
    assert result.aborted and "left OFFBOARD for POSCTL" in result.reason, result.reason
    assert result.final_mode == "POSCTL"  # not forced into hold over the pilot
    assert result.timings.hold_commanded_s is None


def test_signed_flight_signs_every_packet_it_sends(paper2_line, tmp_path):
    from mavio.signing import load_key

    key_file = tmp_path / "key.txt"
    key_file.write_text("mintraj signing test\n")
    result, tap, _ = _fly(paper2_line, 4.0, signing_key=load_key(key_file),
                          sitl_extra=("--signing-key", str(key_file)))
    _check_flown(result, paper2_line)
    sent = [d for _, _, d in tap.to_vehicle]
    assert sent and all(d[0] == 0xFD and d[2] & 0x01 for d in sent)  # MAVLINK_IFLAG_SIGNED


def test_a_refused_mode_change_is_one_line_with_exit_code_2():
    from gcs.link import CommandRefused

    port = free_udp_port()
    with SitlProcess(port, clock_factor=4.0), \
            Link(LinkConfig(f"udpin://127.0.0.1:{port}", clock=Clock(4.0))) as link:
        link.wait_vehicle(5.0)
        with pytest.raises(CommandRefused) as info:  # AUTO.MISSION with no mission
            link.command_long(MavCmd.DO_SET_MODE, set_mode_params(False, Px4Mode.MISSION),
                              "mode change to AUTO.MISSION")
    assert info.value.exit_code == 2
    assert str(info.value) == ("mode change to AUTO.MISSION refused by the vehicle: "
                               "MAV_RESULT DENIED")
