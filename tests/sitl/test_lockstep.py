"""Strict lockstep (--speed 0 --strict-lockstep): the vehicle clock moves only when the
ground station's SYSTEM_TIME releases it, over real UDP; and the ground station's
LockstepClock drives it through a real Link."""

from __future__ import annotations

import threading
import time

import pytest

from gcs.link import Link, LinkConfig
from gcs.lockstep import LockstepClock
from mintraj.ports import free_udp_port
from sitl import Sitl, SitlConfig
from tests.sitl.helpers import sitl_thread, wait_for

pytestmark = pytest.mark.realtime


def _fence(gcs, ident: int) -> float:  # type: ignore[no-untyped-def]
    """The vehicle's time (s) by a TIMESYNC it answers after all it sent before."""
    gcs.mav.timesync_send(0, ident)
    answer = wait_for(gcs, "TIMESYNC", 5.0, lambda m: m.tc1 != 0 and m.ts1 == ident)
    return float(answer.tc1) / 1e9


def test_strict_lockstep_vehicle_holds_its_clock_until_released_and_says_hello() -> None:
    with sitl_thread(clock_factor=0.0, strict_lockstep=True) as (sim, gcs):
        # Nothing heard from a ground station: a heartbeat every wall second, clock at 0.
        beats = [wait_for(gcs, "HEARTBEAT", 3.0) for _ in range(2)]
        assert len(beats) == 2 and sim.vehicle.time_s == 0.0
        assert _fence(gcs, 7) <= 1e-9
        gcs.mav.system_time_send(0, 100)
        time.sleep(0.3)  # ample wall time to run 0.1 s; it must not run further
        assert abs(_fence(gcs, 8) - 0.1) < 1e-6
        time.sleep(1.5)  # real time goes on; the vehicle's does not (no idle fallback)
        assert abs(sim.vehicle.time_s - 0.1) < 1e-9
        # A release far ahead runs at most LOCKSTEP_LEAD_S (1 s) beyond its arrival.
        gcs.mav.system_time_send(0, 60_000)
        end = time.monotonic() + 10.0
        while sim.vehicle.time_s < 1.1 - 1e-6 and time.monotonic() < end:
            time.sleep(0.05)
        time.sleep(0.5)
        assert abs(_fence(gcs, 9) - 1.1) < 1e-6


def test_lockstep_clock_drives_the_vehicle_through_a_link_step_by_step() -> None:
    port = free_udp_port()
    clock = LockstepClock(step_s=0.02)
    link = Link(LinkConfig(f"udpin://127.0.0.1:{port}", clock=clock))
    sim = Sitl(SitlConfig(mavlink=f"udpout://127.0.0.1:{port}", clock_factor=0.0,
                          strict_lockstep=True))
    sim.start()
    try:
        with link:
            hb = link.wait_vehicle(5.0)
            assert hb.get_srcSystem() == 1
            t0 = clock.now_s()
            assert abs(sim.vehicle.time_s - t0) < 1e-9  # paused where the clock says
            woke: list[tuple[str, float]] = []

            def sleeper(name: str, until_s: float) -> None:
                clock.sleep_until(until_s)
                woke.append((name, clock.now_s()))

            # Adopted in this order, they look in this order at the step they share.
            threads = [threading.Thread(target=sleeper, args=(name, t0 + 0.5))
                       for name in ("first", "second")]
            for thread in threads:
                clock.adopt(thread)
                thread.start()
            clock.sleep(1.0)
            for thread in threads:
                thread.join(5.0)
            assert [name for name, _ in woke] == ["first", "second"]
            assert all(abs(t - (t0 + 0.5)) < 1e-9 for _, t in woke)
            assert abs(clock.now_s() - (t0 + 1.0)) < 1e-9
            assert abs(sim.vehicle.time_s - clock.now_s()) < 1e-9
            assert clock.steps >= 50
            stamped = link.latest("ATTITUDE")
            assert stamped is not None
            assert abs(stamped[1].time_boot_ms - 1000 * clock.now_s()) <= 1
    finally:
        sim.stop()
