"""Waypoints (issue 23): pass-throughs, stops with a dwell, gates; at element joints.

Real IPOPT solves on the point mass, meshes pinned where the test is not about the
refinement. The optimality witness: for pass-through waypoints on the point mass with
per-axis limits (|v_i| <= 3 m/s, |a_i| <= 1 m/s^2, |j_i| <= 1 m/s^3: ruckig's own limit
model), t_f within 0.5 % of ruckig's time-optimal legs between the waypoints, with the
velocity and acceleration at each waypoint chosen by a small outer optimisation
(scipy's Nelder-Mead, then Powell, from the plan's own waypoint states and from rest).
The reference is computed otherwise: ruckig solves each leg in closed form; the NLP
only proposes one of the outer optimisation's two starts.
"""

import json
import re
from dataclasses import replace

import numpy as np
import pytest
from ruckig import InputParameter, Result, Ruckig, RuckigError, Trajectory
from scipy.optimize import minimize

from mintraj.cli import main
from planner.kinematic_guess import leg_counts, leg_fractions, waypoint_joints
from planner.models.point_mass import PointMassModel
from planner.plan import load_plan
from planner.problem import Mesh, Method, PlanningInputError, Sphere, Waypoint, hover_to_hover
from planner.problem_file import problem_from_dict
from planner.roadmap import route
from planner.solve import refined_mesh, solve
from planner.transcription import Transcription, guess_profile
from planner.validate import validate_plan

pytestmark = [pytest.mark.offline, pytest.mark.slow(rank=15)]

V, A, J = 3.0, 1.0, 1.0
AXIS_STATES = {n: (-V, V) for n in ("vx", "vy", "vz")} | {n: (-A, A) for n in ("ax", "ay", "az")}
AXIS_CONTROLS = {n: (-J, J) for n in ("jx", "jy", "jz")}


def random_course(seed, count):
    """``count`` pass-through waypoints, each 6-17 m on from the last (12 m either way
    north and east, 3 m up or down), the goal as far again; per-axis limits."""
    rng = np.random.default_rng(seed)
    pts = [np.array([0.0, 0.0, -10.0])]
    while len(pts) < count + 2:
        step = rng.uniform(-1.0, 1.0, 3) * np.array([12.0, 12.0, 3.0])
        if np.linalg.norm(step) > 6.0:
            pts.append(pts[-1] + step)
    return hover_to_hover(PointMassModel(), tuple(pts[0]), tuple(pts[-1]),
                          state_bounds=AXIS_STATES, control_bounds=AXIS_CONTROLS,
                          waypoints=tuple(Waypoint(tuple(p)) for p in pts[1:-1]))


def ruckig_leg_s(p0, va0, p1, va1):
    """ruckig's time-optimal duration from (p0, v, a) to (p1, v, a) under the per-axis
    limits; inf where a state cannot be reached within them."""
    inp = InputParameter(3)
    inp.current_position, inp.target_position = list(p0), list(p1)
    inp.current_velocity, inp.current_acceleration = list(va0[:3]), list(va0[3:])
    inp.target_velocity, inp.target_acceleration = list(va1[:3]), list(va1[3:])
    inp.max_velocity, inp.max_acceleration, inp.max_jerk = [V] * 3, [A] * 3, [J] * 3
    traj = Trajectory(3)
    try:
        result = Ruckig(3).calculate(inp, traj)
    except RuckigError:
        return np.inf
    return traj.duration if result in (Result.Working, Result.Finished) else np.inf


def ruckig_reference_s(problem, starts):
    """The least total over the waypoints' (v, a) of ruckig's legs, from each start."""
    pts = ([problem.start_state[0:3]] + [np.asarray(w.position_ned_m) for w in problem.waypoints]
           + [problem.goal_state[0:3]])
    n = len(problem.waypoints)

    def total(z):
        z = z.reshape(n, 6)
        if np.any(np.abs(z[:, :3]) > V) or np.any(np.abs(z[:, 3:]) > A):
            return 1e6
        va = [np.zeros(6), *z, np.zeros(6)]
        t = sum(ruckig_leg_s(pts[k], va[k], pts[k + 1], va[k + 1]) for k in range(n + 1))
        return t if np.isfinite(t) else 1e6

    best = np.inf
    for z0 in starts:
        res = minimize(total, z0, method="Nelder-Mead",
                       options={"maxfev": 20000, "xatol": 1e-7, "fatol": 1e-9, "adaptive": True})
        res = minimize(total, res.x, method="Powell", options={"xtol": 1e-8, "ftol": 1e-10})
        best = min(best, float(res.fun))
    return best


