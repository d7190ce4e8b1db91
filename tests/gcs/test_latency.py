"""The link-delay probe (gcs.latency) against the real SITL, through a real delaying relay."""

from __future__ import annotations

import time

import pytest

from gcs.clock import Clock
from gcs.latency import LatencyProbe
from gcs.link import Link, LinkConfig
from mavio.relay import FaultRelay, Faults
from tests.gcs.conftest import Peer
from tests.gcs.rig import SitlProcess, free_udp_port

pytestmark = pytest.mark.timeout(60)


def _probe(link: Link, answers: int, timeout_s: float) -> LatencyProbe:
    with LatencyProbe(link, rate_hz=20.0) as probe:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            est = probe.estimate()
            if est is not None and est.samples >= answers:
                break
            time.sleep(0.05)
    return probe


@pytest.mark.parametrize("speed", [1.0, 4.0])
def test_the_probe_reads_a_relays_fixed_delay_in_vehicle_seconds(speed):
    # 30 ms each way in vehicle time: the relay's wall-clock delay is 30 ms / speed, as
    # mintraj.flight_test scales it; the probe runs on the vehicle's clock.
    delay = Faults(delay_s=0.03 / speed)
    port = free_udp_port()
    with FaultRelay(("127.0.0.1", port), to_target=delay, to_source=delay) as relay, \
            SitlProcess(relay.port, speed=speed), \
            Link(LinkConfig(f"udpin://127.0.0.1:{port}", clock=Clock(speed))) as link:
        link.wait_vehicle(10.0)
        est = _probe(link, 20, 10.0).estimate()
    assert est is not None and est.samples >= 20, est
    # Loopback and three Python processes add a little wall time (a delay of 0 reads
    # ~0.5 ms), and the vehicle clock multiplies it by the speed: allow 10 ms of vehicle
    # time or 5 ms of wall time each way, whichever is more. (Seen 2026-12-16, a solve
    # on the other core: 41.9 ms at speed 4, i.e. 3 ms of wall time over the delay.)
    # Read in wall seconds it would be 7.5 ms at speed 4; scaled twice, 120 ms.
    assert 0.029 <= est.one_way_s <= 0.030 + max(0.010, 0.005 * speed), est.describe()
    assert est.round_trip_min_s >= 0.058, est.describe()


def test_a_vehicle_that_never_answers_timesync_gives_no_estimate():
    port = free_udp_port()
    with Link(LinkConfig(f"udpin://127.0.0.1:{port}")) as link:
        peer = Peer(f"udpout://127.0.0.1:{port}")
        peer.heartbeat()
        link.wait_vehicle(2.0)
        probe = _probe(link, 1, 1.0)
        peer.pump(0.2)
        peer.close()
    assert probe.estimate() is None
    assert probe.requests >= 10
    assert len(peer.of("TIMESYNC")) >= 1  # they were sent; nobody answered
