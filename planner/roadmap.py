"""A collision-free initial path through an obstacle field: a visibility roadmap.

Obstacles make the minimum-time NLP non-convex: IPOPT converges (if at all) to an
optimum on the side of each obstacle its initial guess lies on, and from a guess through
an obstacle it often does not converge (docs/planner.md: 1000 iterations to nowhere
from the straight line through a ball 0.3 m off it). So the guess follows a path that
clears every obstacle, and the plan file says which side of each it took.

The path (:func:`route`):

1. the straight line, when it clears every obstacle's margin by ``LINE_PAD_M``;
2. else the shortest path through a visibility roadmap. Its nodes sit round each
   obstacle grown by its margin and a pad (``PAD_M`` + ``PAD_FRACTION`` of its radius,
   or of a box's shorter half footprint, margins included):
   a ring of ``RING`` nodes on the polygon circumscribing a vertical cylinder, the four
   corners of a box's footprint, at the start's and the goal's height (for a climb both;
   a vertical obstacle's shortest way round is the plane one at any height), points
   along a box's edges just above its top and below its bottom (over a low building,
   under a bridge: its corners, up to ``EDGE_POINTS`` along each edge and where the
   straight line's ground track crosses it; in 3-D a shortest path bends on edges, not
   only at vertices), and round a sphere rings at its equator, at +-45 degrees and at
   the two heights where they cut it, and its two poles. Every pair of nodes whose segment
   clears every obstacle grown by half its pad is an edge (exact segment tests: the
   closest point to a sphere's centre, to a cylinder's axis in the plane, a slab test
   on the grown box, which is conservative at its rounded corners); nodes outside the
   position bounds (HeLion: down <= 0) are dropped. Dijkstra on edge lengths from start
   to goal. In the plane, among polygons, the shortest path runs along the visibility
   graph of their vertices (Lozano-Perez and Wesley, "An algorithm for planning
   collision-free paths among polyhedral obstacles", CACM 22(10), 1979); in 3-D the
   shortest path among polyhedra is NP-hard (Canny and Reif, "New lower bound
   techniques for robot motion planning problems", FOCS 1987), hence the layered
   nodes: near the shortest round vertical cylinders (as circumscribed octagons) and
   tall boxes, where the path then climbs linearly in its ground length, and a sampled
   approximation round spheres and over boxes. Without a path at the full pad, at a
   quarter and a twentieth of it.
3. The path is shortened (greedy: from each corner straight to the farthest corner it
   sees), made to climb linearly in its ground length where that clears, cut at its
   corners (Chaikin's scheme, "An algorithm for high speed curve generation",
   Computer Graphics and Image Processing 3, 1974: each corner replaced by the points
   a quarter along its two legs, or a tenth, or a 25th), ``SMOOTHING_PASSES`` times,
   and convolved with a Gaussian along its length (the widest of ``SIGMAS_M`` that
   clears; the ends held by reflecting the path through them), sampled every
   ``DENSE_STEP_M``. Each step is kept only where it clears every obstacle by half its
   pad.

The jerk-limited profile along it is then the guess (planner.transcription), with the
curve's own velocity, acceleration and jerk (:func:`motion_along`).

:func:`passing_sides` names the side of each obstacle a path passes where it comes
closest: ``left`` or ``right`` (the path goes by the obstacle's left or right side, as
the vehicle flies; the obstacle is then on its right or left), ``over`` or ``under``.
The guess's sides are the plan's ``problem.method.path_sides``, the plan's own its
validation's ``clearances[k].side``.
"""

from __future__ import annotations

import itertools
import math
import weakref
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from planner.models.base import FloatArray
from planner.problem import Obstacle, Problem, Sphere, VerticalCylinder

