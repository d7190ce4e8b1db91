"""The seed's paper-2 example on HeLion, solved once per session (tests/planner/conftest.py), and
what both examples share. paper-1 is in test_example_paper1.py: one file per solve, so
that make test's two offline workers (one file each at a time) can solve them side by
side."""

import numpy as np
import pytest

from planner.examples import EXAMPLES, example
from planner.models.helion import HelionModel
from planner.plan import plan_from_dict
from planner.problem import PlanningInputError

pytestmark = [pytest.mark.offline, pytest.mark.slow(rank=1)]

PAPER_2_BOUND_S = 18.8490712  # jerk-limited rest-to-rest, tests/planner/test_transcription.py


@pytest.fixture(scope="session")
def paper_2(paper2_plan):
    # `mintraj plan --example paper-2` (tests/planner/conftest.py): the same solve and
    # validation as _solve, through the CLI
    return paper2_plan


def test_unknown_example_is_a_bad_input():
    with pytest.raises(PlanningInputError, match="paper-1, paper-2"):
        example("paper-3")


def test_examples_fly_north_hover_to_hover():
    for name in ("paper-1", "paper-2"):
        p = EXAMPLES[name].build()
        d = p.goal_state[:3] - p.start_state[:3]
        assert d[0] > 0 and d[1] == 0 and d[2] == 0
    assert EXAMPLES["paper-1"].build().distance_m == 70.0
    assert EXAMPLES["paper-2"].build().distance_m == 50.0


def test_paper_2_converges_to_no_less_than_the_bound(paper_2):
    assert paper_2.converged
    assert paper_2.tf_s >= PAPER_2_BOUND_S * (1 - 1e-7)
    assert paper_2.tf_s <= PAPER_2_BOUND_S * 1.005  # within 0.5 %


@pytest.mark.xfail(strict=True, reason="on 12 x 5 with the bound exchange 0.20 % above the "
                   "bound; the plain command's self-refinement (12 x 5 -> 16 x 5) 0.16 % "
                   "(BENCHMARKS.md); issue 19's 0.1 % is not met")
def test_paper_2_example_alone_is_within_a_tenth_of_a_percent_of_the_bound(paper_2):
    assert paper_2.tf_s <= PAPER_2_BOUND_S * 1.001


def test_paper_2_loses_its_time_over_the_bound_at_the_hovers_not_in_between(paper_2):
    # Where the 0.25 % goes: the plan's time to reach each distance north, against the
    # jerk-limited bound's. Between 10 m and 40 m (full acceleration, cruise, the start
    # of braking) the two run at the same pace, so the lag is what the first metres
    # cost; the rest is the arrival into the exact hover trim. Both ends are where the
    # point mass switches jerk instantly and HeLion's jerk (about g times the pitch
    # rate) must build up through flapping and the rate-limited cyclic.
    from planner.kinematics import jerk_limited_profile, lag_behind_profile_s

    bound = jerk_limited_profile(50.0, 3.8, 0.8, 0.85)
    lags = [lag_behind_profile_s(paper_2, bound, s) for s in (10.0, 20.0, 30.0, 40.0)]
    assert max(lags) - min(lags) < 0.002, lags
    start_cost = lags[0]
    end_cost = (paper_2.tf_s - bound.duration_s) - lags[-1]
    assert 0.0 < start_cost < 0.04 and 0.0 < end_cost < 0.04, (start_cost, end_cost)


def test_paper_2_north_jerk_builds_no_faster_than_the_rate_limited_cyclic_allows(paper_2):
    # Why the start hover costs time. Near hover the north acceleration is about
    # -g (theta + a_s) (the thrust tilted by pitch and longitudinal flap), so its jerk is
    # -g (q + a_s'), and by the flap equation (helion-model.md, K_sb = 1) q + a_s' =
    # -a_s / tau + ((A_lon + C_lon) / tau) delta_lon + A_bs b_s, zero at trim. With the
    # flaps still at trim, the north jerk can only grow as fast as delta_lon moves:
    # g (A_lon + C_lon) / tau x 0.12 /s = 9.781 x 2.592 x 0.12 = 3.04 m/s^3 per second,
    # 0.28 s to reach 0.85 m/s^3. The point mass takes no time. The plan meanwhile
    # climbs on the collective, whose thrust answers at once, so that |J| = |V''| is
    # near its bound from t = 0 while the north jerk builds.
    snap_limit = 9.781 * (0.21 + 0.56) / 0.2971 * 0.12
    t = np.linspace(0.0, 0.3, 301)
    jerk = paper_2.position_ned_m(t, derivative=3)
    north_snap = np.gradient(jerk[:, 0], t)
    assert north_snap.max() <= 1.1 * snap_limit, north_snap.max()
    assert np.linalg.norm(jerk[0]) > 0.6  # the collective fills the jerk budget at once
    assert jerk[0, 2] < -0.5               # upward (NED down negative)


