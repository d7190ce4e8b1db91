"""`mintraj upload` against a hostile vehicle (mavio.hostile) on real UDP, both backends.

Each scenario runs the real command line as its own process (so a traceback, a hang or
an exit code is exactly what a user would see) against a scripted fake vehicle that
lies, stalls or goes quiet somewhere. Every scenario must end within its time budget
with a documented exit code (docs/ground-station.md) and clear one-line messages: no
traceback, no hang.
"""

from __future__ import annotations

import re
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import pytest

from mavio.hostile import HostileVehicle, Phase, Script
from mintraj.ports import free_udp_port
from planner.kinematics import straight_line_plan
from planner.validate import validate_plan
from tests.conftest import SUBPROCESS_ENV
from tests.gcs.rig import ROOT

pytestmark = pytest.mark.realtime

SPEED = 4.0
BOTH = ("pymavlink", "mavsdk")
NO_POSITION = (r"no valid local position \(LOCAL_POSITION_NED: finite, within 100000 m and "
               r"300 m/s\) from the vehicle on .* within 15 s",
               r"waited 15 s on .* \(MAVSDK\) for a valid local position")


@dataclass(frozen=True)
class Case:
    """One scenario: what the vehicle does, the exit code and the line that must follow."""

    name: str
    script: Script
    exit_code: int
    # a regular expression the last line (stderr; stdout when 0 or 1) matches, or one
    # for each backend (pymavlink, mavsdk)
    says: str | tuple[str, str]
    backends: tuple[str, ...] = BOTH
    options: tuple[str, ...] = field(default=())
    budget_s: float = 40.0  # wall seconds: beyond this it counts as a hang
    check: Callable[[HostileVehicle], bool] | None = None  # and of the vehicle, after


