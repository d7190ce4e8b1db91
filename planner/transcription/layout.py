"""Where every unknown of the NLP lives in its vector w, and at what scale: the one
description the build (the symbols and their boxes), ``encode`` and ``decode`` share."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Literal

import casadi as ca
import numpy as np

from planner.models.base import FloatArray
from planner.transcription.mesh import MeshMatrices, end_second_derivative

# The parts of w, in their order there; each matrix column after column (as ca.vec orders)
Part = Literal["states", "controls", "algebraic", "durations", "speed", "accel",
               "jerk_rows", "end_second"]
# each part's CasADi symbol name
SYMBOL_NAMES: dict[Part, str] = {"states": "X", "controls": "U", "algebraic": "Z",
                                 "durations": "h", "speed": "s", "accel": "a",
                                 "jerk_rows": "J", "end_second": "Yend"}


@dataclass(frozen=True, eq=False)
class Scales:
    """What each unknown is divided by to be O(1): per state, control and algebraic name
    (from the guess, widened by a finite box), t_f's scale (the element durations are
    scaled by it over K), and the speed's, a's and J's (the limits, else the guess's)."""

    states: FloatArray   # (nx,)
    controls: FloatArray  # (nu,)
    algebraic: FloatArray  # (nz,)
    time_s: float
    speed_m_s: float
    accel_m_s2: float
    jerk_m_s3: float

    @property
    def kinematic(self) -> tuple[float, float, float]:
        """The speed's, a's and J's scales."""
        return self.speed_m_s, self.accel_m_s2, self.jerk_m_s3


@dataclass(frozen=True, eq=False)
class LiftedKinematics:
    """The lifted speed s and a (at the nodes) and J (at the element rows): scaled
    symbols (``Si``...) and their values (``S = vs Si``...)."""

    Si: Any
    Ai: Any
    Ji: Any
    S: Any
    A: Any
    J: Any


@dataclass(frozen=True, eq=False)
class Unknowns:
    """The NLP's unknowns as CasADi MX: each scaled symbol (``Xi``: what IPOPT moves) and
    its value in SI units (``X = diag(sx) Xi``)."""

    w: Any   # every symbol, in the layout's order
    Xi: Any  # states at the nodes (nx, Nn)
    X: Any
    Ui: Any  # controls at the element rows (nu, R): an element's own end values
    U: Any
    Zi: Any  # algebraic unknowns at the element rows (nz, R)
    Z: Any
    Hi: Any  # element durations (K,), scaled by st / K
    hk: Any  # ... in s
    tf: Any  # t_f = sum of hk (s)
    kinematic: LiftedKinematics | None
    Yi: Any  # V'' at the two hover ends (3, 2), scaled by J's scale; None unless lifted

    def halves(self, elem_of: np.ndarray) -> Any:
        """Row vector of h_k / 2 for the element of each entry."""
        sel = np.zeros((elem_of.size, int(self.Hi.shape[0])))
        sel[np.arange(elem_of.size), elem_of] = 0.5
        return (ca.DM(sel) @ self.hk).T


@dataclass(frozen=True, eq=False)
class NodeValues:
    """A solution's node values, unscaled: states (nx, Nn), controls and algebraic
    unknowns at the element rows ((nu, R), (nz, R)), the element durations (K,); the
    lifted speed, a (Nn,) and J (R,) when the NLP has them, else None."""

    states: FloatArray
    control_rows: FloatArray
    algebraic: FloatArray
    durations_s: FloatArray
    speed_m_s: FloatArray | None
    accel_m_s2: FloatArray | None
    jerk_rows_m_s3: FloatArray | None

    @property
    def tf_s(self) -> float:
        return float(np.sum(self.durations_s))


