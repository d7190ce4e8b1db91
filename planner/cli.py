"""`mintraj plan` and `mintraj validate`: thin shells over planner.solve and planner.validate."""

from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import replace
from pathlib import Path
from typing import Any

from planner.plan import Plan, PlanFileError, load_plan


class PlannerCliError(Exception):
    def __init__(self, message: str, exit_code: int = 2) -> None:
        super().__init__(message)
        self.exit_code = exit_code


def register(sub: Any) -> None:
    plan = sub.add_parser("plan", help="solve a minimum-time problem and write a plan file")
    src = plan.add_mutually_exclusive_group(required=True)
    from planner.examples import EXAMPLES

    src.add_argument("--example", help=f"a named example: {', '.join(EXAMPLES)}")
    src.add_argument("--problem", help="a problem file (TOML or JSON, see README)")
    plan.add_argument("--nodes", type=int,
                      help="pin the mesh to a node budget N (the seed's polynomial order): "
                           "segments of the chosen degree until N intervals are covered")
    plan.add_argument("--segments", type=int,
                      help="pin the mesh: this many LGL elements (1 = the seed's global "
                           "polynomial of degree --nodes); without --segments, --degree, "
                           "--degrees or --nodes the planner picks the mesh and refines it")
    plan.add_argument("--degree", type=int, help="pin the mesh: degree of each element "
                                                 "(default 5)")
    plan.add_argument("--degrees", help="one degree per element, comma-separated, KxD for "
                                        "K elements of degree D (an hp mesh, e.g. "
                                        "8,3x5,8); instead of --segments, --degree and "
                                        "--nodes")
    plan.add_argument("--example-mesh", action="store_true",
                      help="with --example: pin the example's own mesh (the one its tests "
                           "and `make bench` solve on) instead of refining")
    plan.add_argument("--refine", metavar="PLAN",
                      help="solve warm from this plan file on --degrees (one per element "
                           "after --split), joints as --joints says: mesh refinement, README")
    plan.add_argument("--split", metavar="K,...",
                      help="with --refine: halve these segments of the plan (0 = first)")
    plan.add_argument("--joints", choices=("plan", "bound", "free"),
                      help="with --refine: hold the joints at the plan's (default) or at "
                           "the jerk switches of the jerk-limited bound, or let them move "
                           "from the plan's (free)")
    plan.add_argument("--dense-tolerance", type=float, metavar="X",
                      help="a valid plan exceeds no bound by more than X (relative, "
                           "default 0.01)")
    plan.add_argument("--rk-tolerance-m", type=float, metavar="M",
                      help="a valid plan's open-loop exact-model deviation (default 0.05)")
    plan.add_argument("--tf-tolerance", type=float, metavar="X",
                      help="self-refinement stops when t_f moves by at most X between two "
                           "meshes (relative, default 0.0005)")
    plan.add_argument("--accept-invalid", action="store_true",
                      help="write a plan that fails validation anyway (marked so; still "
                           "exit 4)")
    add_method_options(plan)
    plan.add_argument("--quiet", action="store_true", help="no progress lines")
    plan.add_argument("--verbose", action="store_true", help="IPOPT's own iteration table")
    plan.add_argument("--out", required=True, help="plan file to write (JSON)")
    plan.set_defaults(handler=_plan)
    val = sub.add_parser("validate", help="RK check and dense bound check of a plan file")
    val.add_argument("plan", help="plan file")
    val.add_argument("--json", action="store_true", help="print one JSON object")
    val.set_defaults(handler=_validate)


def add_method_options(parser: Any) -> None:
    """One option per Method field that says how it is used (planner.problem._opt)."""
    import typing
    from dataclasses import fields

    from planner.problem import Method

    for f in fields(Method):
        if "cli" not in f.metadata:
            continue
        flag = "--" + f.name.replace("_", "-")
        kind = str(f.type)
        default = f.default
        shown = f"{f.metadata['cli']} (default {default!r})"
        if kind == "bool":
            parser.add_argument(flag, action=argparse.BooleanOptionalAction, default=None,
                                help=shown)
        elif kind.startswith("Literal"):
            choices = typing.get_args(typing.get_type_hints(Method)[f.name])
            parser.add_argument(flag, choices=choices, default=None, help=shown)
        elif kind.startswith("tuple[str"):
            parser.add_argument(flag, default=None, metavar="A,B", help=shown,
                                type=lambda text: tuple(n.strip() for n in text.split(",")
                                                        if n.strip()))
        else:
            parser.add_argument(flag, type=int if kind == "int" else float, default=None,
                                metavar="N" if kind == "int" else "X", help=shown)


