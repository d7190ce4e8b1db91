"""Obstacle fields (issue 23): boxes, the roadmap guess and its homotopy, a field of 20.

Real IPOPT solves on the point mass (|V| 3 m/s, a 1 m/s^2, J 1 m/s^3), meshes pinned
so that each solve stays well under a minute; the command line through a subprocess.
"""

import itertools
import json
import math
import subprocess
import sys

import casadi as ca
import numpy as np
import pytest

from planner import kinematics
from planner.models.point_mass import PointMassModel
from planner.plan import load_plan
from planner.problem import (
    BOX_ROUNDING_M,
    OBSTACLE_PAD_M,
    Box,
    Mesh,
    Method,
    PlanningInputError,
    Sphere,
    VerticalCylinder,
    hover_to_hover,
    obstacle_from_dict,
)
from planner.problem_file import problem_from_dict
from planner.roadmap import passing_sides, route
from planner.solve import solve
from planner.validate import validate_plan
from tests.conftest import ROOT, SUBPROCESS_ENV

pytestmark = [pytest.mark.offline, pytest.mark.slow(rank=11)]

V, A, J = 3.0, 1.0, 1.0
START, GOAL = (0.0, 0.0, -10.0), (40.0, 0.0, -10.0)
MARGIN = 0.5


def hop(obstacles, goal=GOAL, **kwargs):
    return hover_to_hover(PointMassModel(), START, goal, speed_max_m_s=V, accel_max_m_s2=A,
                          jerk_max_m_s3=J, state_bounds={}, control_bounds={},
                          obstacles=tuple(obstacles), clearance_m=MARGIN, **kwargs)


def field(seed=0, count=20):
    """``count`` obstacles in turn a sphere, a vertical cylinder and a box (a building on
    the ground, 6-20 m tall: some under the 10 m flight level), scattered 7 m either side
    of the 40 m line north, none within its reach + margin + 2 m of either end."""
    rng = np.random.default_rng(seed)
    p0, p1 = np.array(START), np.array(GOAL)
    out = []
    while len(out) < count:
        c = p0 + rng.uniform(0.15, 0.85) * (p1 - p0)
        c[1] += rng.uniform(-7.0, 7.0)
        kind = len(out) % 3
        if kind == 0:
            r = rng.uniform(0.6, 1.8)
            c[2] += rng.uniform(-2.0, 2.0)
            ob, reach = Sphere((c[0], c[1], c[2]), r), r
        elif kind == 1:
            r = rng.uniform(0.4, 1.2)
            ob, reach = VerticalCylinder((c[0], c[1]), r), r
        else:
            size = (rng.uniform(1.0, 3.0), rng.uniform(1.0, 3.0), rng.uniform(6.0, 20.0))
            ob = Box((c[0], c[1], -size[2] / 2), size)
            reach = math.hypot(size[0], size[1]) / 2
        if min(np.linalg.norm(c[:2] - e[:2]) for e in (p0, p1)) >= reach + MARGIN + 2.0:
            out.append(ob)
    return out


def dense_positions(plan, per_interval=20):
    """The plan's positions at ``per_interval`` points in every node interval."""
    t = plan.node_times_s()
    s = np.linspace(0.0, 1.0, per_interval + 1)[:-1]
    times = np.concatenate([(t[:-1, None] + s[None, :] * np.diff(t)[:, None]).ravel(), t[-1:]])
    return plan.position_ned_m(times)


# ---- the box: exact distance, and the smooth row the NLP holds ------------------------

BOX = Box((10.0, 2.0, -5.0), (4.0, 2.0, 10.0))


def test_the_box_distance_is_exact_outside_at_faces_edges_and_corners_and_inside():
    p = np.array([[13.0, 2.0, -5.0],      # 1 m beyond the north face
                  [13.0, 4.0, -5.0],      # 1 m past the north-east edge on both axes
                  [13.0, 4.0, -11.0],     # 1 m past the top north-east corner on all three
                  [10.5, 2.5, -5.0]])     # inside, 0.5 m from the east face
    assert BOX.distance_m(p) == pytest.approx([1.0, math.sqrt(2), math.sqrt(3), -0.5])
    assert BOX.min_ned_m.tolist() == [8.0, 1.0, -10.0] and BOX.max_ned_m.tolist() == [12, 3, 0]


