"""A plan's obstacles as typed shapes, and how far a path stays from them.

Read from the plan file's ``problem.obstacles`` (planner/problem.py writes them):

* ``{"type": "sphere", "centre_ned_m": [n, e, d], "radius_m": r}``
* ``{"type": "vertical-cylinder", "centre_ne_m": [n, e], "radius_m": r}`` (infinite height)
* ``{"type": "box", "centre_ned_m": [...], "size_ned_m": [...]}`` (edge lengths) or
  ``"min_ned_m"`` / ``"max_ned_m"`` corners: axis-aligned in the plan's NED frame

Each may carry ``clearance_m``, the margin the plan must keep outside it (0 when absent).
An obstacle of another type, or malformed, is skipped with a note, never guessed at.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

SPHERE = "sphere"
VERTICAL_CYLINDER = "vertical-cylinder"
BOX = "box"


@dataclass(frozen=True)
class Obstacle:
    """One keep-out shape in the plan's NED frame (m). ``index``: its place in the plan."""

    index: int
    kind: str  # SPHERE, VERTICAL_CYLINDER or BOX
    centre_ned_m: tuple[float, float, float]  # a cylinder's down is 0 (it has no height)
    radius_m: float = 0.0  # sphere and cylinder
    size_ned_m: tuple[float, float, float] = (0.0, 0.0, 0.0)  # box edge lengths
    clearance_m: float = 0.0

    @property
    def label(self) -> str:
        return f"obstacle {self.index} ({self.kind})"

    def distance_m(self, points_ned_m: FloatArray) -> FloatArray:
        """Signed distance (m) from each point, (n, 3) NED, to the surface; < 0 inside."""
        p = np.asarray(points_ned_m, dtype=float).reshape(-1, 3) - np.asarray(self.centre_ned_m)
        if self.kind == SPHERE:
            return np.asarray(np.linalg.norm(p, axis=1) - self.radius_m)
        if self.kind == VERTICAL_CYLINDER:
            return np.asarray(np.hypot(p[:, 0], p[:, 1]) - self.radius_m)
        q = np.abs(p) - 0.5 * np.asarray(self.size_ned_m)
        outside = np.linalg.norm(np.maximum(q, 0.0), axis=1)
        return np.asarray(outside + np.minimum(q.max(axis=1), 0.0))


def _vector(value: Any, n: int) -> tuple[float, ...] | None:
    if not isinstance(value, Sequence) or isinstance(value, str) or len(value) != n:
        return None
    try:
        out = tuple(float(v) for v in value)
    except (TypeError, ValueError):
        return None
    return out if all(math.isfinite(v) for v in out) else None


def _positive(value: Any) -> float | None:
    try:
        v = float(value)
    except (TypeError, ValueError):
        return None
    return v if math.isfinite(v) and v > 0 else None


def _one(index: int, raw: Mapping[str, Any]) -> Obstacle | str:
    kind = raw.get("type")
    clearance = raw.get("clearance_m", 0.0)
    margin = 0.0 if clearance in (None, 0, 0.0) else _positive(clearance)
    if margin is None:
        return f"obstacle {index}: clearance_m {clearance!r} is not a number >= 0; skipped"
    if kind == SPHERE:
        c3, r = _vector(raw.get("centre_ned_m"), 3), _positive(raw.get("radius_m"))
        if c3 is None or r is None:
            return f"obstacle {index} (sphere): expected centre_ned_m [n, e, d] and radius_m > 0"
        return Obstacle(index, SPHERE, (c3[0], c3[1], c3[2]), radius_m=r, clearance_m=margin)
    if kind == VERTICAL_CYLINDER:
        c2, r = _vector(raw.get("centre_ne_m"), 2), _positive(raw.get("radius_m"))
        if c2 is None or r is None:
            return (f"obstacle {index} (vertical-cylinder): expected centre_ne_m [n, e] and "
                    "radius_m > 0")
        return Obstacle(index, VERTICAL_CYLINDER, (c2[0], c2[1], 0.0), radius_m=r,
                        clearance_m=margin)
    if kind == BOX:
        centre, size = _vector(raw.get("centre_ned_m"), 3), _vector(raw.get("size_ned_m"), 3)
        lo, hi = _vector(raw.get("min_ned_m"), 3), _vector(raw.get("max_ned_m"), 3)
        if (centre is None or size is None) and lo is not None and hi is not None:
            centre = tuple(0.5 * (a + b) for a, b in zip(lo, hi, strict=True))
            size = tuple(b - a for a, b in zip(lo, hi, strict=True))
        if centre is None or size is None or min(size) <= 0:
            return (f"obstacle {index} (box): expected centre_ned_m and size_ned_m (edge "
                    "lengths > 0), or min_ned_m and max_ned_m")
        return Obstacle(index, BOX, (centre[0], centre[1], centre[2]),
                        size_ned_m=(size[0], size[1], size[2]), clearance_m=margin)
    return f"obstacle {index}: type {kind!r} is not sphere, vertical-cylinder or box; skipped"


def plan_obstacles(problem: Mapping[str, Any] | None) -> tuple[tuple[Obstacle, ...],
                                                               tuple[str, ...]]:
    """The obstacles of a plan's ``problem``, and a note for each one skipped."""
    raw = (problem or {}).get("obstacles") or []
    found: list[Obstacle] = []
    notes: list[str] = []
    for k, item in enumerate(raw if isinstance(raw, Sequence) else []):
        one = _one(k, item) if isinstance(item, Mapping) else f"obstacle {k}: not an object"
        if isinstance(one, str):
            notes.append(one)
        else:
            found.append(one)
    return tuple(found), tuple(notes)


@dataclass(frozen=True)
class Clearance:
    """How close a flown path came to one obstacle: the least signed distance to its
    surface (m; < 0: inside), when, and whether it kept the plan's margin."""

    obstacle: Obstacle
    min_distance_m: float
    at_t_s: float
    at_ned_m: tuple[float, float, float]

    @property
    def kept_margin(self) -> bool:
        return self.min_distance_m >= self.obstacle.clearance_m

    def to_dict(self) -> dict[str, Any]:
        o = self.obstacle
        return {"index": o.index, "type": o.kind, "centre_ned_m": list(o.centre_ned_m),
                "radius_m": o.radius_m, "size_ned_m": list(o.size_ned_m),
                "clearance_m": o.clearance_m, "min_distance_m": self.min_distance_m,
                "at_t_s": self.at_t_s, "at_ned_m": list(self.at_ned_m),
                "kept_margin": self.kept_margin}


def clearances(obstacles: Sequence[Obstacle], t_s: FloatArray,
               points_ned_m: FloatArray) -> tuple[Clearance, ...]:
    """Each obstacle's closest approach by a path: (n,) times, (n, 3) plan-frame NED."""
    pts = np.asarray(points_ned_m, dtype=float).reshape(-1, 3)
    if pts.shape[0] == 0:
        return ()
    out = []
    for ob in obstacles:
        d = ob.distance_m(pts)
        k = int(np.argmin(d))
        p = pts[k]
        out.append(Clearance(ob, float(d[k]), float(t_s[k]), (float(p[0]), float(p[1]),
                                                              float(p[2]))))
    return tuple(out)
