"""Offboard entry rules, setpoint type_mask handling, and the setpoint-loss failsafe."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

from mavio.protocol import (
    MASK_POSITION_YAW,
    MavCmd,
    MavFrame,
    MavParamType,
    MavResult,
    Px4Mode,
)
from tests.sitl.helpers import (
    command,
    heartbeat_mode,
    latest,
    set_mode,
    sitl_thread,
    stream_for,
    wait_for,
)

pytestmark = pytest.mark.realtime

SPEED = 4.0


def _take_off(gcs, altitude_m: float = 5.0) -> None:  # type: ignore[no-untyped-def]
    gcs.mav.param_set_send(1, 1, b"MIS_TAKEOFF_ALT", altitude_m, MavParamType.REAL32)
    echo = wait_for(gcs, "PARAM_VALUE", 5.0, lambda m: m.param_id == "MIS_TAKEOFF_ALT")
    assert echo.param_value == pytest.approx(altitude_m)
    assert command(gcs, MavCmd.COMPONENT_ARM_DISARM, 1.0) == MavResult.ACCEPTED
    assert command(gcs, MavCmd.NAV_TAKEOFF, *([math.nan] * 7)) == MavResult.ACCEPTED
    wait_for(gcs, "LOCAL_POSITION_NED", 30.0, lambda m: m.z < -(altitude_m - 0.2))


def _stream(gcs, duration_s: float, position_ned, mask: int = MASK_POSITION_YAW,  # type: ignore[no-untyped-def]
            velocity=(0.0, 0.0, 0.0), rate_hz: float = 20.0) -> int:
    """Send setpoints at ``rate_hz`` of vehicle time; returns the newest time_boot_ms seen
    before the last setpoint went out (so never later than its arrival)."""
    last_ms = 0
    end = time.monotonic() + duration_s / SPEED
    while time.monotonic() < end:
        while (msg := gcs.recv_match(type="ATTITUDE", blocking=False)) is not None:
            last_ms = msg.time_boot_ms
        gcs.mav.set_position_target_local_ned_send(0, 1, 1, MavFrame.LOCAL_NED, mask,
                                                   *position_ned, *velocity,
                                                   0, 0, 0, 0.0, 0.0)
        time.sleep(1.0 / rate_hz / SPEED)
    return last_ms


@pytest.mark.timeout(60)
def test_offboard_is_refused_without_a_setpoint_stream() -> None:
    with sitl_thread(clock_factor=SPEED) as (_sim, gcs):
        assert set_mode(gcs, Px4Mode.OFFBOARD) == MavResult.DENIED  # DENIED
        _stream(gcs, 0.5, (0.0, 0.0, -2.0))
        assert set_mode(gcs, Px4Mode.OFFBOARD) == MavResult.ACCEPTED
        heartbeat_mode(gcs, 5.0, lambda m: m.custom_mode == Px4Mode.OFFBOARD)


@pytest.mark.timeout(90)
def test_setpoint_loss_switches_to_hold_within_loss_time_plus_0_1_s_and_holds_0_5_m() -> None:
    with sitl_thread(clock_factor=SPEED) as (sim, gcs):
        _take_off(gcs)
        _stream(gcs, 0.5, (0.0, 0.0, -5.0))
        assert set_mode(gcs, Px4Mode.OFFBOARD) == MavResult.ACCEPTED
        last_ms = _stream(gcs, 3.0, (2.0, 1.0, -5.0))
        loss_s = sim.autopilot.params["COM_OF_LOSS_T"]
        # Streaming stopped: watch the clock in telemetry until the heartbeat says HOLD.
        failsafe_ms = None
        texts = []
        end = time.monotonic() + 10.0
        while failsafe_ms is None and time.monotonic() < end:
            msg = gcs.recv_match(type=["HEARTBEAT", "STATUSTEXT"], blocking=True, timeout=0.5)
            if msg is None:
                continue
            if msg.get_type() == "STATUSTEXT":
                texts.append(msg.text)
            elif msg.custom_mode == Px4Mode.HOLD:
                # The first clock reading after the heartbeat: never earlier than the switch.
                failsafe_ms = wait_for(gcs, "ATTITUDE", 2.0).time_boot_ms
        assert failsafe_ms is not None, "the heartbeat never showed HOLD after the loss"
        delay_s = (failsafe_ms - last_ms) / 1000.0  # an upper bound of the true delay
        assert delay_s <= loss_s + 0.1, f"failsafe heartbeat {delay_s:.3f} s after the loss"
        # The vehicle's own account, exact: the switch came between loss_s and one tick more.
        exact_s = sim.autopilot.failsafe_at_s - sim.autopilot.setpoint.received_s
        assert loss_s <= exact_s <= loss_s + 0.021, exact_s
        assert any("offboard lost" in t for t in texts), texts
        hold = wait_for(gcs, "LOCAL_POSITION_NED", 2.0)
        hold_at = np.array([hold.x, hold.y, hold.z])
        worst = 0.0
        t_end_ms = hold.time_boot_ms + 5000
        while True:
            m = wait_for(gcs, "LOCAL_POSITION_NED", 5.0)
            worst = max(worst, float(np.linalg.norm(np.array([m.x, m.y, m.z]) - hold_at)))
            if m.time_boot_ms >= t_end_ms:
                break
        assert worst < 0.5, f"drifted {worst:.2f} m while holding"


@pytest.mark.timeout(60)
def test_velocity_setpoint_in_body_frame_moves_the_vehicle_along_its_heading() -> None:
    with sitl_thread(clock_factor=SPEED) as (_sim, gcs):
        _take_off(gcs, 3.0)
        mask = 0b0000_1101_1100_0111  # velocity + yaw: 3527
        # Turn east first (position + yaw), then 1 m/s forward in the body frame (8).
        _stream(gcs, 0.5, (0.0, 0.0, -3.0))
        assert set_mode(gcs, Px4Mode.OFFBOARD) == MavResult.ACCEPTED
        gcs.mav.set_position_target_local_ned_send(0, 1, 1, MavFrame.LOCAL_NED, MASK_POSITION_YAW,
                                                   0, 0, -3,
                                                   0, 0, 0, 0, 0, 0, math.pi / 2, 0)
        _stream_position_yaw(gcs, 3.0)
        yaw = latest(gcs, "ATTITUDE").yaw
        assert yaw == pytest.approx(math.pi / 2, abs=0.05)
        start = latest(gcs, "LOCAL_POSITION_NED")
        _stream_frame8(gcs, 4.0, mask)
        end = latest(gcs, "LOCAL_POSITION_NED")
        assert end.y - start.y > 1.5, (start.y, end.y)
        assert abs(end.x - start.x) < 0.3
        assert abs(end.vz) < 0.3


def _stream_position_yaw(gcs, duration_s: float) -> None:  # type: ignore[no-untyped-def]
    stream_for(gcs, duration_s, lambda: gcs.mav.set_position_target_local_ned_send(
        0, 1, 1, MavFrame.LOCAL_NED, MASK_POSITION_YAW, 0, 0, -3, 0, 0, 0, 0, 0, 0, math.pi / 2,
        0), SPEED)


def _stream_frame8(gcs, duration_s: float, mask: int) -> None:  # type: ignore[no-untyped-def]
    stream_for(gcs, duration_s, lambda: gcs.mav.set_position_target_local_ned_send(
        0, 1, 1, MavFrame.BODY_NED, mask, 0, 0, 0, 1.0, 0, 0, 0, 0, 0, math.pi / 2, 0), SPEED)


@pytest.mark.timeout(30)
def test_non_finite_setpoints_are_rejected_and_said_so() -> None:
    with sitl_thread(clock_factor=SPEED) as (sim, gcs):
        before = sim.vehicle.ref.copy()
        gcs.mav.set_position_target_local_ned_send(0, 1, 1, MavFrame.LOCAL_NED, MASK_POSITION_YAW,
                                                   math.nan,
                                                   0, -5, 0, 0, 0, 0, 0, 0, 0, 0)
        text = wait_for(gcs, "STATUSTEXT", 5.0, lambda m: "rejected" in m.text)
        assert "non-finite position" in text.text
        assert sim.autopilot.setpoint is None
        assert sim.autopilot.counters["rejected_setpoints"] == 1
        assert np.all(np.isfinite(sim.vehicle.ref)) and before.shape == sim.vehicle.ref.shape


@pytest.mark.timeout(30)
def test_a_setpoint_older_than_one_already_taken_is_dropped_not_flown() -> None:
    with sitl_thread(clock_factor=SPEED) as (sim, gcs):
        send = gcs.mav.set_position_target_local_ned_send
        send(2000, 1, 1, MavFrame.LOCAL_NED, MASK_POSITION_YAW, 3.0, 0, -5, 0, 0, 0, 0, 0, 0, 0, 0)
        # reordered
        send(1980, 1, 1, MavFrame.LOCAL_NED, MASK_POSITION_YAW, -7.0, 0, -5, 0, 0, 0, 0, 0, 0, 0, 0)
        deadline = time.monotonic() + 5.0
        while time.monotonic() < deadline and (
                sim.autopilot.counters["stale_setpoints"] < 1 or sim.autopilot.setpoint is None):
            time.sleep(0.01)
        assert sim.autopilot.counters["stale_setpoints"] == 1
        assert sim.autopilot.setpoint is not None
        assert sim.autopilot.setpoint.position_ned_m is not None
        assert sim.autopilot.setpoint.position_ned_m[0] == 3.0
        # Within the restart margin (1 s) of the newest it is reordering: dropped.
        send(1200, 1, 1, MavFrame.LOCAL_NED, MASK_POSITION_YAW, -8.0, 0, -5, 0, 0, 0, 0, 0, 0, 0, 0)
        # A sender that restarted (its clock more than the margin behind) is taken afresh.
        send(500, 1, 1, MavFrame.LOCAL_NED, MASK_POSITION_YAW, 4.0, 0, -5, 0, 0, 0, 0, 0, 0, 0, 0)
        send(30000, 1, 1, MavFrame.LOCAL_NED, MASK_POSITION_YAW, 5.0, 0, -5, 0, 0, 0, 0, 0, 0, 0, 0)
        send(15000, 1, 1, MavFrame.LOCAL_NED, MASK_POSITION_YAW, 6.0, 0, -5, 0, 0, 0, 0, 0, 0, 0, 0)
        deadline = time.monotonic() + 5.0
        while time.monotonic() < deadline and sim.autopilot.setpoint.position_ned_m[0] != 6.0:
            time.sleep(0.01)
        assert sim.autopilot.setpoint.position_ned_m[0] == 6.0
        assert sim.autopilot.counters["stale_setpoints"] == 2  # the 1980 and the 1200
        assert sim.autopilot.counters["setpoint_streams_restarted"] == 2  # 500, 15000


@pytest.mark.timeout(30)
def test_one_leftover_setpoint_stamped_later_does_not_lock_the_next_stream_out() -> None:
    """A stray setpoint stamped 9 s from the ground station's own ids (a previous run, a
    script), then a fresh stream whose clock starts near 0: OFFBOARD is granted and the
    new stream is flown (it was refused as 'no setpoint stream' for every stamp < 9 s)."""
    with sitl_thread(clock_factor=SPEED) as (sim, gcs):
        send = gcs.mav.set_position_target_local_ned_send
        send(9000, 1, 1, MavFrame.LOCAL_NED, MASK_POSITION_YAW, 0.0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0)
        end = time.monotonic() + 1.5 / SPEED
        stamp = 100
        while time.monotonic() < end:
            send(stamp, 1, 1, MavFrame.LOCAL_NED, MASK_POSITION_YAW, 0.0, 0, 0, 0, 0, 0, 0, 0, 0,
                 0, 0)
            stamp += 50
            time.sleep(0.05 / SPEED)
        assert set_mode(gcs, Px4Mode.OFFBOARD) == MavResult.ACCEPTED  # OFFBOARD
        assert sim.autopilot.counters["stale_setpoints"] == 0
