"""Anything on the wire: the vehicle keeps its heartbeat, takes no non-finite setpoint,
and flies afterwards. 12,000 bad datagrams over a real UDP socket."""

from __future__ import annotations

import math
import socket
import time

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from mavio.protocol import (
    MASK_POSITION_YAW,
    MavCmd,
    MavComponent,
    MavFrame,
    MavMissionType,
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
    wait_for,
)

pytestmark = pytest.mark.realtime

BAD_FLOATS = (math.nan, math.inf, -math.inf, 1e30, -1e30, 3.4e38, 0.0, -0.0)


def _bad_float(rng: np.random.Generator) -> float:
    if rng.random() < 0.5:
        return float(BAD_FLOATS[rng.integers(len(BAD_FLOATS))])
    return float(rng.normal(0, 1e4))


def _valid_but_absurd(mav: mavlink.MAVLink, rng: np.random.Generator) -> bytes:
    kind = rng.integers(9)
    f = lambda: _bad_float(rng)  # noqa: E731
    target = int(rng.choice([0, 1, 7, 255]))
    if kind == 0:
        msg = mav.set_position_target_local_ned_encode(
            int(rng.integers(0, 2**32)), target, int(rng.choice([0, 1, 2])),
            int(rng.integers(0, 20)), int(rng.integers(0, 2**16)), f(), f(), f(), f(), f(), f(),
            f(), f(), f(), f(), f())
    elif kind == 1:
        cmd = int(rng.choice([16, 20, 21, 22, 176, 178, 179, 192, 300, 400, 410, 511, 512,
                              520, 31010, 0, 65535]))
        msg = mav.command_long_encode(target, int(rng.choice([0, 1, 2])), cmd,
                                      int(rng.integers(256)), f(), f(), f(), f(), f(), f(), f())
    elif kind == 2:
        msg = mav.command_int_encode(target, 1, int(rng.integers(0, 20)),
                                     int(rng.choice([192, 176, 179, 22])), 0, 0, f(), f(), f(),
                                     f(), int(rng.integers(-2**31, 2**31)),
                                     int(rng.integers(-2**31, 2**31)), f())
    elif kind == 3:
        msg = mav.param_set_encode(target, 1, bytes(rng.integers(0, 256, 16, dtype=np.uint8))
                                   if rng.random() < 0.5 else b"COM_OF_LOSS_T", f(),
                                   int(rng.integers(0, 12)))
    elif kind == 4:
        msg = mav.mission_count_encode(target, 1, int(rng.integers(0, 65536)),
                                       int(rng.integers(0, 256)))
    elif kind == 5:
        msg = mav.mission_item_int_encode(target, 1, int(rng.integers(0, 65536)),
                                          int(rng.integers(0, 256)), int(rng.integers(0, 65536)),
                                          0, 1, f(), f(), f(), f(),
                                          int(rng.integers(-2**31, 2**31)),
                                          int(rng.integers(-2**31, 2**31)), f(),
                                          MavMissionType.MISSION)
    elif kind == 6:
        msg = mav.param_request_read_encode(target, 1, b"\xff" * 16, int(rng.integers(-5, 40)))
    elif kind == 7:
        msg = mav.file_transfer_protocol_encode(0, target, 1, bytes(rng.integers(
            0, 256, 251, dtype=np.uint8)))
    else:
        msg = mav.timesync_encode(int(rng.integers(-2**63, 2**63)),
                                  int(rng.integers(-2**63, 2**63)))
    return bytes(msg.pack(mav))


def bad_datagrams(count: int, seed: int = 7) -> list[bytes]:
    rng = np.random.default_rng(seed)
    mav = mavlink.MAVLink(None, srcSystem=255, srcComponent=MavComponent.MISSIONPLANNER)
    out = []
    for i in range(count):
        kind = i % 5
        if kind == 0:  # random bytes, sometimes starting like a MAVLink frame
            data = bytes(rng.integers(0, 256, int(rng.integers(0, 300)), dtype=np.uint8))
            if rng.random() < 0.5 and data:
                data = bytes([0xFD]) + data[1:]
        else:
            frame = _valid_but_absurd(mav, rng)
            if kind == 1:  # truncated
                data = frame[: int(rng.integers(0, len(frame)))]
            elif kind == 2:  # corrupted bytes
                arr = bytearray(frame)
                for _ in range(int(rng.integers(1, 4))):
                    arr[int(rng.integers(len(arr)))] ^= int(rng.integers(1, 256))
                data = bytes(arr)
            elif kind == 3:  # several frames glued together, one of them cut
                data = frame + _valid_but_absurd(mav, rng)[:5] + frame
            else:  # a valid frame with absurd fields or a wrong target
                data = frame
        out.append(data)
    return out


