"""planner.refine and the lifted hover-end jerk rows, on the point mass (real IPOPT solves)."""

import casadi as ca
import numpy as np
import pytest

from mintraj.cli import main
from planner.plan import load_plan
from planner.problem import Mesh, Method, PlanningInputError
from planner.refine import bound_profile, refine, refined_fractions, warm_start
from planner.solve import solve
from planner.transcription import Transcription, phase_fractions
from tests.planner.test_transcription import J_MAX, point_mass_problem

pytestmark = [pytest.mark.offline, pytest.mark.slow(rank=12)]

LIFTED = Method(mesh=Mesh(12, 5), end_jerk_lifted=True, dense_points=5)  # refine: no exchange
END_SPLIT = (0, 11)
FINER_ENDS = Mesh.of_degrees((8, 8) + (5,) * 10 + (8, 8))


@pytest.fixture(scope="module")
def lifted_plan():
    return solve(point_mass_problem(), LIFTED)


def test_lifting_the_hover_end_jerk_changes_the_nlp_not_its_optimum(lifted_plan):
    lifted = Transcription(point_mass_problem(), LIFTED)
    plain = Transcription(point_mass_problem(), Method(mesh=Mesh(12, 5)))
    assert lifted.lbw.size == plain.lbw.size + 6  # V'' at the two ends, 3 components each
    blocks = {name: rows for name, _, rows in lifted.row_blocks}
    assert blocks["V'' = Y at the hover ends"] == 6
    assert blocks["J at the hover ends"] == 2  # |Y| <= J_max at each end
    # the end unknowns start at the limit along the guess's own V'' (north at both ends)
    y0 = lifted.layout.unscaled("end_second", lifted.layout.unpack(lifted.w0)["end_second"])
    assert y0.ravel(order="F") == pytest.approx([J_MAX, 0.0, 0.0, J_MAX, 0.0, 0.0])
    plain_plan = solve(point_mass_problem(), Method(mesh=Mesh(12, 5)))
    assert lifted_plan.tf_s == pytest.approx(plain_plan.tf_s, rel=1e-7)
    assert lifted_plan.solver["iterations"] < 100


def test_encode_is_decode_inverted_at_an_optimum(lifted_plan):
    # The plan's own mesh, nothing split: the warm start is the optimum's unknowns again,
    # the lifted s, a, J and end V'' rebuilt from the states alone.
    fractions = refined_fractions(lifted_plan, ())
    tr = Transcription(point_mass_problem(), LIFTED, fractions)
    w = warm_start(tr, lifted_plan)
    rows = np.asarray(ca.Function("g", [tr.w], [tr.nlp["g"]])(w)).reshape(-1)
    violation = np.maximum(tr.lbg - rows, rows - tr.ubg)
    violation[tr.fix_slice] = 0.0
    assert np.max(violation) < 1e-6


def test_refining_the_ends_converges_warm_with_the_joints_held(lifted_plan, tmp_path):
    method = Method(mesh=FINER_ENDS, end_jerk_lifted=True, dense_points=5)
    plan = refine(point_mass_problem(), method, lifted_plan, END_SPLIT)
    assert plan.solver["success"] and plan.solver["iterations"] < 200
    assert len(plan.segments) == 14 and plan.node_count == 83
    assert plan.solver["refined_from"] == {"segments": 12, "split": [0, 11],
                                           "joints": "plan", "tf_s": lifted_plan.tf_s}
    # joints held: each new element's share of t_f is the parent's (halved where split)
    parent = np.diff([s.t0_s for s in lifted_plan.segments] + [lifted_plan.tf_s])
    parent = parent / parent.sum()
    new = np.diff([s.t0_s for s in plan.segments] + [plan.tf_s]) / plan.tf_s
    expect = np.concatenate([[parent[0] / 2] * 2, parent[1:-1], [parent[-1] / 2] * 2])
    assert new == pytest.approx(expect, abs=1e-9)
    # the same optimum, to the solver's tolerance: nothing lost on the way
    assert plan.tf_s == pytest.approx(lifted_plan.tf_s, rel=1e-5)
    assert plan.tf_s >= point_mass_problem().kinematic_bound_s() * (1 - 1e-7)