def test_paper_2_buys_its_time_over_the_bound_with_the_longitudinal_cyclic_rate(paper_2):
    # The multipliers' account (solver.limit_sensitivity_s, d t_f / d ln(limit)): more
    # of any limit never costs time (first order), and of the four control rates the
    # longitudinal cyclic's is worth the most, as the north-jerk test above explains.
    sens = paper_2.solver["limit_sensitivity_s"]
    rates = {n: sens[f"d({n})/dt"] for n in ("delta_col", "delta_lat", "delta_lon",
                                              "delta_ped")}
    assert set(sens) == {"speed", "a", "J", *(f"d({n})/dt" for n in rates)}
    assert max(sens.values()) <= 1e-6, sens
    assert min(rates, key=lambda n: rates[n]) == "delta_lon", rates
    assert rates["delta_lon"] < 2.0 * sum(rates.values()) / 4, rates  # over twice the mean


def test_paper_2_ends_at_the_table_4_trim(paper_2):
    trim0 = HelionModel().hover_trim((0.0, 0.0, -10.0))
    trim1 = HelionModel().hover_trim((50.0, 0.0, -10.0))
    np.testing.assert_allclose(paper_2.start_state, trim0.state, atol=1e-9)
    np.testing.assert_allclose(paper_2.final_state, trim1.state, atol=1e-9)
    np.testing.assert_allclose(paper_2.segments[0].controls[0], trim0.control, atol=1e-9)
    np.testing.assert_allclose(paper_2.segments[-1].controls[-1], trim1.control, atol=1e-9)


def test_paper_2_holds_its_control_rate_and_speed_bounds_within_a_few_percent(paper_2):
    dense = paper_2.validation["dense_excess"]
    for name in ("speed", "d(delta_col)/dt", "d(delta_lat)/dt", "d(delta_lon)/dt",
                 "d(delta_ped)/dt", "delta_col", "delta_lat", "delta_lon", "delta_ped",
                 "phi", "theta", "u", "v", "w", "p", "q", "r"):
        assert dense[name] < 0.05, name


def test_paper_2_holds_speed_a_and_j_between_the_nodes_within_one_percent(paper_2):
    # Before the true a and J of the velocity polynomials were bounded between the
    # nodes (and J = |V''| at the hover ends), J broke its bound by 48 % near hover.
    dense = paper_2.validation["dense_excess"]
    assert max(dense["speed"], dense["a"], dense["J"]) <= 0.01, dense


def test_paper_2_meets_the_dense_and_rk_targets(paper_2):
    assert max(paper_2.validation["dense_excess"].values()) <= 0.01
    assert paper_2.validation["rk_max_position_deviation_m"] <= 0.05


def test_paper_2_acceleration_and_jerk_vectors_by_the_models_equations(paper_2):
    mk = paper_2.validation["model_kinematics"]
    # |d|V|/dt| <= |A| everywhere, and a reaches its bound: so does the vector
    assert mk["accel_vector_max_m_s2"] >= 0.8 * (1 - 1e-3)
    # The limit is on d2|V|/dt2, not on the jerk vector: at the joints the control rates
    # switch, and with them the jerk across the path (2.6 m/s^3 measured, at 14.57 s,
    # sideways and down at 3 m/s), where it does not change the speed.
    assert mk["jerk_vector_max_m_s3"] > 2 * 0.85
    assert mk["excess"]["speed"] <= 0.01 and mk["excess"]["a"] <= 0.01


