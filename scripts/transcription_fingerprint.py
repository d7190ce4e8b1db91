"""Fingerprint the NLPs planner.transcription builds, to show a refactor left them alone.

For a handful of problems (the examples on small meshes, point-mass hops with an
obstacle, waypoints of every kind, a heading at a waypoint, the Method switches that add
or move rows) it records, without solving: the unknowns' bounds and start, the rows'
bounds, each row block's label and place, each row group's size, the objective and rows
at the start and at two seeded perturbations of it, the same for the NLP extended by
check points (and built with them at once), the limit sensitivities at seeded
multipliers, and the encode/decode round trip. ``record OUT.npz`` writes them;
``compare OUT.npz`` rebuilds and reports, per problem, which arrays are bit-for-bit
equal and the largest difference of any that are not.

    .venv/bin/python scripts/transcription_fingerprint.py record /tmp/before.npz
    .venv/bin/python scripts/transcription_fingerprint.py compare /tmp/before.npz
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from dataclasses import asdict
from typing import Any

import casadi as ca
import numpy as np

from planner.examples import example
from planner.models.point_mass import PointMassModel
from planner.problem import Mesh, Method, Problem, VerticalCylinder, Waypoint, hover_to_hover
from planner.solve import _fractions
from planner.transcription import NodeValues, Transcription


def _example(name: str, mesh: Mesh, **method: Any) -> tuple[Problem, Method]:
    ex = example(name)
    return ex.build(), Method(**{**ex.method, **method, "mesh": mesh})


def _point_mass(distance_m: float = 24.0, **kwargs: Any) -> Problem:
    args: dict[str, Any] = dict(speed_max_m_s=3.8, accel_max_m_s2=0.8, jerk_max_m_s3=0.85,
                                state_bounds={}, control_bounds={})
    args.update(kwargs)
    return hover_to_hover(PointMassModel(), (0.0, 0.0, -10.0), (distance_m, 0.0, -10.0),
                          **args)


def _headed() -> Problem:
    from planner.models import model_named

    return hover_to_hover(model_named("quadrotor"), (0.0, 0.0, -5.0), (8.0, 0.0, -5.0),
                          speed_max_m_s=3.0,
                          waypoints=(Waypoint((4.0, 2.0, -5.0), yaw_rad=1.5708),))


CASES: dict[str, Callable[[], tuple[Problem, Method]]] = {
    "paper-1 4x5": lambda: _example("paper-1", Mesh(4, 5)),
    "paper-2 6x5": lambda: _example("paper-2", Mesh(6, 5)),
    "paper-2 4x5 collocation": lambda: _example("paper-2", Mesh(4, 5),
                                                transcription="collocation"),
    "paper-2 4x5 lifted, node rows, c1 controls, dense": lambda: _example(
        "paper-2", Mesh(4, 5), end_jerk_lifted=True, node_speed_rows=True,
        c1_controls=True, dense_points=2, c1_states=("px", "theta")),
    "paper-2 hp [6,5,5,6]": lambda: _example("paper-2", Mesh.of_degrees((6, 5, 5, 6))),
    "gates-4 5x8": lambda: _example("gates-4", Mesh(5, 8, legs=(1, 1, 1, 1, 1))),
    "survey-point 5x8": lambda: _example("survey-point", Mesh(5, 8, legs=(1, 1, 1, 1, 1))),
    "forest 4x5": lambda: _example("forest", Mesh(4, 5)),
    "point mass + cylinder 6x5": lambda: (
        _point_mass(obstacles=(VerticalCylinder((12.0, -0.5), 2.0, clearance_m=0.5),)),
        Method(mesh=Mesh(6, 5))),
    "point mass, stop and gate, 6x5": lambda: (
        _point_mass(20.0, waypoints=(
            Waypoint((6.0, 3.0, -10.0), "stop", dwell_s=1.0),
            Waypoint((13.0, -2.0, -10.0), "gate", radius_m=0.75,
                     normal_ned=(1.0, 0.0, 0.0)))),
        Method(mesh=Mesh(6, 5), node_speed_rows=True)),
    "point mass, stop, collocation, 4x5": lambda: (
        _point_mass(16.0, waypoints=(Waypoint((8.0, 2.0, -10.0), "stop"),)),
        Method(mesh=Mesh(4, 5), transcription="collocation")),
    "point mass, one element, no jerk limit": lambda: (
        _point_mass(10.0, jerk_max_m_s3=None, tf_max_s=30.0),
        Method(mesh=Mesh(1, 12), align_joints=False)),
    "quadrotor, waypoint yaw_rad, 4x8": lambda: (_headed(), Method(mesh=Mesh(4, 8))),
}


def _checks(tr: Transcription, seed: int) -> list[np.ndarray]:
    """Check points per element: a few inside, and the element's ends on some."""
    rng = np.random.default_rng(seed)
    out = []
    for k in range(tr.mm.fractions.size):
        pts = list(rng.uniform(-0.95, 0.95, size=2))
        if k % 2:
            pts += [-1.0, 1.0]
        out.append(np.array(pts))
    return out


