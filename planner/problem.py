"""The minimum-time problem (what to solve) and the method (how), as separate frozen objects.

Problem (rockit-like): a vehicle model, the boundary states (hover trims, pinned with
their controls), box bounds on states and controls, control-rate bounds, the |V|, a and
J limits of the seed's eq. (1) (a = d|V|/dt, J = da/dt, |V| = sqrt(u^2 + v^2 + w^2)),
obstacles O(x) >= 0 and a free final time. Method: mesh (segments x degree), Galerkin
or collocation, IPOPT or SQP, smoothing width of the model's stand-ins.

Every inconsistency a user can cause raises :class:`PlanningInputError` (exit code 2)
with one line naming what was expected.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from planner.models.base import FloatArray, VehicleModel, velocity_names
from planner.pointing import POINTING_MIN_RANGE_M, end_yaws_rad
from planner.verdict import Tolerances

Interval = tuple[float, float]


class PlanningInputError(ValueError):
    """A problem that cannot be posed as given (bad names, contradicting bounds, ...)."""

    exit_code = 2


class _Round:
    """What a sphere and a vertical cylinder share: a radius, and a clearance row from
    their squared clearance."""

    radius_m: float

    def clearance_sq(self, p: Any, margin_m: float = 0.0) -> Any:
        raise NotImplementedError

    def clearance_row(self, p: Any, margin_m: float, pad_m: float = 0.0) -> Any:
        """The NLP's clearance row (>= 0 outside the margin plus ``pad_m``), scaled by
        (r + margin)^2."""
        return self.clearance_sq(p, margin_m + pad_m) / (self.radius_m + margin_m) ** 2

    @property
    def size_m(self) -> float:
        """The length a clearance shortfall is relative to (the dense check's excess)."""
        return self.radius_m


@dataclass(frozen=True)
class Sphere(_Round):
    """Keep-out ball: |p - centre| >= radius + margin (NED, m). ``clearance_m`` is this
    obstacle's margin; None takes the problem's ``clearance_m``."""

    centre_ned_m: tuple[float, float, float]
    radius_m: float
    clearance_m: float | None = None

    def clearance_sq(self, p: Any, margin_m: float = 0.0) -> Any:
        """|p - c|^2 - (r + margin)^2 (>= 0 outside); ``p`` rows of (north, east, down)."""
        c = self.centre_ned_m
        r = self.radius_m + margin_m
        return (p[0] - c[0]) ** 2 + (p[1] - c[1]) ** 2 + (p[2] - c[2]) ** 2 - r ** 2


    def distance_m(self, p: FloatArray) -> FloatArray:
        """Distance from the surface (negative inside) of points ``p`` (m, 3)."""
        return np.asarray(np.linalg.norm(np.asarray(p)[:, 0:3] - np.asarray(self.centre_ned_m),
                                         axis=1) - self.radius_m)

    def describe(self) -> str:
        c = self.centre_ned_m
        return f"sphere r {self.radius_m:g} m at ({c[0]:g}, {c[1]:g}, {c[2]:g})"

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {"type": "sphere", "centre_ned_m": list(self.centre_ned_m),
                               "radius_m": self.radius_m}
        if self.clearance_m is not None:
            out["clearance_m"] = self.clearance_m
        return out


@dataclass(frozen=True)
class VerticalCylinder(_Round):
    """Keep-out vertical cylinder of infinite height around (north, east): a tower, a pole."""

    centre_ne_m: tuple[float, float]
    radius_m: float
    clearance_m: float | None = None

    def clearance_sq(self, p: Any, margin_m: float = 0.0) -> Any:
        c = self.centre_ne_m
        r = self.radius_m + margin_m
        return (p[0] - c[0]) ** 2 + (p[1] - c[1]) ** 2 - r ** 2


    def distance_m(self, p: FloatArray) -> FloatArray:
        """Horizontal distance from the surface (negative inside) of points ``p`` (m, 3)."""
        return np.asarray(np.linalg.norm(np.asarray(p)[:, 0:2] - np.asarray(self.centre_ne_m),
                                         axis=1) - self.radius_m)

    def describe(self) -> str:
        c = self.centre_ne_m
        return f"vertical cylinder r {self.radius_m:g} m at ({c[0]:g}, {c[1]:g})"

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {"type": "vertical-cylinder", "centre_ne_m": list(self.centre_ne_m),
                               "radius_m": self.radius_m}
        if self.clearance_m is not None:
            out["clearance_m"] = self.clearance_m
        return out


# A box's NLP row is a smooth maximum (log-sum-exp) of its six signed face distances,
# which IPOPT can differentiate everywhere (the exact distance to a box has kinks at its
# faces' edges), shifted so that its zero set lies outside the sharp inflated box: 5 cm
# beyond a face, 3.0 cm beyond an edge, 1.9 cm beyond a corner (log-sum-exp exceeds the
# max by at most its length x ln 6). The validation measures the exact distance.
BOX_ROUNDING_M = 0.05


@dataclass(frozen=True)
class Box:
    """Keep-out axis-aligned box (a building): centre and edge lengths, NED (m). A
    building on the ground at down 0, 20 m tall: ``centre_ned_m[2] = -10``,
    ``size_ned_m[2] = 20``."""

    centre_ned_m: tuple[float, float, float]
    size_ned_m: tuple[float, float, float]
    clearance_m: float | None = None

    @property
    def half_m(self) -> tuple[float, float, float]:
        return (0.5 * self.size_ned_m[0], 0.5 * self.size_ned_m[1], 0.5 * self.size_ned_m[2])

    @property
    def min_ned_m(self) -> FloatArray:
        return np.asarray(self.centre_ned_m) - np.asarray(self.half_m)

    @property
    def max_ned_m(self) -> FloatArray:
        return np.asarray(self.centre_ned_m) + np.asarray(self.half_m)

    @property
    def size_m(self) -> float:
        """The length a clearance shortfall is relative to: the smallest half edge."""
        return min(self.half_m)

    def clearance_row(self, p: Any, margin_m: float, pad_m: float = 0.0) -> Any:
        """The NLP's clearance row: (smooth max of the six face distances of the box
        grown by margin + pad) - BOX_ROUNDING_M, over (smallest half edge + margin);
        >= 0 only outside the grown box. ``p`` rows of (north, east, down): CasADi or
        NumPy."""
        length = BOX_ROUNDING_M / math.log(6.0)
        q: list[Any] = []
        for i in range(3):
            h = self.half_m[i] + margin_m + pad_m
            q += [(p[i] - self.centre_ned_m[i]) - h, (self.centre_ned_m[i] - p[i]) - h]
        fmax: Any
        exp: Any
        log: Any
        if isinstance(p[0], int | float | np.floating | np.ndarray):
            fmax, exp, log = np.maximum, np.exp, np.log
        else:
            import casadi as ca

            fmax, exp, log = ca.fmax, ca.exp, ca.log
        top = q[0]
        for qj in q[1:]:
            top = fmax(top, qj)
        # the largest term taken out, so that exp never overflows (the derivative of the
        # whole through ``top`` is zero: the expression is the log-sum-exp for any top)
        total = exp((q[0] - top) / length)
        for qj in q[1:]:
            total = total + exp((qj - top) / length)
        return (top + length * log(total) - BOX_ROUNDING_M) / (self.size_m + margin_m)

    def distance_m(self, p: FloatArray) -> FloatArray:
        """Exact signed distance from the surface (negative inside) of points ``p`` (m, 3)."""
        q = np.abs(np.asarray(p)[:, 0:3] - np.asarray(self.centre_ned_m)) - np.asarray(self.half_m)
        outside = np.linalg.norm(np.maximum(q, 0.0), axis=1)
        return np.asarray(outside + np.minimum(np.max(q, axis=1), 0.0))

    def describe(self) -> str:
        c, s = self.centre_ned_m, self.size_ned_m
        return f"box {s[0]:g} x {s[1]:g} x {s[2]:g} m at ({c[0]:g}, {c[1]:g}, {c[2]:g})"

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {"type": "box", "centre_ned_m": list(self.centre_ned_m),
                               "size_ned_m": list(self.size_ned_m)}
        if self.clearance_m is not None:
            out["clearance_m"] = self.clearance_m
        return out


def obstacle_from_dict(data: Mapping[str, Any]) -> Sphere | VerticalCylinder | Box:
    """The obstacle of a plan file's (or problem's ``to_dict``) entry."""
    margin = data.get("clearance_m")
    margin = None if margin is None else float(margin)
    if data.get("type") == "sphere":
        c = data["centre_ned_m"]
        return Sphere((float(c[0]), float(c[1]), float(c[2])), float(data["radius_m"]), margin)
    if data.get("type") == "box":
        c, s = data["centre_ned_m"], data["size_ned_m"]
        return Box((float(c[0]), float(c[1]), float(c[2])),
                   (float(s[0]), float(s[1]), float(s[2])), margin)
    c = data["centre_ne_m"]
    return VerticalCylinder((float(c[0]), float(c[1])), float(data["radius_m"]), margin)


Obstacle = Sphere | VerticalCylinder | Box
# the NLP's obstacle rows keep this beyond the margin (the chord between check points);
# an end state must clear it too, or the end node's row could not hold
OBSTACLE_PAD_M = 0.01


WaypointKind = Literal["pass", "stop", "gate"]
WAYPOINT_KINDS: tuple[str, ...] = ("pass", "stop", "gate")


@dataclass(frozen=True)
class Waypoint:
    """A point the path visits, in order, at an element joint of the mesh; the time it
    is reached is an unknown of the solve.

    ``pass``: through ``position_ned_m`` (speed and direction free); ``stop``: hover
    there (the model's hover trim), then for ``dwell_s``; ``gate``: within ``radius_m``
    of the point, and with ``normal_ned`` through the gate's disc (that radius about the
    point, in the plane normal to it), moving along the normal. ``yaw_rad``: the heading
    there (NED, 0 north, clockwise positive; a stop hovers at it), free when None.
    """

    position_ned_m: tuple[float, float, float]
    kind: WaypointKind = "pass"
    dwell_s: float = 0.0
    radius_m: float | None = None
    normal_ned: tuple[float, float, float] | None = None
    yaw_rad: float | None = None

    @property
    def unit_normal(self) -> FloatArray | None:
        if self.normal_ned is None:
            return None
        n = np.asarray(self.normal_ned, dtype=float)
        return np.asarray(n / np.linalg.norm(n))

    def describe(self) -> str:
        p = self.position_ned_m
        at = f"({p[0]:g}, {p[1]:g}, {p[2]:g})"
        yaw = "" if self.yaw_rad is None else f", yaw {self.yaw_rad:g} rad"
        if self.kind == "gate":
            return f"gate r {self.radius_m:g} m at {at}" + (
                "" if self.normal_ned is None else " with a normal") + yaw
        if self.kind == "stop":
            return f"stop at {at}" + (f", {self.dwell_s:g} s dwell" if self.dwell_s else "") \
                + yaw
        return f"pass-through at {at}" + yaw

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {"kind": self.kind, "position_ned_m": list(self.position_ned_m)}
        if self.kind == "stop":
            out["dwell_s"] = self.dwell_s
        if self.radius_m is not None:
            out["radius_m"] = self.radius_m
        if self.normal_ned is not None:
            out["normal_ned"] = list(self.normal_ned)
        if self.yaw_rad is not None:
            out["yaw_rad"] = self.yaw_rad
        return out


def waypoint_from_dict(data: Mapping[str, Any]) -> Waypoint:
    """The waypoint of a plan file's (or problem's ``to_dict``) entry."""
    p = data["position_ned_m"]
    n = data.get("normal_ned")
    r = data.get("radius_m")
    yaw = data.get("yaw_rad")
    return Waypoint((float(p[0]), float(p[1]), float(p[2])), data.get("kind", "pass"),
                    float(data.get("dwell_s", 0.0)), None if r is None else float(r),
                    None if n is None else (float(n[0]), float(n[1]), float(n[2])),
                    None if yaw is None else float(yaw))


@dataclass(frozen=True)
class Mesh:
    """``segments`` LGL elements of ``degree`` each (degree + 1 nodes, ends shared).

    ``segments == 1`` is the seed's one global polynomial. ``degrees``, when given, is one
    degree per element (an hp mesh: higher degree where the solution is hardest to
    resolve) and ``degree`` is then only their largest. Node count: sum of the element
    degrees + 1. ``legs``: with waypoints, the elements of each leg between them (a
    waypoint sits at the joint after its leg's elements); empty: the planner shares the
    elements out by the guess's time in each leg.
    """

    segments: int
    degree: int
    degrees: tuple[int, ...] = ()
    legs: tuple[int, ...] = ()

    @property
    def element_degrees(self) -> tuple[int, ...]:
        return self.degrees or (self.degree,) * self.segments

    @property
    def node_count(self) -> int:
        return sum(self.element_degrees) + 1

    @staticmethod
    def of_degrees(degrees: tuple[int, ...] | list[int]) -> Mesh:
        """An hp mesh, one degree per element."""
        degs = tuple(int(n) for n in degrees)
        if not degs or min(degs) < 2:
            raise PlanningInputError(f"mesh degrees {list(degs)}: expected at least one "
                                     f"element, and every element degree must be >= 2")
        return Mesh(len(degs), max(degs), degs if len(set(degs)) > 1 else ())

    def describe(self) -> str:
        """``12 x 5``, or the degrees of an hp mesh: ``[8, 5, 5, 8]``."""
        if not self.degrees:
            return f"{self.segments} x {self.degree}"
        return "[" + ", ".join(str(n) for n in self.degrees) + "]"

    def __post_init__(self) -> None:
        if self.segments < 1 or self.degree < 2:
            raise PlanningInputError(
                f"mesh needs segments >= 1 and degree >= 2, got {self.segments} x {self.degree}")
        if self.degrees and (len(self.degrees) != self.segments or min(self.degrees) < 2
                             or max(self.degrees) != self.degree):
            raise PlanningInputError(
                f"mesh degrees {list(self.degrees)}: expected {self.segments} degrees, each "
                f">= 2, the largest equal to degree {self.degree} (use Mesh.of_degrees)")
        if self.legs and (sum(self.legs) != self.segments or min(self.legs) < 1):
            raise PlanningInputError(
                f"mesh legs {list(self.legs)}: expected elements per leg, each >= 1, "
                f"{self.segments} in all")


def _opt(default: Any, help_text: str) -> Any:
    """A Method field that is also a command-line option and a problem-file key."""
    return field(default=default, metadata={"cli": help_text})


@dataclass(frozen=True)
class Method:
    """How to transcribe and solve. Defaults are what ``mintraj plan`` uses."""

    mesh: Mesh | None = None           # None: the planner picks the first mesh from the
    #                                    problem and refines it to the tolerances; given:
    #                                    solved on that mesh only (pinned)
    tolerances: Tolerances = field(default_factory=Tolerances)  # what a valid plan meets
    # Every field with a ``cli`` help is an option of `mintraj plan` (--name-with-dashes,
    # planner/cli.py) and a key of a problem file's [method] (planner/problem_file.py):
    # a new option is one field here.
    transcription: Literal["galerkin", "collocation"] = _opt(
        "galerkin", "the seed's continuous Galerkin form, or plain LGL collocation")
    solver: Literal["ipopt", "sqp"] = _opt("ipopt", "IPOPT, or CasADi's SQP (does not "
                                                    "converge here: docs/planner.md)")
    smoothing_m_s: float = _opt(0.02, "width of the model's smooth stand-ins")
    dense_points: int = _opt(0, "check points per node interval in every element from the "
                                "start (the bound exchange adds more where a bound is "
                                "exceeded)")
    exchange_rounds: int = _opt(6, "re-solves that add check points where a bound is "
                                   "exceeded")
    exchange_threshold: float = _opt(0.005, "add check points where a bound is exceeded by "
                                            "more than this (relative)")
    max_meshes: int = _opt(4, "meshes the self-refinement may try")
    max_nodes: int = _opt(200, "the most nodes a refined mesh may have")
    moving_mesh: bool = _opt(True, "element durations are unknowns (joints find the "
                                   "switches of a bang-bang jerk)")
    align_joints: bool = _opt(True, "start the joints at the guess's jerk switches")
    continuous_controls: bool | None = None  # None: continuous iff control rates bounded
    kink_weight: float = _opt(0.0, "objective price per (m/s)^2 of position-derivative "
                                   "jump at element joints (Galerkin)")
    modal_weight: float = _opt(0.0, "objective price on each element's highest Legendre "
                                    "mode of the scaled states (damps wiggle between nodes)")
    c1_states: tuple[str, ...] = _opt((), "states whose time derivative is also continuous "
                                          "at element joints (comma-separated; two passes)")
    c1_controls: bool = _opt(False, "control slopes continuous at joints too (needs "
                                    "continuous controls: control-rate bounds)")
    node_speed_rows: bool = _opt(False, "bound the velocity polynomials' a and J at the "
                                        "element nodes too")
    end_jerk_lifted: bool = _opt(False, "V'' at the hover ends as unknowns (lets finer end "
                                        "elements converge)")
    max_iterations: int = _opt(1000, "IPOPT iterations per stage")
    max_wall_time_s: float | None = _opt(None, "IPOPT gives up (not converged) on a stage "
                                               "after this many seconds")
    tolerance: float = _opt(1e-8, "IPOPT's tolerance")
    verbose: bool = False

    def __post_init__(self) -> None:
        if self.transcription not in ("galerkin", "collocation"):
            raise PlanningInputError(f"transcription must be galerkin or collocation, "
                                     f"got {self.transcription!r}")
        if self.solver not in ("ipopt", "sqp"):
            raise PlanningInputError(f"solver must be ipopt or sqp, got {self.solver!r}")
        if not (self.smoothing_m_s > 0 and math.isfinite(self.smoothing_m_s)):
            raise PlanningInputError(f"smoothing must be > 0 m/s, got {self.smoothing_m_s}")
        if not (isinstance(self.c1_states, tuple)
                and all(isinstance(n, str) for n in self.c1_states)):
            raise PlanningInputError(f"c1_states must be a tuple of state names, got "
                                     f"{self.c1_states!r}")
        for key in ("dense_points", "exchange_rounds"):
            if getattr(self, key) < 0:
                raise PlanningInputError(f"{key} must be >= 0, got {getattr(self, key)}")
        for key in ("max_meshes", "max_nodes", "max_iterations"):
            if getattr(self, key) < 1:
                raise PlanningInputError(f"{key} must be >= 1, got {getattr(self, key)}")
        for key in ("tolerance", "max_wall_time_s"):
            value = getattr(self, key)
            if value is not None and not (value > 0 and math.isfinite(value)):
                raise PlanningInputError(f"{key} must be > 0, got {value}")
        if not (self.kink_weight >= 0 and math.isfinite(self.kink_weight)):
            raise PlanningInputError(f"kink_weight must be >= 0, got {self.kink_weight}")
        if not (self.modal_weight >= 0 and math.isfinite(self.modal_weight)):
            raise PlanningInputError(f"modal_weight must be >= 0, got {self.modal_weight}")
        if not self.exchange_threshold > 0:
            raise PlanningInputError(f"exchange_threshold must be > 0, got "
                                     f"{self.exchange_threshold}")


@dataclass(frozen=True, eq=False)
class Problem:
    """Minimum time from ``start_state`` to ``goal_state``; arrays in the model's name order.

    ``start_control``/``goal_control`` pin the end controls (hover trim) when given.
    Bounds are (lower, upper) per name, +-inf for one-sided; a missing name is free.
    ``control_rate_bounds`` in units per second. The kinematic limits (None = none):
    ``speed_max_m_s`` on |V|, ``accel_max_m_s2`` on |a|, ``jerk_max_m_s3`` on |J|.
    ``point_at_ned_m``: the nose held on that point all the way (planner.pointing).
    """

    model: VehicleModel
    start_state: FloatArray
    goal_state: FloatArray
    start_control: FloatArray | None = None
    goal_control: FloatArray | None = None
    state_bounds: Mapping[str, Interval] = field(default_factory=dict)
    control_bounds: Mapping[str, Interval] = field(default_factory=dict)
    control_rate_bounds: Mapping[str, Interval] = field(default_factory=dict)
    speed_max_m_s: float | None = None
    accel_max_m_s2: float | None = None
    jerk_max_m_s3: float | None = None
    obstacles: tuple[Obstacle, ...] = ()
    waypoints: tuple[Waypoint, ...] = ()  # visited in order between start and goal
    wind_ned_m_s: tuple[float, float, float] = (0.0, 0.0, 0.0)
    tf_max_s: float = 3600.0
    clearance_m: float = 1.0           # obstacle margin where an obstacle gives none
    point_at_ned_m: tuple[float, float, float] | None = None
    name: str = "problem"
    description: str = ""

    def __post_init__(self) -> None:
        check_problem(self)

    @property
    def velocity_names(self) -> tuple[str, str, str]:
        """The three velocity states whose norm is |V| (body u, v, w for HeLion)."""
        return velocity_names(self.model)

    def margin_m(self, obstacle: Obstacle) -> float:
        """The clearance margin an obstacle is kept at (its own, else the problem's)."""
        return self.clearance_m if obstacle.clearance_m is None else obstacle.clearance_m

    @property
    def distance_m(self) -> float:
        return float(np.linalg.norm(self.goal_state[0:3] - self.start_state[0:3]))

    def kinematic_limits(self) -> tuple[float, float, float] | None:
        """(|V|, a, J) limits when all three are set, else None."""
        v, a, j = self.speed_max_m_s, self.accel_max_m_s2, self.jerk_max_m_s3
        if v is None or a is None or j is None:
            return None
        return float(v), float(a), float(j)

    def stop_sections_m(self) -> list[float]:
        """The length of the polyline through the pass-through and stop waypoints (gates
        relax it) between consecutive rests (start, stops, goal): every path is at least
        that long between them."""
        out, length = [], 0.0
        last = np.asarray(self.start_state[0:3], dtype=float)
        for wp in self.waypoints:
            if wp.kind == "gate":
                continue
            p = np.asarray(wp.position_ned_m, dtype=float)
            length += float(np.linalg.norm(p - last))
            last = p
            if wp.kind == "stop":
                out.append(length)
                length = 0.0
        out.append(length + float(np.linalg.norm(self.goal_state[0:3] - last)))
        return out

    def kinematic_bound_s(self) -> float | None:
        """The jerk-limited rest-to-rest time over the straight distance, or with
        waypoints over each rest-to-rest section's polyline (:meth:`stop_sections_m`): a
        lower bound on t_f when all three limits are set and the ends are hovers; else
        None."""
        from planner.kinematics import rest_to_rest_time_s

        limits = self.kinematic_limits()
        if limits is None:
            return None
        sections = self.stop_sections_m() if self.waypoints else [self.distance_m]
        if min(sections) <= 0:
            return None
        return (sum(rest_to_rest_time_s(d, *limits) for d in sections)
                + sum(wp.dwell_s for wp in self.waypoints))

    def to_dict(self) -> dict[str, Any]:
        """Bounds and limits as solved (the plan file's ``"problem"``)."""
        def opt(v: float | None) -> float | None:
            return None if v is None else float(v)

        return {
            "name": self.name,
            "description": self.description,
            "model": self.model.name,
            "start_state": np.asarray(self.start_state).tolist(),
            "goal_state": np.asarray(self.goal_state).tolist(),
            "start_control": None if self.start_control is None
            else np.asarray(self.start_control).tolist(),
            "goal_control": None if self.goal_control is None
            else np.asarray(self.goal_control).tolist(),
            "state_bounds": {k: list(v) for k, v in self.state_bounds.items()},
            "control_bounds": {k: list(v) for k, v in self.control_bounds.items()},
            "control_rate_bounds_per_s": {k: list(v) for k, v in
                                          self.control_rate_bounds.items()},
            "speed_max_m_s": opt(self.speed_max_m_s),
            "accel_max_m_s2": opt(self.accel_max_m_s2),
            "jerk_max_m_s3": opt(self.jerk_max_m_s3),
            "obstacles": [{**o.to_dict(), "clearance_m": self.margin_m(o)}
                          for o in self.obstacles],
            **({"waypoints": [wp.to_dict() for wp in self.waypoints]}
               if self.waypoints else {}),
            "clearance_m": self.clearance_m,
            **({"point_at_ned_m": [float(v) for v in self.point_at_ned_m]}
               if self.point_at_ned_m is not None else {}),
            "tf_max_s": self.tf_max_s,
            "wind_ned_m_s": list(self.wind_ned_m_s),
            "kinematic_bound_s": self.kinematic_bound_s(),
        }


def hover_to_hover(model: VehicleModel, start_ned_m: tuple[float, float, float],
                   goal_ned_m: tuple[float, float, float], yaw_rad: float | None = None,
                   **kwargs: Any) -> Problem:
    """Rest to rest between two hover trims (states and controls pinned), heading
    ``yaw_rad`` (default 0, north) at the start and ``goal_yaw_rad`` (default: the same)
    at the goal; with ``point_at_ned_m``, both the headings that point at it
    (planner.pointing), so neither heading may be given then.

    Table 3 (the model's ``default_bounds``) applies unless ``state_bounds``,
    ``control_bounds`` or ``control_rate_bounds`` are given.
    """
    goal_yaw = kwargs.pop("goal_yaw_rad", None)
    target = kwargs.get("point_at_ned_m")
    if target is not None and (yaw_rad is not None or goal_yaw is not None):
        raise PlanningInputError("point_at_ned_m sets both headings; drop yaw_rad and "
                                 "goal_yaw_rad")
    yaw_rad = 0.0 if yaw_rad is None else float(yaw_rad)
    goal_yaw = yaw_rad if goal_yaw is None else float(goal_yaw)
    if goal_yaw != yaw_rad and not steers_heading(model):
        raise PlanningInputError(f"goal_yaw_rad: model {model.name} cannot turn; expected "
                                 f"the start's heading {yaw_rad:g} rad or a model that can")
    headed = [i for i, w in enumerate(kwargs.get("waypoints", ())) if w.yaw_rad is not None]
    if headed and target is not None:
        raise PlanningInputError(f"waypoints[{headed[0]}].yaw_rad: point_at_ned_m sets every "
                                 "heading; drop the waypoints' yaw_rad")
    if headed and not steers_heading(model):
        raise PlanningInputError(f"waypoints[{headed[0]}].yaw_rad: model {model.name} cannot "
                                 "turn; expected no yaw_rad or a model that can")
    if target is not None:
        corners = [start_ned_m, *(w.position_ned_m for w in kwargs.get("waypoints", ())),
                   goal_ned_m]
        check_pointing(model, corners, target)
        yaw_rad, goal_yaw = end_yaws_rad(corners, target)
    t0 = model.hover_trim(start_ned_m, yaw_rad)
    t1 = model.hover_trim(goal_ned_m, goal_yaw)
    defaults = model.default_bounds()
    kwargs.setdefault("state_bounds", dict(defaults.state))
    kwargs.setdefault("control_bounds", dict(defaults.control))
    kwargs.setdefault("control_rate_bounds", dict(defaults.control_rate))
    # A model whose controls are not held at trim in a hover (the point mass: its control
    # is the jerk, which a rest-to-rest optimum switches at t = 0) says so.
    pin = model.pin_trim_controls
    return Problem(model=model, start_state=t0.state, goal_state=t1.state,
                   start_control=t0.control if pin else None,
                   goal_control=t1.control if pin else None, **kwargs)


def steers_heading(model: VehicleModel) -> bool:
    """Whether the model's heading psi can change (the point mass carries it, constant)."""
    return "psi" in model.state_names and model.steers_heading


def check_pointing(model: VehicleModel, corners: list[Any], target: Any) -> None:
    """Raise PlanningInputError where ``point_at_ned_m`` cannot be planned."""
    if not steers_heading(model):
        raise PlanningInputError(f"point_at_ned_m: model {model.name} has no heading (psi) "
                                 f"to point; expected helion or quadrotor")
    t = np.asarray(target, dtype=float)
    if t.shape != (3,) or not np.all(np.isfinite(t)):
        raise PlanningInputError("point_at_ned_m: expected [north, east, down] (m)")
    for i, c in enumerate(corners):
        if math.hypot(c[0] - t[0], c[1] - t[1]) < POINTING_MIN_RANGE_M:
            what = ("start" if i == 0 else "goal" if i == len(corners) - 1
                    else f"waypoints[{i - 1}]")
            raise PlanningInputError(
                f"point_at_ned_m {t.tolist()}: the {what} is within {POINTING_MIN_RANGE_M:g} m "
                f"of it horizontally, where its bearing is undefined; move one of them")


def _check_interval(what: str, name: str, iv: Any) -> Interval:
    try:
        lo, hi = float(iv[0]), float(iv[1])
    except (TypeError, ValueError, IndexError):
        raise PlanningInputError(f"{what} {name!r}: expected [lower, upper], got {iv!r}") from None
    if math.isnan(lo) or math.isnan(hi) or lo >= hi:
        raise PlanningInputError(f"{what} {name!r}: expected lower < upper, got [{lo}, {hi}]")
    return lo, hi


def check_problem(p: Problem) -> None:
    """Raise PlanningInputError naming the first inconsistency."""
    m = p.model
    nx, nu = len(m.state_names), len(m.control_names)
    for label, arr, n in (("start_state", p.start_state, nx), ("goal_state", p.goal_state, nx),
                          ("start_control", p.start_control, nu),
                          ("goal_control", p.goal_control, nu)):
        if arr is None:
            continue
        a = np.asarray(arr, dtype=float)
        if a.shape != (n,) or not np.all(np.isfinite(a)):
            raise PlanningInputError(f"{label}: expected {n} finite values, got shape {a.shape}")
    for what, bounds, names in (("state bound", p.state_bounds, m.state_names),
                                ("control bound", p.control_bounds, m.control_names),
                                ("control-rate bound", p.control_rate_bounds, m.control_names)):
        for name, iv in bounds.items():
            if name not in names:
                raise PlanningInputError(
                    f"{what} for unknown name {name!r}; {m.name} has {', '.join(names)}")
            _check_interval(what, name, iv)
    for name, iv in p.control_rate_bounds.items():
        if not iv[0] <= 0.0 <= iv[1]:
            raise PlanningInputError(
                f"control-rate bound {name!r} {list(iv)} excludes 0, but the ends are at rest")
    for label, state in (("start", p.start_state), ("goal", p.goal_state)):
        for i, name in enumerate(m.state_names):
            if name in p.state_bounds:
                lo, hi = p.state_bounds[name]
                if not lo <= state[i] <= hi:
                    raise PlanningInputError(
                        f"{label} state {name} = {state[i]:.6g} lies outside its bound "
                        f"[{lo}, {hi}]")
    for label, ctrl in (("start", p.start_control), ("goal", p.goal_control)):
        if ctrl is None:
            continue
        for i, name in enumerate(m.control_names):
            if name in p.control_bounds:
                lo, hi = p.control_bounds[name]
                if not lo <= ctrl[i] <= hi:
                    raise PlanningInputError(
                        f"{label} control {name} = {ctrl[i]:.6g} lies outside its bound "
                        f"[{lo}, {hi}]")
    for label, value in (("speed_max_m_s", p.speed_max_m_s),
                         ("accel_max_m_s2", p.accel_max_m_s2),
                         ("jerk_max_m_s3", p.jerk_max_m_s3)):
        if value is not None and not (math.isfinite(value) and value > 0):
            raise PlanningInputError(f"{label} must be a positive number, got {value}")
    vel = p.velocity_names
    if any(n not in m.state_names for n in vel):
        raise PlanningInputError(f"model {m.name} lacks the velocity states {vel}")
    if p.distance_m <= 0 and not p.waypoints:
        raise PlanningInputError("start and goal positions coincide; nothing to plan")
    if not (p.clearance_m >= 0 and math.isfinite(p.clearance_m)):
        raise PlanningInputError(f"clearance_m must be >= 0 m, got {p.clearance_m}")
    for ob in p.obstacles:
        if isinstance(ob, Box):
            if not all(s > 0 and math.isfinite(s) for s in ob.size_ned_m):
                raise PlanningInputError(f"box size_ned_m must be three edge lengths > 0, "
                                         f"got {list(ob.size_ned_m)}")
        elif not (ob.radius_m > 0 and math.isfinite(ob.radius_m)):
            raise PlanningInputError(f"obstacle radius must be > 0, got {ob.radius_m}")
        if ob.clearance_m is not None and not (ob.clearance_m >= 0
                                               and math.isfinite(ob.clearance_m)):
            raise PlanningInputError(f"obstacle clearance_m must be >= 0 m, got "
                                     f"{ob.clearance_m} ({ob.describe()})")
        margin = p.margin_m(ob)
        for label, state in (("start", p.start_state), ("goal", p.goal_state)):
            if float(ob.clearance_row(np.asarray(state[0:3], dtype=float), margin,
                                      OBSTACLE_PAD_M)) <= 0:
                raise PlanningInputError(
                    f"the {label} position lies inside {ob.describe()} or its "
                    f"{margin:g} m clearance margin; move it or lower clearance_m")
    if not (p.tf_max_s > 0 and math.isfinite(p.tf_max_s)):
        raise PlanningInputError(f"tf_max_s must be > 0, got {p.tf_max_s}")
    check_waypoints(p)


def check_waypoints(p: Problem) -> None:
    """Raise PlanningInputError naming the first waypoint that cannot be flown."""
    last = np.asarray(p.start_state[0:3], dtype=float)
    names = p.model.state_names
    for i, wp in enumerate(p.waypoints):
        what = f"waypoints[{i}] ({wp.kind})"
        if wp.kind not in WAYPOINT_KINDS:
            raise PlanningInputError(f"waypoints[{i}].kind: expected pass, stop or gate, "
                                     f"got {wp.kind!r}")
        pos = np.asarray(wp.position_ned_m, dtype=float)
        if pos.shape != (3,) or not np.all(np.isfinite(pos)):
            raise PlanningInputError(f"{what}: position_ned_m must be 3 finite numbers")
        if wp.kind == "gate":
            if wp.radius_m is None or not (wp.radius_m > 0 and math.isfinite(wp.radius_m)):
                raise PlanningInputError(f"{what}: radius_m must be > 0 m, got {wp.radius_m}")
            if wp.normal_ned is not None and not (
                    np.all(np.isfinite(wp.normal_ned)) and np.linalg.norm(wp.normal_ned) > 0):
                raise PlanningInputError(f"{what}: normal_ned must be a nonzero direction, "
                                         f"got {list(wp.normal_ned)}")
        elif wp.radius_m is not None or wp.normal_ned is not None:
            raise PlanningInputError(f"{what}: radius_m and normal_ned are a gate's; make it "
                                     f"kind = \"gate\" or drop them")
        if wp.kind != "stop" and wp.dwell_s != 0.0:
            raise PlanningInputError(f"{what}: dwell_s is a stop's; make it kind = \"stop\"")
        if not (wp.dwell_s >= 0 and math.isfinite(wp.dwell_s)):
            raise PlanningInputError(f"{what}: dwell_s must be >= 0 s, got {wp.dwell_s}")
        for k, name in enumerate(("px", "py", "pz")):
            if name in names and name in p.state_bounds:
                lo, hi = p.state_bounds[name]
                if not lo <= pos[k] <= hi:
                    raise PlanningInputError(f"{what} at {pos.tolist()}: {name} = {pos[k]:g} "
                                             f"lies outside its bound [{lo}, {hi}]: "
                                             f"unreachable")
        for ob in p.obstacles:
            margin = p.margin_m(ob)
            if float(ob.clearance_row(pos, margin, OBSTACLE_PAD_M)) <= 0:
                raise PlanningInputError(
                    f"{what} at {pos.tolist()} lies inside {ob.describe()} or its "
                    f"{margin:g} m clearance margin; move it or lower clearance_m")
        if float(np.linalg.norm(pos - last)) < 1e-3:
            raise PlanningInputError(f"{what} at {pos.tolist()} coincides with the point "
                                     f"before it; expected distinct consecutive points")
        last = pos
    if p.waypoints and float(np.linalg.norm(p.goal_state[0:3] - last)) < 1e-3:
        raise PlanningInputError("the goal coincides with the last waypoint; expected "
                                 "distinct consecutive points")
