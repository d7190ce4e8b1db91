"""PNG plots of a replay (matplotlib's object API on the Agg canvas: no global pyplot state).

Times on every time axis are plan time (s after the aligned plan start); space is local NED
drawn as a map (east right, north up) for the horizontal path and as north, east, down
against time for the rest.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Circle, Patch, Rectangle
from numpy.typing import NDArray

from logs.metrics import Alignment, Comparison
from logs.obstacles import BOX, plan_obstacles
from logs.reader import FlightLog, ModeChange
from planner.plan import Plan
from planner.reference import plan_reference

FloatArray = NDArray[np.float64]
AXIS_LABELS = ("north x", "east y", "down z")
MAX_POINTS = 2500  # per line; more only slows Agg down, the eye sees no difference
PLAN_STYLE = {"color": "0.1", "lw": 1.4, "ls": "--", "label": "plan", "zorder": 3}
SETPOINT_STYLE = {"color": "tab:orange", "ms": 3.0, "ls": "none", "marker": "o",
                  "alpha": 0.45, "label": "setpoints sent", "zorder": 2}
FLOWN_STYLE = {"color": "tab:blue", "lw": 1.3, "label": "flown"}
MODE_COLORS = ("tab:green", "tab:purple", "tab:red", "tab:olive", "tab:cyan", "tab:brown",
               "tab:pink", "tab:gray")


def _thin(n: int, limit: int = MAX_POINTS) -> slice:
    return slice(None, None, max(1, -(-n // limit)))


def _save(fig: Figure, path: Path) -> Path:
    FigureCanvasAgg(fig)
    fig.savefig(path, dpi=110)
    return path


def _plan_samples(plan: Plan, t_lo: float, t_hi: float) -> FloatArray:
    return np.linspace(min(0.0, t_lo), max(plan.tf_s, t_hi), 1500)


def plot_all(flight: FlightLog, plan: Plan, alignment: Alignment, comparison: Comparison,
             out_dir: Path) -> list[Path]:
    """Write the four figures; returns their paths."""
    t_track = flight.track.t_s - alignment.plan_start_vehicle_s
    t_sp = flight.setpoints.t_s - alignment.plan_start_vehicle_s
    t_lo, t_hi = float(t_track[0]), float(t_track[-1])
    grid = _plan_samples(plan, t_lo, t_hi)
    return [
        _horizontal(flight, plan, alignment, out_dir / "path_horizontal.png"),
        _series(flight.track.position_ned_m, flight.setpoints.position_ned_m,
                alignment.planned_ned_m(plan, grid), t_track, t_sp, grid, "position (m)",
                "Position against time (NED)", out_dir / "position.png"),
        _series(flight.track.velocity_ned_m_s, flight.setpoints.velocity_ned_m_s,
                plan_reference(plan, grid).velocity_ned_m_s, t_track, t_sp, grid, "velocity (m/s)",
                "Velocity against time (NED)", out_dir / "velocity.png"),
        _errors(comparison, flight.modes, alignment, (t_lo, t_hi), out_dir / "error.png"),
    ]


def _horizontal(flight: FlightLog, plan: Plan, alignment: Alignment, path: Path) -> Path:
    fig = Figure(figsize=(7.0, 6.0))
    ax = fig.add_subplot()
    planned = alignment.planned_ned_m(plan, np.linspace(0.0, plan.tf_s, 1500))
    ax.plot(planned[:, 1], planned[:, 0], **PLAN_STYLE)  # type: ignore[arg-type]
    sp = flight.setpoints.position_ned_m
    s = _thin(len(sp), 300)
    if len(sp):
        ax.plot(sp[s, 1], sp[s, 0], **SETPOINT_STYLE)  # type: ignore[arg-type]
    p = flight.track.position_ned_m
    k = _thin(len(p))
    ax.plot(p[k, 1], p[k, 0], **FLOWN_STYLE)  # type: ignore[arg-type]
    ax.plot(planned[0, 1], planned[0, 0], "k^", ms=8, label="plan start")
    ax.plot(planned[-1, 1], planned[-1, 0], "ks", ms=8, label="plan end")
    _obstacles(ax, plan, alignment)
    ax.set_xlabel("east y (m)")
    ax.set_ylabel("north x (m)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=9)
    ax.set_title("Horizontal path (map view, north up)")
    fig.subplots_adjust(left=0.11, right=0.97, top=0.93, bottom=0.09)
    return _save(fig, path)


def _footprint(kind: str, e: float, n: float, radius_m: float,
               size_ned_m: tuple[float, float, float], grow_m: float) -> Patch:
    if kind == BOX:
        de, dn = size_ned_m[1] + 2 * grow_m, size_ned_m[0] + 2 * grow_m
        return Rectangle((e - de / 2, n - dn / 2), de, dn)
    return Circle((e, n), radius_m + grow_m)


def _obstacles(ax: Axes, plan: Plan, alignment: Alignment) -> None:
    """Each obstacle's footprint (a sphere's widest circle), its margin dashed, numbered."""
    shift = np.asarray(alignment.origin_offset_ned_m)
    shells = 0
    for k, ob in enumerate(plan_obstacles(plan.problem)[0]):
        n, e = (np.asarray(ob.centre_ned_m) + shift)[:2]
        body = _footprint(ob.kind, e, n, ob.radius_m, ob.size_ned_m, 0.0)
        body.set(facecolor="tab:red", edgecolor="tab:red", alpha=0.35,
                 label="obstacle" if k == 0 else None)
        ax.add_patch(body)
        if ob.clearance_m > 0:
            shell = _footprint(ob.kind, e, n, ob.radius_m, ob.size_ned_m, ob.clearance_m)
            shell.set(fill=False, linestyle="--", edgecolor="tab:red",
                      label="clearance margin" if shells == 0 else None)
            shells += 1
            ax.add_patch(shell)
        ax.annotate(str(ob.index), (e, n), ha="center", va="center", fontsize=8)


def _series(flown: FloatArray, sent: FloatArray, planned: FloatArray, t_flown: FloatArray,
            t_sent: FloatArray, t_plan: FloatArray, ylabel: str, title: str,
            path: Path) -> Path:
    fig = Figure(figsize=(9.0, 7.5))
    axes = fig.subplots(3, 1, sharex=True)
    k = _thin(len(t_flown))
    s = _thin(len(t_sent), 300)
    for i, ax in enumerate(axes):
        ax.plot(t_plan, planned[:, i], **PLAN_STYLE)
        if len(t_sent):
            ax.plot(t_sent[s], sent[s, i], **SETPOINT_STYLE)
        ax.plot(t_flown[k], flown[k, i], **FLOWN_STYLE)
        ax.set_ylabel(f"{AXIS_LABELS[i]}\n{ylabel}")
        ax.grid(True, alpha=0.3)
    axes[0].legend(loc="best", fontsize=9)
    axes[0].set_title(title)
    axes[-1].set_xlabel("plan time (s)")
    # fixed margins: tight_layout costs a quarter of the plotting time
    fig.subplots_adjust(left=0.11, right=0.98, top=0.95, bottom=0.07, hspace=0.1)
    return _save(fig, path)


def _shade_modes(ax: Axes, modes: Sequence[ModeChange], t0: float, span: tuple[float, float],
                 colors: dict[str, str]) -> None:
    for i, change in enumerate(modes):
        start = change.t_s - t0
        end = modes[i + 1].t_s - t0 if i + 1 < len(modes) else span[1]
        start, end = max(start, span[0]), min(end, span[1])
        if end <= start:
            continue
        color = colors.setdefault(change.mode, MODE_COLORS[len(colors) % len(MODE_COLORS)])
        ax.axvspan(start, end, color=color, alpha=0.12, lw=0)


def _errors(comparison: Comparison, modes: Sequence[ModeChange], alignment: Alignment,
            span: tuple[float, float], path: Path) -> Path:
    fig = Figure(figsize=(9.0, 6.5))
    ax_err, ax_dist = fig.subplots(2, 1, sharex=True)
    t = comparison.t_plan_s
    k = _thin(t.size)
    e = comparison.position_error_ned_m
    colors: dict[str, str] = {}
    for ax in (ax_err, ax_dist):
        _shade_modes(ax, modes, alignment.plan_start_vehicle_s, span, colors)
    ax_err.plot(t[k], np.linalg.norm(e, axis=1)[k], color="k", lw=1.4, label="|error| 3-D")
    for i, color in enumerate(("tab:red", "tab:green", "tab:blue")):
        ax_err.plot(t[k], e[k, i], color=color, lw=0.9, label=f"{AXIS_LABELS[i]}")
    ax_err.axhline(0.0, color="0.5", lw=0.6)
    ax_err.set_ylabel("position error (m)\nflown - plan")
    ax_err.grid(True, alpha=0.3)
    handles, labels = ax_err.get_legend_handles_labels()
    handles += [Patch(color=c, alpha=0.25) for c in colors.values()]
    labels += [f"mode {m}" for m in colors]
    ax_err.legend(handles, labels, loc="upper right", fontsize=8, ncol=2)
    ax_err.set_title("Tracking error against time (flight modes shaded)")
    ax_dist.plot(t[k], comparison.path_distance_m[k], color="tab:purple", lw=1.2)
    ax_dist.set_ylabel("distance to\nplanned path (m)")
    ax_dist.set_xlabel("plan time (s)")
    ax_dist.grid(True, alpha=0.3)
    ax_dist.set_xlim(span)
    fig.subplots_adjust(left=0.11, right=0.98, top=0.94, bottom=0.08, hspace=0.1)
    return _save(fig, path)
