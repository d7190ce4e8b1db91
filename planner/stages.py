"""One NLP solve as a stage: the solver's options, its live progress lines, its report,
and the plan it makes. planner.solve strings stages together.

A stage ends certified (a local optimum), not converged, or interrupted: Ctrl-C during
IPOPT's iterations stops it at once and raises KeyboardInterrupt (no next stage).
"""

from __future__ import annotations

import contextlib
import signal
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import fields
from typing import Any

import casadi as ca
import numpy as np

from planner.kinematic_guess import passages
from planner.plan import Plan, Segment
from planner.problem import Method, Problem
from planner.roadmap import route
from planner.transcription import NodeValues, Transcription, guess_path

Progress = Callable[[str], None]


class SolveError(RuntimeError):
    """The solver stopped without a certified optimum (status in the message)."""

    exit_code = 3

    def __init__(self, message: str, stats: dict[str, Any] | None = None) -> None:
        super().__init__(message)
        self.stats = stats or {}


# The C1 pass starts from the C0 pass's optimum with its multipliers (the new rows' at
# 0): IPOPT's warm start, with a barrier parameter near where the C0 pass ended.
# Measured 2026-12-14: from the point alone with IPOPT's defaults (mu_init 0.1), paper-1's
# C1 pass climbed to t_f x 1.7 with dual infeasibility 1e14 in 40 iterations; from the
# point with mu_init 1e-4 and bound_push 1e-8 it converged on paper-1 (272 iterations)
# but took 1697 on the point mass, whose C0 pass takes 20. With the multipliers: paper-1
# 194 iterations, the point mass 31.
WARM_START_OPTIONS: dict[str, Any] = {
    "ipopt.warm_start_init_point": "yes", "ipopt.mu_init": 1e-6,
    "ipopt.warm_start_bound_push": 1e-9, "ipopt.warm_start_mult_bound_push": 1e-9}


def solver_options(method: Method) -> tuple[str, dict[str, Any]]:
    """The nlpsol plugin and its options for ``method``."""
    if method.solver == "ipopt":
        extra: dict[str, Any] = ({"ipopt.max_wall_time": float(method.max_wall_time_s)}
                                 if method.max_wall_time_s else {})
        return "ipopt", {
            **extra,
            "expand": True,
            "print_time": False,
            "ipopt.print_level": 5 if method.verbose else 0,
            "ipopt.sb": "yes",
            "ipopt.tol": method.tolerance,
            "ipopt.max_iter": method.max_iterations,
            "ipopt.linear_solver": "mumps",
            "ipopt.mu_strategy": "adaptive",
        }
    # CasADi's sqpmethod (exact Hessian, qpOASES sparse). It does NOT converge on this
    # NLP (README, Planner, "Solvers"); the path exists so that the failure is reported
    # (SolveError, exit 3), never returned as a plan. Measured on the point mass
    # (Mesh(12, 5)), why:
    # * the exact Lagrangian Hessian is indefinite (the lifted speed rows s^2 = |V|^2 are
    #   saddles, the h_k f products bilinear): eigenvalues down to -1.4e4 at IPOPT's
    #   optimum, -2e2 after 10 iterations. "regularize" shifts it by its Gershgorin
    #   bound (-1.4e4 at the optimum), so every QP step is a short gradient step (||d||
    #   ~5e-5, about inf_du / 2e2): t_f creeps down 1.5e-5 per iteration with inf_du
    #   stuck at 1e-2 (100 iterations, 250 s, no optimum). Without convexification the
    #   QP is unbounded and the line search takes a 1e16 step. eigen-clip crashed in
    #   CasADi; limited-memory makes the QP dense.
    # * the optimum is degenerate: the equality Jacobian has rank 833 of 846 (2 rows
    #   from psi, whose dynamics are zero with both ends pinned; 11 where s = |vx| on
    #   the straight line makes the s, a rows repeat the velocity rows), 1415 strongly
    #   active rows and bounds have rank 906 (dense-point bounds all active on a
    #   bang-bang arc), and the reduced Hessian is ~0 (|eig| < 1e-5) on the 126-dim null
    #   space: no LICQ, no second-order sufficiency, which active-set QPs (qpOASES,
    #   blocksqp's qpOASES/LDL: "Initialisation failed") do not survive.
    # Also tried (none converges): qpsol piqp (multipliers diverge to 1e42), an IPOPT QP
    # via qpsol "nlpsol" (same creep; on paper-2 multipliers diverge, 40 s/iteration),
    # feasiblesqpmethod (CasADi assertion lb <= ub). On paper-2 qpOASES does not finish
    # the first QP in 290 s.
    return "sqpmethod", {
        "expand": True,
        "print_time": False,
        "print_header": method.verbose,
        "print_iteration": method.verbose,
        "print_status": method.verbose,
        "hessian_approximation": "exact",
        "convexify_strategy": "regularize",
        "convexify_margin": 1e-6,
        "max_iter": method.max_iterations,
        "tol_pr": method.tolerance,
        "tol_du": 1e-6,
        "qpsol": "qpoases",
        "qpsol_options": {"printLevel": "none", "sparse": True, "error_on_fail": False,
                          "nWSR": 100000},
        "error_on_fail": False,
    }


