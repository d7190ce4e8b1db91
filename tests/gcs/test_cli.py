"""`mintraj upload`: bad input ends in one line and exit 2 before anything is sent."""

from __future__ import annotations

import json
import socket

import numpy as np
import pytest

from logs.reader import read_flight
from logs.replay import replay
from mavio.protocol import MASK_TRAJECTORY, MavAutopilot, MavCmd
from mintraj.cli import main
from mintraj.ports import free_udp_port
from planner.kinematics import straight_line_plan
from tests.gcs.rig import SitlProcess, Tap

pytestmark = pytest.mark.realtime


@pytest.fixture
def listener():
    """A UDP socket where a vehicle would be: the ground station must send it nothing."""
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    s.settimeout(0.3)
    yield s
    s.close()


def _nothing_arrived(sock):
    try:
        sock.recv(65535)
    except TimeoutError:
        return True
    return False


@pytest.fixture
def plan_file(tmp_path):
    path = tmp_path / "plan.json"
    straight_line_plan((0, 0, -5), (50, 0, -5), 3.8, 0.8, 0.85).save(path)
    return path


def _run(capsys, argv):
    code = main(["upload", *argv])
    err = capsys.readouterr().err.strip().splitlines()
    return code, err


def _bad(capsys, listener, argv, expected):
    code, err = _run(capsys, [*argv, "--connect",
                              f"udpout://127.0.0.1:{listener.getsockname()[1]}"])
    assert code == 2
    assert len(err) == 1 and err[0].startswith("mintraj upload: "), err
    assert expected in err[0], err[0]
    assert _nothing_arrived(listener), "something was sent for a plan that was refused"


def test_missing_plan(capsys, listener, tmp_path):
    _bad(capsys, listener, [str(tmp_path / "nope.json")], "cannot read plan file")


def test_corrupt_plan(capsys, listener, tmp_path):
    path = tmp_path / "bad.json"
    path.write_text('{"format": "mintraj-plan/1", "segm')
    _bad(capsys, listener, [str(path)], "is not JSON")


def test_not_converged_plan(capsys, listener, tmp_path, plan_file):
    data = json.loads(plan_file.read_text())
    data["solver"]["success"] = False
    data["solver"]["status"] = "Maximum_Iterations_Exceeded"
    path = tmp_path / "unconverged.json"
    path.write_text(json.dumps(data))
    _bad(capsys, listener, [str(path)], "did not converge")


def test_plan_outside_the_fence(capsys, listener, plan_file):
    _bad(capsys, listener, [str(plan_file), "--fence", "box:-5,40,-5,5,-20,0"],
         "leaves the fence")
    _bad(capsys, listener, [str(plan_file), "--fence", "cylinder:0,0,30,-20,0"],
         "leaves the fence")


def test_malformed_fence_and_numbers(capsys, listener, plan_file):
    _bad(capsys, listener, [str(plan_file), "--fence", "sphere:1,2"], "expected box:")
    _bad(capsys, listener, [str(plan_file), "--rate-hz", "0"], "--rate-hz must be")
    _bad(capsys, listener, [str(plan_file), "--origin", "1,2"], "N,E,D")


@pytest.mark.parametrize("lead", ["soon", "-0.1", "2"])
def test_a_bad_setpoint_lead(capsys, listener, plan_file, lead):
    _bad(capsys, listener, [str(plan_file), "--lead-s", lead], "expected 'auto' or seconds")


def test_malformed_connection_string(capsys, plan_file):
    code, err = _run(capsys, [str(plan_file), "--connect", "udp://1.2.3.4"])
    assert code == 2 and len(err) == 1 and "expected udpin://" in err[0]


def test_no_vehicle_answering(capsys, plan_file):
    port = free_udp_port()
    code, err = _run(capsys, [str(plan_file), "--connect", f"udpin://127.0.0.1:{port}",
                              "--connect-timeout-s", "1"])
    # that the plan (a file without validation) was validated, the phase it was in
    # (progress), then the one line of what went wrong
    assert code == 2 and len(err) == 3 and err[1].startswith("connect "), err
    assert err[0] == (f"mintraj upload: {plan_file} has no validation: validated it now: "
                      "VALID: dense 0.00 % (-); RK 0.0 cm"), err[0]
    assert "no HEARTBEAT from an autopilot" in err[2] and str(port) in err[2]


@pytest.mark.timeout(120)
def test_upload_flies_logs_and_lands(capsys, plan_file, tmp_path):
    from mcap.reader import make_reader

    port = free_udp_port()
    log = tmp_path / "flight.mcap"
    with Tap(port) as tap, SitlProcess(tap.port, clock_factor=4.0):
        code = main(["upload", str(plan_file), "--connect", f"udpin://127.0.0.1:{port}",
                     "--speed", "4", "--land", "--log", str(log)])
    out = capsys.readouterr()
    assert code == 0, out.err
    assert "completed" in out.out and "LAND" in out.out, out.out
    with log.open("rb") as f:
        reader = make_reader(f)
        topics = {}
        for _schema, channel, _message in reader.iter_messages():
            topics[channel.topic] = topics.get(channel.topic, 0) + 1
        attachments = [a.name for a in reader.iter_attachments()]
    sent = len(tap.arrivals("SET_POSITION_TARGET_LOCAL_NED"))
    assert topics.get("/setpoint", 0) >= 0.99 * sent
    assert topics.get("/vehicle/local_position", 0) > 100
    assert attachments, "the plan is not attached"
    # It took off from the ground and began the plan only once settled at its start:
    # the last positions before the first trajectory setpoint are slower than 0.1 m/s
    # (FlightConfig.start_settle_m_s). Streaming on arrival (within 0.5 m) began while
    # still climbing at 1.2-1.4 m/s, and carried the overshoot into the plan.
    flight = read_flight(log)
    first = flight.setpoints.t_s[flight.setpoints.type_mask == int(MASK_TRAJECTORY)][0]
    before = flight.track.t_s < first
    speed = np.linalg.norm(flight.track.velocity_ned_m_s[before][-5:], axis=1)
    assert speed.min() <= 0.1 and speed.max() < 0.2, speed
    # the setpoint lead was measured (TIMESYNC, sub-millisecond on loopback) and logged
    assert "led by" in out.out, out.out
    assert any("setpoints lead the plan by" in e.text and "TIMESYNC" in e.text
               for e in flight.events), [e.text for e in flight.events]


