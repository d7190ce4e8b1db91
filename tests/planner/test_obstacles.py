"""Obstacles: plans go around spheres and vertical cylinders everywhere, not only at nodes."""

import itertools

import numpy as np
import pytest

from planner import kinematics
from planner.problem import Mesh, Method, Sphere, VerticalCylinder
from planner.solve import solve
from planner.validate import validate_plan
from tests.planner.test_transcription import A_MAX, J_MAX, V_MAX, point_mass_problem

pytestmark = [pytest.mark.offline, pytest.mark.slow(rank=4)]

SPHERE = Sphere((12.0, 0.5, -10.0), 2.0)  # the problem's default margin, 1 m
CYLINDER = VerticalCylinder((12.0, -0.5), 2.0, clearance_m=0.5)  # its own margin
# The cylinder on 10 elements is the case where, before the true a and J of the velocity
# polynomials were bounded between nodes, the detour beat the straight-line bound
# (11.997 s against 12.007 s, measured again 2026-12-16 with those rows taken out; on 6
# elements it did not: 12.066 s). The sphere needs no such mesh: 6 elements, 10x faster.
OBSTACLE_MESHES = {"sphere": (SPHERE, Mesh(6, 5)), "cylinder": (CYLINDER, Mesh(10, 5))}


@pytest.fixture(scope="module")
def obstacle_plans():
    plans = {}

    def plan_for(name):
        if name not in plans:
            obstacle, mesh = OBSTACLE_MESHES[name]
            # the cylinder's joints held: moving, its solve took 503 s under make test's
            # idle scheduling, held 12.5 s alone (2026-12-22)
            plans[name] = solve(point_mass_problem(distance_m=24.0, obstacles=(obstacle,)),
                                Method(mesh=mesh, moving_mesh=name != "cylinder"))
        return plans[name]
    return plan_for


@pytest.mark.parametrize("name", sorted(OBSTACLE_MESHES))
def test_plans_keep_the_clearance_margin_everywhere_between_nodes(obstacle_plans, name):
    obstacle = OBSTACLE_MESHES[name][0]
    margin = 1.0 if obstacle.clearance_m is None else obstacle.clearance_m
    plan = obstacle_plans(name)
    t = np.linspace(0.0, plan.tf_s, 20 * plan.node_count)  # >= 20 points per node
    p = plan.position_ned_m(t)
    if isinstance(obstacle, Sphere):
        d = np.linalg.norm(p - np.array(obstacle.centre_ned_m), axis=1)
    else:
        d = np.linalg.norm(p[:, :2] - np.array(obstacle.centre_ne_m), axis=1)
    assert np.min(d) >= obstacle.radius_m + margin - 0.005
    v = validate_plan(plan)
    (clear,) = v["clearances"]
    assert clear["margin_m"] == margin and clear["clearance_m"] >= margin - 0.005
    assert clear["clearance_m"] == pytest.approx(np.min(d) - obstacle.radius_m, abs=2e-3)
    assert "clearance" not in v["verdict"]["failed"]
    assert plan.problem["obstacles"][0]["clearance_m"] == margin


def test_a_detour_cannot_beat_the_straight_line_bound(obstacle_plans):
    # The lifted speed s is |V| only at the nodes; before the true a and J of the
    # velocity polynomials were bounded between nodes, this detour beat the bound.
    plan = obstacle_plans("cylinder")
    assert plan.tf_s >= kinematics.rest_to_rest_time_s(24.0, V_MAX, A_MAX, J_MAX)


def test_the_guess_goes_round_an_obstacle_on_the_line_and_the_plan_says_which_side():
    from planner.transcription import guess_path

    on_line = VerticalCylinder((12.0, 0.0), 2.0)
    off_line = Sphere((6.0, 8.0, -10.0), 1.0)  # 8 m east: on the vehicle's right
    problem = point_mass_problem(distance_m=24.0, obstacles=(on_line, off_line))
    path, sides = guess_path(problem)
    # dead ahead: round it to the west of a northward line (its left as the vehicle
    # flies), which passes the sphere on its left too
    assert sides == ["left", "left"]
    # the polyline keeps the cylinder's radius and margin everywhere along it
    s = np.linspace(0.0, 1.0, 200)[:, None]
    points = np.vstack([a + s * (b - a) for a, b in itertools.pairwise(path)])
    assert np.min(on_line.distance_m(points)) >= 1.0
    plan = solve(problem, Method(mesh=Mesh(8, 5), moving_mesh=False))
    assert plan.problem["method"]["path_sides"] == sides
    assert np.all(plan.position_ned_m(np.linspace(0, plan.tf_s, 50))[:, 1] <= 1e-6)
