"""References for the autopilot's own modes (hold, takeoff, goto, return, land).

A goto reference starts at the vehicle's position and velocity and moves to its target
with bounded speed (horizontal, up, down) and bounded acceleration, so the tracker is
never asked for a step; PX4 does the same with its jerk-limited trajectory generator.
Frames NED, metres, seconds.
"""

from __future__ import annotations

import math

import numpy as np


class GotoShaper:
    def __init__(self, position_ned_m: np.ndarray, velocity_ned_m_s: np.ndarray,
                 target_ned_m: np.ndarray, speed_h_m_s: float, speed_up_m_s: float,
                 speed_down_m_s: float, accel_m_s2: float) -> None:
        self.position = np.array(position_ned_m, dtype=float)
        self.velocity = np.array(velocity_ned_m_s, dtype=float)
        self.target = np.array(target_ned_m, dtype=float)
        self.speed_h = speed_h_m_s
        self.speed_up = speed_up_m_s
        self.speed_down = speed_down_m_s
        self.accel = accel_m_s2
        self.acceleration = np.zeros(3)

    def advance(self, dt_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(position, velocity, acceleration) of the reference ``dt_s`` later."""
        delta = self.target - self.position
        dist_h = math.hypot(delta[0], delta[1])
        want = np.zeros(3)
        a = self.accel
        if dist_h > 1e-6:
            speed = min(self.speed_h, math.sqrt(2.0 * 0.8 * a * dist_h), 1.2 * dist_h)
            want[0:2] = delta[0:2] / dist_h * speed
        dz = delta[2]
        v_lim = self.speed_down if dz > 0 else self.speed_up
        want[2] = math.copysign(min(v_lim, math.sqrt(2.0 * 0.8 * a * abs(dz)), 1.2 * abs(dz)), dz)
        change = want - self.velocity
        norm = float(np.linalg.norm(change))
        if norm > a * dt_s:
            change *= a * dt_s / norm
        self.acceleration = change / dt_s if dt_s > 0 else np.zeros(3)
        self.velocity = self.velocity + change
        self.position = self.position + self.velocity * dt_s
        return self.position.copy(), self.velocity.copy(), self.acceleration.copy()

    def arrived(self, position_ned_m: np.ndarray, radius_m: float) -> bool:
        return bool(np.linalg.norm(np.asarray(position_ned_m) - self.target) <= radius_m
                    and np.linalg.norm(self.target - self.position) <= 0.05)


EARTH_RADIUS_M = 6378137.0  # WGS-84 equatorial radius; flat-earth conversion near home


def ned_to_global(north_m: float, east_m: float, down_m: float, home_lat_deg: float,
                  home_lon_deg: float, home_alt_m: float) -> tuple[float, float, float]:
    lat = home_lat_deg + math.degrees(north_m / EARTH_RADIUS_M)
    lon = home_lon_deg + math.degrees(east_m / (EARTH_RADIUS_M *
                                                math.cos(math.radians(home_lat_deg))))
    return lat, lon, home_alt_m - down_m


def global_to_ned(lat_deg: float, lon_deg: float, home_lat_deg: float,
                  home_lon_deg: float) -> tuple[float, float]:
    north = math.radians(lat_deg - home_lat_deg) * EARTH_RADIUS_M
    east = math.radians(lon_deg - home_lon_deg) * EARTH_RADIUS_M * \
        math.cos(math.radians(home_lat_deg))
    return north, east


def finite(*values: float) -> bool:
    """Every value a finite number (a MAVLink field may carry NaN or inf)."""
    return all(math.isfinite(v) for v in values)
