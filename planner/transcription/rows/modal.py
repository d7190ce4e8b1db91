"""The objective's price on each element's highest Legendre mode (Method.modal_weight):
not a row, a term of the objective beside the joints' kink price."""

from __future__ import annotations

from typing import Any

import casadi as ca

from planner.lgl import top_mode_row
from planner.transcription.rows.base import RowContext


def modal_price(ctx: RowContext) -> Any:
    """The objective's term on each element's highest Legendre mode of the scaled states
    (their coefficient squared, times the element's share of t_f in the mesh, a
    constant): a damper on the wiggle between nodes that the rows at the nodes leave
    free."""
    weight = ctx.method.modal_weight
    if not weight > 0:
        return ca.DM(0.0)
    mm = ctx.mm
    total: Any = ca.DM(0.0)
    for k, nodes in enumerate(mm.element_nodes):
        row = ca.DM(top_mode_row(int(mm.degrees[k]))).T  # (1, n + 1)
        coeff = row @ ctx.u.Xi[:, [int(i) for i in nodes]].T  # (1, nx)
        total += float(mm.fractions[k]) * ca.sumsqr(coeff)
    return weight * total
