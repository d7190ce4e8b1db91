"""Tracking a paper-2 plan from setpoints: in lockstep (no link) and over real UDP."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

from mavio.protocol import (
    MASK_POSITION_YAW,
    MavCmd,
    MavFrame,
    MavResult,
    PositionTargetIgnore,
    Px4Mode,
)
from planner.kinematics import straight_line_plan
from planner.plan import load_plan
from sitl.environment import EnvironmentConfig
from sitl.helion_vehicle import make_helion
from sitl.tracking import plan_reference, track_plan
from sitl.vehicles import make_quadrotor
from tests.conftest import PAPER2_PLAN
from tests.sitl.helpers import (
    command,
    latest,
    set_mode,
    sitl_process,
    stream_for,
    wait_for,
)

pytestmark = pytest.mark.realtime

HELION_PLAN = PAPER2_PLAN  # HeLion's paper-2, the plan the end-to-end tests fly


def paper2_kinematics():  # type: ignore[no-untyped-def]
    """Paper-2's limits on a 50 m straight line north at 5 m (the quadrotor's plan)."""
    return straight_line_plan([0.0, 0.0, -5.0], [50.0, 0.0, -5.0], 3.8, 0.8, 0.85)


def test_quadrotor_tracks_paper2_in_calm_air_within_5_cm_rms() -> None:
    result = track_plan(make_quadrotor(), paper2_kinematics())
    assert result.rms_m <= 0.05, result.rms_m
    assert result.simulated_s > paper2_kinematics().tf_s


@pytest.mark.parametrize("seed", range(5))
def test_quadrotor_tracks_paper2_in_2_m_s_gusts(seed: int) -> None:
    env = EnvironmentConfig(gust_m_s=2.0, seed=seed)
    calm = track_plan(make_quadrotor(), paper2_kinematics())
    gusty = track_plan(make_quadrotor(), paper2_kinematics(), env)
    assert gusty.rms_m <= 0.15 and gusty.max_m <= 0.4, (gusty.rms_m, gusty.max_m)
    assert gusty.rms_m > calm.rms_m  # the gusts do reach the vehicle


def test_dryden_gusts_have_the_intensity_asked_for() -> None:
    from sitl.environment import Environment

    env = Environment(EnvironmentConfig(gust_m_s=2.0, seed=3), 0.01)
    wind, noise = np.zeros(3), np.zeros(6)
    samples = np.empty((60_000, 3))
    for i in range(samples.shape[0]):  # 600 s: many correlation times (~8 s at 5 m/s)
        env.fill(wind, noise)
        samples[i] = wind
    rms = samples.std(axis=0)
    assert rms[0] == pytest.approx(2.0, rel=0.25) and rms[1] == pytest.approx(2.0, rel=0.25)
    assert rms[2] == pytest.approx(1.0, rel=0.3)


def test_helion_tracks_its_own_paper2_plan_with_feed_forward_within_10_cm_rms() -> None:
    plan = load_plan(HELION_PLAN)
    assert plan.model == "helion"
    with_ff = track_plan(make_helion(), plan, feed_forward=True)
    without = track_plan(make_helion(), plan, feed_forward=False)
    assert with_ff.rms_m <= 0.10, with_ff.rms_m
    assert without.rms_m <= 0.10, without.rms_m
    assert with_ff.rms_m < without.rms_m  # the plan's controls do help


def _setpoints(plan, model, rate_hz: float = 50.0):  # type: ignore[no-untyped-def]
    """The plan's setpoints at ``rate_hz`` (and 2 s of its end), sampled before the flight:
    sampled between the hold stream and the plan's, they left a gap the vehicle took for a
    lost link on a slower machine (2026-12-16: 0.18 s warm, more on the first call,
    against the 0.33 s of wall time that PX4's 1 s COM_OF_LOSS_T is at --speed 3; the
    vehicle went to HOLD and never moved)."""
    t_plan = np.arange(0.0, plan.tf_s + 2.0, 1.0 / rate_hz)
    return t_plan, *plan_reference(plan, model, t_plan)[:4]


def _stream_plan(gcs, plan, setpoints, speed: float):  # type: ignore[no-untyped-def]
    """Stream the plan's setpoints on absolute deadlines of vehicle time (as gcs/ does).

    Returns (vehicle time since the stream began (n,), LOCAL_POSITION_NED positions
    (n, 3)). The start is the ATTITUDE clock read just before the first setpoint went out,
    so it lags the true arrival by the link's latency: the caller fits that one offset.
    """
    t_plan, pos, vel, acc, yaw = setpoints
    period_s = float(t_plan[1] - t_plan[0])
    mask = 2048  # position, velocity, acceleration and yaw; yaw rate ignored
    t0_ms = latest(gcs, "ATTITUDE").time_boot_ms
    wall0 = time.monotonic()
    times, positions = [], []
    for k in range(len(t_plan)):
        gcs.mav.set_position_target_local_ned_send(
            0, 1, 1, MavFrame.LOCAL_NED, mask, *pos[k], *vel[k], *acc[k], float(yaw[k]), 0.0)
        deadline = wall0 + (k + 1) * period_s / speed
        while (left := deadline - time.monotonic()) > 0:
            m = gcs.recv_match(type="LOCAL_POSITION_NED", blocking=True, timeout=left)
            if m is None:
                continue
            tau = (m.time_boot_ms - t0_ms) / 1000.0
            if 0.0 <= tau <= plan.tf_s + 1.0:
                times.append(tau)
                positions.append((m.x, m.y, m.z))
    return np.array(times), np.array(positions)


def _rms_with_latency(plan, model, times, positions) -> tuple[float, float]:  # type: ignore[no-untyped-def]
    """(RMS error, latency s): the plan time is telemetry time minus one constant latency
    in 0..0.1 s, the one that fits best (the stream's arrival is not observable)."""
    best = (math.inf, 0.0)
    for lag in np.arange(0.0, 0.1001, 0.005):
        ref = plan_reference(plan, model, times - lag)[0]
        rms = float(np.sqrt(np.mean(np.sum((positions - ref) ** 2, axis=1))))
        best = min(best, (rms, float(lag)))
    return best


@pytest.mark.timeout(120)
@pytest.mark.parametrize("vehicle", ["quadrotor", "helion"])
def test_paper2_flown_over_udp_mavlink_tracks_like_lockstep(vehicle: str) -> None:
    speed = 3.0  # the stream is paced on the wall clock: leave the SITL headroom
    if vehicle == "quadrotor":
        plan, extra = paper2_kinematics(), []
        model = make_quadrotor().model
    else:
        plan, extra = load_plan(HELION_PLAN), ["--plan", str(HELION_PLAN)]
        model = make_helion().model
    setpoints = _setpoints(plan, model)
    args = ["--vehicle", vehicle, "--speed", str(speed), *extra]
    with sitl_process(*args) as (proc, port):
        from mavio.connection import open_connection

        gcs = open_connection(f"udpin://127.0.0.1:{port}", 255, 190)
        try:
            wait_for(gcs, "HEARTBEAT", 10.0)
            start = plan.position_ned_m(0.0)[0]
            assert command(gcs, MavCmd.COMPONENT_ARM_DISARM, 1.0) == MavResult.ACCEPTED
            for _ in range(10):
                gcs.mav.set_position_target_local_ned_send(0, 1, 1, MavFrame.LOCAL_NED,
                                                           MASK_POSITION_YAW, *start, 0, 0, 0,
                                                           0, 0, 0, 0.0, 0.0)
            assert set_mode(gcs, Px4Mode.OFFBOARD) == MavResult.ACCEPTED
            # Climb to the start and settle there: 12 s on the vehicle's clock.
            stream_for(gcs, 12.0, lambda: gcs.mav.set_position_target_local_ned_send(
                0, 1, 1, MavFrame.LOCAL_NED, MASK_POSITION_YAW, *start, 0, 0, 0, 0, 0, 0, 0.0,
                0.0), speed)
            here = latest(gcs, "LOCAL_POSITION_NED")
            assert math.dist((here.x, here.y, here.z), start) < 0.1
            times, positions = _stream_plan(gcs, plan, setpoints, speed)
        finally:
            gcs.close()
        assert proc.poll() is None
    assert times.size > 0.8 * 50 * plan.tf_s  # telemetry at 50 Hz all along
    rms, lag = _rms_with_latency(plan, model, times, positions)
    limit = 0.05 if vehicle == "quadrotor" else 0.10
    assert rms <= limit, f"{vehicle} over UDP: RMS {rms:.3f} m with {lag:.3f} s latency"
    assert lag < 0.1


def test_steady_wind_is_rejected_by_the_integrators_and_tilts_the_vehicle_into_it() -> None:
    from sitl.environment import wind_from
    from sitl.tracking import start_in_hover

    vehicle = make_quadrotor()
    env = EnvironmentConfig(wind_ned_m_s=wind_from(6.0, 90.0))  # from the east
    from sitl.environment import Environment

    air = Environment(env, vehicle.spec.dt_s)
    start_in_hover(vehicle, np.array([0.0, 0.0, -5.0]), 0.0)
    for _ in range(round(20.0 / vehicle.spec.dt_s)):
        air.fill(vehicle.wind, vehicle.noise)
        vehicle.step()
    assert np.allclose(vehicle.wind, [0.0, -6.0, 0.0], atol=1e-9)
    assert np.linalg.norm(vehicle.position_ned_m() - [0.0, 0.0, -5.0]) < 0.02
    assert vehicle.euler_rad()[0] > 0.02  # rolled right, into the wind from the east


def test_gps_noise_reaches_what_the_controller_sees_not_the_truth() -> None:
    from sitl.environment import Environment

    vehicle = make_quadrotor()
    air = Environment(EnvironmentConfig(gps_position_sigma_m=0.3, seed=2), vehicle.spec.dt_s)
    noise = np.empty((5000, 6))
    for i in range(noise.shape[0]):
        air.fill(vehicle.wind, vehicle.noise)
        noise[i] = vehicle.noise
    assert 0.15 < noise[:, 0:3].std() < 0.45
    assert np.all(noise[:, 3:6] == 0.0) and np.all(vehicle.wind == 0.0)
    noisy = track_plan(make_quadrotor(), paper2_kinematics(),
                       EnvironmentConfig(gps_position_sigma_m=0.3, seed=2))
    calm = track_plan(make_quadrotor(), paper2_kinematics())
    assert noisy.rms_m > 2 * calm.rms_m  # the truth wanders because the fix does


@pytest.mark.timeout(120)
def test_lockstep_over_udp_runs_as_fast_as_the_stamped_stream_and_tracks_exactly() -> None:
    """--speed 0: the vehicle clock follows the setpoints' time_boot_ms. The ground station
    stamps each setpoint with the vehicle clock and sends the next one when the telemetry
    shows the vehicle got there."""
    plan = paper2_kinematics()
    model = make_quadrotor().model
    from tests.sitl.helpers import sitl_thread

    with sitl_thread(clock_factor=0.0) as (_sim, gcs):
        start = plan.position_ned_m(0.0)[0]
        assert command(gcs, MavCmd.COMPONENT_ARM_DISARM, 1.0) == MavResult.ACCEPTED
        t_ms = latest(gcs, "ATTITUDE").time_boot_ms

        def send(stamp_ms: int, p, v, a) -> None:  # type: ignore[no-untyped-def]
            gcs.mav.set_position_target_local_ned_send(stamp_ms, 1, 1, MavFrame.LOCAL_NED,
                                                       PositionTargetIgnore.YAW_RATE, *p, *v, *a,
                                                       0.0, 0.0)

        samples: list[tuple[int, float, float, float]] = []

        def step_to(stamp_ms: int) -> None:
            """Read telemetry until the vehicle clock reached ``stamp_ms``."""
            end = time.monotonic() + 10.0
            while time.monotonic() < end:
                m = gcs.recv_match(type=["ATTITUDE", "LOCAL_POSITION_NED"], blocking=True,
                                   timeout=0.5)
                if m is None:
                    continue
                if m.get_type() == "LOCAL_POSITION_NED":
                    samples.append((m.time_boot_ms, m.x, m.y, m.z))
                elif m.time_boot_ms >= stamp_ms - 1:
                    return
            raise AssertionError(f"the vehicle clock did not reach {stamp_ms} ms in 10 s")

        zero = (0.0, 0.0, 0.0)
        send(t_ms + 20, start, zero, zero)
        assert set_mode(gcs, Px4Mode.OFFBOARD) == MavResult.ACCEPTED
        # Without a stream for a second the vehicle ran in real time: read its clock again.
        t_ms = latest(gcs, "ATTITUDE").time_boot_ms + 20
        send(t_ms, start, zero, zero)
        for _ in range(600):  # 12 s of vehicle time: climb to the start and settle
            step_to(t_ms)
            t_ms += 20
            send(t_ms, start, zero, zero)
        pos, vel, acc, _, _ = plan_reference(plan, model, np.arange(0.0, plan.tf_s, 0.02))
        # Setpoint k (plan time 20k ms) reaches a vehicle stopped at t_start_ms + 20k and
        # lets it run 20 ms further: plan time = vehicle time - t_start_ms.
        t_start_ms = t_ms
        samples.clear()
        wall0 = time.monotonic()
        for k in range(len(pos)):
            step_to(t_ms)
            t_ms += 20
            send(t_ms, pos[k], vel[k], acc[k])
        step_to(t_ms)
        wall = time.monotonic() - wall0
    data = np.array(samples, dtype=float)
    tau = (data[:, 0] - t_start_ms) / 1000.0
    keep = (tau >= 0.0) & (tau <= plan.tf_s)
    ref = plan_reference(plan, model, tau[keep])[0]
    errors = np.linalg.norm(data[keep, 1:4] - ref, axis=1)
    assert keep.sum() > 0.9 * 50 * plan.tf_s  # every 20 ms sample of the flight
    rms = float(np.sqrt(np.mean(errors**2)))
    assert rms <= 0.05, rms
    assert plan.tf_s / wall > 1.0  # faster than real time on any machine that runs this
