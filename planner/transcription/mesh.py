"""The constant matrices of an hp mesh of LGL elements: differentiation, the assembled
Galerkin form, quadrature weights, and interpolation between the nodes."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from planner import lgl
from planner.models.base import FloatArray
from planner.problem import PlanningInputError


@dataclass(frozen=True, eq=False)
class MeshMatrices:
    """Constant matrices of an hp mesh: K elements, element k of degree n_k; Nn nodes,
    R = sum_k (n_k + 1) element rows."""

    fractions: FloatArray            # (K,) element share of t_f
    starts: FloatArray               # (K,) element start as a fraction of t_f
    node_fraction: FloatArray        # (Nn,) node time / t_f
    element_nodes: list[np.ndarray]  # K arrays of node indices
    galerkin: FloatArray             # (Nn, Nn) assembled w_i d_ij
    mass: FloatArray                 # (Nn,) assembled w_i frac_k / 2
    colloc: FloatArray               # (R, Nn) d of each element, scattered
    row_node: np.ndarray             # (R,) node of each element row
    row_half_frac: FloatArray        # (R,) frac_k / 2 of each element row
    dense: FloatArray                # (P, Nn) interpolation at the dense points
    dense_deriv: FloatArray          # (P, Nn) d/dtau at the dense points
    dense_deriv2: FloatArray         # (P, Nn) d2/dtau2 at the dense points
    dense_half_frac: FloatArray      # (P,)
    dense_elem_rows: FloatArray      # (P, R) interpolation of element-row values (J)
    dense_fraction: FloatArray       # (P,) dense point time / t_f
    row_elem: np.ndarray             # (R,) element of each element row
    dense_elem: np.ndarray           # (P,) element of each dense point
    node_mass: FloatArray            # (Nn, K) w_i / 2 of node i in element k (summed)
    row_scatter_w: FloatArray        # (Nn, R) w_i at (node of row, row)
    block_d: FloatArray              # (R, R) block-diagonal d
    dense_elem_rows_d: FloatArray    # (P, R) d/dtau of element-row values at dense points
    degrees: tuple[int, ...]         # (K,) n_k
    row_start: np.ndarray            # (K + 1,) first element row of each element, then R

    def element_rows(self, k: int) -> slice:
        """The element rows of element k."""
        return slice(int(self.row_start[k]), int(self.row_start[k + 1]))


def interval_points(tau: FloatArray, points: int) -> FloatArray:
    """``points`` equally spaced points strictly inside every interval of ``tau``."""
    s = np.arange(1, points + 1) / (points + 1)
    return np.asarray((tau[:-1, None] + s[None, :] * np.diff(tau)[:, None]).reshape(-1))


def mesh_matrices(segments: int, degree: int | Sequence[int], dense_points: int,
                  fractions: FloatArray | None = None,
                  points: Sequence[FloatArray] | None = None) -> MeshMatrices:
    """The matrices of ``segments`` elements of ``degree`` (one for all, or one each).

    The between-node ("dense") matrices are at ``dense_points`` equally spaced points in
    every node interval, or, with ``points``, at those tau in [-1, 1] of each element (at
    +-1 the element's own end node, its own derivatives)."""
    K = segments
    degs = (degree,) * K if isinstance(degree, int) else tuple(int(n) for n in degree)
    if len(degs) != K:
        raise PlanningInputError(f"mesh: {len(degs)} element degrees for {K} elements; "
                                 f"give one degree or one per element")
    rules = {n: lgl.LGL.of_degree(n) for n in set(degs)}
    frac = np.full(K, 1.0 / K) if fractions is None else np.asarray(fractions, float)
    frac = frac / frac.sum()
    starts = np.concatenate([[0.0], np.cumsum(frac)[:-1]])
    node_start = np.concatenate([[0], np.cumsum(degs)])
    row_start = np.concatenate([[0], np.cumsum(np.asarray(degs) + 1)])
    nn, nr = int(node_start[-1]) + 1, int(row_start[-1])
    elem = [np.arange(node_start[k], node_start[k] + degs[k] + 1) for k in range(K)]
    m = dense_points
    if points is not None and len(points) != K:
        raise ValueError(f"check points for {len(points)} elements of {K}")
    at_of = [np.sort(np.asarray(points[k], dtype=float)) if points is not None
             else (interval_points(rules[degs[k]].tau, m) if m else np.zeros(0))
             for k in range(K)]
    per = [a.size for a in at_of]
    dense_start = np.concatenate([[0], np.cumsum(per)])
    npts = int(dense_start[-1])
    gal, mass = np.zeros((nn, nn)), np.zeros(nn)
    coll, block = np.zeros((nr, nn)), np.zeros((nr, nr))
    node_frac, node_mass = np.zeros(nn), np.zeros((nn, K))
    scatter = np.zeros((nn, nr))
    dense, dderiv, dderiv2 = np.zeros((npts, nn)), np.zeros((npts, nn)), np.zeros((npts, nn))
    delem, delem_d = np.zeros((npts, nr)), np.zeros((npts, nr))
    dfrac = np.zeros(npts)
    row_half, dhalf = np.zeros(nr), np.zeros(npts)
    row_elem, dense_elem = np.zeros(nr, dtype=int), np.zeros(npts, dtype=int)
    for k, idx in enumerate(elem):
        L = rules[degs[k]]
        rows = slice(int(row_start[k]), int(row_start[k + 1]))
        gal[np.ix_(idx, idx)] += L.w[:, None] * L.d
        mass[idx] += L.w * frac[k] / 2.0
        coll[rows, idx] = L.d
        block[rows, rows] = L.d
        node_frac[idx] = starts[k] + (L.tau + 1.0) * frac[k] / 2.0
        node_mass[idx, k] += L.w / 2.0
        scatter[idx, np.arange(rows.start, rows.stop)] = L.w
        row_half[rows], row_elem[rows] = frac[k] / 2.0, k
        if at_of[k].size:
            at = at_of[k]
            interp = lgl.interpolation_matrix(L.tau, at)
            pts = slice(int(dense_start[k]), int(dense_start[k + 1]))
            dense[pts, idx] = interp
            dderiv[pts, idx] = interp @ L.d
            dderiv2[pts, idx] = interp @ L.d @ L.d
            delem[pts, rows] = interp
            delem_d[pts, rows] = interp @ L.d
            dfrac[pts] = starts[k] + (at + 1.0) * frac[k] / 2.0
            dhalf[pts], dense_elem[pts] = frac[k] / 2.0, k
    return MeshMatrices(frac, starts, node_frac, elem, gal, mass, coll, np.concatenate(elem),
                        row_half, dense, dderiv, dderiv2, dhalf, delem, dfrac, row_elem,
                        dense_elem, node_mass, scatter, block, delem_d, degs, row_start)


def interior_interpolation(mm: MeshMatrices, points: int) -> FloatArray:
    """(sum_k n_k points, Nn): interpolation at ``points`` equally spaced points strictly
    inside every node interval of every element."""
    blocks = []
    for k, idx in enumerate(mm.element_nodes):
        tau = lgl.nodes(mm.degrees[k])
        interp = lgl.interpolation_matrix(tau, interval_points(tau, points))
        block = np.zeros((interp.shape[0], mm.node_fraction.size))
        block[:, idx] = interp
        blocks.append(block)
    return np.vstack(blocks)


def end_second_derivative(mm: MeshMatrices, values: FloatArray,
                          durations_s: FloatArray) -> FloatArray:
    """d2/dt2 of node values (rows x nodes) at the first and the last node: (rows, 2)."""
    rows_h = 0.5 * np.asarray(durations_s, dtype=float)[mm.row_elem]
    first = (values @ mm.colloc.T) / rows_h
    second = (first @ mm.block_d.T) / rows_h
    return np.asarray(second[:, [0, -1]], dtype=float)
