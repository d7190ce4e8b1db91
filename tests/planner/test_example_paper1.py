"""The seed's paper-1 example on HeLion (70 m, N = 80, Table 3 bounds only), solved once."""

import numpy as np
import pytest

from planner.examples import EXAMPLES
from planner.problem import Method
from planner.solve import solve
from planner.validate import validate_plan

# the module's one solve, 92 s alone at nice 19 (2026-12-22), over 300 s under make test's
# SCHED_IDLE beside two other solves: the fixture's setup counts against the first test
pytestmark = [pytest.mark.offline, pytest.mark.slow(rank=3), pytest.mark.timeout(1200)]


@pytest.fixture(scope="module")
def paper_1():
    ex = EXAMPLES["paper-1"]
    plan = solve(ex.build(), Method(mesh=ex.mesh, **ex.method))
    return plan.replace(validation=validate_plan(plan))


def test_paper_1_converges(paper_1):
    assert paper_1.converged
    assert 15.0 < paper_1.tf_s < 30.0


def test_paper_1_holds_every_bound_between_the_nodes_within_one_percent(paper_1):
    assert max(paper_1.validation["dense_excess"].values()) <= 0.01


def test_paper_1_meets_the_rk_target(paper_1):
    # the seed's claim, at its N = 80 (16 x 5); 20 cm before c1_states
    assert paper_1.validation["rk_max_position_deviation_m"] <= 0.01


def test_paper_1_rigid_body_derivatives_are_continuous_at_the_joints(paper_1):
    # With only the velocities' derivatives continuous, IPOPT bought 4 % of t_f with
    # kinks the exact model does not fly (r' jumping 8 rad/s^2, pz' 1.5 m/s). c1_states
    # closes them in a second pass started from the first pass's optimum.
    from planner.examples import RIGID_BODY_C1

    worst = _worst_joint_jumps(paper_1)
    for name in (*RIGID_BODY_C1, "u", "v", "w"):
        assert worst[name] < 1e-5, name
    stages = [s["stage"] for s in paper_1.solver["stages"]]
    assert stages[:2] == ["joints held, C0 joints", "joints held, C1 joints"], stages
    c0, c1 = paper_1.solver["stages"][:2]
    assert c1["tf_s"] > c0["tf_s"]  # the kinks were worth time; the plan is the C1 one
    assert paper_1.tf_s == pytest.approx(paper_1.solver["stages"][-1]["tf_s"], rel=1e-9)


def _worst_joint_jumps(plan):
    """Per state name, the largest jump of its time derivative at an element joint."""
    jumps = []
    for seg in plan.segments[:-1]:
        t = seg.t_s[-1]
        jumps.append(plan.states_at([t - 1e-9], derivative=1)[0]
                     - plan.states_at([t + 1e-9], derivative=1)[0])
    return dict(zip(plan.state_names, np.max(np.abs(jumps), axis=0), strict=True))


