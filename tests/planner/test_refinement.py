"""The planner's own loops: the bound exchange on one mesh and the mesh refinement."""

import pytest

from planner.models.point_mass import PointMassModel
from planner.problem import Mesh, Method, Sphere, hover_to_hover
from planner.solve import initial_mesh, solve
from planner.validate import dense_check, validate_plan
from tests.planner.test_transcription import point_mass_problem

pytestmark = [pytest.mark.offline, pytest.mark.slow(rank=10)]


@pytest.fixture(scope="module")
def self_refined():
    plan = solve(point_mass_problem(), Method())
    return plan.replace(validation=validate_plan(plan))


def test_the_plain_method_refines_until_t_f_settles_and_says_how(self_refined):
    ref = self_refined.solver["refinement"]
    assert ref["pinned"] is False and ref["converged"] is True
    assert len(ref["meshes"]) >= 2
    nodes = [m["nodes"] for m in ref["meshes"]]
    assert nodes == sorted(nodes) and nodes[0] < nodes[-1]
    assert abs(ref["tf_change"]) <= 5e-4
    assert ref["meshes"][-1]["tf_s"] == pytest.approx(self_refined.tf_s)
    verdict = self_refined.validation["verdict"]
    assert verdict["valid"], verdict["line"]
    assert "mesh converged" in verdict["line"]
    # the history goes in the plan file
    from planner.plan import plan_from_dict

    assert plan_from_dict(self_refined.to_dict()).solver["refinement"] == ref


def test_the_exchange_holds_every_bound_between_nodes_with_rows_only_where_needed():
    # a hop around a ball just off the line: its J between nodes is 7.9 % over the
    # limit with rows at the nodes only (measured 2026-12-22)
    problem = point_mass_problem(distance_m=20.0,
                                 obstacles=(Sphere((10.0, 0.3, -10.0), 1.0),))
    nodes_only = solve(problem, Method(mesh=Mesh(6, 5), moving_mesh=False, dense_points=0,
                                       exchange_rounds=0))
    exchanged = solve(problem, Method(mesh=Mesh(6, 5), moving_mesh=False, dense_points=0))
    before = max(dense_check(nodes_only).values())
    after = max(v for k, v in dense_check(exchanged).items() if not k.startswith("obst"))
    assert before > 0.02 and after <= 0.01, (before, after)
    rounds = exchanged.solver["exchange_rounds"]
    points = exchanged.solver["check_points"]
    assert rounds >= 1 and 0 < points < 6 * 5 * 5  # fewer than dense_points 5 everywhere
    assert [s["stage"].split(" (")[0] for s in exchanged.solver["stages"]][1:] == [
        f"exchange round {k}" for k in range(1, rounds + 1)]
    assert all(s["success"] for s in exchanged.solver["stages"])
    assert exchanged.tf_s >= nodes_only.tf_s * (1 - 1e-6)  # more rows never buy time


def test_the_first_mesh_grows_with_the_guess_duration_within_limits():
    short = initial_mesh(point_mass_problem(distance_m=3.0))
    long_ = initial_mesh(point_mass_problem(distance_m=200.0))
    assert short.segments == 6 and short.degree == 5
    assert short.segments < long_.segments <= 30


def test_the_quadrotor_s_first_mesh_is_of_its_own_degree():
    # its motors' lag wants degree 8 (planner/models/quadrotor.py); at least 30 node
    # intervals, so 4 elements of it for a short hop, two per leg with waypoints
    from planner.examples import example
    from planner.models import model_named

    hop = hover_to_hover(model_named("quadrotor"), (0.0, 0.0, -5.0), (8.0, 3.0, -5.5),
                         speed_max_m_s=3.0)
    first = initial_mesh(hop)
    assert (first.segments, first.degree) == (4, 8)
    gates = initial_mesh(example("gates-4").build())
    assert gates.degree == 8 and gates.segments >= 10


def test_a_diagonal_climbing_hop_refines_to_a_valid_plan():
    # corpus item c2026-26 (32 m diagonal, 10 m climb, no obstacle): with rows at the
    # nodes only, its exchange rounds diverged (J between nodes 1e4 % over, t_f drifting
    # to 29 s, 600 s timeout); now a round whose warm start fails is solved from the
    # guess, and a finer mesh whose warm attempts fail afresh: a valid plan near the
    # straight-line bound (2026-12-22, docs/planner-experiments.md "evening")
    problem = hover_to_hover(PointMassModel(), (33.1, -25.9, -16.4), (56.4, -45.9, -6.5),
                             speed_max_m_s=2.87, accel_max_m_s2=0.78, jerk_max_m_s3=0.95,
                             state_bounds={}, control_bounds={}, yaw_rad=2.444)
    plan = solve(problem, Method())
    plan = plan.replace(validation=validate_plan(plan))
    verdict = plan.validation["verdict"]
    assert verdict["valid"], verdict["line"]
    bound = problem.kinematic_bound_s()
    assert bound <= plan.tf_s <= bound * 1.005