LINE_PAD_M = 0.1  # the straight line is kept where it clears every margin by this
PAD_M = 0.3  # roadmap nodes keep this beyond an obstacle's margin, plus
PAD_FRACTION = 0.1  # this share of its size (radius, or a box's shorter half footprint)
RING = 8  # nodes per ring round a cylinder or a sphere's latitude
EDGE_STEP_M = 2.0  # nodes along a box's top and bottom edges this far apart, at most
EDGE_POINTS = 8  # ... this many pieces per edge
SMOOTHING_PASSES = 3
CUT_RATIOS = (0.25, 0.1, 0.04)  # corner cuts tried in turn, as a share of each leg
PAD_SCALES = (1.0, 0.25, 0.05)  # pads tried in turn while no path is found
DENSE_STEP_M = 0.1  # the smoothed path's points are this far apart
SIGMAS_M = (2.0, 1.0, 0.5, 0.25, 0.1)  # Gaussian smoothing widths tried, widest first
SIDE_STEP_M = 0.05  # passing_sides looks at the path every this far
ROUND_M = 3.0  # a pass-through or gate corner is rounded within this of its waypoint
ROUND_SHARE = 0.4  # ... and within this share of either leg


@dataclass(frozen=True)
class Route:
    """The guess's path: corners (m, 3) NED from start to goal, the side of each obstacle
    it passes (:func:`passing_sides`), how it was found, its length and the roadmap's
    size (0 nodes for the straight line)."""

    path_ned_m: FloatArray
    sides: tuple[str, ...]
    method: str
    length_m: float
    straight_m: float
    nodes: int = 0
    edges: int = 0
    pad_scale: float = 1.0
    smooth: bool = False  # a dense smooth curve (its derivatives by finite differences)
    waypoint_s_m: tuple[float, ...] = ()  # arc length at each waypoint (a vertex of it)

    def to_dict(self) -> dict[str, Any]:
        """What the plan file's ``problem.method.guess_route`` holds."""
        return {"method": self.method, "length_m": self.length_m,
                "straight_line_m": self.straight_m, "corners": int(self.path_ned_m.shape[0]),
                "roadmap_nodes": self.nodes, "roadmap_edges": self.edges,
                "pad_scale": self.pad_scale}


@dataclass(frozen=True)
class _Shape:
    """One obstacle grown by its margin: ``kind`` sphere, cylinder or box; ``radius``
    (sphere, cylinder) or ``half`` (box) include the margin; ``pad`` is the roadmap's."""

    kind: str
    centre: FloatArray
    radius: float
    half: FloatArray
    pad: float


def _shape(ob: Obstacle, margin_m: float) -> _Shape:
    if isinstance(ob, Sphere):
        r = ob.radius_m + margin_m
        return _Shape("sphere", np.asarray(ob.centre_ned_m, float), r, np.full(3, r),
                      PAD_M + PAD_FRACTION * r)
    if isinstance(ob, VerticalCylinder):
        r = ob.radius_m + margin_m
        return _Shape("cylinder", np.array([*ob.centre_ne_m, 0.0]), r,
                      np.array([r, r, math.inf]), PAD_M + PAD_FRACTION * r)
    half = np.asarray(ob.half_m) + margin_m
    return _Shape("box", np.asarray(ob.centre_ned_m, float), 0.0, half,
                  PAD_M + PAD_FRACTION * float(min(half[0], half[1])))


def _segment_clear(sh: _Shape, a: FloatArray, b: FloatArray, grow: float) -> np.ndarray:
    """Whether each segment a[i] -> b[i] ((n, 3) each) stays outside ``sh`` grown by
    ``grow`` (m)."""
    d = b - a
    if sh.kind == "box":
        lo, hi = sh.centre - sh.half - grow, sh.centre + sh.half + grow
        with np.errstate(divide="ignore", invalid="ignore"):
            t1, t2 = (lo - a) / d, (hi - a) / d
        parallel = np.abs(d) < 1e-12
        inside = (a >= lo) & (a <= hi)
        t_in = np.where(parallel, np.where(inside, -np.inf, np.inf), np.minimum(t1, t2))
        t_out = np.where(parallel, np.where(inside, np.inf, -np.inf), np.maximum(t1, t2))
        enter = np.maximum(np.max(t_in, axis=1), 0.0)
        leave = np.minimum(np.min(t_out, axis=1), 1.0)
        return np.asarray(enter > leave)
    axes = 3 if sh.kind == "sphere" else 2
    dd, ac = d[:, :axes], sh.centre[:axes] - a[:, :axes]
    length_sq = np.sum(dd * dd, axis=1)
    t = np.clip(np.sum(ac * dd, axis=1) / np.where(length_sq > 1e-18, length_sq, 1.0), 0, 1)
    gap = ac - t[:, None] * dd
    return np.asarray(np.sum(gap * gap, axis=1) >= (sh.radius + grow) ** 2)


