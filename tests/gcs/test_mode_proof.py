"""A mode change is proven by the vehicle's heartbeat, not by its ACK; when the proof does
not come (lost on a lossy link), the ground station commands once more, then gives up.

The far end is a raw pymavlink peer over UDP that ACKs every DO_SET_MODE and heartbeats
at 5 Hz, showing the new mode only from the N-th command on."""

from __future__ import annotations

import threading
import time

import pytest

from gcs.flight_types import FlightConfig
from gcs.link import Link, LinkConfig, LinkTimeout
from gcs.pymavlink_backend import PymavlinkBackend
from gcs.recording import NullLog
from gcs.telemetry import Autopilot
from mavio.protocol import MavCmd, MavModeFlag, MavResult, Px4Mode
from mintraj.ports import free_udp_port
from tests.gcs.conftest import Peer

pytestmark = pytest.mark.realtime


def _vehicle(peer: Peer, show_from: int, stop: threading.Event) -> int:
    commands = 0
    mode = Px4Mode.HOLD
    next_beat = 0.0
    while not stop.is_set():
        now = time.monotonic()
        if now >= next_beat:
            peer.heartbeat(custom_mode=mode,
                           base_mode=MavModeFlag.CUSTOM_MODE_ENABLED | MavModeFlag.SAFETY_ARMED)
            next_beat = now + 0.2
        m = peer.pump(0.02, until=lambda m: m.get_type() == "COMMAND_LONG")
        if m is not None and m.command == MavCmd.DO_SET_MODE:
            commands += 1
            peer.conn.mav.command_ack_send(MavCmd.DO_SET_MODE, MavResult.ACCEPTED)
            if commands >= show_from:
                mode = Px4Mode.OFFBOARD
    return commands


@pytest.mark.timeout(60)
@pytest.mark.parametrize("show_from", [2, 3])
def test_a_mode_whose_heartbeat_proof_does_not_come_is_commanded_once_more(show_from):
    port = free_udp_port()
    stop = threading.Event()
    counted: list[int] = []
    with Link(LinkConfig(f"udpin://127.0.0.1:{port}")) as link:
        peer = Peer(f"udpout://127.0.0.1:{port}")
        th = threading.Thread(target=lambda: counted.append(_vehicle(peer, show_from, stop)))
        th.start()
        try:
            link.wait_vehicle(5.0)
            flight = PymavlinkBackend(FlightConfig(f"udpin://127.0.0.1:{port}",
                                                   mode_timeout_s=1.0), link, NullLog())
            flight.autopilot = Autopilot.PX4
            if show_from == 2:  # the second command brings the proof
                assert flight.set_mode(Px4Mode.OFFBOARD).custom_mode == Px4Mode.OFFBOARD
            else:
                with pytest.raises(LinkTimeout, match="HEARTBEAT showing mode OFFBOARD"):
                    flight.set_mode(Px4Mode.OFFBOARD)
        finally:
            stop.set()
            th.join(5.0)
            peer.close()
    assert counted == [2]  # commanded once more, and no more