def method_changes(args: argparse.Namespace, method: Any) -> dict[str, Any]:
    """The Method fields the command line set, each checked by Method itself (one line
    naming the option when it is refused)."""
    from dataclasses import fields

    from planner.problem import PlanningInputError

    changes: dict[str, Any] = {}
    for f in fields(method):
        value = getattr(args, f.name, None) if "cli" in f.metadata else None
        if value is None:
            continue
        try:
            replace(method, **{f.name: value})
        except PlanningInputError as err:
            raise PlannerCliError(f"--{f.name.replace('_', '-')}: {err}") from None
        changes[f.name] = value
    return changes


def hp_mesh_arg(text: str) -> Any:
    """The Mesh of a ``--degrees`` value such as ``8,5,5,8``; PlannerCliError if it is not
    integers (PlanningInputError, exit 2, for degrees < 2)."""
    from planner.problem import Mesh

    degs: list[int] = []
    try:
        for token in text.split(","):
            count, times, degree = token.strip().rpartition("x")
            repeat = int(count) if times else 1
            if repeat < 1:
                raise ValueError(token)
            degs += [int(degree)] * repeat
    except ValueError:
        raise PlannerCliError(f"--degrees expects comma-separated degrees or KxD (K elements "
                              f"of degree D) such as 8,10x5,8, got {text!r}") from None
    return Mesh.of_degrees(degs)


def _method_from_args(args: argparse.Namespace, method: Any) -> Any:
    from planner.verdict import Tolerances

    if args.degrees is not None:
        if args.segments is not None or args.degree is not None or args.nodes is not None:
            raise PlannerCliError("--degrees gives the whole mesh; drop --segments, --degree "
                                  "and --nodes")
        mesh = hp_mesh_arg(args.degrees)
    elif args.segments is None and args.degree is None and args.nodes is None:
        mesh = method.mesh  # the problem file's, or None: self-refined
    else:
        mesh = _uniform_mesh(args, method)
    changes: dict[str, Any] = {"mesh": mesh, "verbose": bool(args.verbose),
                               **method_changes(args, method)}
    tol: dict[str, float] = {}
    for flag, key in (("dense_tolerance", "dense_excess"), ("rk_tolerance_m", "rk_m"),
                      ("tf_tolerance", "tf_change")):
        value = getattr(args, flag)
        if value is not None:
            if not (value > 0 and math.isfinite(value)):
                raise PlannerCliError(f"--{flag.replace('_', '-')} must be > 0, got {value}")
            tol[key] = value
    if tol:
        changes["tolerances"] = replace(method.tolerances or Tolerances(), **tol)
    return replace(method, **changes)


def _split_arg(args: argparse.Namespace) -> tuple[int, ...]:
    if args.refine is None and (args.split is not None or args.joints is not None):
        raise PlannerCliError("--split and --joints are about the --refine plan's segments; "
                              "give --refine")
    if args.split is None:
        return ()
    try:
        return tuple(int(x) for x in args.split.split(","))
    except ValueError:
        raise PlannerCliError(f"--split expects comma-separated segment indices such as "
                              f"0,11, got {args.split!r}") from None


def _uniform_mesh(args: argparse.Namespace, method: Any) -> Any:
    from planner.problem import Mesh

    for flag in ("segments", "degree", "nodes"):
        value = getattr(args, flag)
        if value is not None and value < 1:
            raise PlannerCliError(f"--{flag} must be a positive number of "
                                  f"{'elements' if flag == 'segments' else flag}, got {value}")
    default = method.mesh or Mesh(12, 5)
    degree = args.degree if args.degree is not None else default.degree
    segments = args.segments
    if args.nodes is not None:
        if args.nodes < 2:
            raise PlannerCliError(f"--nodes must be >= 2, got {args.nodes}")
        if segments == 1:
            degree = args.nodes
        elif segments is None:
            segments = max(1, math.ceil(args.nodes / degree))
        else:
            degree = max(2, math.ceil(args.nodes / segments))
    segments = segments if segments is not None else default.segments
    if segments < 1 or degree < 2:
        raise PlannerCliError(f"--segments must be >= 1 and --degree >= 2, got "
                              f"{segments} and {degree}")
    return Mesh(segments, degree)