def _all_clear(shapes: Sequence[_Shape], a: FloatArray, b: FloatArray,
               grows: Sequence[float]) -> np.ndarray:
    ok = np.ones(a.shape[0], dtype=bool)
    for sh, g in zip(shapes, grows, strict=True):
        idx = np.flatnonzero(ok)
        if idx.size == 0:
            break
        ok[idx] = _segment_clear(sh, a[idx], b[idx], g)
    return ok


def _ring(centre_xy: FloatArray, radius: float, z: float, count: int = RING) -> FloatArray:
    """``count`` points at z on the polygon circumscribing the circle ``radius``."""
    ang = 2.0 * math.pi * np.arange(count) / count
    r = radius / math.cos(math.pi / count)
    return np.column_stack([centre_xy[0] + r * np.cos(ang), centre_xy[1] + r * np.sin(ang),
                            np.full(count, z)])


def _rim(lo: FloatArray, hi: FloatArray, track: FloatArray) -> FloatArray:
    """Points (n, 2) on the rectangle [lo, hi] (north, east): its corners, up to
    EDGE_POINTS along each edge, and where the ground track ``track`` (2, 3) crosses it."""
    corners = np.array([[lo[0], lo[1]], [lo[0], hi[1]], [hi[0], hi[1]], [hi[0], lo[1]]])
    out = [corners]
    for a, b in zip(corners, np.roll(corners, -1, axis=0), strict=True):
        n = min(EDGE_POINTS, math.ceil(float(np.linalg.norm(b - a)) / EDGE_STEP_M))
        f = np.arange(1, n)[:, None] / n
        out.append(a + f * (b - a))
    a, d = track[0, :2], track[1, :2] - track[0, :2]
    for axis in (0, 1):
        if abs(d[axis]) < 1e-12:
            continue
        for edge in (lo[axis], hi[axis]):
            t = (edge - a[axis]) / d[axis]
            p = a + t * d
            other = 1 - axis
            if 0.0 <= t <= 1.0 and lo[other] <= p[other] <= hi[other]:
                out.append(p[None, :])
    return np.vstack(out)


def _nodes(sh: _Shape, levels: Sequence[float], pad: float, track: FloatArray
           ) -> FloatArray:
    """The roadmap's nodes round one grown obstacle (module doc)."""
    out: list[FloatArray] = []
    if sh.kind == "cylinder":
        out += [_ring(sh.centre, sh.radius + pad, z) for z in levels]
    elif sh.kind == "box":
        lo, hi = sh.centre - sh.half - pad, sh.centre + sh.half + pad
        corners = np.array([[lo[0], lo[1]], [lo[0], hi[1]], [hi[0], hi[1]], [hi[0], lo[1]]])
        for z in levels:
            out.append(np.column_stack([corners, np.full(4, z)]))
        rim = _rim(lo, hi, track)
        for z in (lo[2], hi[2]):  # over its top, under its bottom
            out.append(np.column_stack([rim, np.full(rim.shape[0], z)]))
    else:
        r = (sh.radius + pad) / math.cos(math.pi / RING)  # every node outside the ball
        c = sh.centre
        for lat in (0.0, math.pi / 4, -math.pi / 4):
            out.append(_ring(c, r * math.cos(lat), c[2] + r * math.sin(lat)))
        out.append(np.array([[c[0], c[1], c[2] - r], [c[0], c[1], c[2] + r]]))
        for z in levels:
            dz = z - c[2]
            if abs(dz) < sh.radius + pad:
                out.append(_ring(c, math.sqrt((sh.radius + pad) ** 2 - dz ** 2), z))
    return np.vstack(out)


def _inside_bounds(problem: Problem, p: FloatArray) -> np.ndarray:
    ok = np.ones(p.shape[0], dtype=bool)
    for i, name in enumerate(("px", "py", "pz")):
        lo, hi = problem.state_bounds.get(name, (-math.inf, math.inf))
        ok &= (p[:, i] >= lo) & (p[:, i] <= hi)
    return ok


