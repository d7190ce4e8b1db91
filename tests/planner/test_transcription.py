"""Transcriptions on the point mass, whose minimum time is known in closed form."""

import casadi as ca
import numpy as np
import pytest
import ruckig

from planner import kinematics, lgl
from planner.cli import summary
from planner.models.point_mass import PointMassModel
from planner.plan import load_plan
from planner.problem import (
    Mesh,
    Method,
    PlanningInputError,
    Sphere,
    hover_to_hover,
)
from planner.solve import SolveError, solve
from planner.transcription import Transcription, interior_interpolation, mesh_matrices
from planner.validate import speed_derivatives, validate_plan

pytestmark = [pytest.mark.offline, pytest.mark.slow(rank=2)]

V_MAX, A_MAX, J_MAX = 3.8, 0.8, 0.85


def point_mass_problem(distance_m=50.0, **kwargs):
    args = dict(speed_max_m_s=V_MAX, accel_max_m_s2=A_MAX, jerk_max_m_s3=J_MAX,
                state_bounds={}, control_bounds={})
    args.update(kwargs)
    return hover_to_hover(PointMassModel(), (0.0, 0.0, -10.0), (distance_m, 0.0, -10.0),
                          **args)


def ruckig_rest_to_rest_s(distance_m, v, a, j):
    """The bound derived independently: ruckig's time-optimal 1-DoF rest-to-rest motion."""
    otg = ruckig.Ruckig(1)
    inp = ruckig.InputParameter(1)
    inp.current_position, inp.current_velocity, inp.current_acceleration = [0.0], [0.0], [0.0]
    inp.target_position, inp.target_velocity, inp.target_acceleration = [distance_m], [0.0], [0.0]
    inp.max_velocity, inp.max_acceleration, inp.max_jerk = [v], [a], [j]
    traj = ruckig.Trajectory(1)
    assert otg.calculate(inp, traj) == ruckig.Result.Working
    return traj.duration


def test_paper_2_bound_agrees_with_ruckig():
    ours = kinematics.rest_to_rest_time_s(50.0, V_MAX, A_MAX, J_MAX)
    theirs = ruckig_rest_to_rest_s(50.0, V_MAX, A_MAX, J_MAX)
    assert ours == pytest.approx(theirs, abs=1e-6)
    assert ours == pytest.approx(18.8490712, abs=1e-6)
    assert point_mass_problem().kinematic_bound_s() == pytest.approx(theirs, abs=1e-6)


@pytest.mark.parametrize("degree", [4, 8, 16])
def test_galerkin_matrix_is_the_weighted_collocation_matrix(degree):
    """D_ij = sum_k phi_i(t_k) phi_j'(t_k) w_k computed by brute force equals w_i d_ij."""
    L = lgl.LGL.of_degree(degree)
    phi = np.eye(degree + 1)            # phi_i(t_k) = delta_ik at the nodes
    dphi = L.d.T                        # dphi[j, k] = phi_j'(t_k)
    brute = np.einsum("ik,jk,k->ij", phi, dphi, L.w)
    np.testing.assert_allclose(brute, L.w[:, None] * L.d, atol=1e-12)
    np.testing.assert_allclose(L.galerkin_matrix(), brute, atol=1e-12)
    # summation by parts: W d + d^T W = diag(-1, 0, ..., 0, 1)
    sbp = L.galerkin_matrix() + L.galerkin_matrix().T
    expected = np.zeros_like(sbp)
    expected[0, 0], expected[-1, -1] = -1.0, 1.0
    np.testing.assert_allclose(sbp, expected, atol=1e-11)


def test_assembled_galerkin_row_at_a_joint_is_the_weighted_sum_of_collocation_rows():
    mm = mesh_matrices(3, 5, 0)
    w = lgl.weights(5)
    joint = 5  # last node of element 0, first of element 1
    left, right = mm.colloc[5], mm.colloc[6]
    np.testing.assert_allclose(mm.galerkin[joint], w[-1] * left + w[0] * right, atol=1e-13)
    interior = 2
    np.testing.assert_allclose(mm.galerkin[interior], w[2] * mm.colloc[2], atol=1e-13)


