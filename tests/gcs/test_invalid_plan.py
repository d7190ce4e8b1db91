"""`mintraj upload` never flies a plan whose validation verdict is invalid (issue #19):
exit 4, one line quoting the verdict, nothing sent to a real SITL; `--accept-invalid`
flies it with one warning line. Plans without a verdict (files from before verdicts) are
judged from their validation, or validated first when they have none."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from gcs.clock import Clock
from gcs.link import Link, LinkConfig
from gcs.telemetry import VehicleStatus
from mavio.protocol import MASK_TRAJECTORY, MavAutopilot, MavCmd
from mintraj.cli import main
from mintraj.ports import free_udp_port
from planner.verdict import INVALID_PLAN_EXIT
from tests.conftest import SUBPROCESS_ENV
from tests.gcs.conftest import DATA
from tests.gcs.rig import ROOT, SitlProcess, Tap

pytestmark = pytest.mark.realtime

RK_LINE = "INVALID (rk): RK: exact model 60.2 cm off the path (> 5 cm)"


def _with_verdict(tmp_path: Path, source: Path, verdict: dict[str, object]) -> Path:
    """A copy of a real plan file whose validation carries ``verdict``."""
    data = json.loads(source.read_text())
    data["validation"]["verdict"] = verdict
    path = tmp_path / "plan.json"
    path.write_text(json.dumps(data))
    return path


@pytest.fixture
def invalid_paper2(tmp_path: Path) -> Path:
    """The planner's paper-2 snapshot (a real solved HeLion plan), its verdict invalid."""
    return _with_verdict(tmp_path, DATA / "paper2_snapshot.json", {
        "valid": False, "failed": ["rk"], "line": RK_LINE,
        "figures": {"rk_m": 0.602, "dense_excess": {"worst": 0.0, "bound": "-"}}})


def _nothing_arrived(listener_port: int, argv: list[str], capsys: pytest.CaptureFixture[str]
                     ) -> tuple[int, list[str]]:
    """``mintraj upload ARGV`` towards a UDP socket that must receive nothing."""
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", listener_port))
        s.settimeout(0.3)
        code = main(["upload", *argv, "--connect", f"udpout://127.0.0.1:{listener_port}"])
        try:
            s.recv(65535)
            raise AssertionError("something was sent for a plan that was refused")
        except TimeoutError:
            pass
    return code, capsys.readouterr().err.strip().splitlines()


@pytest.mark.timeout(60)
def test_upload_refuses_an_invalid_verdict_and_the_vehicle_gets_nothing(invalid_paper2):
    port = free_udp_port()
    with Tap(port) as tap, SitlProcess(tap.port, clock_factor=4.0):
        done = subprocess.run(
            [sys.executable, "-m", "mintraj", "upload", str(invalid_paper2), "--connect",
             f"udpin://127.0.0.1:{port}", "--speed", "4"], cwd=ROOT, env=SUBPROCESS_ENV,
            capture_output=True, text=True, timeout=30)
        sent = list(tap.to_vehicle)
        with Link(LinkConfig(f"udpin://127.0.0.1:{port}", clock=Clock(4.0))) as link:
            link.wait_vehicle(5.0)
            hb = link.wait_message(["HEARTBEAT"], "vehicle heartbeat", 5.0,
                                   lambda m: m.autopilot == MavAutopilot.PX4)
    assert done.returncode == INVALID_PLAN_EXIT == 4, done.stderr
    assert done.stderr.splitlines() == [
        f"mintraj upload: {invalid_paper2} failed validation: {RK_LINE}; fly it anyway with "
        "--accept-invalid"], done.stderr
    assert done.stdout == ""
    assert sent == [], f"{len(sent)} datagrams reached the vehicle for a refused plan"
    assert not VehicleStatus.from_heartbeat(hb).armed


