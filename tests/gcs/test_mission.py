import itertools
import math
import threading

import numpy as np
import pytest
from pymavlink import mavutil

from gcs.clock import Clock
from gcs.link import Link, LinkConfig
from gcs.mission import (
    GeoOrigin,
    MissionClient,
    compare_missions,
    plan_to_mission,
)
from mavio.protocol import (
    MavAutopilot,
    MavCmd,
    MavComponent,
    MavFrame,
    MavMissionResult,
    MavMissionType,
    MavModeFlag,
    MavState,
    MavType,
    Px4Mode,
)
from mavio.relay import FaultRelay, Faults
from mintraj.ports import free_udp_port
from planner import lgl
from planner.plan import Plan, Segment
from tests.gcs.rig import SitlProcess

pytestmark = pytest.mark.realtime

ORIGIN = GeoOrigin(47.397742, 8.545594, (0.0, 0.0, 0.0))  # PX4 SITL's default home


def _l_shaped_plan():
    """A plan with one 90 degree turn: 20 m north then 10 m east, 5 m up, 20 s."""
    tau = lgl.nodes(12)
    t = (tau + 1) * 10.0
    s = (t / 20.0) ** 2 * (3 - 2 * t / 20.0)  # smoothstep 0..1
    north = np.clip(s * 30.0, 0, 20.0)
    east = np.clip(s * 30.0 - 20.0, 0, 10.0)
    states = np.column_stack([north, east, np.full_like(t, -5.0)])
    return Plan("point-mass", ("px", "py", "pz"), (), (Segment(tau, t, states,
                                                              np.zeros((13, 0))),),
                solver={"success": True})


def test_geo_mapping_round_trips_to_a_millimetre():
    for p in [(0.0, 0.0, -5.0), (50.0, -20.0, -10.0), (-300.0, 400.0, 0.0)]:
        lat, lon, alt = ORIGIN.to_global(*p)
        back = ORIGIN.to_local(lat, lon, alt)
        assert np.allclose(back, p, atol=0.02)  # 1e-7 deg is ~1 cm
    lat, lon, alt = ORIGIN.to_global(111.32, 0.0, -5.0)
    assert abs(lat * 1e-7 - ORIGIN.latitude_deg - 0.001) < 2e-6  # ~111.3 m per 0.001 deg
    assert alt == 5.0


def test_straight_plan_becomes_two_waypoints_with_the_mean_speed(paper2_line):
    items = plan_to_mission(paper2_line, ORIGIN)
    assert [i.command for i in items] == [MavCmd.NAV_WAYPOINT, MavCmd.DO_CHANGE_SPEED,
                                          MavCmd.NAV_WAYPOINT]
    assert [i.seq for i in items] == [0, 1, 2]
    assert items[1].param2 == pytest.approx(50.0 / paper2_line.tf_s, abs=1e-3)
    end = ORIGIN.to_local(items[2].x, items[2].y, items[2].z)
    assert np.allclose(end, (50.0, 0.0, -5.0), atol=0.02)


def test_downsampled_path_stays_within_tolerance_of_the_plan():
    plan = _l_shaped_plan()
    items = plan_to_mission(plan, ORIGIN, tolerance_m=0.2)
    wps = [ORIGIN.to_local(i.x, i.y, i.z) for i in items if i.command == MavCmd.NAV_WAYPOINT]
    assert 3 <= len(wps) < 40
    wps = np.array(wps)
    dense = plan.position_ned_m(np.linspace(0, plan.tf_s, 2000))
    # distance of every plan point to the waypoint polyline
    worst = 0.0
    for p in dense:
        d = min(_seg_dist(p, a, b) for a, b in itertools.pairwise(wps))
        worst = max(worst, d)
    assert worst <= 0.2 + 0.02


def _seg_dist(p, a, b):
    ab = b - a
    s = np.clip((p - a) @ ab / max(ab @ ab, 1e-12), 0, 1)
    return float(np.linalg.norm(p - a - s * ab))


def test_ardupilot_missions_lead_with_home():
    items = plan_to_mission(_l_shaped_plan(), ORIGIN, autopilot="ardupilot")
    assert items[0].seq == 0 and items[0].frame == MavFrame.GLOBAL and items[0].z == 0.0


