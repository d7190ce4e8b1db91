import numpy as np
import pytest
from numpy.polynomial import legendre as L

from planner import lgl

pytestmark = pytest.mark.offline


@pytest.mark.parametrize("n", [1, 2, 5, 20, 60, 80, 120])
def test_nodes_are_the_ends_and_the_roots_of_the_legendre_derivative(n):
    tau = lgl.nodes(n)
    assert tau[0] == -1.0 and tau[-1] == 1.0
    assert np.all(np.diff(tau) > 0)
    if n >= 2:
        interior = np.sort(L.legroots(L.legder([0] * n + [1])))
        np.testing.assert_allclose(tau[1:-1], interior, atol=1e-12)


@pytest.mark.parametrize("n", [1, 3, 10, 60, 120])
def test_weights_sum_to_two_and_match_the_closed_form(n):
    tau, w = lgl.nodes(n), lgl.weights(n)
    assert w.sum() == pytest.approx(2.0, abs=1e-13)
    ln = L.legval(tau, [0] * n + [1])
    np.testing.assert_allclose(w, 2.0 / (n * (n + 1) * ln**2), rtol=1e-10)


@pytest.mark.parametrize("n", [4, 11, 60])
def test_quadrature_is_exact_to_degree_2n_minus_1_and_not_beyond(n):
    tau, w = lgl.nodes(n), lgl.weights(n)
    for degree in range(2 * n):
        exact = 0.0 if degree % 2 else 2.0 / (degree + 1)
        assert w @ tau**degree == pytest.approx(exact, abs=1e-12)
    # Degree 2N is where it stops: the rule gives 2/N for the integral of L_N^2, not 2/(2N+1).
    ln = L.legval(tau, [0] * n + [1])
    assert w @ ln**2 == pytest.approx(2.0 / n, rel=1e-10)


@pytest.mark.parametrize("n", [3, 20, 60, 120])
def test_differentiation_matrix_is_exact_on_polynomials_up_to_degree_n(n):
    tau = lgl.nodes(n)
    d = lgl.differentiation_matrix(tau)
    rng = np.random.default_rng(n)
    coef = rng.normal(size=n + 1)
    p = np.polynomial.Polynomial(coef)
    scale = np.max(np.abs(p.deriv()(tau)))
    np.testing.assert_allclose(d @ p(tau), p.deriv()(tau), atol=1e-9 * n * scale)
    assert d[0, 0] == pytest.approx(-n * (n + 1) / 4)
    assert d[-1, -1] == pytest.approx(n * (n + 1) / 4)


def test_galerkin_matrix_is_weighted_collocation_and_sums_by_parts():
    e = lgl.LGL.of_degree(60)
    phi_at_nodes = np.eye(61)  # phi_i(tau_k) = delta_ik
    quadrature = np.einsum("ik,kj,k->ij", phi_at_nodes, e.d, e.w)
    np.testing.assert_allclose(e.galerkin_matrix(), quadrature, atol=1e-13)
    sbp = e.galerkin_matrix() + e.galerkin_matrix().T
    expected = np.zeros((61, 61))
    expected[0, 0], expected[-1, -1] = -1.0, 1.0
    np.testing.assert_allclose(sbp, expected, atol=1e-10)


def test_interpolation_returns_node_values_exactly_and_converges_spectrally():
    f = lambda x: np.exp(np.sin(3 * x))  # noqa: E731  smooth, not a polynomial
    x = np.linspace(-1, 1, 1001)
    errors = []
    for n in (8, 16, 32, 48):
        tau = lgl.nodes(n)
        assert np.array_equal(lgl.evaluate(tau, f(tau), tau), f(tau))
        errors.append(np.max(np.abs(lgl.evaluate(tau, f(tau), x) - f(x))))
    assert errors[-1] < 1e-13
    assert errors[1] < errors[0] * 1e-2 and errors[2] < errors[1] * 1e-3


def test_derivatives_at_arbitrary_points_are_exact_for_polynomials():
    n = 12
    tau = lgl.nodes(n)
    p = np.polynomial.Polynomial(np.arange(1.0, n + 2))
    x = np.linspace(-1, 1, 77)
    for r in (1, 2, 3):
        ref = p.deriv(r)(x)
        np.testing.assert_allclose(lgl.evaluate(tau, p(tau), x, r), ref,
                                   atol=1e-9 * np.max(np.abs(ref)))
