"""The air and the sensors: steady wind, Dryden gusts, GPS-like noise. All off by default.

Gusts: the Dryden forms of MIL-F-8785C (longitudinal first order, lateral and vertical
second order), driven by seeded white noise and discretized (zero-order hold) at the
vehicle's step. Applied along north, east, down (the vehicle hovers or flies slowly; the
gust axes are not turned with its airspeed). Low-altitude scales at ``altitude_m``:
L_w = h, L_u = L_v = h / (0.177 + 0.000823 h)^1.2, sigma_w = sigma / 2 (MIL-F-8785C
low-altitude model, as quoted in MATLAB's "Dryden Wind Turbulence Model" page). The gust
intensity ``gust_m_s`` is sigma_u = sigma_v, the RMS of the horizontal gust.

GPS-like noise: first-order Gauss-Markov errors on the position and velocity the
controller and the telemetry see (not on the truth), correlation times below.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

CHUNK = 4096
GPS_POSITION_CORRELATION_S = 1.0   # ESTIMATE: slow wander of a GPS position fix
GPS_VELOCITY_CORRELATION_S = 0.1   # ESTIMATE: Doppler velocity noise is almost white


@dataclass(frozen=True)
class EnvironmentConfig:
    wind_ned_m_s: tuple[float, float, float] = (0.0, 0.0, 0.0)  # steady wind velocity
    gust_m_s: float = 0.0            # Dryden sigma of the horizontal gusts, m/s RMS
    gust_airspeed_m_s: float = 5.0   # the V of the Dryden forms (the mean relative speed)
    altitude_m: float = 5.0          # sets the gust length scales
    gps_position_sigma_m: float = 0.0
    gps_velocity_sigma_m_s: float = 0.0
    seed: int = 0

    def __post_init__(self) -> None:
        values = (*self.wind_ned_m_s, self.gust_m_s, self.gust_airspeed_m_s, self.altitude_m,
                  self.gps_position_sigma_m, self.gps_velocity_sigma_m_s)
        if not all(math.isfinite(v) for v in values):
            raise ValueError("environment values must be finite numbers")
        if min(self.gust_m_s, self.gps_position_sigma_m, self.gps_velocity_sigma_m_s) < 0:
            raise ValueError("gust and noise intensities must be >= 0")
        if self.gust_airspeed_m_s <= 0 or self.altitude_m <= 0:
            raise ValueError("gust_airspeed_m_s and altitude_m must be > 0")


def wind_from(speed_m_s: float, from_deg: float) -> tuple[float, float, float]:
    """Steady wind velocity (NED) of ``speed_m_s`` blowing *from* ``from_deg`` (0 = north)."""
    a = math.radians(from_deg)
    return (-speed_m_s * math.cos(a), -speed_m_s * math.sin(a), 0.0)


def _dryden_filters(sigma: float, v: float, h: float, dt: float) -> list[tuple[np.ndarray,
                                                                              np.ndarray]]:
    from scipy import signal  # imported here: it costs a second at start-up

    l_w = h
    l_uv = h / (0.177 + 0.000823 * h) ** 1.2
    filters = []
    num_u = [sigma * math.sqrt(2 * l_uv / (math.pi * v))]
    den_u = [l_uv / v, 1.0]
    filters.append((num_u, den_u))
    for length, sig in ((l_uv, sigma), (l_w, 0.5 * sigma)):
        k = sig * math.sqrt(length / (math.pi * v))
        t = length / v
        filters.append(([k * math.sqrt(3) * t, k], [t * t, 2 * t, 1.0]))
    out = []
    for num, den in filters:
        b, a, _ = signal.cont2discrete((num, den), dt, method="zoh")
        out.append((np.asarray(b).ravel(), np.asarray(a).ravel()))
    return out


class Environment:
    """Fills ``wind`` (3,) and ``noise`` (6,) arrays once per vehicle step."""

    def __init__(self, config: EnvironmentConfig, dt_s: float) -> None:
        self.config = config
        self.dt_s = dt_s
        self._rng = np.random.default_rng(config.seed)
        self._steady = np.array(config.wind_ned_m_s, dtype=float)
        self._filters = (_dryden_filters(config.gust_m_s, config.gust_airspeed_m_s,
                                         config.altitude_m, dt_s) if config.gust_m_s > 0
                         else [])
        self._zi = [np.zeros(max(len(a), len(b)) - 1) for b, a in self._filters]
        self._gps = np.zeros(6)
        self._gusts = np.zeros((CHUNK, 3))
        self._index = CHUNK
        self.active = bool(self._filters) or bool(np.any(self._steady)) or \
            config.gps_position_sigma_m > 0 or config.gps_velocity_sigma_m_s > 0

    def _refill(self) -> None:
        from scipy import signal

        self._gusts[:] = 0.0
        # The Dryden forms are written for spectra with integral over 0..inf of Phi(omega)
        # = sigma^2; the white noise that drives them has, in that convention, a two-sided
        # density of pi, i.e. variance pi / dt per sample (checked by a test: the gust RMS
        # equals sigma).
        for axis, (b, a) in enumerate(self._filters):
            white = self._rng.standard_normal(CHUNK) * math.sqrt(math.pi / self.dt_s)
            self._gusts[:, axis], self._zi[axis] = signal.lfilter(b, a, white,
                                                                  zi=self._zi[axis])
        self._index = 0

    def fill(self, wind: np.ndarray, noise: np.ndarray) -> None:
        if self._index >= CHUNK:
            self._refill()
        wind[:] = self._steady + self._gusts[self._index]
        self._index += 1
        c = self.config
        if c.gps_position_sigma_m > 0 or c.gps_velocity_sigma_m_s > 0:
            for sl, sigma, tau in ((slice(0, 3), c.gps_position_sigma_m,
                                    GPS_POSITION_CORRELATION_S),
                                   (slice(3, 6), c.gps_velocity_sigma_m_s,
                                    GPS_VELOCITY_CORRELATION_S)):
                phi = math.exp(-self.dt_s / tau)
                self._gps[sl] = phi * self._gps[sl] + sigma * math.sqrt(1 - phi * phi) * \
                    self._rng.standard_normal(3)
            noise[:] = self._gps
