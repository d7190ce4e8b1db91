"""`mintraj flight-test`: the paper's whole chain on one machine, plan to report.

plan (or load) -> start the SITL as its own process on a free loopback port -> fly the
plan with the ground station while it records MCAP -> stop the SITL -> replay the log
against the plan -> ``plan.json``, ``flight.mcap``, ``truth.mcap``, ``metrics.json``,
plots and ``report.md`` in the output folder, and a one-screen summary. The flight log
carries the conditions flown (metadata ``conditions``: vehicle, wind, gusts, seed, link
faults), so its report says them; ``flight-test.json`` holds the config, the result
and the SITL's process id (``sitl_pid``).

The flight itself (SITL, ground station, recording, replay) is mintraj/runner.py's, which
campaigns fly too; this module adds the plan, the interactive progress and the command
line. Time base: the SITL runs ``speed`` times faster than the wall clock and the ground
station's clock is scaled by the same factor (see the runner).

A plan whose validation verdict is invalid (planner/verdict.py) is not flown: the run
ends before any SITL starts, with gcs.checks.PlanInvalid (exit 4), unless
``accept_invalid`` (``--accept-invalid``).
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from mavio.relay import Faults, Tap
from mintraj.runner import (
    DEFAULT_SPEED,
    FlightSpec,
    LinkFaults,
    RunError,
    fly,
    jsonable,
)
from mintraj.runner import conditions as flight_conditions
from mintraj.supervise import ChildError

__all__ = ["DEFAULT_SPEED", "FlightTestConfig", "FlightTestError", "FlightTestResult",
           "LinkFaults", "run_flight_test", "summary"]

FlightTestError = RunError  # bad input to the flight test (exit 2)


@dataclass(frozen=True)
class FlightTestConfig:
    """One end-to-end run. Wind and gusts in m/s, times in vehicle seconds."""

    example: str = "paper-2"
    plan_path: Path | None = None
    vehicle: str = "quadrotor"
    autopilot: str = "px4"
    backend: str = "pymavlink"
    wind_m_s: float = 0.0
    gust_m_s: float = 2.0
    seed: int = 0
    clock_factor: float = DEFAULT_SPEED  # vehicle seconds per wall second (--speed)
    out_dir: Path = Path("runs/flight-test")
    max_rms_m: float | None = None
    abort_error_m: float = 2.0
    rate_hz: float = 50.0
    land: bool = True
    signing_key_path: Path | None = None
    sitl_extra_args: tuple[str, ...] = ()
    link_faults: LinkFaults | None = None
    start_tolerance_m: float = 0.15
    lead_s: float | None = None  # setpoint lead (gcs.latency); None: measured by TIMESYNC
    quiet: bool = False
    live: str | None = None  # "[HOST:]PORT": serve the flight to Foxglove (logs/live.py)
    accept_invalid: bool = False  # fly a plan whose validation verdict is invalid
    mission: bool = False  # fly the plan's waypoints as a mission (--as-mission)

    def __post_init__(self) -> None:
        self.flight_spec()  # the runner checks the flight's values
        if self.live is not None:
            from logs.live import LiveAddressError, parse_address
            try:
                parse_address(self.live)
            except LiveAddressError as err:
                raise FlightTestError(str(err)) from None


    def flight_spec(self) -> FlightSpec:
        """The flight this configuration asks for (what the shared runner flies)."""
        return FlightSpec(
            vehicle=self.vehicle, autopilot=self.autopilot, backend=self.backend,
            wind_m_s=self.wind_m_s, gust_m_s=self.gust_m_s, seed=self.seed,
            clock_factor=self.clock_factor,
            abort_error_m=self.abort_error_m, rate_hz=self.rate_hz, land=self.land,
            signing_key_path=self.signing_key_path, sitl_extra_args=self.sitl_extra_args,
            link_faults=self.link_faults, start_tolerance_m=self.start_tolerance_m,
            lead_s=self.lead_s, mission=self.mission)


@dataclass(frozen=True)
class FlightTestResult:
    """Where everything went, and the figures of the summary."""

    out_dir: Path
    plan_path: Path
    flight_log: Path
    truth_log: Path | None
    metrics_path: Path | None
    report_path: Path | None
    tf_s: float
    completed: bool
    aborted: bool
    reason: str
    rms_position_error_m: float | None
    max_position_error_m: float | None
    wall_time_s: float
    notes: tuple[str, ...] = field(default_factory=tuple)
    lead_s: float = 0.0  # how early the ground station sent each setpoint
    plan_source: str = ""  # where the plan came from, in words
    sitl_pid: int | None = None  # the SITL's process (stopped by the time this exists)
    gates_missed: tuple[str, ...] = ()  # one line per gate of the plan not passed in flight
    mission: bool = False  # flown as a mission: its own timing, so judged by the path
    rms_path_distance_m: float | None = None  # flown path to planned path (the replay's)

    @property
    def passed(self) -> bool:
        return self.completed and not self.aborted

    @property
    def judged_rms_m(self) -> float | None:
        """What --max-rms-m holds: the time-aligned error of a stream; a mission flies
        its own timing (PX4's speeds between items), so the distance from the path."""
        return self.rms_path_distance_m if self.mission else self.rms_position_error_m


def _say(cfg: FlightTestConfig, text: str) -> None:
    if not cfg.quiet:
        print(text, file=sys.stderr, flush=True)


def plan_source(cfg: FlightTestConfig) -> str:
    if cfg.plan_path is not None:
        return f"--plan {cfg.plan_path}"
    return f"example {cfg.example}, solved for this flight"


def conditions(cfg: FlightTestConfig) -> dict[str, Any]:
    """What the flight was flown in, for the log's metadata and so for its report."""
    return flight_conditions(cfg.flight_spec(), plan_source(cfg))


def _warn(text: str) -> None:
    """A line that --quiet does not silence (an invalid plan flown anyway)."""
    print(f"mintraj flight-test: {text}", file=sys.stderr, flush=True)


def make_plan(cfg: FlightTestConfig, out: Path) -> Any:
    """Load ``--plan`` (checked), or solve the named example; either way write plan.json.
    PlanInvalid (exit 4) for a plan whose verdict is invalid, unless cfg.accept_invalid."""
    from gcs.checks import check_verdict
    from planner.plan import PlanFileError, load_plan

    target = out / "plan.json"
    if cfg.plan_path is not None:
        try:
            plan = load_plan(cfg.plan_path)
        except PlanFileError as err:
            raise FlightTestError(str(err)) from None
        check_verdict(plan, str(cfg.plan_path), cfg.accept_invalid, _warn)
        if Path(cfg.plan_path).resolve() != target.resolve():
            shutil.copyfile(cfg.plan_path, target)
        return plan
    from gcs.checks import judge_plan
    from planner.examples import example
    from planner.problem import Method
    from planner.solve import solve
    from planner.validate import validate_plan

    ex = example(cfg.example)
    _say(cfg, f"flight-test: planning {cfg.example} ({ex.description}) ...")
    plan = solve(ex.build(), Method(mesh=ex.mesh, **ex.method))
    plan = plan.replace(validation=validate_plan(plan))
    verdict = judge_plan(plan).verdict  # the planner's own, once it stores one
    plan = plan.replace(validation={**plan.validation, "verdict": verdict.to_dict()})
    plan.save(target)  # kept either way: the file says why it was not flown
    from planner.cli import summary as plan_summary

    _say(cfg, plan_summary(plan))
    check_verdict(plan, f"the plan of example {cfg.example} ({target})", cfg.accept_invalid,
                  _warn)
    return plan


def run_flight_test(cfg: FlightTestConfig,
                    on_progress: Callable[[Any], None] | None = None,
                    relay_tap: Tap | None = None) -> FlightTestResult:
    """Plan, fly in SITL, record, replay (mintraj.runner.fly). Every process it starts, it
    stops.

    ``on_progress`` gets the ground station's live progress; ``relay_tap`` sees every
    datagram crossing the fault relay (only with ``cfg.link_faults``).
    """
    started = time.monotonic()
    out = Path(cfg.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    plan = make_plan(cfg, out)
    plan_path = out / "plan.json"
    from gcs.cli import progress_printer

    printer = None if cfg.quiet or on_progress else progress_printer(sys.stderr)
    flown = fly(plan, plan_path, cfg.flight_spec(), out, plan_source=plan_source(cfg),
                say=None if cfg.quiet else (lambda text: _say(cfg, text)),
                on_progress=on_progress or printer, phase_progress=printer,
                relay_tap=relay_tap, live=_open_live(cfg))
    if printer is not None and sys.stderr.isatty():
        print(file=sys.stderr)
    res = FlightTestResult(
        out_dir=out, plan_path=plan_path, flight_log=flown.flight_log,
        truth_log=flown.truth_log, metrics_path=flown.metrics_path,
        report_path=flown.report_path, tf_s=plan.tf_s, completed=flown.completed,
        aborted=flown.aborted, reason=flown.reason,
        rms_position_error_m=flown.rms_position_error_m,
        max_position_error_m=flown.max_position_error_m,
        wall_time_s=time.monotonic() - started, notes=flown.notes, lead_s=flown.lead_s,
        plan_source=plan_source(cfg), sitl_pid=flown.sitl_pid,
        gates_missed=flown.gates_missed, mission=cfg.mission,
        rms_path_distance_m=flown.rms_path_distance_m)
    config = asdict(cfg)
    if cfg.plan_path is not None:
        config["example"] = None  # not flown: --plan was
    (out / "flight-test.json").write_text(json.dumps(
        {"config": jsonable(config), "result": jsonable(asdict(res)),
         "flight": jsonable(asdict(flown.flight))}, indent=1, allow_nan=False) + "\n")
    return res


def _open_live(cfg: FlightTestConfig) -> Any:
    if cfg.live is None:
        return None
    from logs.live import LiveAddressError, LiveView, parse_address
    try:
        view = LiveView(parse_address(cfg.live))
    except LiveAddressError as err:
        raise FlightTestError(str(err)) from None
    _say(cfg, f"flight-test: live view on {view.address.url} (Foxglove: Open connection, "
              "Foxglove WebSocket)")
    return view


def summary(res: FlightTestResult) -> str:
    def f(v: float | None) -> str:
        return "n/a" if v is None else f"{v:.3f} m"

    state = "completed" if res.passed else ("ABORTED: " + res.reason if res.aborted
                                             else "NOT COMPLETED: " + res.reason)
    lines = [
        f"flight test {state}",
        f"  plan        t_f {res.tf_s:.4f} s  ({res.plan_source}; {res.plan_path})",
        f"  tracking    RMS {f(res.rms_position_error_m)}  max {f(res.max_position_error_m)}"
        + ("  (time-aligned: a mission keeps its own timing)" if res.mission else ""),
        f"  setpoints   sent {1000 * res.lead_s:.1f} ms ahead (the link delay they made up for)",
        f"  flight log  {res.flight_log}",
    ]
    if res.truth_log:
        lines.append(f"  truth log   {res.truth_log}")
    if res.report_path:
        lines.append(f"  report      {res.report_path}  (metrics: {res.metrics_path})")
    if res.mission:
        lines.append(f"  path        RMS {f(res.rms_path_distance_m)} from the planned path "
                     "(what --max-rms-m holds for a mission)")
    lines += [f"  note        {n}" for n in res.notes]
    lines += [f"  GATE MISSED {g}" for g in res.gates_missed]
    lines.append(f"  wall time   {res.wall_time_s:.1f} s")
    return "\n".join(lines)


def register(sub: Any) -> None:
    p = sub.add_parser(
        "flight-test", help="plan, fly in SITL, record MCAP, replay: the whole chain",
        description="Plans (or loads) a trajectory, starts the SITL on a free local UDP "
                    "port, flies it with the ground station while recording MCAP, replays "
                    "the log against the plan and writes a report. A plan whose validation "
                    "verdict is invalid is refused (exit 4) unless --accept-invalid.")
    src = p.add_mutually_exclusive_group()
    src.add_argument("--example", default="paper-2", help="named example (default paper-2)")
    src.add_argument("--plan", type=Path, help="fly this plan file instead of planning")
    p.add_argument("--vehicle", choices=("quadrotor", "helion"), default="quadrotor")
    p.add_argument("--autopilot", choices=("px4", "ardupilot"), default="px4")
    p.add_argument("--backend", choices=("pymavlink", "mavsdk"), default="pymavlink")
    p.add_argument("--wind-m-s", type=float, default=0.0, help="steady wind, m/s (default 0)")
    p.add_argument("--gust-m-s", type=float, default=2.0,
                   help="Dryden gust intensity, m/s (default 2, as in the seed's flight test)")
    p.add_argument("--seed", type=int, default=0, help="seed of gusts and noise")
    p.add_argument("--speed", type=float, default=DEFAULT_SPEED,
                   help=f"the SITL's clock factor; 1 is real time (default {DEFAULT_SPEED:g})")
    p.add_argument("--out", type=Path, default=Path("runs/flight-test"), help="output folder")
    p.add_argument("--max-rms-m", type=float, default=None,
                   help="exit 1 when the RMS position error is larger (for CI)")
    p.add_argument("--abort-error-m", type=float, default=2.0)
    p.add_argument("--signing-key", type=Path, default=None, help="MAVLink 2 signing key file")
    p.add_argument("--no-land", action="store_true", help="hold at the end instead of landing")
    p.add_argument("--as-mission", action="store_true",
                   help="fly the plan as a mission (its waypoints and stops as items, as "
                        "`mintraj upload --as-mission`), not as a setpoint stream; pymavlink "
                        "backend")
    p.add_argument("--lead-s", default="auto", metavar="auto|S",
                   help="send setpoints this early; 'auto' (default): the measured link delay")
    faults = p.add_argument_group("link faults (a relay between vehicle and ground station)")
    faults.add_argument("--link-loss", type=float, default=0.0, metavar="P",
                        help="probability a datagram is lost, each way")
    faults.add_argument("--link-jitter-s", type=float, default=0.0, metavar="S",
                        help="random extra latency in [0, S) s, each way")
    faults.add_argument("--link-cut-at-s", type=float, default=None, metavar="T",
                        help="cut the link at plan time T s ...")
    faults.add_argument("--link-cut-s", type=float, default=3.0, metavar="D",
                        help="... for D s (default 3)")
    p.add_argument("--live", nargs="?", const="8765", metavar="[HOST:]PORT",
                   help="serve the flight live to Foxglove on ws://HOST:PORT (default "
                        "127.0.0.1:8765): the same channels as flight.mcap")
    p.add_argument("--accept-invalid", action="store_true",
                   help="fly a plan whose validation verdict is invalid (exit 4 without it, "
                        "before the SITL starts); one warning line says so")
    p.add_argument("--quiet", action="store_true", help="only the summary")
    p.set_defaults(handler=_handle)


def _link_faults(args: argparse.Namespace) -> LinkFaults | None:
    if not (args.link_loss or args.link_jitter_s or args.link_cut_at_s is not None):
        return None
    try:
        each_way = Faults(loss=args.link_loss, jitter_s=args.link_jitter_s)
    except ValueError as err:
        raise FlightTestError(str(err)) from None
    return LinkFaults(to_vehicle=each_way, to_gcs=each_way, cut_at_s=args.link_cut_at_s,
                      cut_duration_s=args.link_cut_s, seed=args.seed)


def _lead(text: str) -> float | None:
    from gcs.cli import UsageError, parse_lead

    try:
        return parse_lead(text)
    except UsageError as err:
        raise FlightTestError(str(err)) from None


def _handle(args: argparse.Namespace) -> int:
    cfg = FlightTestConfig(
        example=args.example, plan_path=args.plan, vehicle=args.vehicle,
        autopilot=args.autopilot, backend=args.backend, wind_m_s=args.wind_m_s,
        gust_m_s=args.gust_m_s, seed=args.seed, clock_factor=args.speed, out_dir=args.out,
        max_rms_m=args.max_rms_m, abort_error_m=args.abort_error_m,
        signing_key_path=args.signing_key, land=not args.no_land, quiet=args.quiet,
        link_faults=_link_faults(args), lead_s=_lead(args.lead_s), live=args.live,
        accept_invalid=args.accept_invalid, mission=args.as_mission)
    try:
        res = run_flight_test(cfg)
    except ChildError as err:
        raise FlightTestError(str(err)) from None
    print(summary(res))
    if not res.passed:
        return 1
    judged = res.judged_rms_m
    if cfg.max_rms_m is not None and (judged is None or judged > cfg.max_rms_m):
        what = "RMS distance from the planned path" if res.mission else \
            "RMS position error"
        print(f"mintraj flight-test: {what} {judged} m exceeds --max-rms-m {cfg.max_rms_m}",
              file=sys.stderr)
        return 1
    return gate_check(res)


def gate_check(res: FlightTestResult) -> int:
    """Exit 1, one line each, for every gate of the plan the flight did not pass (the
    replay's account: logs/waypoints.py); 0 when every gate was passed (or there is none)."""
    for line in res.gates_missed:
        print(f"mintraj flight-test: {line}", file=sys.stderr)
    return 1 if res.gates_missed else 0
