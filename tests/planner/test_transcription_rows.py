"""The NLP planner.transcription builds, without solving it: each family's row count from
the mesh, the rows' order, the layout of the unknowns, and the dynamics rows zero on a
trajectory the mesh holds exactly (the point mass: its f is the state's own derivative)."""

import casadi as ca
import numpy as np
import pytest

from planner.problem import Mesh, Method, Sphere
from planner.transcription import Transcription
from tests.planner.test_transcription import point_mass_problem

pytestmark = pytest.mark.offline

# K elements of degree N, m check points per node interval
K, N, M = 3, 5, 2
NODES, ROWS, POINTS = K * N + 1, K * (N + 1), K * N * M
NX, NU = 10, 3  # the point mass: p, V, a, psi; jerk


def _rows(tr, w):
    return np.asarray(ca.Function("g", [tr.w], [tr.nlp["g"]])(w), dtype=float).ravel()


def _starts(tr):
    return {name: start for name, start, _ in tr.row_blocks}


def _block(tr, g, label):
    (start, n), = [(s, n) for name, s, n in tr.row_blocks if name == label]
    return g[start:start + n]


@pytest.fixture(scope="module")
def every_family():
    """A 24 m hop with |V|, a, J limits, a box on pz, a rate bound on jx, a far sphere, a
    t_f cap that may bind (the guess's ~12 s above a quarter of 40 s) and one c1 state."""
    problem = point_mass_problem(24.0, state_bounds={"pz": (-30.0, 0.0)},
                                 control_rate_bounds={"jx": (-5.0, 5.0)},
                                 obstacles=(Sphere((12.0, 30.0, -10.0), 1.0),), tf_max_s=40.0)
    return Transcription(problem, Method(mesh=Mesh(K, N), dense_points=M, c1_states=("px",)))


def test_each_family_has_the_rows_its_mesh_gives(every_family):
    tr = every_family
    counts = {name: n for name, _, n in tr.row_blocks}
    expected = {
        "dynamics": NX * NODES,                   # Galerkin: one row per node and state
        "velocity C1 at joints": 3 * (K - 1),
        "t_f <= tf_max_s": 1,
        "fixed-joint split": K,
        "controls continuous at joints": NU * (K - 1),  # rates bounded: continuous
        "s = |V| at nodes": NODES - 2,            # not at the hover ends, pinned to 0
        "s' = a at nodes": ROWS,
        "a' = J at nodes": ROWS,
        "J at the hover ends": 2,
        "control rates at nodes": ROWS,
        "obstacle clearance on the grid": NODES,  # the guess passes far: the nodes only
        "state boxes between nodes": POINTS,      # pz only
        "control rates between nodes": POINTS,
        "|V| between nodes": POINTS,
        "lifted s between nodes": POINTS,
        "lifted a between nodes": POINTS,
        "a <= amax between nodes": POINTS,
        "a >= -amax between nodes": POINTS,
        "lifted J between nodes": POINTS,
        "J <= jmax between nodes": POINTS,
        "J >= -jmax between nodes": POINTS,
        "obstacle clearance between nodes": POINTS,
        "c1_states at joints": K - 1,
    }
    assert counts == expected
    assert list(counts) == list(expected)  # in this order (the package's core)
    assert sum(counts.values()) == tr.lbg.size == tr.ubg.size
    split = _starts(tr)["fixed-joint split"]
    assert tr.fix_slice == slice(split, split + K)
    # the unknowns: X at the nodes, U at the element rows, the durations, s and a at the
    # nodes, J at the element rows
    assert tr.lbw.size == tr.w.shape[0] == tr.layout.size \
        == NX * NODES + NU * ROWS + K + 2 * NODES + ROWS


def test_the_rows_without_the_c1_joints_come_first(every_family):
    # solve's C0 pass solves the NLP without the c1_states rows and warm-starts the full
    # one from it: those rows are one run after every other, then the check points'
    tr = every_family
    off = np.flatnonzero(~tr.c0_mask)
    start = _starts(tr)["c1_states at joints"]
    assert off.tolist() == list(range(start, start + K - 1))
    assert [int(g.shape[0]) for g in tr.row_groups] == [start, K - 1]
    assert tr.row_blocks[0].label == "dynamics"
    # an exchange round's rows go last, one group of their own
    grown = tr.extended([np.array([0.3]), np.array([-0.5, 1.0]), np.array([])])
    assert grown.row_blocks[:len(tr.row_blocks)] == tr.row_blocks
    assert np.array_equal(grown.lbg[:tr.lbg.size], tr.lbg)
    assert len(grown.row_groups) == 3 and grown.c0_mask[tr.lbg.size:].all()


