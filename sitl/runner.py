"""Run a simulated vehicle: the clock, the loop, and the in-process API.

    from sitl import Sitl, SitlConfig
    with Sitl(SitlConfig(mavlink="udpout://127.0.0.1:14540", clock_factor=10.0)) as sim:
        ...                      # the vehicle runs in a thread; sim.port is its UDP port
    # leaving the block stops it

Clock: the vehicle's clock (time_boot_ms, every timer, every telemetry rate) is the
simulated time; it runs ``clock_factor`` times faster than the wall clock.

Lockstep (``clock_factor == 0``): while setpoints arrive, the vehicle clock runs as fast as the
machine allows up to the ``time_boot_ms`` of the newest setpoint (so a ground station
that stamps its setpoints with the vehicle's clock, read from its telemetry, and sends
the next one when the telemetry shows the vehicle got there, drives the simulation at
full speed; at most ``LOCKSTEP_LEAD_S`` beyond the vehicle time at its arrival, so a
setpoint stamped on another clock cannot run the vehicle away). When no setpoint came
for ``LOCKSTEP_IDLE_S`` of wall time (connecting, arming, after the stream), it runs in
real time, so timers (the offboard-loss failsafe too) keep working.

Strict lockstep (``clock_factor == 0`` and ``strict_lockstep``): the vehicle clock moves only as
far as the ground station releases it, by the ``time_boot_ms`` of the SYSTEM_TIME it
sends (at most ``LOCKSTEP_LEAD_S`` beyond the vehicle time when that came), and never on
its own: a run is then a function of the messages alone, however loaded the machine.
Datagrams are handled only between physics runs, so whatever arrives while the vehicle
waits acts at that very vehicle time. Until it hears anything it repeats its heartbeat
once per wall second (its clock still at 0), so that a ground station can find it; the
ground station's side is gcs/lockstep.py. The physics is the same
at every speed: a fixed step (sitl/vehicles.py) per ``spec.dt_s`` of vehicle time. If the
machine cannot keep up, the vehicle clock falls behind (``Sitl.stats`` says by how much);
it never takes bigger steps.
"""

from __future__ import annotations

import math
import select
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from mavio.signing import SigningKeyError, SigningState
from sitl.autopilot import TICK_S, Autopilot, AutopilotConfig
from sitl.environment import Environment, EnvironmentConfig
from sitl.link import UdpLink
from sitl.vehicles import SimVehicle, make_quadrotor

VEHICLES = ("quadrotor", "helion")
LOCKSTEP_IDLE_S = 1.0
LOCKSTEP_LEAD_S = 1.0
# Each pass of the loop reads datagrams for at most RX_BUDGET_S of wall time (in batches
# of RX_BATCH) and then steps the physics for at most PHYSICS_BUDGET_S, so a flood costs
# datagrams (the socket buffer overflows and the kernel drops them, as a saturated radio
# link would) and never the control loop's share of the CPU, as on an autopilot whose
# MAVLink receiver runs below the controllers.
RX_BUDGET_S = 0.005
RX_BATCH = 32
PHYSICS_BUDGET_S = 0.005
AUTOPILOTS = ("px4", "ardupilot")


class SitlConfigError(ValueError):
    exit_code = 2


@dataclass(frozen=True)
class SitlConfig:
    """Everything that defines one simulated vehicle run."""

    vehicle: str = "quadrotor"
    mavlink: str = "udpout://127.0.0.1:14540"
    autopilot: str = "px4"
    clock_factor: float = 1.0  # vehicle seconds per wall second (--speed); 0: lockstep
    environment: EnvironmentConfig = field(default_factory=EnvironmentConfig)
    signing_key: bytes | None = None
    log_path: str | None = None
    plan_path: str | None = None
    test_hooks: bool = False
    system_id: int = 1
    # With a signing key: the file its links' replay timestamps are kept in across
    # restarts (mavio.signing.SigningState; the CLI uses KEY.timestamps). None: none kept.
    signing_state_path: str | None = None
    strict_lockstep: bool = False  # with clock factor 0: the clock moves only when released

    def __post_init__(self) -> None:
        if self.vehicle not in VEHICLES:
            raise SitlConfigError(f"unknown vehicle {self.vehicle!r}: expected "
                                  f"{' or '.join(VEHICLES)}")
        if self.autopilot not in AUTOPILOTS:
            raise SitlConfigError(f"unknown autopilot {self.autopilot!r}: expected "
                                  f"{' or '.join(AUTOPILOTS)}")
        f = self.clock_factor
        if not (math.isfinite(f) and (0.01 <= f <= 10000 or f == 0)):
            raise SitlConfigError(f"--speed must be a clock factor in 0.01..10000 (or 0: "
                                  f"lockstep), got {f}")
        if self.strict_lockstep and f != 0:
            raise SitlConfigError(f"strict lockstep needs --speed 0, got {f}")
        if not 1 <= self.system_id <= 255:
            raise SitlConfigError(f"system id must be 1..255, got {self.system_id}")


