import math

import casadi as ca
import numpy as np
import pytest

from planner.models.base import VehicleModel
from planner.models.helion import CONTROL_NAMES, STATE_NAMES, HelionModel

pytestmark = [pytest.mark.offline, pytest.mark.slow(rank=7)]

# Seed paper, Table 4, with the a_s/b_s relabelling (reference/helion-model.md) and the
# control order (delta_col, delta_lat, delta_lon, delta_ped) of DESIGN.md's seed errata.
TABLE_4 = {"phi": 0.038944, "theta": 0.0008856, "b_s": 0.0049121, "a_s": -0.00087278,
           "delta_col": -0.17461, "delta_lat": 0.0061268, "delta_lon": -0.0025549}


@pytest.fixture(scope="module")
def model():
    return HelionModel()


@pytest.fixture(scope="module")
def trim(model):
    return model.hover_trim()


def test_helion_is_a_vehicle_model_with_names_by_meaning(model):
    assert isinstance(model, VehicleModel)
    assert model.name == "helion"
    assert model.state_names == STATE_NAMES and len(STATE_NAMES) == 15
    assert model.state_names[12:14] == ("a_s", "b_s")
    assert model.control_names == CONTROL_NAMES


def test_hover_trim_reproduces_table_4_within_half_a_percent(model, trim):
    assert trim.residual < 1e-12
    values = dict(zip(model.state_names, trim.state, strict=True))
    values.update(zip(model.control_names, trim.control, strict=True))
    for name, paper in TABLE_4.items():
        assert values[name] == pytest.approx(paper, rel=5e-3), name
    for name in ("u", "v", "w", "p", "q", "r", "psi"):
        assert values[name] == 0.0
    assert values["delta_ped"] == 0.0


def test_hover_trim_is_placed_where_asked(model):
    t = model.hover_trim((3.0, -2.0, -10.0), yaw_rad=0.1)
    np.testing.assert_allclose(t.state[:3], [3.0, -2.0, -10.0])
    assert t.state[8] == pytest.approx(0.1)
    assert t.residual < 1e-12


def test_open_loop_rk4_from_trim_stays_at_trim_for_two_seconds(model, trim):
    x = trim.state.copy()
    dt = 0.005
    for _ in range(400):
        k1 = model.f_numeric(x, trim.control)
        k2 = model.f_numeric(x + dt / 2 * k1, trim.control)
        k3 = model.f_numeric(x + dt / 2 * k2, trim.control)
        k4 = model.f_numeric(x + dt * k3, trim.control)
        x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    np.testing.assert_allclose(x, trim.state, atol=1e-9)


def test_trim_lies_inside_table_3(model, trim):
    b = model.default_bounds()
    for name, value in zip(model.state_names, trim.state, strict=True):
        lo, hi = b.state.get(name, (-math.inf, math.inf))
        assert lo <= value <= hi, name
    for name, value in zip(model.control_names, trim.control, strict=True):
        lo, hi = b.control[name]
        assert lo <= value <= hi, name
    assert b.control["delta_col"] == (-0.28167, -0.086355)
    assert b.state["phi"] == (-0.18, 0.18) and b.state["pz"][1] == 0.0


def _envelope_samples(model, trim, count, seed):
    rng = np.random.default_rng(seed)
    b = model.default_bounds()
    out = []
    for _ in range(count):
        x = trim.state.copy()
        for i, name in enumerate(model.state_names[3:12], start=3):
            lo, hi = b.state[name]
            x[i] = rng.uniform(lo, hi)
        x[12:14] = rng.uniform(-0.03, 0.03, 2)
        x[14] = rng.uniform(-0.05, 0.05)
        u = np.array([rng.uniform(*b.control[n]) for n in model.control_names])
        wind = rng.uniform(-5.0, 5.0, 3)
        out.append((x, u, wind))
    return out