def test_the_box_row_is_positive_only_outside_the_grown_box_within_its_rounding():
    rng = np.random.default_rng(1)
    p = np.column_stack([rng.uniform(5, 15, 20000), rng.uniform(-3, 7, 20000),
                         rng.uniform(-13, 3, 20000)])
    row = BOX.clearance_row(p.T, 0.5, OBSTACLE_PAD_M)
    d = BOX.distance_m(p)
    outside = row >= 0
    # conservative: every point the row admits clears the margin and the pad...
    assert np.all(d[outside] >= 0.5 + OBSTACLE_PAD_M - 1e-12)
    # ...and it keeps out the sharp box grown by them (more than the exact distance
    # does at its edges and corners) and its rounding, no more: every point farther
    # than that from the box along some axis is admitted
    axis_gap = np.max(np.abs(p - BOX.centre_ned_m) - BOX.half_m, axis=1)
    assert np.all(outside[axis_gap >= 0.5 + OBSTACLE_PAD_M + BOX_ROUNDING_M + 1e-9])
    assert not np.any(outside[axis_gap < 0.5 + OBSTACLE_PAD_M])
    # at a face the zero is BOX_ROUNDING_M out (the other five faces add ~nothing)
    face = np.array([[12.0 + 0.5 + OBSTACLE_PAD_M + BOX_ROUNDING_M], [2.0], [-5.0]])
    assert float(BOX.clearance_row(face, 0.5, OBSTACLE_PAD_M)[0]) == pytest.approx(0, abs=1e-9)
    # CasADi's row (what IPOPT differentiates) is the same function, finite far away
    x = ca.SX.sym("x", 3)
    f = ca.Function("row", [x], [BOX.clearance_row([x[0], x[1], x[2]], 0.5, OBSTACLE_PAD_M)])
    for q in (p[0], p[1], np.array([1e4, -1e4, 3e3])):
        assert float(f(q)) == pytest.approx(float(BOX.clearance_row(q, 0.5, OBSTACLE_PAD_M)))
    grad = ca.Function("g", [x], [ca.gradient(f(x), x)])
    assert np.all(np.isfinite(np.asarray(grad([1e4, -1e4, 3e3]))))


def test_a_box_is_read_from_centre_and_size_or_from_its_corners_and_written_back():
    base = {"model": "point-mass", "start_ned_m": list(START), "goal_ned_m": list(GOAL)}
    a, _ = problem_from_dict({**base, "obstacles": [
        {"type": "box", "centre_ned_m": [10.0, 2.0, -5.0], "size_ned_m": [4.0, 2.0, 10.0]}]})
    b, _ = problem_from_dict({**base, "obstacles": [
        {"type": "box", "min_ned_m": [8.0, 1.0, -10.0], "max_ned_m": [12.0, 3.0, 0.0],
         "clearance_m": 0.25}]})
    assert a.obstacles[0] == BOX and b.obstacles[0] == Box(BOX.centre_ned_m, BOX.size_ned_m, 0.25)
    written = b.to_dict()["obstacles"][0]
    assert written == {"type": "box", "centre_ned_m": [10.0, 2.0, -5.0],
                       "size_ned_m": [4.0, 2.0, 10.0], "clearance_m": 0.25}
    assert obstacle_from_dict(written) == b.obstacles[0]


# ---- the roadmap -------------------------------------------------------------------------

def _polyline_points(path, per_m=20):
    out = [path[:1]]
    for a, b in itertools.pairwise(path):
        n = max(2, int(np.linalg.norm(b - a) * per_m))
        out.append(a + np.linspace(0, 1, n)[1:, None] * (b - a))
    return np.vstack(out)


@pytest.mark.parametrize("seed", range(6))
def test_the_roadmap_path_through_a_field_of_20_clears_every_margin(seed):
    problem = hop(field(seed))
    blocking = [ob for ob in problem.obstacles
                if np.min(ob.distance_m(_polyline_points(np.array([START, GOAL])))) < MARGIN]
    assert blocking  # the straight line is no guess here
    found = route(problem)
    assert found.method == "visibility roadmap" and found.smooth
    points = _polyline_points(found.path_ned_m)
    for ob in problem.obstacles:
        assert np.min(ob.distance_m(points)) >= MARGIN + 0.1, ob.describe()
    assert found.path_ned_m[0].tolist() == list(START)
    assert found.path_ned_m[-1].tolist() == list(GOAL)
    assert 40.0 < found.length_m < 1.1 * 40.0
    assert len(found.sides) == 20 and set(found.sides) <= {"left", "right", "over", "under"}
    assert route(problem) is found  # once per problem


