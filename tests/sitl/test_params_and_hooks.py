"""Parameter protocol (list, read, set, refusals) and the --test-hooks teleport."""

from __future__ import annotations

import math
import struct

import numpy as np
import pytest

from mavio.protocol import (
    MASK_POSITION_YAW,
    MavCmd,
    MavFrame,
    MavParamType,
    MavResult,
    Px4Mode,
    message_id,
)
from tests.sitl.helpers import command, latest, set_mode, sitl_thread, wait_for

pytestmark = pytest.mark.realtime

NO_SUCH_COMMAND = 42424  # not a command of the MAVLink dialects


@pytest.mark.timeout(30)
def test_parameter_list_read_set_and_refusals() -> None:
    with sitl_thread(clock_factor=2.0) as (sim, gcs):
        gcs.mav.param_request_list_send(1, 1)
        first = wait_for(gcs, "PARAM_VALUE", 5.0)
        names = {first.param_id}
        for _ in range(first.param_count - 1):
            names.add(wait_for(gcs, "PARAM_VALUE", 5.0).param_id)
        assert {"COM_OF_LOSS_T", "COM_OBL_RC_ACT", "MIS_TAKEOFF_ALT"} <= names
        assert len(names) == first.param_count == len(sim.autopilot.params)
        gcs.mav.param_set_send(1, 1, b"COM_OF_LOSS_T", 0.5, MavParamType.REAL32)
        echo = wait_for(gcs, "PARAM_VALUE", 5.0, lambda m: m.param_id == "COM_OF_LOSS_T")
        assert echo.param_value == 0.5 and sim.autopilot.params["COM_OF_LOSS_T"] == 0.5
        for bad in (math.nan, 1e9, -3.0):
            gcs.mav.param_set_send(1, 1, b"COM_OF_LOSS_T", bad, MavParamType.REAL32)
            echo = wait_for(gcs, "PARAM_VALUE", 5.0, lambda m: m.param_id == "COM_OF_LOSS_T")
            assert echo.param_value == 0.5  # refused: the old value comes back
        # PX4 packs INT32 bytewise into the float (MAVSDK decodes it that way).
        wire = struct.unpack("<f", struct.pack("<i", 4))[0]
        gcs.mav.param_set_send(1, 1, b"COM_OBL_RC_ACT", wire, MavParamType.INT32)
        echo = wait_for(gcs, "PARAM_VALUE", 5.0, lambda m: m.param_id == "COM_OBL_RC_ACT")
        assert struct.unpack("<i", struct.pack("<f", echo.param_value))[0] == 4
        assert sim.autopilot.params["COM_OBL_RC_ACT"] == 4
        gcs.mav.param_request_read_send(1, 1, b"", 0)  # by index
        assert wait_for(gcs, "PARAM_VALUE", 5.0).param_index == 0


@pytest.mark.timeout(30)
def test_out_of_range_parameters_are_refused_with_the_old_value_echoed() -> None:
    """PX4's own ranges: COM_OF_LOSS_T 0 and -0.0 (inside PX4's metadata, but at 0 no
    setpoint is ever recent and OFFBOARD is denied for good), MPC_XY_CRUISE under PX4's
    3 m/s: each refused, the old value echoed, a STATUSTEXT naming the range; and
    OFFBOARD still comes up afterwards."""

    with sitl_thread(clock_factor=2.0) as (sim, gcs):
        gcs.mav.param_set_send(1, 1, b"COM_OF_LOSS_T", 0.0, MavParamType.REAL32)
        text = wait_for(gcs, "STATUSTEXT", 5.0, lambda m: "COM_OF_LOSS_T" in m.text)
        assert "expected 0.01..60, got 0" in text.text
        for name, bad, old in (("COM_OF_LOSS_T", 0.0, 1.0), ("COM_OF_LOSS_T", -0.0, 1.0),
                               ("COM_OF_LOSS_T", 60.5, 1.0), ("MPC_XY_CRUISE", 1.0, 5.0)):
            gcs.mav.param_set_send(1, 1, name.encode(), bad, MavParamType.REAL32)
            echo = wait_for(gcs, "PARAM_VALUE", 5.0, lambda m, n=name: m.param_id == n)
            assert echo.param_value == old, (name, bad)
            assert sim.autopilot.params[name] == old
        for _ in range(10):
            gcs.mav.set_position_target_local_ned_send(0, 1, 1, MavFrame.LOCAL_NED,
                                                       MASK_POSITION_YAW, 0, 0, 0,
                                                       0, 0, 0, 0, 0, 0, 0, 0)
        assert set_mode(gcs, Px4Mode.OFFBOARD) == MavResult.ACCEPTED  # OFFBOARD


@pytest.mark.timeout(30)
@pytest.mark.parametrize("hooks", [True, False])
def test_user_1_teleports_only_with_test_hooks(hooks: bool) -> None:
    with sitl_thread(clock_factor=2.0, test_hooks=hooks) as (_sim, gcs):
        before = latest(gcs, "LOCAL_POSITION_NED")
        result = command(gcs, MavCmd.USER_1, 2.0, -1.0, 0.0)
        assert result == (MavResult.ACCEPTED if hooks else MavResult.UNSUPPORTED)
        after = latest(gcs, "LOCAL_POSITION_NED")
        moved = math.hypot(after.x - before.x, after.y - before.y)
        assert (abs(moved - math.sqrt(5.0)) < 0.05) if hooks else moved < 0.01


@pytest.mark.timeout(30)
def test_unknown_commands_are_answered_unsupported_and_wrong_targets_ignored() -> None:
    with sitl_thread(clock_factor=2.0) as (sim, gcs):
        assert command(gcs, NO_SUCH_COMMAND) == MavResult.UNSUPPORTED
        # not us
        gcs.mav.command_long_send(9, 1, MavCmd.COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
        assert gcs.recv_match(type="COMMAND_ACK", blocking=True, timeout=1.0) is None
        assert not sim.autopilot.armed


@pytest.mark.timeout(30)
def test_timesync_is_answered_and_message_intervals_are_honoured() -> None:
    with sitl_thread(clock_factor=2.0) as (sim, gcs):
        gcs.mav.timesync_send(0, 123456789)
        reply = wait_for(gcs, "TIMESYNC", 5.0, lambda m: m.ts1 == 123456789)
        assert reply.tc1 > 0 and abs(reply.tc1 / 1e9 - sim.vehicle.time_s) < 1.0
        # ATTITUDE from 50 Hz down to 5 Hz (interval 200 ms), counted on the vehicle clock.
        assert command(gcs, MavCmd.SET_MESSAGE_INTERVAL, 30, 200_000) == MavResult.ACCEPTED
        first = latest(gcs, "ATTITUDE")
        stamps = [first.time_boot_ms]
        while stamps[-1] - stamps[0] < 2000:
            stamps.append(wait_for(gcs, "ATTITUDE", 5.0).time_boot_ms)
        gaps = np.diff(stamps[1:])
        assert np.all(np.abs(gaps - 200) <= 20), gaps
        assert command(gcs, MavCmd.REQUEST_MESSAGE,
                       message_id("AUTOPILOT_VERSION")) == MavResult.ACCEPTED
        version = wait_for(gcs, "AUTOPILOT_VERSION", 5.0)
        assert version.capabilities & 8192 and version.capabilities & 16  # MAVLink 2, bytewise
