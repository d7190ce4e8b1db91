"""The ArduCopter face: its modes on the wire, GUIDED instead of OFFBOARD, GUID_TIMEOUT."""

from __future__ import annotations

import math

import pytest

from mavio.protocol import (
    CopterMode,
    MavAutopilot,
    MavCmd,
    MavFrame,
    MavModeFlag,
    MavParamType,
    MavResult,
    MavType,
)
from tests.sitl.helpers import (
    command,
    heartbeat_mode,
    latest,
    set_mode,
    sitl_thread,
    stream_for,
    vehicle_ms,
    wait_for,
)

pytestmark = pytest.mark.realtime

SPEED = 4.0


@pytest.mark.timeout(90)
def test_ardupilot_guided_takeoff_velocity_stream_timeout_and_land() -> None:
    with sitl_thread(clock_factor=SPEED, autopilot="ardupilot") as (sim, gcs):
        hb = heartbeat_mode(gcs, 5.0, lambda m: True)
        assert hb.autopilot == MavAutopilot.ARDUPILOTMEGA and hb.type == MavType.QUADROTOR
        assert command(gcs, MavCmd.NAV_TAKEOFF, 0, 0, 0, math.nan, math.nan, math.nan,
                       3.0) == MavResult.DENIED  # not GUIDED
        assert set_mode(gcs, CopterMode.GUIDED, ardupilot=True) == MavResult.ACCEPTED
        heartbeat_mode(gcs, 5.0, lambda m: m.custom_mode == CopterMode.GUIDED)
        assert command(gcs, MavCmd.COMPONENT_ARM_DISARM, 1.0) == MavResult.ACCEPTED
        assert command(gcs, MavCmd.NAV_TAKEOFF, 0, 0, 0, math.nan, math.nan, math.nan,
                       3.0) == MavResult.ACCEPTED
        wait_for(gcs, "LOCAL_POSITION_NED", 30.0, lambda m: m.z < -2.8)
        # A velocity stream north, then silence: after GUID_TIMEOUT the vehicle stops.
        mask = 0b0000_1101_1100_0111  # velocity + yaw
        stream_for(gcs, 2.0, lambda: gcs.mav.set_position_target_local_ned_send(
            0, 1, 1, MavFrame.LOCAL_NED, mask, 0, 0, 0, 1.5, 0, 0, 0, 0, 0, 0.0, 0.0), SPEED)
        moving = latest(gcs, "LOCAL_POSITION_NED")
        assert moving.vx > 1.0
        timeout_s = sim.autopilot.params["GUID_TIMEOUT"]
        text = wait_for(gcs, "STATUSTEXT", 2 * timeout_s, lambda m: "timed out" in m.text)
        assert "GUIDED" in text.text
        t_ms = vehicle_ms(gcs)
        stopped = wait_for(gcs, "LOCAL_POSITION_NED", 20.0,
                           lambda m: m.time_boot_ms >= t_ms + 3000)
        assert math.hypot(stopped.vx, stopped.vy) < 0.2
        heartbeat_mode(gcs, 3.0, lambda m: m.custom_mode == CopterMode.GUIDED)  # still GUIDED
        assert set_mode(gcs, CopterMode.LAND, ardupilot=True) == MavResult.ACCEPTED
        heartbeat_mode(gcs, 30.0, lambda m: m.custom_mode == CopterMode.LAND
                       and not m.base_mode & MavModeFlag.SAFETY_ARMED)


@pytest.mark.timeout(30)
def test_ardupilot_parameters_are_arducopter_names_and_c_cast_integers() -> None:
    with sitl_thread(clock_factor=2.0, autopilot="ardupilot") as (_sim, gcs):
        gcs.mav.param_request_read_send(1, 1, b"SYSID_THISMAV", -1)
        p = wait_for(gcs, "PARAM_VALUE", 5.0, lambda m: m.param_id == "SYSID_THISMAV")
        assert p.param_value == 1.0 and p.param_type == MavParamType.INT32  # cast to float
        gcs.mav.param_request_read_send(1, 1, b"GUID_TIMEOUT", -1)
        assert wait_for(gcs, "PARAM_VALUE", 5.0,
                        lambda m: m.param_id == "GUID_TIMEOUT").param_value == 3.0
