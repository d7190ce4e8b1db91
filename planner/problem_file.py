"""User problems from a TOML or JSON file (documented in README.md, "Problem files").

Every key is checked; anything unknown or malformed is a PlanningInputError (exit 2)
naming the key and what was expected.
"""

from __future__ import annotations

import json
import math
import tomllib
from dataclasses import fields, replace
from pathlib import Path
from typing import Any, cast

from planner.models import MODEL_NAMES, model_named
from planner.problem import (
    Box,
    Interval,
    Mesh,
    Method,
    Obstacle,
    PlanningInputError,
    Problem,
    Sphere,
    VerticalCylinder,
    Waypoint,
    WaypointKind,
    hover_to_hover,
)

TOP_KEYS = {"model", "name", "description", "start_ned_m", "goal_ned_m", "yaw_rad",
            "speed_max_m_s", "accel_max_m_s2", "jerk_max_m_s3", "state_bounds",
            "control_bounds", "control_rate_bounds", "obstacles", "wind_ned_m_s", "method",
            "clearance_m", "tf_max_s", "waypoints", "goal_yaw_rad", "point_at_ned_m"}
# the keys of each waypoint kind
WAYPOINT_KIND_KEYS = {
    "pass": {"kind", "position_ned_m", "yaw_rad"},
    "stop": {"kind", "position_ned_m", "dwell_s", "yaw_rad"},
    "gate": {"kind", "position_ned_m", "radius_m", "normal_ned", "yaw_rad"}}
WAYPOINT_KEYS = set().union(*WAYPOINT_KIND_KEYS.values())
# the keys of each obstacle type (a box: centre and edge lengths, or its two corners)
OBSTACLE_TYPE_KEYS = {
    "sphere": {"type", "centre_ned_m", "radius_m", "clearance_m"},
    "vertical-cylinder": {"type", "centre_ne_m", "radius_m", "clearance_m"},
    "box": {"type", "centre_ned_m", "size_ned_m", "min_ned_m", "max_ned_m", "clearance_m"}}
OBSTACLE_KEYS = set().union(*OBSTACLE_TYPE_KEYS.values())
# every Method field is a method key (parsed by its type, below), but the mesh, which
# is segments and degree or degrees, the tolerances, which are their own keys, and
# verbose, which is the command line's
METHOD_KEYS = ({f.name for f in fields(Method)} - {"mesh", "tolerances", "verbose"}) | {
    "segments", "degree", "degrees", "legs", "dense_tolerance", "rk_tolerance_m",
    "tf_tolerance"}
TOLERANCE_KEYS = {"dense_tolerance": "dense_excess", "rk_tolerance_m": "rk_m",
                  "tf_tolerance": "tf_change"}


def _model(name: Any) -> Any:
    if name not in MODEL_NAMES:
        raise PlanningInputError(f"model: expected one of {', '.join(MODEL_NAMES)}, "
                                 f"got {name!r}")
    return model_named(str(name))


def _vector(key: str, value: Any, n: int) -> tuple[float, ...]:
    try:
        out = tuple(float(v) for v in value)
    except (TypeError, ValueError):
        out = ()
    if len(out) != n or not all(math.isfinite(v) for v in out):
        raise PlanningInputError(f"{key}: expected {n} finite numbers, got {value!r}")
    return out


def _number(key: str, value: Any) -> float | None:
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise PlanningInputError(f"{key}: expected a number, got {value!r}")
    return float(value)


def _intervals(key: str, table: Any) -> dict[str, Interval]:
    if not isinstance(table, dict):
        raise PlanningInputError(f"{key}: expected a table of name = [lower, upper]")
    out = {}
    for name, pair in table.items():
        lo, hi = _vector(f"{key}.{name}", pair, 2)
        out[str(name)] = (lo, hi)
    return out


def _optional_numbers(data: dict[str, Any], keys: tuple[str, ...]) -> dict[str, float]:
    out = {}
    for key in keys:
        value = _number(key, data.get(key))
        if value is not None:
            out[key] = value
    return out


