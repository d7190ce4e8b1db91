"""A pymavlink script uploads a 3-waypoint mission, starts it, and sees every item reached."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mavio.protocol import (
    MavCmd,
    MavFrame,
    MavMissionResult,
    MavMissionType,
    MavResult,
    Px4Mode,
)
from sitl.guidance import ned_to_global
from tests.sitl.helpers import command, heartbeat_mode, sitl_thread, wait_for

pytestmark = pytest.mark.realtime

BOGUS_FRAME_NUMBER = 99  # no MAV_FRAME has this number
WAYPOINTS_NED = [(0.0, 0.0, -4.0), (8.0, 0.0, -4.0), (8.0, 6.0, -6.0)]


@pytest.mark.timeout(60)
def test_pymavlink_mission_of_three_waypoints_reaches_each_and_ends_at_the_last() -> None:
    with sitl_thread(clock_factor=8.0) as (sim, gcs):
        c = sim.autopilot.config
        gcs.mav.mission_count_send(1, 1, len(WAYPOINTS_NED), MavMissionType.MISSION)
        for _ in WAYPOINTS_NED:
            req = wait_for(gcs, "MISSION_REQUEST_INT", 5.0)
            n, e, d = WAYPOINTS_NED[req.seq]
            lat, lon, _ = ned_to_global(n, e, d, c.home_lat_deg, c.home_lon_deg, c.home_alt_m)
            gcs.mav.mission_item_int_send(1, 1, req.seq, MavFrame.GLOBAL_RELATIVE_ALT_INT,
                                          MavCmd.NAV_WAYPOINT, 0, 1, 0.0, 0.3, 0.0, math.nan,
                                          round(lat * 1e7), round(lon * 1e7), -d,
                                          MavMissionType.MISSION)
        ack = wait_for(gcs, "MISSION_ACK", 5.0)
        assert ack.type == MavMissionResult.ACCEPTED, f"mission refused: {ack.type}"
        assert command(gcs, MavCmd.COMPONENT_ARM_DISARM, 1.0) == MavResult.ACCEPTED
        assert command(gcs, MavCmd.MISSION_START, 0.0, 2.0) == MavResult.ACCEPTED
        heartbeat_mode(gcs, 5.0, lambda m: m.custom_mode == Px4Mode.MISSION)
        reached = [wait_for(gcs, "MISSION_ITEM_REACHED", 60.0).seq for _ in WAYPOINTS_NED]
        assert reached == [0, 1, 2]
        pos = wait_for(gcs, "LOCAL_POSITION_NED", 5.0)
        error = np.linalg.norm(np.array([pos.x, pos.y, pos.z]) - WAYPOINTS_NED[-1])
        assert error < 0.3, f"ended {error:.2f} m from the last waypoint"
        # The vehicle downloads the same mission back.
        gcs.mav.mission_request_list_send(1, 1, MavMissionType.MISSION)
        assert wait_for(gcs, "MISSION_COUNT", 5.0).count == 3


@pytest.mark.timeout(30)
def test_mission_upload_with_a_bad_frame_is_refused_and_the_old_mission_kept() -> None:
    with sitl_thread(clock_factor=2.0) as (sim, gcs):
        gcs.mav.mission_count_send(1, 1, 1, MavMissionType.MISSION)
        req = wait_for(gcs, "MISSION_REQUEST_INT", 5.0)
        gcs.mav.mission_item_int_send(1, 1, req.seq, BOGUS_FRAME_NUMBER, MavCmd.NAV_WAYPOINT, 0, 1,
                                      0, 0, 0, 0, 0, 0, 5.0, MavMissionType.MISSION)
        ack = wait_for(gcs, "MISSION_ACK", 5.0)
        assert ack.type == MavMissionResult.UNSUPPORTED_FRAME
        assert sim.autopilot.mission.items == []
        assert command(gcs, MavCmd.MISSION_START) == MavResult.DENIED  # nothing to start: denied


@pytest.mark.timeout(30)
def test_the_last_item_sent_again_after_the_ack_is_acknowledged_again() -> None:
    # The final MISSION_ACK lost on the way: the ground station sends its last item
    # again, and only a second ACK lets its upload end (what PX4 does).
    with sitl_thread(clock_factor=2.0) as (sim, gcs):
        c = sim.autopilot.config
        lat, lon, _ = ned_to_global(3.0, 0.0, -4.0, c.home_lat_deg, c.home_lon_deg,
                                    c.home_alt_m)

        def send_item(seq: int) -> None:
            gcs.mav.mission_item_int_send(1, 1, seq, MavFrame.GLOBAL_RELATIVE_ALT_INT,
                                          MavCmd.NAV_WAYPOINT, 0, 1, 0.0, 0.3, 0.0, math.nan,
                                          round(lat * 1e7), round(lon * 1e7), 4.0,
                                          MavMissionType.MISSION)

        gcs.mav.mission_count_send(1, 1, 2, MavMissionType.MISSION)
        for _ in range(2):
            send_item(wait_for(gcs, "MISSION_REQUEST_INT", 5.0).seq)
        assert wait_for(gcs, "MISSION_ACK", 5.0).type == MavMissionResult.ACCEPTED
        send_item(1)
        again = wait_for(gcs, "MISSION_ACK", 5.0)
        assert again.type == MavMissionResult.ACCEPTED, f"the repeated item got {again.type}"
        assert len(sim.autopilot.mission.items) == 2
        send_item(0)  # not the last item: no transfer, so nothing is acknowledged
        with pytest.raises(AssertionError):
            wait_for(gcs, "MISSION_ACK", 1.0)
