"""`mintraj upload`: fly a plan file on a vehicle (a thin shell over gcs.flight)."""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
from typing import Any

from gcs.checks import check_plan, check_verdict, parse_fence
from gcs.flight import fly_plan
from gcs.flight_types import FlightConfig, FlightError, FlightResult, Progress
from gcs.latency import MAX_LEAD_S
from mavio.connection import ConnectionStringError, parse_connection
from mavio.signing import SigningKeyError, load_key
from planner.plan import PlanFileError, load_plan


class UsageError(ValueError):
    exit_code = 2


def register(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "upload", help="fly a plan on a vehicle: setpoint stream (default) or mission",
        description="Check a plan, connect to a PX4 or ArduPilot vehicle, and fly the plan "
                    "as a SET_POSITION_TARGET_LOCAL_NED stream in OFFBOARD/GUIDED (or as a "
                    "mission with --as-mission). Exit 0 when flown, 1 when the flight was "
                    "aborted to hold, 2 for bad input or a vehicle that refused, 4 for a "
                    "plan whose validation verdict is invalid (--accept-invalid).")
    p.add_argument("plan", help="plan file (mintraj-plan/1, from 'mintraj plan')")
    p.add_argument("--connect", default="udpin://0.0.0.0:14540",
                   help="MAVSDK-style connection string (default udpin://0.0.0.0:14540)")
    p.add_argument("--backend", choices=("pymavlink", "mavsdk"), default="pymavlink")
    p.add_argument("--rate-hz", type=float, default=50.0, help="setpoint rate (default 50)")
    # --as-mission is the name, --mission the older one: the same mission either
    # way (docs/cli.md says why there is no second kind)
    p.add_argument("--as-mission", "--mission", dest="mission", action="store_true",
                   help="upload the plan as a waypoint mission (its stops, gates and "
                        "pass-throughs as items of their own), read it back, and fly it")
    p.add_argument("--abort-error-m", type=float, default=2.0,
                   help="abort to hold above this tracking error (default 2 m)")
    p.add_argument("--land", action="store_true", help="land at the end")
    p.add_argument("--log", metavar="FLIGHT.MCAP", help="record the flight to MCAP")
    p.add_argument("--fence", metavar="SPEC",
                   help="refuse plans leaving box:N0,N1,E0,E1,D0,D1 or cylinder:N,E,R,D0,D1 "
                        "(plan frame, NED m)")
    p.add_argument("--speed", type=float, default=1.0,
                   help="the vehicle's clock factor (a SITL run with --speed F); default 1")
    p.add_argument("--origin", metavar="N,E,D",
                   help="vehicle local NED = plan NED + this offset (m); default: the plan's "
                        "start at the vehicle, --takeoff-altitude-m above it if on the ground")
    p.add_argument("--takeoff-altitude-m", type=float, default=5.0)
    p.add_argument("--connect-timeout-s", type=float, default=15.0,
                   help="how long to wait for the vehicle's heartbeat (default 15 s)")
    p.add_argument("--signing-key", metavar="FILE", help="MAVLink 2 signing key file")
    p.add_argument("--lead-s", default="auto", metavar="auto|S",
                   help="send each setpoint this early, to arrive current; 'auto' (default) "
                        "measures the one-way link delay by TIMESYNC (pymavlink backend)")
    p.add_argument("--autopilot-component", default="1", metavar="N|any",
                   help="the vehicle's MAVLink component to follow as its autopilot (its "
                        "heartbeat must name PX4 or ArduPilot; companions, cameras and "
                        "gimbals are ignored); 'any': the first that does (default 1)")
    p.add_argument("--live", nargs="?", const="8765", metavar="[HOST:]PORT",
                   help="serve the flight live to Foxglove on ws://HOST:PORT (default "
                        "127.0.0.1:8765): the same channels as --log")
    p.add_argument("--accept-invalid", action="store_true",
                   help="fly a plan whose validation verdict is invalid (exit 4 without it); "
                        "one warning line says so")
    p.add_argument("--quiet", action="store_true", help="no live progress")
    p.set_defaults(handler=run)


def parse_lead(text: str) -> float | None:
    """``--lead-s``: "auto" (None: measure the link delay by TIMESYNC) or seconds >= 0."""
    if text.strip().lower() == "auto":
        return None
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and 0.0 <= value <= MAX_LEAD_S):
        raise UsageError(f"--lead-s {text!r}: expected 'auto' or seconds in [0, "
                         f"{MAX_LEAD_S:g}]")
    return value