def not_converged(method: Method, what: str, stages: list[dict[str, Any]]) -> SolveError:
    """The SolveError of a solve whose last stage failed (``what``: on which problem)."""
    st = stages[-1]
    worst = st.get("most_violated") or []
    where = f"; most violated: {', '.join(worst)}" if worst else ""
    kind = ("found the problem infeasible" if "Infeasible" in st["status"]
            else "did not converge")
    return SolveError(
        f"{method.solver} {kind} {what}: {st['status']} after "
        f"{sum(x['iterations'] for x in stages)} iterations in {len(stages)} stages "
        f"(constraint violation {st['violation']:.2e}{where}); no plan written",
        {"status": st["status"], "iterations": st["iterations"], "stages": stages})


def solver_info(method: Method, plugin: str, stages: list[dict[str, Any]], tr: Transcription,
                sol: Any, t_build: float, t_solve: float) -> dict[str, Any]:
    """The plan's ``solver`` record for the solution ``sol`` of the last stage."""
    chosen = stages[-1]
    return {
        "name": method.solver,
        "plugin": plugin,
        "status": chosen["status"],
        "success": True,
        "iterations": int(sum(s["iterations"] for s in stages)),
        "wall_time_s": t_build + t_solve,
        "build_time_s": t_build,
        "solve_time_s": t_solve,
        "constraint_violation": chosen["violation"],
        "variables": int(tr.w.shape[0]),
        "constraints": int(tr.lbg.size),
        "stages": stages,
        "plan_from_stage": chosen["stage"],
        # d t_f / d ln(limit), s, per limit: which limits the time is bought with
        "limit_sensitivity_s": tr.limit_sensitivity_s(sol["x"], sol["lam_x"], sol["lam_g"]),
    }


def stage_report(solver: Any, sol: Any, tr: Transcription, lbg: Any, ubg: Any,
                  stage: str) -> dict[str, Any]:
    stats = solver.stats()
    w = np.asarray(sol["x"]).reshape(-1)
    g = np.asarray(sol["g"]).reshape(-1)
    violation = float(np.max(np.concatenate([[0.0], lbg - g, g - ubg, tr.lbw - w,
                                             w - tr.ubw])))
    report = {"stage": stage, "status": str(stats.get("return_status", "unknown")),
              "success": bool(stats.get("success", False)),
              "iterations": int(stats.get("iter_count", -1)),
              "objective": float(sol["f"]), "violation": violation,
              "tf_s": float(sol["f"]) * tr.st}
    if not report["success"]:
        report["most_violated"] = most_violated(tr, g, np.asarray(lbg), np.asarray(ubg))
    return report


