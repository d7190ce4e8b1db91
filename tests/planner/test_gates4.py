"""gates-4 (issue 23) on a small mesh: the quadrotor through its four gates, and the
verdict that catches what a coarse quadrotor mesh cannot fly.

The example's own mesh (12 x 8, valid: 8.308 s, RK 4.3 cm) takes about 2 minutes
(tests/data/gates4-12x8.json is its stored output, flown by
tests/gcs/test_example_flights.py); on 10 x 5 the plan threads every gate and holds its
bounds between nodes, but five nodes per element do not resolve the motors' 0.04 s lag
and the exact model, open loop under the plan's controls, leaves the path by about half
a metre (49 cm, 2026-12-25): exit 4, never flown.
"""

import pytest

from planner.examples import example
from planner.problem import Mesh, Method
from planner.solve import solve
from planner.validate import validate_plan

pytestmark = [pytest.mark.offline, pytest.mark.slow(rank=12)]


def test_gates_4_on_a_coarse_mesh_threads_the_gates_and_is_refused_by_the_rk_check():
    ex = example("gates-4")
    problem = ex.build()
    plan = solve(problem, Method(mesh=Mesh(10, 5, legs=(2, 2, 2, 2, 2)), **ex.method))
    validation = validate_plan(plan)
    verdict = validation["verdict"]
    assert [w["kind"] for w in validation["waypoints"]] == ["gate"] * 4
    assert "waypoints" not in verdict["failed"], verdict["line"]
    assert "dense" not in verdict["failed"], verdict["line"]
    assert verdict["failed"] == ["rk"], verdict["line"]
    assert validation["rk_max_position_deviation_m"] > 0.05
    # each gate at its joint, in order, inside the plan's duration
    times = [w.time_s for w in plan.waypoints]
    assert times == sorted(times) and times[0] > 0 and times[-1] < plan.tf_s