def test_a_peak_at_an_element_end_gets_its_row_at_the_end_node_itself():
    # the field of 20 (tests/planner/test_obstacle_field.py) refined with J 2.4 % over at
    # three joints while the exchange put its check points at tau = +-0.999 (2026-12-22)
    import numpy as np

    from planner.solve import exchange_points
    from planner.transcription import Transcription

    problem = point_mass_problem(distance_m=10.0)
    plan = solve(problem, Method(mesh=Mesh(4, 5), moving_mesh=False, exchange_rounds=0))
    # an excess profile (one bound) on a grid of 5 samples per element: peaks at the
    # end of element 1 (a joint), the start of element 0 (the hover start: its rows
    # hold it) and inside element 2
    seg_of = np.repeat(np.arange(4), 5)
    tau = np.tile(np.linspace(-1.0, 1.0, 5), 4)
    values = np.zeros(20)
    values[0] = 0.05   # element 0, tau -1
    values[9] = 0.05   # element 1, tau +1
    values[12] = 0.05  # element 2, tau 0
    have = [[np.array([0.3]), np.array([0.3]), np.array([0.3]), np.array([0.3])]]
    new = exchange_points(plan, (seg_of, tau, {"J": values}), 0.01, have)
    assert new[0].size == 0
    assert new[1].tolist() == [1.0]
    assert new[2].tolist() == [0.0]
    assert new[3].size == 0
    # the transcription bounds a and J from that element's own derivatives there, and
    # only those: every box and obstacle row is at the node already
    tr = Transcription(problem, Method(mesh=Mesh(4, 5), moving_mesh=False), None, [new])
    blocks = {label: n for label, _, n in tr.row_blocks}
    assert blocks["J <= jmax at element ends (round 1)"] == 1
    assert blocks["a <= amax at element ends (round 1)"] == 1
    assert not any("element ends" in label and ("box" in label or "obstacle" in label)
                   for label in blocks)


def test_a_first_mesh_that_does_not_converge_is_tried_once_with_more_elements():
    # the self-refinement's retry (planner.solve.solve): IPOPT held to 5 iterations, so
    # that every mesh fails; the first is followed by one with 1.5x its elements, from
    # the guess, and then the failure is reported (exit 3), not a third mesh
    from planner.solve import SolveError

    lines: list[str] = []
    with pytest.raises(SolveError):
        solve(point_mass_problem(), Method(max_iterations=5), progress=lines.append)
    meshes = [line for line in lines if line.startswith("mesh ")]
    first = initial_mesh(point_mass_problem())
    assert meshes[0].startswith(f"mesh 1: {first.describe()}")
    retry = f"{-(-3 * first.segments // 2)} x {first.degree}"
    assert any(f"the first mesh did not converge: {retry}" in line for line in lines)
    assert len(meshes) == 2 and meshes[1].startswith(f"mesh 2: {retry}")


def test_a_finer_mesh_far_above_the_last_t_f_is_rejected_and_the_best_plan_kept(monkeypatch):
    # WORSE_THAN_LAST set below zero makes every finer mesh's solve "another local
    # optimum": each first-solve attempt is rejected, so is the fresh solve from the
    # guess, and the refinement ends with the first mesh's plan, saying why
    import planner.solve as solve_module

    monkeypatch.setattr(solve_module, "WORSE_THAN_LAST", -0.5)
    lines: list[str] = []
    plan = solve(point_mass_problem(), Method(), progress=lines.append)
    ref = plan.solver["refinement"]
    assert ref["meshes"][0]["nodes"] == plan.node_count
    assert "another local optimum" in ref["meshes"][-1]["failed"]
    assert len(ref["meshes"]) == 2 and ref["converged"] is False
    assert any(line.startswith("  rejected: t_f") for line in lines)
    verdict = validate_plan(plan)["verdict"]
    assert not verdict["valid"] and "mesh" in verdict["line"]