def _polynomial_trajectory(tr, T):
    """Node states, element-row jerks and durations of p(t) of degree 5, 4, 3 (north,
    east, down) in s = t / T over T seconds: degree-5 elements hold it exactly."""
    mm = tr.mm
    s = mm.node_fraction
    P = np.polynomial.Polynomial
    p = [P([0, 0, -3.0, 0, 0, 20.0]), P([0, 1.0, 0, 0, 4.0]), P([-10.0, 0, 0, 2.0])]
    states = np.zeros((NX, s.size))
    for k in range(3):  # p, V, a: the k-th time derivative, d/dt = (1 / T) d/ds
        states[3 * k:3 * k + 3] = np.vstack([c.deriv(k)(s) for c in p]) / T ** k
    controls = np.vstack([c.deriv(3)(s[mm.row_node]) for c in p]) / T ** 3
    return states, controls, T * mm.fractions


@pytest.mark.parametrize("transcription", ["galerkin", "collocation"])
def test_the_dynamics_rows_vanish_on_a_trajectory_the_mesh_holds_exactly(transcription):
    # unequal hp elements: the element durations enter every row through h_k / 2
    mesh = Mesh.of_degrees((5, 6, 5))
    tr = Transcription(point_mass_problem(24.0),
                       Method(mesh=mesh, transcription=transcription, align_joints=False),
                       np.array([0.25, 0.45, 0.3]))
    states, controls, h = _polynomial_trajectory(tr, 12.0)
    velocity_rows = [3, 4, 5]
    # the layout's encoding, not clipped to the box (the trajectory does not hover)
    nodes, rows = tr.mm.node_fraction.size, tr.mm.row_node.size
    w = tr.layout.encode(tr.mm, velocity_rows, states, controls, np.zeros((0, rows)), h)
    g = _rows(tr, w)
    dyn = _block(tr, g, "dynamics")
    assert dyn.size == NX * (nodes if transcription == "galerkin" else rows)
    assert np.max(np.abs(dyn)) < 1e-10
    if transcription == "galerkin":
        assert np.max(np.abs(_block(tr, g, "velocity C1 at joints"))) < 1e-10
    assert np.max(np.abs(_block(tr, g, "fixed-joint split"))) < 1e-12
    # not vacuous: one interior node off the polynomial by 1 mm breaks its rows
    states[0, 2] += 1e-3
    w = tr.layout.encode(tr.mm, velocity_rows, states, controls, np.zeros((0, rows)), h)
    assert np.max(np.abs(_block(tr, _rows(tr, w), "dynamics"))) > 1e-5


def test_decode_reads_back_what_encode_wrote_through_the_one_layout():
    tr = Transcription(point_mass_problem(24.0), Method(mesh=Mesh(K, N), end_jerk_lifted=True))
    lay = tr.layout
    parts = [name for name, _ in lay.shapes()]
    assert parts == ["states", "controls", "algebraic", "durations", "speed", "accel",
                     "jerk_rows", "end_second"]
    edges = [(lay.slice(p).start, lay.slice(p).stop) for p in parts]
    assert edges[0][0] == 0 and edges[-1][1] == lay.size == tr.w0.size
    assert [a for a, _ in edges[1:]] == [b for _, b in edges[:-1]]  # end to end
    g = tr.guess
    w = tr.encode(g.states, g.controls, np.zeros((0, ROWS)), g.tf_s * tr.mm.fractions)
    values = tr.decode(w)
    np.testing.assert_allclose(values.states, g.states, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(values.control_rows, g.controls, rtol=1e-12, atol=1e-12)
    assert values.tf_s == pytest.approx(g.tf_s, rel=1e-12)
    # the lifted speed is |V| at the nodes (0 at the hover ends)
    speed = np.linalg.norm(g.states[3:6], axis=0)
    speed[[0, -1]] = 0.0
    np.testing.assert_allclose(values.speed_m_s, speed, rtol=1e-12, atol=1e-12)
    # the objective at the start is the guess's t_f over its scale
    f = float(ca.Function("f", [tr.w], [tr.nlp["f"]])(tr.w0))
    assert f == pytest.approx(g.tf_s / lay.scales.time_s, rel=1e-12)
