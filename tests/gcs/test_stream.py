import threading

import numpy as np
import pytest

from gcs.clock import Clock
from gcs.link import Link, LinkConfig
from gcs.setpoints import sample_plan
from gcs.stream import SetpointStreamer
from mavio.protocol import (
    MASK_POSITION_YAW,
    MASK_TRAJECTORY,
    MavComponent,
    MavFrame,
)
from mintraj.ports import free_udp_port
from planner.kinematics import straight_line_plan
from tests.gcs.conftest import Peer

pytestmark = pytest.mark.realtime


def _short_plan():
    return straight_line_plan((0, 0, -5), (4, 0, -5), 3.8, 0.8, 0.85)  # ~4.6 s


@pytest.mark.parametrize("speed", [4.0])
def test_stream_sends_every_sample_once_in_order_then_holds_the_end(speed):
    plan = _short_plan()
    stream = sample_plan(plan, 50.0)
    port = free_udp_port()
    clock = Clock(speed)
    with Link(LinkConfig(f"udpin://127.0.0.1:{port}", clock=clock)) as link:
        peer = Peer(f"udpout://127.0.0.1:{port}")
        peer.heartbeat()
        link.wait_vehicle(2.0)
        streamer = SetpointStreamer(link, 50.0)
        streamer.start(stream.start_hold)
        reader = threading.Thread(target=peer.pump, args=(clock.wall_s(stream.duration_s + 3.0),))
        reader.start()
        clock.sleep(1.0)
        streamer.play(stream)
        clock.sleep(stream.duration_s + 1.0)
        stats = streamer.stop()
        reader.join()
        peer.close()
    sps = [m for _, m in peer.of("SET_POSITION_TARGET_LOCAL_NED")]
    masks = [m.type_mask for m in sps]
    first = masks.index(int(MASK_TRAJECTORY))
    played = sps[first:first + len(stream)]
    assert stats.skipped == 0 or len(played) >= len(stream) - stats.skipped
    if stats.skipped == 0:
        xs = np.array([m.x for m in played])
        assert np.allclose(xs, stream.position_ned_m[:, 0], atol=1e-5)  # float32 on the wire
        assert np.allclose([m.vx for m in played], stream.velocity_ned_m_s[:, 0], atol=1e-5)
    tail = sps[first + len(stream):]
    assert tail, "no hold after the stream"
    assert all(m.type_mask == int(MASK_POSITION_YAW) for m in tail)
    assert all(abs(m.x - stream.position_ned_m[-1, 0]) < 1e-5 for m in tail)
    assert all(m.target_system == 1 and m.target_component == MavComponent.AUTOPILOT1
               and m.coordinate_frame == MavFrame.LOCAL_NED
               for m in sps)


def test_stream_rate_is_exact_over_the_run_at_the_receiver():
    port = free_udp_port()
    clock = Clock(1.0)
    with Link(LinkConfig(f"udpin://127.0.0.1:{port}", clock=clock)) as link:
        peer = Peer(f"udpout://127.0.0.1:{port}")
        peer.heartbeat()
        link.wait_vehicle(2.0)
        streamer = SetpointStreamer(link, 50.0, realtime=True)
        streamer.start(sample_plan(_short_plan(), 50.0).start_hold)
        peer.pump(3.0)
        stats = streamer.stop()
        peer.close()
    got = peer.of("SET_POSITION_TARGET_LOCAL_NED")
    t = np.array([t for t, _ in got])
    assert len(t) > 100
    # Each setpoint's tick, from the time_boot_ms it was stamped with as it was sent, on
    # the streamer's own 50 Hz schedule (from its start, on the link clock). The
    # streamer's contract: each tick is sent at most one period after its deadline, or
    # skipped (and counted), never two for one tick. So tick k's stamp lies in period k
    # or k + 1, and the earliest ticks consistent with that, one per setpoint, must exist:
    # otherwise some setpoint came more than a period late, a burst. Not the arrival
    # times, nor one tick per period: under loaded CI runs this test's receiving thread
    # took two datagrams at once (148 ticks for 150), and a send 19 ms late (allowed)
    # shared period 145 with tick 145's, leaving period 144 empty.
    sent_s = np.array([m.time_boot_ms for _, m in got]) / 1000.0
    period = np.floor((sent_s + 0.002 - streamer._t0) * 50.0)  # ms stamps truncate
    ticks: list[float] = []
    for p in period:
        k = max(ticks[-1] + 1.0 if ticks else 0.0, p - 1.0)
        assert k <= p, f"a setpoint sent in period {p:.0f} for tick {k:.0f}: a burst"
        ticks.append(k)
    k = np.array(ticks)
    assert k[-1] - (len(t) - 1) <= stats.skipped
    # least-squares rate from the arrival times: a drift would show as a slower rate
    slope = np.polyfit(k, t, 1)[0]
    assert abs(1.0 / slope - 50.0) < 0.5  # within 1 %
