"""An estimate of the vehicle's clock on a receiving host, from the stamps it receives.

Used by logs/ (the vehicle time of messages that carry none) and by gcs/ (the host time
at which a stamped position was measured, so that a tracking error is judged against the
plan at the moment of measurement, not at the moment the message is dequeued).

Each received ``time_boot_ms`` says the vehicle clock read at least that much when the
message arrived (it was sent before). Taking the *latest* stamp plus the host time since
(what a naive recorder does) is late by that message's link delay, and by the whole delay
of a jittery link; it also counts host seconds as vehicle seconds, which is wrong when
the vehicle runs faster than real time. This estimate instead keeps, over a sliding
window, the stamp that arrived with the least delay (the minimum-delay filter NTP uses)
and advances it at the vehicle clock's rate, which it measures between least-delayed
stamps a few seconds apart (a SITL that cannot keep up runs slower than its nominal
speed factor).
"""

from __future__ import annotations

from collections import deque

WINDOW_NS = 1_000_000_000  # host time over which the least-delayed stamp is kept
RATE_BASELINE_NS = 2_000_000_000  # least-delayed stamps this far apart measure the rate


class VehicleClock:
    """``observe(host_ns, vehicle_ns)`` for every stamped arrival; ``now(host_ns)``."""

    def __init__(self, rate: float = 1.0, window_ns: int = WINDOW_NS) -> None:
        if not rate > 0:
            raise ValueError(f"vehicle clock rate must be > 0, got {rate}")
        self.nominal_rate = float(rate)
        self.rate = float(rate)
        self.window_ns = int(window_ns)
        self._base_ns: int | None = None  # host origin, keeps the float keys exact
        # Monotonic deque of (host_ns, vehicle_ns, key): keys decreasing front to back,
        # so the front is the window's least-delayed arrival.
        self._best: deque[tuple[int, int, float]] = deque()
        self._rate_anchor: tuple[int, int] | None = None

    @property
    def known(self) -> bool:
        return bool(self._best)

    def observe(self, host_ns: int, vehicle_ns: int) -> None:
        if self._base_ns is None:
            self._base_ns = host_ns
        key = vehicle_ns - self.nominal_rate * (host_ns - self._base_ns)
        while self._best and self._best[-1][2] <= key:
            self._best.pop()
        self._best.append((host_ns, vehicle_ns, key))
        while self._best[0][0] < host_ns - self.window_ns:
            self._best.popleft()
        best_host, best_vehicle, _ = self._best[0]
        if host_ns - self._base_ns < self.window_ns:
            return  # the first window is not full: its best may still be a late one
        if self._rate_anchor is None:
            self._rate_anchor = (best_host, best_vehicle)
        elif best_host - self._rate_anchor[0] >= RATE_BASELINE_NS:
            measured = (best_vehicle - self._rate_anchor[1]) / (best_host - self._rate_anchor[0])
            low, high = 0.5 * self.nominal_rate, 1.5 * self.nominal_rate
            self.rate = min(high, max(low, measured))
            self._rate_anchor = (best_host, best_vehicle)

    def now(self, host_ns: int) -> int:
        """The vehicle clock at ``host_ns`` (ns); call only when ``known``."""
        best_host, best_vehicle, _ = self._best[0]
        return max(0, round(best_vehicle + self.rate * (host_ns - best_host)))

    def host_at(self, vehicle_ns: int) -> int:
        """The host time (ns) at which the vehicle clock read ``vehicle_ns``: the inverse of
        ``now``, through the least-delayed arrival. Call only when ``known``."""
        best_host, best_vehicle, _ = self._best[0]
        return round(best_host + (vehicle_ns - best_vehicle) / self.rate)
