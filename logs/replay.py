"""Replay: a recorded flight against its plan -> metrics.json, PNG plots, report.md.

``replay(flight_path, out_dir, plan=None)`` is what ``mintraj replay`` runs. The plan is
the one attached to the MCAP file unless given (a Plan or a plan file path); a tlog holds
no plan, so it must be given. Alignment and metrics: logs/metrics.py.

The report says what was flown: the conditions the flight recorded (metadata
``conditions``: wind, gusts, seed, link faults, as `mintraj flight-test` writes them), where
the plan came from, and warnings when the plan does not fit the flight (it starts far from
the vehicle, or lasts longer or shorter than what was streamed) or differs from the plan
attached to the log. The plan's obstacles (logs/obstacles.py) are drawn on the map and
listed with the flown clearance: the least distance from the flown path, over the plan's
span, to each obstacle's surface, against the margin the plan asked for. The plan's
waypoints and gates are listed with the flown miss at each (logs/waypoints.py: the
closest approach within a window around the planned time, or in order for a mission),
and each gate passed or not; ``gates_missed`` says which were not, one line each.
"""

from __future__ import annotations

import json
import math
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from logs.metrics import Alignment, Metrics, align, compare, plan_fit_warnings, require_positions
from logs.obstacles import Clearance, clearances, plan_obstacles
from logs.reader import FlightLog, LogReadError, read_flight
from logs.waypoints import FlownMiss, flown_misses, missed_gates, planned_waypoints
from planner.plan import Plan, PlanFileError, load_plan

METRICS_FORMAT = "mintraj-replay/1"
METADATA_CONDITIONS = "conditions"


def _stderr(text: str) -> None:
    print(f"warning: {text}", file=sys.stderr)


@dataclass(frozen=True)
class ReplayResult:
    out_dir: Path
    metrics: Metrics
    alignment: Alignment
    metrics_path: Path
    report_path: Path
    plots: tuple[Path, ...]
    warnings: tuple[str, ...]
    waypoints: tuple[FlownMiss, ...] = ()
    gates_missed: tuple[str, ...] = ()  # one line per gate not passed in flight


def resolve_plan(flight: FlightLog, plan: Plan | str | Path | None,
                 source: str | None = None) -> tuple[Plan, str]:
    """The plan to compare with, and where it came from (``source`` when the caller
    knows better, e.g. the flight test's --plan file)."""
    if isinstance(plan, Plan):
        return plan, source or "the caller (a Plan object)"
    if plan is not None:
        try:
            return load_plan(plan), source or f"the file {plan}"
        except PlanFileError as err:
            raise LogReadError(str(err)) from None
    if flight.plan is None:
        where = "a tlog holds no plan" if flight.format == "tlog" else "no plan.json attached"
        raise LogReadError(f"{flight.source.name}: no plan found ({where}); "
                           "pass the plan file with --plan plan.json")
    return flight.plan, source or "the plan.json attached to the log"