@dataclass(frozen=True, eq=False)
class Layout:
    """The unknowns of one transcription, in w's order: the node states (nx x Nn), the
    element-row controls (nu x R) and algebraic unknowns (nz x R), the K element
    durations; when ``kinematic`` (a |V|, a or J limit), the lifted speed s and a at the
    nodes and J at the element rows; when ``end_jerk_lifted``, V'' at the two hover
    ends (3 x 2). ``scales``: what each is divided by in w."""

    n_states: int
    n_controls: int
    n_algebraic: int
    n_nodes: int
    n_rows: int
    n_elements: int
    kinematic: bool
    end_jerk_lifted: bool
    scales: Scales

    def shapes(self) -> list[tuple[Part, tuple[int, ...]]]:
        """Each part of w and its shape, in w's order."""
        nn, nr = self.n_nodes, self.n_rows
        out: list[tuple[Part, tuple[int, ...]]] = [
            ("states", (self.n_states, nn)), ("controls", (self.n_controls, nr)),
            ("algebraic", (self.n_algebraic, nr)), ("durations", (self.n_elements,))]
        if self.kinematic:
            out += [("speed", (nn,)), ("accel", (nn,)), ("jerk_rows", (nr,))]
        if self.end_jerk_lifted:
            out.append(("end_second", (3, 2)))
        return out

    @property
    def size(self) -> int:
        return sum(int(np.prod(shape)) for _, shape in self.shapes())

    def slice(self, part: Part) -> slice:
        """Where ``part`` lives in w."""
        start = 0
        for name, shape in self.shapes():
            n = int(np.prod(shape))
            if name == part:
                return slice(start, start + n)
            start += n
        raise KeyError(f"no {part} in this transcription's unknowns")

    def pack(self, parts: Mapping[Part, Any]) -> FloatArray:
        """One vector from a value (scaled) per part, each a matrix of its shape or flat."""
        out = []
        for name, shape in self.shapes():
            a = np.asarray(parts[name], dtype=float)
            if a.size != int(np.prod(shape)):
                raise ValueError(f"{name}: {a.size} values for shape {shape}")
            out.append(a.ravel(order="F"))
        return np.concatenate(out)

    def unpack(self, w: Any) -> dict[Part, FloatArray]:
        """Each part of ``w`` (scaled) in its shape."""
        v = np.asarray(w, dtype=float).reshape(-1)
        if v.size != self.size:
            raise ValueError(f"{v.size} values for {self.size} unknowns")
        out: dict[Part, FloatArray] = {}
        for name, shape in self.shapes():
            sl = self.slice(name)
            out[name] = v[sl].reshape(shape, order="F") if len(shape) == 2 else v[sl]
        return out

    def scaled(self, part: Part, values: Any) -> FloatArray:
        """``values`` (SI) of ``part`` as w holds them."""
        sc, v = self.scales, np.asarray(values, dtype=float)
        if part in ("states", "controls", "algebraic"):
            return np.asarray(v / self._per_name(part)[:, None])
        if part == "durations":
            return np.asarray(v * self.n_elements / sc.time_s)
        return np.asarray(v / self._scalar(part))

    def unscaled(self, part: Part, values: FloatArray) -> FloatArray:
        """w's ``values`` of ``part`` in SI units."""
        if part in ("states", "controls", "algebraic"):
            return np.asarray(values * self._per_name(part)[:, None])
        if part == "durations":
            return np.asarray(values * self.scales.time_s / self.n_elements)
        return np.asarray(values * self._scalar(part))

    def _per_name(self, part: Part) -> FloatArray:
        sc = self.scales
        return {"states": sc.states, "controls": sc.controls, "algebraic": sc.algebraic}[part]

    def _scalar(self, part: Part) -> float:
        sc = self.scales
        return {"speed": sc.speed_m_s, "accel": sc.accel_m_s2, "jerk_rows": sc.jerk_m_s3,
                "end_second": sc.jerk_m_s3}[part]

    def unknowns(self) -> Unknowns:
        """The symbols of w and their SI values."""
        sym = {name: ca.MX.sym(SYMBOL_NAMES[name], *shape) for name, shape in self.shapes()}
        w = ca.vertcat(*[ca.vec(s) if len(shape) == 2 else s
                         for (_, shape), s in zip(self.shapes(), sym.values(), strict=True)])
        sc = self.scales
        Xi, Ui, Zi, Hi = sym["states"], sym["controls"], sym["algebraic"], sym["durations"]
        hk = (sc.time_s / self.n_elements) * Hi
        kin = None
        if self.kinematic:
            Si, Ai, Ji = sym["speed"], sym["accel"], sym["jerk_rows"]
            kin = LiftedKinematics(Si, Ai, Ji, sc.speed_m_s * Si, sc.accel_m_s2 * Ai,
                                   sc.jerk_m_s3 * Ji)
        return Unknowns(w=w, Xi=Xi, X=ca.diag(ca.DM(sc.states)) @ Xi,
                        Ui=Ui, U=ca.diag(ca.DM(sc.controls)) @ Ui,
                        Zi=Zi, Z=ca.diag(ca.DM(sc.algebraic)) @ Zi if self.n_algebraic else Zi,
                        Hi=Hi, hk=hk, tf=ca.sum1(hk), kinematic=kin,
                        Yi=sym.get("end_second"))

    def encode(self, mm: MeshMatrices, velocity_rows: list[int], states: FloatArray,
               control_rows: FloatArray, algebraic: FloatArray,
               durations_s: FloatArray) -> FloatArray:
        """w from node values (decode's inverse; not clipped to the box).

        The lifted unknowns are made consistent with the states: s = |V| at the nodes, a
        and J the derivatives of s and a along each element (a node's a the mean of the
        element rows that meet there), and V'' at the hover ends when they are lifted.
        """
        h = np.asarray(durations_s, dtype=float)
        values: dict[Part, Any] = {"states": states, "controls": control_rows,
                                   "algebraic": algebraic, "durations": h}
        if self.kinematic:
            rows_h = 0.5 * h[mm.row_elem]
            speed = np.linalg.norm(states[velocity_rows, :], axis=0)
            speed[[0, -1]] = 0.0
            per_row = (mm.colloc @ speed) / rows_h
            accel = (np.bincount(mm.row_node, per_row, self.n_nodes)
                     / np.bincount(mm.row_node, minlength=self.n_nodes))
            values["speed"], values["accel"] = speed, accel
            values["jerk_rows"] = (mm.colloc @ accel) / rows_h
            if self.end_jerk_lifted:
                values["end_second"] = end_second_derivative(mm, states[velocity_rows, :], h)
        return self.pack({name: self.scaled(name, v) for name, v in values.items()})

    def decode(self, w: Any) -> NodeValues:
        """The node values (unscaled) of a solution vector."""
        p = {name: self.unscaled(name, v) for name, v in self.unpack(w).items()}
        return NodeValues(p["states"], p["controls"], p["algebraic"], p["durations"],
                          p.get("speed"), p.get("accel"), p.get("jerk_rows"))
