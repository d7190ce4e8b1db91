"""What the 3-D view draws: ``foxglove.SceneUpdate`` messages (schemas in logs/topics.py).

* ``plan_scene(plan)``: in ``plan_ned``, the planned path as a line, start and goal,
  the plan's waypoints or gates when it has them, and its obstacles as spheres, cylinders
  and boxes, each with its clearance margin as a translucent shell around it;
* ``vehicle_scene()``: an arrow in ``body_frd``, frame-locked, so it flies with the
  vehicle's transform on ``/tf``;
* ``trail_segment(k, points)``: a piece of the flown path in ``local_ned``; the recorder
  adds one a second, each its own entity, so the trail grows without resending it.

Waypoints: a plan's ``waypoints`` (or ``problem.waypoints``), a list of objects with
``index``, ``kind`` (e.g. "waypoint", "gate"), ``time`` (plan time, s) and ``position``
(plan NED, m): the planner's waypoint problems write them; a plan without them has none.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from logs import topics as T
from logs.obstacles import BOX, SPHERE, VERTICAL_CYLINDER, Obstacle, plan_obstacles
from planner.plan import Plan

PATH_STEP_S = 0.1
PRIMITIVES = ("arrows", "cubes", "spheres", "cylinders", "lines", "texts")
_IDENTITY = {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}
# Colours (r, g, b, a): path blue, start green, goal red, waypoints amber, obstacles grey-red
PATH_RGBA = (0.20, 0.55, 1.00, 1.0)
START_RGBA = (0.10, 0.80, 0.25, 1.0)
GOAL_RGBA = (0.90, 0.20, 0.20, 1.0)
WAYPOINT_RGBA = (1.00, 0.70, 0.10, 1.0)
OBSTACLE_RGBA = (0.75, 0.30, 0.30, 0.75)
SHELL_RGBA = (0.95, 0.60, 0.20, 0.18)
VEHICLE_RGBA = (1.00, 1.00, 1.00, 1.0)
TRAIL_RGBA = (1.00, 0.85, 0.20, 1.0)
# A vertical cylinder has no height: drawn this far above the plan's highest point, down
# to the plan frame's origin level (or below the lowest point, whichever is lower).
CYLINDER_ABOVE_M = 5.0


def _color(rgba: Sequence[float]) -> dict[str, float]:
    r, g, b, a = rgba
    return {"r": r, "g": g, "b": b, "a": a}


def _vec(p: Sequence[float]) -> dict[str, float]:
    return {"x": float(p[0]), "y": float(p[1]), "z": float(p[2])}


def _pose(p: Sequence[float]) -> dict[str, Any]:
    return {"position": _vec(p), "orientation": dict(_IDENTITY)}


def _stamp(ns: int) -> dict[str, int]:
    sec, nsec = divmod(max(0, ns), 1_000_000_000)
    return {"sec": sec, "nsec": nsec}


def entity(entity_id: str, frame_id: str, stamp_ns: int, primitives: Mapping[str, list[Any]],
           *, frame_locked: bool = False,
           metadata: Mapping[str, str] | None = None) -> dict[str, Any]:
    """One SceneEntity; every primitive list present (empty when not given)."""
    unknown = set(primitives) - set(PRIMITIVES)
    if unknown:
        raise ValueError(f"unknown primitive lists: {', '.join(sorted(unknown))}")
    out: dict[str, Any] = {
        "timestamp": _stamp(stamp_ns), "frame_id": frame_id, "id": entity_id,
        "lifetime": {"sec": 0, "nsec": 0}, "frame_locked": frame_locked,
        "metadata": [{"key": k, "value": v} for k, v in (metadata or {}).items()]}
    for kind in PRIMITIVES:
        out[kind] = list(primitives.get(kind, []))
    return out


def update(entities: list[dict[str, Any]]) -> str:
    return json.dumps({"deletions": [], "entities": entities}, allow_nan=False,
                      separators=(",", ":"))


def _sphere(centre: Sequence[float], diameter_m: float, rgba: Sequence[float]) -> dict[str, Any]:
    return {"pose": _pose(centre), "size": _vec((diameter_m,) * 3), "color": _color(rgba)}


def _text(at: Sequence[float], text: str) -> dict[str, Any]:
    return {"pose": _pose(at), "billboard": True, "font_size": 14.0, "scale_invariant": True,
            "color": _color((1.0, 1.0, 1.0, 1.0)), "text": text}


def line(points: np.ndarray, rgba: Sequence[float], thickness_m: float = 0.06) -> dict[str, Any]:
    """A LINE_STRIP through (n, 3) points."""
    return {"type": 0, "pose": _pose((0.0, 0.0, 0.0)), "thickness": thickness_m,
            "scale_invariant": False, "points": [_vec(p) for p in points],
            "color": _color(rgba), "colors": [], "indices": []}


def _obstacle_primitives(ob: Obstacle, extra_m: float, rgba: Sequence[float],
                         down_span: tuple[float, float]) -> dict[str, list[Any]]:
    if ob.kind == SPHERE:
        return {"spheres": [_sphere(ob.centre_ned_m, 2 * (ob.radius_m + extra_m), rgba)]}
    if ob.kind == VERTICAL_CYLINDER:
        top, bottom = down_span
        centre = (ob.centre_ned_m[0], ob.centre_ned_m[1], 0.5 * (top + bottom))
        d = 2 * (ob.radius_m + extra_m)
        return {"cylinders": [{"pose": _pose(centre), "size": _vec((d, d, bottom - top)),
                               "bottom_scale": 1.0, "top_scale": 1.0, "color": _color(rgba)}]}
    assert ob.kind == BOX
    size = tuple(s + 2 * extra_m for s in ob.size_ned_m)
    return {"cubes": [{"pose": _pose(ob.centre_ned_m), "size": _vec(size),
                       "color": _color(rgba)}]}


def waypoints(plan: Plan) -> list[Mapping[str, Any]]:
    """The plan's waypoints/gates (see the module docstring); [] when it has none."""
    raw = getattr(plan, "waypoints", None) or plan.problem.get("waypoints") or []
    return [w for w in raw if isinstance(w, Mapping)] if isinstance(raw, Sequence) else []