def most_violated(tr: Transcription, g: Any, lbg: Any, ubg: Any,
                  count: int = 3) -> list[str]:
    """The row blocks violated most where a solve stopped (what bound conflicts), as
    'block: violation'. Blocks of the C0 NLP are matched by size only when all rows ran."""
    if g.size != tr.lbg.size:
        return []
    over = np.maximum(lbg - g, g - ubg)
    worst: dict[str, float] = {}
    for label, start, n in tr.row_blocks:
        v = float(np.max(over[start:start + n], initial=0.0))
        if v > 1e-6:
            worst[label] = max(worst.get(label, 0.0), v)
    return [f"{k}: {v:.2g}" for k, v in sorted(worst.items(), key=lambda kv: -kv[1])[:count]]


def package(problem: Problem, method: Method, tr: Transcription, values: NodeValues,
            record: dict[str, Any]) -> Plan:
    from planner import lgl

    mm = tr.mm
    tf = values.tf_s
    h = values.durations_s
    starts = np.concatenate([[0.0], np.cumsum(h)[:-1]])
    segments: list[Segment] = []
    for k, idx in enumerate(mm.element_nodes):
        tau = lgl.nodes(mm.degrees[k])
        t = starts[k] + (tau + 1.0) * h[k] / 2.0
        t[0] = 0.0 if k == 0 else segments[-1].t_s[-1]
        rows = values.control_rows[:, mm.element_rows(k)]
        segments.append(Segment(tau=tau.copy(), t_s=t, states=values.states[:, idx].T.copy(),
                                controls=rows.T.copy()))
    bound = problem.kinematic_bound_s()
    info = dict(record)
    info["tf_s"] = tf
    if bound is not None:
        info["kinematic_bound_s"] = bound
        info["gap_to_bound"] = tf / bound - 1.0
    problem_info = problem.to_dict()
    mesh = method.mesh
    assert mesh is not None
    # every option of Method (a new one is recorded without an edit here), with the
    # resolved defaults the transcription chose, then the mesh and the guess's route
    options = {f.name: getattr(method, f.name) for f in fields(Method) if "cli" in f.metadata}
    options = {k: list(v) if isinstance(v, tuple) else v for k, v in options.items()}
    problem_info["method"] = {
        **options,
        "continuous_controls": tr.continuous_controls,
        "end_jerk_lifted": tr.end_jerk_lifted,
        "mesh": mesh.describe(),
        "segments": mesh.segments,
        "degree": mesh.degree,
        **({"degrees": list(mesh.degrees)} if mesh.degrees else {}),
        "nodes": mesh.node_count,
        "tolerances": method.tolerances.to_dict(),
        # the side of each obstacle the initial guess (and so, mostly, the plan) took,
        # and how its path was found (planner/roadmap.py)
        "path_sides": guess_path(problem)[1],
        "guess_route": route(problem).to_dict(),
    }
    return Plan(model=problem.model.name, state_names=tuple(problem.model.state_names),
                control_names=tuple(problem.model.control_names),
                segments=tuple(segments), problem=problem_info, solver=info,
                waypoints=passages(problem, tr.waypoint_joints, segments))



class _Interrupt:
    """Ctrl-C while a stage runs: noted here (IPOPT is stopped by the iteration hook), then
    raised as KeyboardInterrupt when the stage returns."""

    def __init__(self) -> None:
        self.requested = False

    @contextlib.contextmanager
    def armed(self) -> Iterator[None]:
        if threading.current_thread() is not threading.main_thread():
            yield
            return
        previous = signal.getsignal(signal.SIGINT)

        def note(signum: int, frame: Any) -> None:
            self.requested = True

        signal.signal(signal.SIGINT, note)
        try:
            yield
        finally:
            signal.signal(signal.SIGINT, previous)
        if self.requested:
            self.requested = False
            raise KeyboardInterrupt


INTERRUPT = _Interrupt()