def norm_limited(waypoints, goal=(20.0, 0.0, -10.0), **kwargs):
    """|V| 3, a 1, J 1 (on the speed, as paper-2's limits) from 10 m up at the origin."""
    return hover_to_hover(PointMassModel(), (0.0, 0.0, -10.0), goal, speed_max_m_s=V,
                          accel_max_m_s2=A, jerk_max_m_s3=J, state_bounds={},
                          control_bounds={}, waypoints=tuple(waypoints), **kwargs)


# ---- the mesh and the guess ---------------------------------------------------------

def test_the_guess_goes_through_every_waypoint_in_order_at_a_joint():
    problem = random_course(0, 3)
    prof = guess_profile(problem)
    legs = leg_counts(prof, 12)
    assert sum(legs) == 12 and min(legs) >= 1
    frac = leg_fractions(prof, legs)
    joint_s = np.concatenate([[0.0], np.cumsum(frac)]) * prof.duration_s
    for e, t in zip(waypoint_joints(legs), prof.waypoint_times_s, strict=True):
        assert joint_s[e] == pytest.approx(t, abs=1e-9)
    tr = Transcription(problem, Method(mesh=Mesh(12, 5)))
    times = tr.mm.node_fraction * tr.guess.tf_s
    nodes = [int(tr.mm.element_nodes[e][0]) for e in tr.waypoint_joints]
    assert np.all(np.diff(times[nodes]) > 0)
    for wp, node in zip(problem.waypoints, nodes, strict=True):
        assert np.allclose(tr.guess.states[0:3, node], wp.position_ned_m, atol=1e-6)


def test_a_refined_mesh_splits_inside_legs_and_keeps_a_joint_at_each_waypoint():
    problem = random_course(2, 2)
    plan = solve(problem, Method(mesh=Mesh(9, 5), exchange_rounds=0))
    mesh, fractions = refined_mesh(problem, plan)
    assert sum(mesh.legs) == mesh.segments > 9
    joint_t = np.concatenate([[0.0], np.cumsum(fractions)]) * plan.tf_s
    for w, e in zip(plan.waypoints, waypoint_joints(mesh.legs), strict=True):
        assert joint_t[e] == pytest.approx(w.time_s, rel=1e-9)


# ---- the optimality witness ---------------------------------------------------------

@pytest.mark.parametrize("seed, count", [(0, 2), (1, 3), (2, 2)])
def test_random_pass_through_courses_are_within_half_a_percent_of_ruckig(seed, count):
    problem = random_course(seed, count)
    plan = solve(problem, Method(mesh=Mesh(5 * (count + 1), 5)))
    plan = plan.replace(validation=validate_plan(plan))
    verdict = plan.validation["verdict"]
    assert verdict["valid"], verdict["line"]  # dense <= 1 %, RK <= 5 cm, waypoints
    for item in plan.validation["waypoints"]:
        assert item["miss_m"] <= 0.01
    assert [w.index for w in plan.waypoints] == list(range(count))
    assert np.all(np.diff([0.0] + [w.time_s for w in plan.waypoints] + [plan.tf_s]) > 0)
    at_waypoints = [plan.states_at([w.time_s], ("vx", "vy", "vz", "ax", "ay", "az"))[0]
                    for w in plan.waypoints]
    reference = ruckig_reference_s(problem, [np.concatenate(at_waypoints),
                                             np.zeros(6 * count)])
    assert abs(plan.tf_s / reference - 1.0) <= 0.005, (plan.tf_s, reference)


# ---- stops, gates ---------------------------------------------------------------------