def test_a_mesh_whose_t_f_confirms_the_last_skips_the_restarts_of_a_failed_exchange(
        monkeypatch):
    # warm exchange rounds held to 1 iteration fail; told that its t_f settles the
    # refinement (solve's confirms: a certified last plan stands), the mesh ends there,
    # neither from the guess nor on 3 check points, and its plan says how far over it is
    import planner.solve as solve_module
    from planner.solve import solve_on_mesh

    monkeypatch.setattr(solve_module, "WARM_ROUND_ITERATIONS", 1)
    problem = point_mass_problem(distance_m=20.0, obstacles=(Sphere((10.0, 0.3, -10.0), 1.0),))
    lines: list[str] = []
    plan = solve_on_mesh(problem, Method(mesh=Mesh(10, 5), moving_mesh=False), lines.append,
                         confirms=lambda tf_s: True)
    stages = [st["stage"] for st in plan.solver["stages"]]
    assert any("the restarts skipped" in line for line in lines)
    assert not any("from the guess" in st or "3 check points" in st for st in stages)
    assert plan.solver["dense_max_excess"] > 0.01  # over: solve keeps the last plan


def test_the_restarts_of_a_failed_exchange_are_held_to_their_wall_time_budget(monkeypatch):
    # warm exchange rounds held to 1 iteration fail, so the mesh restarts from the guess
    # and then re-solves on 3 check points; each restart's budget (FROM_GUESS_*: twice the
    # first solve's pace, within limits) set to 0.2 s here, which IPOPT's max_wall_time
    # enforces: both stop on it rather than run their iterations out
    import planner.solve as solve_module
    from planner.solve import SolveError, solve_on_mesh

    monkeypatch.setattr(solve_module, "WARM_ROUND_ITERATIONS", 1)
    monkeypatch.setattr(solve_module, "FROM_GUESS_MIN_S", 0.2)
    monkeypatch.setattr(solve_module, "FROM_GUESS_MAX_S", 0.2)
    assert solve_module._restart_budget_s({"solve_s": 100.0, "iterations": 10}) == 0.2
    problem = point_mass_problem(distance_m=20.0, obstacles=(Sphere((10.0, 0.3, -10.0), 1.0),))
    lines: list[str] = []
    try:
        plan = solve_on_mesh(problem, Method(mesh=Mesh(10, 5), moving_mesh=False),
                             lines.append)
        stages = plan.solver["stages"]
    except SolveError as err:
        stages = err.stats.get("stages", [])
        assert stages, f"no stage reports in {err!r}"
    restarts = [st for st in stages if "from the guess" in st["stage"]]
    assert restarts, [st["stage"] for st in stages]
    for st in restarts:
        assert st["status"] == "Maximum_WallTime_Exceeded", st
        assert st["solve_s"] < 5.0, st


def test_restart_budgets_follow_the_failed_stage_s_pace_within_their_limits():
    from planner.solve import (
        ATTEMPT_ITERATIONS,
        FROM_GUESS_MAX_S,
        FROM_GUESS_MIN_S,
        FROM_GUESS_PACE,
        _budgeted,
        _restart_budget_s,
    )

    pace = {"solve_s": 3.0, "iterations": 100}  # 0.03 s per iteration
    want = FROM_GUESS_PACE * 0.03 * ATTEMPT_ITERATIONS
    assert FROM_GUESS_MIN_S < want < FROM_GUESS_MAX_S
    assert _restart_budget_s(pace) == pytest.approx(want)
    assert _restart_budget_s({"solve_s": 0.0, "iterations": 0}) == FROM_GUESS_MIN_S
    assert _restart_budget_s({"solve_s": 1e4, "iterations": 1}) == FROM_GUESS_MAX_S
    # the limit is lowered, never raised, and only for IPOPT
    assert _budgeted({"ipopt.max_wall_time": 5.0}, "ipopt", 30.0)["ipopt.max_wall_time"] == 5.0
    assert _budgeted({}, "ipopt", 30.0)["ipopt.max_wall_time"] == 30.0
    assert "ipopt.max_wall_time" not in _budgeted({}, "sqpmethod", 30.0)


def test_a_finer_mesh_that_confirms_t_f_but_fails_its_exchange_leaves_the_last_plan(
        monkeypatch):
    # the whole self-refinement: the first mesh solves and holds its bounds; from the
    # second on, warm exchange rounds are held to 1 iteration and their restarts to a
    # millisecond, so the finer mesh's exchange fails; its t_f within the (widened) t_f
    # tolerance confirms the first's, so the first mesh's certified plan is the answer,
    # and the history says so
    import planner.solve as solve_module
    from planner.verdict import Tolerances

    real = solve_module.solve_on_mesh
    meshes: list[str] = []

    def second_mesh_fails_its_exchange(problem, method, *args, **kwargs):
        meshes.append(method.mesh.describe())
        if len(meshes) >= 2:
            monkeypatch.setattr(solve_module, "WARM_ROUND_ITERATIONS", 1)
            monkeypatch.setattr(solve_module, "FROM_GUESS_MIN_S", 1e-3)
            monkeypatch.setattr(solve_module, "FROM_GUESS_MAX_S", 1e-3)
        return real(problem, method, *args, **kwargs)

    monkeypatch.setattr(solve_module, "solve_on_mesh", second_mesh_fails_its_exchange)
    problem = point_mass_problem(distance_m=20.0, obstacles=(Sphere((10.0, 0.3, -10.0), 1.0),))
    plan = solve(problem, Method(tolerances=Tolerances(tf_change=0.05)))
    ref = plan.solver["refinement"]
    assert len(ref["meshes"]) >= 2, ref
    kept = [m for m in ref["meshes"] if m.get("kept_previous")]
    assert len(kept) == 1, ref["meshes"]
    assert plan.node_count == ref["meshes"][0]["nodes"]  # the first mesh's plan
    assert plan.solver["dense_max_excess"] <= 0.01
    assert validate_plan(plan)["verdict"]["valid"]


