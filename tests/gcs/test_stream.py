import threading
import time
from dataclasses import dataclass, field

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


@dataclass(frozen=True)
class _StallingClock(Clock):
    """A clock whose every ``stall_every``-th sleep overruns by 3.5 periods of 50 Hz, as
    on a host that stalled: the streamer must skip those ticks (and count them)."""

    stall_every: int = 0
    _sleeps: list[int] = field(default_factory=lambda: [0], compare=False)

    def sleep_until(self, deadline_s: float, stop: threading.Event | None = None) -> float:
        lateness = super().sleep_until(deadline_s, stop)
        self._sleeps[0] += 1
        if self.stall_every and self._sleeps[0] % self.stall_every == 0:
            time.sleep(self.wall_s(0.07))
            return self.now_s() - deadline_s
        return lateness


def _samples_sent(played: list, stream) -> list[int]:  # type: ignore[type-arg]
    """The stream sample each played setpoint is (position, velocity and acceleration,
    to float32), searched forward from the previous one's: no two samples of the short
    plan are alike, so this is the sample the streamer chose for that tick."""
    want = np.column_stack([stream.position_ned_m, stream.velocity_ned_m_s,
                            stream.acceleration_ned_m_s2])
    got = np.array([[m.x, m.y, m.z, m.vx, m.vy, m.vz, m.afx, m.afy, m.afz] for m in played])
    out: list[int] = []
    j = 0
    for n, row in enumerate(got):
        match = np.flatnonzero(np.all(np.abs(want[j:] - row) <= 1e-5, axis=1))
        assert match.size, f"setpoint {n} sent while playing is no sample after {j - 1}: {row}"
        j += int(match[0])
        out.append(j)
        j += 1
    return out


@pytest.mark.parametrize("stall_every", [0, 37], ids=["steady", "stalling"])
def test_stream_sends_every_sample_once_in_order_then_holds_the_end(stall_every):
    plan = _short_plan()
    stream = sample_plan(plan, 50.0)
    port = free_udp_port()
    clock = _StallingClock(4.0, stall_every=stall_every)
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
    if stall_every:
        assert stats.skipped > 0, "the stalls made the streamer skip nothing"
    sps = [m for _, m in peer.of("SET_POSITION_TARGET_LOCAL_NED")]
    masks = [m.type_mask for m in sps]
    first = masks.index(int(MASK_TRAJECTORY))
    played = [m for m in sps if m.type_mask == int(MASK_TRAJECTORY)]
    assert masks[first:first + len(played)] == [int(MASK_TRAJECTORY)] * len(played)
    # Each tick while playing sent the stream's sample for it: every one a sample, in
    # order, none twice; a sample is missing only for a tick skipped (counted). On a
    # quiet host none is skipped, and that is every sample once.
    sent = _samples_sent(played, stream)
    assert len(stream) - len(sent) <= stats.skipped, (len(stream), len(sent), stats)
    if stats.skipped == 0:
        assert sent == list(range(len(stream)))
    tail = sps[first + len(played):]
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