@dataclass(frozen=True)
class TruthSample:
    """Ground truth at one autopilot tick (NED, SI), for the truth log and for tests."""

    time_s: float
    position_ned_m: tuple[float, float, float]
    velocity_ned_m_s: tuple[float, float, float]
    euler_rad: tuple[float, float, float]
    body_rates_rad_s: tuple[float, float, float]
    wind_ned_m_s: tuple[float, float, float]
    control: tuple[float, ...]
    mode: str
    armed: bool


def make_vehicle(name: str) -> SimVehicle:
    if name == "quadrotor":
        return make_quadrotor()
    from sitl.helion_vehicle import make_helion

    return make_helion()


def plan_feed_forward(plan_path: str | None, vehicle: SimVehicle) -> Any:
    """The plan's controls as feed-forward (sitl/feedforward.py), if the plan is for this
    vehicle's model; None without a plan or for a plan of another model (a point mass)."""
    if plan_path is None:
        return None
    from planner.plan import PlanFileError, load_plan
    from sitl.feedforward import PlanFeedForward

    try:
        plan = load_plan(plan_path)
    except PlanFileError as err:
        raise SitlConfigError(str(err)) from None
    names = tuple(vehicle.model.control_names)
    if plan.model != vehicle.model.name or tuple(plan.control_names) != names:
        print(f"sitl: the plan is for {plan.model!r}, not {vehicle.model.name!r}: no "
              "feed-forward", file=sys.stderr)
        return None
    return PlanFeedForward(plan, vehicle.model)