class _Iterations(ca.Callback):
    """IPOPT's per-iteration hook: a compact progress line every ``every_s`` seconds, and
    the stop when Ctrl-C arrived (IPOPT then returns User_Requested_Stop)."""

    def __init__(self, name: str, stage: str, tr: Transcription, n_g: int,
                 lbg: Any, ubg: Any, progress: Progress | None, every_s: float = 2.0) -> None:
        ca.Callback.__init__(self)
        self.stage, self.tr, self.n_x, self.n_g = stage, tr, int(tr.lbw.size), n_g
        self.lbg, self.ubg = np.asarray(lbg), np.asarray(ubg)
        self.progress, self.every_s = progress, every_s
        self.iteration, self.started = 0, time.perf_counter()
        self.last_print = self.started
        self.construct(name, {})

    def get_n_in(self) -> int:
        return int(ca.nlpsol_n_out())

    def get_n_out(self) -> int:
        return 1

    def get_name_in(self, i: int) -> str:
        return str(ca.nlpsol_out(i))

    def get_name_out(self, i: int) -> str:
        return "ret"

    def get_sparsity_in(self, i: int) -> Any:
        name = ca.nlpsol_out(i)
        if name == "f":
            return ca.Sparsity.scalar()
        if name in ("x", "lam_x"):
            return ca.Sparsity.dense(self.n_x)
        if name in ("g", "lam_g"):
            return ca.Sparsity.dense(self.n_g)
        return ca.Sparsity(0, 0)

    def eval(self, arg: Any) -> list[Any]:
        self.iteration += 1
        if INTERRUPT.requested:
            return [1]  # IPOPT stops: User_Requested_Stop
        now = time.perf_counter()
        if self.progress is not None and now - self.last_print >= self.every_s:
            self.last_print = now
            g = np.asarray(arg[ca.nlpsol_out().index("g")]).reshape(-1)
            viol = float(np.max(np.concatenate([[0.0], self.lbg - g, g - self.ubg])))
            tf = float(arg[ca.nlpsol_out().index("f")]) * self.tr.st
            self.progress(f"  {self.stage}: iteration {self.iteration}, objective "
                          f"{tf:.4f} s, constraint violation {viol:.1e}, "
                          f"{now - self.started:.1f} s")
        return [0]


def ipopt_functions(tr: Transcription, nlp: dict[str, Any]) -> tuple[dict[str, Any],
                                                                       dict[str, Any]]:
    """``nlp`` (``tr.nlp`` or ``tr.nlp_c0``) and IPOPT's derivative functions for it:
    the objective's gradient, the rows' Jacobian and the Lagrangian's upper-triangle
    Hessian, assembled from each row group's own (SX, made once per group and shared
    with the transcriptions ``Transcription.extended`` makes). An exchange round then
    differentiates only its new rows: rebuilding the whole NLP took 4-15 s of nlpsol
    per round on paper-2's 12 x 5 and 16 x 5 (2026-12-22)."""
    if id(nlp) in tr.solver_functions:
        return tr.solver_functions[id(nlp)]
    nw = int(nlp["x"].shape[0])
    xs = ca.SX.sym("x", nw)
    groups = tr.nlp_groups[id(nlp)]
    pieces = []
    for i in groups:
        expr = tr.row_groups[i]
        hit = tr.group_functions.get(i)
        if hit is None or hit[0] is not expr:
            objective = tr.nlp["f"] if i == 0 else ca.MX(0.0)
            F = ca.Function(f"rows{i}", [tr.w], [objective, expr]).expand()
            sf, sg = F(xs)
            slf, slg = ca.SX.sym("lam_f"), ca.SX.sym("lam_g", sg.shape[0])
            sh = ca.triu(ca.hessian(slf * sf + ca.dot(slg, sg), xs)[0])
            hit = (expr, ca.Function(f"rows{i}_jac", [xs], [sf, ca.gradient(sf, xs), sg,
                                                            ca.jacobian(sg, xs)]),
                   ca.Function(f"rows{i}_hess", [xs, slf, slg], [sh]))
            tr.group_functions[i] = hit
        pieces.append(hit)
    x, p = ca.MX.sym("x", nw), ca.MX.sym("p", 0)
    lam_f = ca.MX.sym("lam_f")
    sizes = [int(tr.row_groups[i].shape[0]) for i in groups]
    lam_g = ca.MX.sym("lam_g", sum(sizes))
    offsets = np.concatenate([[0], np.cumsum(sizes)]).astype(int)
    outs = [jac(x) for _, jac, _ in pieces]
    f, grad = outs[0][0], outs[0][1]
    g = ca.vertcat(*[o[2] for o in outs])
    jac_g = ca.vertcat(*[o[3] for o in outs])
    hess = pieces[0][2](x, lam_f, lam_g[int(offsets[0]):int(offsets[1])])
    for k in range(1, len(pieces)):
        hess = hess + pieces[k][2](x, 0.0, lam_g[int(offsets[k]):int(offsets[k + 1])])
    funcs = {
        "grad_f": ca.Function("nlp_gradf", [x, p], [f, grad], ["x", "p"], ["f", "grad_f_x"]),
        "jac_g": ca.Function("nlp_jacg", [x, p], [g, jac_g], ["x", "p"], ["g", "jac_g_x"]),
        "hess_lag": ca.Function("nlp_hessl", [x, p, lam_f, lam_g], [hess],
                                ["x", "p", "lam_f", "lam_g"], ["hess_gamma_x_x"]),
    }
    out = ({"x": x, "f": f, "g": g}, funcs)
    tr.solver_functions[id(nlp)] = out
    return out