def test_inflow_solves_the_source_equations_over_the_envelope(model, trim):
    """v_i = sqrt(sqrt(nu^2 + (T / 2 rho A)^2) - nu) with T from blade elements, both rotors."""
    P = model.params
    for x, u, wind in _envelope_samples(model, trim, 200, seed=1):
        vi, vi_tr = np.asarray(model.inflow(x, u, wind)).reshape(-1)
        phi, th, psi = x[6:9]
        rot = np.array(ca.DM(_r_nb(phi, th, psi)))
        ua, va, wa = x[3:6] - rot.T @ wind
        p, q, r = x[9:12]
        a_s, b_s = x[12:14]
        # main rotor
        w_r = ua * a_s - va * b_s + wa
        w_bl = w_r + 2 / 3 * P.omega_mr_rad_s * P.r_mr_m * (P.k_col_rad * u[0] + P.theta_col0_rad)
        thrust = (w_bl - vi) * P.k_thrust_mr
        nu = (ua**2 + va**2 + w_r * (w_r - 2 * vi)) / 2
        t_sc = thrust / (2 * P.rho_kg_m3 * P.area_mr_m2)
        assert vi > 0
        assert vi == pytest.approx(math.sqrt(math.sqrt(nu**2 + t_sc**2) - nu), rel=1e-9,
                                   abs=1e-7)
        # tail rotor
        ped_act = P.k_i * x[14] + P.k_p * (P.k_a_rad_s * u[3] - r)
        v_tr = va - r * P.d_tr_m + p * P.h_tr_m
        v_bl = v_tr + 2 / 3 * P.omega_tr_rad_s * P.r_tr_m * (P.k_ped_rad * ped_act
                                                            + P.theta_ped0_rad)
        thrust_tr = (v_bl - vi_tr) * P.k_thrust_tr
        nu_tr = (ua**2 + v_tr * (v_tr - 2 * vi_tr) + (wa + q * P.d_tr_m) ** 2) / 2
        t_sc = thrust_tr / (2 * P.rho_kg_m3 * P.area_tr_m2)
        assert vi_tr > 0
        # abs: the reference formula itself cancels when a thrust is near zero
        assert vi_tr == pytest.approx(math.sqrt(math.sqrt(nu_tr**2 + t_sc**2) - nu_tr),
                                      rel=1e-9, abs=1e-7)


def _r_nb(phi, th, psi):
    c, s = math.cos, math.sin
    return [[c(th) * c(psi), s(phi) * s(th) * c(psi) - c(phi) * s(psi),
             c(phi) * s(th) * c(psi) + s(phi) * s(psi)],
            [c(th) * s(psi), s(phi) * s(th) * s(psi) + c(phi) * c(psi),
             c(phi) * s(th) * s(psi) - s(phi) * c(psi)],
            [-s(th), s(phi) * c(th), c(phi) * c(th)]]


def test_implicit_form_agrees_with_the_solved_form(model, trim):
    for x, u, wind in _envelope_samples(model, trim, 20, seed=2):
        z = model.inflow(x, u, wind, 0.05)
        xdot, res = model.f_implicit(x, u, z, wind, 0.05)
        np.testing.assert_allclose(np.asarray(xdot), np.asarray(model.f(x, u, wind, 0.05)),
                                   rtol=1e-9, atol=1e-9)
        assert float(ca.mmax(ca.fabs(res))) < 1e-8


def test_smooth_model_keeps_the_hover_trim_and_approaches_the_exact_one(model, trim):
    hover = np.asarray(model.f(trim.state, trim.control, None, 0.05)).reshape(-1)
    assert np.max(np.abs(hover)) < 1e-10
    diffs = []
    for eps in (0.1, 0.01, 0.001):
        d = 0.0
        for x, u, wind in _envelope_samples(model, trim, 30, seed=3):
            exact = np.asarray(model.f(x, u, wind, 0.0)).reshape(-1)
            smooth = np.asarray(model.f(x, u, wind, eps)).reshape(-1)
            d = max(d, float(np.max(np.abs(smooth - exact))))
        diffs.append(d)
    assert diffs[2] < diffs[0]
    assert diffs[2] < 1e-2


def test_symbolic_evaluation_gives_a_fast_step_function(model, trim):
    for sym in (ca.SX, ca.MX):
        x, u, w = sym.sym("x", 15), sym.sym("u", 4), sym.sym("w", 3)
        fun = ca.Function("f", [x, u, w], [model.f(x, u, w, smoothing=0.0)])
        out = np.asarray(fun(trim.state, trim.control, [1.0, 0.0, 0.0])).reshape(-1)
        assert out.shape == (15,)
        # a north wind (air moving north) drags a hovering, north-facing body north
        assert out[3] > 0.0
        # exact second derivatives exist for the smooth model
        h = ca.hessian(ca.sumsqr(model.f(x, u, w, smoothing=0.05)), x)[0]
        ca.Function("h", [x, u, w], [h])(trim.state, trim.control, [0, 0, 0])


def test_linearisation_at_hover_has_the_reference_poles(model, trim):
    # reference/helion-model.md: poles near -13.6, -8.4, -1.7 +- 16.3j, -1.7 +- 24.1j,
    # -0.73, -0.29, -0.03 and six near 0.
    x, u = ca.SX.sym("x", 15), ca.SX.sym("u", 4)
    jac = ca.Function("a", [x, u], [ca.jacobian(model.f(x, u), x)])
    poles = np.linalg.eigvals(np.asarray(jac(trim.state, trim.control)))
    expected = [-13.6, -8.4, -1.7 + 16.3j, -1.7 - 16.3j, -1.7 + 24.1j, -1.7 - 24.1j,
                -0.73, -0.29, -0.03]
    for pole in expected:
        assert np.min(np.abs(poles - pole)) < 0.1 + 0.01 * abs(pole), pole
    assert np.sum(np.abs(poles) < 1e-3) == 6  # "near 0": weakly (un)damped u, v
