"""The plan: a planned trajectory as piecewise LGL polynomials, and its JSON file.

This is the seam between the planner and everything downstream (converter, SITL
feed-forward, replay). A plan file is self-describing JSON (``mintraj-plan/1``, see
README.md); any reader rebuilds the continuous trajectory by barycentric Lagrange
interpolation at each segment's ``tau`` without mintraj.

Frames and units: positions ``px, py, pz`` are local NED in metres, time in seconds from
the start of the plan, angles in radians. Velocity and acceleration of the *plan* are
the time derivatives of its position polynomials (NED), so position, velocity and
acceleration sampled at one instant always agree with each other.
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from planner import lgl

FloatArray = NDArray[np.float64]
PLAN_FORMAT = "mintraj-plan/1"
POSITION_NAMES = ("px", "py", "pz")
YAW_NAME = "psi"


class PlanFileError(ValueError):
    """A plan file that cannot be read or does not follow ``mintraj-plan/1``."""

    exit_code = 2


@dataclass(frozen=True, eq=False)
class Segment:
    """One polynomial piece: N_k + 1 LGL nodes on [-1, 1] mapped onto [t_s[0], t_s[-1]].

    ``tau`` (n+1,), ``t_s`` (n+1,) node times in s, ``states`` (n+1, nx), ``controls``
    (n+1, nu), rows in node order, columns in the plan's name order.
    """

    tau: FloatArray
    t_s: FloatArray
    states: FloatArray
    controls: FloatArray

    @property
    def t0_s(self) -> float:
        return float(self.t_s[0])

    @property
    def t1_s(self) -> float:
        return float(self.t_s[-1])

    def to_tau(self, t_s: FloatArray) -> FloatArray:
        return np.asarray(2.0 * (t_s - self.t0_s) / (self.t1_s - self.t0_s) - 1.0)


@dataclass(frozen=True)
class WaypointPassage:
    """Where and when a plan passes one of its problem's waypoints: ``time_s`` the time
    of the element joint it sits at (arrival, for a stop; it leaves ``dwell_s`` later),
    ``position_ned_m`` the waypoint's (a gate's centre), ``planned_ned_m`` the plan's
    position then, ``joint`` the number of segments before it."""

    index: int
    kind: str
    time_s: float
    position_ned_m: tuple[float, ...]
    planned_ned_m: tuple[float, ...]
    joint: int
    dwell_s: float = 0.0

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self) | {"position_ned_m": list(self.position_ned_m),
                                           "planned_ned_m": list(self.planned_ned_m)}

    @staticmethod
    def from_dict(data: Mapping[str, Any]) -> WaypointPassage:
        return WaypointPassage(int(data["index"]), str(data["kind"]), float(data["time_s"]),
                               tuple(float(x) for x in data["position_ned_m"]),
                               tuple(float(x) for x in data["planned_ned_m"]),
                               int(data["joint"]), float(data.get("dwell_s", 0.0)))


@dataclass(frozen=True, eq=False)
class Plan:
    """A solved (or constructed) trajectory. Immutable; arrays are not to be written to."""

    model: str
    state_names: tuple[str, ...]
    control_names: tuple[str, ...]
    segments: tuple[Segment, ...]
    problem: Mapping[str, Any] = field(default_factory=dict)
    solver: Mapping[str, Any] = field(default_factory=dict)
    validation: Mapping[str, Any] = field(default_factory=dict)
    waypoints: tuple[WaypointPassage, ...] = ()

    def __post_init__(self) -> None:
        _check_structure(self)

    # ---- time ---------------------------------------------------------------------
    @property
    def tf_s(self) -> float:
        return self.segments[-1].t1_s

    @property
    def node_count(self) -> int:
        """Distinct nodes: segment ends are shared between neighbours."""
        return sum(len(s.tau) for s in self.segments) - (len(self.segments) - 1)

    def node_times_s(self) -> FloatArray:
        parts = [self.segments[0].t_s] + [s.t_s[1:] for s in self.segments[1:]]
        return np.concatenate(parts)

    # ---- evaluation ---------------------------------------------------------------
    def _columns(self, which: str, names: Sequence[str]) -> list[int]:
        pool = self.state_names if which == "states" else self.control_names
        try:
            return [pool.index(n) for n in names]
        except ValueError as err:
            raise KeyError(f"plan for model {self.model!r} has no {which[:-1]} {err}") from None

    def _evaluate(self, which: str, names: Sequence[str], t_s: ArrayLike,
                  derivative: int) -> FloatArray:
        t = np.atleast_1d(np.asarray(t_s, dtype=float))
        t = np.clip(t, 0.0, self.tf_s)
        cols = self._columns(which, names)
        out = np.empty((t.size, len(cols)))
        starts = np.array([s.t0_s for s in self.segments])
        index = np.clip(np.searchsorted(starts, t, side="right") - 1, 0, len(self.segments) - 1)
        for k, seg in enumerate(self.segments):
            mask = index == k
            if not np.any(mask):
                continue
            values = (seg.states if which == "states" else seg.controls)[:, cols]
            scale = (2.0 / (seg.t1_s - seg.t0_s)) ** derivative
            out[mask] = scale * lgl.evaluate(seg.tau, values, seg.to_tau(t[mask]), derivative)
        return out

    def states_at(self, t_s: ArrayLike, names: Sequence[str] | None = None,
                  derivative: int = 0) -> FloatArray:
        """State polynomials (or their ``derivative``-th time derivative) at ``t_s``.

        Times outside [0, tf] are clamped: before the start the plan is at its start,
        after the end it holds its end. Shape (m, len(names)).
        """
        return self._evaluate("states", names or self.state_names, t_s, derivative)

    def controls_at(self, t_s: ArrayLike, names: Sequence[str] | None = None,
                    derivative: int = 0) -> FloatArray:
        """Control polynomials at ``t_s``; shape (m, len(names))."""
        return self._evaluate("controls", names or self.control_names, t_s, derivative)

    def position_ned_m(self, t_s: ArrayLike, derivative: int = 0) -> FloatArray:
        """Position (derivative 0), velocity (1), acceleration (2), jerk (3), NED. (m, 3)."""
        out = self.states_at(t_s, POSITION_NAMES, derivative)
        if derivative:
            t = np.atleast_1d(np.asarray(t_s, dtype=float))
            out[(t < 0.0) | (t > self.tf_s)] = 0.0  # holding before and after
        return out

    def yaw_rad(self, t_s: ArrayLike, derivative: int = 0) -> FloatArray:
        """Heading psi (rad, NED, 0 = north) or its rate; zeros for models without psi."""
        t = np.atleast_1d(np.asarray(t_s, dtype=float))
        if YAW_NAME not in self.state_names:
            return np.zeros(t.size)
        out = self.states_at(t, (YAW_NAME,), derivative)[:, 0]
        if derivative:
            out[(t < 0.0) | (t > self.tf_s)] = 0.0
        return out

    @property
    def start_state(self) -> FloatArray:
        return self.segments[0].states[0].copy()

    @property
    def final_state(self) -> FloatArray:
        return self.segments[-1].states[-1].copy()

    @property
    def converged(self) -> bool:
        return bool(self.solver.get("success", False))

    # ---- file ---------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        return {
            "format": PLAN_FORMAT,
            "model": self.model,
            "frame": "NED",
            "units": "SI (m, s, rad)",
            "state_names": list(self.state_names),
            "control_names": list(self.control_names),
            "tf_s": self.tf_s,
            "segments": [
                {
                    "tau": s.tau.tolist(),
                    "t_s": s.t_s.tolist(),
                    "states": s.states.tolist(),
                    "controls": s.controls.tolist(),
                }
                for s in self.segments
            ],
            **({"waypoints": [w.to_dict() for w in self.waypoints]} if self.waypoints
               else {}),
            "problem": json_safe(self.problem),
            "solver": json_safe(self.solver),
            "validation": json_safe(self.validation),
        }

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), indent=1, allow_nan=False)

    def save(self, path: str | Path) -> Path:
        """Write atomically (temporary file, then rename): a crash never leaves half a plan."""
        target = Path(path)
        tmp = target.with_name(target.name + ".tmp")
        tmp.write_text(self.to_json())
        tmp.replace(target)
        return target

    def replace(self, **changes: Any) -> Plan:
        """A copy with some fields changed (``dataclasses.replace``, re-checked)."""
        return dataclasses.replace(self, **changes)


def with_dwells(plan: Plan) -> Plan:
    """``plan`` with a hold inserted at each stop that has a dwell: a degree-2 segment of
    ``dwell_s`` at the stop's state under the hover controls (the problem's
    ``goal_control``, else zero: the point mass's jerk), everything after it later by
    that much. The solve leaves dwells out (the legs either side of a stop are separate
    problems: the state is pinned there) and adds them to the plan it returns."""
    dwells = [w for w in plan.waypoints if w.kind == "stop" and w.dwell_s > 0]
    if not dwells:
        return plan
    goal_control = plan.problem.get("goal_control")
    hold_u = (np.zeros(len(plan.control_names)) if goal_control is None
              else np.asarray(goal_control, dtype=float))
    tau = lgl.nodes(2)
    segments: list[Segment] = []
    passages: list[WaypointPassage] = []
    shift, done = 0.0, 0
    by_joint = {w.joint: w for w in dwells}
    for k, seg in enumerate(plan.segments):
        segments.append(dataclasses.replace(seg, t_s=seg.t_s + shift))
        w = by_joint.get(k + 1)
        if w is not None and k + 1 < len(plan.segments):
            t0 = segments[-1].t1_s
            segments.append(Segment(tau=tau.copy(), t_s=t0 + (tau + 1.0) * w.dwell_s / 2.0,
                                    states=np.repeat(seg.states[-1:], tau.size, axis=0),
                                    controls=np.repeat(hold_u[None, :], tau.size, axis=0)))
            shift += w.dwell_s
    for w in plan.waypoints:
        before = sum(d.dwell_s for d in dwells if d.joint < w.joint)
        done = sum(1 for d in dwells if d.joint < w.joint)
        passages.append(dataclasses.replace(w, time_s=w.time_s + before, joint=w.joint + done))
    solver = dict(plan.solver)
    if "tf_s" in solver:
        solver["tf_s"] = segments[-1].t1_s
        bound = solver.get("kinematic_bound_s")
        if bound:
            solver["gap_to_bound"] = segments[-1].t1_s / float(bound) - 1.0
    solver["dwell_s"] = shift
    return plan.replace(segments=tuple(segments), waypoints=tuple(passages), solver=solver)


def json_safe(value: Any) -> Any:
    """A value JSON can hold: NaN and infinities become null (JSON has neither), arrays
    and tuples lists, NumPy scalars Python ones, anything else its ``str``."""
    if isinstance(value, Mapping):
        return {str(k): json_safe(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [json_safe(v) for v in value]
    if isinstance(value, np.ndarray):
        return json_safe(value.tolist())
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if value is None or isinstance(value, bool | int | float | str):
        return value
    return str(value)


def _check_structure(plan: Plan) -> None:
    if not plan.segments:
        raise PlanFileError("a plan needs at least one segment")
    nx, nu = len(plan.state_names), len(plan.control_names)
    for k, seg in enumerate(plan.segments):
        n = len(seg.tau)
        if n < 2 or seg.t_s.shape != (n,):
            raise PlanFileError(f"segment {k}: tau and t_s must have the same length >= 2")
        if seg.states.shape != (n, nx) or seg.controls.shape != (n, nu):
            raise PlanFileError(
                f"segment {k}: expected states {n}x{nx} and controls {n}x{nu}, got "
                f"{'x'.join(map(str, seg.states.shape))} and "
                f"{'x'.join(map(str, seg.controls.shape))}")
        if not (np.all(np.isfinite(seg.states)) and np.all(np.isfinite(seg.controls))
                and np.all(np.isfinite(seg.t_s))):
            raise PlanFileError(f"segment {k}: non-finite node values")
        if not (abs(seg.tau[0] + 1.0) < 1e-9 and abs(seg.tau[-1] - 1.0) < 1e-9
                and np.all(np.diff(seg.tau) > 0)):
            raise PlanFileError(f"segment {k}: tau must rise from -1 to 1")
        if not np.all(np.diff(seg.t_s) > 0):
            raise PlanFileError(f"segment {k}: node times must increase")
        expected_start = 0.0 if k == 0 else plan.segments[k - 1].t1_s
        if abs(seg.t0_s - expected_start) > 1e-9 * max(1.0, abs(expected_start)):
            raise PlanFileError(
                f"segment {k} starts at {seg.t0_s} s, expected {expected_start} s")
    missing = [n for n in POSITION_NAMES if n not in plan.state_names]
    if missing:
        raise PlanFileError(f"plan states must include {', '.join(POSITION_NAMES)}; "
                            f"missing {', '.join(missing)}")


def plan_from_dict(data: Mapping[str, Any]) -> Plan:
    """Build a Plan from parsed JSON, with one-line errors for every malformed field."""
    if not isinstance(data, Mapping):
        raise PlanFileError("expected a JSON object at the top level")
    if data.get("format") != PLAN_FORMAT:
        raise PlanFileError(f"expected \"format\": \"{PLAN_FORMAT}\", got {data.get('format')!r}")
    try:
        segments = tuple(
            Segment(
                tau=np.asarray(s["tau"], dtype=float),
                t_s=np.asarray(s["t_s"], dtype=float),
                states=np.asarray(s["states"], dtype=float),
                controls=np.asarray(s["controls"], dtype=float).reshape(len(s["tau"]), -1),
            )
            for s in data["segments"]
        )
        plan = Plan(
            model=str(data["model"]),
            state_names=tuple(str(n) for n in data["state_names"]),
            control_names=tuple(str(n) for n in data["control_names"]),
            segments=segments,
            problem=dict(data.get("problem") or {}),
            solver=dict(data.get("solver") or {}),
            validation=dict(data.get("validation") or {}),
            waypoints=tuple(WaypointPassage.from_dict(w) for w in data.get("waypoints") or []),
        )
    except KeyError as err:
        raise PlanFileError(f"plan file lacks the field {err}") from None
    except (TypeError, ValueError) as err:
        if isinstance(err, PlanFileError):
            raise
        raise PlanFileError(f"malformed plan field: {err}") from None
    tf = data.get("tf_s")
    if tf is not None and abs(float(tf) - plan.tf_s) > 1e-6 * max(1.0, plan.tf_s):
        raise PlanFileError(f"tf_s {tf} disagrees with the last segment's end {plan.tf_s}")
    return plan


def load_plan(path: str | Path) -> Plan:
    """Read a plan file. Raises PlanFileError with a one-line reason on any problem."""
    p = Path(path)
    try:
        text = p.read_text()
    except OSError as err:
        raise PlanFileError(f"cannot read plan file {p}: {err.strerror or err}") from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as err:
        raise PlanFileError(f"{p} is not JSON ({err.msg} at line {err.lineno}); "
                            "expected a mintraj-plan/1 file from 'mintraj plan'") from None
    try:
        return plan_from_dict(data)
    except PlanFileError as err:
        raise PlanFileError(f"{p}: {err}") from None