CASES = (
    Case("a good vehicle", Script(), 0, r"completed"),
    Case("companion heartbeats at 5 Hz", Script(companion_hz=5.0), 0, r"completed"),
    Case("IN_PROGRESS for ever, every command", Script(commands="in_progress"), 2,
         (r"no final COMMAND_ACK for arm .* within its 5 s deadline: the vehicle answered "
          r"IN_PROGRESS \d+ times$",
          r"MAVSDK action\.arm\(\) got no final answer within its 5 s deadline")),
    Case("IN_PROGRESS for ever, mode changes", Script(commands="in_progress",
                                                     command_ids=frozenset({176})), 2,
         (r"no final COMMAND_ACK for mode change to OFFBOARD .* IN_PROGRESS \d+ times$",
          # MAVSDK 4.1 reads IN_PROGRESS to its mode change as UNKNOWN, and says so
          r"MAVSDK offboard\.start\(\) failed: UNKNOWN \(switching to OFFBOARD\)$")),
    Case("ACKs for the wrong command", Script(commands="wrong_command"), 2,
         (r"no COMMAND_ACK for arm on .* after 4 tries of 1 s$",
          r"MAVSDK action\.arm\(\) failed: TIMEOUT \(arming\)$")),
    Case("no ACK at all", Script(commands="ignore"), 2,
         (r"no COMMAND_ACK for arm on .* after 4 tries of 1 s$",
          r"MAVSDK action\.arm\(\) failed: TIMEOUT \(arming\)$")),
    Case("arming denied", Script(commands="deny", command_ids=frozenset({400})), 2,
         (r"arm refused by the vehicle: MAV_RESULT DENIED$",
          r"MAVSDK action\.arm\(\) failed: COMMAND_DENIED \(arming\)$")),
    Case("NaN telemetry from the start", Script(telemetry="nan"), 2, NO_POSITION),
    Case("1e30 m telemetry from the start", Script(telemetry="huge"), 2, NO_POSITION),
    Case("NaN telemetry mid-stream", Script(telemetry="nan", telemetry_from=Phase.STREAMING),
         1, r"aborted: vehicle reported an impossible state: NED \(nan, nan, nan\) m"),
    Case("1e30 m telemetry mid-stream",
         Script(telemetry="huge", telemetry_from=Phase.STREAMING), 1,
         r"aborted: vehicle reported an impossible state: NED \(1e\+30, 1e\+30, 1e\+30\) m"),
    Case("silent from the start", Script(silent_from=Phase.BOOT), 2,
         (r"no HEARTBEAT from an autopilot component 1 .* within 6 s$",
          r"no autopilot heartbeat on .* within 6 s \(MAVSDK\)$"),
         options=("--connect-timeout-s", "6")),
    # Which of the two the ground station missed depends on whether the vehicle's next
    # heartbeat left before the ground station's first message arrived.
    Case("silent once a ground station spoke", Script(silent_from=Phase.CONNECTED), 2,
         (r"(no HEARTBEAT from an autopilot component 1 .* within 15 s$|" + NO_POSITION[0] + ")",
          r"(no autopilot heartbeat on .* within 15 s \(MAVSDK\)$|" + NO_POSITION[1] + ")")),
    Case("silent once armed", Script(silent_from=Phase.ARMED), 2,
         (r"no COMMAND_ACK for arm on .* after 4 tries of 1 s$",
          r"MAVSDK action\.arm\(\) failed: TIMEOUT \(arming\)$")),
    Case("silent once in OFFBOARD", Script(silent_from=Phase.OFFBOARD), 2,
         (r"no COMMAND_ACK for mode change to OFFBOARD on .* after 4 tries of 1 s$",
          r"MAVSDK offboard\.start\(\) failed: TIMEOUT \(switching to OFFBOARD\)$")),
    Case("silent mid-stream", Script(silent_from=Phase.STREAMING), 1,
         (r"aborted: telemetry lost: no LOCAL_POSITION_NED for 1 s; hold not confirmed",
          r"aborted: telemetry lost: no position for 1 s; hold not confirmed \(MAVSDK "
          r"action\.hold\(\) failed: TIMEOUT")),
    Case("silent once holding", Script(silent_from=Phase.HOLDING), 2,
         (r"the vehicle did not confirm its hold mode after the plan",
          r"MAVSDK action\.hold\(\) failed: TIMEOUT \(switching to HOLD\)$")),
    Case("10,000 random datagrams while the plan streams", Script(noise_datagrams=10_000), 0,
         r"completed", check=lambda v: v.noise_sent == 10_000),
    Case("a good vehicle, the plan as a mission", Script(), 0, r"completed; mission",
         backends=("pymavlink",), options=("--mission",)),
    Case("absurd MISSION_REQUESTs", Script(mission_requests="absurd"), 2,
         r"no MISSION_REQUEST_INT or MISSION_ACK after 5 re-sends of 1 s each \(MISSION_COUNT "
         r"was the last sent; \d+ requests for items that do not exist ignored\)$",
         backends=("pymavlink",), options=("--mission",)),
    Case("MISSION_REQUEST for item 0 for ever", Script(mission_requests="repeat_first"), 2,
         r"mission upload to .* not done within its \d+ s deadline \(\d+ items\): the vehicle "
         r"requested items \d+ times", backends=("pymavlink",), options=("--mission",)),
    Case("65535 mission items read back", Script(mission_requests="count_lies"), 2,
         r"mission download from .*: the vehicle reports 65535 items, more than the 1000 a "
         r"mission of ours can hold$", backends=("pymavlink",), options=("--mission",)),
)


@pytest.fixture(scope="module")
def plan_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("hostile") / "plan.json"
    plan = straight_line_plan((0, 0, -3), (6, 0, -3), 3.0, 0.8, 0.85)
    # validated once, as `mintraj plan` writes it: else every upload validates it first
    plan.replace(validation=validate_plan(plan)).save(path)
    return path


def run_upload(plan: Path, script: Script, backend: str, options: tuple[str, ...] = (),
               budget_s: float = 40.0) -> tuple[subprocess.CompletedProcess[str], float,
                                                HostileVehicle]:
    port = free_udp_port()
    with HostileVehicle(f"udpout://127.0.0.1:{port}", script, clock_factor=SPEED) as vehicle:
        start = time.monotonic()
        try:
            done = subprocess.run(
                [sys.executable, "-m", "mintraj", "upload", str(plan), "--connect",
                 f"udpin://127.0.0.1:{port}", "--speed", str(SPEED), "--quiet", "--backend",
                 backend, *options], cwd=ROOT, env=SUBPROCESS_ENV, capture_output=True,
                text=True, timeout=budget_s)
        except subprocess.TimeoutExpired as err:
            pytest.fail(f"mintraj upload hung: no exit within {budget_s:g} s "
                        f"(vehicle: {vehicle.log[-3:]}); stderr {err.stderr!r}")
        return done, time.monotonic() - start, vehicle