def summary(plan: Plan) -> str:
    s, p, v = plan.solver, plan.problem, plan.validation
    m = p.get("method", {})
    lines = [f"{p.get('name', 'plan')}: t_f = {plan.tf_s:.4f} s"]
    bound = s.get("kinematic_bound_s")
    if bound:
        lines[0] += f" (jerk-limited bound {bound:.4f} s, gap {100 * s['gap_to_bound']:+.3f} %)"
    mesh = (f"degrees {m['degrees']}" if m.get("degrees")
            else f"{m.get('segments')} x degree {m.get('degree')}")
    lines.append(f"  mesh {mesh} = {plan.node_count} "
                 f"nodes, {m.get('transcription')}, {s.get('name')}: {s.get('status')} after "
                 f"{s.get('iterations')} iterations, {s.get('wall_time_s', 0):.1f} s wall "
                 f"({s.get('build_time_s', 0):.1f} s build), {s.get('exchange_rounds', 0)} "
                 f"exchange rounds, {s.get('check_points', 0)} check points")
    ref = s.get("refinement") or {}
    if ref and not ref.get("pinned"):
        steps = " -> ".join(str(r.get("mesh")) for r in ref.get("meshes", []))
        change = ref.get("tf_change")
        lines.append(f"  self-refined: {steps}; t_f moved "
                     + ("(no finer mesh solved)" if change is None
                        else f"{100 * abs(change):.3f} % on the last")
                     + f"; {s.get('total_wall_time_s', 0):.1f} s in all")
    sens = s.get("limit_sensitivity_s") or {}
    if sens:
        # largest first: what 1 % more of each limit would save (first order)
        parts = [f"{name} {-10.0 * x:.2f} ms" for name, x in
                 sorted(sens.items(), key=lambda kv: kv[1])]
        lines.append("  t_f saved per 1 % more of each limit: " + ", ".join(parts))
    if v:
        rk = v.get("rk_max_position_deviation_m")
        dense = v.get("dense_excess", {})
        worst = max(dense.items(), key=lambda kv: kv[1], default=("-", 0.0))
        rk_txt = "n/a" if rk is None else f"{100 * rk:.2f} cm"
        lines.append(f"  RK (exact model) max position deviation {rk_txt}; dense check "
                     f"({v.get('dense_points_per_interval')} pts/interval): worst excess "
                     f"{100 * worst[1]:.3f} % ({worst[0]}), "
                     f"{sum(1 for x in dense.values() if x > 0)} of {len(dense)} bounds "
                     f"exceeded anywhere")
        slack = v.get("limit_slack")
        if slack:
            spans = slack["intervals_s"]
            longest = max(spans, key=lambda ab: ab[1] - ab[0], default=None)
            lines.append(
                f"  no |V|, a or J limit within {100 * slack['tolerance']:.0f} % for "
                f"{slack['no_limit_active_s']:.2f} s (where the plan is slower than the "
                f"bound)" + (f", in {len(spans)} stretches, the longest "
                             f"{longest[0]:.2f}-{longest[1]:.2f} s" if longest else ""))
        mk = v.get("model_kinematics")
        if mk:
            ex = mk.get("excess", {})
            worst = max(ex.items(), key=lambda kv: kv[1], default=None)
            lines.append(
                "  by the exact model's equations at the same points: "
                + (f"worst excess {100 * worst[1]:.3f} % ({worst[0]}) of |V|, a, J; "
                   if worst else "")
                + f"acceleration vector up to {mk['accel_vector_max_m_s2']:.3f} m/s^2 "
                f"(t = {mk['accel_vector_max_at_s']:.2f} s), jerk vector up to "
                f"{mk['jerk_vector_max_m_s3']:.3f} m/s^3 (t = {mk['jerk_vector_max_at_s']:.2f} s)")
        for c in v.get("clearances") or []:
            side = c.get("side")
            side = (f", passed on its {side}" if side in ("left", "right")
                    else f", passed {side} it" if side else "")
            lines.append(f"  {c['obstacle']}: closest {c['clearance_m']:.3f} m from its "
                         f"surface (margin {c['margin_m']:g} m) at t = {c['at_s']:.2f} s"
                         f"{side}")
        for w in v.get("waypoints") or []:
            allowed = (f" (radius {w['allowed_m']:g} m)" if w["kind"] == "gate" else "")
            yaw = (f", heading {math.degrees(w['yaw_error_rad']):.2f} deg off its "
                   f"{w['yaw_rad']:g} rad" if "yaw_error_rad" in w else "")
            lines.append(f"  waypoint {w['index']} ({w['kind']}) at t = {w['time_s']:.2f} s, "
                         f"{100 * w['miss_m']:.2f} cm from its point{allowed}{yaw}")
        verdict = v.get("verdict")
        if verdict:
            lines.append(f"  {verdict['line']}")
    return "\n".join(lines)