@pytest.mark.timeout(120)
def test_upload_as_a_mission_flies_every_waypoint(capsys, tmp_path):
    plan_path = tmp_path / "plan.json"
    straight_line_plan((0, 0, -5), (30, 10, -8), 3.8, 0.8, 0.85).save(plan_path)
    port = free_udp_port()
    log = tmp_path / "mission.mcap"
    with Tap(port) as tap, SitlProcess(tap.port, clock_factor=6.0):
        code = main(["upload", str(plan_path), "--connect", f"udpin://127.0.0.1:{port}",
                     "--speed", "6", "--mission", "--quiet", "--log", str(log)])
    out = capsys.readouterr()
    assert code == 0, out.err
    assert "completed" in out.out and "mission" in out.out, out.out
    items = tap.arrivals("MISSION_ITEM_INT")  # answered requests
    assert len(items) >= 4  # takeoff, start, speed change, end
    assert not tap.arrivals("SET_POSITION_TARGET_LOCAL_NED"), "a mission flight sends no setpoints"
    # The log says where the mission started and where the plan was put: a replay needs
    # neither --plan-start nor --origin.
    flight = read_flight(log)
    started = [p.t_s for p in flight.phases if p.name == "mission"]
    assert len(started) == 1
    result = replay(log, tmp_path / "replay", plots=False)
    assert result.alignment.source == "mission start"
    assert result.alignment.plan_start_vehicle_s == started[0]
    assert result.alignment.offset_source == "ground station"
    # it starts at the take-off's end: at the plan's start, so no "is this the plan" warning
    assert not result.warnings, result.warnings
    # a mission keeps the path, not the timing, and blends the climb (gcs/mission_flight.py)
    assert result.metrics.max_path_distance_m < 3.0


@pytest.mark.timeout(120)
def test_ctrl_c_mid_flight_leaves_the_vehicle_holding(plan_file):
    import time

    from gcs.clock import Clock
    from gcs.link import Link, LinkConfig
    from gcs.telemetry import VehicleStatus

    port = free_udp_port()
    with Tap(port) as tap, SitlProcess(tap.port, clock_factor=2.0):
        returncode, err = _interrupt_when_streaming(
            ["upload", str(plan_file), "--connect", f"udpin://127.0.0.1:{port}", "--speed",
             "2", "--quiet"], tap)
        interrupted_at = time.monotonic()
        with Link(LinkConfig(f"udpin://127.0.0.1:{port}", clock=Clock(2.0))) as link:
            link.wait_vehicle(5.0)
            hb = link.wait_message(["HEARTBEAT"], "vehicle heartbeat", 5.0,
                                   lambda m: m.autopilot == MavAutopilot.PX4)
    assert returncode == 130, err
    assert "interrupted" in err
    assert VehicleStatus.from_heartbeat(hb).mode == "AUTO.LOITER"
    hold = [t for t, d in tap.to_vehicle_commands(MavCmd.DO_SET_MODE)]
    last_sp = tap.arrivals("SET_POSITION_TARGET_LOCAL_NED")
    assert hold and last_sp[-1][0] >= hold[-1] - 0.05  # streamed until the hold was sent
    assert interrupted_at - hold[-1] < 30


def _interrupt_when_streaming(argv, tap, timeout_s=60.0):
    """Run ``mintraj ARGV`` as its own process; Ctrl-C it once the plan itself streams."""
    import os
    import signal
    import subprocess
    import sys
    import time

    from tests.gcs.rig import ROOT

    proc = subprocess.Popen([sys.executable, "-m", "mintraj", *argv], cwd=ROOT,
                            env=dict(os.environ, MAVLINK20="1"), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        # type_mask: payload offset 48 (after time_boot_ms and 11 floats), 0 = the plan
        recent = tap.arrivals("SET_POSITION_TARGET_LOCAL_NED")[-50:]
        if sum(1 for _, d in recent if d[58:60] == b"\x00\x00") > 20:
            break
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=30)
    return proc.returncode, err


@pytest.mark.timeout(120)
def test_two_uploads_back_to_back_both_fly(capsys, plan_file, tmp_path):
    """The second ground station's setpoints (its clock starting again near 0) are a new
    stream to the vehicle, not stale ones. The first upload is cut short (Ctrl-C once its
    plan streams, its last setpoint stamped a few seconds in): the vehicle's old ordering
    took the next one's for reordering and refused OFFBOARD (DENIED, 'no setpoint
    stream'); now the second flies, from where the first left the vehicle holding."""
    port = free_udp_port()
    argv = ["upload", str(plan_file), "--connect", f"udpin://127.0.0.1:{port}", "--speed",
            "4", "--quiet"]
    with Tap(port) as tap, SitlProcess(tap.port, clock_factor=4.0):
        first, err_first = _interrupt_when_streaming(argv, tap)
        second = main(argv)
        out_second = capsys.readouterr()
    assert first == 130, err_first
    assert second == 0, out_second.err
    assert "completed" in out_second.out