def check_outcome(case: Case, done: subprocess.CompletedProcess[str], vehicle: HostileVehicle,
                  backend: str) -> None:
    err = [line for line in done.stderr.splitlines() if line.strip()]
    context = f"{case.name}: exit {done.returncode}\nstderr {done.stderr}\nstdout {done.stdout}" \
              f"\nvehicle {vehicle.log}"
    assert "Traceback" not in done.stderr, context
    assert done.returncode == case.exit_code, context
    # clear lines: every line on stderr is one of ours, whole
    assert all(line.startswith("mintraj") for line in err), context
    last = done.stdout.strip().splitlines()[-1] if case.exit_code in (0, 1) else err[-1]
    says = case.says if isinstance(case.says, str) else case.says[BOTH.index(backend)]
    assert re.search(says, last), context
    assert case.check is None or case.check(vehicle), context


@pytest.mark.parametrize("backend", BOTH)
@pytest.mark.parametrize("case", CASES, ids=lambda c: c.name.replace(" ", "-"))
def test_a_hostile_vehicle_gets_a_clear_line_and_a_documented_exit_code(
        case: Case, backend: str, plan_file: Path) -> None:
    if backend not in case.backends:
        pytest.skip(f"{case.name}: not a {backend} scenario")
    done, took_s, vehicle = run_upload(plan_file, case.script, backend, case.options,
                                       case.budget_s)
    print(f"{case.name} [{backend}]: exit {done.returncode} in {took_s:.1f} s: "
          f"{(done.stderr or done.stdout).strip().splitlines()[-1:]}")
    check_outcome(case, done, vehicle, backend)


def test_the_script_refuses_what_it_does_not_know() -> None:
    with pytest.raises(ValueError, match="expected one of"):
        Script(commands="sometimes")
    with pytest.raises(ValueError, match="udpout"):
        HostileVehicle("udpin://127.0.0.1:14540")
    assert Phase.STREAMING > Phase.OFFBOARD


@pytest.mark.parametrize("backend", BOTH)
def test_ctrl_c_during_an_endless_in_progress_exits_130_at_once(backend: str,
                                                                plan_file: Path) -> None:
    """Mid-stream Ctrl-C; the vehicle then answers IN_PROGRESS to everything, the hold
    included: the ground station tries once, bounded (gcs.flight.INTERRUPTED_STEP_S for
    the command and for its proof), and exits 130. Real time (speed 1): the bound is in
    wall seconds here."""
    port = free_udp_port()
    script = Script(commands="in_progress", commands_from=Phase.STREAMING)
    with HostileVehicle(f"udpout://127.0.0.1:{port}", script, clock_factor=1.0) as vehicle:
        proc = subprocess.Popen(
            [sys.executable, "-m", "mintraj", "upload", str(plan_file), "--connect",
             f"udpin://127.0.0.1:{port}", "--quiet", "--backend", backend], cwd=ROOT,
            env=SUBPROCESS_ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        try:
            deadline = time.monotonic() + 30
            while vehicle.phase < Phase.STREAMING and time.monotonic() < deadline:
                time.sleep(0.02)
            assert vehicle.phase == Phase.STREAMING, vehicle.log
            time.sleep(0.3)
            proc.send_signal(signal.SIGINT)
            sent = time.monotonic()
            _, err = proc.communicate(timeout=20)
            took_s = time.monotonic() - sent
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
    print(f"{backend}: exit {proc.returncode} {took_s:.2f} s after Ctrl-C: {err.strip()!r}")
    assert proc.returncode == 130, err
    assert "Traceback" not in err, err
    assert err.strip().splitlines()[-1] == "mintraj upload: interrupted", err
    assert vehicle.received.get("COMMAND_LONG", 0) >= 1
    # two bounded steps of 2 s (the hold command, then its proof), and the exit
    assert took_s < 2 * 2.0 + 1.5, took_s
