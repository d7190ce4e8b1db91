"""The flight procedure, written once: both backends (pymavlink, MAVSDK) drive it.

``FlightProcedure(plan, config, backend, log).run() -> FlightResult``:

1. connect (the backend finds the autopilot and names it), wait for a valid position;
2. map the plan's start onto the vehicle (``start_offset``: its position,
   ``takeoff_altitude_m`` above it if it is on the ground, or a given offset) and sample
   the plan (gcs.setpoints);
3. the backend arms and enters its offboard mode (PX4: pre-stream, arm, OFFBOARD;
   ArduPilot: GUIDED, arm, take-off, pre-stream, GUIDED: see gcs/pymavlink_backend.py);
4. climb to the start and settle there (within ``start_tolerance_m``, slower than
   ``start_settle_m_s``);
5. lead the setpoints by the link delay, stream the plan and judge every position against
   the plan at the time it was measured: abort to hold on a tracking error over
   ``abort_error_m``, an impossible state, or what the backend reports (telemetry lost,
   the mode left, the stream failed);
6. hold (or land), and only then stop streaming: a vehicle is never left in its offboard
   mode without a stream.

Every duration is vehicle seconds on the backend's clock. What differs between the two
backends (how they talk to the vehicle, their messages) is behind ``Backend``.
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from gcs.clock import Clock
from gcs.flight_types import (
    NO_POSITION,
    FlightConfig,
    FlightError,
    FlightResult,
    FlightTimings,
    Phase,
    Progress,
    Step,
)
from gcs.link import LinkError, LinkTimeout
from gcs.recording import FlightLog
from gcs.setpoints import Setpoint, SetpointStream, origin_offset_ned_m, sample_plan
from gcs.stream import StreamStats
from gcs.telemetry import LocalPosition
from planner.plan import Plan


@dataclass(frozen=True)
class Fix:
    """One position report: ``measured_s`` on the flight's clock (when it was true at the
    vehicle), ``vehicle_time_s`` the vehicle's own stamp for the log (None: none)."""

    measured_s: float
    position: LocalPosition
    vehicle_time_s: float | None = None


class PositionFeed(Protocol):
    def next(self, deadline_s: float) -> Fix | None:
        """The next position report, or None at ``deadline_s``."""


class Steps(Protocol):
    """What a backend reports back to the procedure while it runs a step."""

    def phase(self, name: Phase, detail: str) -> None: ...
    def stamp(self, step: Step, first_only: bool = False) -> None: ...
    def event(self, level: str, text: str) -> None: ...
    def phase_progress(self, to_go_m: float, position: LocalPosition | None) -> None: ...


class Backend(Protocol):
    """A ground station's way of talking to the vehicle (gcs/pymavlink_backend.py,
    gcs/mavsdk_backend.py). Failures raise LinkError subclasses (exit code 2)."""

    name: str
    clock: Clock
    autopilot: str  # gcs.telemetry.Autopilot, once connected

    def connect_detail(self) -> str: ...
    def connect(self, steps: Steps) -> None: ...
    def wait_valid_position(self) -> LocalPosition: ...
    def on_ground(self) -> bool: ...
    def latest_position(self) -> LocalPosition | None: ...
    def mode(self) -> str: ...
    def offboard_mode_name(self) -> str: ...
    def positions(self) -> contextlib.AbstractContextManager[PositionFeed]: ...
    def start_latency_probe(self) -> None: ...
    def link_delay(self) -> tuple[float, str] | None: ...
    def enter_offboard(self, start: Setpoint, grounded: bool, steps: Steps) -> None: ...
    def abort_reason(self) -> str: ...
    def waited(self, timeout_s: float, what: str) -> LinkTimeout: ...
    def play(self, stream: SetpointStream) -> float: ...
    def hold_where_it_is(self) -> None: ...
    def hold_after_abort(self, steps: Steps) -> tuple[bool, str]: ...
    def command_hold(self, steps: Steps, hurry: bool = False) -> bool: ...
    def land(self, steps: Steps) -> None: ...
    def leave_safe(self, steps: Steps, hurry: bool) -> None: ...
    def stop(self) -> None: ...
    def stream_stats(self) -> StreamStats: ...
    def final_mode(self) -> str: ...


