"""`mintraj plan` / `mintraj validate` through the real dispatcher, on small problems."""

import json

import pytest

from mintraj.cli import main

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
    (["--problem", "{dir}/hop.toml", "--max-iterations", "0"], "--max-iterations must be >= 1"),
    (["--problem", "{dir}/lifted_not_a_bool.toml"],
     "method.end_jerk_lifted: expected true or false"),
    (["--problem", "{dir}/hop.toml", "--degrees", "7,1,7"], "must be >= 2"),
    (["--problem", "{dir}/hop.toml", "--degrees", "7,7", "--segments", "2"],
     "--degrees gives the whole mesh"),
    (["--problem", "{dir}/hop.toml", "--dense-points", "-1"], "--dense-points must be >= 0"),
    (["--problem", "{dir}/degrees_not_a_list.toml"], "method.degrees: expected a list"),
    (["--problem", "{dir}/degrees_and_segments.toml"], "not both"),
    (["--problem", "{dir}/segments_not_a_number.toml"], "method.segments: expected a number"),
    (["--problem", "{dir}/moving_not_a_bool.toml"], "method.moving_mesh: expected true or false"),
    (["--problem", "{dir}/hop.toml", "--c1-controls"], "c1_controls needs continuous controls"),
    (["--problem", "{dir}/c1_controls_not_a_bool.toml"],
     "method.c1_controls: expected true or false"),
    (["--problem", "{dir}/node_rows_not_a_bool.toml"],
     "method.node_speed_rows: expected true or false"),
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
    (tmp_path / "moving_not_a_bool.toml").write_text(
        POINT_MASS_TOML.replace("moving_mesh = false", 'moving_mesh = "no"'))
    out = tmp_path / "plan.json"
    argv = ["plan", *[a.format(dir=tmp_path) for a in argv_tail], "--quiet", "--out", str(out)]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1
    assert not out.exists()


def test_a_solve_that_does_not_converge_exits_3_and_writes_nothing(tmp_path, capsys):
    problem = tmp_path / "hop.toml"
    problem.write_text(POINT_MASS_TOML.replace("[method]", "[method]\nmax_iterations = 2"))
    out = tmp_path / "plan.json"
    assert main(["plan", "--problem", str(problem), "--quiet", "--out", str(out)]) == 3
    err = capsys.readouterr().err
    assert "did not converge" in err and err.count("\n") == 1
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
