"""`mintraj replay` (a thin shell over logs.replay.replay) and `mintraj layout` (the
Foxglove layout of logs/layout.py on stdout)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from logs.reader import LogReadError


def register(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "replay", help="compare a recorded flight (MCAP or .tlog) with its plan",
        description="Compare a recorded flight with its plan: metrics.json, PNG plots and "
                    "report.md in --out. The plan comes from the MCAP attachment unless "
                    "--plan is given (a .tlog needs --plan).")
    p.add_argument("flight", type=Path, help="flight.mcap (also cut short) or flight.tlog")
    p.add_argument("--plan", type=Path, default=None, help="plan file (mintraj-plan/1)")
    p.add_argument("--out", type=Path, default=None,
                   help="output folder (default: <flight>_replay beside the file)")
    p.add_argument("--plan-start", type=float, default=None, metavar="VEHICLE_TIME_S",
                   help="vehicle time (s) of plan start, instead of the setpoint stream's start")
    p.add_argument("--origin", type=_triple, default=None, metavar="N,E,D",
                   help="vehicle local NED = plan NED + this offset (m); default: read off "
                        "the setpoints")
    p.add_argument("--no-plots", action="store_true", help="metrics and report only")
    p.set_defaults(handler=_replay)
    lay = subparsers.add_parser(
        "layout", help="print the Foxglove layout for mintraj flights (JSON)",
        description="Print a Foxglove layout (3-D view of plan, obstacles, vehicle and "
                    "trail; tracking error; position and setpoints; phase and mode; events) "
                    "for live views and flight logs: mintraj layout > mintraj.json, then in "
                    "Foxglove: Layouts, Import from file.")
    lay.set_defaults(handler=_layout)


def _layout(args: argparse.Namespace) -> int:
    from logs.layout import layout_json

    print(layout_json())
    return 0


def _triple(text: str) -> tuple[float, float, float]:
    try:
        n, e, d = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected three numbers N,E,D in metres, got {text!r}") from None
    return n, e, d


def _replay(args: argparse.Namespace) -> int:
    from logs.replay import replay

    out = args.out or args.flight.with_name(f"{args.flight.stem}_replay")
    if out.exists() and not out.is_dir():
        raise LogReadError(f"--out {out} exists and is not a folder; expected a folder")
    result = replay(args.flight, out, args.plan, plan_start_s=args.plan_start,
                    origin_offset_ned_m=args.origin, plots=not args.no_plots)
    m = result.metrics
    lag = "n/a" if m.lag_s is None else f"{m.lag_s:.3f} s"
    print(f"replay: RMS position error {m.rms_position_error_m:.3f} m, max "
          f"{m.max_position_error_m:.3f} m, lag {lag}; report {result.report_path}")
    return 0