def parse_component(text: str) -> int | None:
    """``--autopilot-component``: "any" (None) or a MAVLink component id 1..255."""
    if text.strip().lower() == "any":
        return None
    if text.strip().isdigit() and 1 <= int(text) <= 255:
        return int(text)
    raise UsageError(f"--autopilot-component {text!r}: expected 'any' or a component id "
                     "1..255 (the autopilot is 1)")


def _offset(text: str | None) -> tuple[float, float, float] | None:
    if text is None:
        return None
    try:
        values = tuple(float(v) for v in text.split(","))
    except ValueError:
        values = ()
    if len(values) != 3 or not all(math.isfinite(v) for v in values):
        raise UsageError(f"--origin {text!r}: expected three numbers N,E,D in metres")
    return (values[0], values[1], values[2])


def progress_printer(stream: Any) -> Any:
    """Progress on a terminal: one updating line, a new one at each phase; in a file, a
    line at each phase change and every 2 s within a phase."""
    tty = stream.isatty()
    last_phase, last_t_s = "", -1e9

    def show(p: Progress) -> None:
        nonlocal last_phase, last_t_s
        changed = p.phase != last_phase
        if tty:
            if changed and last_phase:
                print(file=stream)
            print("\r" + p.line() + "\x1b[K", end="", file=stream, flush=True)
        elif changed or p.t_s - last_t_s >= 2.0 or p.t_s < last_t_s:
            last_t_s = p.t_s
            print(p.line(), file=stream, flush=True)
        last_phase = p.phase
    return show


def run(args: argparse.Namespace) -> int:
    # planner's and mavio's input errors carry no exit code of their own: they are bad
    # input here, exit 2 with their one line.
    try:
        return _run(args)
    except (PlanFileError, ConnectionStringError, SigningKeyError) as err:
        raise UsageError(str(err)) from None


def _run(args: argparse.Namespace) -> int:
    # Everything a user can get wrong is checked before any byte goes out.
    parse_connection(args.connect)
    for name in ("rate_hz", "abort_error_m", "speed", "takeoff_altitude_m",
                 "connect_timeout_s"):
        value = getattr(args, name)
        if not (math.isfinite(value) and value > 0):
            raise UsageError(f"--{name.replace('_', '-')} must be a positive number, "
                             f"got {value}")
    fence = parse_fence(args.fence) if args.fence else None
    plan = load_plan(args.plan)
    check_plan(plan, fence)
    key = None
    if args.signing_key:
        key = load_key(args.signing_key)
    live = None
    if args.live is not None:
        from logs.live import parse_address
        address = parse_address(args.live)  # its LiveAddressError has exit code 2
    printer = None if args.quiet else progress_printer(sys.stderr)
    config = FlightConfig(
        connect=args.connect, backend=args.backend, rate_hz=args.rate_hz,
        abort_error_m=args.abort_error_m, land=args.land, clock_factor=args.speed,
        origin_offset_ned_m=_offset(args.origin), takeoff_altitude_m=args.takeoff_altitude_m,
        signing_key=key, fence=fence, log_path=args.log,
        connect_timeout_s=args.connect_timeout_s, lead_s=parse_lead(args.lead_s),
        autopilot_component=parse_component(args.autopilot_component),
        progress=printer, phase_progress=printer)
    if args.mission and args.backend != "pymavlink":
        raise UsageError("--as-mission (--mission) flies with the pymavlink backend only")
    # Last of the checks (it may validate the plan, a second or more): is it fit to fly?
    check_verdict(plan, args.plan, args.accept_invalid,
                  lambda line: print(f"mintraj upload: {line}", file=sys.stderr, flush=True))
    if args.live is not None:
        from logs.live import LiveView
        live = LiveView(address)
        config = dataclasses.replace(config, log_sinks=(live,))
        print(f"mintraj upload: live view on {live.address.url} (Foxglove: Open connection, "
              "Foxglove WebSocket)", file=sys.stderr)
    try:
        if args.mission:
            from gcs.mission_flight import fly_mission
            result: FlightResult = fly_mission(plan, config)
        else:
            result = fly_plan(plan, config)
    finally:
        if live is not None:
            live.close()
    if config.progress is not None and sys.stderr.isatty():
        print(file=sys.stderr)
    print(f"mintraj upload: {result.summary()}")
    if result.aborted:
        return 1
    if not result.completed:
        raise FlightError(result.reason)
    return 0
