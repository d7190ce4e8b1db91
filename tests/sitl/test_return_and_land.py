"""Return to launch, and the offboard-loss action set by COM_OBL_RC_ACT."""

from __future__ import annotations

import math

import pytest

from mavio.protocol import (
    MASK_POSITION_YAW,
    MavCmd,
    MavFrame,
    MavModeFlag,
    MavParamType,
    MavResult,
    Px4Mode,
)
from tests.sitl.helpers import (
    command,
    heartbeat_mode,
    set_mode,
    sitl_thread,
    stream_for,
    wait_for,
)

pytestmark = pytest.mark.realtime

SPEED = 8.0


def _fly_out(gcs, target) -> None:  # type: ignore[no-untyped-def]
    def send() -> None:
        gcs.mav.set_position_target_local_ned_send(0, 1, 1, MavFrame.LOCAL_NED, MASK_POSITION_YAW,
                                                   *target,
                                                   0, 0, 0, 0, 0, 0, 0.0, 0.0)
    send()
    assert command(gcs, MavCmd.COMPONENT_ARM_DISARM, 1.0) == MavResult.ACCEPTED
    assert set_mode(gcs, Px4Mode.OFFBOARD) == MavResult.ACCEPTED
    stream_for(gcs, 8.0, send, SPEED)
    here = wait_for(gcs, "LOCAL_POSITION_NED", 5.0)
    assert math.dist((here.x, here.y, here.z), target) < 0.5


@pytest.mark.timeout(90)
def test_return_to_launch_climbs_flies_home_lands_and_disarms() -> None:
    with sitl_thread(clock_factor=SPEED) as (_sim, gcs):
        _fly_out(gcs, (8.0, -6.0, -4.0))
        assert command(gcs, MavCmd.NAV_RETURN_TO_LAUNCH) == MavResult.ACCEPTED
        heartbeat_mode(gcs, 5.0, lambda m: m.custom_mode == Px4Mode.RTL)
        # Climbs to RTL_RETURN_ALT (10 m) first, then home, then down.
        wait_for(gcs, "LOCAL_POSITION_NED", 30.0, lambda m: m.z < -9.5)
        # disarmed after landing
        heartbeat_mode(gcs, 60.0, lambda m: not m.base_mode & MavModeFlag.SAFETY_ARMED)
        home = wait_for(gcs, "LOCAL_POSITION_NED", 5.0)
        assert math.hypot(home.x, home.y) < 0.5 and abs(home.z) < 0.05


@pytest.mark.timeout(90)
def test_offboard_loss_action_land_when_com_obl_rc_act_is_4() -> None:
    with sitl_thread(clock_factor=SPEED) as (sim, gcs):
        gcs.mav.param_set_send(1, 1, b"COM_OBL_RC_ACT", _bytewise(4), MavParamType.INT32)
        wait_for(gcs, "PARAM_VALUE", 5.0, lambda m: m.param_id == "COM_OBL_RC_ACT")
        assert sim.autopilot.params["COM_OBL_RC_ACT"] == 4
        _fly_out(gcs, (2.0, 2.0, -3.0))
        heartbeat_mode(gcs, 10.0, lambda m: m.custom_mode == Px4Mode.LAND)
        wait_for(gcs, "STATUSTEXT", 10.0, lambda m: "Landing detected" in m.text)


def _bytewise(value: int) -> float:
    import struct

    return float(struct.unpack("<f", struct.pack("<i", value))[0])