def _shortest(points: FloatArray, shapes: Sequence[_Shape], grows: Sequence[float]
              ) -> tuple[list[int] | None, int]:
    """Dijkstra from node 0 to node 1 over the pairs whose segments clear; (the node
    indices of the path or None, the edge count)."""
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import dijkstra

    n = points.shape[0]
    i, j = np.triu_indices(n, 1)
    ok = _all_clear(shapes, points[i], points[j], grows)
    i, j = i[ok], j[ok]
    length = np.linalg.norm(points[j] - points[i], axis=1) + 1e-9  # csgraph: 0 is no edge
    graph = csr_matrix((length, (i, j)), shape=(n, n))
    dist, pred = dijkstra(graph, directed=False, indices=0, return_predecessors=True)
    if not math.isfinite(dist[1]):
        return None, int(ok.sum())
    path = [1]
    while path[-1] != 0:
        path.append(int(pred[path[-1]]))
    return path[::-1], int(ok.sum())


def _shortcut(path: FloatArray, clear: Any) -> FloatArray:
    """From each corner straight on to the farthest later corner it sees."""
    out, i = [path[0]], 0
    while i < path.shape[0] - 1:
        later = np.arange(path.shape[0] - 1, i, -1)
        ok = clear(np.repeat(path[i][None, :], later.size, 0), path[later])
        i = int(later[int(np.argmax(ok))]) if ok.any() else i + 1
        out.append(path[i])
    return np.vstack(out)


def _climb_evenly(path: FloatArray, clear: Any) -> FloatArray:
    """The same ground track climbing linearly in its length, where that clears."""
    ground = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path[:, :2], axis=0),
                                                             axis=1))])
    if ground[-1] <= 1e-9:
        return path
    even = path.copy()
    even[:, 2] = path[0, 2] + (path[-1, 2] - path[0, 2]) * ground / ground[-1]
    return even if bool(np.all(clear(even[:-1], even[1:]))) else path


def _smooth(path: FloatArray, clear: Any, passes: int = SMOOTHING_PASSES) -> FloatArray:
    """Chaikin's corner cutting, each cut kept only where its chord clears (a quarter
    along both legs, else a tenth, else a 25th: a corner on a ring round an obstacle
    has little room inside it)."""
    for _ in range(passes):
        if path.shape[0] < 3:
            return path
        prev, cur, nxt = path[:-2], path[1:-1], path[2:]
        cuts: list[tuple[FloatArray, FloatArray] | None] = [None] * cur.shape[0]
        for ratio in CUT_RATIOS:
            todo = [k for k, c in enumerate(cuts) if c is None]
            if not todo:
                break
            a = cur[todo] + ratio * (prev[todo] - cur[todo])
            b = cur[todo] + ratio * (nxt[todo] - cur[todo])
            for n, ok in enumerate(clear(a, b)):
                if ok:
                    cuts[todo[n]] = (a[n], b[n])
        out = [path[0]]
        for k, cut in enumerate(cuts):
            out += [cur[k]] if cut is None else list(cut)
        out.append(path[-1])
        path = np.vstack(out)
        keep = np.concatenate([[True], np.linalg.norm(np.diff(path, axis=0), axis=1) > 1e-6])
        keep[-1] = True
        path = path[keep]
    return path


def _resample(path: FloatArray, step: float) -> FloatArray:
    """Points every ``step`` (or a little less) of arc length along ``path``, both ends
    included."""
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))])
    s = np.linspace(0.0, arc[-1], max(2, math.ceil(arc[-1] / step) + 1))
    return np.column_stack([np.interp(s, arc, path[:, i]) for i in range(3)])


def _smooth_curve(path: FloatArray, clear: Any) -> FloatArray | None:
    """The polyline convolved with a Gaussian along its length (the widest of SIGMAS_M
    whose result clears), resampled every DENSE_STEP_M by arc length; each end held by
    reflecting the polyline through it. None when even the narrowest does not clear."""
    pts = _resample(path, DENSE_STEP_M)
    n = pts.shape[0] - 1
    if n < 2:
        return None
    for sigma in SIGMAS_M:
        k = min(n, math.ceil(3.0 * sigma / DENSE_STEP_M))
        ext = np.vstack([2.0 * pts[0] - pts[k:0:-1], pts, 2.0 * pts[-1] - pts[-2:-k - 2:-1]])
        w = np.exp(-0.5 * (np.arange(-k, k + 1) * DENSE_STEP_M / sigma) ** 2)
        w /= w.sum()
        curve = np.column_stack([np.convolve(ext[:, i], w, mode="valid") for i in range(3)])
        curve[0], curve[-1] = pts[0], pts[-1]
        curve = _resample(curve, DENSE_STEP_M)
        if bool(np.all(clear(curve[:-1], curve[1:]))):
            return curve
    return None


