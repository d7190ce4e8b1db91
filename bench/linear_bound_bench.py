"""What paper-2's limits cost a HeLion that flies a straight line: a global answer by LP.

The NLP's optima are local. For the hover-linearized longitudinal HeLion (states px, u,
theta, q, a_s; control delta_lon with paper-2's rate bound) flying north, with |V|, a and
J bounded on the north components (a straight line: there they are the speed's
derivatives), the minimum time is a linear program's: for a fixed t_f, the largest
distance north from hover to hover is an LP (exact zero-order-hold discretization of the
rate, N steps, every limit at every step, the jerk at both ends of each step), and the
distance grows with t_f, so bisection on t_f finds where it reaches 50 m. HiGHS solves
each LP to optimality: no local optima. The same LP on a triple integrator with its
snap bounded checks the construction (no snap bound: the closed-form bound) and shows
what the rate bound is: near hover the north jerk is -g (q + a_s'), whose rate-bounded
part is g (A_lon + C_lon) / tau * d(delta_lon)/dt (docs/planner-experiments.md, "Where
paper-2's 0.25 % goes"), a bound on the snap. Not a bound on the NLP's problem: there the
limits are on |V|'s derivatives, which 3-D motion near the hovers can keep below the
vectors (docs/planner-experiments.md).
"""

from __future__ import annotations

import time
from typing import Any

import casadi as ca
import numpy as np
import scipy.sparse as sp
from scipy.linalg import expm
from scipy.optimize import linprog

from planner.examples import paper_2
from planner.models.helion import HelionModel

STEPS = 600            # LP grid over t_f: 31 ms steps
TOLERANCE_S = 2e-5     # bisection stops when the bracket is this narrow
LON = ("px", "u", "theta", "q", "a_s")


class LinearChain:
    """x' = A x + B w, outputs v_N = Cv x, a_N = Ca x, J_N = Cj x + Ej w, x(0) = 0,
    x(t_f) = 0 but px; box bounds on x and on the input w."""

    def __init__(self, A: Any, B: Any, x_lo: Any, x_hi: Any, w_max: float) -> None:
        self.A, self.B = np.asarray(A, float), np.asarray(B, float)
        self.Cv = self.A[0:1]
        self.Ca = self.Cv @ self.A
        self.Cj, self.Ej = self.Ca @ self.A, self.Ca @ self.B
        assert np.allclose(self.Cv @ self.B, 0.0)  # so that a = Ca x, without w
        self.x_lo, self.x_hi, self.w_max = np.asarray(x_lo), np.asarray(x_hi), w_max

    def max_distance_m(self, tf_s: float, steps: int, v_max: float, a_max: float,
                       j_max: float) -> float:
        n = self.A.shape[0]
        M = expm(np.block([[self.A, self.B], [np.zeros((1, n + 1))]]) * (tf_s / steps))
        Ad, Bd = sp.csr_matrix(M[:n, :n]), sp.csr_matrix(M[:n, n:])
        nz = n * (steps + 1)
        next_, this = (sp.hstack([sp.csr_matrix((steps, 1)), sp.identity(steps)]),
                       sp.hstack([sp.identity(steps), sp.csr_matrix((steps, 1))]))
        a_eq = sp.hstack([sp.kron(next_, sp.identity(n)) - sp.kron(this, Ad),
                          -sp.kron(sp.identity(steps), Bd)])
        rows, ub = [], []
        nodes = sp.identity(steps + 1)
        for C, lim in ((self.Cv, v_max), (self.Ca, a_max)):
            blk = sp.hstack([sp.kron(nodes, sp.csr_matrix(C)), sp.csr_matrix((steps + 1, steps))])
            rows += [blk, -blk]
            ub += [np.full(steps + 1, lim)] * 2
        for pick in (this, next_):   # the jerk at both ends of each step, w held
            blk = sp.hstack([sp.kron(pick, sp.csr_matrix(self.Cj)),
                             sp.kron(sp.identity(steps), sp.csr_matrix(self.Ej))])
            rows += [blk, -blk]
            ub += [np.full(steps, j_max)] * 2
        lo, hi = np.tile(self.x_lo, steps + 1), np.tile(self.x_hi, steps + 1)
        lo[:n] = hi[:n] = 0.0              # hover at the start
        lo[-n:] = hi[-n:] = 0.0            # and at the goal, but for the distance
        lo[-n], hi[-n] = -np.inf, np.inf
        lo = np.concatenate([lo, np.full(steps, -self.w_max)])  # inf: unbounded
        hi = np.concatenate([hi, np.full(steps, self.w_max)])
        bounds = [(None if np.isinf(a) else a, None if np.isinf(b) else b)
                  for a, b in zip(lo, hi, strict=True)]
        cost = np.zeros(nz + steps)
        cost[nz - n] = -1.0                # maximise px(t_f)
        args = {"A_ub": sp.vstack(rows).tocsr(), "b_ub": np.concatenate(ub),
                "A_eq": a_eq.tocsr(), "b_eq": np.zeros(n * steps), "bounds": bounds}
        # HiGHS (scipy 1.17) now and then ends one of these LPs with its status unset
        # (seen with each method, on different LPs); another of its methods solves it
        for method, options in (("highs", {}), ("highs-ipm", {"presolve": False}),
                                ("highs-ds", {"presolve": False}), ("highs-ipm", {})):
            res = linprog(cost, method=method, options=options, **args)
            if res.status == 0:
                break
        else:
            raise RuntimeError(f"LP at t_f = {tf_s:.5f} s: {res.message}")
        return float(-res.fun)

    def min_time_s(self, distance_m: float, lo_s: float, hi_s: float, v_max: float,
                   a_max: float, j_max: float, steps: int = STEPS,
                   tolerance_s: float = TOLERANCE_S) -> float:
        """The least t_f in [lo_s, hi_s] whose largest distance reaches ``distance_m``."""
        for _ in range(60):
            mid = 0.5 * (lo_s + hi_s)
            if self.max_distance_m(mid, steps, v_max, a_max, j_max) >= distance_m:
                hi_s = mid
            else:
                lo_s = mid
            if hi_s - lo_s < tolerance_s:
                break
        return hi_s