def _route_words(problem: Any) -> str:
    """``50.0 m``, or with waypoints the polyline through them: ``36.9 m via 4
    waypoints`` (a circuit's start and goal coincide)."""
    if not problem.waypoints:
        return f"{problem.distance_m:.1f} m"
    import numpy as np

    corners = np.array([problem.start_state[0:3],
                        *(w.position_ned_m for w in problem.waypoints),
                        problem.goal_state[0:3]], dtype=float)
    length = float(np.sum(np.linalg.norm(np.diff(corners, axis=0), axis=1)))
    count = len(problem.waypoints)
    return f"{length:.1f} m via {count} waypoint{'s' if count != 1 else ''}"


def _plan(args: argparse.Namespace) -> int:
    from planner.problem import Method, PlanningInputError
    from planner.solve import SolveError, solve
    from planner.validate import validate_plan
    from planner.verdict import INVALID_PLAN_EXIT

    try:
        if args.example:
            from planner.examples import example

            ex = example(args.example)
            problem, method = ex.build(), Method(**ex.method)
            if args.example_mesh:
                if any(getattr(args, f) is not None for f in ("segments", "degree",
                                                              "degrees", "nodes")):
                    raise PlannerCliError("--example-mesh pins the example's mesh; drop "
                                          "--segments, --degree, --degrees and --nodes")
                method = replace(method, mesh=ex.mesh)
        else:
            if args.example_mesh:
                raise PlannerCliError("--example-mesh needs --example")
            from planner.problem_file import load_problem

            problem, method = load_problem(args.problem)
        method = _method_from_args(args, method)
        split = _split_arg(args)
        out = Path(args.out)
        if out.exists() and out.is_dir():
            raise PlannerCliError(f"--out {out} is a directory; expected a file name")
        progress = None if args.quiet else _progress
        if args.refine is not None:
            from planner.refine import refine

            if args.degrees is None:
                raise PlannerCliError("--refine needs --degrees: one degree per element of "
                                      "the refined mesh")
            try:
                parent = load_plan(args.refine)
            except PlanFileError as err:
                raise PlannerCliError(str(err), 2) from None
            plan = refine(problem, method, parent, split, args.joints or "plan")
        else:
            if progress is not None:
                mesh = method.mesh.describe() if method.mesh else "chosen and refined"
                progress(f"{problem.name}: {problem.model.name}, {_route_words(problem)}, "
                         f"mesh {mesh}")
            plan = solve(problem, method, progress)
    except PlanningInputError as err:
        raise PlannerCliError(str(err), 2) from None
    except SolveError as err:
        raise PlannerCliError(str(err), 3) from None
    if not args.quiet:
        _progress("validating (exact-model RK, dense check, clearances) ...")
    plan = plan.replace(validation=validate_plan(plan))
    valid = bool(plan.validation["verdict"]["valid"])
    print(summary(plan))
    if not valid and not args.accept_invalid:
        print("  no plan written (the verdict failed; --accept-invalid writes it)")
        return INVALID_PLAN_EXIT
    if not valid:
        plan = plan.replace(validation={**plan.validation, "accepted_invalid": True})
    out.parent.mkdir(parents=True, exist_ok=True)
    _save_atomically(plan, out)
    print(f"  wrote {out}" + ("" if valid else " (INVALID, written with --accept-invalid)"))
    return 0 if valid else INVALID_PLAN_EXIT


def _progress(line: str) -> None:
    print(line, file=sys.stderr, flush=True)


def _save_atomically(plan: Plan, out: Path) -> None:
    """Write next to ``out`` and rename: an interrupted write leaves no half plan."""
    tmp = out.with_name(f".{out.name}.partial")
    try:
        plan.save(tmp)
        tmp.replace(out)
    finally:
        tmp.unlink(missing_ok=True)


def _validate(args: argparse.Namespace) -> int:
    from planner.validate import validate_plan

    try:
        plan = load_plan(args.plan)
    except PlanFileError as err:
        raise PlannerCliError(str(err), 2) from None
    result = validate_plan(plan)
    if args.json:
        json.dump(result, sys.stdout, allow_nan=False,
                  default=lambda o: None)
        sys.stdout.write("\n")
    else:
        print(summary(plan.replace(validation=result)))
    from planner.verdict import INVALID_PLAN_EXIT

    return 0 if result["verdict"]["valid"] else INVALID_PLAN_EXIT
