"""`mintraj upload` against a hostile vehicle (mavio.hostile) on real UDP, both backends.

Each scenario runs the real command line as its own process (so a traceback, a hang or
an exit code is exactly what a user would see) against a scripted fake vehicle that
lies, stalls or goes quiet somewhere. Every scenario must end within its time budget
with a documented exit code (docs/ground-station.md) and clear one-line messages: no
traceback, no hang.
"""

from __future__ import annotations

import re
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import pytest

from mavio.hostile import HostileVehicle, Phase, Script
from planner.kinematics import straight_line_plan
from tests.conftest import SUBPROCESS_ENV
from tests.gcs.rig import ROOT, free_udp_port

SPEED = 4.0
BOTH = ("pymavlink", "mavsdk")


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


CASES = (
    Case("a good vehicle", Script(), 0, r"completed"),
    Case("companion heartbeats at 5 Hz", Script(companion_hz=5.0), 0, r"completed"),
    Case("arming denied", Script(commands="deny", command_ids=frozenset({400})), 2,
         (r"arm refused by the vehicle: MAV_RESULT DENIED$",
          r"MAVSDK action\.arm\(\) failed: COMMAND_DENIED \(arming\)$")),
)


@pytest.fixture(scope="module")
def plan_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("hostile") / "plan.json"
    straight_line_plan((0, 0, -3), (6, 0, -3), 3.0, 0.8, 0.85).save(path)
    return path


def run_upload(plan: Path, script: Script, backend: str, options: tuple[str, ...] = (),
               budget_s: float = 40.0) -> tuple[subprocess.CompletedProcess[str], float,
                                                HostileVehicle]:
    port = free_udp_port()
    with HostileVehicle(f"udpout://127.0.0.1:{port}", script, speed=SPEED) as vehicle:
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
