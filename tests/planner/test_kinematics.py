import numpy as np
import pytest

from planner import kinematics

pytestmark = pytest.mark.offline


def test_paper_2_bound_is_the_closed_form_sum():
    t = kinematics.rest_to_rest_time_s(50.0, 3.8, 0.8, 0.85)
    assert t == pytest.approx(50 / 3.8 + 3.8 / 0.8 + 0.8 / 0.85, abs=1e-12)
    assert t == pytest.approx(18.8490712, abs=1e-7)


def test_bound_agrees_with_ruckig():
    ruckig = pytest.importorskip("ruckig")
    for distance, v, a, j in [(50.0, 3.8, 0.8, 0.85), (70.0, 4.0, 2.0, 5.0),
                              (3.0, 3.8, 0.8, 0.85), (0.2, 3.8, 0.8, 0.85)]:
        inp = ruckig.InputParameter(1)
        inp.current_position, inp.target_position = [0.0], [distance]
        inp.max_velocity, inp.max_acceleration, inp.max_jerk = [v], [a], [j]
        traj = ruckig.Trajectory(1)
        assert ruckig.Ruckig(1).calculate(inp, traj) == ruckig.Result.Working
        assert kinematics.rest_to_rest_time_s(distance, v, a, j) == pytest.approx(
            traj.duration, rel=1e-9)


@pytest.mark.parametrize("distance", [50.0, 3.0, 0.2])
def test_profile_respects_every_limit_and_ends_at_rest(distance):
    p = kinematics.jerk_limited_profile(distance, 3.8, 0.8, 0.85)
    t = np.linspace(0, p.duration_s, 20001)
    s, v, a, j = p.sample(t)
    assert s[-1] == pytest.approx(distance, abs=1e-9)
    assert v[-1] == pytest.approx(0.0, abs=1e-9) and a[-1] == pytest.approx(0.0, abs=1e-9)
    assert np.max(v) <= 3.8 + 1e-12 and np.max(np.abs(a)) <= 0.8 + 1e-12
    assert np.max(np.abs(j)) <= 0.85 + 1e-12
    np.testing.assert_allclose(np.gradient(s, t), v, atol=1e-3)


def test_bad_limits_are_refused_with_the_name():
    with pytest.raises(ValueError, match="a_max_m_s2"):
        kinematics.jerk_limited_profile(50.0, 3.8, 0.0, 0.85)
