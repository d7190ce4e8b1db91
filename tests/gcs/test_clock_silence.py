"""The lost-telemetry test of a faster-than-real-time clock has a wall-clock floor."""

import pytest

from gcs.clock import MIN_WALL_SILENCE_S, Clock

pytestmark = pytest.mark.offline


def test_real_time_silence_is_judged_by_the_timeout_alone():
    clock = Clock(1.0)
    assert not clock.silent_too_long(0.9, 1.0)
    assert clock.silent_too_long(1.01, 1.0)


def test_fast_clock_needs_the_wall_floor_too():
    clock = Clock(4.0)
    assert not clock.silent_too_long(1.5, 1.0)  # 0.375 s of wall time: a hiccup
    assert clock.silent_too_long(4.0 * MIN_WALL_SILENCE_S + 0.01, 1.0)
