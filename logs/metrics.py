"""Tracking metrics: what flew against what was planned, in plan time.

Alignment: plan time 0 is the start of the setpoint stream (the vehicle time of the first
setpoint sent), unless the flight recorded ``/plan/reference`` samples, which say for each
setpoint which plan time it carried (then t0 = median(vehicle time - plan time) over the
samples strictly inside (0, tf); exact also when a ground station streams hold setpoints
before and after the plan), or the caller gives ``plan_start_s``. A mission flight sends
no setpoints: t0 is then its start, the ``mission`` phase on ``/flight/phase``.

Origin: a ground station flies the plan shifted so that it starts where the vehicle stands
(vehicle local NED = plan NED + offset, gcs.setpoints.sample_plan). The offset is the one
the ground station measured (``/tf``, local_ned -> plan_ned), or, in logs without it, read
off the plan references or the setpoints (median of setpoint minus plan over the plan's
span), unless given; the plan is compared in the vehicle's frame, shifted by it.

Errors are vehicle minus plan, local NED, over the vehicle samples whose plan time lies in
[0, tf]. Lag is the delay that maximises the cross-correlation of flown and planned
velocity (all three axes, on a uniform grid at the median sample interval,
refined by a parabola through the peak, searched within +-2 s); positive means the
vehicle is behind the plan.
Path distance is the distance of each flown point to the planned path as a curve (the
plan densely sampled as a polyline), independent of time.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.signal import correlate
from scipy.spatial import cKDTree

from logs.reader import FlightLog, LogReadError
from planner.plan import Plan
from planner.reference import plan_reference

FloatArray = NDArray[np.float64]
AXES = ("x", "y", "z")  # NED: north, east, down


@dataclass(frozen=True)
class Alignment:
    """Plan time t = vehicle time - ``plan_start_vehicle_s``; vehicle local NED = plan NED +
    ``origin_offset_ned_m`` (a ground station flies the plan from where the vehicle stands).
    ``source`` and ``offset_source`` say what set each."""

    plan_start_vehicle_s: float
    source: str  # "setpoints", "reference", "mission start" or "given"
    setpoint_stream_start_s: float | None
    origin_offset_ned_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    offset_source: str = "none"  # "ground station", "reference", "setpoints", "given", "none"
    setpoint_lead_s: float = 0.0  # setpoints were sent this early (plan references say)

    def planned_ned_m(self, plan: Plan, t_plan_s: FloatArray, derivative: int = 0) -> FloatArray:
        """The plan in the vehicle's local frame (position shifted by the origin offset)."""
        out = plan.position_ned_m(t_plan_s, derivative)
        return out + np.asarray(self.origin_offset_ned_m) if derivative == 0 else out


