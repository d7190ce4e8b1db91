"""Legendre-Gauss-Lobatto nodes, weights, differentiation and barycentric interpolation.

Pure NumPy. Everything here works on the reference interval tau in [-1, 1]; the
caller maps to time with t = t0 + (tau + 1) (t1 - t0) / 2.

Facts used (Canuto, Hussaini, Quarteroni, Zang, *Spectral Methods in Fluid Dynamics*,
1988, sec. 2.3; the seed paper, sec. 3):

* the N + 1 LGL nodes are -1, 1 and the N - 1 roots of L_N'(tau);
* the weights are w_k = 2 / (N (N + 1) L_N(tau_k)^2), and the rule is exact for
  polynomials of degree <= 2N - 1;
* d_ij = phi_j'(tau_i) differentiates any polynomial of degree <= N exactly at the
  nodes; its diagonal corners are -+N (N + 1) / 4.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]


def _legendre_and_derivative(n: int, x: FloatArray) -> tuple[FloatArray, FloatArray]:
    """L_n(x) and L_n'(x) by the three-term recurrence (stable for any n)."""
    p_prev = np.ones_like(x)
    if n == 0:
        return p_prev, np.zeros_like(x)
    p = x.copy()
    for k in range(2, n + 1):
        p_prev, p = p, ((2 * k - 1) * x * p - (k - 1) * p_prev) / k
    # (1 - x^2) L_n' = n (L_{n-1} - x L_n); only used away from the ends.
    with np.errstate(divide="ignore", invalid="ignore"):
        dp = n * (p_prev - x * p) / (1.0 - x * x)
    return p, dp


@lru_cache(maxsize=64)
def _nodes_and_weights(n: int) -> tuple[tuple[float, ...], tuple[float, ...]]:
    if n < 1:
        raise ValueError(f"LGL degree must be >= 1, got {n}")
    # Newton on (1 - x^2) L_N'(x) = 0 from the Chebyshev-Gauss-Lobatto points, using
    # the identity (x L_N - L_{N-1}) / ((N + 1) L_N) as the Newton step.
    x = -np.cos(np.pi * np.arange(n + 1) / n)
    x_prev = np.full_like(x, 2.0)
    for _ in range(100):
        if np.max(np.abs(x - x_prev)) <= 1e-16:
            break
        x_prev = x.copy()
        p_nm1 = np.ones_like(x)
        p_n = x.copy()
        for k in range(2, n + 1):
            p_nm1, p_n = p_n, ((2 * k - 1) * x * p_n - (k - 1) * p_nm1) / k
        x = x_prev - (x * p_n - p_nm1) / ((n + 1) * p_n)
    x[0], x[-1] = -1.0, 1.0
    x = 0.5 * (x - x[::-1])  # exact symmetry
    p_n, _ = _legendre_and_derivative(n, x)
    w = 2.0 / (n * (n + 1) * p_n * p_n)
    return tuple(float(v) for v in x), tuple(float(v) for v in w)


def nodes(n: int) -> FloatArray:
    """The N + 1 LGL nodes of degree ``n`` on [-1, 1], ascending. Shape (n + 1,)."""
    return np.array(_nodes_and_weights(n)[0])


def weights(n: int) -> FloatArray:
    """The LGL quadrature weights matching :func:`nodes`. Shape (n + 1,)."""
    return np.array(_nodes_and_weights(n)[1])


def barycentric_weights(tau: ArrayLike) -> FloatArray:
    """Barycentric weights lambda_j = 1 / prod_{k != j} (tau_j - tau_k) for any distinct nodes.

    Computed in logarithms and scaled to max |lambda| = 1, so that degree 120 neither
    overflows nor underflows (the scale cancels in every barycentric formula).
    """
    x = np.asarray(tau, dtype=float)
    diff = x[:, None] - x[None, :]
    np.fill_diagonal(diff, 1.0)
    if np.any(diff == 0.0):
        raise ValueError("interpolation nodes must be distinct")
    log_mag = -np.sum(np.log(np.abs(diff)), axis=1)
    sign = np.prod(np.sign(diff), axis=1)
    return np.asarray(sign * np.exp(log_mag - np.max(log_mag)), dtype=float)