def test_paper_2_beats_the_straight_line_by_north_motion_the_speeds_limits_do_not_see(
        paper_2):
    # README, "Where paper-2's 0.25 % goes": the LP's straight line needs 1.47 % more
    # than the bound; the plan needs 0.25 % because near the hovers, where its velocity is
    # still mostly a climb or a sink, its north acceleration and jerk exceed the limits
    # that its speed's a and J hold (measured 0.912 m/s^2 and 1.54 m/s^3), and away from
    # the hovers they do not (the model's 2-3 % J excess aside)
    from planner.validate import model_motion

    t = np.linspace(0.0, paper_2.tf_s, 4001)
    _, A, J = model_motion(paper_2, HelionModel(), t)
    near = (t < 3.0) | (t > paper_2.tf_s - 3.0)
    assert np.max(np.abs(A[near, 0])) > 0.8 * 1.08
    assert np.max(np.abs(J[near, 0])) > 0.85 * 1.5
    assert np.max(np.abs(A[~near, 0])) < 0.8 * 1.01
    # 0.897 m/s^3 (5.5 % over) on 12 x 5 with the bound exchange's check points, where
    # 5 dense points in every interval kept it under 5 % (2026-12-22)
    assert np.max(np.abs(J[~near, 0])) < 0.85 * 1.07


@pytest.mark.xfail(strict=True, reason="known gap (docs/planner.md, the verdict): by the "
                   "model's equations paper-2's J is over its bound by more than 1 % where "
                   "its polynomials' is under 1 % (they meet f only at the nodes)")
def test_paper_2_holds_j_within_one_percent_by_the_models_equations(paper_2):
    assert paper_2.validation["model_kinematics"]["excess"]["J"] <= 0.01


def test_paper_2_warm_start_from_its_own_plan_is_its_optimum_again(paper_2):
    # planner.refine's warm start on HeLion: the plan's polynomials back at its own
    # nodes, the inflow unknowns from the model and s, a, J rebuilt from the states,
    # in HeLion's scaling; every row holds as IPOPT left it (its tolerance 1e-8,
    # scaled rows; the dense rows' slack was 1e-9 inside).
    import casadi as ca

    from planner.problem import Method
    from planner.refine import refined_fractions, warm_start
    from planner.transcription import Transcription

    ex = EXAMPLES["paper-2"]
    problem = ex.build()
    tr = Transcription(problem, Method(mesh=ex.mesh, **ex.method),
                       refined_fractions(paper_2, ()))
    w = warm_start(tr, paper_2)
    rows = np.asarray(ca.Function("g", [tr.w], [tr.nlp["g"]])(w)).reshape(-1)
    violation = np.maximum(tr.lbg - rows, rows - tr.ubg)
    violation[tr.fix_slice] = 0.0
    assert tr.layout.n_algebraic > 0  # HeLion's inflow unknowns are part of it
    assert np.max(violation) < 1e-5


def test_paper_2_plan_file_round_trips_with_its_validation(paper_2):
    back = plan_from_dict(paper_2.to_dict())
    assert back.validation == paper_2.to_dict()["validation"]
    assert back.problem["kinematic_bound_s"] == pytest.approx(PAPER_2_BOUND_S, abs=1e-6)
    assert back.solver["name"] == "ipopt" and back.solver["success"]


def test_paper_2_rk_deviation_under_its_own_controls_is_decimetres_at_most(paper_2):
    # Under the element polynomials the transcription solved for; the seed's cubic
    # spline through the node controls is reported beside it and is what an open-loop
    # unstable vehicle does with a different control, so it is only required to exist.
    v = paper_2.validation
    assert v["rk_max_position_deviation_m"] <= 0.25
    assert v["rk_cubic_spline_deviation_m"] > 0.0


def _position_rate_jumps_m_s(plan):
    """|d(position)/dt left - right| at each element joint, from the plan file's node
    values (the derivative of each segment's own polynomial, at its own end)."""
    from planner import lgl

    ends = []
    for seg in plan.segments:
        d = lgl.differentiation_matrix(seg.tau) * 2.0 / (seg.t_s[-1] - seg.t_s[0])
        rates = d @ seg.states[:, :3]
        ends.append((rates[0], rates[-1]))
    return np.array([np.linalg.norm(ends[k][1] - ends[k + 1][0])
                     for k in range(len(ends) - 1)])


def test_paper_2_position_does_not_kink_at_the_joints(paper_2):
    # The assembled Galerkin form leaves position derivatives free to jump at element
    # joints; unpriced (kink_weight 0), paper-2's jump up to 1.44 m/s (a lateral zig-zag
    # a quadrotor flew). The example's kink_weight (1e-3) brings them to ~0.06 m/s.
    jumps = _position_rate_jumps_m_s(paper_2)
    assert len(jumps) == len(paper_2.segments) - 1 > 0
    assert jumps.max() <= 0.2, jumps
