"""Replay: a recorded flight against its plan -> metrics.json, PNG plots, report.md.

``replay(flight_path, out_dir, plan=None)`` is what ``mintraj replay`` runs. The plan is
the one attached to the MCAP file unless given (a Plan or a plan file path); a tlog holds
no plan, so it must be given. Alignment and metrics: logs/metrics.py.
"""

from __future__ import annotations

import json
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from logs.metrics import Alignment, Metrics, align, compare, require_positions
from logs.reader import FlightLog, LogReadError, read_flight
from planner.plan import Plan, PlanFileError, load_plan

METRICS_FORMAT = "mintraj-replay/1"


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


def resolve_plan(flight: FlightLog, plan: Plan | str | Path | None) -> tuple[Plan, str]:
    if isinstance(plan, Plan):
        return plan, "given"
    if plan is not None:
        try:
            return load_plan(plan), str(plan)
        except PlanFileError as err:
            raise LogReadError(str(err)) from None
    if flight.plan is None:
        where = "a tlog holds no plan" if flight.format == "tlog" else "no plan.json attached"
        raise LogReadError(f"{flight.source.name}: no plan found ({where}); "
                           "pass the plan file with --plan plan.json")
    return flight.plan, "attachment"


def replay(flight_path: str | Path, out_dir: str | Path, plan: Plan | str | Path | None = None,
           *, plan_start_s: float | None = None,
           origin_offset_ned_m: tuple[float, float, float] | None = None, plots: bool = True,
           warn: Callable[[str], None] = _stderr) -> ReplayResult:
    """Compare one flight with its plan and write the report into ``out_dir``."""
    flight = read_flight(flight_path)
    for text in flight.warnings:
        warn(text)
    the_plan, plan_source = resolve_plan(flight, plan)
    require_positions(flight)
    alignment = align(flight, the_plan, plan_start_s, origin_offset_ned_m)
    metrics, comparison = compare(flight, the_plan, alignment)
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
        "warnings": list(flight.warnings),
        "plan": plan_source,
        "plan_model": the_plan.model,
        "frame": "local NED; per-axis x north, y east, z down",
        "message_count": flight.message_count,
        "setpoint_stream_start_s": alignment.setpoint_stream_start_s,
        **metrics.to_dict(),
    }
    metrics_path = out / "metrics.json"
    metrics_path.write_text(json.dumps(body, indent=1, allow_nan=False) + "\n")
    report_path = out / "report.md"
    report_path.write_text(_report(flight, the_plan, plan_source, metrics, figures))
    return ReplayResult(out, metrics, alignment, metrics_path, report_path, tuple(figures),
                        flight.warnings)


def _fmt(value: float | None, digits: int = 3) -> str:
    return "n/a" if value is None else f"{value:.{digits}f}"


def _report(flight: FlightLog, plan: Plan, plan_source: str, m: Metrics,
            figures: list[Path]) -> str:
    lines = [
        f"# Replay of `{flight.source.name}`",
        "",
        f"- Source: {flight.format}, {flight.message_count} messages"
        + ("" if flight.complete else " (**file cut short: no footer; complete messages "
                                      "recovered**)"),
        f"- Plan: model `{plan.model}`, {plan.tf_s:.3f} s, from {plan_source}",
        f"- Plan start: vehicle time {m.plan_start_vehicle_s:.3f} s (aligned by {m.alignment}); "
        f"origin offset (vehicle NED - plan NED) "
        f"{', '.join(f'{v:.3f}' for v in m.origin_offset_ned_m)} m "
        f"({m.origin_offset_source})",
        f"- Flight: {m.flight_duration_s:.2f} s of positions ({m.position_samples} samples), "
        f"{m.setpoints} setpoints; compared {m.compared_samples} samples over "
        f"{m.compared_duration_s:.2f} s",
    ]
    lines += [f"- Warning: {w}" for w in flight.warnings]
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