def test_compare_names_every_difference():
    items = plan_to_mission(_l_shaped_plan(), ORIGIN)
    import dataclasses
    changed = [dataclasses.replace(items[1], param2=items[1].param2 + 1.0), *items[2:]]
    problems = compare_missions(items, [items[0], *changed])
    assert problems == [f"item 1: param2 sent {items[1].param2}, read back "
                        f"{items[1].param2 + 1.0}"]
    assert compare_missions(items, items[:-1])[0].startswith("mission has")
    assert compare_missions(items, list(items)) == []
    nan_item = dataclasses.replace(items[0], param4=math.nan)
    assert compare_missions([nan_item], [nan_item]) == []


@pytest.mark.timeout(120)
def test_mission_upload_through_ten_percent_loss_completes_and_reads_back_equal():
    plan = _l_shaped_plan()
    gcs_port = free_udp_port()
    faults = Faults(loss=0.10)
    with FaultRelay(("127.0.0.1", gcs_port), to_target=faults, to_source=faults,
                    seed=4) as relay, SitlProcess(relay.port, clock_factor=2.0):
        with Link(LinkConfig(f"udpin://127.0.0.1:{gcs_port}", clock=Clock(2.0))) as link:
            link.wait_vehicle(10.0)
            home = link.wait_message(["HOME_POSITION", "GLOBAL_POSITION_INT"], "home", 10.0)
            lat = getattr(home, "latitude", getattr(home, "lat", 0))
            lon = getattr(home, "longitude", getattr(home, "lon", 0))
            items = plan_to_mission(plan, GeoOrigin(lat * 1e-7, lon * 1e-7), tolerance_m=0.1)
            client = MissionClient(link, item_timeout_s=0.5, retries=8)
            client.clear()
            stats = client.upload(items)
            read = client.download()
        dropped = relay.stats.to_target.dropped + relay.stats.to_source.dropped
    assert len(items) >= 8
    assert compare_missions(items, read) == []
    assert dropped > 0, "the relay dropped nothing: the test did not test loss"
    print(f"mission of {len(items)} items through 10 % loss: {stats.resends} re-sends, "
          f"{dropped} datagrams dropped, {stats.duration_s:.2f} s vehicle time")


@pytest.mark.timeout(30)
def test_an_ack_before_the_last_item_is_not_taken_for_the_end_of_the_upload():
    # A stale MISSION_ACK (a clear's or an earlier transfer's, late on a jittery link)
    # arriving mid-transfer must not end the upload: only the one after the last item
    # does. The vehicle here is a pymavlink script on a real UDP socket, so that the
    # stale ACK comes exactly between item 0 and the request for item 1.
    gcs_port = free_udp_port()
    items = plan_to_mission(_l_shaped_plan(), ORIGIN, tolerance_m=0.1)[:3]
    got: list[int] = []
    with Link(LinkConfig(f"udpin://127.0.0.1:{gcs_port}")) as link:
        vehicle = mavutil.mavlink_connection(f"udpout:127.0.0.1:{gcs_port}",
                                             source_system=1,
                                             source_component=MavComponent.AUTOPILOT1)
        stop = threading.Event()

        def fly() -> None:
            while not stop.is_set():
                vehicle.mav.heartbeat_send(MavType.QUADROTOR, MavAutopilot.PX4,
                                           MavModeFlag.CUSTOM_MODE_ENABLED, Px4Mode.POSCTL,
                                           MavState.STANDBY)
                msg = vehicle.recv_match(type=["MISSION_COUNT", "MISSION_ITEM_INT"],
                                         blocking=True, timeout=0.2)
                if msg is None:
                    continue
                if msg.get_type() == "MISSION_COUNT":
                    vehicle.mav.mission_request_int_send(255, 0, 0, MavMissionType.MISSION)
                    continue
                if msg.seq in got:
                    continue
                got.append(msg.seq)
                if msg.seq == 0:  # the stale ACK
                    vehicle.mav.mission_ack_send(255, 0, MavMissionResult.ACCEPTED,
                                                 MavMissionType.MISSION)
                if msg.seq + 1 < len(items):
                    vehicle.mav.mission_request_int_send(255, 0, msg.seq + 1,
                                                         MavMissionType.MISSION)
                else:
                    vehicle.mav.mission_ack_send(255, 0, MavMissionResult.ACCEPTED,
                                                 MavMissionType.MISSION)

        thread = threading.Thread(target=fly, daemon=True)
        thread.start()
        try:
            link.wait_vehicle(5.0)
            stats = MissionClient(link, item_timeout_s=1.0, retries=3).upload(items)
        finally:
            stop.set()
            thread.join(2.0)
            vehicle.close()
    assert got == [0, 1, 2], f"the upload ended after items {got}"
    assert stats.items == 3
