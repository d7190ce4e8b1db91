"""The rockit peer of the planner benchmark: mintraj's HeLion problem posed in rockit.

:func:`rockit_problem` poses the *same* minimum-time problem as
:class:`planner.transcription.Transcription` in rockit multiple shooting (explicit RK4,
one step per shooting interval, ``N`` equal intervals of a free final time):

* dynamics ``problem.model.f(x, u, wind, smoothing)`` with mintraj's smoothing width,
  pinned start and goal states, pinned hover controls, the state and control boxes, and
  the final time between 0.25 and 4 times the guess's (mintraj's element-duration box);
* controls as mintraj has them: where mintraj's controls are continuous (paper-2 with its
  control-rate bounds, and paper-1, which its example solves with
  ``continuous_controls=True``) the controls are rockit *states* driven by their rates as
  rockit controls, so the controls are piecewise linear (piecewise-constant rates), the
  rates are bounded by ``control_rate_bounds`` (exact on the whole interval) and the
  control states are pinned to the hover trim at both ends; otherwise the controls are
  rockit's piecewise-constant controls, the first interval's pinned to the start trim;
* the kinematic limits of the seed's eq. (1) on V = (u, v, w) (HeLion's body velocity:
  the frame rotation keeps |V|, so |V|, a = d|V|/dt and J = da/dt are those of the NED
  velocity): |V| <= speed_max; a = V.V'/|V| and J = ((V'.V' + V.V'') |V|^2 - (V.V')^2)
  / |V|^3 with V' from ``f`` and V'' = d(V')/d(x, u) (x', u') by CasADi's jacobian. The
  division by |V| is **multiplied out** as mintraj does (|V.V'| <= a_max |V|,
  |num| <= J_max |V|^3 written as two one-sided rows each, in units of the limits; not
  also divided by the guess's |V|^k, see below): nothing is singular at hover.
  They hold at the **shooting nodes** (rockit's ``grid="control"``; with M = 1 the
  integrator grid is the same), interior nodes only, because at the pinned hover ends
  |V| = 0 and a = 0 there; J at the two hover ends is |V''| (the limit of d2|V|/dt2 as
  |V| -> 0 with V' = 0), bounded as mintraj bounds it.

The guess is mintraj's (its jerk-limited kinematic guess at the nodes, hover-trim
controls, zero rates), the IPOPT options are mintraj's own
(:func:`planner.solve.solver_options`: tolerance, MUMPS, adaptive mu) with mintraj's
budget (1000 iterations, ``CAP_S`` of wall time), and the variables get mintraj's
per-name scales (rockit's ``scale=``).

:func:`validate_rockit` then checks rockit's answer where rockit does not look: it
re-integrates every interval from rockit's node state under rockit's own control
parametrisation with RK4 substeps and reports the largest relative excess over every
bound at the nodes and at the substep points (as mintraj's dense check does for its
polynomials), plus the gap between the re-integrated interval end and the next node
(what one RK4 step per interval leaves out).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from planner.problem import Method, Problem
from planner.solve import solver_options
from planner.transcription import (
    box_per_name,
    guess_profile,
    kinematic_guess,
    mesh_matrices,
    variable_scales,
)

# IPOPT wall-time cap per solve, for both tools: rockit took up to 10 s an iteration on
# paper-2 (337 s for 33, 2026-12-17), so a cap in iterations alone would run for hours
CAP_S = 120.0
MAX_ITERATIONS = 1000  # as planner_bench gives mintraj
SUBSTEPS = 20          # RK4 substeps per interval in the validation (points per interval)
HOVER_SPEED_M_S = 1e-6  # below this |V|, a = 0 and J = |V''| (their limits at hover)
FloatArr = Any          # numpy arrays from CasADi calls


@dataclass(eq=False)
class RockitPeer:
    """A posed (not yet solved) rockit problem and the symbols to read it back."""

    problem: Problem
    intervals: int
    smoothing: float
    continuous: bool           # controls are rockit states (piecewise linear)
    ocp: Any
    x: Any                     # 15 states
    u: Any                     # 4 controls: rockit states if continuous, else controls
    rate: Any                  # 4 control rates (rockit controls) if continuous, else None
    guess_tf_s: float
    build_s: float             # wall time to pose it


def _kinematics(problem: Problem, smoothing: float, continuous: bool) -> ca.Function:
    """(x, u, rate) -> (f, q, p, num, |V''|^2) with q = |V|^2, p = V.V', num = the J
    numerator (V'.V' + V.V'') q - p^2, V'' = d(V')/d(x, u) (x', u') (u' = 0 when the
    controls are piecewise constant)."""
    m = problem.model
    nx, nu = len(m.state_names), len(m.control_names)
    xs, us, rs = ca.SX.sym("x", nx), ca.SX.sym("u", nu), ca.SX.sym("r", nu)
    f = m.f(xs, us, ca.DM(list(problem.wind_ned_m_s)), smoothing)
    vi = [m.state_names.index(n) for n in problem.velocity_names]
    V, dV = xs[vi], f[vi]
    udot = rs if continuous else ca.DM.zeros(nu)
    ddV = ca.jacobian(dV, ca.vertcat(xs, us)) @ ca.vertcat(f, udot)
    q = ca.dot(V, V)
    p = ca.dot(V, dV)
    num = (ca.dot(dV, dV) + ca.dot(V, ddV)) * q - p ** 2
    return ca.Function("kin", [xs, us, rs], [f, q, p, num, ca.dot(ddV, ddV)])


def rockit_problem(problem: Problem, intervals: int, smoothing: float,
                   continuous_controls: bool | None = None,
                   max_wall_time_s: float = CAP_S, steps: int = 1) -> RockitPeer:
    """Pose ``problem`` in rockit multiple shooting (RK4, ``steps`` = M steps per
    interval, 1 by default) on ``intervals`` intervals.

    ``continuous_controls`` as :class:`planner.problem.Method`'s: None means continuous iff
    control rates are bounded.
    """
    from rockit import FreeTime, MultipleShooting, Ocp

    t0 = time.perf_counter()
    m = problem.model
    nx, nu = len(m.state_names), len(m.control_names)
    continuous = (bool(problem.control_rate_bounds) if continuous_controls is None
                  else continuous_controls)
    if problem.control_rate_bounds and not continuous:
        raise ValueError("control-rate bounds need continuous (piecewise-linear) controls")
    N = intervals
    # mintraj's guess: its kinematic guess on N equal intervals (degree-2 LGL elements
    # have their nodes at the element ends and midpoint: N + 1 equally spaced nodes)
    prof = guess_profile(problem)
    if N % 2:
        raise ValueError("intervals must be even (the guess is sampled on N/2 x 2 elements)")
    mm = mesh_matrices(N // 2, 2, 0)
    g = kinematic_guess(problem, mm, prof)
    x_guess = g.states                                   # (nx, N + 1)
    first_row = [int(np.flatnonzero(mm.row_node == j)[0]) for j in range(N + 1)]
    u_guess = g.controls[:, first_row]                   # one value per node
    u_guess[:, -1] = g.controls[:, -1]

    inf = math.inf
    x_lohi = box_per_name(problem.state_bounds, m.state_names)
    u_lohi = box_per_name(problem.control_bounds, m.control_names)
    sx = variable_scales(x_lohi, x_guess, 1e-2)       # mintraj's per-name scales
    su = variable_scales(u_lohi, u_guess, 1e-2)

    ocp = Ocp(T=FreeTime(g.tf_s))
    x = ocp.state(nx, scale=ca.DM(sx))
    if continuous:
        u = ocp.state(nu, scale=ca.DM(su))
        r_lohi = [tuple(float(v) for v in problem.control_rate_bounds.get(n, (-inf, inf)))
                  for n in m.control_names]
        r_scale = [0.5 * (hi - lo) if math.isfinite(hi - lo) else 0.1 for lo, hi in r_lohi]
        rate = ocp.control(nu, scale=ca.DM(r_scale))
        rate_in: Any = rate
    else:
        u = ocp.control(nu, scale=ca.DM(su))
        rate = None
        rate_in = ca.DM.zeros(nu)
    kin = _kinematics(problem, smoothing, continuous)
    f, q, p, num, ddv2 = kin(x, u, rate_in)
    ocp.set_der(x, f)
    if continuous:
        ocp.set_der(u, rate)

    # pinned ends
    ocp.subject_to(ocp.at_t0(x) == problem.start_state)
    ocp.subject_to(ocp.at_tf(x) == problem.goal_state)
    if problem.start_control is not None:
        ocp.subject_to(ocp.at_t0(u) == problem.start_control)
    if problem.goal_control is not None and continuous:
        ocp.subject_to(ocp.at_tf(u) == problem.goal_control)
    # (piecewise-constant controls: rockit has no control at t_f; pinning the last
    #  interval's would hold the trim over a whole interval, which mintraj does not)

    # boxes (at the nodes; linear control states hold them on the whole interval)
    xb = [i for i, (lo, hi) in enumerate(x_lohi) if math.isfinite(lo) or math.isfinite(hi)]
    for i in xb:
        lo, hi = x_lohi[i]
        if math.isfinite(lo):
            ocp.subject_to(lo <= x[i])
        if math.isfinite(hi):
            ocp.subject_to(x[i] <= hi)
    for i, (lo, hi) in enumerate(u_lohi):
        if math.isfinite(lo) and math.isfinite(hi):
            ocp.subject_to(lo <= (u[i] <= hi))
    if continuous and rate is not None:
        for i, (lo, hi) in enumerate(r_lohi):
            if math.isfinite(lo) and math.isfinite(hi):
                ocp.subject_to(lo <= (rate[i] <= hi))

    # |V|, a, J at the shooting nodes (multiplied out, see the module doc)
    vmax, amax, jmax = problem.speed_max_m_s, problem.accel_max_m_s2, problem.jerk_max_m_s3
    if vmax is not None:
        ocp.subject_to(q / vmax ** 2 <= 1.0)
    if amax is not None or jmax is not None:
        # Rows in units of the limits (a_max |V|, J_max |V|^3 with |V| in units of vs), not
        # also divided by the guess's |V|^k at each node as mintraj's dense rows are: with
        # one row per node, the rows next to the hover ends got factors up to 1e9 and
        # IPOPT did not converge on a 5 m hover-to-hover problem that it solves without.
        vs = vmax or float(np.max(g.speed)) or 1.0
        qn = q / vs ** 2
        root = ca.sqrt(qn)
        if amax is not None:
            pn = p / (vs * amax)
            ocp.subject_to(pn - root <= 0.0, include_first=False, include_last=False)
            ocp.subject_to(pn + root >= 0.0, include_first=False, include_last=False)
        if jmax is not None:
            nn_ = num / (jmax * vs ** 3)
            q32 = qn * root
            ocp.subject_to(nn_ - q32 <= 0.0, include_first=False, include_last=False)
            ocp.subject_to(nn_ + q32 >= 0.0, include_first=False, include_last=False)
            # the hover ends: J = |V''| there (mintraj bounds the same)
            ocp.subject_to(ocp.at_t0(ddv2) / jmax ** 2 <= 1.0)
            ocp.subject_to(ocp.at_tf(ddv2) / jmax ** 2 <= 1.0)

    # free final time in mintraj's box, minimum time
    t_f = ocp.T
    ocp.subject_to(t_f >= 0.25 * g.tf_s)
    ocp.subject_to(t_f <= min(4.0 * g.tf_s, problem.tf_max_s))
    ocp.add_objective(t_f / max(g.tf_s, 1.0))

    ocp.set_initial(x, x_guess)
    if continuous and rate is not None:
        ocp.set_initial(u, u_guess)
        ocp.set_initial(rate, np.zeros((nu, N)))
    else:
        ocp.set_initial(u, u_guess[:, :N])
    _, opts = solver_options(Method(max_iterations=MAX_ITERATIONS,
                                    max_wall_time_s=max_wall_time_s))
    ocp.solver("ipopt", opts)
    ocp.method(MultipleShooting(N=N, M=steps, intg="rk"))
    return RockitPeer(problem, N, smoothing, continuous, ocp, x, u, rate, g.tf_s,
                      time.perf_counter() - t0)


def rockit_solve(problem: Problem, intervals: int, smoothing: float,
                 continuous_controls: bool | None = None,
                 max_wall_time_s: float = CAP_S, steps: int = 1) -> dict[str, Any]:
    """Pose and solve; wall time includes posing and transcription. Never raises on a
    solver failure: ``status`` says what IPOPT returned, ``success`` whether it certified
    a local optimum, and ``validation`` checks the (possibly unconverged) answer."""
    t0 = time.perf_counter()
    peer = rockit_problem(problem, intervals, smoothing, continuous_controls,
                          max_wall_time_s, steps)
    ocp = peer.ocp
    try:
        sol = ocp.solve_limited()
    except RuntimeError as err:  # an evaluation error before any iterate
        return {"tf_s": math.nan, "wall_s": time.perf_counter() - t0, "status": str(err),
                "success": False, "iterations": None, "validation": None}
    wall = time.perf_counter() - t0
    stats = sol.stats
    X = np.asarray(sol.sample(peer.x, grid="control")[1]).T
    U = np.asarray(sol.sample(peer.u, grid="control")[1]).T
    R = (np.asarray(sol.sample(peer.rate, grid="control")[1]).T[:, :intervals]
         if peer.rate is not None else None)
    tf = float(sol.value(ocp.T))
    return {"tf_s": tf, "wall_s": wall, "status": str(stats.get("return_status", "?")),
            "success": bool(stats.get("success", False)),
            "iterations": int(stats.get("iter_count", -1)), "build_s": peer.build_s,
            "validation": validate_rockit(peer, X, U, R, tf)}


def _excess(values: Any, lo: float | None, hi: float | None) -> float:
    """Largest relative excess (planner.validate's rule: by |bound|, or 1 if it is 0)."""
    v = np.asarray(values, dtype=float)
    out = 0.0
    for bound, over in ((hi, None if hi is None else v - hi),
                        (lo, None if lo is None else lo - v)):
        if bound is None or over is None or not math.isfinite(bound):
            continue
        out = max(out, float(np.max(over)) / (abs(bound) if bound != 0.0 else 1.0))
    return max(out, 0.0)


def validate_rockit(peer: RockitPeer, X: Any, U: Any, R: Any, tf_s: float,
                    substeps: int = SUBSTEPS) -> dict[str, Any]:
    """Relative excess over every bound at rockit's nodes and inside its intervals.

    ``X`` (nx, N + 1) node states, ``U`` (nu, N + 1) node controls (control states) or
    (nu, >= N) interval controls, ``R`` (nu, N) interval rates or None. Each interval is
    re-integrated from its node state with ``substeps`` RK4 steps under its own controls
    (linear ones with the interval's rate, or the constant one); every quantity is
    evaluated at the substep points including both ends (the right end as the left
    limit: J jumps at the nodes with the rate). Returns ``node_excess`` and
    ``dense_excess`` (dicts per bound), their maxima, and ``rk_gap_m`` (largest distance
    between an interval's re-integrated end position and the next node).
    """
    problem, N = peer.problem, peer.intervals
    m = problem.model
    nu = len(m.control_names)
    kin = _kinematics(problem, peer.smoothing, peer.continuous)
    X = np.asarray(X, float)
    U = np.asarray(U, float)
    Rk = np.zeros((nu, N)) if R is None else np.asarray(R, float)[:, :N]
    Uk = U[:, :N]
    h = tf_s / N
    dt = h / substeps
    kmap = kin.map(N)

    def rhs(xx: Any, uu: Any) -> FloatArr:
        return np.asarray(kmap(xx, uu, Rk)[0])

    def ctrl(s: float) -> FloatArr:   # controls at fraction s of every interval
        return Uk + s * h * Rk if peer.continuous else Uk

    xs = [X[:, :N]]
    x = X[:, :N].copy()
    for j in range(substeps):
        s0 = j / substeps
        k1 = rhs(x, ctrl(s0))
        k2 = rhs(x + 0.5 * dt * k1, ctrl(s0 + 0.5 / substeps))
        k3 = rhs(x + 0.5 * dt * k2, ctrl(s0 + 0.5 / substeps))
        k4 = rhs(x + dt * k3, ctrl(s0 + 1.0 / substeps))
        x = x + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        xs.append(x.copy())
    gap = float(np.max(np.linalg.norm(x[0:3] - X[0:3, 1:], axis=0)))
    # states (nx, P), controls and rates at the points
    dense_x = np.concatenate(xs, axis=1)
    dense_u = np.concatenate([ctrl(j / substeps) for j in range(substeps + 1)], axis=1)
    dense_r = np.tile(Rk, (1, substeps + 1))
    node_x = np.concatenate([X[:, :N], X[:, N:N + 1]], axis=1)
    u_end = U[:, N:N + 1] if U.shape[1] > N else U[:, N - 1:N]
    node_u = np.concatenate([Uk, u_end], axis=1)
    node_r = np.concatenate([Rk, Rk[:, N - 1:N]], axis=1)
    out: dict[str, Any] = {}
    for label, xx, uu, rr in (("node", node_x, node_u, node_r),
                              ("dense", dense_x, dense_u, dense_r)):
        ex: dict[str, float] = {}
        for i, n in enumerate(m.state_names):
            if n in problem.state_bounds:
                ex[n] = _excess(xx[i], *problem.state_bounds[n])
        for i, n in enumerate(m.control_names):
            if n in problem.control_bounds:
                ex[n] = _excess(uu[i], *problem.control_bounds[n])
            if n in problem.control_rate_bounds:
                ex[f"d({n})/dt"] = _excess(rr[i], *problem.control_rate_bounds[n])
        P = xx.shape[1]
        _, q, p, num, ddv2 = (np.asarray(v).reshape(-1)
                              for v in kin.map(P)(xx, uu, rr))
        speed = np.sqrt(np.maximum(q, 0.0))
        moving = speed > HOVER_SPEED_M_S
        safe = np.where(moving, speed, 1.0)
        accel = np.where(moving, p / safe, 0.0)
        jerk = np.where(moving, num / safe ** 3, np.sqrt(np.maximum(ddv2, 0.0)))
        for key, values, limit in (("speed", speed, problem.speed_max_m_s),
                                   ("a", accel, problem.accel_max_m_s2),
                                   ("J", jerk, problem.jerk_max_m_s3)):
            if limit is not None:
                ex[key] = _excess(values, -float(limit), float(limit))
        out[f"{label}_excess"] = ex
        out[f"{label}_max_excess"] = max(ex.values(), default=0.0)
    out["rk_gap_m"] = gap
    out["points_per_interval"] = substeps
    return out



def mintraj_solve(name: str, cap_s: float = CAP_S) -> dict[str, Any]:
    """mintraj on example ``name`` (its own mesh and Method overrides, mintraj's budget),
    timed including the build; validated by planner.validate's dense check."""
    from dataclasses import replace

    from planner.examples import example
    from planner.solve import SolveError, solve
    from planner.validate import validate_plan

    ex = example(name)
    method = replace(Method(mesh=ex.mesh, **ex.method), max_iterations=MAX_ITERATIONS,
                     max_wall_time_s=cap_s)
    t0 = time.perf_counter()
    try:
        plan = solve(ex.build(), method)
    except SolveError as err:
        return {"tf_s": math.nan, "wall_s": time.perf_counter() - t0,
                "status": str(err.stats.get("status", "?")), "success": False,
                "iterations": err.stats.get("iterations"), "dense_max_excess": None,
                "worst": None}
    wall = time.perf_counter() - t0
    v = validate_plan(plan)
    worst = max(v["dense_excess"].items(), key=lambda kv: kv[1])
    return {"tf_s": plan.tf_s, "wall_s": wall, "status": str(plan.solver["status"]),
            "success": True, "iterations": plan.solver["iterations"],
            "dense_max_excess": v["dense_max_excess"], "worst": worst,
            "stage": plan.solver.get("plan_from_stage")}


def _worst(ex: dict[str, float]) -> tuple[str, float]:
    return max(ex.items(), key=lambda kv: kv[1]) if ex else ("-", 0.0)


def comparison(names: tuple[str, ...] = ("paper-1", "paper-2"),
               cap_s: float = CAP_S) -> dict[str, dict[str, Any]]:
    """Both tools on each example at mintraj's node budget, one solve at a time."""
    from planner.examples import example

    out: dict[str, dict[str, Any]] = {}
    for name in names:
        ex = example(name)
        intervals = ex.mesh.node_count - 1
        ours = mintraj_solve(name, cap_s)
        method = Method(mesh=ex.mesh, **ex.method)
        theirs = rockit_solve(ex.build(), intervals, method.smoothing_m_s,
                              method.continuous_controls, cap_s)
        out[name] = {"intervals": intervals, "mesh": ex.mesh, "mintraj": ours,
                     "rockit": theirs}
    return out


def comparison_lines(results: dict[str, dict[str, Any]]) -> list[str]:
    """The Markdown table and the sentences of planner_bench's "mintraj against rockit"."""
    lines = ["| example | N | tool | t_f (s) | wall (s) | iterations | status "
             "| dense excess (%) | excess at nodes (%) |",
             "|---|---|---|---|---|---|---|---|---|"]
    notes = []
    for name, r in results.items():
        ours, theirs = r["mintraj"], r["rockit"]
        mesh = r["mesh"]
        w = ours["worst"]
        lines.append(
            f"| {name} | {r['intervals']} | mintraj ({mesh.describe()} "
            f"Galerkin) | {ours['tf_s']:.4f} | {ours['wall_s']:.1f} | {ours['iterations']} "
            f"| {ours['status']} | "
            + (f"{100 * w[1]:.2f} ({w[0]})" if w else "-") + " | - |")
        v = theirs.get("validation")
        if v:
            dw, nw = _worst(v["dense_excess"]), _worst(v["node_excess"])
            dense = f"{100 * dw[1]:.2f} ({dw[0]})"
            node = f"{100 * nw[1]:.2f} ({nw[0]})"
        else:
            dense = node = "-"
        lines.append(
            f"| {name} | {r['intervals']} | rockit (multiple shooting, RK4, M = 1) "
            f"| {theirs['tf_s']:.4f} | {theirs['wall_s']:.1f} | {theirs['iterations']} "
            f"| {theirs['status']} | {dense} | {node} |")
        ratio = ours["wall_s"] / theirs["wall_s"]
        both = ours["success"] and theirs["success"]
        text = f"{name}: wall-time ratio mintraj / rockit {ratio:.2f}"
        if both:
            text += (f"; t_f mintraj / rockit {ours['tf_s'] / theirs['tf_s']:.4f}"
                     + (f", rockit's own RK4 step misses its re-integrated interval "
                        f"ends by up to {100 * v['rk_gap_m']:.1f} cm" if v else "") + ".")
        elif ours["success"]:
            text += (f", but rockit did not converge ({theirs['status']} after "
                     f"{theirs['iterations']} iterations, {theirs['wall_s']:.0f} s): its "
                     f"t_f is the last iterate's, not a plan, and the ratio only says how "
                     f"long rockit ran before giving up.")
        elif theirs["success"]:
            text += (f", but mintraj did not converge ({ours['status']}): the ratio "
                     f"means little.")
        else:
            text += ", but neither converged: the ratio means little."
        notes.append(text)
    return [*lines, "", *notes]


def evaluate_constraints(peer: RockitPeer, X: Any, U: Any, R: Any,
                         tf_s: float) -> dict[str, float]:
    """rockit's own NLP constraint rows (as rockit scales them) at a given trajectory.

    ``X`` (nx, N + 1) node states, ``U`` (nu, N + 1) node control states or (nu, N)
    interval controls, ``R`` (nu, N) rates or None. Returns ``equality_residual``, the
    largest |g - b| over the equality rows (rockit's gap-closing RK4 rows and the pinned
    ends: the dynamics residual, in units of the state scales), and
    ``inequality_violation``, the largest excess over the inequality rows (boxes, rates,
    |V|, a, J, t_f box; in units of the limits).
    """
    ocp = peer.ocp
    opti = ocp._transcribed._method.opti
    ocp.set_initial(peer.x, np.asarray(X, float))
    ocp.set_initial(peer.u, np.asarray(U, float))
    if peer.rate is not None:
        ocp.set_initial(peer.rate, np.asarray(R, float))
    ocp.set_initial(ocp.T, float(tf_s))
    at = opti.initial()
    g, lo, hi = (np.asarray(opti.value(e, at), float).reshape(-1)
                 for e in (opti.g, opti.lbg, opti.ubg))
    eq = lo == hi
    ineq_excess = np.maximum(lo - g, g - hi)[~eq]
    return {"equality_residual": float(np.max(np.abs(g - lo)[eq], initial=0.0)),
            "inequality_violation": float(max(0.0, np.max(ineq_excess, initial=0.0))),
            "rows": float(g.size)}


# The reference of issue 19: the point-mass version of paper-2 (a 3-D triple integrator
# over paper-2's 50 m, |V| <= 3.8 m/s, per-axis |a| <= 0.8 m/s^2 and |jerk| <= 0.85
# m/s^3, rest to rest, free final time) in rockit multiple shooting on 60 intervals,
# IPOPT; its wall time, build included, is what mintraj's paper-2 wall time is held to.
REFERENCE_DISTANCE_M = 50.0
REFERENCE_LIMITS = (3.8, 0.8, 0.85)   # |V| (norm), a and jerk (per axis)
REFERENCE_INTERVALS = 60


def rockit_reference_s() -> tuple[float, float]:
    """(t_f, wall) in seconds of the reference solve; the wall time runs from posing the
    problem to the solution (posing, transcription and IPOPT; not Python's one-time import
    of rockit). Raises if IPOPT does not converge."""
    from rockit import FreeTime, MultipleShooting, Ocp

    vmax, amax, jmax = REFERENCE_LIMITS
    goal = [REFERENCE_DISTANCE_M, 0.0, 0.0]
    guess_s = REFERENCE_DISTANCE_M / vmax + vmax / amax + amax / jmax  # a rough bound
    t0 = time.perf_counter()
    ocp = Ocp(T=FreeTime(guess_s))
    p, v, a = ocp.state(3), ocp.state(3), ocp.state(3)
    j = ocp.control(3)
    ocp.set_der(p, v)
    ocp.set_der(v, a)
    ocp.set_der(a, j)
    rest = [0.0, 0.0, 0.0]
    for x, end in ((p, goal), (v, rest), (a, rest)):
        ocp.subject_to(ocp.at_t0(x) == rest)
        ocp.subject_to(ocp.at_tf(x) == end)
    ocp.subject_to(ca.sumsqr(v) <= vmax ** 2)
    ocp.subject_to(-amax <= (a <= amax))
    ocp.subject_to(-jmax <= (j <= jmax))
    ocp.subject_to(ocp.T >= 0.0)
    ocp.add_objective(ocp.T)
    s = np.linspace(0.0, 1.0, REFERENCE_INTERVALS + 1)
    ocp.set_initial(p, np.outer(goal, s))
    ocp.solver("ipopt", {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes"})
    ocp.method(MultipleShooting(N=REFERENCE_INTERVALS, intg="rk"))
    sol = ocp.solve()
    tf = float(sol.value(ocp.T))
    return tf, time.perf_counter() - t0


def main(argv: list[str] | None = None) -> int:
    import argparse

    ap = argparse.ArgumentParser(prog="python -m bench.rockit_peer")
    ap.add_argument("--reference", action="store_true",
                    help="solve issue 19's rockit reference (point-mass paper-2, multiple "
                         "shooting, 60 intervals) and print its t_f and wall time")
    args = ap.parse_args(argv)
    if not args.reference:
        ap.print_help()
        return 2
    tf, wall = rockit_reference_s()
    print(f"rockit reference (point-mass paper-2: 3-D triple integrator, {REFERENCE_DISTANCE_M:g}"
          f" m, |V| <= {REFERENCE_LIMITS[0]}, per-axis |a| <= {REFERENCE_LIMITS[1]}, "
          f"|jerk| <= {REFERENCE_LIMITS[2]}; multiple shooting, {REFERENCE_INTERVALS} "
          f"intervals, IPOPT, build included): t_f = {tf:.4f} s, wall = {wall:.2f} s")
    return 0


if __name__ == "__main__":
    import sys

    sys.exit(main())