def _values(v: NodeValues) -> dict[str, np.ndarray]:
    """decode's node values as arrays by name."""
    return {k: np.asarray(x, dtype=float) for k, x in asdict(v).items() if x is not None}


def fingerprint(tr: Transcription, tag: str, seed: int) -> dict[str, np.ndarray]:
    out: dict[str, np.ndarray] = {}
    rng = np.random.default_rng(seed)
    for name in ("w0", "lbw", "ubw", "lbg", "ubg", "c0_mask"):
        out[f"{tag}/{name}"] = np.asarray(getattr(tr, name))
    out[f"{tag}/fix_slice"] = np.array([tr.fix_slice.start, tr.fix_slice.stop])
    out[f"{tag}/group_rows"] = np.array([int(g.shape[0]) for g in tr.row_groups])
    out[f"{tag}/blocks"] = np.array([f"{n}\t{s}\t{c}" for n, s, c in tr.row_blocks])
    out[f"{tag}/limit_rows"] = np.array([
        f"{','.join((n,) if isinstance(n, str) else n)}\t{s}\t{c}\t{d is None}\t{p}"
        for n, s, c, d, p in tr.limit_rows])
    out[f"{tag}/limit_boxes"] = np.array([f"{n}\t{s.start}\t{s.stop}"
                                          for n, s in tr.limit_boxes])
    fg = ca.Function("fg", [tr.w], [tr.nlp["f"], tr.nlp["g"]])
    g_c0 = ca.Function("g_c0", [tr.w], [tr.nlp_c0["g"]])
    w0 = np.asarray(tr.w0, dtype=float)
    points = {"w0": w0,
              "w1": w0 + 0.05 * rng.standard_normal(w0.size),
              "w2": w0 * (1.0 + 0.2 * rng.standard_normal(w0.size))}
    for name, w in points.items():
        f, g = fg(w)
        out[f"{tag}/f@{name}"] = np.asarray(f, dtype=float).ravel()
        out[f"{tag}/g@{name}"] = np.asarray(g, dtype=float).ravel()
    out[f"{tag}/g_c0@w1"] = np.asarray(g_c0(points["w1"]), dtype=float).ravel()
    lam_g = rng.standard_normal(tr.lbg.size)
    lam_x = rng.standard_normal(tr.lbw.size)
    sens = tr.limit_sensitivity_s(points["w1"], lam_x, lam_g)
    out[f"{tag}/sensitivity"] = np.array([f"{k}\t{v!r}" for k, v in sorted(sens.items())])
    for name, v in _values(tr.decode(points["w1"])).items():
        out[f"{tag}/decode/{name}"] = v
    vals = _values(tr.decode(points["w1"]))
    out[f"{tag}/encode"] = tr.encode(vals["states"], vals["control_rows"], vals["algebraic"],
                                     vals["durations_s"])
    return out


def build(name: str) -> dict[str, np.ndarray]:
    problem, method = CASES[name]()
    fractions = _fractions(problem, method)
    tr = Transcription(problem, method, fractions)
    out = fingerprint(tr, f"{name}", 0)
    pts = _checks(tr, 1)
    ext = tr.extended(pts)
    out.update(fingerprint(ext, f"{name}/extended", 2))
    at_once = Transcription(problem, method, fractions, [pts])
    out.update(fingerprint(at_once, f"{name}/with checks", 2))
    ext2 = ext.extended(_checks(tr, 3))
    out.update(fingerprint(ext2, f"{name}/extended twice", 4))
    return out


def main(argv: list[str]) -> int:
    if len(argv) != 3 or argv[1] not in ("record", "compare"):
        print(__doc__)
        return 2
    arrays: dict[str, np.ndarray] = {}
    for name in CASES:
        arrays.update(build(name))
        print(f"built {name}", flush=True)
    if argv[1] == "record":
        np.savez_compressed(argv[2], **arrays)
        print(f"{len(arrays)} arrays to {argv[2]}")
        return 0
    stored = np.load(argv[2])
    bad = 0
    for name in CASES:
        keys = sorted(k for k in set(stored.files) | set(arrays)
                      if k == name or k.startswith(name + "/"))
        exact, worst = 0, []
        for k in keys:
            if k not in stored.files or k not in arrays:
                worst.append(f"{k}: only in {'new' if k in arrays else 'stored'}")
                continue
            a, b = stored[k], arrays[k]
            if a.shape == b.shape and a.dtype == b.dtype and np.array_equal(
                    a, b, equal_nan=a.dtype.kind == "f"):
                exact += 1
                continue
            if a.shape == b.shape and a.dtype.kind == "f" and b.dtype.kind == "f":
                with np.errstate(invalid="ignore"):  # inf - inf where a bound is infinite
                    d = np.abs(a - b) / np.maximum(1.0, np.abs(a))
                worst.append(f"{k}: max relative difference {np.nanmax(d):.3g}")
            else:
                worst.append(f"{k}: differs ({a.shape} {a.dtype} vs {b.shape} {b.dtype})")
        bad += len(worst)
        print(f"{name}: {exact} of {len(keys)} arrays bit-for-bit equal")
        for line in worst:
            print(f"    {line}")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
