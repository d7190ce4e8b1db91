"""The stored plans the flights fly (tests/data, scripts/regen_stored_plans.py) still load
and still validate, so a change of the plan format or of the verdict shows here and not
as a failed flight. A failure: run `make stored-plans` and commit the files it writes."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from planner.plan import load_plan
from tests.conftest import GATES4_PLAN, PAPER2_PLAN, SUBPROCESS_ENV, SURVEY_POINT_PLAN

pytestmark = pytest.mark.offline

# plan file -> (example, model, elements, degree, the command that made it)
STORED = {
    PAPER2_PLAN: ("paper-2", "helion", 12, 5,
                  "mintraj plan --example paper-2 --segments 12 --degree 5 "
                  "--out tests/data/paper2-12x5.json"),
    GATES4_PLAN: ("gates-4", "quadrotor", 12, 8,
                  "mintraj plan --example gates-4 --example-mesh "
                  "--out tests/data/gates4-12x8.json"),
    SURVEY_POINT_PLAN: ("survey-point", "quadrotor", 10, 10,
                        "mintraj plan --example survey-point --example-mesh "
                        "--out tests/data/survey-point-10x10.json"),
}


def _source(path: Path) -> dict:
    return json.loads(path.with_name(path.stem + ".source.json").read_text())


@pytest.mark.parametrize("path", list(STORED), ids=lambda p: p.stem)
def test_the_stored_plan_loads_as_its_example_on_its_mesh(path):
    name, model, segments, degree, _ = STORED[path]
    plan = load_plan(path)
    assert plan.model == model and plan.problem["name"] == name
    assert len(plan.segments) == segments and all(len(s.tau) == degree + 1
                                                  for s in plan.segments)
    assert plan.validation["verdict"]["valid"]


@pytest.mark.parametrize("path", list(STORED), ids=lambda p: p.stem)
def test_the_stored_plan_says_how_it_was_made(path):
    source = _source(path)
    assert source["command"] == STORED[path][4]
    assert source["tf_s"] == load_plan(path).tf_s
    assert len(source["commit"]) == 40 and source["uncommitted_in_planner_or_mintraj"] == []


@pytest.mark.parametrize("path", list(STORED), ids=lambda p: p.stem)
def test_mintraj_validate_passes_the_stored_plan(path):
    done = subprocess.run([sys.executable, "-m", "mintraj", "validate", str(path)],
                          env=SUBPROCESS_ENV, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-2000:]
    assert "VALID" in done.stdout