def start_offset(plan: Plan, config: FlightConfig, here: LocalPosition, grounded: bool
                 ) -> tuple[float, float, float]:
    """Vehicle local NED = plan NED + this: the config's offset, or the plan's start put
    where the vehicle is (``takeoff_altitude_m`` above it when it is on the ground)."""
    if config.origin_offset_ned_m is not None:
        n, e, d = (float(v) for v in config.origin_offset_ned_m)
        return (n, e, d)
    down = here.down_m - (config.takeoff_altitude_m if grounded else 0.0)
    return origin_offset_ned_m(plan, (here.north_m, here.east_m, down))


class FlightProcedure:
    """One flight of ``plan`` through ``backend``; ``run()`` once."""

    def __init__(self, plan: Plan, config: FlightConfig, backend: Backend, log: FlightLog
                 ) -> None:
        self.plan, self.config, self.backend, self.log = plan, config, backend, log
        self.clock = backend.clock
        self.timings = FlightTimings()
        self.errors: list[float] = []
        self.offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
        self.lead_s = 0.0
        self.phase_name = ""
        self._phase_since_s = 0.0
        self._next_progress_s = -math.inf

    # ---- what backends report (Steps) ------------------------------------------------
    def phase(self, name: Phase, detail: str) -> None:
        """Enter a phase: in the log (/flight/phase) and on the terminal (phase_progress)."""
        if name == self.phase_name:
            return
        self.phase_name, self._phase_since_s = name, self.clock.now_s()
        self.log.phase(name, detail)
        self._next_progress_s = -math.inf
        self.phase_progress(math.nan, None, detail)

    def stamp(self, step: Step, first_only: bool = False) -> None:
        self.timings = self.timings.stamped(step, self.clock.now_s(), first_only)

    def event(self, level: str, text: str) -> None:
        self.log.event(level, text, log_time_ns=self.clock.log_time_ns())

    def phase_progress(self, to_go_m: float, position: LocalPosition | None,
                       detail: str = "") -> None:
        """Progress outside the stream, at most every ``progress_period_s``."""
        now = self.clock.now_s()
        show = self.config.phase_progress
        if show is None or now < self._next_progress_s:
            return
        self._next_progress_s = now + self.config.progress_period_s
        show(Progress(now - self._phase_since_s, 0.0, to_go_m,
                      position.position_ned_m if position else NO_POSITION,
                      self.backend.mode(), self.phase_name, detail))

    # ---- the procedure ---------------------------------------------------------------
    def run(self) -> FlightResult:
        cfg, backend = self.config, self.backend
        self.phase("connect", backend.connect_detail())
        backend.connect(self)
        self.stamp("connected_s")
        here = backend.wait_valid_position()
        self.stamp("position_valid_s")
        grounded = backend.on_ground()
        self.offset = start_offset(self.plan, cfg, here, grounded)
        self.log.origin_offset(self.offset)
        stream = sample_plan(self.plan, cfg.rate_hz, self.offset)
        if cfg.lead_s is None and not cfg.lockstep:  # round trips timed until the stream
            backend.start_latency_probe()
        try:
            return self._fly(stream, grounded)
        except BaseException as err:
            backend.leave_safe(self, hurry=isinstance(err, KeyboardInterrupt))
            raise
        finally:
            backend.stop()

    def _fly(self, stream: SetpointStream, grounded: bool) -> FlightResult:
        backend = self.backend
        offboard = backend.offboard_mode_name()
        self.phase("arm", f"arming and switching to {offboard}")
        backend.enter_offboard(stream.start_hold, grounded, self)
        self.stamp("mode_confirmed_s")
        self.event("info", f"{offboard} confirmed; going to the plan's start")
        self._settle(stream.start_hold)
        self.stamp("at_start_s")
        stream = self._lead(stream)
        reason = self._stream(stream)
        if reason:
            return self._abort(reason)
        self.stamp("stream_end_s")
        self._finish()
        self.phase("done", "the plan was flown")
        return self.result(completed=True, aborted=False, reason="completed")

    def _settle(self, start: Setpoint) -> None:
        """Until the vehicle is at the plan's start and slow; climb, then settle."""
        cfg = self.config
        what = (f"the vehicle settled at the plan's start (within {cfg.start_tolerance_m:g} m, "
                f"below {cfg.start_settle_m_s:g} m/s)")
        deadline = self.clock.now_s() + cfg.reach_start_timeout_s
        with self.backend.positions() as feed:
            while (now := self.clock.now_s()) < deadline:
                fix = feed.next(min(deadline, now + 0.05 * cfg.telemetry_timeout_s))
                reason = self.backend.abort_reason()
                if reason:
                    raise FlightError(f"while waiting for {what}: {reason}")
                if fix is not None and self._settled(fix.position, start):
                    return
        raise self.backend.waited(cfg.reach_start_timeout_s, what)

    def _settled(self, p: LocalPosition, start: Setpoint) -> bool:
        cfg = self.config
        to_go = math.dist(p.position_ned_m, start.position.ned_m)
        # climb until within the tolerance; an overshoot while settling stays "settle"
        if to_go > (3.0 if self.phase_name == "settle" else 1.0) * cfg.start_tolerance_m:
            self.phase("climb", "going to the plan's start")
        else:
            self.phase("settle", f"within {cfg.start_tolerance_m:g} m of the start, "
                       f"waiting for < {cfg.start_settle_m_s:g} m/s")
        self.phase_progress(to_go, p)
        speed = math.hypot(p.north_m_s, p.east_m_s, p.down_m_s)
        return to_go <= cfg.start_tolerance_m and speed <= cfg.start_settle_m_s

    def _lead(self, stream: SetpointStream) -> SetpointStream:
        """The stream resampled to leave early by the link delay (configured or measured)."""
        cfg = self.config
        if cfg.lead_s is not None or cfg.lockstep:
            self.lead_s, how = cfg.lead_s or 0.0, "as configured"
        else:
            delay = self.backend.link_delay()
            if delay is None:
                self.event("warning", "no TIMESYNC answer from the vehicle: setpoints are not "
                           "led by the link delay")
                return stream
            self.lead_s, how = delay
        if self.lead_s > 0.5 * self.plan.tf_s:  # a plan shorter than its link delay
            self.lead_s, how = 0.5 * self.plan.tf_s, how + "; capped at half the plan"
        if self.lead_s <= 0.0:
            return stream
        self.event("info", f"setpoints lead the plan by {1000 * self.lead_s:.1f} ms ({how})")
        return sample_plan(self.plan, cfg.rate_hz, self.offset, self.lead_s)

    def _stream(self, stream: SetpointStream) -> str:
        """Play the stream and judge it; '' when done, else the abort reason."""
        cfg = self.config
        self.phase("stream", f"{len(stream)} setpoints at {cfg.rate_hz:g} Hz")
        start_s = self.backend.play(stream)
        self.timings = self.timings.stamped("stream_start_s", start_s)
        self.event("info", f"streaming {len(stream)} setpoints at {cfg.rate_hz:g} Hz")
        end_s = start_s + stream.duration_s + cfg.final_hold_s
        judge = _Judge(self, stream, start_s)
        with self.backend.positions() as feed:
            while (now := self.clock.now_s()) < end_s:
                fix = feed.next(min(end_s, now + 0.05 * cfg.telemetry_timeout_s))
                reason = judge(fix, now) if fix is not None else ""
                if reason:
                    return reason
                reason = self.backend.abort_reason()
                if reason:
                    return reason
        return ""

    def _abort(self, reason: str) -> FlightResult:
        self.stamp("abort_detected_s")
        self.event("error", f"abort: {reason}")
        self.phase("abort", reason)
        with contextlib.suppress(AssertionError, LinkError):
            # keep a stream alive (at where the vehicle is) until the hold is confirmed
            self.backend.hold_where_it_is()
        held = False
        try:
            held, note = self.backend.hold_after_abort(self)
            reason += note
        except LinkError as err:
            reason += f"; hold not confirmed ({err})"
        if not held and "hold not confirmed" not in reason:
            reason += "; hold not confirmed by the vehicle"
        return self.result(completed=False, aborted=True, reason=reason)

    def _finish(self) -> None:
        if self.config.land:
            self.phase("land", "landing; done when the vehicle disarms")
            self.backend.land(self)
            self.stamp("landed_s")
            return
        self.phase("hold", "switching to the autopilot's hold mode")
        if not self.backend.command_hold(self):
            raise FlightError("the vehicle did not confirm its hold mode after the plan; it was "
                              "streamed the final point until now, and its offboard-loss "
                              "failsafe takes over")

    def result(self, completed: bool, aborted: bool, reason: str) -> FlightResult:
        """The result of the flight as it stands now (built here only)."""
        stats = self.backend.stream_stats()
        pos = self.backend.latest_position()
        errors = np.asarray(self.errors)
        started = self.timings.stream_start_s
        return FlightResult(
            completed=completed, aborted=aborted, reason=reason,
            autopilot=self.backend.autopilot, backend=self.backend.name,
            offset_ned_m=self.offset, setpoints_sent=stats.sent,
            setpoints_skipped=stats.skipped,
            stream_duration_s=0.0 if started is None else self.clock.now_s() - started,
            max_error_m=float(errors.max()) if errors.size else 0.0,
            rms_error_m=float(np.sqrt(np.mean(errors**2))) if errors.size else 0.0,
            max_lateness_s=stats.max_lateness_s,
            final_position_ned_m=pos.position_ned_m if pos is not None else None,
            final_mode=self.backend.final_mode(), timings=self.timings, lead_s=self.lead_s)