@pytest.mark.timeout(90)
def test_accept_invalid_flies_it_with_one_warning_line(capsys):
    """hop_coarse.json: solved, but its acceleration exceeds the bound by 8.9 % between
    nodes; it has a validation and no verdict, so it is judged from the validation."""
    plan = DATA / "hop_coarse.json"
    port = free_udp_port()
    with Tap(port) as tap, SitlProcess(tap.port, clock_factor=4.0):
        code = main(["upload", str(plan), "--connect", f"udpin://127.0.0.1:{port}",
                     "--speed", "4", "--quiet", "--accept-invalid"])
    out = capsys.readouterr()
    assert code == 0, out.err
    assert "completed" in out.out, out.out
    assert out.err.strip().splitlines() == [
        f"mintraj upload: warning: {plan} failed validation (its validation, judged now: "
        "the file has no verdict): INVALID (dense): dense: a exceeded by 8.86 % (> 1 %); "
        "RK 0.0 cm; flying it anyway (--accept-invalid)"], out.err
    assert tap.to_vehicle_commands(MavCmd.COMPONENT_ARM_DISARM), "never armed"
    plan_setpoints = [d for _, d in tap.arrivals("SET_POSITION_TARGET_LOCAL_NED")
                      if int.from_bytes(d[58:60], "little") == int(MASK_TRAJECTORY)]
    assert len(plan_setpoints) >= 9.0 * 50 * 0.9  # t_f 9.09 s at 50 Hz


def test_a_plan_without_verdict_is_judged_from_its_validation(capsys):
    plan = DATA / "paper2_snapshot.json"  # dense 8.8 %, RK 66 cm: invalid, no verdict stored
    code, err = _nothing_arrived(free_udp_port(), [str(plan)], capsys)
    assert code == 4
    assert len(err) == 1, err
    assert err[0].startswith(f"mintraj upload: {plan} failed validation (its validation, "
                             "judged now: the file has no verdict): INVALID (dense, rk): "
                             "dense: d(delta_lat)/dt exceeded by 8.81 % (> 1 %); RK: exact "
                             "model 65.6 cm off the path (> 5 cm)"), err[0]
    assert err[0].endswith("; fly it anyway with --accept-invalid")


def test_a_plan_without_validation_is_validated_then_judged(capsys, tmp_path):
    data = json.loads((DATA / "hop_coarse.json").read_text())
    data["validation"] = {}
    plan = tmp_path / "bare.json"
    plan.write_text(json.dumps(data))
    code, err = _nothing_arrived(free_udp_port(), [str(plan)], capsys)
    assert code == 4
    assert err == [f"mintraj upload: {plan} failed validation (validated now: the file has "
                   "no validation): INVALID (dense): dense: a exceeded by 8.86 % (> 1 %); "
                   "RK 0.0 cm; fly it anyway with --accept-invalid"], err


def test_bad_input_comes_first_and_a_stored_verdict_is_taken_as_it_is(
        capsys, tmp_path, invalid_paper2):
    # exit 2 for a malformed option before any judgement (it would be exit 4 otherwise)
    code, err = _nothing_arrived(free_udp_port(), [str(invalid_paper2), "--rate-hz", "0"],
                                 capsys)
    assert code == 2 and len(err) == 1 and "--rate-hz must be" in err[0], err
    # the file's own verdict is the verdict (it may judge what the validation cannot: the
    # mesh), even over a validation that alone would be judged invalid
    (tmp_path / "valid").mkdir()
    valid = _with_verdict(tmp_path / "valid", DATA / "hop_coarse.json", {
        "valid": True, "failed": [], "line": "VALID: dense 0.00 % (a); RK 0.0 cm",
        "figures": {}})
    code = main(["upload", str(valid), "--connect", f"udpin://127.0.0.1:{free_udp_port()}",
                 "--connect-timeout-s", "0.5"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and "no HEARTBEAT" in err[-1], err  # on to the vehicle; none answers
    assert not any("validation" in line for line in err), err


def test_a_plan_the_validator_cannot_validate_is_not_flown(capsys, tmp_path):
    from planner.kinematics import straight_line_plan

    plan = straight_line_plan((0, 0, -5), (12, 0, -5), 3.8, 0.8, 0.85)
    broken = {"type": "sphere", "centre_ned_m": [3.0, 0.0, -7.0]}  # a sphere of no radius
    path = tmp_path / "broken.json"
    plan.replace(problem={**plan.problem, "obstacles": [broken]}).save(path)
    code, err = _nothing_arrived(free_udp_port(), [str(path)], capsys)
    assert code == 4
    assert len(err) == 1 and err[0].startswith(
        f"mintraj upload: {path} failed validation (validated now: the file has no "
        "validation): INVALID (validation): the validation itself failed: "), err
    assert err[0].endswith("; fly it anyway with --accept-invalid"), err
