"""planner.validate's kinematics by the model's own equations: exact_motion's A and J are
the time derivatives of V and A along a trajectory of the exact model."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from planner.models.helion import HelionModel
from planner.validate import exact_motion

pytestmark = pytest.mark.offline

# per control (delta_col, delta_lat, delta_lon, delta_ped): amplitude, rad/s, phase
WAVE = np.array([[0.01, 2.0, 0.3], [0.015, 3.0, 1.1], [0.02, 2.5, 0.0], [0.01, 1.5, 2.0]])


def test_exact_motion_is_the_time_derivative_along_a_trajectory_of_the_exact_model():
    model = HelionModel()
    trim = model.hover_trim((0.0, 0.0, -10.0))

    def u(t):
        return trim.control + WAVE[:, 0] * np.sin(WAVE[:, 1] * t + WAVE[:, 2])

    def u_rate(t):
        return WAVE[:, 0] * WAVE[:, 1] * np.cos(WAVE[:, 1] * t + WAVE[:, 2])

    sol = solve_ivp(lambda t, x: model.f_numeric(x, u(t)), (0.0, 1.5), trim.state,
                    method="DOP853", rtol=1e-12, atol=1e-12, dense_output=True)
    assert sol.success

    def motion(t):
        t = np.atleast_1d(t)
        return exact_motion(model, sol.sol(t).T, np.array([u(s) for s in t]),
                            np.array([u_rate(s) for s in t]))

    t, h = np.linspace(0.2, 1.3, 12), 1e-3
    V, A, J = motion(t)
    Vp, Ap, _ = motion(t + h)
    Vm, Am, _ = motion(t - h)
    # a trajectory that moves: the check is not one of zeros
    assert np.max(np.linalg.norm(A, axis=1)) > 0.05
    assert np.max(np.linalg.norm(J, axis=1)) > 0.1
    # V: the position rows of f
    np.testing.assert_allclose(V, [model.f_numeric(x, u(s))[0:3]
                                   for x, s in zip(sol.sol(t).T, t, strict=True)], atol=1e-12)
    # central differences, O(h^2): 1e-6 of the magnitudes
    np.testing.assert_allclose((Vp - Vm) / (2 * h), A, atol=1e-5)
    np.testing.assert_allclose((Ap - Am) / (2 * h), J, atol=1e-4)


def test_rk_restarts_at_every_joint_so_a_jerk_switch_is_not_stepped_over():
    # The jerk-limited line as a plan: its polynomials are the profile exactly, its
    # controls (the jerk) jump at each phase joint. Integrated in one go, DOP853's steps
    # grew across whole phases and called this exact plan 10.9 m off its path.
    from planner.kinematics import straight_line_plan
    from planner.validate import validate_plan

    plan = straight_line_plan((0, 0, -5), (30, 10, -8), 3.8, 0.8, 0.85)
    v = validate_plan(plan)
    assert v["rk_max_position_deviation_m"] < 1e-6
    assert v["verdict"]["valid"], v["verdict"]["line"]