def motion_along(found: Route, s: FloatArray, v: FloatArray, a: FloatArray, j: FloatArray
                 ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Position, velocity, acceleration and jerk, (3, m) each, NED, of a point that moves
    along the route at arc length ``s`` with speed ``v``, along-track acceleration ``a``
    and jerk ``j``: c(s), c1 v, c2 v^2 + c1 a and c3 v^3 + 3 c2 v a + c1 j, with c1, c2,
    c3 the route's first three derivatives in its arc length (a polyline's: its legs'
    directions and zero; a smooth curve's by finite differences over its points)."""
    path = found.path_ned_m
    legs = np.diff(path, axis=0)
    lengths = np.linalg.norm(legs, axis=1)
    keep = lengths > 1e-9
    legs, lengths = legs[keep], lengths[keep]
    starts = np.concatenate([[0.0], np.cumsum(lengths)])
    if not found.smooth:
        k = np.clip(np.searchsorted(starts, s, side="right") - 1, 0, lengths.size - 1)
        d1 = (legs[k] / lengths[k][:, None]).T
        base = path[:-1][keep][k]
        pos = (base + (np.clip(s, 0.0, starts[-1]) - starts[k])[:, None] * d1.T).T
        return pos, v * d1, a * d1, j * d1
    pts = np.vstack([path[:-1][keep], path[-1:]])
    c1 = np.gradient(pts, starts, axis=0)
    c2 = np.gradient(c1, starts, axis=0)
    c3 = np.gradient(c2, starts, axis=0)
    at = np.clip(s, 0.0, starts[-1])
    pos, d1, d2, d3 = (np.vstack([np.interp(at, starts, c[:, i]) for i in range(3)])
                       for c in (pts, c1, c2, c3))
    return pos, d1 * v, d2 * v ** 2 + d1 * a, d3 * v ** 3 + 3.0 * d2 * v * a + d1 * j


def _length(path: FloatArray) -> float:
    return float(np.sum(np.linalg.norm(np.diff(path, axis=0), axis=1)))


_ROUTES: weakref.WeakKeyDictionary[Problem, Route] = weakref.WeakKeyDictionary()


def route(problem: Problem) -> Route:
    """The guess's path of ``problem`` (module doc); computed once per problem."""
    found = _ROUTES.get(problem)
    if found is None:
        found = _ROUTES[problem] = _route(problem)
    return found


def _route(problem: Problem) -> Route:
    if problem.waypoints:
        return _route_through(problem)
    return _route_leg(problem, np.asarray(problem.start_state[0:3], dtype=float),
                      np.asarray(problem.goal_state[0:3], dtype=float))


def _route_through(problem: Problem) -> Route:
    """The route through the waypoints in order: each leg as a problem without waypoints
    routes it (:func:`_route_leg`), joined at the waypoints, each pass-through or gate
    corner rounded by two cubic Hermite arcs that meet at the waypoint (tangent there:
    the gate's normal, else the bisector of the legs), within ROUND_M of it; a stop's
    corner is kept (the guess rests there). Each waypoint is a vertex of the path."""
    points = ([np.asarray(problem.start_state[0:3], dtype=float)]
              + [np.asarray(wp.position_ned_m, dtype=float) for wp in problem.waypoints]
              + [np.asarray(problem.goal_state[0:3], dtype=float)])
    legs = [_route_leg(problem, a, b) for a, b in itertools.pairwise(points)]
    shapes = [_shape(ob, problem.margin_m(ob)) for ob in problem.obstacles]
    grows = [0.5 * sh.pad for sh in shapes]

    def clear(a: FloatArray, b: FloatArray) -> np.ndarray:
        return _all_clear(shapes, a, b, grows)

    pieces = [_resample(leg.path_ned_m, DENSE_STEP_M) for leg in legs]
    for i, wp in enumerate(problem.waypoints):
        if wp.kind != "stop":
            pieces[i], pieces[i + 1] = _round_corner(pieces[i], pieces[i + 1],
                                                     wp.unit_normal, clear)
    path = np.vstack([pieces[0]] + [p[1:] for p in pieces[1:]])
    lengths = np.array([_length(p) for p in pieces])
    obstacles = problem.obstacles
    method = "through {} waypoints: {}".format(len(problem.waypoints),
                                               ", ".join(leg.method for leg in legs))
    straight = float(sum(np.linalg.norm(b - a) for a, b in itertools.pairwise(points)))
    return Route(path, passing_sides(path, obstacles), method, float(lengths.sum()),
                 straight, sum(leg.nodes for leg in legs), sum(leg.edges for leg in legs),
                 min(leg.pad_scale for leg in legs), True,
                 tuple(float(x) for x in np.cumsum(lengths)[:-1]))


def _at_arc(path: FloatArray, s: float) -> FloatArray:
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))])
    return np.array([np.interp(s, arc, path[:, i]) for i in range(3)])


