"""One flight, the part `mintraj flight-test` and campaigns share.

``fly(plan, plan_path, spec, out)``: start the SITL as its own process on a free loopback
port (through a fault relay if the spec asks for link faults), fly the plan with the
ground station while it records MCAP, stop the SITL, replay the log against the plan.
Leaves ``flight.mcap``, ``truth.mcap``, ``metrics.json``, plots and ``report.md`` in
``out`` (the plan file is the caller's) and returns a ``FlightOutcome``.

Time base: the SITL runs ``spec.clock_factor`` times faster than the wall clock and the ground
station's clock is scaled by the same factor, so every figure is in vehicle seconds and
does not depend on the factor (beyond scheduling noise): what `mintraj flight-test` does,
to be watched. With ``spec.lockstep`` the SITL's clock moves only when the ground station
releases it, step by step (``--speed 0 --strict-lockstep``, gcs/lockstep.py): the flight
then runs as fast as the machine allows and its figures do not depend on the machine's
load at all, which is what a campaign needs.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mavio.relay import FaultRelay, Faults, Tap
from mintraj.ports import free_udp_port
from mintraj.supervise import Child, dying_with_parent, python_module_argv, supervised

DEFAULT_SPEED = 4.0
SITL_READY = "sitl: ready"
VEHICLES = ("quadrotor", "helion")
AUTOPILOTS = ("px4", "ardupilot")
BACKENDS = ("pymavlink", "mavsdk")

Say = Callable[[str], None]


class RunError(RuntimeError):
    """Bad input to a flight (exit 2)."""

    exit_code = 2


@dataclass(frozen=True)
class LinkFaults:
    """Faults on the link, injected by a relay between vehicle and ground station.

    Times are vehicle seconds (the relay's wall-clock figures are divided by the speed
    factor). ``cut_at_s`` is plan time: the link is cut for ``cut_duration_s`` once the
    stream has reached that point. Lockstep flights take loss and cuts only
    (mintraj/lockstep_relay.py: decided by vehicle time, so they repeat).
    """

    to_vehicle: Faults = field(default_factory=Faults)
    to_gcs: Faults = field(default_factory=Faults)
    cut_at_s: float | None = None
    cut_duration_s: float = 0.0
    seed: int = 0

    def scaled(self, faults: Faults, speed: float) -> Faults:
        return Faults(loss=faults.loss, delay_s=faults.delay_s / speed,
                      jitter_s=faults.jitter_s / speed, duplicate=faults.duplicate,
                      reorder=faults.reorder, reorder_hold_s=faults.reorder_hold_s / speed)


@dataclass(frozen=True)
class FlightSpec:
    """Everything that defines one flight's result. Wind and gusts in m/s, times in
    vehicle seconds; ``clock_factor`` is the SITL's factor over the wall clock."""

    vehicle: str = "quadrotor"
    autopilot: str = "px4"
    backend: str = "pymavlink"
    wind_m_s: float = 0.0
    gust_m_s: float = 2.0
    seed: int = 0
    clock_factor: float = DEFAULT_SPEED
    abort_error_m: float = 2.0
    rate_hz: float = 50.0
    land: bool = True
    signing_key_path: Path | None = None
    sitl_extra_args: tuple[str, ...] = ()
    link_faults: LinkFaults | None = None
    start_tolerance_m: float = 0.15
    lead_s: float | None = None  # setpoint lead (gcs.latency); None: measured by TIMESYNC
    # Vehicle time advanced by the flight itself, not the wall clock (``clock_factor`` unused):
    # the same figures however loaded the machine (gcs/lockstep.py)
    lockstep: bool = False
    # Fly the plan as a mission (gcs.mission_flight: its waypoints as items of their own),
    # not as a setpoint stream; pymavlink backend only
    mission: bool = False

    def __post_init__(self) -> None:
        for name, allowed in (("vehicle", VEHICLES), ("autopilot", AUTOPILOTS),
                              ("backend", BACKENDS)):
            if getattr(self, name) not in allowed:
                raise RunError(f"{name} {getattr(self, name)!r}: expected one of "
                               f"{', '.join(allowed)}")
        for name, option in (("clock_factor", "--speed"), ("rate_hz", "--rate-hz"),
                             ("abort_error_m", "--abort-error-m")):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise RunError(f"{option} must be a positive number, got {value}")
        for name in ("wind_m_s", "gust_m_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise RunError(f"--{name.replace('_', '-')} must be >= 0, got {value}")
        if self.lockstep and self.backend != "pymavlink":
            raise RunError("lockstep flights need the pymavlink backend: MAVSDK paces its "
                           "offboard stream on the wall clock")
        if self.mission and self.backend != "pymavlink":
            raise RunError("mission flights need the pymavlink backend")
        if self.lockstep and self.lead_s not in (None, 0.0):
            raise RunError("lockstep flights have no link delay to lead (lead_s 0)")
        lf = self.link_faults
        if self.lockstep and lf is not None and any(
                f.delay_s or f.jitter_s or f.duplicate or f.reorder
                for f in (lf.to_vehicle, lf.to_gcs)):
            raise RunError("lockstep flights take loss and cuts as link faults; delay, "
                           "jitter, duplication and reordering are wall-clock faults")

    @property
    def pacing(self) -> str:
        return "lockstep" if self.lockstep else f"x{self.clock_factor:g}"


def conditions(spec: FlightSpec, plan_source: str) -> dict[str, Any]:
    """What the flight was flown in, for the log's metadata and so for its report."""
    out: dict[str, Any] = {"vehicle": spec.vehicle, "autopilot": spec.autopilot,
                           "backend": spec.backend,
                           "speed": "lockstep" if spec.lockstep else spec.clock_factor,
                           "wind_m_s": spec.wind_m_s, "gust_m_s": spec.gust_m_s,
                           "seed": spec.seed, "plan": plan_source}
    lf = spec.link_faults
    if lf is None:
        out["link_faults"] = "none"
    else:
        parts = []
        for way, f in (("to vehicle", lf.to_vehicle), ("to ground station", lf.to_gcs)):
            parts.append(f"{way}: loss {f.loss:g}, delay {f.delay_s:g} s, jitter "
                         f"{f.jitter_s:g} s, duplicate {f.duplicate:g}, reorder {f.reorder:g}")
        if lf.cut_at_s is not None:
            parts.append(f"cut at plan time {lf.cut_at_s:g} s for {lf.cut_duration_s:g} s")
        out["link_faults"] = "; ".join(parts) + f" (seed {lf.seed})"
    return out


@dataclass(frozen=True)
class FlightOutcome:
    """What one flight left and how it went (errors in m, from the replayed log)."""

    flight_log: Path
    truth_log: Path | None
    metrics_path: Path | None
    report_path: Path | None
    completed: bool
    aborted: bool
    reason: str
    rms_position_error_m: float | None
    max_position_error_m: float | None
    notes: tuple[str, ...]
    lead_s: float
    flight: Any  # gcs.flight.FlightResult: the ground station's own account
    sitl_pid: int  # the SITL's process (stopped by the time this exists)
    # the replay's account of each planned waypoint (logs.waypoints.FlownMiss), and one
    # line per gate not passed in flight: a failed check of the flight, as a tracking
    # error over --max-rms-m is (`passed` says only that it was flown to its end)
    waypoints: tuple[Any, ...] = ()
    gates_missed: tuple[str, ...] = ()
    rms_path_distance_m: float | None = None  # flown path to planned path (the replay's)

    @property
    def passed(self) -> bool:
        return self.completed and not self.aborted


def sitl_argv(spec: FlightSpec, port: int, out: Path, plan_path: Path) -> list[str]:
    pacing = ["--speed", "0", "--strict-lockstep"] if spec.lockstep else \
        ["--speed", f"{spec.clock_factor:g}"]
    argv = python_module_argv(
        "sitl", "--vehicle", spec.vehicle, "--autopilot", spec.autopilot,
        "--mavlink", f"udpout://127.0.0.1:{port}", *pacing,
        "--wind-m-s", f"{spec.wind_m_s:g}", "--gust-m-s", f"{spec.gust_m_s:g}",
        "--seed", str(spec.seed), "--log", str(out / "truth.mcap"))
    # the plan's controls as feed-forward: the SITL takes them from a plan of its own
    # model (HeLion's, the quadrotor's) and says in its log that it will not otherwise
    argv += ["--plan", str(plan_path)]
    if spec.signing_key_path is not None:
        argv += ["--signing-key", str(spec.signing_key_path)]
    # the SITL dies with us even if we are SIGKILLed (a campaign worker, a timeout)
    return dying_with_parent(argv + list(spec.sitl_extra_args))


def _load_key(spec: FlightSpec) -> bytes | None:
    if spec.signing_key_path is None:
        return None
    from mavio.signing import SigningKeyError, load_key

    try:
        return load_key(spec.signing_key_path)
    except SigningKeyError as err:
        raise RunError(str(err)) from None


def fly(plan: Any, plan_path: Path, spec: FlightSpec, out: Path, *,
        plan_source: str = "", say: Say | None = None,
        on_progress: Callable[[Any], None] | None = None,
        phase_progress: Callable[[Any], None] | None = None,
        relay_tap: Tap | None = None, live: Any = None, plots: bool = True) -> FlightOutcome:
    """Fly ``plan`` (saved at ``plan_path``; ``plan_source`` says where it came from) in
    a SITL process; record, replay. Every process it starts, it stops.

    ``say`` gets one-line notes for a person; ``on_progress`` the ground station's live
    progress while streaming, ``phase_progress`` before and after; ``relay_tap`` sees
    every datagram crossing the fault relay (only with ``spec.link_faults``); ``live``
    (a logs.live.LiveView) gets the recorder's messages too, and is closed here;
    ``plots``: the replay's PNG figures (seconds of matplotlib per flight).
    """
    from gcs.flight import FlightConfig, fly_plan
    from gcs.mission_flight import fly_mission

    tell = say or (lambda text: None)
    out.mkdir(parents=True, exist_ok=True)
    flight_log = out / "flight.mcap"
    gcs_port = free_udp_port()
    key = _load_key(spec)
    relay: FaultRelay | None = None
    vehicle_port = gcs_port  # where the SITL sends: the ground station, or the relay
    if spec.link_faults is not None:
        lf = spec.link_faults
        # The SITL is the relay's source; the ground station its target.
        if spec.lockstep:
            from mintraj.lockstep_relay import LockstepFaultRelay

            relay = LockstepFaultRelay(("127.0.0.1", gcs_port), loss_to_target=lf.to_gcs.loss,
                                       loss_to_source=lf.to_vehicle.loss, seed=lf.seed,
                                       tap=relay_tap)
        else:
            relay = FaultRelay(("127.0.0.1", gcs_port),
                               to_target=lf.scaled(lf.to_gcs, spec.clock_factor),
                               to_source=lf.scaled(lf.to_vehicle, spec.clock_factor), seed=lf.seed,
                               tap=relay_tap)
        vehicle_port = relay.port
    progress = _with_cut(spec, relay, on_progress, tell)
    try:
        sitl = Child("sitl", sitl_argv(spec, vehicle_port, out, plan_path),
                     log_path=out / "sitl.log")
    except BaseException:
        if live is not None:
            live.close()
        raise
    notes: list[str] = []
    try:
        if relay is not None:
            relay.start()
        with supervised(sitl):
            sitl.wait_ready(SITL_READY, timeout_s=60.0)
            tell(f"flight-test: SITL {spec.vehicle}/{spec.autopilot} (pid {sitl.proc.pid}) "
                 f"at {spec.pacing} "
                 f"sending to udp 127.0.0.1:{vehicle_port}"
                 f"{' (fault relay)' if relay else ''}; flying {plan.model} plan of "
                 f"{plan.tf_s:.3f} s with the {spec.backend} backend")
            flight_cfg = FlightConfig(
                connect=f"udpin://127.0.0.1:{gcs_port}", backend=spec.backend,
                rate_hz=spec.rate_hz, abort_error_m=spec.abort_error_m, land=spec.land,
                clock_factor=1.0 if spec.lockstep else spec.clock_factor, signing_key=key,
                log_path=str(flight_log), progress=progress, phase_progress=phase_progress,
                start_tolerance_m=spec.start_tolerance_m,
                lead_s=0.0 if spec.lockstep else spec.lead_s, lockstep=spec.lockstep,
                log_metadata={"conditions": conditions(spec, plan_source)},
                log_sinks=() if live is None else (live,))
            result = (fly_mission if spec.mission else fly_plan)(plan, flight_cfg)
            if not sitl.alive:
                notes.append(f"the SITL died during the flight: {sitl.last_lines(3)}")
    finally:
        if relay is not None:
            relay.stop()
            notes.append(_relay_note(relay))
        if live is not None:
            live.close()
            notes.append(_live_note(live))
    return _replayed(plan, plan_source, out, flight_log, result, notes, sitl.proc.pid, plots)


def _replayed(plan: Any, plan_source: str, out: Path, flight_log: Path, result: Any,
              notes: list[str], sitl_pid: int, plots: bool) -> FlightOutcome:
    from logs.replay import replay

    metrics_path = report_path = None
    rms = max_err = path_rms = None
    waypoints: tuple[Any, ...] = ()
    gates_missed: tuple[str, ...] = ()
    try:
        rep = replay(flight_log, out, plan, plan_source=plan_source or None, plots=plots)
        metrics_path, report_path = rep.metrics_path, rep.report_path
        rms, max_err = rep.metrics.rms_position_error_m, rep.metrics.max_position_error_m
        path_rms = rep.metrics.rms_path_distance_m
        waypoints, gates_missed = rep.waypoints, rep.gates_missed
    except Exception as err:  # a flight too short to compare still leaves its log
        if getattr(err, "exit_code", None) is None:
            raise
        notes.append(f"replay: {err}")
    truth = out / "truth.mcap"
    return FlightOutcome(
        flight_log=flight_log, truth_log=truth if truth.exists() else None,
        metrics_path=metrics_path, report_path=report_path, completed=result.completed,
        aborted=result.aborted, reason=result.reason, rms_position_error_m=rms,
        max_position_error_m=max_err, notes=tuple(notes), lead_s=result.lead_s,
        flight=result, sitl_pid=sitl_pid, waypoints=waypoints, gates_missed=gates_missed,
        rms_path_distance_m=path_rms)


def _with_cut(spec: FlightSpec, relay: FaultRelay | None,
              progress: Callable[[Any], None] | None,
              say: Say) -> Callable[[Any], None] | None:
    """Wrap the progress callback so that it cuts the link when the plan reaches cut_at_s."""
    lf = spec.link_faults
    if relay is None or lf is None or lf.cut_at_s is None:
        return progress
    from mintraj.lockstep_relay import LockstepFaultRelay

    done = [False]
    cut_at_s, wall_s = lf.cut_at_s, lf.cut_duration_s / spec.clock_factor

    def on_progress(p: Any) -> None:
        if not done[0] and p.t_s >= cut_at_s:
            done[0] = True
            if isinstance(relay, LockstepFaultRelay):  # vehicle seconds, its own stamps
                relay.cut_vehicle(lf.cut_duration_s)
            else:
                relay.cut(wall_s)
            say(f"flight-test: link cut for {lf.cut_duration_s:g} s at plan time "
                f"{p.t_s:.2f} s")
        if progress is not None:
            progress(p)

    return on_progress


def _live_note(live: Any) -> str:
    s = live.stats()
    return (f"live view {live.address.url}: {s.published} of {s.queued} messages served, "
            f"{s.dropped} dropped, {s.subscriptions} subscriptions")


def _relay_note(relay: FaultRelay) -> str:
    up, down = relay.stats.to_source, relay.stats.to_target
    return (f"fault relay: to vehicle {up.forwarded}/{up.received} forwarded "
            f"({up.dropped} lost, {up.cut} cut, {up.duplicated} duplicated); to ground "
            f"station {down.forwarded}/{down.received} ({down.dropped} lost, {down.cut} cut)")


def jsonable(value: Any) -> Any:
    """``value`` with paths as strings, non-finite floats as None and bytes redacted."""
    if isinstance(value, dict):
        return {k: jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [jsonable(v) for v in value]
    if isinstance(value, Path):
        return str(value)
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, bytes):
        return "<redacted>"
    return value
