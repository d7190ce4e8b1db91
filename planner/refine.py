"""Mesh refinement from a solved plan: split elements, raise degrees, solve warm.

GPOPS-II's way (Patterson & Rao, "GPOPS-II", ACM TOMS 41(1), 2014, section 4): each new
mesh is solved from the last mesh's solution interpolated onto it. Here the refinement
is given, not estimated: ``split`` halves some of the plan's elements, ``method.mesh``
gives every new element its degree, and the element durations are held at the plan's
(the joints stay where its solve put them; t_f is free). Each new element's nodes take
the plan's polynomials at their times; the lifted unknowns are made consistent with them
(:meth:`Transcription.encode`).

The warm solve starts IPOPT near its end: a monotone barrier from mu 1e-6 and the
variables pushed 1e-9 (not 1e-2) inside their bounds. Measured 2026-12-17 on paper-2:
from the same interpolated point IPOPT's adaptive barrier left it (t_f +1 %, primal
infeasibility 0.14) where the monotone one converged (README, Planner, "Finer ends").
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any

import casadi as ca
import numpy as np

from planner.plan import Plan
from planner.problem import Method, PlanningInputError, Problem
from planner.solve import SolveError, package, solver_info, solver_options, stage_report
from planner.transcription import Transcription

WARM_OPTIONS: dict[str, Any] = {"ipopt.mu_strategy": "monotone", "ipopt.mu_init": 1e-6,
                                "ipopt.bound_push": 1e-9, "ipopt.bound_frac": 1e-9}


def refined_fractions(plan: Plan, split: Sequence[int]) -> tuple[list[tuple[int, float, float]],
                                                                 np.ndarray]:
    """The new elements as (plan segment, tau from, tau to), and their duration fractions."""
    n = len(plan.segments)
    bad = [k for k in split if not 0 <= k < n]
    if bad or len(set(split)) != len(split):
        raise PlanningInputError(f"split expects distinct segment indices 0..{n - 1} of the "
                                 f"plan, got {list(split)}")
    pieces: list[tuple[int, float, float]] = []
    durations: list[float] = []
    for k, seg in enumerate(plan.segments):
        h = seg.t1_s - seg.t0_s
        if k in split:
            pieces += [(k, -1.0, 0.0), (k, 0.0, 1.0)]
            durations += [h / 2.0, h / 2.0]
        else:
            pieces.append((k, -1.0, 1.0))
            durations.append(h)
    d = np.asarray(durations)
    return pieces, d / d.sum()


def warm_start(tr: Transcription, plan: Plan, pieces: Sequence[tuple[int, float, float]]
               ) -> np.ndarray:
    """The scaled unknowns of ``tr`` from the plan's polynomials on ``pieces``."""
    from planner import lgl

    model = tr.problem.model
    nx, nu, nz, nn, nr = tr.sizes
    mm = tr.mm
    X, U = np.zeros((nx, nn)), np.zeros((nu, nr))
    durations = np.empty(len(pieces))
    for k, (p, lo, hi) in enumerate(pieces):
        seg = plan.segments[p]
        tau_new = lgl.nodes(mm.degrees[k])
        at = lo + (tau_new + 1.0) * (hi - lo) / 2.0
        m = lgl.interpolation_matrix(seg.tau, at)
        X[:, mm.element_nodes[k]] = (m @ seg.states).T
        U[:, mm.element_rows(k)] = (m @ seg.controls).T
        durations[k] = (seg.t1_s - seg.t0_s) * (hi - lo) / 2.0
    Z = np.zeros((nz, nr))
    if nz:
        wind = np.asarray(tr.problem.wind_ned_m_s, dtype=float)
        for r in range(nr):
            Z[:, r] = np.asarray(model.inflow(  # type: ignore[attr-defined]
                X[:, mm.row_node[r]], U[:, r], wind, tr.method.smoothing_m_s)).reshape(-1)
    return tr.encode(X, U, Z, durations)


def refine(problem: Problem, method: Method, plan: Plan, split: Sequence[int] = ()) -> Plan:
    """Solve ``problem`` on ``method.mesh`` warm from ``plan`` with ``split`` segments
    halved, joints held at the plan's; a Plan only for a certified optimum (else
    SolveError, as :func:`planner.solve.solve`)."""
    if plan.model != problem.model.name or tuple(plan.state_names) != tuple(
            problem.model.state_names):
        raise PlanningInputError(f"the plan to refine is for model {plan.model!r}; the "
                                 f"problem's is {problem.model.name!r}")
    pieces, fractions = refined_fractions(plan, split)
    if method.mesh.segments != len(pieces):
        raise PlanningInputError(
            f"refining a plan of {len(plan.segments)} segments with {len(split)} split "
            f"gives {len(pieces)} elements; the mesh has {method.mesh.segments} "
            f"(give one degree per element)")
    t0 = time.perf_counter()
    tr = Transcription(problem, method, fractions)
    plugin, opts = solver_options(method)
    if method.solver == "ipopt":
        opts = {**opts, **WARM_OPTIONS}
    nlp = ca.nlpsol("mintraj_refine", plugin, tr.nlp, opts)
    w0 = warm_start(tr, plan, pieces)
    lbg, ubg = tr.lbg.copy(), tr.ubg.copy()
    lbg[tr.fix_slice] = ubg[tr.fix_slice] = 0.0
    t_build = time.perf_counter() - t0
    t1 = time.perf_counter()
    sol = nlp(x0=w0, lbx=tr.lbw, ubx=tr.ubw, lbg=lbg, ubg=ubg)
    stage = stage_report(nlp, sol, tr, lbg, ubg,
                         f"held joints, warm from a {len(plan.segments)}-segment plan")
    if not stage["success"]:
        raise SolveError(
            f"{method.solver} did not converge refining the plan of {problem.name}: "
            f"{stage['status']} after {stage['iterations']} iterations (constraint "
            f"violation {stage['violation']:.2e}); no plan written",
            {"status": stage["status"], "iterations": stage["iterations"]})
    info = solver_info(method, plugin, [stage], tr, sol, t_build,
                       time.perf_counter() - t1)
    info["refined_from"] = {"segments": len(plan.segments), "split": list(split),
                            "tf_s": plan.tf_s}
    values = tr.decode(np.asarray(sol["x"]).reshape(-1))
    return package(problem, method, tr, values, info)
