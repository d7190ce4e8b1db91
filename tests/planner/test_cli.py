"""`mintraj plan` / `mintraj validate` through the real dispatcher, on small problems."""

import json

import pytest

from mintraj.cli import main

pytestmark = [pytest.mark.offline, pytest.mark.slow(rank=6)]

POINT_MASS_TOML = """
model = "point-mass"
name = "hop"
start_ned_m = [0.0, 0.0, -5.0]
goal_ned_m = [20.0, 0.0, -5.0]
speed_max_m_s = 3.0
accel_max_m_s2 = 1.0
jerk_max_m_s3 = 1.0

[[obstacles]]
type = "sphere"
centre_ned_m = [10.0, 0.3, -5.0]
radius_m = 1.0

[method]
# 89 iterations to 10.806 s (17 s); on 8 segments 200 to 10.690 s (34 s), and with
# moving joints 787 to 10.781 s
segments = 6
degree = 5
moving_mesh = false
"""


def test_plan_from_a_problem_file_and_validate_json_equals_the_stored_validation(
        tmp_path, capsys):
    problem = tmp_path / "hop.toml"
    problem.write_text(POINT_MASS_TOML)
    out = tmp_path / "plan.json"
    assert main(["plan", "--problem", str(problem), "--quiet", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "t_f =" in printed and "RK" in printed and "dense check" in printed
    stored = json.loads(out.read_text())
    assert stored["format"] == "mintraj-plan/1" and stored["solver"]["success"] is True
    assert main(["validate", str(out), "--json"]) == 0
    printed = json.loads(capsys.readouterr().out)
    assert printed == stored["validation"]
    assert set(printed) >= {"rk_max_position_deviation_m", "dense_excess"}
    assert printed["dense_excess"]["obstacle_0"] < 0.01  # the 1 % dense figure


@pytest.mark.parametrize("argv_tail, message", [
    (["--example", "paper-9"], "unknown example"),
    (["--problem", "{dir}/missing.toml"], "cannot read problem file"),
    (["--problem", "{dir}/bad.toml"], "not valid TOML"),
    (["--problem", "{dir}/contradicting.toml"], "outside its bound"),
    (["--problem", "{dir}/unknown_key.toml"], "unknown key"),
    (["--problem", "{dir}/c1_not_a_list.toml"], "method.c1_states: expected a list"),
    (["--problem", "{dir}/c1_unknown.toml"], "c1_states: theta not a state"),
    (["--problem", "{dir}/hop.toml", "--degrees", "7,x,7"], "comma-separated degrees or KxD"),
    (["--problem", "{dir}/hop.toml", "--degrees", "7,0x5,7"], "comma-separated degrees or KxD"),
    (["--problem", "{dir}/hop.toml", "--degrees", "7,x5,7"], "comma-separated degrees or KxD"),
    (["--problem", "{dir}/hop.toml", "--max-iterations", "0"],
     "--max-iterations: max_iterations must be >= 1"),
    (["--problem", "{dir}/lifted_not_a_bool.toml"],
     "method.end_jerk_lifted: expected true or false"),
    (["--problem", "{dir}/hop.toml", "--degrees", "7,1,7"], "must be >= 2"),
    (["--problem", "{dir}/hop.toml", "--degrees", "7,7", "--segments", "2"],
     "--degrees gives the whole mesh"),
    (["--problem", "{dir}/hop.toml", "--dense-points", "-1"],
     "--dense-points: dense_points must be >= 0"),
    (["--problem", "{dir}/degrees_not_a_list.toml"], "method.degrees: expected a list"),
    (["--problem", "{dir}/degrees_and_segments.toml"], "not both"),
    (["--problem", "{dir}/segments_not_a_number.toml"], "method.segments: expected a number"),
    (["--problem", "{dir}/moving_not_a_bool.toml"], "method.moving_mesh: expected true or false"),
    (["--problem", "{dir}/hop.toml", "--c1-controls"], "c1_controls needs continuous controls"),
    (["--problem", "{dir}/c1_controls_not_a_bool.toml"],
     "method.c1_controls: expected true or false"),
    (["--problem", "{dir}/node_rows_not_a_bool.toml"],
     "method.node_speed_rows: expected true or false"),
    (["--problem", "{dir}/hop.toml", "--segments", "0"], "--segments must be a positive"),
    (["--problem", "{dir}/hop.toml", "--degree", "0"], "--degree must be a positive"),
    (["--problem", "{dir}/hop.toml", "--nodes", "-3"], "--nodes must be a positive"),
    (["--problem", "{dir}/hop.toml", "--max-meshes", "0"], "--max-meshes: max_meshes must be >= 1"),
    (["--problem", "{dir}/hop.toml", "--exchange-rounds", "-1"],
     "--exchange-rounds: exchange_rounds must be >= 0"),
    (["--problem", "{dir}/hop.toml", "--tf-tolerance", "0"], "--tf-tolerance must be > 0"),
    (["--problem", "{dir}/hop.toml", "--kink-weight", "-1"],
     "--kink-weight: kink_weight must be >= 0"),
    (["--problem", "{dir}/hop.toml", "--max-wall-time-s", "0"],
     "--max-wall-time-s: max_wall_time_s must be > 0"),
    (["--problem", "{dir}/obstacle_key.toml"], "obstacles[0]: unknown key(s) centre"),
    (["--problem", "{dir}/negative_margin.toml"], "clearance_m must be >= 0"),
    (["--problem", "{dir}/start_in_margin.toml"], "clearance margin"),
    (["--problem", "{dir}/hop.toml", "--example-mesh"], "--example-mesh needs --example"),
    (["--example", "gates-4", "--example-mesh", "--segments", "4"],
     "--example-mesh pins the example's mesh"),
])
def test_bad_input_is_one_line_exit_2_and_no_plan(tmp_path, capsys, argv_tail, message):
    (tmp_path / "bad.toml").write_text("model = [")
    (tmp_path / "contradicting.toml").write_text(POINT_MASS_TOML.replace(
        "[[obstacles]]", "[state_bounds]\npz = [-1.0, 0.0]\n\n[[obstacles]]", 1))
    (tmp_path / "unknown_key.toml").write_text(POINT_MASS_TOML.replace("name =", "nmae ="))
    (tmp_path / "c1_not_a_list.toml").write_text(POINT_MASS_TOML + 'c1_states = "px"\n')
    (tmp_path / "c1_unknown.toml").write_text(POINT_MASS_TOML + 'c1_states = ["theta"]\n')
    (tmp_path / "hop.toml").write_text(POINT_MASS_TOML)
    (tmp_path / "degrees_not_a_list.toml").write_text(
        POINT_MASS_TOML.replace("segments = 6\ndegree = 5", 'degrees = "7,5,7"'))
    (tmp_path / "degrees_and_segments.toml").write_text(POINT_MASS_TOML + "degrees = [7, 5]\n")
    (tmp_path / "segments_not_a_number.toml").write_text(
        POINT_MASS_TOML.replace("segments = 6", 'segments = "6"'))
    (tmp_path / "lifted_not_a_bool.toml").write_text(POINT_MASS_TOML + 'end_jerk_lifted = 1\n')
    (tmp_path / "c1_controls_not_a_bool.toml").write_text(POINT_MASS_TOML + "c1_controls = 1\n")
    (tmp_path / "node_rows_not_a_bool.toml").write_text(
        POINT_MASS_TOML + 'node_speed_rows = "yes"\n')
    (tmp_path / "obstacle_key.toml").write_text(POINT_MASS_TOML.replace("centre_ned_m", "centre"))
    (tmp_path / "negative_margin.toml").write_text(POINT_MASS_TOML.replace(
        "radius_m = 1.0", "radius_m = 1.0\nclearance_m = -0.5"))
    (tmp_path / "start_in_margin.toml").write_text(POINT_MASS_TOML.replace(
        "radius_m = 1.0", "radius_m = 1.0\nclearance_m = 12.0"))
    (tmp_path / "moving_not_a_bool.toml").write_text(
        POINT_MASS_TOML.replace("moving_mesh = false", 'moving_mesh = "no"'))
    out = tmp_path / "plan.json"
    argv = ["plan", *[a.format(dir=tmp_path) for a in argv_tail], "--quiet", "--out", str(out)]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1
    assert not out.exists()


@pytest.mark.parametrize("edit, said", [
    # two iterations cannot converge
    (("[method]", "[method]\nmax_iterations = 2"), ("did not converge",)),
    # 20 m under |V| <= 3 m/s cannot be flown within tf_max_s = 3 s: infeasible, and the
    # line names the row that conflicts
    (('name = "hop"', 'name = "hop"\ntf_max_s = 3.0'), ("infeasible", "t_f <= tf_max_s")),
])
def test_a_solve_without_a_plan_exits_3_says_why_and_writes_nothing(tmp_path, capsys, edit,
                                                                    said):
    problem = tmp_path / "hop.toml"
    problem.write_text(POINT_MASS_TOML.replace(*edit))
    out = tmp_path / "plan.json"
    assert main(["plan", "--problem", str(problem), "--quiet", "--out", str(out)]) == 3
    err = capsys.readouterr().err
    assert all(s in err for s in said) and err.count("\n") == 1, err
    assert not out.exists()


def test_validate_rejects_a_file_that_is_not_a_plan(tmp_path, capsys):
    bad = tmp_path / "p.json"
    bad.write_text("{}")
    assert main(["validate", str(bad)]) == 2
    assert "format" in capsys.readouterr().err


def test_degrees_take_k_x_d_for_k_elements_of_degree_d():
    from planner.cli import hp_mesh_arg

    assert hp_mesh_arg("8,3x5,8").degrees == (8, 5, 5, 5, 8)
    assert hp_mesh_arg("2x12, 10x5 ,2x12").node_count == 4 * 12 + 10 * 5 + 1


def test_an_invalid_plan_exits_4_and_is_written_only_when_accepted(tmp_path, capsys):
    # the same hop held to a dense tolerance no plan meets between its nodes (1e-9 of
    # a bound) and with no exchange rounds: solved, judged invalid, exit 4
    problem = tmp_path / "hop.toml"
    problem.write_text(POINT_MASS_TOML)
    out = tmp_path / "plan.json"
    strict = ["--dense-tolerance", "1e-9", "--exchange-rounds", "0", "--quiet"]
    assert main(["plan", "--problem", str(problem), *strict, "--out", str(out)]) == 4
    printed = capsys.readouterr().out
    assert "INVALID (dense" in printed and "no plan written" in printed
    assert not out.exists() and not list(tmp_path.glob(".*partial"))
    assert main(["plan", "--problem", str(problem), *strict, "--accept-invalid",
                 "--out", str(out)]) == 4
    stored = json.loads(out.read_text())
    assert stored["validation"]["accepted_invalid"] is True
    assert stored["validation"]["verdict"]["valid"] is False
    assert "dense" in stored["validation"]["verdict"]["failed"]
    capsys.readouterr()
    assert main(["validate", str(out)]) == 4  # judged by the tolerances it was solved to
    assert "INVALID (dense" in capsys.readouterr().out


def test_a_slow_feasible_problem_solves_past_the_guess(tmp_path):
    # The guess flies at the kinematic limits it knows (here none: about 1.8 m/s^2);
    # the north acceleration state is held to 0.02 m/s^2, so t_f is ~7x the guess's.
    # t_f used to be capped at 4x the guess, and this reported infeasible.
    problem = tmp_path / "slow.toml"
    problem.write_text("""
model = "point-mass"
start_ned_m = [0.0, 0.0, -5.0]
goal_ned_m = [4.0, 0.0, -5.0]
[state_bounds]
ax = [-0.02, 0.02]
[control_bounds]
jx = [-1.0, 1.0]
jy = [-1.0, 1.0]
jz = [-1.0, 1.0]
[method]
segments = 6
degree = 5
""")
    out = tmp_path / "plan.json"
    assert main(["plan", "--problem", str(problem), "--quiet", "--out", str(out)]) == 0
    plan = json.loads(out.read_text())
    tf = plan["solver"]["tf_s"]
    # no faster than bang-bang in ax (28.3 s; a jump the 6 x 5 mesh's polynomials can
    # only approach: 30.26 s measured)
    assert 2 * (4.0 / 0.02) ** 0.5 <= tf <= 1.1 * 2 * (4.0 / 0.02) ** 0.5
    assert plan["validation"]["verdict"]["valid"] is True


def test_ctrl_c_during_a_solve_exits_130_at_once_and_writes_no_plan(tmp_path):
    import os
    import signal
    import subprocess
    import sys
    import time

    out = tmp_path / "plan.json"
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    proc = subprocess.Popen([sys.executable, "-m", "mintraj", "plan", "--example", "paper-2",
                             "--out", str(out)], stderr=subprocess.PIPE, text=True, env=env)
    try:
        deadline = time.monotonic() + 120
        seen = ""
        assert proc.stderr is not None
        while "iteration" not in seen:  # IPOPT is iterating (a progress line)
            assert time.monotonic() < deadline and proc.poll() is None, seen
            seen = proc.stderr.readline()
        sent = time.monotonic()
        proc.send_signal(signal.SIGINT)
        code = proc.wait(timeout=10)
        took = time.monotonic() - sent
    finally:
        proc.kill()
        proc.wait()
    assert code == 130 and took < 5.0, (code, took)
    assert not out.exists() and not list(tmp_path.iterdir())


def test_every_method_option_is_a_command_line_option_and_a_problem_file_key():
    # one place: a Method field with a `cli` help (planner.problem._opt)
    import argparse
    from dataclasses import fields

    from planner.cli import add_method_options
    from planner.problem import Method
    from planner.problem_file import METHOD_KEYS, problem_from_dict

    parser = argparse.ArgumentParser()
    add_method_options(parser)
    flags = {a.dest for a in parser._actions}
    options = [f.name for f in fields(Method) if "cli" in f.metadata]
    assert len(options) >= 15 and set(options) <= flags and set(options) <= METHOD_KEYS
    args = parser.parse_args(["--no-moving-mesh", "--c1-states", "px,py", "--max-nodes", "90",
                              "--exchange-threshold", "0.003"])
    assert (args.moving_mesh, args.c1_states, args.max_nodes) == (False, ("px", "py"), 90)
    _, method = problem_from_dict({"model": "point-mass", "start_ned_m": [0, 0, -5],
                                   "goal_ned_m": [5, 0, -5],
                                   "method": {"max_nodes": 90, "exchange_threshold": 0.003,
                                              "moving_mesh": False, "c1_states": ["px"]}})
    assert (method.max_nodes, method.exchange_threshold, method.moving_mesh,
            method.c1_states, method.mesh) == (90, 0.003, False, ("px",), None)
