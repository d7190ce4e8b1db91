"""Pointing at a point of interest (issue 23): the end headings, the input checks and
the validation's measure, without a solve (the solves: docs/planner-experiments.md)."""

import math

import numpy as np
import pytest

from planner.models import model_named
from planner.pointing import end_yaws_rad, pointing_errors_rad
from planner.problem import PlanningInputError, Waypoint, hover_to_hover
from planner.problem_file import problem_from_dict

pytestmark = [pytest.mark.offline]


def test_a_circuit_round_the_target_ends_a_full_turn_on():
    square = [(0.0, -6.0, -5.0), (6.0, -6.0, -5.0), (12.0, 0.0, -5.0), (6.0, 6.0, -5.0),
              (0.0, 0.0, -5.0), (0.0, -6.0, -5.0)]
    start, goal = end_yaws_rad(square, (6.0, 0.0, -2.0))
    assert start == pytest.approx(math.atan2(6.0, 6.0))
    # clockwise seen from above (north, then east, then south, then west): the bearing
    # to the centre turns one full turn on, positive in NED
    assert goal - start == pytest.approx(2 * math.pi)


def test_the_hovers_face_the_target_and_the_problem_file_says_so():
    problem, _ = problem_from_dict({"model": "quadrotor", "start_ned_m": [0, 0, -5],
                                    "goal_ned_m": [10, 0, -5],
                                    "point_at_ned_m": [5.0, 5.0, -2.0]})
    names = list(problem.model.state_names)
    assert problem.start_state[names.index("psi")] == pytest.approx(math.pi / 4)
    assert problem.goal_state[names.index("psi")] == pytest.approx(3 * math.pi / 4)
    assert problem.to_dict()["point_at_ned_m"] == [5.0, 5.0, -2.0]


@pytest.mark.parametrize(("data", "message"), [
    ({"model": "point-mass", "point_at_ned_m": [5, 5, 0]}, "has no heading"),
    ({"point_at_ned_m": [0.5, 0.2, 0]}, "the start is within 1 m"),
    ({"point_at_ned_m": [5, 5, 0], "yaw_rad": 0.3}, "sets both headings"),
    ({"model": "point-mass", "goal_yaw_rad": 0.5}, "cannot turn"),
    ({"point_at_ned_m": [5, 5]}, "point_at_ned_m"),
])
def test_pointing_that_cannot_be_planned_is_a_clear_error(data, message):
    base = {"model": "quadrotor", "start_ned_m": [0, 0, -5], "goal_ned_m": [10, 0, -5]}
    with pytest.raises(PlanningInputError, match=message):
        problem_from_dict(base | data)


def test_a_waypoint_over_the_target_is_refused():
    with pytest.raises(PlanningInputError, match=r"waypoints\[0\] is within"):
        hover_to_hover(model_named("quadrotor"), (0.0, 0.0, -5.0), (10.0, 0.0, -5.0),
                       waypoints=(Waypoint((5.0, 5.2, -5.0)),),
                       point_at_ned_m=(5.0, 5.0, 0.0))


def test_the_goal_heading_may_differ_from_the_start():
    problem, _ = problem_from_dict({"model": "quadrotor", "start_ned_m": [0, 0, -10],
                                    "goal_ned_m": [20, 0, -10], "goal_yaw_rad": 1.0})
    names = list(problem.model.state_names)
    assert problem.start_state[names.index("psi")] == pytest.approx(0.0)
    assert problem.goal_state[names.index("psi")] == pytest.approx(1.0)


def test_the_pointing_error_is_the_angle_to_the_line_of_sight_either_way_round():
    pos = np.array([[0.0, 0.0], [0.0, 0.0], [0.0, 0.0]])
    psi = np.array([math.pi / 2, math.pi / 2 + 0.1, 2 * math.pi + math.pi / 2 - 0.2])
    err = pointing_errors_rad(pos, psi, (0.0, 10.0, 0.0))
    assert err == pytest.approx([0.0, 0.1, 0.2])


@pytest.mark.parametrize("heading", [{"yaw_rad": 0.0}, {"goal_yaw_rad": 1.0}])
def test_the_api_refuses_a_heading_beside_a_target_as_the_problem_file_does(heading):
    # pointing sets both headings: a given one would be overridden, silently
    with pytest.raises(PlanningInputError, match="sets both headings"):
        hover_to_hover(model_named("quadrotor"), (0.0, 0.0, -5.0), (10.0, 0.0, -5.0),
                       point_at_ned_m=(5.0, 5.0, 0.0), **heading)