def _waypoint_position(w: Mapping[str, Any]) -> tuple[float, float, float] | None:
    p = w.get("position", w.get("position_ned_m"))
    try:
        x, y, z = (float(v) for v in p)
    except (TypeError, ValueError):
        return None
    return (x, y, z) if all(math.isfinite(v) for v in (x, y, z)) else None


def plan_scene(plan: Plan, stamp_ns: int = 0) -> tuple[str, tuple[str, ...]]:
    """The plan's SceneUpdate (JSON) in ``plan_ned``, and notes on what was left out."""
    times = np.unique(np.append(np.arange(0.0, plan.tf_s, PATH_STEP_S), plan.tf_s))
    path = np.asarray(plan.position_ned_m(times))
    frame = T.FRAME_PLAN_NED
    ents = [
        entity("plan/path", frame, stamp_ns, {"lines": [line(path, PATH_RGBA)]},
               metadata={"tf_s": f"{plan.tf_s:.4f}", "model": plan.model}),
        entity("plan/start", frame, stamp_ns, {
            "spheres": [_sphere(path[0], 0.5, START_RGBA)],
            "texts": [_text(path[0] + (0.0, 0.0, -0.8), "start")]}),
        entity("plan/goal", frame, stamp_ns, {
            "spheres": [_sphere(path[-1], 0.5, GOAL_RGBA)],
            "texts": [_text(path[-1] + (0.0, 0.0, -0.8), f"goal  t_f {plan.tf_s:.3f} s")]}),
    ]
    notes: list[str] = []
    for w in waypoints(plan):
        at = _waypoint_position(w)
        if at is None:
            notes.append(f"waypoint {w.get('index', '?')}: no position [n, e, d]; not drawn")
            continue
        kind, index = str(w.get("kind", "waypoint")), w.get("index", "?")
        when = w.get("time")
        label = f"{kind} {index}" + (f"  t {float(when):.2f} s" if isinstance(
            when, int | float) else "")
        ents.append(entity(f"plan/{kind}/{index}", frame, stamp_ns, {
            "spheres": [_sphere(at, 0.35, WAYPOINT_RGBA)],
            "texts": [_text((at[0], at[1], at[2] - 0.6), label)]},
            metadata={"kind": kind, "index": str(index)}))
    obstacles, skipped = plan_obstacles(plan.problem)
    notes += skipped
    top = float(path[:, 2].min()) - CYLINDER_ABOVE_M
    bottom = max(0.0, float(path[:, 2].max()) + 1.0)
    for ob in obstacles:
        meta = {"type": ob.kind, "clearance_m": f"{ob.clearance_m:g}"}
        ents.append(entity(f"obstacle/{ob.index}", frame, stamp_ns,
                           _obstacle_primitives(ob, 0.0, OBSTACLE_RGBA, (top, bottom)),
                           metadata=meta))
        if ob.clearance_m > 0:
            shell = _obstacle_primitives(ob, ob.clearance_m, SHELL_RGBA,
                                         (top - ob.clearance_m, bottom + ob.clearance_m))
            ents.append(entity(f"obstacle/{ob.index}/clearance", frame, stamp_ns, shell,
                               metadata=meta))
    return update(ents), tuple(notes)