def run_stage(name: str, tr: Transcription, nlp: dict[str, Any], plugin: str,
              opts: dict[str, Any], lbg: Any, ubg: Any, progress: Progress | None,
              x0: Any, lam_x0: Any = None, lam_g0: Any = None) -> tuple[Any, dict[str, Any]]:
    """Build and run one NLP; (solution, report). KeyboardInterrupt when Ctrl-C came
    during it (IPOPT stopped at the iteration it was in)."""
    t0 = time.perf_counter()
    cb = None
    opts = dict(opts)
    words = ("".join(c for c in word if c.isalnum()) for word in name.split())
    ident = "_".join(["stage", *(w for w in words if w)])
    if plugin == "ipopt":
        cb = _Iterations(f"{ident}_progress", name, tr, int(np.asarray(lbg).size), lbg, ubg,
                         progress)
        opts["iteration_callback"] = cb
    if plugin == "ipopt":
        sx_nlp, funcs = ipopt_functions(tr, nlp)
        solver = ca.nlpsol(ident, plugin, sx_nlp, {**opts, **funcs, "expand": False})
    else:
        solver = ca.nlpsol(ident, plugin, nlp, opts)
    build_s = time.perf_counter() - t0
    args: dict[str, Any] = {"x0": x0, "lbx": tr.lbw, "ubx": tr.ubw, "lbg": lbg, "ubg": ubg}
    if lam_x0 is not None:
        args["lam_x0"] = lam_x0
    if lam_g0 is not None:
        args["lam_g0"] = lam_g0
    t1 = time.perf_counter()
    with INTERRUPT.armed():
        sol = solver(**args)
    report = stage_report(solver, sol, tr, np.asarray(lbg), np.asarray(ubg), name)
    report["build_s"] = build_s
    report["solve_s"] = time.perf_counter() - t1
    if report["status"] == "User_Requested_Stop":  # CasADi's own SIGINT check
        raise KeyboardInterrupt
    if progress is not None:
        progress(f"  {name}: {report['status']} after {report['iterations']} iterations, "
                 f"t_f {report['tf_s']:.4f} s, constraint violation "
                 f"{report['violation']:.1e}, {build_s:.1f} s build + "
                 f"{report['solve_s']:.1f} s")
    return sol, report