def test_hp_mesh_matrices_are_exact_on_polynomials_across_elements_of_other_degrees():
    degrees = (4, 7, 3, 6)
    mm = mesh_matrices(4, degrees, 3, np.array([0.1, 0.4, 0.2, 0.3]))
    assert mm.node_fraction.size == sum(degrees) + 1
    assert mm.row_node.size == sum(n + 1 for n in degrees)
    assert np.all(np.diff(mm.node_fraction) > 0)
    assert mm.node_fraction[0] == 0.0 and mm.node_fraction[-1] == pytest.approx(1.0)
    t = mm.node_fraction
    f, df, d2f = t ** 3 - t, 3 * t ** 2 - 1, 6 * t  # degree 3: every element holds it
    # d/dtau = (frac_k / 2) d/dt on element k; each element's own rows
    np.testing.assert_allclose(mm.colloc @ f, mm.row_half_frac * df[mm.row_node], atol=1e-12)
    np.testing.assert_allclose(mm.block_d @ (mm.colloc @ f),
                               mm.row_half_frac ** 2 * d2f[mm.row_node], atol=1e-11)
    td = mm.dense_fraction
    assert mm.dense.shape[0] == 3 * sum(degrees) and np.all(np.diff(td) > 0)
    np.testing.assert_allclose(mm.dense @ f, td ** 3 - td, atol=1e-12)
    np.testing.assert_allclose(mm.dense_deriv @ f, mm.dense_half_frac * (3 * td ** 2 - 1),
                               atol=1e-12)
    np.testing.assert_allclose(mm.dense_elem_rows @ f[mm.row_node], td ** 3 - td, atol=1e-12)
    # the joint between the degree-7 and degree-3 elements: one hat function, two weights
    joint = 4 + 7
    left, right = mm.element_rows(1).stop - 1, mm.element_rows(2).start
    np.testing.assert_allclose(mm.galerkin[joint], lgl.weights(7)[-1] * mm.colloc[left]
                               + lgl.weights(3)[0] * mm.colloc[right], atol=1e-13)
    # obstacle check points: exact too (interpolating t gives the points' own times)
    grid = interior_interpolation(mm, 15)
    tg = grid @ t
    assert grid.shape == (15 * sum(degrees), t.size) and np.all(np.diff(tg) > 0)
    np.testing.assert_allclose(grid @ f, tg ** 3 - tg, atol=1e-12)
    with pytest.raises(PlanningInputError, match="3 element degrees for 4 elements"):
        mesh_matrices(4, (4, 7, 3), 0)


def test_an_hp_mesh_is_the_uniform_mesh_when_every_degree_is_the_same():
    assert Mesh.of_degrees([5, 5, 5]) == Mesh(3, 5)
    hp = Mesh.of_degrees([8, 5, 5, 8])
    assert hp.node_count == 27 and hp.degree == 8 and hp.describe() == "[8, 5, 5, 8]"
    with pytest.raises(PlanningInputError, match="expected 2 degrees"):
        Mesh(2, 8, (8, 5, 5))


@pytest.fixture(scope="module")
def galerkin_and_collocation_one_segment():
    problem = point_mass_problem()
    # degree 16: 30 and 35 iterations, both 19.21767 s (degree 20 took 396 and 339; at
    # 12 and 14 the two stop in different local minima, 0.2 % and 0.9 % apart)
    # the same rows for both (5 check points per interval, no exchange): the comparison
    # is of the two transcriptions, not of where an exchange puts its points
    mesh = Mesh(1, 16)
    same = dict(mesh=mesh, moving_mesh=False, dense_points=5, exchange_rounds=0)
    gal = solve(problem, Method(transcription="galerkin", **same))
    col = solve(problem, Method(transcription="collocation", **same))
    return gal, col


def test_on_one_segment_galerkin_and_collocation_find_the_same_optimum(
        galerkin_and_collocation_one_segment):
    gal, col = galerkin_and_collocation_one_segment
    # same equations, row-scaled: the two IPOPT runs stop within their tolerances
    assert gal.tf_s == pytest.approx(col.tf_s, rel=1e-4)
    # the minimum is flat in some directions (time-optimal, not unique): compare paths
    np.testing.assert_allclose(gal.segments[0].states[:, :2], col.segments[0].states[:, :2],
                               atol=0.05)
    np.testing.assert_allclose(gal.segments[0].states[:, 2], col.segments[0].states[:, 2],
                               atol=0.2)  # the climb-and-descend is the flattest direction
    # a global polynomial cannot follow the bang-bang jerk: it is above the bound
    assert gal.tf_s > kinematics.rest_to_rest_time_s(50.0, V_MAX, A_MAX, J_MAX)


