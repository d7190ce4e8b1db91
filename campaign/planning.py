"""Every call campaigns and the trajectory library make into the planner, in one place.

The planner's public API is used and nothing else: ``planner.examples.example``, the
problem-file reader ``planner.problem_file.load_problem``, ``planner.problem.Method`` and
``Mesh``, ``planner.solve.solve``, ``planner.validate.validate_plan``, ``planner.plan``'s
``Plan``/``plan_from_dict``, ``planner.verdict`` (is a validated plan fit to fly), and for
the library's warm start ``planner.refine.refine`` (the planner's own warm solve from a
plan). When the planner grows (a warm start from any plan), this module is what changes.

Every solved plan carries its verdict (``validation.verdict``, the planner's own when it
stores one, else its validation judged here); a campaign does not fly an invalid one
(campaign/child.py: status ``invalid: <the verdict's line>``).

A plan is defined by a named example with method overrides, or by a problem-file table
(the planner's format, as a dict: problem files are read on the client and their content
travels, so workers need no shared file system).
"""

from __future__ import annotations

import dataclasses
import json
import tempfile
import time
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

from planner.problem import PlanningInputError
from planner.verdict import Verdict

__all__ = ["PlanningInputError", "SolvedPlan", "check", "read_problem_file", "solve_plan"]

# Method overrides a campaign may give a named example (a problem table has its own).
EXAMPLE_METHOD_KEYS = ("segments", "degree", "max_iterations", "tolerance", "dense_points")


@dataclass(frozen=True)
class SolvedPlan:
    """A solved plan as text (the plan file) and what the solve cost."""

    plan_json: str
    tf_s: float
    iterations: int
    solve_time_s: float  # the planner's own figure (build and IPOPT)
    rk_max_position_deviation_m: float | None
    verdict: Verdict  # fit to fly? (also in the plan file's validation.verdict)


def read_problem_file(path: Path) -> dict[str, Any]:
    """A problem file's table (TOML or JSON), checked by the planner's own reader."""
    try:
        text = path.read_text()
    except OSError as err:
        raise PlanningInputError(f"cannot read problem file {path}: {err.strerror or err}"
                                 ) from None
    try:
        data = json.loads(text) if path.suffix.lower() == ".json" else tomllib.loads(text)
    except (json.JSONDecodeError, tomllib.TOMLDecodeError) as err:
        raise PlanningInputError(f"{path} is not valid TOML/JSON: {err}") from None
    if not isinstance(data, dict):
        raise PlanningInputError(f"{path}: expected a table at the top level")
    _problem(data)
    return data


def _problem(table: dict[str, Any]) -> tuple[Any, Any]:
    """(Problem, Method) from a problem table, through the planner's file reader."""
    from planner.problem_file import load_problem

    with tempfile.TemporaryDirectory(prefix="mintraj-problem-") as tmp:
        path = Path(tmp) / "problem.json"
        path.write_text(json.dumps(table))
        try:
            return load_problem(path)
        except PlanningInputError as err:  # its message names the temporary file
            raise PlanningInputError(str(err).replace(f"{path}: ", "")) from None


def _example(name: str, overrides: dict[str, Any]) -> tuple[Any, Any]:
    from planner.examples import example
    from planner.problem import Mesh, Method

    unknown = sorted(set(overrides) - set(EXAMPLE_METHOD_KEYS))
    if unknown:
        raise PlanningInputError(f"method: unknown key {unknown[0]!r} for an example; "
                                 f"expected some of {', '.join(EXAMPLE_METHOD_KEYS)}")
    ex = example(name)
    method = Method(mesh=ex.mesh, **ex.method)  # a campaign pins the example's mesh
    mesh = method.mesh or ex.mesh
    if "segments" in overrides or "degree" in overrides:
        try:
            mesh = Mesh(int(overrides.get("segments", mesh.segments)),
                        int(overrides.get("degree", mesh.degree)))
        except (TypeError, ValueError) as err:
            raise PlanningInputError(f"method: {err}") from None
    rest = {k: overrides[k] for k in ("max_iterations", "tolerance", "dense_points")
            if k in overrides}
    try:
        return ex.build(), dataclasses.replace(method, mesh=mesh, **rest)
    except (TypeError, ValueError) as err:
        raise PlanningInputError(f"method: {err}") from None


def build(example: str | None, problem: dict[str, Any] | None,
          method: dict[str, Any]) -> tuple[Any, Any]:
    """(Problem, Method) of a plan definition."""
    if example is not None:
        return _example(example, method)
    if problem is None:
        raise PlanningInputError("a plan needs an example or a problem")
    return _problem(problem)


