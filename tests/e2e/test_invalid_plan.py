"""`mintraj flight-test --plan` refuses a plan whose validation verdict is invalid before
any SITL starts (exit 4, one line quoting the verdict); `--accept-invalid` takes it."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from mintraj.flight_test import FlightTestConfig, make_plan
from tests.e2e.conftest import mintraj

pytestmark = pytest.mark.realtime

DATA = Path(__file__).resolve().parents[1] / "gcs" / "data"
RK_LINE = "INVALID (rk): RK: exact model 60.2 cm off the path (> 5 cm)"


@pytest.fixture
def invalid_paper2(tmp_path: Path) -> Path:
    """The planner's paper-2 snapshot (a real solved plan) with an invalid verdict."""
    data = json.loads((DATA / "paper2_snapshot.json").read_text())
    data["validation"]["verdict"] = {"valid": False, "failed": ["rk"], "line": RK_LINE,
                                     "figures": {"rk_m": 0.602}}
    path = tmp_path / "invalid.json"
    path.write_text(json.dumps(data))
    return path


def test_flight_test_refuses_an_invalid_plan_before_starting_the_sitl(tmp_path, invalid_paper2):
    out = tmp_path / "run"
    done = mintraj("flight-test", "--plan", str(invalid_paper2), "--out", str(out),
                   timeout_s=60)
    assert done.returncode == 4, done.stderr[-2000:]
    assert done.stderr.splitlines() == [
        f"mintraj flight-test: {invalid_paper2} failed validation: {RK_LINE}; fly it anyway "
        "with --accept-invalid"], done.stderr
    assert done.stdout == ""
    # nothing started, nothing written: no plan.json copy, no sitl.log (the runner's first
    # file, and it would have said "starting" on stderr), no flight-test.json
    assert list(out.iterdir()) == []


def test_flight_test_judges_a_plan_without_verdict(tmp_path):
    done = mintraj("flight-test", "--plan", str(DATA / "paper2_snapshot.json"), "--out",
                   str(tmp_path), "--quiet", timeout_s=60)
    assert done.returncode == 4, done.stderr[-2000:]
    lines = done.stderr.splitlines()
    assert len(lines) == 1 and "(its validation, judged now: the file has no verdict): " \
        "INVALID (dense, rk)" in lines[0], lines
    assert not (tmp_path / "sitl.log").exists()


def test_accept_invalid_takes_the_plan_with_one_warning(tmp_path, invalid_paper2, capsys):
    cfg = FlightTestConfig(plan_path=invalid_paper2, out_dir=tmp_path, accept_invalid=True,
                           quiet=True)
    plan = make_plan(cfg, tmp_path)
    assert plan.validation["verdict"]["line"] == RK_LINE
    assert (tmp_path / "plan.json").read_text() == invalid_paper2.read_text()
    assert capsys.readouterr().err.splitlines() == [
        f"mintraj flight-test: warning: {invalid_paper2} failed validation: {RK_LINE}; flying "
        "it anyway (--accept-invalid)"]