@dataclass(frozen=True)
class Metrics:
    """The comparison's figures (m, m/s, s). Per-axis values are NED x (north), y, z (down)."""

    rms_position_error_m: float
    max_position_error_m: float
    rms_position_error_x_m: float
    rms_position_error_y_m: float
    rms_position_error_z_m: float
    max_position_error_x_m: float
    max_position_error_y_m: float
    max_position_error_z_m: float
    rms_velocity_error_m_s: float
    max_velocity_error_m_s: float
    rms_velocity_error_x_m_s: float
    rms_velocity_error_y_m_s: float
    rms_velocity_error_z_m_s: float
    lag_s: float | None
    rms_path_distance_m: float
    max_path_distance_m: float
    max_setpoint_deviation_m: float | None
    flight_duration_s: float
    plan_duration_s: float
    compared_duration_s: float
    compared_samples: int
    position_samples: int
    setpoints: int
    plan_start_vehicle_s: float
    alignment: str
    origin_offset_ned_m: tuple[float, float, float]
    origin_offset_source: str

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready: NaN and infinities become None (null)."""
        out: dict[str, Any] = {}
        for key, value in asdict(self).items():
            if isinstance(value, float) and not math.isfinite(value):
                value = None
            out[key] = value
        return out


def align(flight: FlightLog, plan: Plan, plan_start_s: float | None = None,
          origin_offset_ned_m: tuple[float, float, float] | None = None) -> Alignment:
    """Plan start in vehicle time, and the origin offset (median of reference - plan, or of
    setpoint - plan where the log has no plan references)."""
    sp = flight.setpoints
    stream_start = float(sp.t_s[0]) if len(sp) else None
    # Reference samples strictly inside the plan: a ground station holding the start
    # before the plan (or the end after it) records t_plan = 0 (or tf) while time runs on.
    ref = flight.reference_t_plan_s
    ok = np.isfinite(ref) & (ref > 0.0) & (ref < plan.tf_s)
    if plan_start_s is not None:
        t0, source = float(plan_start_s), "given"
    elif np.any(ok):
        t0 = float(np.median(flight.reference_t_s[ok] - flight.reference_t_plan_s[ok]))
        source = "reference"
    elif stream_start is not None:
        t0, source = stream_start, "setpoints"
    elif any(p.name == "mission" for p in flight.phases):
        t0 = next(p.t_s for p in flight.phases if p.name == "mission")
        source = "mission start"
    else:
        raise LogReadError(f"{flight.source.name}: no setpoints (SET_POSITION_TARGET_LOCAL_NED "
                           "sent) and no mission start recorded to align the plan with; pass "
                           "--plan-start VEHICLE_TIME_S")
    # The offset from the ground station's own plan samples where the log has them: a
    # setpoint compared with the plan at its send time is off by v * lead when the
    # ground station led its stream by the link delay (gcs.latency), 8 cm at 3.8 m/s.
    ref_pos = flight.reference_position_ned_m
    ref_lead = flight.reference_lead_s
    lead_s = float(np.median(ref_lead[ok])) if len(ref_lead) == len(ref) and np.any(ok) else 0.0
    if origin_offset_ned_m is not None:
        offset = tuple(float(v) for v in origin_offset_ned_m)
        return Alignment(t0, source, stream_start, (offset[0], offset[1], offset[2]), "given",
                         lead_s)
    if flight.frame_offset_ned_m is not None:
        return Alignment(t0, source, stream_start, flight.frame_offset_ned_m, "ground station",
                         lead_s)
    if len(ref_pos) == len(ref):
        use_ref = ok & np.all(np.isfinite(ref_pos), axis=1)
        if np.any(use_ref):
            d = np.median(ref_pos[use_ref] - plan.position_ned_m(ref[use_ref]), axis=0)
            return Alignment(t0, source, stream_start, (float(d[0]), float(d[1]), float(d[2])),
                             "reference", lead_s)
    t = sp.t_s - t0
    use = (t >= 0.0) & (t <= plan.tf_s) & np.all(np.isfinite(sp.position_ned_m), axis=1)
    if not np.any(use):
        return Alignment(t0, source, stream_start)
    d = np.median(sp.position_ned_m[use] - plan.position_ned_m(t[use]), axis=0)
    return Alignment(t0, source, stream_start, (float(d[0]), float(d[1]), float(d[2])),
                     "setpoints")


@dataclass(frozen=True, eq=False)
class Comparison:
    """Per-sample series behind the metrics, for plots: (n,) times, (n, 3) NED."""

    t_plan_s: FloatArray
    position_error_ned_m: FloatArray
    velocity_error_ned_m_s: FloatArray
    path_distance_m: FloatArray


def require_positions(flight: FlightLog) -> None:
    if len(flight.track) == 0:
        raise LogReadError(f"{flight.source.name}: no position messages (LOCAL_POSITION_NED) "
                           "in the file; nothing to compare with the plan")


def compare(flight: FlightLog, plan: Plan, alignment: Alignment) -> tuple[Metrics, Comparison]:
    require_positions(flight)
    track = flight.track
    t_plan_all = track.t_s - alignment.plan_start_vehicle_s
    inside = (t_plan_all >= 0.0) & (t_plan_all <= plan.tf_s)
    if not np.any(inside):
        raise LogReadError(
            f"{flight.source.name}: no position message falls within the plan's "
            f"{plan.tf_s:.2f} s after its start at vehicle time "
            f"{alignment.plan_start_vehicle_s:.3f} s; positions span "
            f"{track.t_s[0]:.3f}..{track.t_s[-1]:.3f} s")
    t = t_plan_all[inside]
    p = track.position_ned_m[inside]
    v = track.velocity_ned_m_s[inside]
    e_p = p - alignment.planned_ned_m(plan, t)
    e_v = v - plan_reference(plan, t).velocity_ned_m_s
    norm_p = np.linalg.norm(e_p, axis=1)
    v_ok = np.all(np.isfinite(e_v), axis=1)
    norm_v = np.linalg.norm(e_v[v_ok], axis=1)
    rms_axis_p = np.sqrt(np.mean(e_p**2, axis=0))
    max_axis_p = np.max(np.abs(e_p), axis=0)
    rms_axis_v = np.sqrt(np.mean(e_v[v_ok] ** 2, axis=0)) if np.any(v_ok) else np.full(3, np.nan)
    distance = path_distance_m(plan, p - np.asarray(alignment.origin_offset_ned_m))
    metrics = Metrics(
        rms_position_error_m=float(np.sqrt(np.mean(norm_p**2))),
        max_position_error_m=float(np.max(norm_p)),
        rms_position_error_x_m=float(rms_axis_p[0]),
        rms_position_error_y_m=float(rms_axis_p[1]),
        rms_position_error_z_m=float(rms_axis_p[2]),
        max_position_error_x_m=float(max_axis_p[0]),
        max_position_error_y_m=float(max_axis_p[1]),
        max_position_error_z_m=float(max_axis_p[2]),
        rms_velocity_error_m_s=float(np.sqrt(np.mean(norm_v**2))) if norm_v.size else math.nan,
        max_velocity_error_m_s=float(np.max(norm_v)) if norm_v.size else math.nan,
        rms_velocity_error_x_m_s=float(rms_axis_v[0]),
        rms_velocity_error_y_m_s=float(rms_axis_v[1]),
        rms_velocity_error_z_m_s=float(rms_axis_v[2]),
        lag_s=_flight_lag_s(t_plan_all, track.velocity_ned_m_s, plan),
        rms_path_distance_m=float(np.sqrt(np.mean(distance**2))),
        max_path_distance_m=float(np.max(distance)),
        max_setpoint_deviation_m=_setpoint_deviation(flight, plan, alignment),
        flight_duration_s=float(track.t_s[-1] - track.t_s[0]),
        plan_duration_s=plan.tf_s,
        compared_duration_s=float(t[-1] - t[0]),
        compared_samples=int(t.size),
        position_samples=len(track),
        setpoints=len(flight.setpoints),
        plan_start_vehicle_s=alignment.plan_start_vehicle_s,
        alignment=alignment.source,
        origin_offset_ned_m=alignment.origin_offset_ned_m,
        origin_offset_source=alignment.offset_source,
    )
    return metrics, Comparison(t, e_p, e_v, distance)


def _flight_lag_s(t_plan_s: FloatArray, velocity_ned_m_s: FloatArray, plan: Plan,
                  max_lag_s: float = 2.0) -> float | None:
    # The whole plan and a margin either side: a late vehicle is still moving after tf.
    keep = ((t_plan_s >= -max_lag_s) & (t_plan_s <= plan.tf_s + max_lag_s)
            & np.all(np.isfinite(velocity_ned_m_s), axis=1))
    return lag_s(t_plan_s[keep], velocity_ned_m_s[keep], plan, max_lag_s)


def lag_s(t_plan_s: FloatArray, velocity_ned_m_s: FloatArray, plan: Plan,
          max_lag_s: float = 2.0) -> float | None:
    """Delay of the flown velocity behind the plan's, by cross-correlation (s)."""
    if t_plan_s.size < 8:
        return None
    dt = float(np.median(np.diff(t_plan_s)))
    if not dt > 0:
        return None
    grid = np.arange(t_plan_s[0], t_plan_s[-1], dt)
    if grid.size < 8:
        return None
    flown = np.column_stack([np.interp(grid, t_plan_s, velocity_ned_m_s[:, k]) for k in range(3)])
    planned = plan_reference(plan, grid).velocity_ned_m_s
    # No mean removal: plan velocity is zero outside [0, tf] (Plan holds its ends), and a
    # mean-removed signal's edges, zero-padded, would pull the peak towards zero lag.
    n = grid.size
    xc = sum(correlate(flown[:, k], planned[:, k], mode="full", method="fft") for k in range(3))
    lags = np.arange(-(n - 1), n)
    window = np.abs(lags) <= min(max_lag_s / dt, n // 2)
    xc, lags = np.asarray(xc)[window], lags[window]
    i = int(np.argmax(xc))
    shift = float(lags[i])
    if 0 < i < xc.size - 1:  # parabola through the peak and its neighbours
        a, b, c = xc[i - 1], xc[i], xc[i + 1]
        denom = a - 2 * b + c
        if denom < 0:
            shift += 0.5 * (a - c) / denom
    return float(shift * dt)


def path_distance_m(plan: Plan, points_ned_m: FloatArray, spacing_m: float = 0.01) -> FloatArray:
    """Distance of each point (n, 3) to the planned path, a polyline sampled ~``spacing_m``."""
    coarse = plan.position_ned_m(np.linspace(0.0, plan.tf_s, 2001))
    length = float(np.sum(np.linalg.norm(np.diff(coarse, axis=0), axis=1)))
    count = int(min(max(2001, length / spacing_m), 200_001))
    path = plan.position_ned_m(np.linspace(0.0, plan.tf_s, count))
    seg_a, seg_b = path[:-1], path[1:]
    _, nearest = cKDTree(path).query(points_ned_m)
    best = np.full(len(points_ned_m), np.inf)
    for offset in (-1, 0):  # the two segments that meet at the nearest vertex
        k = np.clip(nearest + offset, 0, len(seg_a) - 1)
        a, b = seg_a[k], seg_b[k]
        ab = b - a
        denom = np.einsum("ij,ij->i", ab, ab)
        s = np.where(denom > 0, np.einsum("ij,ij->i", points_ned_m - a, ab)
                     / np.where(denom > 0, denom, 1.0), 0.0)
        closest = a + np.clip(s, 0.0, 1.0)[:, None] * ab
        best = np.minimum(best, np.linalg.norm(points_ned_m - closest, axis=1))
    return best


# A plan that starts this far from the vehicle, or lasts this much longer or shorter than
# what was streamed, is not the plan that was flown (a clean SITL flight: 0.1 m, 0 s).
START_MISMATCH_M = 1.0
DURATION_MISMATCH_S = 0.5
DURATION_MISMATCH_FRACTION = 0.05


def plan_fit_warnings(flight: FlightLog, plan: Plan, alignment: Alignment) -> list[str]:
    """Say by how much a plan does not fit the flight: its start against where the
    vehicle was when the plan began, its duration against the plan time streamed."""
    out: list[str] = []
    track = flight.track
    t0 = alignment.plan_start_vehicle_s
    if len(track) and track.t_s[0] <= t0 <= track.t_s[-1]:
        here = np.array([np.interp(t0, track.t_s, track.position_ned_m[:, k]) for k in range(3)])
        start = alignment.planned_ned_m(plan, np.array([0.0]))[0]
        d = float(np.linalg.norm(here - start))
        if d > START_MISMATCH_M:
            out.append(f"the plan starts {d:.2f} m from where the vehicle was when it began "
                       f"(vehicle time {t0:.2f} s; offset {alignment.offset_source}): is this "
                       "the plan that was flown?")
    streamed = flight.reference_t_plan_s[np.isfinite(flight.reference_t_plan_s)]
    if streamed.size:
        flown_tf = float(streamed.max())
        off = plan.tf_s - flown_tf
        if abs(off) > max(DURATION_MISMATCH_S, DURATION_MISMATCH_FRACTION * plan.tf_s):
            out.append(f"the plan lasts {plan.tf_s:.2f} s but the flight streamed "
                       f"{flown_tf:.2f} s of plan ({off:+.2f} s): is this the plan that was "
                       "flown?")
    return out


def _setpoint_deviation(flight: FlightLog, plan: Plan, alignment: Alignment) -> float | None:
    """Largest distance between a sent position setpoint and the plan at the time it was
    due (its send time plus the ground station's lead)."""
    sp = flight.setpoints
    t = sp.t_s - alignment.plan_start_vehicle_s
    ok = (t >= 0.0) & (t <= plan.tf_s) & np.all(np.isfinite(sp.position_ned_m), axis=1)
    if not np.any(ok):
        return None
    due = np.minimum(t[ok] + alignment.setpoint_lead_s, plan.tf_s)
    d = np.linalg.norm(sp.position_ned_m[ok] - alignment.planned_ned_m(plan, due), axis=1)
    return float(np.max(d))