def replay(flight_path: str | Path, out_dir: str | Path, plan: Plan | str | Path | None = None,
           *, plan_source: str | None = None, plan_start_s: float | None = None,
           origin_offset_ned_m: tuple[float, float, float] | None = None, plots: bool = True,
           warn: Callable[[str], None] = _stderr) -> ReplayResult:
    """Compare one flight with its plan and write the report into ``out_dir``."""
    flight = read_flight(flight_path)
    for text in flight.warnings:
        warn(text)
    the_plan, source = resolve_plan(flight, plan, plan_source)
    require_positions(flight)
    alignment = align(flight, the_plan, plan_start_s, origin_offset_ned_m)
    metrics, comparison = compare(flight, the_plan, alignment)
    warnings = list(flight.warnings)
    fit = _attachment_warnings(flight, the_plan) + plan_fit_warnings(flight, the_plan,
                                                                     alignment)
    for text in fit:
        warn(text)
    warnings += fit
    flown = _flown_clearances(flight, the_plan, alignment)
    misses = _flown_misses(flight, the_plan, alignment)
    gates_missed = missed_gates(misses)
    pointing = flown_pointing(flight, the_plan, alignment)
    skipped = plan_obstacles(the_plan.problem)[1]
    conditions = dict(flight.metadata.get(METADATA_CONDITIONS, {}))
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    figures: list[Path] = []
    if plots:
        from logs.plots import plot_all  # matplotlib only when drawing
        figures = plot_all(flight, the_plan, alignment, comparison, out)
    body = {
        "format": METRICS_FORMAT,
        "source": str(flight.source),
        "source_format": flight.format,
        "complete": flight.complete,
        "warnings": warnings,
        "plan": source,
        "plan_model": the_plan.model,
        "conditions": {k: _metadata_value(v) for k, v in conditions.items()},
        "frame": "local NED; per-axis x north, y east, z down",
        "message_count": flight.message_count,
        "setpoint_stream_start_s": alignment.setpoint_stream_start_s,
        **metrics.to_dict(),
        "obstacles": [c.to_dict() for c in flown],
        "obstacles_skipped": list(skipped),
        "waypoints": [m.to_dict() for m in misses],
        "gates_missed": gates_missed,
        "pointing": pointing,
    }
    metrics_path = out / "metrics.json"
    metrics_path.write_text(json.dumps(body, indent=1, allow_nan=False) + "\n")
    report_path = out / "report.md"
    report_path.write_text(_report(flight, the_plan, source, metrics, figures, warnings,
                                   conditions, flown, skipped, misses, gates_missed,
                                   pointing))
    return ReplayResult(out, metrics, alignment, metrics_path, report_path, tuple(figures),
                        tuple(warnings), misses, tuple(gates_missed))


def _metadata_value(text: str) -> object:
    """Metadata values are strings; numbers and JSON written by the recorder come back."""
    try:
        return json.loads(text)
    except ValueError:
        return text


def _attachment_warnings(flight: FlightLog, plan: Plan) -> list[str]:
    attached = flight.plan
    if attached is None or attached.to_json() == plan.to_json():
        return []
    apart_m = float(np.linalg.norm(plan.position_ned_m(0.0)[0]
                                   - attached.position_ned_m(0.0)[0]))
    return [f"the plan compared is not the one attached to the log: t_f {plan.tf_s:.3f} s "
            f"against {attached.tf_s:.3f} s, starts {apart_m:.2f} m apart (plan frame)"]


def _flown_clearances(flight: FlightLog, plan: Plan, alignment: Alignment
                      ) -> tuple[Clearance, ...]:
    """Closest approach to each obstacle over the plan's span, in the plan's frame."""
    obstacles = plan_obstacles(plan.problem)[0]
    track = flight.track
    t = track.t_s - alignment.plan_start_vehicle_s
    inside = (t >= 0.0) & (t <= plan.tf_s)
    flown = track.position_ned_m[inside] - np.asarray(alignment.origin_offset_ned_m)
    return clearances(obstacles, t[inside], flown)


def _flown_misses(flight: FlightLog, plan: Plan, alignment: Alignment
                  ) -> tuple[FlownMiss, ...]:
    """Each planned waypoint's flown miss, in the plan's frame; a mission (which keeps
    the path, not the timing) in order, a stream by planned time."""
    waypoints = planned_waypoints(plan)
    if not waypoints:
        return ()
    track = flight.track
    flown = track.position_ned_m - np.asarray(alignment.origin_offset_ned_m)
    return flown_misses(waypoints, track.t_s - alignment.plan_start_vehicle_s, flown,
                        in_order=alignment.source == "mission start")


def flown_pointing(flight: FlightLog, plan: Plan, alignment: Alignment
                   ) -> dict[str, Any] | None:
    """With the plan's point of interest: the flown heading's angle to the line of sight
    from the flown position (plan frame), over the plan's duration; None without a
    target or without ATTITUDE in the log."""
    target = plan.problem.get("point_at_ned_m")
    t_head = flight.heading_t_s - alignment.plan_start_vehicle_s
    inside = (t_head >= 0.0) & (t_head <= plan.tf_s)
    track = flight.track
    if target is None or not np.any(inside) or len(track) < 2:
        return None
    from planner.pointing import pointing_errors_rad

    t_track = track.t_s - alignment.plan_start_vehicle_s
    flown = track.position_ned_m - np.asarray(alignment.origin_offset_ned_m)
    xy = np.column_stack([np.interp(t_head[inside], t_track, flown[:, k]) for k in (0, 1)])
    err = pointing_errors_rad(xy, flight.heading_yaw_rad[inside], [float(v) for v in target])
    k = int(np.argmax(err))
    return {"point_at_ned_m": [float(v) for v in target], "samples": int(err.size),
            "max_error_rad": float(err[k]), "max_error_t_s": float(t_head[inside][k]),
            "rms_error_rad": float(np.sqrt(np.mean(err**2)))}