def test_a_finer_mesh_whose_exchange_fails_is_no_step_and_the_next_is_compared_with_the_last(
        monkeypatch):
    # the whole self-refinement, with the second mesh's exchange made to fail (warm rounds
    # held to 1 iteration, the restarts to a few milliseconds, as a HeLion hop's 10 x 5
    # failed on 2026-12-25): that mesh's plan, over its bounds between nodes at a t_f that
    # does not confirm the first's, is not taken; the third mesh is refined from it, starts
    # from the first mesh's plan and is compared with it
    import planner.solve as solve_module
    from planner.verdict import Tolerances

    real = solve_module.solve_on_mesh
    meshes: list[str] = []
    knobs = {"WARM_ROUND_ITERATIONS": 1, "FROM_GUESS_MIN_S": 1e-3, "FROM_GUESS_MAX_S": 1e-3}
    original = {k: getattr(solve_module, k) for k in knobs}

    def second_mesh_fails_its_exchange(problem, method, *args, **kwargs):
        meshes.append(method.mesh.describe())
        for k, v in (knobs if len(meshes) == 2 else original).items():
            monkeypatch.setattr(solve_module, k, v)
        return real(problem, method, *args, **kwargs)

    monkeypatch.setattr(solve_module, "solve_on_mesh", second_mesh_fails_its_exchange)
    problem = point_mass_problem(distance_m=20.0, obstacles=(Sphere((10.0, 0.3, -10.0), 1.0),))
    lines: list[str] = []
    # t_f tolerance 0.02 %: the second mesh (-0.04 %) does not confirm the first, the
    # third (-0.008 % from the first, +0.03 % from the second) does
    plan = solve(problem, Method(tolerances=Tolerances(tf_change=2e-4)), progress=lines.append)
    first, second, third, *_ = plan.solver["refinement"]["meshes"]
    assert "its exchange failed" in second["not_taken"], second
    assert second["dense_max_excess"] > 0.01
    assert any("the last mesh's plan kept" in line for line in lines)
    assert third["nodes"] > second["nodes"]  # refined from the mesh not taken
    assert third["tf_change"] == pytest.approx(third["tf_s"] / first["tf_s"] - 1.0)
    assert "not_taken" not in third
    assert validate_plan(plan)["verdict"]["valid"]

def test_a_plan_s_rk_deviation_is_integrated_once(monkeypatch):
    # the refinement asks for the last plan's at every failed round, rejection and
    # settling check: one integration per plan, a new plan its own
    import planner.validate
    from planner.plan import load_plan
    from planner.solve import _rk_deviation_m
    from tests.conftest import PAPER2_PLAN

    calls = []
    real = planner.validate.rk_deviation
    monkeypatch.setattr(planner.validate, "rk_deviation",
                        lambda plan, model: calls.append(plan) or real(plan, model))
    plan = load_plan(PAPER2_PLAN)
    first = _rk_deviation_m(plan)
    assert first is not None and _rk_deviation_m(plan) == first and len(calls) == 1
    _rk_deviation_m(plan.replace())
    assert len(calls) == 2


def test_a_finer_mesh_far_above_any_last_plan_is_another_optimum(self_refined):
    # 10 % above a certified plan, 50 % above any (an uncertified one: here by a dense
    # tolerance it does not meet); a corpus HeLion hop's 20 x 5 had stopped at IPOPT's
    # acceptable level 114x above its last plan (2026-12-25)
    from planner.solve import certified, rejected_against
    from planner.verdict import Tolerances

    plan = self_refined
    strict = Method(tolerances=Tolerances(dense_excess=1e-9))
    assert certified(plan, Method()) and not certified(plan, strict)
    assert rejected_against(1.2 * plan.tf_s, plan, Method())
    assert not rejected_against(1.2 * plan.tf_s, plan, strict)
    assert rejected_against(1.6 * plan.tf_s, plan, strict)
    assert not rejected_against(1.01 * plan.tf_s, plan, Method())
