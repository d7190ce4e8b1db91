"""Where a transcription is hard for IPOPT: per block of constraint rows, how large its
Jacobian and its Hessian are at a point (by default the kinematic guess).

IPOPT scales each row by its gradient at the start (largest entry 100) but takes the
rows' second derivatives as they come; a block whose Hessian is orders of magnitude
above the rest makes the Newton matrix need a large regularization, and the steps
shrink. That is how the hover ends' jerk row of degree-10 end elements was found
(README, Planner): its Hessian grows about as the degree to the eighth power, 3.9e6 at degree 5
and 7.6e8 at degree 10 on paper-2. Run as
``python -m planner.diagnostics --example paper-2 --degrees 10,5,5,5,5,5,5,5,5,5,5,10``.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from dataclasses import dataclass, replace

import casadi as ca
import numpy as np
import numpy.typing as npt
import scipy.sparse as sp

from planner.transcription import Transcription

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class BlockConditioning:
    """One block of rows (Transcription.row_blocks), in the NLP's scaled variables."""

    block: str
    rows: int
    jacobian_max: float      # largest |d row / d w| in the block
    row_gradient_min: float  # the smallest row's largest entry (near 0: a degenerate row)
    hessian_max: float       # largest entry of the sum of the block's row Hessians
    violation_max: float     # largest bound violation at the point (< 0: inside)


def conditioning(tr: Transcription, w: FloatArray | None = None) -> list[BlockConditioning]:
    """The table for every row block of ``tr`` at ``w`` (default ``tr.w0``)."""
    point = tr.w0 if w is None else np.asarray(w, dtype=float).reshape(-1)
    g_expr = tr.nlp["g"]
    lam = ca.MX.sym("lam", g_expr.shape[0])
    fun = ca.Function("rows", [tr.w], [g_expr, ca.jacobian(g_expr, tr.w)])
    hess = ca.Function("row_hessian", [tr.w, lam], [ca.hessian(ca.dot(lam, g_expr), tr.w)[0]])
    g_val, jac = fun(point)
    g = np.asarray(g_val, dtype=float).reshape(-1)
    jac_abs = abs(sp.csr_matrix(jac.sparse()))
    row_max = np.asarray(jac_abs.max(axis=1).todense(), dtype=float).reshape(-1)
    out: list[BlockConditioning] = []
    for name, start, n in tr.row_blocks:
        rows = slice(start, start + n)
        unit = np.zeros(g.size)
        unit[rows] = 1.0
        h = sp.csr_matrix(hess(point, unit).sparse())
        with np.errstate(invalid="ignore"):  # inf - inf where a side is unbounded
            excess = np.fmax(tr.lbg[rows] - g[rows], g[rows] - tr.ubg[rows])
        out.append(BlockConditioning(
            block=name, rows=n,
            jacobian_max=float(row_max[rows].max()) if n else 0.0,
            row_gradient_min=float(row_max[rows].min()) if n else 0.0,
            hessian_max=float(abs(h).max()) if h.nnz else 0.0,
            violation_max=float(np.nanmax(excess)) if n else 0.0))
    return out


def format_table(blocks: Sequence[BlockConditioning]) -> str:
    head = (f"{'rows':>6}  {'jac max':>9}  {'min row':>9}  {'hess max':>9}  {'violation':>10}"
            "  block")
    lines = [head]
    for b in blocks:
        lines.append(f"{b.rows:6d}  {b.jacobian_max:9.2e}  {b.row_gradient_min:9.2e}  "
                     f"{b.hessian_max:9.2e}  {b.violation_max:10.2e}  {b.block}")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    from planner.cli import PlannerCliError, hp_mesh_arg
    from planner.examples import example
    from planner.problem import Method, PlanningInputError

    ap = argparse.ArgumentParser(prog="python -m planner.diagnostics",
                                 description="Jacobian and Hessian size per block of "
                                             "constraint rows at the kinematic guess")
    ap.add_argument("--example", default="paper-2")
    ap.add_argument("--degrees", help="one degree per element, comma-separated "
                                      "(default: the example's mesh)")
    ap.add_argument("--dense-points", type=int)
    args = ap.parse_args(argv)
    try:
        ex = example(args.example)
        method = Method(mesh=ex.mesh, **ex.method)
        if args.degrees:
            method = replace(method, mesh=hp_mesh_arg(args.degrees))
        if args.dense_points is not None:
            if args.dense_points < 0:
                raise PlannerCliError(f"--dense-points must be >= 0, got {args.dense_points}")
            method = replace(method, dense_points=args.dense_points)
    except (PlanningInputError, PlannerCliError) as exc:
        print(f"planner.diagnostics: {exc}", file=sys.stderr)
        return 2
    tr = Transcription(ex.build(), method)
    mesh = method.mesh.describe() if method.mesh else "self-refined"
    print(f"{ex.name}, mesh {mesh}, {method.dense_points} dense points, "
          f"at the kinematic guess ({tr.w.shape[0]} variables, {tr.lbg.size} rows)")
    print(format_table(conditioning(tr)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