@pytest.fixture(scope="module")
def point_mass_plan():
    return solve(point_mass_problem(), Method(mesh=Mesh(12, 5)))


def test_moving_joints_reach_the_jerk_limited_bound_without_excess(point_mass_plan):
    bound = ruckig_rest_to_rest_s(50.0, V_MAX, A_MAX, J_MAX)
    assert point_mass_plan.tf_s >= bound * (1 - 1e-7)
    assert point_mass_plan.tf_s <= bound * (1 + 1e-4)  # within 0.01 %
    v = validate_plan(point_mass_plan)
    assert v["rk_max_position_deviation_m"] < 1e-3
    assert max(v["dense_excess"].values()) < 1e-4


def test_a_plan_at_the_bound_has_a_limit_active_everywhere_and_one_above_it_does_not(
        point_mass_plan):
    # At the jerk-limited bound one of |V|, a, J is at its limit at every instant; the
    # seed's one global polynomial (degree 10 here: a 2 s solve, degree 20 took 40 s) is
    # above the bound and its slack stretches are long (measured: t_f 19.806 s, 14.66 s
    # of it in four stretches; degree 20: 19.096 s, 8.6 s).
    at_bound = validate_plan(point_mass_plan)["limit_slack"]
    assert at_bound["no_limit_active_s"] == 0.0 and at_bound["intervals_s"] == []
    global_poly = solve(point_mass_problem(), Method(mesh=Mesh(1, 10), moving_mesh=False))
    slack = validate_plan(global_poly)["limit_slack"]
    assert slack["no_limit_active_s"] > 1.0
    for t0, t1 in slack["intervals_s"]:
        assert 0.0 < t0 < t1 < global_poly.tf_s
    assert "no |V|, a or J limit within 1 % for" in summary(global_poly.replace(
        validation=validate_plan(global_poly)))


def test_on_a_straight_line_the_model_motion_is_the_speeds_and_holds_its_limits(
        point_mass_plan):
    # along a straight line the acceleration and jerk vectors are the speed's
    # derivatives, so what the model's equations say of them is what a and J bound
    mk = validate_plan(point_mass_plan)["model_kinematics"]
    assert mk["accel_vector_max_m_s2"] == pytest.approx(A_MAX, rel=1e-6)
    assert J_MAX * (1 - 1e-3) <= mk["jerk_vector_max_m_s3"] <= J_MAX * 1.01
    assert set(mk["excess"]) == {"speed", "a", "J"}
    # the model's jerk is the jerk control, the polynomials' is V'': 0.28 % apart
    assert max(mk["excess"].values()) <= 0.01, mk


def test_the_plan_summary_says_what_the_models_equations_make_of_the_plan(point_mass_plan):
    from planner.cli import summary

    plan = point_mass_plan.replace(validation=validate_plan(point_mass_plan))
    line = next(ln for ln in summary(plan).splitlines() if "model's equations" in ln)
    assert line.strip().startswith("by the exact model's equations at the same points: "
                                   "worst excess ")
    assert "(J) of |V|, a, J; acceleration vector up to 0.800 m/s^2" in line
    assert "jerk vector up to 0.85" in line


def test_limit_sensitivities_are_the_derivatives_of_the_closed_form_bound(point_mass_plan):
    # With every limit reached, the rest-to-rest bound is t_f = D/v + v/a + a/J, so
    # d t_f / d ln v = -D/v + v/a, d t_f / d ln a = -v/a + a/J, d t_f / d ln J = -a/J:
    # what the solve reads from its multipliers must be these (the sign conventions, the
    # rows whose limit sits inside the expression, the lifted boxes, the squared rows).
    D, v, a, j = 50.0, V_MAX, A_MAX, J_MAX
    sens = point_mass_plan.solver["limit_sensitivity_s"]
    assert set(sens) == {"speed", "a", "J"}
    assert sens["speed"] == pytest.approx(-D / v + v / a, rel=1e-5)
    assert sens["a"] == pytest.approx(-v / a + a / j, rel=1e-5)
    assert sens["J"] == pytest.approx(-a / j, rel=1e-5)


def test_the_plan_summary_says_what_one_percent_more_of_each_limit_saves(point_mass_plan):
    from planner.cli import summary

    line = next(ln for ln in summary(point_mass_plan).splitlines() if "1 % more" in ln)
    # the costliest first, in ms: 1 % of d t_f / d ln(limit)
    assert line.strip() == ("t_f saved per 1 % more of each limit: speed 84.08 ms, "
                            "a 38.09 ms, J 9.41 ms")


