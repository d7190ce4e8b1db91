"""The rockit peer (bench/rockit_peer.py) poses mintraj's problem: a plan mintraj solved
satisfies the peer's own constraint rows, and one that is not a solution does not."""

import numpy as np
import pytest

from bench.rockit_peer import evaluate_constraints, rockit_problem, validate_rockit
from planner.models.helion import HelionModel
from planner.problem import Mesh, Method, hover_to_hover
from planner.solve import solve

pytestmark = [pytest.mark.offline, pytest.mark.slow(rank=5)]

INTERVALS = 40
STEPS = 2  # RK4 steps per interval: h / M ~ 0.08 s, inside HeLion's fast flap modes


@pytest.fixture(scope="module")
def short_hop():
    """5 m hover to hover with all of paper-2's limits, solved by mintraj."""
    problem = hover_to_hover(
        HelionModel(), (0.0, 0.0, -10.0), (5.0, 0.0, -10.0),
        control_rate_bounds={"delta_col": (-0.1, 0.1), "delta_lat": (-0.12, 0.12),
                             "delta_lon": (-0.12, 0.12), "delta_ped": (-0.12, 0.12)},
        speed_max_m_s=3.8, accel_max_m_s2=0.8, jerk_max_m_s3=0.85, name="hop")
    method = Method(mesh=Mesh(4, 5))
    plan = solve(problem, method)
    t = np.linspace(0.0, plan.tf_s, INTERVALS + 1)
    X = plan.states_at(t).T
    U = plan.controls_at(t).T
    R = np.diff(U, axis=1) / np.diff(t)  # the secant rates of mintraj's controls
    peer = rockit_problem(problem, INTERVALS, method.smoothing_m_s, steps=STEPS)
    return problem, plan, peer, X, U, R


def test_mintraj_plan_satisfies_the_rockit_rows(short_hop):
    _, plan, peer, X, U, R = short_hop
    res = evaluate_constraints(peer, X, U, R, plan.tf_s)
    # boxes, rates (a secant rate is bounded where the rate is), |V|, a, J at the nodes
    # (from f, not from mintraj's polynomials), the pinned ends and the t_f box
    assert res["inequality_violation"] < 1e-2
    fast = evaluate_constraints(peer, X, U, R / 0.7, 0.7 * plan.tf_s)
    assert fast["inequality_violation"] > 0.3  # rates 1/0.7 times mintraj's near their bound
    # rockit's gap-closing rows (in rockit's scales: 1e-2 for py, which mintraj's
    # trajectory misses by mm) are larger for a trajectory that is not a solution
    assert fast["equality_residual"] > 1.2 * res["equality_residual"]


def test_rockit_dynamics_integrate_mintraj_plan(short_hop):
    _, plan, peer, X, U, R = short_hop
    v = validate_rockit(peer, X, U, R, plan.tf_s)
    # the peer's f, smoothing and control parametrisation, re-integrated over each
    # interval from mintraj's node state, lands on mintraj's next node
    assert v["rk_gap_m"] < 0.02
    squeezed = validate_rockit(peer, X, U, R / 0.7, 0.7 * plan.tf_s)
    assert squeezed["rk_gap_m"] > 5 * v["rk_gap_m"]
    # the kinematic limits: |V| and the rates hold, a within 5 % (J, sensitive to the
    # difference between f and mintraj's velocity polynomials, is not asserted)
    ex = v["dense_excess"]
    assert ex["speed"] < 1e-3 and ex["a"] < 0.05
    assert max(ex[k] for k in ex if k.startswith("d(")) < 1e-6