def _pointing_lines(pointing: dict[str, Any] | None) -> list[str]:
    if pointing is None:
        return []
    return ["## Pointing (flown)", "",
            f"- Nose to the target {pointing['point_at_ned_m']}: worst "
            f"{math.degrees(pointing['max_error_rad']):.2f} deg at plan time "
            f"{pointing['max_error_t_s']:.2f} s, RMS {math.degrees(pointing['rms_error_rad']):.2f}"
            f" deg over {pointing['samples']} ATTITUDE samples", ""]


def _waypoint_lines(misses: tuple[FlownMiss, ...], gates_missed: list[str]) -> list[str]:
    if not misses:
        return []
    lines = ["## Waypoints and gates (plan frame, NED m; miss = closest flown approach to "
             "the waypoint, a gate's centre)", "",
             "| waypoint | what | planned at (s) | window (s) | flown miss (m) | at (s) | "
             "plane crossing from centre (m) | gate passed |", "|---|---|---|---|---|---|---|---|"]
    for m in misses:
        w = m.waypoint
        passed = "" if m.passed is None else ("yes" if m.passed else "**no**")
        plane = "" if w.normal_ned is None else _fmt(m.plane_miss_m)
        lines.append(f"| {w.index} | {w.describe()} | {w.time_s:.2f} | "
                     f"{m.window_s[0]:.2f}..{m.window_s[1]:.2f} | {_fmt(m.miss_m)} | "
                     f"{_fmt(m.at_t_s, 2)} | {plane} | {passed} |")
    lines += [f"- **Missed**: {line}" for line in gates_missed]
    lines.append("")
    return lines


def _fmt(value: float | None, digits: int = 3) -> str:
    return "n/a" if value is None else f"{value:.{digits}f}"


_CONDITION_NAMES = {"vehicle": "vehicle", "autopilot": "autopilot face",
                    "backend": "ground-station backend", "speed": "SITL speed factor",
                    "wind_m_s": "steady wind (m/s)", "gust_m_s": "Dryden gusts (m/s)",
                    "seed": "seed", "link_faults": "link faults"}


def _conditions(conditions: dict[str, str]) -> list[str]:
    if not conditions:
        return ["- Conditions: not recorded in this log (a flight not flown by `mintraj "
                "flight-test`, or an older log)"]
    parts = [f"{_CONDITION_NAMES.get(k, k)} {v}" for k, v in conditions.items()]
    return ["- Conditions: " + "; ".join(parts)]


def _obstacle_lines(flown: tuple[Clearance, ...], skipped: tuple[str, ...]) -> list[str]:
    if not flown and not skipped:
        return []
    lines = ["## Obstacles (plan frame, NED m; clearance = distance from the flown path to "
             "the surface)", "",
             "| obstacle | shape | margin asked (m) | closest flown (m) | at plan time (s) | "
             "margin kept |", "|---|---|---|---|---|---|"]
    for c in flown:
        o = c.obstacle
        shape = (f"radius {o.radius_m:g} at {', '.join(f'{v:g}' for v in o.centre_ned_m[:2])}"
                 if o.kind == "vertical-cylinder" else
                 f"radius {o.radius_m:g} at {', '.join(f'{v:g}' for v in o.centre_ned_m)}"
                 if o.kind == "sphere" else
                 f"{' x '.join(f'{v:g}' for v in o.size_ned_m)} at "
                 f"{', '.join(f'{v:g}' for v in o.centre_ned_m)}")
        lines.append(f"| {o.index} | {o.kind}, {shape} | {o.clearance_m:g} | "
                     f"{c.min_distance_m:.3f} | {c.at_t_s:.2f} | "
                     f"{'yes' if c.kept_margin else '**no**'} |")
    lines += [f"- Not drawn or checked: {note}" for note in skipped]
    lines.append("")
    return lines