def test_an_hp_mesh_reaches_the_bound_and_its_plan_file_keeps_each_degree(tmp_path):
    degrees = (6, 5, 5, 5, 5, 5, 5, 5, 5, 5, 5, 6)
    plan = solve(point_mass_problem(), Method(mesh=Mesh.of_degrees(degrees)))
    bound = ruckig_rest_to_rest_s(50.0, V_MAX, A_MAX, J_MAX)
    assert bound * (1 - 1e-7) <= plan.tf_s <= bound * (1 + 1e-4)
    assert [len(s.tau) - 1 for s in plan.segments] == list(degrees)
    assert plan.node_count == sum(degrees) + 1
    assert max(validate_plan(plan)["dense_excess"].values()) < 1e-3
    plan.save(tmp_path / "hp.json")
    again = load_plan(tmp_path / "hp.json")
    assert again.problem["method"]["degrees"] == list(degrees)
    np.testing.assert_allclose(again.segments[0].tau, lgl.nodes(6), atol=1e-15)


def _largest_position_rate_jump_m_s(plan):
    """max |d(px, py, pz)/dt left - right| over the element joints."""
    jumps = [0.0]
    for seg in plan.segments[:-1]:
        t = seg.t_s[-1]
        jump = (plan.states_at([t - 1e-9], derivative=1)
                - plan.states_at([t + 1e-9], derivative=1))[0]
        jumps.append(float(np.max(np.abs(jump[[0, 1, 2]]))))
    return max(jumps)


def test_c1_states_close_the_joints_in_a_warm_second_pass(point_mass_plan):
    # positions only: the accelerations' derivative is the jerk, bang-bang with its
    # switches at the moving joints, so C1 there would be a different (slower) problem
    method = Method(mesh=Mesh(12, 5), c1_states=("px", "py", "pz"))
    plan = solve(point_mass_problem(), method)
    stages = plan.solver["stages"]
    assert [s["stage"] for s in stages] == ["joints moving, C0 joints",
                                            "joints moving, C1 joints"]
    assert all(s["success"] for s in stages)
    assert _largest_position_rate_jump_m_s(plan) < 1e-6
    assert plan.tf_s == pytest.approx(point_mass_plan.tf_s, rel=1e-4)
    assert plan.problem["method"]["c1_states"] == list(method.c1_states)


def test_when_the_warm_c1_pass_fails_the_full_nlp_from_the_guess_gives_the_plan(
        point_mass_plan, monkeypatch):
    # The warm C1 pass held to one IPOPT iteration (its warm-start options carry the
    # cap; the cold pass runs on the method's own): it fails, and the full NLP from the
    # kinematic guess gives the plan. (On this hop the passes take 14, 2 and 15
    # iterations, 2026-12-22, so no iteration cap of the method separates them; HeLion
    # meets this for real: paper-1 on 8 x 5, C1 pass 1472 iterations where the cold
    # one takes 501.)
    import planner.solve

    monkeypatch.setattr(planner.solve, "WARM_START_OPTIONS",
                        {**planner.solve.WARM_START_OPTIONS, "ipopt.max_iter": 1})
    method = Method(mesh=Mesh(12, 5), c1_states=("px", "py", "pz"))
    plan = solve(point_mass_problem(), method)
    stages = plan.solver["stages"]
    assert [(s["stage"], s["success"]) for s in stages] == [
        ("joints moving, C0 joints", True), ("joints moving, C1 joints", False),
        ("joints moving, C1 joints from the guess", True)]
    assert plan.solver["plan_from_stage"] == "joints moving, C1 joints from the guess"
    assert plan.tf_s == pytest.approx(stages[-1]["tf_s"], rel=1e-9)
    assert _largest_position_rate_jump_m_s(plan) < 1e-6
    assert plan.tf_s == pytest.approx(point_mass_plan.tf_s, rel=1e-4)


def _largest_control_slope_jump(plan):
    """max |du/dt left - right| over the element joints, in the controls' units per s."""
    jumps = [0.0]
    for seg in plan.segments[:-1]:
        t = seg.t_s[-1]
        jump = (plan.controls_at([t - 1e-9], derivative=1)
                - plan.controls_at([t + 1e-9], derivative=1))
        jumps.append(float(np.max(np.abs(jump))))
    return max(jumps)