def point_mass(snap_max: float | None) -> LinearChain:
    """Position, velocity, acceleration (and the jerk, when its rate is bounded) north;
    the input is the jerk (``snap_max`` None) or the snap."""
    n = 3 if snap_max is None else 4
    A = np.diag(np.ones(n - 1), 1)
    B = np.zeros((n, 1))
    B[-1, 0] = 1.0
    return LinearChain(A, B, np.full(n, -np.inf), np.full(n, np.inf),
                       np.inf if snap_max is None else snap_max)


def helion_longitudinal(rate_max: float) -> tuple[LinearChain, float]:
    """The chain, and the north jerk per unit of delta_lon (m/s^3), direct: times the
    rate bound, a bound on the snap."""
    model = HelionModel()
    trim = model.hover_trim((0.0, 0.0, -10.0))
    bounds = model.default_bounds()
    xs, us = ca.SX.sym("x", 15), ca.SX.sym("u", 4)
    f = model.f(xs, us, None, 0.0)
    jac = ca.Function("hover_jacobians", [xs, us], [ca.jacobian(f, xs), ca.jacobian(f, us)])
    Ax, Bu = (np.asarray(m_) for m_ in jac(trim.state, trim.control))
    idx = [model.state_names.index(n) for n in LON]
    lon = model.control_names.index("delta_lon")
    n = len(idx)
    A = np.zeros((n + 1, n + 1))       # deviations from trim, delta_lon appended
    A[:n, :n] = Ax[np.ix_(idx, idx)]
    A[:n, n] = Bu[idx, lon]
    B = np.zeros((n + 1, 1))
    B[n, 0] = 1.0
    trim_x = np.r_[trim.state[idx], trim.control[lon]]
    box = [bounds.state.get(name, (-np.inf, np.inf)) for name in LON]
    box.append(bounds.control["delta_lon"])
    x_lo = np.array([b[0] for b in box]) - trim_x
    x_hi = np.array([b[1] for b in box]) - trim_x
    x_lo[0], x_hi[0] = -np.inf, np.inf
    chain = LinearChain(A, B, x_lo, x_hi, rate_max)
    return chain, float(abs(chain.Cj[0, n]))


def run() -> str:
    problem = paper_2()
    bound = problem.kinematic_bound_s()
    v, a, j = problem.speed_max_m_s, problem.accel_max_m_s2, problem.jerk_max_m_s3
    assert bound is not None and v is not None and a is not None and j is not None
    rate = problem.control_rate_bounds["delta_lon"][1]
    _, gain = helion_longitudinal(rate)
    snap = gain * rate
    rows = []

    def row(label: str, chain: LinearChain) -> None:
        t0 = time.perf_counter()
        tf = chain.min_time_s(problem.distance_m, bound * 0.999, bound * 1.03, v, a, j)
        rows.append(f"| {label} | {tf:.4f} | {100 * (tf / bound - 1):.3f} | "
                    f"{time.perf_counter() - t0:.1f} |")
        print(f"  {label}: {tf:.4f} s", flush=True)

    row("point mass (the construction's check: the bound)", point_mass(None))
    row(f"point mass, snap <= {snap:.2f} m/s^4 (HeLion's rate bound, as a snap bound)",
        point_mass(snap))
    for scale in (1.0, 1.25, 3.0, 10.0):
        label = ("HeLion longitudinal, linearized at hover, d(delta_lon)/dt as posed"
                 if scale == 1.0 else f"the same, d(delta_lon)/dt x{scale:g}")
        row(label, helion_longitudinal(rate * scale)[0])
    lines = [
        "### Straight-line bound for HeLion (LP, global for the linearized model)",
        "",
        "bench/linear_bound_bench.py: the least t_f for 50 m north, hover to hover, under "
        "paper-2's |V|, a and J on the north components and its d(delta_lon)/dt bound, "
        "for the hover-linearized longitudinal HeLion (px, u, theta, q, a_s; delta_lon), "
        f"by bisection on LPs (HiGHS, {STEPS} steps, every limit at every step). "
        f"Jerk-limited bound {bound:.4f} s. Near hover the linearized north jerk holds "
        f"{gain:.2f} m/s^3 per unit of delta_lon directly (the flap equation's, through "
        f"a_s'), so the rate bound {rate:g} /s bounds the snap by {snap:.2f} m/s^4.",
        "",
        "| variant | t_f (s) | over bound (%) | wall (s) |",
        "|---|---|---|---|",
        *rows,
        "",
        "What the cyclic alone can do on a straight line, to first order about the hover. "
        "The NLP's plans (the gap table above) are well below it because paper-2's a and J "
        "bound the speed's derivatives: near the hovers, where the velocity is still mostly "
        "a climb or a sink, the plans' north acceleration and jerk exceed 0.8 and 0.85 while "
        "the speed's stay within them, which a straight line cannot do (docs/planner.md, "
        "Validation; docs/planner-experiments.md, \"Where paper-2's 0.25 % goes\").",
    ]
    return "\n".join(lines)
