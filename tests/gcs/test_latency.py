"""The link-delay probe (gcs.latency) against the real SITL, through a real delaying relay."""

from __future__ import annotations

import time

import pytest

from gcs.clock import Clock
from gcs.latency import LatencyProbe
from gcs.link import Link, LinkConfig
from mavio.relay import FaultRelay, Faults
from mintraj.ports import free_udp_port
from tests.gcs.conftest import Peer
from tests.gcs.rig import SitlProcess

pytestmark = [pytest.mark.realtime, pytest.mark.timeout(60)]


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
    # mintraj.flight_test scales it; the probe runs on the vehicle's clock. The peer is the
    # same link with no delay, probed in the same session just before: loopback and three
    # Python processes add wall time of their own (0.5 ms on a quiet host, 2-6 ms on a
    # slow one, times the speed in vehicle time: 52.9 ms read at speed 4 on 2026-12-16's
    # CI host), and the difference is the relay's alone. A probe on the wrong time base
    # reads 7.5 ms (wall seconds at speed 4) or 120 ms (scaled twice).
    delay = Faults(delay_s=0.03 / speed)
    port = free_udp_port()
    with FaultRelay(("127.0.0.1", port)) as relay, SitlProcess(relay.port, clock_factor=speed), \
            Link(LinkConfig(f"udpin://127.0.0.1:{port}", clock=Clock(speed))) as link:
        link.wait_vehicle(10.0)
        bare = _probe(link, 20, 10.0).estimate()
        relay.set_faults(to_target=delay, to_source=delay)
        est = _probe(link, 20, 10.0).estimate()
    assert bare is not None and bare.samples >= 20, bare
    assert est is not None and est.samples >= 20, est
    added = est.one_way_s - bare.one_way_s
    # The relay is late by its own wake-up (epoll's millisecond timeout, rounded up, and
    # the scheduler): 1-2 ms of vehicle time at speed 1 and 1-11 ms at speed 4 measured
    # here, beside a solve. Allow 4 ms of wall time late, times the speed, and 2 early
    # (the two medians' jitter).
    scale = max(speed, 1.0)
    assert 0.030 - 0.002 * scale <= added <= 0.030 + 0.004 * scale, (
        f"the relay added {1000 * added:.1f} ms one way: {est.describe()}, "
        f"without it {bare.describe()}")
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
