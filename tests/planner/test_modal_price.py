"""Method.modal_weight: the objective's price on each element's highest Legendre mode."""

import math

import casadi as ca
import numpy as np
import pytest

from planner.lgl import nodes, top_mode_row
from planner.problem import Mesh, Method, PlanningInputError, Sphere
from tests.planner.test_transcription import point_mass_problem

pytestmark = [pytest.mark.offline]


@pytest.mark.parametrize("n", [3, 5, 8])
def test_the_top_mode_row_reads_the_coefficient_of_the_highest_legendre_polynomial(n):
    tau = nodes(n)
    row = top_mode_row(n)
    # L_n's leading coefficient is (2n)! / (2^n n!^2); lower degrees have no L_n part
    lead = math.factorial(2 * n) / (2 ** n * math.factorial(n) ** 2)
    assert row @ tau ** n == pytest.approx(1.0 / lead, rel=1e-9)
    for k in range(n):
        assert abs(row @ tau ** k) < 1e-9


def test_the_objective_is_t_f_plus_the_price_on_each_element_s_top_mode():
    # the objective at the guess, against the price computed here from the guess's node
    # values: weight x sum over elements of its share of t_f in the mesh x sum over
    # states of the (scaled) coefficient of L_n squared
    from planner.transcription import Transcription

    problem = point_mass_problem(distance_m=20.0, obstacles=(Sphere((10.0, 0.3, -10.0), 1.0),))
    mesh = Mesh.of_degrees([5, 4, 6, 5])
    plain = Transcription(problem, Method(mesh=mesh), None)
    priced = Transcription(problem, Method(mesh=mesh, modal_weight=0.3), None)

    def objective(tr):
        return float(ca.Function("f", [tr.w], [tr.nlp["f"]])(tr.w0))

    values = plain.decode(plain.w0)
    scaled = values.states / plain.layout.scales.states[:, None]
    share = plain.mm.fractions  # the mesh's own shares, constants of the NLP
    expected = 0.0
    for k, idx in enumerate(plain.mm.element_nodes):
        coeff = top_mode_row(idx.size - 1) @ scaled[:, idx].T
        expected += share[k] * float(np.sum(coeff ** 2))
    assert expected > 0
    np.testing.assert_allclose(plain.w0, priced.w0)
    assert objective(priced) - objective(plain) == pytest.approx(0.3 * expected, rel=1e-9)


def test_a_negative_modal_weight_is_refused():
    with pytest.raises(PlanningInputError, match="modal_weight"):
        Method(modal_weight=-1.0)