def test_the_roadmap_goes_over_a_long_low_wall_and_round_a_tall_narrow_building():
    wall = Box((20.0, 0.0, -4.5), (2.0, 40.0, 11.0))     # up to 10.5 m, 40 m wide
    found = route(hop([wall]))
    assert found.sides == ("over",) and found.length_m < 41.0
    assert np.min(found.path_ned_m[:, 2]) < -10.0 - MARGIN  # above its top and the margin
    tower = Box((20.0, 0.5, -15.0), (3.0, 3.0, 30.0))  # 30 m tall, east of the line
    found = route(hop([tower]))
    assert found.sides == ("left",) and np.all(np.abs(found.path_ned_m[:, 2] + 10) < 1e-9)


def test_the_sides_of_a_path_are_the_sides_the_vehicle_passes():
    north = np.array([[0.0, 0.0, -10.0], [40.0, 0.0, -10.0]])
    obstacles = [VerticalCylinder((10.0, 3.0), 1.0),          # east: on the vehicle's right
                 VerticalCylinder((20.0, -3.0), 1.0),         # west
                 Sphere((30.0, 0.0, -2.0), 1.0),              # below the path
                 Box((35.0, 0.0, -20.0), (2.0, 2.0, 2.0))]    # above it
    assert passing_sides(north, obstacles) == ("left", "right", "over", "under")
    assert passing_sides(north[::-1], obstacles) == ("right", "left", "over", "under")


# ---- solves ------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def field_plan():
    problem = hop(field(0))
    return problem, solve(problem, Method(mesh=Mesh(10, 5), moving_mesh=False))


def test_a_field_of_20_mixed_obstacles_solves_and_clears_every_margin_between_nodes(
        field_plan):
    problem, plan = field_plan
    v = validate_plan(plan)
    assert v["verdict"]["valid"], v["verdict"]["line"]
    points = dense_positions(plan, 20)  # 20 points per node interval
    for k, ob in enumerate(problem.obstacles):
        assert np.min(ob.distance_m(points)) >= MARGIN - 0.005, ob.describe()
        assert v["clearances"][k]["clearance_m"] >= MARGIN - 0.005
    # round the field, but no faster than the straight line allows
    assert plan.tf_s >= kinematics.rest_to_rest_time_s(40.0, V, A, J)
    assert plan.tf_s <= 1.02 * kinematics.rest_to_rest_time_s(40.0, V, A, J)


def test_the_plan_file_says_which_homotopy_the_guess_took_and_the_plan_kept(field_plan):
    problem, plan = field_plan
    method = plan.problem["method"]
    assert method["path_sides"] == list(route(problem).sides)
    assert method["guess_route"]["method"] == "visibility roadmap"
    assert method["guess_route"]["roadmap_nodes"] > 100
    sides = [c["side"] for c in validate_plan(plan)["clearances"]]
    # IPOPT stayed on the guess's side of each obstacle: never left for right or over
    # for under; round a ball, where every path is homotopic, a path above its side
    # may read left one time and over the next (obstacle 6 here)
    opposite = {("left", "right"), ("right", "left"), ("over", "under"), ("under", "over")}
    for ob, guessed, planned in zip(problem.obstacles, method["path_sides"], sides,
                                    strict=True):
        assert (guessed, planned) not in opposite, ob.describe()
        assert guessed == planned or isinstance(ob, Sphere), ob.describe()
    assert sum(a == b for a, b in zip(method["path_sides"], sides, strict=True)) >= 19


# ---- the command line --------------------------------------------------------------------

BOX_TOML = """
model = "point-mass"
start_ned_m = [0.0, 0.0, -10.0]
goal_ned_m = [24.0, 0.0, -10.0]
speed_max_m_s = 3.0
accel_max_m_s2 = 1.0
jerk_max_m_s3 = 1.0

[[obstacles]]                 # a building on the line, 30 m tall
type = "box"
min_ned_m = [10.0, -2.5, -30.0]
max_ned_m = [14.0, 3.5, 0.0]

[method]
segments = 8
degree = 5
moving_mesh = false
"""


