"""forest (issue 23) on a small mesh: HeLion 30 m north through 13 trunks, each cleared
by its margin between the nodes, within Table 3, and flyable by the exact model.

The example's own mesh (16 x 5, paper-1's method: 10.622 s) takes 1-2 minutes at nice
19; 8 x 5 is valid too, at a longer t_f (11.669 s; fixed equal elements give t_f away
on a coarse mesh), in 22 s at load 2, 38 s at load 5.6 (2026-12-25). 6 x 5 is no
quicker: 946 iterations, 232 s.
"""

import numpy as np
import pytest

from planner.examples import FOREST_CLEARANCE_M, FOREST_TREES, example
from planner.problem import Mesh, Method
from planner.roadmap import route
from planner.solve import solve
from planner.validate import validate_plan
from planner.verdict import Tolerances

pytestmark = [pytest.mark.offline, pytest.mark.slow(rank=12)]


@pytest.fixture(scope="module")
def forest_plan():
    ex = example("forest")
    problem = ex.build()
    plan = solve(problem, Method(mesh=Mesh(8, 5), **ex.method))
    return problem, plan.replace(validation=validate_plan(plan))


def _dense_positions(plan, per_interval=20):
    t = plan.node_times_s()
    s = np.linspace(0.0, 1.0, per_interval + 1)[:-1]
    times = np.concatenate([(t[:-1, None] + s[None, :] * np.diff(t)[:, None]).ravel(),
                            t[-1:]])
    return plan.position_ned_m(times)


def test_the_forest_blocks_the_straight_line():
    problem = example("forest").build()
    assert len(problem.obstacles) == len(FOREST_TREES) >= 12
    line = np.column_stack([np.linspace(0.0, 30.0, 3001), np.zeros(3001),
                            np.full(3001, -10.0)])
    on_line = [ob for ob in problem.obstacles
               if np.min(ob.distance_m(line)) < FOREST_CLEARANCE_M]
    assert len(on_line) >= 4
    assert route(problem).method == "visibility roadmap"


def test_the_forest_on_8_x_5_is_valid(forest_plan):
    _, plan = forest_plan
    verdict = plan.validation["verdict"]
    assert plan.converged
    assert verdict["valid"] and verdict["failed"] == [], verdict["line"]
    assert plan.validation["rk_max_position_deviation_m"] <= 0.05
    # the trees cost time: the same mesh and method without them is 11.2574 s
    # (2026-12-25, not solved here); 11.6692 s with them (+3.7 %), not a detour
    assert 11.2574 < plan.tf_s < 1.1 * 11.2574


def test_every_trunk_is_cleared_by_its_margin_between_the_nodes(forest_plan):
    problem, plan = forest_plan
    clearances = plan.validation["clearances"]
    assert len(clearances) == len(problem.obstacles)
    slack = Tolerances().clearance_slack_m
    points = _dense_positions(plan)
    for ob, c in zip(problem.obstacles, clearances, strict=True):
        assert c["margin_m"] == FOREST_CLEARANCE_M
        assert c["clearance_m"] >= FOREST_CLEARANCE_M - slack, ob.describe()
        assert np.min(ob.distance_m(points)) >= FOREST_CLEARANCE_M - slack, ob.describe()
    # the path weaves: it passes some trunk on each side
    assert {c["side"] for c in clearances} == {"left", "right"}
    assert [c["side"] for c in clearances] == plan.problem["method"]["path_sides"]


def test_the_forest_plan_holds_table_3_between_the_nodes(forest_plan):
    _, plan = forest_plan
    dense = plan.validation["dense_excess"]
    assert {"u", "v", "phi", "theta", "psi", "delta_col", "delta_lat"} <= set(dense)
    assert max(dense.values()) <= 0.01, dense
