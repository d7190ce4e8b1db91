"""Check a plan against the exact model and against its bounds between the nodes.

Checks, as the seed paper's section 4 plus what it left out:

* RK: integrate the *exact* model (``smoothing = 0``: fabs, fmax, the fin stall switch)
  with scipy ``solve_ivp`` (DOP853, rtol = atol = 1e-10) from the plan's start state,
  open loop, under cubic-spline interpolated node controls, and report the largest
  distance between the integrated and the planned position.
* Dense: evaluate the plan's polynomials at ``points_per_interval`` (>= 20) points in
  every node interval and report, per bound, the largest relative excess
  (0.0 when the bound holds everywhere): box bounds of states and controls, control
  rates (derivatives of the control polynomials), |V|, a = d|V|/dt and J = d^2|V|/dt^2
  computed from the velocity polynomials themselves (not from the optimizer's lifted
  variables), and obstacle clearances. The excess is divided by the magnitude of the
  violated bound (by 1 in its unit when that bound is 0, e.g. pz <= 0 m; by the radius
  for obstacles).

* By the model's equations (:func:`model_kinematics`): at the dense points, the velocity,
  acceleration and jerk the exact model gives at the planned states and controls, the
  excess of |V|, a and J over their limits from those, and the largest acceleration and
  jerk vectors (which the limits, on the speed's derivatives, do not bound).

The dict :func:`validate_plan` returns is what ``mintraj validate --json`` prints and
what a plan file's ``"validation"`` holds.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import ArrayLike
from scipy.integrate import solve_ivp
from scipy.interpolate import CubicSpline

from planner import lgl
from planner.models.base import FloatArray, NumericModel
from planner.models.base import velocity_names as model_velocity_names
from planner.plan import Plan

POINTS_PER_INTERVAL = 20


def model_for(name: str) -> Any:
    """The vehicle model a plan names, or None when mintraj has no such model."""
    from planner.models import MODEL_NAMES, model_named

    return model_named(name) if name in MODEL_NAMES else None


def rk_deviation(plan: Plan, model: Any, rtol: float = 1e-10,
                 atol: float = 1e-10) -> dict[str, Any]:
    """Open-loop integration of the exact model under the plan's controls.

    The headline figure uses the controls the transcription solved for: each segment's
    Lagrange polynomial through its node controls (a spline of the segment degree on the
    mesh's joints, continuous where the controls are). The seed integrated a cubic spline
    through the node controls; that figure is reported too, as
    ``rk_cubic_spline_deviation_m``: the difference between the two is what the choice
    of interpolant does to an open-loop unstable vehicle, not an error of the plan (on
    paper-2 it was 2.2 m against 1.2 cm).
    """
    def own(k: int, t: float) -> FloatArray:  # segment k's polynomial, up to its end
        seg = plan.segments[k]
        return np.asarray(lgl.evaluate(seg.tau, seg.controls, seg.to_tau(np.array([t])))[0])

    spline = control_spline(plan)
    out = _integrate(plan, model, own, rtol, atol)
    cubic = _integrate(plan, model, lambda k, t: spline(t), rtol, atol)
    out["rk_cubic_spline_deviation_m"] = cubic["rk_max_position_deviation_m"]
    return out


def _integrate(plan: Plan, model: Any, spline: Any, rtol: float,
               atol: float) -> dict[str, Any]:
    wind = _wind(plan)
    seg_k = [0]
    if isinstance(model, NumericModel):
        def rhs(t: float, x: FloatArray) -> FloatArray:
            return np.asarray(model.f_numeric(x, spline(seg_k[0], t), wind))
    else:
        import casadi as ca

        xs = ca.SX.sym("x", len(plan.state_names))
        us = ca.SX.sym("u", len(plan.control_names))
        fun = ca.Function("f", [xs, us], [model.f(xs, us, ca.DM(wind), 0.0)])

        def rhs(t: float, x: FloatArray) -> FloatArray:
            return np.asarray(fun(x, spline(seg_k[0], t))).reshape(-1)
    # one integration per segment, each from where the last ended: the controls may
    # jump at a joint, and one step across it (DOP853's steps grow to seconds on a
    # smooth stretch) would blur the jump
    t_eval = dense_times(plan)
    x = np.asarray(plan.start_state, dtype=float)
    ys: list[FloatArray] = []
    # afresh from the planned hover at each stop: the vehicle holds it there, as at the
    # start, and each leg's rows are its own (planner.transcription); open loop across a
    # 2 s dwell, a leg's few cm/s^2 of acceleration at the stop grow without bound
    rests = {w.joint for w in plan.waypoints if w.kind == "stop"}
    for k, seg in enumerate(plan.segments):
        seg_k[0] = k
        if k in rests:
            x = np.asarray(seg.states[0], dtype=float)
        inside = (t_eval >= seg.t0_s) & (t_eval < seg.t1_s)
        times = np.concatenate([t_eval[inside], [seg.t1_s]])
        sol = solve_ivp(rhs, (seg.t0_s, seg.t1_s), x, method="DOP853", t_eval=times,
                        rtol=rtol, atol=atol)
        if not sol.success:
            return {"rk_max_position_deviation_m": math.inf, "rk_status": sol.message}
        ys.append(sol.y[:, :-1])
        x = sol.y[:, -1]
    ys += [x[:, None]] * int(np.sum(t_eval >= plan.tf_s))  # the goal instant
    y = np.concatenate(ys, axis=1)
    planned = plan.states_at(t_eval, ("px", "py", "pz"))
    dev = np.linalg.norm(y[0:3].T - planned, axis=1)
    return {"rk_max_position_deviation_m": float(np.max(dev)),
            "rk_final_position_deviation_m": float(dev[-1])}


def control_spline(plan: Plan) -> Any:
    """Cubic spline through the node controls: one across the plan where the controls are
    continuous at the segment joints, else one per segment (the joints are then jumps)."""
    segs = plan.segments
    jumps = [float(np.max(np.abs(a.controls[-1] - b.controls[0])))
             for a, b in itertools.pairwise(segs)]
    if not jumps or max(jumps) <= 1e-9:
        t_nodes = plan.node_times_s()
        u_nodes = np.vstack([segs[0].controls] + [s.controls[1:] for s in segs[1:]])
        return CubicSpline(t_nodes, u_nodes, axis=0)
    pieces = [CubicSpline(s.t_s, s.controls, axis=0) for s in segs]
    starts = np.array([s.t0_s for s in segs])

    def piecewise(t: float) -> FloatArray:
        k = int(np.clip(np.searchsorted(starts, t, side="right") - 1, 0, len(segs) - 1))
        return np.asarray(pieces[k](t))
    return piecewise


def dense_times(plan: Plan, points_per_interval: int = POINTS_PER_INTERVAL) -> FloatArray:
    t = plan.node_times_s()
    s = np.linspace(0.0, 1.0, points_per_interval + 1)[:-1]
    inner = (t[:-1, None] + s[None, :] * np.diff(t)[:, None]).reshape(-1)
    return np.concatenate([inner, [t[-1]]])


def _excess(values: FloatArray, lo: float | None, hi: float | None) -> float:
    return float(np.max(excess_each(values, lo, hi), initial=0.0))


def excess_each(values: FloatArray, lo: float | None, hi: float | None) -> FloatArray:
    """Relative excess of each value over [lo, hi] (0 inside; divided by the magnitude of
    the violated bound, by 1 in its unit when that bound is 0)."""
    out = np.zeros(np.shape(values))
    for bound, sign in ((hi, 1.0), (lo, -1.0)):
        if bound is None or not math.isfinite(bound):
            continue
        scale = abs(bound) if bound != 0.0 else 1.0
        out = np.maximum(out, sign * (np.asarray(values) - bound) / scale)
    return out


def _bound(pair: Any) -> tuple[float | None, float | None]:
    lo, hi = pair
    return (None if lo is None else float(lo)), (None if hi is None else float(hi))


def _samples(plan: Plan, points_per_interval: int
             ) -> tuple[FloatArray, list[FloatArray], list[FloatArray]]:
    """(t, [x, x', x''], [u, u']) at ``points_per_interval`` points per node interval."""
    t, X, U, _, _ = sample_points(plan, points_per_interval)
    return t, X, U


def sample_points(plan: Plan, points_per_interval: int
                  ) -> tuple[FloatArray, list[FloatArray], list[FloatArray], np.ndarray,
                             FloatArray]:
    """:func:`_samples` and, for each sample, its segment and its tau in that segment
    (both ends of every segment included, so both sides of every joint)."""
    per_seg = []
    s = np.linspace(0.0, 1.0, points_per_interval + 1)
    for seg in plan.segments:
        tau = np.unique((seg.tau[:-1, None] + s[None, :] * np.diff(seg.tau)[:, None]).ravel())
        scale = 2.0 / (seg.t1_s - seg.t0_s)
        x = [lgl.evaluate(seg.tau, seg.states, tau, k) * scale ** k for k in range(3)]
        u = [lgl.evaluate(seg.tau, seg.controls, tau, k) * scale ** k for k in range(2)]
        t = seg.t0_s + (tau + 1.0) / scale
        per_seg.append((t, x, u, tau))
    t_all = np.concatenate([p[0] for p in per_seg])
    X = [np.vstack([p[1][k] for p in per_seg]) for k in range(3)]
    U = [np.vstack([p[2][k] for p in per_seg]) for k in range(2)]
    seg_of = np.concatenate([np.full(p[3].size, k) for k, p in enumerate(per_seg)])
    tau_all = np.concatenate([p[3] for p in per_seg])
    return t_all, X, U, seg_of, tau_all


def exact_motion(model: Any, x: FloatArray, u: FloatArray, u_rate: FloatArray,
                 wind_ned_m_s: FloatArray | None = None
                 ) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Velocity, acceleration and jerk (NED, each (m, 3)) by the exact model's equations
    (smoothing 0) at states ``x`` (m, n_x), controls ``u`` and control rates ``u_rate``
    (m, n_u): V = the position rows of f, A = dV/dt = (dV/dx) f and
    J = dA/dt = (dA/dx) f + (dA/du) u'. Along a trajectory of the model they are the
    time derivatives of V and A (tests/planner/test_validate.py)."""
    import casadi as ca

    xs, us, uds = (ca.SX.sym(n, a.shape[1]) for n, a in (("x", x), ("u", u), ("ud", u_rate)))
    f = model.f(xs, us, None if wind_ned_m_s is None else ca.DM(wind_ned_m_s), 0.0)
    vel = f[0:3]
    acc = ca.jacobian(vel, xs) @ f
    jerk = ca.jacobian(acc, xs) @ f + ca.jacobian(acc, us) @ uds
    fun = ca.Function("kinematics", [xs, us, uds], [vel, acc, jerk]).map(x.shape[0])
    V, A, J = (np.asarray(m_, dtype=float).T for m_ in fun(x.T, u.T, u_rate.T))
    return V, A, J


def model_motion(plan: Plan, model: Any, t_s: ArrayLike
                 ) -> tuple[FloatArray, FloatArray, FloatArray]:
    """:func:`exact_motion` at the plan's states, controls and control rates at ``t_s``
    (at a joint, the later segment's)."""
    t = np.atleast_1d(np.asarray(t_s, dtype=float))
    return exact_motion(model, plan.states_at(t), plan.controls_at(t),
                        plan.controls_at(t, derivative=1), _wind(plan))


def speed_derivatives(V: FloatArray, dV: FloatArray, ddV: FloatArray
                      ) -> tuple[FloatArray, FloatArray, FloatArray]:
    """|V|, a = d|V|/dt and J = d2|V|/dt2 from the velocity and its first two derivatives
    ((m, 3) each, in any one frame: |V| and its derivatives do not depend on it); a and J
    are 0 where |V| is."""
    speed = np.linalg.norm(V, axis=1)
    moving = speed > 1e-6
    sp = np.where(moving, speed, 1.0)
    accel = np.where(moving, np.sum(V * dV, axis=1) / sp, 0.0)
    jerk = np.where(moving, (np.sum(dV * dV, axis=1) + np.sum(V * ddV, axis=1)
                             - accel ** 2) / sp, 0.0)
    return speed, accel, jerk


def _speed_limit_excess(plan: Plan, V: FloatArray, dV: FloatArray,
                        ddV: FloatArray) -> dict[str, float]:
    """Largest excess of |V|, a and J (:func:`speed_derivatives`) over the plan's limits."""
    return {k: float(np.max(v, initial=0.0))
            for k, v in _speed_limit_excess_each(plan, V, dV, ddV).items()}


def _speed_limit_excess_each(plan: Plan, V: FloatArray, dV: FloatArray,
                             ddV: FloatArray) -> dict[str, FloatArray]:
    """Excess of |V|, a and J over the plan's limits at each sample (limited ones only)."""
    prob: Mapping[str, Any] = plan.problem
    speed, accel, jerk = speed_derivatives(V, dV, ddV)
    out: dict[str, FloatArray] = {}
    for key, values, limit in (("speed", speed, prob.get("speed_max_m_s")),
                               ("a", accel, prob.get("accel_max_m_s2")),
                               ("J", jerk, prob.get("jerk_max_m_s3"))):
        if limit is not None:
            out[key] = excess_each(values, -float(limit), float(limit))
    return out


def model_kinematics(plan: Plan, model: Any,
                     points_per_interval: int = POINTS_PER_INTERVAL) -> dict[str, Any]:
    """|V|, a = d|V|/dt, J = d2|V|/dt2 and the acceleration and jerk *vectors* by the
    model's own equations at the dense check's points (:func:`exact_motion`).

    At each planned state and control, the motion the exact model gives there, where
    the dense check differentiates the velocity polynomials, which meet f only at the
    nodes. The two differ most in J, a second derivative of the polynomial (paper-2:
    4.9 % over its bound by the model, 0.7 % by the polynomials). The open-loop RK
    trajectory is no better a witness for a and J: near the goal hover its velocity's
    few mm/s of drift divided by |V| make d2|V|/dt2 meaningless. The vectors are not
    what a and J bound: the limits are on the speed's derivatives (the seed's
    definition), and where the velocity turns, near a hover where |V| is small, the
    vectors can be much larger. A tracker has to fly them.
    """
    t_s, X, U = _samples(plan, points_per_interval)  # both sides of every joint
    V, A, J = exact_motion(model, X[0], U[0], U[1], _wind(plan))
    a_mag, j_mag = np.linalg.norm(A, axis=1), np.linalg.norm(J, axis=1)
    ka, kj = int(np.argmax(a_mag)), int(np.argmax(j_mag))
    return {"excess": _speed_limit_excess(plan, V, A, J),
            "accel_vector_max_m_s2": float(a_mag[ka]), "accel_vector_max_at_s": float(t_s[ka]),
            "jerk_vector_max_m_s3": float(j_mag[kj]), "jerk_vector_max_at_s": float(t_s[kj])}


def limit_slack(plan: Plan, velocity_names: tuple[str, ...],
                points_per_interval: int = POINTS_PER_INTERVAL,
                tolerance: float = 0.01) -> dict[str, Any] | None:
    """Where the plan has none of its |V|, a, J limits active: the time it loses.

    The rest-to-rest motion at the jerk-limited bound has one of them active at every
    instant (J at +-J_max, or a at +-a_max, or |V| at its limit): a stretch where none
    is within ``tolerance`` of its limit is where a plan is slower than the bound, and
    where refining its mesh can buy time back. From the plan's velocity polynomials on
    a uniform grid of ``points_per_interval`` points per mean node interval. None
    unless all three limits are set.
    """
    prob: Mapping[str, Any] = plan.problem
    limits = [prob.get(k) for k in ("speed_max_m_s", "accel_max_m_s2", "jerk_max_m_s3")]
    if any(v is None for v in limits) or not all(n in plan.state_names
                                                 for n in velocity_names):
        return None
    vmax, amax, jmax = (float(v) for v in limits)  # type: ignore[arg-type]
    steps = max(points_per_interval * (plan.node_count - 1), 2)
    t = np.linspace(0.0, plan.tf_s, steps + 1)
    V, dV, ddV = (plan.states_at(t, velocity_names, k) for k in range(3))
    speed, accel, jerk = speed_derivatives(V, dV, ddV)
    slack = ((speed < (1 - tolerance) * vmax) & (np.abs(accel) < (1 - tolerance) * amax)
             & (np.abs(jerk) < (1 - tolerance) * jmax))
    slack[[0, -1]] = False  # the hover instants themselves
    cell = slack[:-1] & slack[1:]  # grid cells with no limit active at either end
    edges = np.flatnonzero(np.diff(np.concatenate([[0], cell.astype(int), [0]])))
    intervals = [[float(t[a]), float(t[b])] for a, b in zip(edges[::2], edges[1::2],
                                                             strict=True)]
    return {"no_limit_active_s": float(sum(b - a for a, b in intervals)),
            "intervals_s": intervals, "tolerance": tolerance}


def _wind(plan: Plan) -> FloatArray:
    return np.asarray(plan.problem.get("wind_ned_m_s") or [0.0, 0.0, 0.0], dtype=float)


def excess_at_samples(plan: Plan, points_per_interval: int = POINTS_PER_INTERVAL,
                      velocity_names: tuple[str, ...] | None = None
                      ) -> tuple[np.ndarray, FloatArray, dict[str, FloatArray]]:
    """(segment, tau, {bound: relative excess at each sample}) on the dense grid: box
    bounds, control rates, |V|, a, J of the velocity polynomials, and each obstacle's
    margin (``obstacle_k``: how far inside radius + margin, over the radius)."""
    prob: Mapping[str, Any] = plan.problem
    out: dict[str, FloatArray] = {}
    _, X, U, seg_of, tau = sample_points(plan, points_per_interval)
    for name, pair in (prob.get("state_bounds") or {}).items():
        if name in plan.state_names:
            lo, hi = _bound(pair)
            out[name] = excess_each(X[0][:, plan.state_names.index(name)], lo, hi)
    for name, pair in (prob.get("control_bounds") or {}).items():
        if name in plan.control_names:
            lo, hi = _bound(pair)
            out[name] = excess_each(U[0][:, plan.control_names.index(name)], lo, hi)
    for name, pair in (prob.get("control_rate_bounds_per_s") or {}).items():
        if name in plan.control_names:
            lo, hi = _bound(pair)
            out[f"d({name})/dt"] = excess_each(U[1][:, plan.control_names.index(name)], lo, hi)
    if velocity_names is None:
        model = model_for(plan.model)
        velocity_names = model_velocity_names(model)
    if all(n in plan.state_names for n in velocity_names):
        idx = [plan.state_names.index(n) for n in velocity_names]
        out.update(_speed_limit_excess_each(plan, X[0][:, idx], X[1][:, idx], X[2][:, idx]))
    pos = X[0][:, [plan.state_names.index(n) for n in ("px", "py", "pz")]]
    for k, ob in enumerate(_obstacles(plan)):
        margin = float((prob.get("obstacles") or [])[k].get("clearance_m") or 0.0)
        out[f"obstacle_{k}"] = np.maximum(0.0, (margin - ob.distance_m(pos)) / ob.size_m)
    return seg_of, tau, out


def _obstacles(plan: Plan) -> list[Any]:
    from planner.problem import obstacle_from_dict

    return [obstacle_from_dict(o) for o in plan.problem.get("obstacles") or []]


def dense_check(plan: Plan, points_per_interval: int = POINTS_PER_INTERVAL,
                velocity_names: tuple[str, ...] | None = None) -> dict[str, float]:
    """Largest relative excess per bound on a grid of >= 20 points per node interval."""
    _, _, each = excess_at_samples(plan, points_per_interval, velocity_names)
    return {name: float(np.max(v, initial=0.0)) for name, v in each.items()}


def clearances(plan: Plan, points_per_interval: int = 4 * POINTS_PER_INTERVAL
               ) -> list[dict[str, Any]]:
    """Per obstacle: the smallest (exact) distance of the planned path from its surface,
    where (time and NED position), the margin it was to keep, and the side the plan
    passes it on (planner.roadmap.passing_sides: its homotopy, to hold against the
    guess's ``problem.method.path_sides``)."""
    from planner.roadmap import passing_sides

    out = []
    raw = plan.problem.get("obstacles") or []
    t, X, _, _, _ = sample_points(plan, points_per_interval)
    pos = X[0][:, [plan.state_names.index(n) for n in ("px", "py", "pz")]]
    obstacles = _obstacles(plan)
    margins = [float(raw[k].get("clearance_m") or 0.0) for k in range(len(obstacles))]
    sides = passing_sides(pos, obstacles)
    for k, ob in enumerate(obstacles):
        d = ob.distance_m(pos)
        i = int(np.argmin(d))
        out.append({"obstacle": f"obstacle {k} ({ob.describe()})", "index": k,
                    "clearance_m": float(d[i]), "margin_m": margins[k],
                    "at_s": float(t[i]), "at_ned_m": pos[i].tolist(), "side": sides[k]})
    return out


def waypoint_misses(plan: Plan) -> list[dict[str, Any]]:
    """Per waypoint of the plan's problem, the planned miss: at its passage time (the
    plan's ``waypoints``; where a plan has none, its closest approach), the distance
    from the point (``miss_m``) and what it may be (``allowed_m``: a gate's radius,
    else 0, judged with the verdict's ``waypoint_m``); for a gate with a normal, the
    distance off its plane and the speed along the normal (> 0: crossed forwards); for a
    waypoint with a heading, the planned heading's error there (``yaw_error_rad``)."""
    from planner.problem import waypoint_from_dict

    times = {w.index: w.time_s for w in plan.waypoints}
    t_all, X, _, _, _ = sample_points(plan, POINTS_PER_INTERVAL)
    pos_all = X[0][:, [plan.state_names.index(n) for n in ("px", "py", "pz")]]
    out = []
    for i, raw in enumerate(plan.problem.get("waypoints") or []):
        wp = waypoint_from_dict(raw)
        c = np.asarray(wp.position_ned_m)
        t = times.get(i)
        if t is None:
            t = float(t_all[int(np.argmin(np.linalg.norm(pos_all - c, axis=1)))])
        p = plan.position_ned_m(t)[0]
        item: dict[str, Any] = {"index": i, "kind": wp.kind, "time_s": float(t),
                                "position_ned_m": c.tolist(), "planned_ned_m": p.tolist(),
                                "miss_m": float(np.linalg.norm(p - c)),
                                "allowed_m": float(wp.radius_m or 0.0)}
        n_hat = wp.unit_normal
        if n_hat is not None:
            item["plane_offset_m"] = float(abs(np.dot(p - c, n_hat)))
            # arriving at the gate: just before its time (the joint's left element)
            v = plan.position_ned_m(max(0.0, t - 1e-9), derivative=1)[0]
            item["normal_speed_m_s"] = float(np.dot(v, n_hat))
        if wp.yaw_rad is not None and "psi" in plan.state_names:
            psi = float(plan.states_at(t, ("psi",))[0, 0])
            item["yaw_rad"] = wp.yaw_rad
            # the heading's error, either way round (a plan's psi may be a turn away)
            item["yaw_error_rad"] = float(abs(math.remainder(psi - wp.yaw_rad, 2 * math.pi)))
        out.append(item)
    return out


def pointing_check(plan: Plan) -> dict[str, Any]:
    """The worst angle between the heading and the line of sight to the problem's
    ``point_at_ned_m`` on the dense grid, and when."""
    from planner.pointing import pointing_errors_rad

    target = [float(v) for v in plan.problem["point_at_ned_m"]]
    t = dense_times(plan)
    err = pointing_errors_rad(plan.states_at(t, ("px", "py")),
                              plan.states_at(t, ("psi",))[:, 0], target)
    k = int(np.argmax(err))
    return {"point_at_ned_m": target, "max_error_rad": float(err[k]),
            "max_error_t_s": float(t[k])}


def validate_plan(plan: Plan, model: Any = None,
                  points_per_interval: int = POINTS_PER_INTERVAL) -> dict[str, Any]:
    """The checks; the dict a plan file's ``"validation"`` holds."""
    if points_per_interval < 20:
        raise ValueError("the dense check needs >= 20 points per node interval")
    model = model if model is not None else model_for(plan.model)
    result: dict[str, Any] = {}
    if model is not None:
        result.update(rk_deviation(plan, model))
    else:
        result["rk_max_position_deviation_m"] = None
        result["rk_status"] = f"no model {plan.model!r} in mintraj to integrate"
    dense = dense_check(plan, points_per_interval,
                        model_velocity_names(model) if model is not None else None)
    result["dense_excess"] = dense
    result["dense_max_excess"] = max(dense.values(), default=0.0)
    result["clearances"] = clearances(plan)
    if plan.problem.get("waypoints"):
        result["waypoints"] = waypoint_misses(plan)
    if plan.problem.get("point_at_ned_m") is not None:
        result["pointing"] = pointing_check(plan)
    result["dense_points_per_interval"] = points_per_interval
    if model is not None:
        result["model_kinematics"] = model_kinematics(plan, model, points_per_interval)
        slack = limit_slack(plan, model_velocity_names(model),
                            points_per_interval)
        if slack is not None:
            result["limit_slack"] = slack
    result["verdict"] = judge_plan(plan, result).to_dict()
    return result


def judge_plan(plan: Plan, validation: Mapping[str, Any]) -> Any:
    """The verdict of ``validation`` by the tolerances the plan was solved to, with the
    change of t_f on the planner's last mesh refinement (when it refined)."""
    from planner.verdict import Tolerances, judge

    tol = (plan.problem.get("method") or {}).get("tolerances") or {}
    tolerances = Tolerances(**{k: float(v) for k, v in tol.items()
                               if k in Tolerances.__dataclass_fields__})
    refinement = plan.solver.get("refinement") or {}
    change = refinement.get("tf_change")
    if change is None and refinement and not refinement.get("pinned", True):
        change = math.nan  # self-refined, but no finer mesh solved to compare with
    return judge(validation, tolerances, None if change is None else float(change))