def _report(flight: FlightLog, plan: Plan, plan_source: str, m: Metrics,
            figures: list[Path], warnings: list[str], conditions: dict[str, str],
            flown: tuple[Clearance, ...], skipped: tuple[str, ...],
            misses: tuple[FlownMiss, ...] = (), gates_missed: list[str] | None = None,
            pointing: dict[str, Any] | None = None) -> str:
    lines = [
        f"# Replay of `{flight.source.name}`",
        "",
        f"- Source: {flight.format}, {flight.message_count} messages"
        + ("" if flight.complete else " (**file cut short: no footer; complete messages "
                                      "recovered**)"),
        f"- Plan: model `{plan.model}`, {plan.tf_s:.3f} s, from {plan_source}",
        *_conditions(conditions),
        f"- Plan start: vehicle time {m.plan_start_vehicle_s:.3f} s (aligned by {m.alignment}); "
        f"origin offset (vehicle NED - plan NED) "
        f"{', '.join(f'{v:.3f}' for v in m.origin_offset_ned_m)} m "
        f"({m.origin_offset_source})",
        f"- Flight: {m.flight_duration_s:.2f} s of positions ({m.position_samples} samples), "
        f"{m.setpoints} setpoints; compared {m.compared_samples} samples over "
        f"{m.compared_duration_s:.2f} s",
    ]
    lines += [f"- Warning: {w}" for w in warnings]
    lines += [
        "",
        "## Tracking (flown minus plan, local NED)",
        "",
        "| quantity | 3-D | x north | y east | z down |",
        "|---|---|---|---|---|",
        f"| RMS position error (m) | {_fmt(m.rms_position_error_m)} | "
        f"{_fmt(m.rms_position_error_x_m)} | {_fmt(m.rms_position_error_y_m)} | "
        f"{_fmt(m.rms_position_error_z_m)} |",
        f"| max position error (m) | {_fmt(m.max_position_error_m)} | "
        f"{_fmt(m.max_position_error_x_m)} | {_fmt(m.max_position_error_y_m)} | "
        f"{_fmt(m.max_position_error_z_m)} |",
        f"| RMS velocity error (m/s) | {_fmt(m.rms_velocity_error_m_s)} | "
        f"{_fmt(m.rms_velocity_error_x_m_s)} | {_fmt(m.rms_velocity_error_y_m_s)} | "
        f"{_fmt(m.rms_velocity_error_z_m_s)} |",
        "",
        f"- Max velocity error: {_fmt(m.max_velocity_error_m_s)} m/s",
        f"- Lag (velocity cross-correlation, + = vehicle behind): {_fmt(m.lag_s)} s",
        f"- Distance from the flown path to the planned path: RMS "
        f"{_fmt(m.rms_path_distance_m)} m, max {_fmt(m.max_path_distance_m)} m",
        f"- Largest setpoint deviation from the plan (what was sent vs planned): "
        f"{_fmt(m.max_setpoint_deviation_m, 6)} m",
        "",
    ]
    lines += _obstacle_lines(flown, skipped)
    lines += _waypoint_lines(misses, gates_missed or [])
    lines += _pointing_lines(pointing)
    titles = {"path_horizontal.png": "Horizontal path", "position.png": "Position",
              "velocity.png": "Velocity", "error.png": "Error, flight modes shaded"}
    for fig in figures:
        lines += [f"## {titles.get(fig.name, fig.stem)}", "", f"![{fig.stem}]({fig.name})", ""]
    if flight.modes:
        lines += ["## Flight modes", "", "| plan time (s) | mode | armed |", "|---|---|---|"]
        lines += [f"| {c.t_s - m.plan_start_vehicle_s:.2f} | {c.mode} | "
                  f"{'yes' if c.armed else 'no'} |" for c in flight.modes]
        lines.append("")
    if flight.events:
        lines += ["## Events", ""]
        lines += [f"- {e.t_s - m.plan_start_vehicle_s:.2f} s (level {e.level}): {e.text}"
                  for e in flight.events[:50]]
        if len(flight.events) > 50:
            lines.append(f"- ... {len(flight.events) - 50} more")
        lines.append("")
    return "\n".join(lines)