@pytest.mark.timeout(120)
def test_12000_bad_datagrams_then_the_vehicle_still_flies() -> None:
    datagrams = bad_datagrams(12_000)
    with sitl_thread(clock_factor=4.0) as (sim, gcs):
        fuzzer = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        fuzzer.bind(("127.0.0.1", 0))
        t0_ms = latest(gcs, "ATTITUDE").time_boot_ms
        heartbeats = 0
        try:
            for start in range(0, len(datagrams), 100):
                for data in datagrams[start:start + 100]:
                    fuzzer.sendto(data, ("127.0.0.1", sim.port))
                while (m := gcs.recv_match(type="HEARTBEAT", blocking=False)) is not None:
                    heartbeats += m.get_srcComponent() == 1
                time.sleep(0.01)
            deadline = time.monotonic() + 10.0
            while sim.autopilot.counters["datagrams"] < len(datagrams) and \
                    time.monotonic() < deadline:
                time.sleep(0.05)
        finally:
            fuzzer.close()
        assert sim.error is None
        counters = dict(sim.autopilot.counters)
        assert counters["datagrams"] >= 10_000, counters
        assert counters["handler_errors"] == 0, counters
        t1_ms = latest(gcs, "ATTITUDE").time_boot_ms
        while (m := gcs.recv_match(type="HEARTBEAT", blocking=False)) is not None:
            heartbeats += m.get_srcComponent() == 1
        elapsed_s = (t1_ms - t0_ms) / 1000.0
        assert heartbeats >= math.floor(elapsed_s) - 1, (heartbeats, elapsed_s)
        assert np.all(np.isfinite(sim.vehicle.state)) and np.all(np.isfinite(sim.vehicle.ref))
        assert sim.vehicle.nonfinite_steps == 0
        sp = sim.autopilot.setpoint
        if sp is not None:
            for part in (sp.position_ned_m, sp.velocity_ned_m_s, sp.accel_ned_m_s2):
                assert part is None or np.all(np.isfinite(part))

        # Now fly it: whatever the fuzz did, get it back to a known state first.
        command(gcs, MavCmd.COMPONENT_ARM_DISARM, 0.0, 21196.0)  # force disarm
        for name, value in (("COM_OF_LOSS_T", 1.0), ("MIS_TAKEOFF_ALT", 3.0)):
            gcs.mav.param_set_send(1, 1, name.encode(), value, MavParamType.REAL32)
            wait_for(gcs, "PARAM_VALUE", 5.0, lambda m, n=name: m.param_id == n)
        wait_for(gcs, "LOCAL_POSITION_NED", 30.0, lambda m: m.z > -0.05)
        assert set_mode(gcs, Px4Mode.HOLD) == MavResult.ACCEPTED
        assert command(gcs, MavCmd.COMPONENT_ARM_DISARM, 1.0) == MavResult.ACCEPTED
        assert command(gcs, MavCmd.NAV_TAKEOFF, *([math.nan] * 7)) == MavResult.ACCEPTED
        wait_for(gcs, "LOCAL_POSITION_NED", 30.0, lambda m: m.z < -2.8)
        for _ in range(5):
            gcs.mav.set_position_target_local_ned_send(0, 1, 1, MavFrame.LOCAL_NED,
                                                       MASK_POSITION_YAW, 3.0,
                                                       -2.0, -4.0, 0, 0, 0, 0, 0, 0, 0, 0)
        assert set_mode(gcs, Px4Mode.OFFBOARD) == MavResult.ACCEPTED
        heartbeat_mode(gcs, 5.0, lambda m: m.custom_mode == Px4Mode.OFFBOARD)
        end = time.monotonic() + 30.0
        arrived = False
        while time.monotonic() < end and not arrived:
            gcs.mav.set_position_target_local_ned_send(0, 1, 1, MavFrame.LOCAL_NED,
                                                       MASK_POSITION_YAW, 3.0,
                                                       -2.0, -4.0, 0, 0, 0, 0, 0, 0, 0, 0)
            m = latest(gcs, "LOCAL_POSITION_NED")
            arrived = math.dist((m.x, m.y, m.z), (3.0, -2.0, -4.0)) < 0.2
            time.sleep(0.02)
        assert arrived, "the vehicle did not fly to (3, -2, -4) after the fuzz"


@pytest.mark.timeout(120)
def test_a_flood_from_2000_source_ports_keeps_the_peer_list_bounded_and_the_clock() -> None:
    """One datagram from each of 2000 source ports in about a second: the vehicle keeps at
    most MAX_PEERS addresses to send to (it would otherwise have sent every telemetry
    message to all 2000 for 10 s, and its clock slipped), its heartbeat reaches the
    ground station on time, and it flies afterwards."""
    from sitl.link import MAX_PEERS

    with sitl_thread(clock_factor=1.0) as (sim, gcs):
        t0_ms = latest(gcs, "ATTITUDE").time_boot_ms
        beats: list[float] = []
        for _batch in range(10):
            socks = []
            for _ in range(200):
                s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                s.bind(("127.0.0.1", 0))
                s.sendto(b"\xfd\x09junk", ("127.0.0.1", sim.port))
                socks.append(s)
            while (m := gcs.recv_match(type="HEARTBEAT", blocking=False)) is not None:
                beats.append(time.monotonic())
            time.sleep(0.1)
            for s in socks:
                s.close()
            assert len(sim.link.peers) <= MAX_PEERS
        end = time.monotonic() + 3.0
        while time.monotonic() < end:
            m = gcs.recv_match(type="HEARTBEAT", blocking=True, timeout=0.1)
            if m is not None:
                beats.append(time.monotonic())
        assert sim.error is None
        assert sim.link.peers_forgotten >= 1900, sim.link.peers_forgotten
        assert sim.link.datagrams_in >= 1900
        assert sim.stats["max_lag_s"] < 0.1, sim.stats
        gaps = np.diff(beats)
        assert gaps.size >= 3 and gaps.max() < 1.5, gaps
        t1_ms = latest(gcs, "ATTITUDE").time_boot_ms
        assert t1_ms > t0_ms
        for _ in range(5):
            gcs.mav.set_position_target_local_ned_send(0, 1, 1, MavFrame.LOCAL_NED,
                                                       MASK_POSITION_YAW, 0, 0, 0,
                                                       0, 0, 0, 0, 0, 0, 0, 0)
        # OFFBOARD: it still takes commands
        assert set_mode(gcs, Px4Mode.OFFBOARD) == MavResult.ACCEPTED
