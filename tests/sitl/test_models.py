"""The quadrotor model (planner/models/quadrotor.py) and the vehicles built on the models."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from planner.models.base import VehicleModel
from planner.models.quadrotor import QuadrotorModel, mixer_matrix
from planner.models.quadrotor_params import QUADROTOR
from sitl.helion_vehicle import make_helion
from sitl.tracking import start_in_hover
from sitl.vehicles import make_quadrotor

pytestmark = pytest.mark.offline


def _f(model: QuadrotorModel, x: np.ndarray, u: np.ndarray, wind=None) -> np.ndarray:  # type: ignore[no-untyped-def]
    return np.asarray(model.f(x, u, wind)).ravel()


def test_quadrotor_is_a_vehicle_model_with_an_exact_hover_trim() -> None:
    model = QuadrotorModel()
    assert isinstance(model, VehicleModel)
    trim = model.hover_trim((1.0, 2.0, -3.0), 0.7)
    assert trim.residual < 1e-12
    assert np.allclose(trim.control * QUADROTOR.rotor_thrust_max_n * 4,
                       QUADROTOR.mass_kg * QUADROTOR.gravity_m_s2)
    # Symbolic evaluation works too (the planner's use).
    x, u = ca.SX.sym("x", 16), ca.SX.sym("u", 4)
    assert model.f(x, u).shape == (16, 1)


def test_without_thrust_it_falls_at_g_and_drag_opposes_the_wind() -> None:
    model = QuadrotorModel()
    x = np.zeros(16)
    dx = _f(model, x, np.zeros(4))
    assert dx[5] == pytest.approx(QUADROTOR.gravity_m_s2)
    wind = np.array([2.0, 0.0, 0.0])  # blowing north: pushes the vehicle north
    dx = _f(model, x, np.zeros(4), wind)
    assert dx[3] == pytest.approx(QUADROTOR.drag_n_s_m[0] * 2.0 / QUADROTOR.mass_kg)


def test_rotor_layout_gives_the_px4_quad_x_torques() -> None:
    model = QuadrotorModel()
    x = np.zeros(16)
    for rotor, (roll, pitch, yaw) in enumerate([(-1, 1, 1), (1, -1, 1), (1, 1, -1),
                                                 (-1, -1, -1)]):
        x[12:16] = 0.0
        x[12 + rotor] = 5.0  # one rotor pushing
        dx = _f(model, x, x[12:16] / QUADROTOR.rotor_thrust_max_n)
        assert np.sign(dx[9:12]).tolist() == [roll, pitch, yaw], rotor
    mix = mixer_matrix(QUADROTOR)
    assert np.linalg.cond(mix) < 100


def test_motors_follow_their_commands_with_the_time_constant() -> None:
    model = QuadrotorModel()
    dx = _f(model, np.zeros(16), np.full(4, 0.5))
    expected = 0.5 * QUADROTOR.rotor_thrust_max_n / QUADROTOR.motor_time_constant_s
    assert np.allclose(dx[12:16], expected)


@pytest.mark.parametrize("make", [make_quadrotor, make_helion])
def test_every_vehicle_holds_a_hover_and_steps_at_its_fixed_rate(make) -> None:  # type: ignore[no-untyped-def]
    vehicle = make()
    start = np.array([3.0, -2.0, -6.0])
    start_in_hover(vehicle, start, 0.3)
    steps = round(5.0 / vehicle.spec.dt_s)
    for _ in range(steps):
        vehicle.step()
    assert vehicle.time_s == pytest.approx(steps * vehicle.spec.dt_s)
    assert np.linalg.norm(vehicle.position_ned_m() - start) < 0.01
    assert vehicle.euler_rad()[2] == pytest.approx(0.3, abs=0.01)
    assert np.all(np.isfinite(vehicle.state))


def test_helion_inner_loop_is_stable_on_its_own_linearization() -> None:
    vehicle = make_helion()
    poles = vehicle.design.closed_loop_poles  # type: ignore[attr-defined]
    assert np.all(poles.real < -0.5), poles