def _unit(v: FloatArray) -> FloatArray | None:
    n = float(np.linalg.norm(v))
    return None if n < 1e-9 else v / n


def _round_corner(into: FloatArray, out: FloatArray, normal: FloatArray | None,
                  clear: Any) -> tuple[FloatArray, FloatArray]:
    """``into`` (ending at the waypoint) and ``out`` (starting there) with the corner
    between them rounded through the waypoint (module doc of :func:`_route_through`),
    where the arcs clear; else as they were."""
    w = into[-1]
    len_in, len_out = _length(into), _length(out)
    for scale in (1.0, 0.25):
        r = scale * min(ROUND_M, ROUND_SHARE * len_in, ROUND_SHARE * len_out)
        if r < 2 * DENSE_STEP_M:
            break
        a, b = _at_arc(into, len_in - r), _at_arc(out, r)
        t_a = _unit(a - _at_arc(into, max(0.0, len_in - r - DENSE_STEP_M)))
        t_b = _unit(_at_arc(out, min(len_out, r + DENSE_STEP_M)) - b)
        d_in, d_out = _unit(w - a), _unit(b - w)
        if t_a is None or t_b is None or d_in is None or d_out is None:
            break
        t_w = normal if normal is not None else _unit(d_in + d_out)
        if t_w is None:
            break
        u = np.linspace(0.0, 1.0, max(3, math.ceil(r / DENSE_STEP_M) + 1))[:, None]
        h00, h10, h01, h11 = (2 * u**3 - 3 * u**2 + 1, u**3 - 2 * u**2 + u,
                              -2 * u**3 + 3 * u**2, u**3 - u**2)
        arc1 = h00 * a + h10 * r * t_a + h01 * w + h11 * r * t_w
        arc2 = h00 * w + h10 * r * t_w + h01 * b + h11 * r * t_b
        if not (np.all(clear(arc1[:-1], arc1[1:])) and np.all(clear(arc2[:-1], arc2[1:]))):
            continue
        arc_in = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(into, axis=0),
                                                                 axis=1))])
        arc_out = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(out, axis=0),
                                                                  axis=1))])
        new_in = np.vstack([into[arc_in < len_in - r - 1e-9], arc1])
        new_out = np.vstack([arc2, out[arc_out > r + 1e-9]])
        new_in, new_out = _resample(new_in, DENSE_STEP_M), _resample(new_out, DENSE_STEP_M)
        new_in[-1] = new_out[0] = w
        return new_in, new_out
    return into, out