def test_a_stop_with_a_dwell_hovers_there_for_its_dwell():
    problem = norm_limited([Waypoint((10.0, 5.0, -10.0), "stop", dwell_s=2.0)])
    plan = solve(problem, Method(mesh=Mesh(8, 5)))
    plan = plan.replace(validation=validate_plan(plan))
    assert plan.validation["verdict"]["valid"], plan.validation["verdict"]["line"]
    (stop,) = plan.waypoints
    t = np.linspace(stop.time_s, stop.time_s + 2.0, 41)
    assert np.allclose(plan.position_ned_m(t), (10.0, 5.0, -10.0), atol=1e-6)
    assert np.max(np.abs(plan.position_ned_m(t, derivative=1))) < 1e-6
    # each rest-to-rest section no faster than its jerk-limited bound, plus the dwell
    assert plan.tf_s >= problem.kinematic_bound_s() - 1e-6
    assert plan.tf_s <= 1.02 * problem.kinematic_bound_s()
    assert plan.solver["dwell_s"] == 2.0


def test_a_gate_with_a_normal_is_crossed_within_its_radius_along_the_normal():
    gate = Waypoint((10.0, 4.0, -10.0), "gate", radius_m=0.75, normal_ned=(1.0, 0.0, 0.0))
    problem = norm_limited([gate])
    plan = solve(problem, Method(mesh=Mesh(8, 5)))
    plan = plan.replace(validation=validate_plan(plan))
    assert plan.validation["verdict"]["valid"], plan.validation["verdict"]["line"]
    (item,) = plan.validation["waypoints"]
    # planned through the inner half (GATE_PLAN_SHARE), the rest for the tracking error
    assert item["miss_m"] <= 0.5 * 0.75 + 1e-6 and item["plane_offset_m"] <= 1e-6
    assert item["normal_speed_m_s"] > 0.1 - 1e-6
    # the gate cuts the corner: shorter than through its centre
    through_centre = solve(norm_limited([Waypoint(gate.position_ned_m)]),
                           Method(mesh=Mesh(8, 5)))
    assert plan.tf_s < through_centre.tf_s


def test_the_self_refining_solve_keeps_the_waypoints_at_joints():
    problem = random_course(3, 1)
    plan = solve(problem, Method())
    plan = plan.replace(validation=validate_plan(plan))
    assert plan.validation["verdict"]["valid"], plan.validation["verdict"]["line"]
    assert len(plan.solver["refinement"]["meshes"]) >= 2
    (w,) = plan.waypoints
    assert plan.segments[w.joint - 1].t1_s == w.time_s
    assert np.allclose(plan.segments[w.joint].states[0, 0:3], w.position_ned_m, atol=1e-8)


# ---- files and the command line ----------------------------------------------------

WAYPOINT_TOML = """\
model = "point-mass"
name = "waypoints"
start_ned_m = [0.0, 0.0, -10.0]
goal_ned_m = [20.0, 0.0, -10.0]
speed_max_m_s = 3.0
accel_max_m_s2 = 1.0
jerk_max_m_s3 = 1.0

[[waypoints]]
kind = "stop"
position_ned_m = [6.0, 3.0, -10.0]
dwell_s = 1.0

[[waypoints]]
kind = "gate"
position_ned_m = [12.0, 3.0, -10.0]
radius_m = 0.5
normal_ned = [1.0, 0.0, 0.0]

[[waypoints]]
position_ned_m = [16.0, -1.0, -11.0]

[[obstacles]]
type = "sphere"
centre_ned_m = [3.0, -4.0, -10.0]
radius_m = 1.0

[method]
segments = 8
degree = 5
"""


def test_the_plan_file_lists_each_waypoint_with_its_time(tmp_path):
    out = tmp_path / "plan.json"
    (tmp_path / "wp.toml").write_text(WAYPOINT_TOML)
    assert main(["plan", "--problem", str(tmp_path / "wp.toml"), "--out", str(out),
                 "--quiet"]) == 0
    data = json.loads(out.read_text())
    kinds = [w["kind"] for w in data["waypoints"]]
    assert kinds == ["stop", "gate", "pass"]
    assert [w["index"] for w in data["waypoints"]] == [0, 1, 2]
    times = [w["time_s"] for w in data["waypoints"]]
    assert times[0] > 0 and times[0] + 1.0 < times[1] < times[2] < data["tf_s"]
    assert data["waypoints"][0]["position_ned_m"] == [6.0, 3.0, -10.0]
    assert data["problem"]["waypoints"][1]["radius_m"] == 0.5
    assert [w["kind"] for w in data["validation"]["waypoints"]] == kinds
    plan = load_plan(out)
    assert plan.waypoints[2].time_s == times[2]
    assert np.allclose(plan.position_ned_m([times[2]])[0], (16.0, -1.0, -11.0), atol=1e-6)