def check(example: str | None, problem: dict[str, Any] | None,
          method: dict[str, Any]) -> None:
    """PlanningInputError if the definition cannot be posed (no solve)."""
    build(example, problem, method)


def solve_plan(example: str | None, problem: dict[str, Any] | None,
               method: dict[str, Any]) -> SolvedPlan:
    """Solve and validate; planner.solve.SolveError (exit 3) when it does not converge."""
    from planner.solve import solve
    from planner.validate import validate_plan

    the_problem, the_method = build(example, problem, method)
    started = time.perf_counter()
    plan = solve(the_problem, the_method)
    plan = plan.replace(validation=validate_plan(plan))
    return _solved(plan, time.perf_counter() - started)


def _solved(plan: Any, wall_s: float) -> SolvedPlan:
    from planner.verdict import judge, verdict_of

    verdict = verdict_of(plan) or judge(plan.validation)
    plan = plan.replace(validation={**plan.validation, "verdict": verdict.to_dict()})
    solver = dict(plan.solver)
    rk = plan.validation.get("rk_max_position_deviation_m")
    return SolvedPlan(plan_json=plan.to_json(), tf_s=float(plan.tf_s),
                      iterations=int(solver.get("iterations", 0)),
                      solve_time_s=float(solver.get("wall_time_s", wall_s)),
                      rk_max_position_deviation_m=None if rk is None else float(rk),
                      verdict=verdict)


def load(plan_json: str) -> Any:
    """The Plan of a plan file's text."""
    from planner.plan import plan_from_dict

    return plan_from_dict(json.loads(plan_json))


def is_solve_error(err: BaseException) -> bool:
    from planner.solve import SolveError

    return isinstance(err, SolveError)


def _guess(near: Any, start: Any, goal: Any) -> Any:
    """The neighbour's plan bent onto a new start and goal: a warm start, not a plan.

    Its displacement d0 becomes d1 = goal - start by adding (d1 - d0) * lambda(t), where
    lambda is the progress along d0 (0 at the start, 1 at the goal); NED velocities and
    accelerations (a point mass's states) get lambda's derivatives, so they stay the
    derivatives of the positions. Body velocities (HeLion) are left as they were.
    """
    import numpy as np

    names = list(near.state_names)
    pos = [names.index(n) for n in ("px", "py", "pz")]
    derivs = [[names.index(n) for n in trio] if all(n in names for n in trio) else None
              for trio in (("vx", "vy", "vz"), ("ax", "ay", "az"))]
    s0 = near.position_ned_m(0.0)[0]
    d0 = near.position_ned_m(near.tf_s)[0] - s0
    s1 = np.asarray(start, dtype=float)
    shift = (np.asarray(goal, dtype=float) - s1) - d0
    scale = float(d0 @ d0) or 1.0
    segments = []
    for seg in near.segments:
        x = np.array(seg.states, dtype=float)
        lam = np.clip(((x[:, pos] - s0) @ d0) / scale, 0.0, 1.0)
        rates = [None if cols is None else (x[:, cols] @ d0) / scale for cols in derivs]
        x[:, pos] += (s1 - s0) + np.outer(lam, shift)
        for cols, rate in zip(derivs, rates, strict=True):
            if cols is not None and rate is not None:
                x[:, cols] += np.outer(rate, shift)
        segments.append(dataclasses.replace(seg, states=x))
    return near.replace(segments=tuple(segments))


def warm_solve(problem: dict[str, Any], near_plan_json: str,
               joints: Literal["plan", "free"] = "free") -> SolvedPlan:
    """Solve ``problem`` (a problem table) warm from a neighbour's plan, its element joints
    ``free`` to move or held at the ``plan``'s (planner.refine.refine); SolveError
    (exit 3) when it does not converge."""
    from planner.refine import refine
    from planner.validate import validate_plan

    the_problem, method = _problem(problem)
    near = load(near_plan_json)
    if len(near.segments) != method.mesh.segments:
        raise PlanningInputError(f"the neighbour has {len(near.segments)} segments, the "
                                 f"problem's mesh {method.mesh.segments}: no warm start")
    started = time.perf_counter()
    guess = _guess(near, problem["start_ned_m"], problem["goal_ned_m"]).replace(
        problem=the_problem.to_dict())
    plan = refine(the_problem, method, guess, joints=joints)
    plan = plan.replace(validation=validate_plan(plan))
    return _solved(plan, time.perf_counter() - started)


def cold_solve(problem: dict[str, Any]) -> SolvedPlan:
    """The same problem from the planner's own guess (what the warm start is against)."""
    return solve_plan(None, problem, {})