def mintraj(*args, cwd):
    return subprocess.run([sys.executable, "-m", "mintraj", *args], cwd=cwd,
                          env={**SUBPROCESS_ENV, "PYTHONPATH": str(ROOT)}, capture_output=True,
                          text=True, timeout=600)


def test_mintraj_plans_round_a_box_on_the_line(tmp_path):
    (tmp_path / "box.toml").write_text(BOX_TOML)
    done = mintraj("plan", "--problem", "box.toml", "--out", "plan.json", "--quiet",
                   cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    plan = json.loads((tmp_path / "plan.json").read_text())
    (clear,) = plan["validation"]["clearances"]
    assert clear["margin_m"] == 1.0 and clear["clearance_m"] >= 1.0 - 0.005
    assert plan["validation"]["verdict"]["valid"]
    # the box reaches further east of the line than west: round it to the west, on its
    # left as the vehicle flies north, and the plan kept that side
    assert plan["problem"]["method"]["path_sides"] == ["left"] and clear["side"] == "left"
    assert "passed on its left" in done.stdout
    p = dense_positions(load_plan(tmp_path / "plan.json"))
    beside = (p[:, 0] > 10.0) & (p[:, 0] < 14.0)
    assert beside.any() and np.all(p[beside, 1] <= -2.5 - 1.0 + 0.005)
    assert np.min(Box((12.0, 0.5, -15.0), (4.0, 6.0, 30.0)).distance_m(p)) >= 1.0 - 0.005


def _edit(old, new):
    assert old in BOX_TOML
    return BOX_TOML.replace(old, new, 1)


BAD_FIELDS = {
    "start_in_box": (_edit("min_ned_m = [10.0, -2.5, -30.0]", "min_ned_m = [-1.0, -2.5, -30.0]"),
                     "the start position lies inside box"),
    "goal_in_margin": (_edit("[method]", '[[obstacles]]\ntype = "sphere"\n'
                             "centre_ned_m = [24.0, 1.5, -10.0]\nradius_m = 1.0\n\n[method]"),
                       "the goal position lies inside sphere"),
    "goal_in_cylinder_margin": (_edit("[method]", '[[obstacles]]\ntype = "vertical-cylinder"\n'
                                      "centre_ne_m = [25.0, 0.0]\nradius_m = 0.5\n"
                                      "clearance_m = 0.6\n\n[method]"),
                                "or its 0.6 m clearance margin"),
    "box_radius": (_edit("max_ned_m", "radius_m = 2.0\nmax_ned_m"),
                   "obstacles[0]: unknown key(s) radius_m"),
    "box_both_forms": (_edit("max_ned_m", "size_ned_m = [1.0, 1.0, 1.0]\nmax_ned_m"),
                       "expected centre_ned_m and size_ned_m, or min_ned_m and max_ned_m"),
    "box_inside_out": (_edit("max_ned_m = [14.0, 3.5, 0.0]", "max_ned_m = [14.0, -3.5, 0.0]"),
                       "every edge must be > 0 m"),
    "box_misspelt": (_edit("min_ned_m", "mn_ned_m"), "obstacles[0]: unknown key(s) mn_ned_m"),
    "unknown_type": (_edit('type = "box"', 'type = "cone"'),
                     'expected "sphere", "vertical-cylinder" or "box"'),
    "sphere_with_box_key": (_edit("[method]", '[[obstacles]]\ntype = "sphere"\n'
                                  "centre_ned_m = [5.0, 5.0, -10.0]\nradius_m = 1.0\n"
                                  "size_ned_m = [1.0, 1.0, 1.0]\n\n[method]"),
                            "obstacles[1]: unknown key(s) size_ned_m"),
}


@pytest.mark.parametrize("case", sorted(BAD_FIELDS))
def test_bad_obstacles_are_one_line_exit_2_and_no_plan_file(tmp_path, case):
    text, said = BAD_FIELDS[case]
    (tmp_path / "bad.toml").write_text(text)
    done = mintraj("plan", "--problem", "bad.toml", "--out", "plan.json", cwd=tmp_path)
    assert done.returncode == 2, done.stderr
    assert said in done.stderr and done.stderr.count("\n") == 1, done.stderr
    assert not (tmp_path / "plan.json").exists()


def test_a_start_inside_an_obstacle_is_refused_by_the_python_api_too():
    with pytest.raises(PlanningInputError, match="start position lies inside box"):
        hop([Box((0.0, 0.0, -10.0), (1.0, 1.0, 1.0))])