def _edit(text, old, new):
    assert old in text
    return text.replace(old, new, 1)


@pytest.mark.parametrize("edit, message", [
    (("centre_ned_m = [3.0, -4.0, -10.0]", "centre_ned_m = [12.0, 3.5, -10.0]"),
     "waypoints[1] (gate) at [12.0, 3.0, -10.0] lies inside sphere"),
    (("radius_m = 0.5", "radius_m = 0.0"), "waypoints[1] (gate): radius_m must be > 0 m"),
    (("radius_m = 0.5", "radius_m = -1.0"), "waypoints[1] (gate): radius_m must be > 0 m"),
    (("dwell_s = 1.0", "dwel_s = 1.0"), "waypoints[0]: unknown key(s) dwel_s"),
    (('kind = "gate"', 'kind = "hoop"'), "waypoints[1].kind: expected"),
    (("[[waypoints]]\nposition_ned_m", "[[waypoints]]\nradius_m = 1.0\nposition_ned_m"),
     "waypoints[2]: unknown key(s) radius_m"),
    (("segments = 8", "segments = 3"), "3 segments cannot put 3 waypoints"),
    (("position_ned_m = [16.0, -1.0, -11.0]", "position_ned_m = [12.0, 3.0, -10.0]"),
     "coincides with the point before it"),
])
def test_bad_waypoints_are_one_line_exit_2_and_no_plan(tmp_path, capsys, edit, message):
    (tmp_path / "bad.toml").write_text(_edit(WAYPOINT_TOML, *edit))
    out = tmp_path / "plan.json"
    assert main(["plan", "--problem", str(tmp_path / "bad.toml"), "--out", str(out),
                 "--quiet"]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1, err
    assert not out.exists()


def test_a_pinned_mesh_needs_an_element_per_leg():
    problem = norm_limited([Waypoint((5.0, 2.0, -10.0)), Waypoint((12.0, -2.0, -10.0))])
    with pytest.raises(PlanningInputError, match="at least 3 segments"):
        Transcription(problem, Method(mesh=Mesh(2, 5)))
    with pytest.raises(PlanningInputError, match="expected 3 legs"):
        Transcription(problem, Method(mesh=Mesh(4, 5, legs=(2, 2))))


def test_a_problem_file_waypoint_round_trips_through_the_problem():
    problem, method = problem_from_dict({
        "model": "point-mass", "start_ned_m": [0, 0, -10], "goal_ned_m": [0, 0, -10],
        "waypoints": [{"position_ned_m": [5, 0, -10]},
                      {"kind": "gate", "position_ned_m": [5, 5, -10], "radius_m": 1.0}]})
    assert [w.kind for w in problem.waypoints] == ["pass", "gate"]  # a circuit: start = goal
    assert problem.to_dict()["waypoints"][1] == {"kind": "gate", "position_ned_m": [5, 5, -10],
                                                "radius_m": 1.0}
    assert method.mesh is None
    found = route(problem)
    assert len(found.waypoint_s_m) == 2 and found.length_m >= 15.0


def test_a_waypoint_inside_an_obstacle_margin_is_refused():
    with pytest.raises(PlanningInputError, match="clearance margin"):
        norm_limited([Waypoint((10.0, 0.0, -10.0))],
                     obstacles=(Sphere((10.0, 1.2, -10.0), 0.5),), clearance_m=1.0)


def test_a_problem_file_gives_each_leg_its_elements():
    base = {"model": "point-mass", "start_ned_m": [0, 0, -10], "goal_ned_m": [20, 0, -10],
            "speed_max_m_s": 3.0, "accel_max_m_s2": 1.0, "jerk_max_m_s3": 1.0,
            "waypoints": [{"position_ned_m": [6.0, 3.0, -10.0]}]}
    problem, method = problem_from_dict(base | {"method": {"legs": [2, 4]}})
    assert method.mesh == Mesh(6, 5, legs=(2, 4))
    plan = solve(problem, replace(method, moving_mesh=False))
    (w,) = plan.waypoints
    assert w.joint == 2 and len(plan.segments) == 6
    for bad, message in (({"legs": [2, 2, 2]}, "3 legs for 1 waypoints; expected 2"),
                         ({"legs": [2, 2], "segments": 5}, r"mesh legs \[2, 2\]"),
                         ({"legs": "2,4"}, "method.legs: expected a list of integers")):
        with pytest.raises(PlanningInputError, match=message):
            problem_from_dict(base | {"method": bad})


HEADED_TOML = """\
model = "quadrotor"
name = "yaw-at-a-waypoint"
start_ned_m = [0.0, 0.0, -5.0]
goal_ned_m = [8.0, 0.0, -5.0]
speed_max_m_s = 3.0

[[waypoints]]
position_ned_m = [4.0, 2.0, -5.0]
yaw_rad = 1.5708

[method]
segments = 4
degree = 8
"""


def test_a_waypoint_s_heading_is_flown_there_and_checked(tmp_path):
    # the quadrotor turns its nose east at the waypoint and back north at the goal:
    # valid (4 x 8, 4.053 s, RK 1.4 cm, 12 s on 2026-12-25), heading at the waypoint's
    # time the given one, and the verdict names a heading that is not
    (tmp_path / "headed.toml").write_text(HEADED_TOML)
    out = tmp_path / "plan.json"
    assert main(["plan", "--problem", str(tmp_path / "headed.toml"), "--out", str(out),
                 "--quiet"]) == 0
    plan = load_plan(out)
    t_w = plan.waypoints[0].time_s
    assert 0.0 < t_w < plan.tf_s
    assert plan.states_at(t_w, ("psi",))[0, 0] == pytest.approx(1.5708, abs=1e-6)
    assert plan.states_at(plan.tf_s, ("psi",))[0, 0] == pytest.approx(0.0, abs=1e-6)
    v = plan.validation
    assert v["verdict"]["valid"], v["verdict"]["line"]
    assert v["waypoints"][0]["yaw_error_rad"] < 1e-6
    assert plan.problem["waypoints"][0]["yaw_rad"] == 1.5708
    # the same plan judged against a heading it does not fly there
    moved = json.loads(out.read_text())
    moved["problem"]["waypoints"][0]["yaw_rad"] = 1.0
    (tmp_path / "moved.json").write_text(json.dumps(moved))
    verdict = validate_plan(load_plan(tmp_path / "moved.json"))["verdict"]
    assert "waypoints" in verdict["failed"], verdict["line"]


@pytest.mark.parametrize("data, message", [
    ({"model": "point-mass", "waypoints": [{"position_ned_m": [4, 2, -5], "yaw_rad": 1.0}]},
     "waypoints[0].yaw_rad: model point-mass cannot turn"),
    ({"point_at_ned_m": [4, 8, -5],
      "waypoints": [{"position_ned_m": [4, 2, -5], "yaw_rad": 1.0}]},
     "point_at_ned_m sets every heading"),
    ({"waypoints": [{"position_ned_m": [4, 2, -5], "yaw_rad": "east"}]},
     "waypoints[0].yaw_rad: expected a number"),
])
def test_a_waypoint_heading_that_cannot_be_planned_is_a_clear_error(data, message):
    base = {"model": "quadrotor", "start_ned_m": [0, 0, -5], "goal_ned_m": [8, 0, -5]}
    with pytest.raises(PlanningInputError, match=re.escape(message)):
        problem_from_dict(base | data)


def test_a_stop_hovers_at_its_own_heading_and_round_trips():
    problem, _ = problem_from_dict({
        "model": "quadrotor", "start_ned_m": [0, 0, -5], "goal_ned_m": [8, 0, -5],
        "waypoints": [{"kind": "stop", "position_ned_m": [4, 2, -5], "yaw_rad": -0.5}]})
    wp = problem.waypoints[0]
    assert wp.yaw_rad == -0.5 and "yaw -0.5 rad" in wp.describe()
    assert problem.to_dict()["waypoints"][0]["yaw_rad"] == -0.5
    tr = Transcription(problem, Method(mesh=Mesh(4, 5)))
    psi = problem.model.state_names.index("psi")
    node = int(tr.mm.element_nodes[tr.waypoint_joints[0]][0])
    lo, hi = (tr.layout.unscaled("states", tr.layout.unpack(b)["states"])[psi, node]
              for b in (tr.lbw, tr.ubw))
    assert lo == pytest.approx(-0.5) and hi == pytest.approx(-0.5)
