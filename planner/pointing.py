"""Pointing: the nose held on a point of interest (a survey or camera target) all the way.

The heading psi (the body x axis's bearing from north, NED) points at the target when the
horizontal line of sight d = target - position is along (cos psi, sin psi): the cross
product d_east cos psi - d_north sin psi is zero and the dot product d_north cos psi +
d_east sin psi positive. At the nodes the cross product is held at zero; between them,
at the bound exchange's check points, within POINTING_BAND_RAD (a polynomial heading
cannot follow the bearing exactly everywhere, and an exact row at every check point
would make the rows degenerate). The validation measures the angle on the dense grid.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from planner.models.base import FloatArray

# the heading may stray this far from the line of sight between the nodes (rows); the
# verdict's own tolerance is Tolerances.pointing_rad
POINTING_BAND_RAD = math.radians(1.0)
# the target is kept at least this far (horizontally) from start, goal and waypoints:
# right above it the bearing is undefined
POINTING_MIN_RANGE_M = 1.0


def bearing_rad(from_ned_m: Sequence[float], to_ned_m: Sequence[float]) -> float:
    """Bearing from north (east positive) of the horizontal line between two points."""
    return math.atan2(to_ned_m[1] - from_ned_m[1], to_ned_m[0] - from_ned_m[0])


def end_yaws_rad(corners_ned_m: Sequence[Sequence[float]],
                 target_ned_m: Sequence[float]) -> tuple[float, float]:
    """The start and goal headings that point at ``target_ned_m`` along the polyline
    ``corners_ned_m`` (start, waypoints, goal): the goal's unwrapped along the way, so
    that a circuit round the target ends a full turn on, not unwound."""
    pts = np.asarray(corners_ned_m, dtype=float)
    samples = [pts[0]]
    for a, b in itertools.pairwise(pts):
        samples += [a + s * (b - a) for s in np.linspace(0.0, 1.0, 65)[1:]]
    bearings = np.unwrap([bearing_rad(p, target_ned_m) for p in samples])
    return float(bearings[0]), float(bearings[-1])


def line_of_sight_rows(north: Any, east: Any, psi: Any,
                       target_ned_m: Sequence[float]) -> tuple[Any, Any, Any]:
    """(cross, dot, range^2) of the line of sight and the heading, elementwise on CasADi
    rows of positions and headings (the transcription's; pointing_errors_rad measures a
    plan in numpy)."""
    import casadi as ca

    dn = target_ned_m[0] - north
    de = target_ned_m[1] - east
    c, s = ca.cos(psi), ca.sin(psi)
    return de * c - dn * s, dn * c + de * s, dn ** 2 + de ** 2


def pointing_errors_rad(positions_ned_m: FloatArray, psi_rad: FloatArray,
                        target_ned_m: Sequence[float]) -> FloatArray:
    """The angle between heading and line of sight at each sample (0 to pi)."""
    dn = target_ned_m[0] - positions_ned_m[:, 0]
    de = target_ned_m[1] - positions_ned_m[:, 1]
    err = np.arctan2(de, dn) - psi_rad
    return np.abs(np.angle(np.exp(1j * err)))