class Sitl:
    def __init__(self, config: SitlConfig,
                 truth_sink: Callable[[TruthSample], None] | None = None) -> None:
        self.config = config
        self.vehicle = make_vehicle(config.vehicle)
        self.environment = Environment(config.environment, self.vehicle.spec.dt_s)
        ff = plan_feed_forward(config.plan_path, self.vehicle)
        self.link = UdpLink(config.mavlink)
        self.autopilot = Autopilot(
            self.vehicle, self.link.send,
            AutopilotConfig(ardupilot=config.autopilot == "ardupilot",
                            system_id=config.system_id, test_hooks=config.test_hooks,
                            signing_key=config.signing_key), feed_forward=ff)
        self.signing_state: SigningState | None = None
        if config.signing_key is not None and config.signing_state_path is not None:
            self.signing_state = SigningState(self.autopilot.mav, config.signing_state_path)
            try:
                self.signing_state.load()
            except SigningKeyError as err:
                self.link.close()
                raise SitlConfigError(str(err)) from None
        self._sinks: list[Callable[[TruthSample], None]] = []
        if truth_sink is not None:
            self._sinks.append(truth_sink)
        self._recorder: Any = None
        if config.log_path is not None:
            self._recorder = _open_truth_log(config.log_path)
            if self._recorder is not None:
                self._sinks.append(self._recorder.write)
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.ready = threading.Event()
        self.error: BaseException | None = None
        self.stats: dict[str, float] = {"steps": 0, "wall_s": 0.0, "lag_resets": 0,
                                        "slipped_s": 0.0, "max_lag_s": 0.0}

    # ---- the in-process API -----------------------------------------------------------
    @property
    def port(self) -> int:
        """The vehicle's own UDP port (where clients that talk first should send)."""
        return self.link.local_port

    def start(self) -> Sitl:
        self._thread = threading.Thread(target=self._run_guarded, name="sitl", daemon=True)
        self._thread.start()
        if not self.ready.wait(10.0):
            raise RuntimeError("the SITL thread did not become ready within 10 s")
        return self

    def stop(self, timeout_s: float = 10.0) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout_s)
            if self._thread.is_alive():
                raise RuntimeError(f"the SITL thread did not stop within {timeout_s} s")
            self._thread = None
        self.close()

    def close(self) -> None:
        if self.signing_state is not None:
            self.signing_state.save()  # on exit, as well as every second of the run
        self.link.close()
        if self._recorder is not None:
            self._recorder.close()
            self._recorder = None

    def __enter__(self) -> Sitl:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def request_stop(self) -> None:
        self._stop.set()

    def _run_guarded(self) -> None:
        try:
            self.run()
        except BaseException as err:  # surfaced to the caller via .error
            self.error = err
            self.ready.set()
            raise

    # ---- the loop ---------------------------------------------------------------------
    def run(self) -> None:
        """Fly until ``request_stop()`` (or ``stop()``)."""
        v, ap, env, link = self.vehicle, self.autopilot, self.environment, self.link
        dt = v.spec.dt_s
        steps_per_tick = max(1, round(TICK_S / dt))
        lockstep = self.config.clock_factor == 0
        strict = lockstep and self.config.strict_lockstep
        factor = 1.0 if lockstep else self.config.clock_factor
        arrival_s = -math.inf  # vehicle time when the newest setpoint came (lockstep)
        seen_wall = -math.inf
        seen_releases = 0
        ap.tick()
        self.ready.set()
        wall0 = time.monotonic()
        sim0 = v.time_s
        announced_wall = wall0
        k = 0
        while not self._stop.is_set():
            rx_deadline = time.monotonic() + RX_BUDGET_S
            while True:
                batch = link.receive(RX_BATCH)
                for data in batch:
                    ap.handle_datagram(data)
                if len(batch) < RX_BATCH or time.monotonic() > rx_deadline:
                    break
            if self.signing_state is not None:
                self.signing_state.maybe_save()
            now = time.monotonic()
            target = sim0 + (now - wall0) * factor
            if strict:
                if ap.releases != seen_releases:
                    seen_releases, arrival_s = ap.releases, v.time_s
                target = max(v.time_s, min(ap.release_ms / 1000.0, arrival_s + LOCKSTEP_LEAD_S))
                if ap.counters["datagrams"] == 0 and now - announced_wall >= 1.0:
                    announced_wall = now
                    ap.announce()
            elif lockstep and now - ap.newest_setpoint_wall_s < LOCKSTEP_IDLE_S:
                if ap.newest_setpoint_wall_s != seen_wall:
                    seen_wall, arrival_s = ap.newest_setpoint_wall_s, v.time_s
                target = max(v.time_s, min(ap.newest_setpoint_ms / 1000.0,
                                           arrival_s + LOCKSTEP_LEAD_S))
                wall0, sim0 = now, target  # real time resumes from here when idle
            deadline = now + PHYSICS_BUDGET_S
            while v.time_s + dt <= target + 1e-9:
                if env.active:
                    env.fill(v.wind, v.noise)
                v.step()
                k += 1
                if k % steps_per_tick == 0:
                    ap.tick()
                    if self._sinks:
                        self._emit()
                if time.monotonic() > deadline:
                    break
            lag_s = target - v.time_s
            if not lockstep and lag_s > self.stats["max_lag_s"]:
                self.stats["max_lag_s"] = lag_s
            if not lockstep and lag_s > 0.5:  # cannot keep up: the clock slips
                self.stats["lag_resets"] += 1
                self.stats["slipped_s"] += lag_s
                wall0 = time.monotonic()
                sim0 = v.time_s
            wait_s = (v.time_s + dt - target) / factor
            if lockstep and v.time_s + dt > target:
                wait_s = 0.02  # wait for the next setpoint (or for real time to go on)
            if wait_s > 0:
                select.select([link.sock], [], [], min(wait_s, 0.02))
        self.stats["steps"] = k
        self.stats["wall_s"] = time.monotonic() - wall0

    def _emit(self) -> None:
        v = self.vehicle
        sample = TruthSample(
            time_s=v.time_s, position_ned_m=_triple(v.state[0:3]),
            velocity_ned_m_s=_triple(v.velocity_ned_m_s()), euler_rad=v.euler_rad(),
            body_rates_rad_s=v.body_rates_rad_s(),
            wind_ned_m_s=_triple(v.wind),
            control=tuple(v.control.tolist()), mode=self.autopilot.mode.value,
            armed=self.autopilot.armed)
        for sink in self._sinks:
            sink(sample)


def _triple(a: np.ndarray) -> tuple[float, float, float]:
    return float(a[0]), float(a[1]), float(a[2])


def _open_truth_log(path: str) -> Any:
    """The logs package's recorder for SITL ground truth, if it is there (see report)."""
    from sitl.truth_log import TruthLog

    return TruthLog(Path(path))