def problem_from_dict(data: dict[str, Any]) -> tuple[Problem, Method]:
    unknown = set(data) - TOP_KEYS
    if unknown:
        raise PlanningInputError(f"unknown key(s) {', '.join(sorted(unknown))}; expected "
                                 f"some of {', '.join(sorted(TOP_KEYS))}")
    model = _model(data.get("model", "helion"))
    for key in ("start_ned_m", "goal_ned_m"):
        if key not in data:
            raise PlanningInputError(f"missing {key} = [north, east, down] (m)")
    start = _vector("start_ned_m", data["start_ned_m"], 3)
    goal = _vector("goal_ned_m", data["goal_ned_m"], 3)
    defaults = model.default_bounds()
    state_bounds = dict(defaults.state)
    state_bounds.update(_intervals("state_bounds", data.get("state_bounds", {})))
    control_bounds = dict(defaults.control)
    control_bounds.update(_intervals("control_bounds", data.get("control_bounds", {})))
    control_rate_bounds = dict(defaults.control_rate)
    control_rate_bounds.update(_intervals("control_rate_bounds",
                                          data.get("control_rate_bounds", {})))
    raw_obstacles = data.get("obstacles", [])
    if not isinstance(raw_obstacles, list):
        raise PlanningInputError("obstacles: expected a list of tables ([[obstacles]])")
    obstacles = [_obstacle(i, ob) for i, ob in enumerate(raw_obstacles)]
    raw_waypoints = data.get("waypoints", [])
    if not isinstance(raw_waypoints, list):
        raise PlanningInputError("waypoints: expected a list of tables ([[waypoints]])")
    waypoints = tuple(_waypoint(i, wp) for i, wp in enumerate(raw_waypoints))
    wind = _vector("wind_ned_m_s", data.get("wind_ned_m_s", [0.0, 0.0, 0.0]), 3)
    yaw = _number("yaw_rad", data["yaw_rad"]) if "yaw_rad" in data else None
    heading: dict[str, Any] = {}
    if "goal_yaw_rad" in data:
        heading["goal_yaw_rad"] = _number("goal_yaw_rad", data["goal_yaw_rad"])
    if "point_at_ned_m" in data:
        if "yaw_rad" in data or "goal_yaw_rad" in data:
            raise PlanningInputError("point_at_ned_m sets both headings; drop yaw_rad and "
                                     "goal_yaw_rad")
        target = _vector("point_at_ned_m", data["point_at_ned_m"], 3)
        heading["point_at_ned_m"] = (target[0], target[1], target[2])
    try:
        problem = hover_to_hover(
            model, (start[0], start[1], start[2]), (goal[0], goal[1], goal[2]), yaw,
            state_bounds=state_bounds, control_bounds=control_bounds,
            control_rate_bounds=control_rate_bounds,
            speed_max_m_s=_number("speed_max_m_s", data.get("speed_max_m_s")),
            accel_max_m_s2=_number("accel_max_m_s2", data.get("accel_max_m_s2")),
            jerk_max_m_s3=_number("jerk_max_m_s3", data.get("jerk_max_m_s3")),
            obstacles=tuple(obstacles), waypoints=waypoints,
            wind_ned_m_s=(wind[0], wind[1], wind[2]),
            **_optional_numbers(data, ("clearance_m", "tf_max_s")), **heading,
            name=str(data.get("name", "problem")),
            description=str(data.get("description", "")))
    except RuntimeError as err:  # a trim that does not converge
        raise PlanningInputError(f"cannot trim {model.name} at the ends: {err}") from None
    method_data = data.get("method", {})
    if not isinstance(method_data, dict):
        raise PlanningInputError("method: expected a table")
    unknown = set(method_data) - METHOD_KEYS
    if unknown:
        raise PlanningInputError(f"unknown method key(s) {', '.join(sorted(unknown))}; "
                                 f"expected some of {', '.join(sorted(METHOD_KEYS))}")
    kwargs = {f.name: _method_value(f.name, str(f.type), method_data[f.name])
              for f in fields(Method) if f.name in method_data}
    tolerances = {TOLERANCE_KEYS[k]: float(_number(f"method.{k}", v) or 0.0)
                  for k, v in method_data.items() if k in TOLERANCE_KEYS}
    if tolerances:
        from planner.verdict import Tolerances

        kwargs["tolerances"] = Tolerances(**tolerances)
    mesh = (_mesh(method_data) if ({"segments", "degree", "degrees", "legs"}
                                   & set(method_data)) else None)
    if mesh is not None and mesh.legs and len(mesh.legs) != len(waypoints) + 1:
        raise PlanningInputError(
            f"method.legs: {len(mesh.legs)} legs for {len(waypoints)} waypoints; expected "
            f"{len(waypoints) + 1} (elements from the start to the first waypoint, ..., "
            f"from the last to the goal)")
    if mesh is not None and mesh.segments < len(waypoints) + 1:
        raise PlanningInputError(
            f"method: {mesh.segments} segments cannot put {len(waypoints)} waypoints at "
            f"element joints; give at least {len(waypoints) + 1} (one per leg) or no mesh")
    return problem, Method(mesh=mesh, **kwargs)


