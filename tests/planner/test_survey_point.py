"""survey-point (issue 23) on a small mesh: the quadrotor round four corners on an 8 m
circle with its nose on a point of interest, and the verdict on what a coarse mesh flies.

The example's own mesh (10 x 10, joints held: 11.862 s, RK 2.6 cm, valid) takes over
2 minutes. Here 5 x 8 with the default moving joints (one element per leg, about 25 s
at nice 19; with the example's held joints the same mesh takes 108 s to 12.277 s, RK
57 cm): the plan passes every corner, holds its bounds between the nodes (dense
0.48 %) and keeps the nose within 0.07 deg of the point on the dense grid, a full turn
of heading on; but elements of about 2.4 s do not resolve the motors' 0.04 s lag under
the yaw's differential thrust, and the exact model, open loop under the plan's
controls, leaves the path by over a metre (124 cm, 11.904 s; 2026-12-25): exit 4,
never flown.
"""

import math

import numpy as np
import pytest

from planner.examples import SURVEY_POINT_POI_NED_M, example
from planner.pointing import pointing_errors_rad
from planner.problem import Mesh, Method
from planner.solve import solve
from planner.validate import validate_plan
from planner.verdict import Tolerances

pytestmark = [pytest.mark.offline, pytest.mark.slow(rank=12)]


@pytest.fixture(scope="module")
def coarse():
    # the default method (moving joints), not the example's held ones: 25 s, not 108 s
    plan = solve(example("survey-point").build(), Method(mesh=Mesh(5, 8, legs=(1, 1, 1, 1, 1))))
    return plan, validate_plan(plan)


def test_survey_point_on_a_coarse_mesh_points_passes_the_corners_and_is_refused_by_rk(coarse):
    plan, validation = coarse
    verdict = validation["verdict"]
    assert plan.converged
    assert [w["kind"] for w in validation["waypoints"]] == ["pass"] * 4
    assert max(w["miss_m"] for w in validation["waypoints"]) <= Tolerances().waypoint_m
    assert validation["dense_max_excess"] <= Tolerances().dense_excess, verdict["line"]
    assert validation["pointing"]["max_error_rad"] <= Tolerances().pointing_rad
    assert verdict["failed"] == ["rk"], verdict["line"]
    assert validation["rk_max_position_deviation_m"] > Tolerances().rk_m
    # each corner at its joint, in order, inside the plan's duration
    times = [w.time_s for w in plan.waypoints]
    assert times == sorted(times) and times[0] > 0 and times[-1] < plan.tf_s


def test_the_nose_stays_on_the_point_a_full_turn_round(coarse):
    plan, _ = coarse
    t = np.linspace(0.0, plan.tf_s, 2001)
    pos = plan.states_at(t, ("px", "py"))
    psi = plan.states_at(t, ("psi",))[:, 0]
    # measured here on a grid of its own, not validate_plan's: the heading within the
    # verdict's 2 deg of the line of sight everywhere
    assert pointing_errors_rad(pos, psi, SURVEY_POINT_POI_NED_M).max() <= math.radians(2.0)
    # clockwise seen from above round the point: one full turn on, not unwound
    assert psi[-1] - psi[0] == pytest.approx(2 * math.pi, abs=1e-6)
    # and the circuit goes round it: the bearing from the point sweeps a full turn
    bearing = np.unwrap(np.arctan2(pos[:, 1] - SURVEY_POINT_POI_NED_M[1],
                                   pos[:, 0] - SURVEY_POINT_POI_NED_M[0]))
    assert bearing[-1] - bearing[0] == pytest.approx(2 * math.pi, abs=1e-3)