def differentiation_matrix(tau: ArrayLike) -> FloatArray:
    """d_ij = phi_j'(tau_i) for the Lagrange basis on ``tau``. Shape (n + 1, n + 1).

    Off-diagonal entries from the barycentric form, the diagonal as minus the row sum
    (every row of d annihilates constants), which is the more accurate choice.
    """
    x = np.asarray(tau, dtype=float)
    lam = barycentric_weights(x)
    diff = x[:, None] - x[None, :]
    np.fill_diagonal(diff, 1.0)
    d = (lam[None, :] / lam[:, None]) / diff
    np.fill_diagonal(d, 0.0)
    np.fill_diagonal(d, -d.sum(axis=1))
    return np.asarray(d, dtype=float)


def interpolation_matrix(tau: ArrayLike, at: ArrayLike) -> FloatArray:
    """Matrix M with (M @ f) = p(at), p the polynomial through (tau_j, f_j). Shape (m, n + 1).

    Second (true) barycentric formula; a point that coincides with a node gets the unit
    row, so node values come back bit for bit.
    """
    x = np.asarray(tau, dtype=float)
    t = np.atleast_1d(np.asarray(at, dtype=float))
    lam = barycentric_weights(x)
    diff = t[:, None] - x[None, :]
    exact = diff == 0.0
    diff[exact] = 1.0
    terms = lam[None, :] / diff
    m = terms / terms.sum(axis=1, keepdims=True)
    rows = np.any(exact, axis=1)
    if np.any(rows):
        m[rows] = exact[rows].astype(float)
    return np.asarray(m, dtype=float)


@dataclass(frozen=True, eq=False)
class LGL:
    """Everything a transcription needs for one LGL element of degree ``n``.

    ``tau`` nodes (n + 1,), ``w`` weights (n + 1,), ``d`` differentiation matrix
    (n + 1, n + 1), ``lam`` barycentric weights (n + 1,).
    """

    n: int
    tau: FloatArray
    w: FloatArray
    d: FloatArray
    lam: FloatArray

    @staticmethod
    def of_degree(n: int) -> LGL:
        tau = nodes(n)
        return LGL(n=n, tau=tau, w=weights(n), d=differentiation_matrix(tau),
                   lam=barycentric_weights(tau))

    def galerkin_matrix(self) -> FloatArray:
        """The seed's D_ij = sum_k phi_i(tau_k) phi_j'(tau_k) w_k, by LGL quadrature.

        phi_i(tau_k) is the Kronecker delta, so the sum collapses to w_i d_ij: each
        Galerkin row is the collocation row scaled by its weight (exact, because the
        integrand phi_i phi_j' has degree 2N - 1).
        """
        return np.asarray(self.w[:, None] * self.d, dtype=float)


def evaluate(tau: ArrayLike, values: ArrayLike, at: ArrayLike, derivative: int = 0) -> FloatArray:
    """Evaluate (a derivative of) the interpolating polynomial of ``values`` at ``at``.

    ``values`` has shape (n + 1,) or (n + 1, k); the result has shape (m,) or (m, k).
    Derivatives are taken on the nodes with d (exact for a polynomial of degree <= n)
    and interpolated, which is exact too: p^(r) is itself a polynomial of degree < n.
    """
    x = np.asarray(tau, dtype=float)
    f = np.asarray(values, dtype=float)
    if derivative < 0:
        raise ValueError("derivative order must be >= 0")
    if derivative:
        d = differentiation_matrix(x)
        for _ in range(derivative):
            f = d @ f
    return np.asarray(interpolation_matrix(x, at) @ f, dtype=float)


def top_mode_row(n: int) -> FloatArray:
    """The row r with r @ values = the coefficient of L_n in the degree-n polynomial
    through ``values`` at the LGL nodes (the last row of the inverse Legendre
    Vandermonde matrix): the element's highest, most oscillating mode."""
    tau = nodes(n)
    vander = np.column_stack([_legendre_and_derivative(j, tau)[0] for j in range(n + 1)])
    return np.asarray(np.linalg.inv(vander)[-1], dtype=float)