def _kind_of(what: str, table: Any, field: str, default: str | None,
             keys_of: dict[str, Any], all_keys: Any, expected: str) -> str:
    """The kind a problem file's ``table`` names in ``field``, its keys checked against
    that kind's (or, for an unknown kind, against every kind's)."""
    if not isinstance(table, dict):
        raise PlanningInputError(f"{what}: expected a table")
    kind = table.get(field, default)
    keys = keys_of.get(kind) if isinstance(kind, str) else None
    bad = set(table) - (keys or all_keys)
    if bad:
        raise PlanningInputError(f"{what}: unknown key(s) {', '.join(sorted(bad))}; "
                                 f"expected some of {', '.join(sorted(keys or all_keys))}")
    if keys is None:
        raise PlanningInputError(f"{what}.{field}: expected {expected}, got {kind!r}")
    assert isinstance(kind, str)
    return kind


def _obstacle(i: int, ob: Any) -> Obstacle:
    """``obstacles[i]`` of a problem file: a sphere, a vertical cylinder or a box."""
    kind = _kind_of(f"obstacles[{i}]", ob, "type", None, OBSTACLE_TYPE_KEYS, OBSTACLE_KEYS,
                    '"sphere", "vertical-cylinder" or "box"')
    margin = _number(f"obstacles[{i}].clearance_m", ob.get("clearance_m"))
    if kind == "box":
        return _box(i, ob, margin)
    radius = _number(f"obstacles[{i}].radius_m", ob.get("radius_m"))
    if radius is None:
        raise PlanningInputError(f"obstacles[{i}]: missing radius_m")
    if kind == "sphere":
        c3 = _vector(f"obstacles[{i}].centre_ned_m", ob.get("centre_ned_m"), 3)
        return Sphere((c3[0], c3[1], c3[2]), radius, margin)
    c2 = _vector(f"obstacles[{i}].centre_ne_m", ob.get("centre_ne_m"), 2)
    return VerticalCylinder((c2[0], c2[1]), radius, margin)


def _waypoint(i: int, wp: Any) -> Waypoint:
    """``waypoints[i]`` of a problem file: a pass-through, a stop or a gate."""
    kind = _kind_of(f"waypoints[{i}]", wp, "kind", "pass", WAYPOINT_KIND_KEYS, WAYPOINT_KEYS,
                    '"pass", "stop" or "gate"')
    pos = _vector(f"waypoints[{i}].position_ned_m", wp.get("position_ned_m"), 3)
    normal = wp.get("normal_ned")
    n3 = None if normal is None else _vector(f"waypoints[{i}].normal_ned", normal, 3)
    if kind == "gate" and "radius_m" not in wp:
        raise PlanningInputError(f"waypoints[{i}] (gate): missing radius_m")
    return Waypoint((pos[0], pos[1], pos[2]), cast(WaypointKind, kind),
                    _number(f"waypoints[{i}].dwell_s", wp.get("dwell_s", 0.0)) or 0.0,
                    _number(f"waypoints[{i}].radius_m", wp.get("radius_m")),
                    None if n3 is None else (n3[0], n3[1], n3[2]),
                    _number(f"waypoints[{i}].yaw_rad", wp.get("yaw_rad")))


