"""The vehicle-clock estimate is not biased by link delay, jitter or a fast vehicle clock."""

import numpy as np
import pytest

from mavio.vehicle_clock import VehicleClock

pytestmark = pytest.mark.offline


@pytest.mark.parametrize("rate", [1.0, 4.0])
def test_estimate_tracks_the_least_delayed_arrival_under_jitter(rate):
    rng = np.random.default_rng(0)
    clock = VehicleClock(rate)
    offset_ns = 123_456_789
    errors = []
    for k in range(2000):  # a stamp every 10 ms of vehicle time
        vehicle_ns = k * 10_000_000
        sent_host_ns = (vehicle_ns - offset_ns) / rate
        delay_ns = rng.uniform(0, 50e6) / rate  # 0-50 ms of vehicle time, as wall
        host_ns = int(sent_host_ns + delay_ns)
        clock.observe(host_ns, vehicle_ns)
        truth_now = offset_ns + rate * host_ns
        errors.append(truth_now - clock.now(host_ns))
    late = np.array(errors[200:]) / 1e6  # ms, after the window filled
    assert np.mean(late) < 3.0 and np.max(late) < 10.0  # a naive estimate: 25 ms mean
    assert np.min(late) > -0.5  # ahead of the vehicle only by the rate estimate's noise


def test_a_vehicle_clock_that_falls_behind_its_speed_factor_is_followed():
    clock = VehicleClock(4.0)
    for k in range(600):  # asked for x4, the vehicle really runs at x3.6
        host_ns = k * 10_000_000
        clock.observe(host_ns, int(3.6 * host_ns))
    assert clock.rate == pytest.approx(3.6, rel=1e-6)
    host_ns = 600 * 10_000_000
    assert abs(clock.now(host_ns) - 3.6 * host_ns) / 1e6 < 1.0  # ms


def test_host_at_is_the_inverse_of_now_and_removes_the_link_delay():
    rng = np.random.default_rng(1)
    clock = VehicleClock(2.0)
    offset_ns = 5_000_000_000
    worst_ms = 0.0
    for k in range(1000):
        vehicle_ns = offset_ns + k * 20_000_000
        sent_host_ns = (vehicle_ns - offset_ns) / 2.0
        host_ns = int(sent_host_ns + rng.uniform(0, 50e6))  # up to 50 ms of wall delay
        clock.observe(host_ns, vehicle_ns)
        if k > 100:
            worst_ms = max(worst_ms, abs(clock.host_at(vehicle_ns) - sent_host_ns) / 1e6)
            assert clock.now(clock.host_at(vehicle_ns)) == pytest.approx(vehicle_ns, abs=2)
    assert worst_ms < 5.0  # the raw arrival time is up to 50 ms late