def vehicle_scene(stamp_ns: int = 0) -> str:
    """An arrow along the body's x (forward), locked to ``body_frd``."""
    arrow = {"pose": _pose((0.0, 0.0, 0.0)), "shaft_length": 0.6, "shaft_diameter": 0.12,
             "head_length": 0.3, "head_diameter": 0.3, "color": _color(VEHICLE_RGBA)}
    return update([entity("vehicle", T.FRAME_BODY_FRD, stamp_ns, {"arrows": [arrow]},
                          frame_locked=True)])


def trail_segment(k: int, points_ned_m: np.ndarray, stamp_ns: int) -> str:
    """Segment ``k`` of the flown trail, (n, 3) points in ``local_ned``."""
    return update([entity(f"trail/{k}", T.FRAME_LOCAL_NED, stamp_ns,
                          {"lines": [line(points_ned_m, TRAIL_RGBA, 0.05)]})])


TRAIL_STEP_NS = 100_000_000  # a trail point every 0.1 s of vehicle time ...
TRAIL_SEGMENT_NS = 1_000_000_000  # ... and a segment every second
SceneWrite = tuple[T.Topic, int, str, str]  # topic, vehicle time ns, JSON, latch name


class Trail:
    """The flown trail: the vehicle drawn once, then a point every TRAIL_STEP_NS and a
    segment (``/scene/trail``) every TRAIL_SEGMENT_NS of vehicle time, each latched."""

    def __init__(self) -> None:
        self._vehicle_drawn = False
        self._points: list[tuple[float, float, float]] = []
        self._last_ns = -TRAIL_STEP_NS
        self._start_ns = 0
        self._segments = 0

    def point(self, vehicle_ns: int, x: float, y: float, z: float) -> list[SceneWrite]:
        out: list[SceneWrite] = []
        if not self._vehicle_drawn:
            self._vehicle_drawn = True
            out.append((T.SCENE_VEHICLE, vehicle_ns, vehicle_scene(vehicle_ns),
                        T.SCENE_VEHICLE.name))
        if vehicle_ns - self._last_ns < TRAIL_STEP_NS and vehicle_ns >= self._last_ns:
            return out
        self._last_ns = vehicle_ns
        if not self._points:
            self._start_ns = vehicle_ns
        self._points.append((x, y, z))
        if vehicle_ns - self._start_ns >= TRAIL_SEGMENT_NS:
            out += self.flush(vehicle_ns)
        return out

    def flush(self, vehicle_ns: int | None = None) -> list[SceneWrite]:
        """The points gathered as one segment; the next one starts at its last point."""
        out: list[SceneWrite] = []
        points = self._points
        if len(points) >= 2:
            k = self._segments
            self._segments += 1
            stamp_ns = self._last_ns if vehicle_ns is None else vehicle_ns
            out.append((T.SCENE_TRAIL, stamp_ns, trail_segment(k, np.asarray(points), stamp_ns),
                        f"trail/{k}"))
        self._points = points[-1:]
        self._start_ns = self._last_ns
        return out