def test_c1_controls_make_the_control_slopes_continuous_at_the_joints_in_a_second_pass():
    # A snap bound (rates of the jerk controls) makes the controls continuous; their
    # slopes still jump at the joints without c1_controls (measured 2026-12-17 on this
    # 20 m hop, 4 x 6, held joints: 2.39 m/s^4, t_f 11.1295 s; with it 5e-9 and
    # 11.1617 s). The C0 pass is that plan, so a missing row would leave the jump.
    snap = {n: (-2.0, 2.0) for n in ("jx", "jy", "jz")}
    problem = point_mass_problem(distance_m=20.0, control_rate_bounds=snap)
    plan = solve(problem, Method(mesh=Mesh(4, 6), moving_mesh=False, c1_controls=True))
    stages = plan.solver["stages"]
    assert [(s["stage"], s["success"]) for s in stages][:2] == [
        ("joints held, C0 joints", True), ("joints held, C1 joints", True)]
    assert _largest_control_slope_jump(plan) < 1e-6
    assert plan.tf_s >= stages[0]["tf_s"] * (1 - 1e-9)  # a stricter problem: no faster
    assert plan.problem["method"]["c1_controls"] is True
    with pytest.raises(PlanningInputError, match="c1_controls needs continuous controls"):
        solve(point_mass_problem(), Method(mesh=Mesh(4, 6), c1_controls=True))


def test_node_speed_rows_bound_a_and_j_at_every_element_node_and_keep_the_bound():
    # The velocity polynomials' a and J, bounded between the nodes by the dense rows, get
    # the same rows at every element node but the two hover ends (both sides of a joint).
    # A wrong h/2 power in them fails the sign check below (tried).
    method = Method(mesh=Mesh(12, 5), node_speed_rows=True)
    tr = Transcription(point_mass_problem(), method)
    blocks = {name: (start, n) for name, start, n in tr.row_blocks}
    # At the guess with its speeds 1.5 times as large, J is 1.47 J_max in the jerk
    # phases: each J row must be positive exactly where J, computed here from the same
    # velocity polynomials, is over the limit.
    w = np.array(tr.w0)
    vel = [tr.problem.model.state_names.index(n) for n in ("vx", "vy", "vz")]
    nx, nn, nr = tr.layout.n_states, tr.layout.n_nodes, tr.layout.n_rows
    for i in vel:
        w[i:nx * nn:nx] *= 1.5
    g = np.asarray(ca.Function("g", [tr.nlp["x"]], [tr.nlp["g"]])(w)).ravel()
    values = tr.decode(w)
    jerk = []
    d = lgl.LGL.of_degree(5).d
    for k, idx in enumerate(tr.mm.element_nodes):
        V = values.states[vel][:, idx]
        scale = 2.0 / values.durations_s[k]
        jerk.append(speed_derivatives(V.T, (V @ d.T).T * scale,
                                      (V @ (d @ d).T).T * scale ** 2)[2])
    jerk = np.concatenate(jerk)[1:-1]  # every element row but the two hover ends
    start, n = blocks["J <= jmax at element nodes"]
    assert n == nr - 2 and np.sum(jerk > 1.2 * J_MAX) >= 10 and np.sum(jerk < -1.2 * J_MAX) >= 10
    clear = np.abs(jerk - J_MAX) > 1e-3
    assert np.array_equal(g[start:start + n][clear] > 0, jerk[clear] > J_MAX)
    start, n = blocks["J >= -jmax at element nodes"]
    clear = np.abs(jerk + J_MAX) > 1e-3
    assert np.array_equal(g[start:start + n][clear] < 0, jerk[clear] < -J_MAX)
    assert blocks["a <= amax at element nodes"][1] == nr - 2
    plan = solve(point_mass_problem(), method)
    bound = ruckig_rest_to_rest_s(50.0, V_MAX, A_MAX, J_MAX)
    assert bound * (1 - 1e-7) <= plan.tf_s <= bound * (1 + 1e-4)
    assert max(validate_plan(plan)["dense_excess"].values()) < 1e-4
    assert plan.problem["method"]["node_speed_rows"] is True


def test_an_unknown_c1_state_is_a_one_line_input_error_before_any_solve():
    with pytest.raises(PlanningInputError, match="c1_states: theta not a state") as err:
        solve(point_mass_problem(), Method(mesh=Mesh(12, 5), c1_states=("theta",)))
    assert err.value.exit_code == 2 and "\n" not in str(err.value)
    with pytest.raises(PlanningInputError, match="tuple of state names"):
        Method(c1_states=["px"])  # type: ignore[arg-type]


