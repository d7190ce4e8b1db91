"""The straight-line LP bound (bench/linear_bound_bench.py) gets the closed forms right:
a jerk-limited point mass reaches t_f = D/v + v/a + a/J, a snap-limited one
D/v + v/a + a/J + J/S (every limit reached), and HeLion's hover-linearized north jerk
holds delta_lon with the flap equation's gain."""

import pytest

from bench.linear_bound_bench import helion_longitudinal, point_mass
from planner.models.helion import HelionModel

pytestmark = pytest.mark.realtime

D, V, A, J = 50.0, 3.8, 0.8, 0.85
STEPS = 600  # 31-32 ms steps: the LP's grid costs it 4e-5 of t_f here (300: 1.6e-4)


@pytest.mark.parametrize("snap", [None, 3.0])
def test_the_lp_finds_the_closed_form_rest_to_rest_time(snap):
    closed = D / V + V / A + A / J + (0.0 if snap is None else J / snap)
    tf = point_mass(snap).min_time_s(D, 0.9995 * closed, 1.002 * closed, V, A, J,
                                     steps=STEPS, tolerance_s=1e-4)
    assert tf == pytest.approx(closed, rel=1e-4)


def test_helions_linearized_north_jerk_takes_delta_lon_through_the_flaps():
    # a_N = -(T/m) (theta + a_s) near hover and a_s' = ... + (A_lon + C_lon) / tau
    # delta_lon: the north jerk's direct share of delta_lon is their product, T/m being
    # g to 1.5 % (the hover thrust also carries the tail rotor's and the fin's share)
    chain, gain = helion_longitudinal(0.12)
    assert chain.w_max == 0.12
    p = HelionModel().params
    assert gain == pytest.approx(p.g_m_s2 * (p.a_lon_rad + p.c_lon_rad) / p.tau_s, rel=0.02)