class _Judge:
    """Each position against the plan at the time it was measured: the tracking error is
    logged and collected, and a reason to abort returned (impossible, too far off)."""

    def __init__(self, flight: FlightProcedure, stream: SetpointStream, start_s: float) -> None:
        self.flight, self.stream, self.start_s = flight, stream, start_s
        self.offset = np.asarray(flight.offset)
        self.mode = flight.backend.offboard_mode_name()
        self.next_progress_s = start_s
        self.show: Callable[[Progress], None] | None = flight.config.progress

    def __call__(self, fix: Fix, now_s: float) -> str:
        flight, cfg = self.flight, self.flight.config
        t_plan = fix.measured_s - self.start_s
        if t_plan < 0:
            return ""
        p = fix.position
        if not p.is_plausible():
            return f"vehicle reported an impossible state: {p.describe()}"
        expected = flight.plan.position_ned_m(t_plan)[0] + self.offset
        err_ned = np.asarray(p.position_ned_m) - expected
        err = float(np.linalg.norm(err_ned))
        flight.errors.append(err)
        flight.log.tracking_error(fix.vehicle_time_s, err_ned,
                                  log_time_ns=flight.clock.log_time_ns())
        if err > cfg.abort_error_m:
            return (f"tracking error {err:.2f} m over the {cfg.abort_error_m:g} m threshold "
                    f"at t = {t_plan:.2f} s")
        if self.show is not None and now_s >= self.next_progress_s:
            self.next_progress_s = now_s + cfg.progress_period_s
            self.show(Progress(min(t_plan, self.stream.duration_s), self.stream.duration_s,
                               err, p.position_ned_m, self.mode, "stream"))
        return ""
