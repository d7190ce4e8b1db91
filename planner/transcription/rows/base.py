"""A block of NLP rows, and what every row builder reads (the problem, the mesh, the
unknowns and the expressions they share)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from planner.kinematic_guess import WaypointProfile
from planner.kinematics import JerkLimitedProfile
from planner.models.base import FloatArray
from planner.problem import Method, Problem
from planner.transcription.guess import Guess
from planner.transcription.layout import Layout, LiftedKinematics, Unknowns
from planner.transcription.mesh import MeshMatrices, mesh_matrices


@dataclass(frozen=True, eq=False)
class RowBlock:
    """Rows lower <= expr <= upper under one label (planner.diagnostics names them so).

    ``limit``: the limit the rows hold, for limit_sensitivity_s (several: one per row of
    each column of the expression, cycled, as ca.vec orders); ``limit_derivative``:
    d(row)/d(ln limit) with the bounds held (an expression of w); ``power``: the power
    of the limit in the bound."""

    label: str
    expr: Any  # MX column
    lower: FloatArray
    upper: FloatArray
    limit: tuple[str, ...] = ()
    limit_derivative: Any = None
    power: int = 1

    @property
    def count(self) -> int:
        return int(self.expr.shape[0])


def rows(expr: Any, lo: Any, hi: Any, limit: str | Sequence[str] | None = None,
         d_expr: Any = None, power: int = 1, *, block: str) -> RowBlock:
    """The rows of ``expr`` (any shape: ca.vec's order) within ``lo``/``hi`` (scalars, or
    arrays of its shape)."""
    e = ca.vec(expr)
    n_e = e.shape[0]
    bounds = []
    for b in (lo, hi):
        arr = np.asarray(b, float)
        arr = arr.ravel(order="F") if arr.ndim > 1 else arr  # as ca.vec orders
        bounds.append(np.broadcast_to(arr, (n_e,)).copy())
    names = () if limit is None else (limit,) if isinstance(limit, str) else tuple(limit)
    return RowBlock(block, e, bounds[0], bounds[1], names,
                    None if d_expr is None else ca.vec(d_expr), power)


@dataclass(frozen=True, eq=False)
class RowContext:
    """What the row builders share: the problem, the mesh and its waypoints, the
    unknowns, and expressions several families use."""

    problem: Problem
    method: Method
    mm: MeshMatrices
    layout: Layout
    u: Unknowns
    guess: Guess
    profile: JerkLimitedProfile | WaypointProfile
    state_box: list[tuple[float, float]]    # (lower, upper) per state name, SI
    control_box: list[tuple[float, float]]  # ... per control name
    joints: tuple[int, ...]       # the element after each waypoint
    waypoint_nodes: list[int]     # each waypoint's node
    stop_nodes: list[int]         # the stops' nodes (hovers)
    velocity_rows: list[int]      # the states whose norm is |V|
    continuous_controls: bool     # controls equal either side of a joint
    f_rows: Any                   # f(x_i, u_i^k, z_i^k) at every element row (nx, R)
    residual_rows: Any            # the algebraic residuals there (nz, R)
    half: Any                     # h_k / 2 of each element row (1, R)
    colloc: Any                   # mm.colloc as a DM
    fractions: FloatArray | None  # the elements' shares of t_f as given (None: equal)

    def at_points(self, points: Sequence[FloatArray]) -> MeshMatrices:
        """The mesh's matrices at check points (tau per element) instead of its dense
        points."""
        mesh = self.method.mesh
        assert mesh is not None
        return mesh_matrices(mesh.segments, mesh.element_degrees, 0, self.fractions, points)

    @property
    def right(self) -> list[int]:
        """The element rows at joints, right of each: an element's first."""
        return [int(r) for r in self.mm.row_start[1:-1]]

    @property
    def left(self) -> list[int]:
        """... left of each: the element before's last."""
        return [r - 1 for r in self.right]

    @property
    def kin(self) -> LiftedKinematics:
        """The lifted s, a, J (the transcription is kinematic)."""
        assert self.u.kinematic is not None
        return self.u.kinematic

    @property
    def kin_scales(self) -> tuple[float, float, float]:
        return self.layout.scales.kinematic