def _box(i: int, ob: dict[str, Any], margin: float | None) -> Box:
    """A box from centre_ned_m and size_ned_m, or from min_ned_m and max_ned_m."""
    given = set(ob) - {"type", "clearance_m"}
    centred = given == {"centre_ned_m", "size_ned_m"}
    if not (centred or given == {"min_ned_m", "max_ned_m"}):
        raise PlanningInputError(f"obstacles[{i}] (box): expected centre_ned_m and "
                                 f"size_ned_m, or min_ned_m and max_ned_m")
    if centred:
        c = _vector(f"obstacles[{i}].centre_ned_m", ob["centre_ned_m"], 3)
        size = _vector(f"obstacles[{i}].size_ned_m", ob["size_ned_m"], 3)
    else:
        lo = _vector(f"obstacles[{i}].min_ned_m", ob["min_ned_m"], 3)
        hi = _vector(f"obstacles[{i}].max_ned_m", ob["max_ned_m"], 3)
        c = tuple(0.5 * (a + b) for a, b in zip(lo, hi, strict=True))
        size = tuple(b - a for a, b in zip(lo, hi, strict=True))
    if min(size) <= 0:
        raise PlanningInputError(f"obstacles[{i}] (box): every edge must be > 0 m (max_ned_m "
                                 f"above min_ned_m on each axis), got sizes {list(size)}")
    return Box((c[0], c[1], c[2]), (size[0], size[1], size[2]), margin)


def _method_value(key: str, kind: str, value: Any) -> Any:
    """A method key's value, checked against its Method field's type."""
    if kind == "bool" or kind == "bool | None":
        if not isinstance(value, bool):
            raise PlanningInputError(f"method.{key}: expected true or false, got {value!r}")
        return value
    if kind == "int":
        number = _number(f"method.{key}", value)
        if number is None or number != int(number):
            raise PlanningInputError(f"method.{key}: expected a whole number, got {value!r}")
        return int(number)
    if kind in ("float", "float | None"):
        return _number(f"method.{key}", value)
    if kind.startswith("tuple[str"):
        if not (isinstance(value, list) and all(isinstance(n, str) for n in value)):
            raise PlanningInputError(f"method.{key}: expected a list of state names, "
                                     f"got {value!r}")
        return tuple(value)
    if not isinstance(value, str):  # a Literal of names (transcription, solver)
        raise PlanningInputError(f"method.{key}: expected a name, got {value!r}")
    return value


def _integers(key: str, value: Any, what: str) -> tuple[int, ...]:
    """A non-empty list of integers, else a one-line error naming ``key`` and ``what``."""
    if not (isinstance(value, list) and value
            and all(isinstance(n, int) and not isinstance(n, bool) for n in value)):
        raise PlanningInputError(f"{key}: expected a list of integers, {what}, got {value!r}")
    return tuple(value)


def _mesh(method_data: dict[str, Any]) -> Mesh:
    """``segments`` x ``degree``, or ``degrees``: one per element (an hp mesh); ``legs``:
    the elements of each leg between waypoints (segments default to their sum)."""
    legs = (_integers("method.legs", method_data["legs"], "the elements of each leg")
            if "legs" in method_data else ())
    if "degrees" not in method_data:
        segments = method_data.get("segments", sum(legs) if legs else 12)
        return Mesh(int(_number("method.segments", segments) or 0),
                    int(_number("method.degree", method_data.get("degree", 5)) or 0),
                    legs=legs)
    degs = _integers("method.degrees", method_data["degrees"], "one degree per element")
    if "segments" in method_data or "degree" in method_data:
        raise PlanningInputError("method: give either degrees (one per element) or "
                                 "segments and degree, not both")
    mesh = Mesh.of_degrees(degs)
    return replace(mesh, legs=legs) if legs else mesh


def load_problem(path: str | Path) -> tuple[Problem, Method]:
    p = Path(path)
    try:
        text = p.read_text()
    except OSError as err:
        raise PlanningInputError(f"cannot read problem file {p}: {err.strerror or err}") from None
    try:
        data = json.loads(text) if p.suffix.lower() == ".json" else tomllib.loads(text)
    except (json.JSONDecodeError, tomllib.TOMLDecodeError) as err:
        kind = "JSON" if p.suffix.lower() == ".json" else "TOML"
        raise PlanningInputError(f"{p} is not valid {kind}: {err}") from None
    if not isinstance(data, dict):
        raise PlanningInputError(f"{p}: expected a table/object at the top level")
    try:
        return problem_from_dict(data)
    except PlanningInputError as err:
        raise PlanningInputError(f"{p}: {err}") from None