def test_sqp_path_runs_and_never_returns_its_failed_solve_as_a_plan():
    """CasADi's sqpmethod (qpOASES) on the point mass stops without a certified optimum:
    the exact Hessian is indefinite, its Gershgorin regularisation turns the steps into
    short gradient steps, and the optimum is degenerate (rank-deficient active
    constraints, a flat reduced Hessian; solve.solver_options). The planner must report
    that, not return a plan (README, Planner, SQP)."""
    with pytest.raises(SolveError) as err:
        # 3 elements: qpOASES is a dense solver, and its first QPs on 6 x 5 took 30 s
        solve(point_mass_problem(), Method(mesh=Mesh(3, 5), solver="sqp", max_iterations=15))
    assert err.value.exit_code == 3 and "sqp did not converge" in str(err.value)


def test_a_solve_that_cannot_converge_raises_instead_of_returning_a_plan():
    with pytest.raises(SolveError) as err:
        solve(point_mass_problem(), Method(mesh=Mesh(12, 5), max_iterations=3))
    assert err.value.exit_code == 3
    assert "Maximum_Iterations_Exceeded" in str(err.value)


@pytest.mark.parametrize("change, message", [
    (dict(control_rate_bounds={"jx": (0.1, 0.2)}), "excludes 0"),
    (dict(state_bounds={"pz": (-20.0, -15.0)}), "outside its bound"),
    (dict(state_bounds={"nope": (0.0, 1.0)}), "unknown name"),
    (dict(obstacles=(Sphere((0.0, 0.0, -10.0), 1.0),)), "lies inside sphere"),
    (dict(speed_max_m_s=-1.0), "positive"),
])
def test_contradicting_inputs_are_one_line_errors(change, message):
    with pytest.raises(PlanningInputError, match=message) as err:
        point_mass_problem(**change)
    assert err.value.exit_code == 2 and "\n" not in str(err.value)


def test_an_extended_transcription_is_the_one_built_with_its_checks_at_once():
    # the exchange extends the last round's NLP (planner.stages.ipopt_functions reuses
    # its rows' derivatives): it must be the same NLP as one built from scratch
    from planner.examples import example
    from planner.stages import ipopt_functions

    ex = example("paper-2")
    problem, method = ex.build(), Method(mesh=Mesh(4, 5), **ex.method)
    rng = np.random.default_rng(7)
    first = [np.sort(rng.uniform(-1.0, 1.0, 2)) for _ in range(4)]
    first[1] = np.append(first[1], 1.0)  # an element's end node too
    second = [np.sort(rng.uniform(-1.0, 1.0, 1)) for _ in range(4)]
    at_once = Transcription(problem, method, None, [first, second])
    grown = Transcription(problem, method).extended(first).extended(second)
    assert grown.row_blocks == at_once.row_blocks
    assert np.array_equal(grown.lbg, at_once.lbg) and np.array_equal(grown.ubg, at_once.ubg)
    assert np.array_equal(grown.c0_mask, at_once.c0_mask)
    x = at_once.w0 * (1.0 + 0.01 * rng.normal(size=at_once.w0.size))
    for name in ("nlp", "nlp_c0"):
        nlp_a, nlp_b = getattr(at_once, name), getattr(grown, name)
        lam = rng.normal(size=int(nlp_a["g"].shape[0]))
        _, fa = ipopt_functions(at_once, nlp_a)
        _, fb = ipopt_functions(grown, nlp_b)
        for key in ("grad_f", "jac_g"):
            for u, v in zip(fa[key](x, []), fb[key](x, []), strict=True):
                assert float(ca.norm_inf(u - v)) == 0.0, key
        # against CasADi's own Hessian of the Lagrangian (the one nlpsol makes itself)
        F = ca.Function("nlp", [nlp_a["x"]], [nlp_a["f"], nlp_a["g"]], ["x"],
                        ["f", "g"]).expand()
        H = F.factory("h", ["x", "lam:f", "lam:g"], ["triu:hess:gamma:x:x"],
                      {"gamma": ["f", "g"]})(x, 1.0, lam)
        mine = fb["hess_lag"](x, [], 1.0, lam)
        assert float(ca.norm_inf(mine - H)) <= 1e-9 * max(1.0, float(ca.norm_inf(H)))
