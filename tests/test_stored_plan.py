"""The stored paper-2 plan the flights fly (tests/data, scripts/regen_paper2_plan.py) still
loads and still validates, so a change of the plan format or of the verdict shows here
and not as a failed flight. A failure: run `make paper2-plan` and commit both files."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from planner.plan import load_plan
from tests.conftest import PAPER2_PLAN, SUBPROCESS_ENV

pytestmark = pytest.mark.offline

SOURCE = PAPER2_PLAN.with_name("paper2-12x5.source.json")


def test_the_stored_plan_loads_as_paper_2_on_12_segments_of_degree_5():
    plan = load_plan(PAPER2_PLAN)
    assert plan.model == "helion" and plan.problem["name"] == "paper-2"
    assert len(plan.segments) == 12 and all(len(s.tau) == 6 for s in plan.segments)
    assert plan.validation["verdict"]["valid"]


def test_the_stored_plan_says_how_it_was_made():
    source = json.loads(SOURCE.read_text())
    assert source["command"] == ("mintraj plan --example paper-2 --segments 12 --degree 5 "
                                 "--out tests/data/paper2-12x5.json")
    assert source["tf_s"] == load_plan(PAPER2_PLAN).tf_s
    assert len(source["commit"]) == 40 and source["uncommitted_in_planner_or_mintraj"] == []


def test_mintraj_validate_passes_the_stored_plan():
    done = subprocess.run([sys.executable, "-m", "mintraj", "validate", str(PAPER2_PLAN)],
                          env=SUBPROCESS_ENV, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-2000:]
    assert "VALID" in done.stdout