def _route_leg(problem: Problem, p0: FloatArray, p1: FloatArray) -> Route:
    """From ``p0`` to ``p1`` round ``problem``'s obstacles (module doc)."""
    straight = float(np.linalg.norm(p1 - p0))
    obstacles = problem.obstacles
    margins = [problem.margin_m(ob) for ob in obstacles]
    shapes = [_shape(ob, m) for ob, m in zip(obstacles, margins, strict=True)]
    line = np.vstack([p0, p1])
    if bool(_all_clear(shapes, p0[None, :], p1[None, :], [LINE_PAD_M] * len(shapes))[0]):
        return Route(line, passing_sides(line, obstacles), "straight line",
                     straight, straight)
    # an end closer to an obstacle than its pad: that pad shrunk, so the end is a node
    ends = np.vstack([p0, p1])
    base = []
    for sh in shapes:
        room = min(_clearance_of(sh, ends))
        base.append(max(0.0, min(sh.pad, 0.9 * room)))
    levels = sorted({float(p0[2]), float(p1[2])})
    nodes, edges = 0, 0
    for scale in PAD_SCALES:
        pads = [scale * b for b in base]
        grows = [0.5 * p for p in pads]
        pts = np.vstack([ends] + [_nodes(sh, levels, pad, ends)
                                  for sh, pad in zip(shapes, pads, strict=True)])
        keep = _all_clear(shapes, pts, pts, grows) & _inside_bounds(problem, pts)
        keep[:2] = True
        pts = pts[keep]
        idx, edges = _shortest(pts, shapes, grows)
        nodes = pts.shape[0]
        if idx is None:
            continue

        def clear(a: FloatArray, b: FloatArray, grows: list[float] = grows) -> np.ndarray:
            return _all_clear(shapes, a, b, grows)

        path = _shortcut(_climb_evenly(_shortcut(pts[idx], clear), clear), clear)
        path = _smooth(path, clear)
        curve = _smooth_curve(path, clear)
        smooth = curve is not None
        path = curve if curve is not None else path
        return Route(path, passing_sides(path, obstacles), "visibility roadmap",
                     _length(path), straight, nodes, edges, scale, smooth)
    return Route(line, passing_sides(line, obstacles),
                 "straight line (the roadmap found no path clear of the obstacles)",
                 straight, straight, nodes, edges, PAD_SCALES[-1])


def _clearance_of(sh: _Shape, p: FloatArray) -> FloatArray:
    """Distance of points ``p`` (n, 3) outside the grown shape (negative inside)."""
    if sh.kind == "box":
        q = np.abs(p - sh.centre) - sh.half
        return np.asarray(np.linalg.norm(np.maximum(q, 0.0), axis=1)
                          + np.minimum(np.max(q, axis=1), 0.0))
    axes = 3 if sh.kind == "sphere" else 2
    return np.asarray(np.linalg.norm(p[:, :axes] - sh.centre[:axes], axis=1) - sh.radius)


def passing_sides(path_ned_m: FloatArray, obstacles: Sequence[Obstacle]
                  ) -> tuple[str, ...]:
    """The side of each obstacle the polyline ``path_ned_m`` (m, 3) passes, where it
    comes closest to the obstacle: ``over`` or ``under`` when the obstacle's nearest
    point is more below or above it than beside it (never for a vertical cylinder),
    else ``left`` or ``right`` (the obstacle on the vehicle's right or left, as it flies
    there); ``beside`` where the path has no horizontal direction (a vertical climb).
    Round a vertical cylinder or a building the path cannot pass over, left and right
    are the homotopy; round a ball all paths are homotopic, and the label is where the
    path passes it (a path at 45 degrees above its side may read either way)."""
    pts = _resample(np.asarray(path_ned_m, dtype=float), SIDE_STEP_M)
    tangent = np.gradient(pts, axis=0)[:, :2]
    out = []
    for ob in obstacles:
        if isinstance(ob, Sphere):
            off = pts - np.asarray(ob.centre_ned_m)
            dist = np.linalg.norm(off, axis=1)
        elif isinstance(ob, VerticalCylinder):
            off = np.column_stack([pts[:, :2] - np.asarray(ob.centre_ne_m),
                                   np.zeros(pts.shape[0])])
            dist = np.linalg.norm(off, axis=1)
        else:
            off = pts - np.clip(pts, ob.min_ned_m, ob.max_ned_m)
            dist = ob.distance_m(pts)
        k = int(np.argmin(dist))
        o = off[k]
        if not isinstance(ob, VerticalCylinder) and abs(o[2]) > math.hypot(o[0], o[1]):
            out.append("over" if o[2] < 0 else "under")
            continue
        t = tangent[k]
        cross = -(t[0] * o[1] - t[1] * o[0])  # tangent x (obstacle - path): > 0 on the right
        if math.hypot(t[0], t[1]) < 1e-9 or abs(cross) < 1e-12:
            out.append("beside")
        else:
            out.append("left" if cross > 0 else "right")
    return tuple(out)
