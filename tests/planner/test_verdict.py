"""The verdict's mesh criterion (planner.verdict, planner.validate.judge_plan)."""

import pytest

from planner.kinematics import straight_line_plan
from planner.validate import validate_plan

pytestmark = pytest.mark.offline


def _with_refinement(plan, **refinement):
    return plan.replace(solver={**plan.solver, "refinement": refinement})


def test_a_self_refinement_that_never_compared_two_meshes_is_not_converged():
    # the exact jerk-limited line passes every other criterion; a self-refinement whose
    # finer mesh failed has no t_f change to judge (it was passed without the mesh check)
    line = straight_line_plan((0.0, 0.0, -10.0), (30.0, 0.0, -10.0), 3.0, 1.0, 1.0)
    lone = _with_refinement(line, pinned=False, tf_change=None, converged=False,
                            meshes=[{"mesh": "6 x 5"}, {"mesh": "8 x 5", "failed": "x"}])
    verdict = validate_plan(lone)["verdict"]
    assert not verdict["valid"] and verdict["failed"] == ["mesh"], verdict["line"]
    assert "no finer mesh solved" in verdict["line"]
    pinned = _with_refinement(line, pinned=True, tf_change=None, converged=True, meshes=[])
    assert validate_plan(pinned)["verdict"]["valid"]
    settled = _with_refinement(line, pinned=False, tf_change=2e-4, converged=True, meshes=[])
    assert validate_plan(settled)["verdict"]["valid"]