def test_free_joints_that_do_not_converge_are_held_where_they_stopped(lifted_plan):
    # Three moving iterations cannot converge; the held restart from there must, and
    # the plan says which stage it came from.
    problem = point_mass_problem()
    plan = refine(problem, LIFTED, lifted_plan, joints="free", moving_iterations=3)
    stages = plan.solver["stages"]
    assert [s["success"] for s in stages] == [False, True]
    assert plan.solver["plan_from_stage"] == "joints held where the moving solve stopped"
    assert plan.tf_s >= problem.kinematic_bound_s() * (1 - 1e-7)


def test_refine_refuses_a_mesh_that_does_not_match_the_split(lifted_plan):
    with pytest.raises(PlanningInputError, match="gives 14 elements; the mesh has 12"):
        refine(point_mass_problem(), LIFTED, lifted_plan, END_SPLIT)
    with pytest.raises(PlanningInputError, match="distinct segment indices 0"):
        refine(point_mass_problem(), LIFTED, lifted_plan, (12,))


def test_refine_refuses_a_plan_of_another_problem_and_bound_joints_without_limits(
        lifted_plan):
    with pytest.raises(PlanningInputError, match=r"another problem \(goal_state differ\)"):
        refine(point_mass_problem(distance_m=40.0), LIFTED, lifted_plan)
    with pytest.raises(PlanningInputError, match=r"another problem \(jerk_max_m_s3 differ\)"):
        refine(point_mass_problem(jerk_max_m_s3=1.0), LIFTED, lifted_plan)
    with pytest.raises(PlanningInputError, match="need \\|V\\|, a and J limits"):
        bound_profile(point_mass_problem(jerk_max_m_s3=None))
    with pytest.raises(PlanningInputError, match="joints must be plan, bound or free"):
        refine(point_mass_problem(), LIFTED, lifted_plan, joints="mine")  # type: ignore[arg-type]


def test_cli_refine_at_the_bounds_switches_gives_the_bound_and_refuses_bad_input(
        lifted_plan, tmp_path, capsys):
    problem = tmp_path / "pm.toml"
    problem.write_text('model = "point-mass"\nname = "pm"\nstart_ned_m = [0.0, 0.0, -10.0]\n'
                       'goal_ned_m = [50.0, 0.0, -10.0]\nspeed_max_m_s = 3.8\n'
                       'accel_max_m_s2 = 0.8\njerk_max_m_s3 = 0.85\n')
    parent = tmp_path / "parent.json"
    lifted_plan.save(parent)
    out = tmp_path / "refined.json"
    base = ["plan", "--problem", str(problem), "--quiet", "--dense-points", "5", "--out",
            str(out)]
    # For the point mass the bound's jerk switches are the optimum's: held there, the
    # refined plan is at the bound. (At the guess's, whose profile is at 98 % of the
    # limits, it is not: 18.8593 s, 0.054 % over, measured 2026-12-17.)
    assert main([*base, "--refine", str(parent), "--split", "0,11", "--degrees",
                 "8,8,10x5,8,8", "--end-jerk-lifted", "--joints", "bound"]) == 0
    assert "t_f =" in capsys.readouterr().out
    plan = load_plan(out)
    assert plan.node_count == 83 and plan.validation["rk_max_position_deviation_m"] < 1e-3
    assert plan.solver["refined_from"]["joints"] == "bound"
    pm = point_mass_problem()
    switches = phase_fractions(bound_profile(pm), 12)
    expect = np.concatenate([[switches[0] / 2] * 2, switches[1:-1], [switches[-1] / 2] * 2])
    new = np.diff([s.t0_s for s in plan.segments] + [plan.tf_s]) / plan.tf_s
    assert new == pytest.approx(expect, abs=1e-9)
    assert plan.tf_s == pytest.approx(pm.kinematic_bound_s(), rel=1e-5)
    out.unlink()
    for tail, message in ((["--split", "0"], "give --refine"),
                          (["--joints", "bound"], "give --refine"),
                          (["--refine", str(parent)], "--refine needs --degrees"),
                          (["--refine", str(parent), "--split", "a", "--degrees", "5"],
                           "--split expects comma-separated segment indices"),
                          (["--refine", str(tmp_path / "none.json"), "--degrees", "12x5"],
                           "none.json"),
                          (["--refine", str(parent), "--degrees", "11x5"],
                           "gives 12 elements; the mesh has 11")):
        assert main([*base, *tail]) == 2
        err = capsys.readouterr().err
        assert message in err and err.count("\n") == 1, (tail, err)
        assert not out.exists()
