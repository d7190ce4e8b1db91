"""HeLion, the NUS 15-state miniature helicopter model, written once in CasADi symbols.

Source of the equations and numbers: /work/shared/reference/helion-model.md, which read
them from the NUS UAV group's published flight software (`state.cpp`,
``NonLinear15Init``/``NonLinear15``) and checked them against the seed paper's Table 4.
Model: Cai, Chen, Lee, Lum, J. American Helicopter Society 57, 012004 (2012).

State (NED, body frame x forward, y right, z down, Euler ZYX), in this order::

    px py pz  u v w  phi theta psi  p q r  a_s b_s  delta_ped_int

``a_s`` is the *longitudinal* flap (pitch-up positive, driven by delta_lon and q) and
``b_s`` the *lateral* flap (roll-right positive, driven by delta_lat and p). The seed's
state vector and Table 4 print the two the other way round; names here go by meaning.
Controls ``delta_col, delta_lat, delta_lon, delta_ped`` (normalised servo inputs).
Wind is NED (m/s); the aerodynamics see the air-relative body velocity.

Inflow (main and tail rotor). Momentum theory and blade-element thrust give, per rotor,
``T = (w_bl - v_i) k_T`` and ``v_i = sqrt(sqrt(nu^2 + (T / 2 rho A)^2) - nu)``. With
v_i >= 0 the second equation is equivalent to the polynomial

    G(v_i) = v_i^2 (V_inplane^2 + (w_axial - v_i)^2) - (T / (2 rho A))^2 = 0,

so T is eliminated and one scalar unknown per rotor remains. Two ways to use it:

* :meth:`HelionModel.f` (the simulator): bracketed Newton steps on G (20, unrolled
  inside the CasADi expression, ``if_else`` for the safeguard) from the source's own
  first iterate (nu with v_i = 0, T = m g for the main rotor, T = -N_mr / D_tr for the
  tail), which keeps v_i >= 0 like the source also when the tail thrust reverses. The
  tests check the source's equations to 1e-10 over the Table 3 envelope with 5 m/s
  wind. The source's 10-step fixed point is not used: it converges only linearly.
* :meth:`HelionModel.f_implicit`: v_i (main, tail) as algebraic unknowns ``z`` with the
  scaled residuals G as extra equations, which is what the reference recommends for an
  optimizer (sparser, no unrolled loop).

Non-smooth operations (``|.|``, ``max``, ``min``, the fin stall switch) are exact when
``smoothing == 0`` and replaced by C-infinity stand-ins of width ``smoothing`` (m/s: every
argument is a speed) otherwise: ``|x| ~ x tanh(x / eps)`` (zero at zero, so the hover
trim of the smooth model equals the exact one), ``max(a, b) ~ (a + b + |a - b|) / 2`` and
the stall switch blended by ``(1 + tanh((0.3 |u_a| - |w_fin|) / eps)) / 2``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property
from typing import Any

import casadi as ca
import numpy as np
from scipy import optimize

from planner.models.base import (
    BODY_VELOCITY_NAMES,
    PLAN_DEGREE,
    PLAN_SECONDS_PER_ELEMENT,
    Bounds,
    FloatArray,
    Trim,
)

STATE_NAMES = ("px", "py", "pz", "u", "v", "w", "phi", "theta", "psi", "p", "q", "r",
               "a_s", "b_s", "delta_ped_int")
CONTROL_NAMES = ("delta_col", "delta_lat", "delta_lon", "delta_ped")
ALGEBRAIC_NAMES = ("v_i_mr", "v_i_tr")
NEWTON_STEPS = 20


@dataclass(frozen=True)
class HelionParameters:
    """HeLion's physical parameters, SI. Source: reference/helion-model.md, "Parameters"."""

    rho_kg_m3: float = 1.292            # air density
    g_m_s2: float = 9.781               # gravity (Singapore)
    mass_kg: float = 9.750
    ixx_kg_m2: float = 0.2509
    iyy_kg_m2: float = 0.5483
    izz_kg_m2: float = 0.7870           # I_xz = 0
    # main rotor
    omega_mr_rad_s: float = 193.73
    r_mr_m: float = 0.705
    cla_mr_per_rad: float = 5.5218
    n_mr: int = 2
    c_mr_m: float = 0.062
    k_col_rad: float = -0.165           # negative: more negative delta_col = more pitch
    theta_col0_rad: float = 0.0750
    h_mr_m: float = 0.337               # hub above the centre of gravity
    k_beta_nm_rad: float = 113.7942     # hub spring
    cd0_mr: float = 0.01
    e_mr_m: float = 0.07                # hinge offset
    i_beta_mr_kg_m2: float = 0.055
    # fuselage
    s_fx_m2: float = 0.1026
    s_fy_m2: float = 0.9000
    s_fz_m2: float = 0.0840
    # horizontal fin
    d_hf_m: float = 0.751
    s_hf_m2: float = 0.011
    cla_hf_per_rad: float = 2.865
    # tail rotor
    omega_tr_ratio: float = 4.65        # Omega_tr / Omega_mr
    r_tr_m: float = 0.128
    n_tr: int = 2
    c_tr_m: float = 0.029
    d_tr_m: float = 1.035               # behind the centre of gravity
    h_tr_m: float = 0.172               # above the centre of gravity
    cla_tr_per_rad: float = 2.8214
    theta_ped0_rad: float = 0.143
    k_ped_rad: float = 1.0
    # vertical fin
    lambda_vf: float = 0.0              # share of tail-rotor wash on the fin
    d_vf_m: float = 0.9840
    h_vf_m: float = 0.1840
    s_vf_m2: float = 0.0072
    cla_vf_per_rad: float = 2.8650
    # Bell-Hiller stabiliser bar and servo gearing
    a_lon_rad: float = 0.21
    c_lon_rad: float = 0.56
    b_lat_rad: float = 0.20
    d_lat_rad: float = 0.57
    k_sb: float = 1.0
    r_sb_in_m: float = 0.231
    r_sb_out_m: float = 0.312
    c_sb_m: float = 0.059
    i_beta_sb_kg_m2: float = 0.004
    cla_sb_per_rad: float = 2.7180
    # yaw-rate gyro (heading-hold PI)
    k_a_rad_s: float = -3.85
    k_p: float = 0.4177
    k_i: float = 2.2076

    # ---- derived (reference: tau_m 0.05654 s, tau_s 0.2406 s, A_bs 0.7472 1/s) -------
    @property
    def area_mr_m2(self) -> float:
        return math.pi * self.r_mr_m ** 2

    @property
    def omega_tr_rad_s(self) -> float:
        return self.omega_tr_ratio * self.omega_mr_rad_s

    @property
    def area_tr_m2(self) -> float:
        return math.pi * self.r_tr_m ** 2

    @property
    def k_thrust_mr(self) -> float:
        """dT/d(w_bl - v_i) of the main rotor, N s/m."""
        return (self.rho_kg_m3 * self.omega_mr_rad_s * self.r_mr_m ** 2 * self.cla_mr_per_rad
                * self.n_mr * self.c_mr_m / 4.0)

    @property
    def k_thrust_tr(self) -> float:
        return (self.rho_kg_m3 * self.omega_tr_rad_s * self.r_tr_m ** 2 * self.cla_tr_per_rad
                * self.n_tr * self.c_tr_m / 4.0)

    @property
    def tau_m_s(self) -> float:
        gamma = (self.rho_kg_m3 * self.cla_mr_per_rad * self.c_mr_m * self.r_mr_m ** 4
                 / self.i_beta_mr_kg_m2)
        return 16.0 / (gamma * self.omega_mr_rad_s) / (1.0 - 8.0 * self.e_mr_m
                                                       / (3.0 * self.r_mr_m))

    @property
    def tau_s_s(self) -> float:
        gamma = (self.rho_kg_m3 * self.cla_sb_per_rad * self.c_sb_m
                 * (self.r_sb_out_m ** 4 - self.r_sb_in_m ** 4) / self.i_beta_sb_kg_m2)
        return 16.0 / (gamma * self.omega_mr_rad_s)

    @property
    def tau_s(self) -> float:
        return self.tau_m_s + self.tau_s_s

    @property
    def a_bs_per_s(self) -> float:
        """Flap cross-coupling A_b / tau (the source's tau_m A_b / tau is dimensionally off)."""
        gamma = (self.rho_kg_m3 * self.cla_mr_per_rad * self.c_mr_m * self.r_mr_m ** 4
                 / self.i_beta_mr_kg_m2)
        a_b = 8.0 * self.k_beta_nm_rad / (gamma * self.omega_mr_rad_s ** 2
                                          * self.i_beta_mr_kg_m2)
        return a_b / self.tau_s


# ---- smooth and exact forms of the non-smooth operations --------------------------------
def _abs(x: Any, eps: float) -> Any:
    return ca.fabs(x) if eps == 0.0 else x * ca.tanh(x / eps)


def _max(a: Any, b: Any, eps: float) -> Any:
    return ca.fmax(a, b) if eps == 0.0 else 0.5 * (a + b + _abs(a - b, eps))


def _stall_blend(linear: Any, quadratic: Any, attached: Any, eps: float) -> Any:
    """``attached`` >= 0 means the fin is in its linear range (|w_fin| <= 0.3 |u_a|)."""
    if eps == 0.0:
        return ca.if_else(attached >= 0, linear, quadratic)
    s = 0.5 * (1.0 + ca.tanh(attached / eps))
    return s * linear + (1.0 - s) * quadratic


def _inflow_residual(v: Any, inplane_sq: Any, axial: Any, blade: Any, k: float) -> Any:
    """G(v) = v^2 (V_inplane^2 + (axial - v)^2) - (k (blade - v))^2, k = k_T / (2 rho A)."""
    return v * v * (inplane_sq + (axial - v) ** 2) - (k * (blade - v)) ** 2


def _inflow_newton(inplane_sq: Any, axial: Any, blade: Any, k: float, thrust0: Any,
                   two_rho_a: float) -> Any:
    """The non-negative root of G (see module doc) by bracketed Newton, unrolled.

    For v >= 0, sign(G(v)) = sign(v S(v) - k |blade - v|), so [0, |axial| + |blade| + 2k]
    brackets the root the source's iteration converges to (v_i >= 0 whatever the sign of
    T). Each step takes Newton's point if it stays inside the bracket, else the midpoint;
    a last plain Newton step makes the first derivative the implicit-function one.
    """
    nu = 0.5 * (inplane_sq + axial * axial)
    t_sc = thrust0 / two_rho_a
    lo = 0.0 * axial
    hi = ca.fabs(axial) + ca.fabs(blade) + 2.0 * k
    v = ca.fmin(ca.sqrt(ca.sqrt(nu * nu + t_sc * t_sc) - nu), hi)

    def newton(v: Any) -> Any:
        g = _inflow_residual(v, inplane_sq, axial, blade, k)
        dg = (2.0 * v * (inplane_sq + (axial - v) ** 2) - 2.0 * v * v * (axial - v)
              + 2.0 * k * k * (blade - v))
        return g, v - g / dg

    for _ in range(NEWTON_STEPS):
        g, step = newton(v)
        lo = ca.if_else(g < 0, v, lo)
        hi = ca.if_else(g < 0, hi, v)
        inside = ca.logic_and(step >= lo, step <= hi)
        v = ca.if_else(inside, step, 0.5 * (lo + hi))
    return newton(v)[1]


class HelionModel:
    """The HeLion model: :class:`planner.models.base.VehicleModel` for name ``"helion"``."""

    name = "helion"
    state_names: tuple[str, ...] = STATE_NAMES
    control_names: tuple[str, ...] = CONTROL_NAMES
    algebraic_names: tuple[str, ...] = ALGEBRAIC_NAMES
    velocity_names: tuple[str, str, str] = BODY_VELOCITY_NAMES
    pin_trim_controls = True
    steers_heading = True
    plan_degree = PLAN_DEGREE
    plan_seconds_per_element = PLAN_SECONDS_PER_ELEMENT

    def __init__(self, parameters: HelionParameters | None = None) -> None:
        self.params = parameters or HelionParameters()

    # ---- equations --------------------------------------------------------------------
    def f(self, x: Any, u: Any, wind_ned_m_s: Any = None, smoothing: float = 0.0) -> Any:
        """dx/dt (15 x 1) for state ``x`` (15), control ``u`` (4), wind NED (3) or None."""
        return self._equations(x, u, wind_ned_m_s, smoothing, None)[0]

    def f_implicit(self, x: Any, u: Any, z: Any, wind_ned_m_s: Any = None,
                   smoothing: float = 0.0) -> tuple[Any, Any]:
        """(dx/dt, residual) with the induced velocities ``z = (v_i_mr, v_i_tr)`` given.

        dx/dt is the model's only where residual == 0 (2 x 1, scaled to m^2/s^2).
        """
        xdot, res, _ = self._equations(x, u, wind_ned_m_s, smoothing, z)
        return xdot, res

    def inflow(self, x: Any, u: Any, wind_ned_m_s: Any = None, smoothing: float = 0.0) -> Any:
        """The induced velocities (v_i_mr, v_i_tr) in m/s that :meth:`f` solves for."""
        return self._equations(x, u, wind_ned_m_s, smoothing, None)[2]

    def _equations(self, x: Any, u: Any, wind: Any, eps: float,
                   z: Any) -> tuple[Any, Any, Any]:
        P = self.params
        if not isinstance(x, ca.SX | ca.MX | ca.DM):
            x = ca.DM(np.asarray(x, dtype=float).reshape(-1))
        if not isinstance(u, ca.SX | ca.MX | ca.DM):
            u = ca.DM(np.asarray(u, dtype=float).reshape(-1))
        if wind is None:
            wind = ca.DM.zeros(3)
        elif not isinstance(wind, ca.SX | ca.MX | ca.DM):
            wind = ca.DM(np.asarray(wind, dtype=float).reshape(-1))
        rho, g, m = P.rho_kg_m3, P.g_m_s2, P.mass_kg
        ub, vb, wb = x[3], x[4], x[5]
        phi, theta, psi = x[6], x[7], x[8]
        p, q, r = x[9], x[10], x[11]
        a_s, b_s, ped_int = x[12], x[13], x[14]
        d_col, d_lat, d_lon, d_ped = u[0], u[1], u[2], u[3]

        cph, sph = ca.cos(phi), ca.sin(phi)
        cth, sth = ca.cos(theta), ca.sin(theta)
        cps, sps = ca.cos(psi), ca.sin(psi)
        # R_nb: body -> NED, Euler ZYX.
        r_nb = ca.vertcat(
            ca.horzcat(cth * cps, sph * sth * cps - cph * sps, cph * sth * cps + sph * sps),
            ca.horzcat(cth * sps, sph * sth * sps + cph * cps, cph * sth * sps - sph * cps),
            ca.horzcat(-sth, sph * cth, cph * cth))
        wind_body = r_nb.T @ wind
        ua, va, wa = ub - wind_body[0], vb - wind_body[1], wb - wind_body[2]

        # ---- main rotor thrust and inflow
        theta_col = P.k_col_rad * d_col + P.theta_col0_rad
        w_r = ua * a_s - va * b_s + wa
        w_bl = w_r + (2.0 / 3.0) * P.omega_mr_rad_s * P.r_mr_m * theta_col
        two_rho_a_mr = 2.0 * rho * P.area_mr_m2
        k_mr = P.k_thrust_mr / two_rho_a_mr
        inplane_mr = ua * ua + va * va
        vi = _inflow_newton(inplane_mr, w_r, w_bl, k_mr, m * g, two_rho_a_mr) if z is None else z[0]
        thrust = (w_bl - vi) * P.k_thrust_mr

        # ---- fuselage
        x_fus = -0.5 * rho * P.s_fx_m2 * ua * _max(_abs(ua, eps), vi, eps)
        y_fus = -0.5 * rho * P.s_fy_m2 * va * _max(_abs(va, eps), vi, eps)
        z_fus = -0.5 * rho * P.s_fz_m2 * (wa - vi) * _abs(wa - vi, eps)

        # ---- main-rotor forces and moments
        x_mr = -thrust * ca.sin(a_s)
        y_mr = thrust * ca.sin(b_s)
        z_mr = -thrust * ca.cos(a_s) * ca.cos(b_s)
        l_mr = y_mr * P.h_mr_m + P.k_beta_nm_rad * b_s
        m_mr = -x_mr * P.h_mr_m + P.k_beta_nm_rad * a_s
        om, rr = P.omega_mr_rad_s, P.r_mr_m
        neg_wa = 0.5 * (_abs(wa, eps) - wa)  # |min(w_a, 0)|
        n_mr = -(0.5 * rho * P.cd0_mr * P.n_mr * P.c_mr_m * (rr / 4.0) * om * rr
                 * (om * om * rr * rr + 4.6 * (ua * ua + va * va))
                 + thrust * vi + m * g * neg_wa
                 - x_fus * ua - y_fus * va - z_fus * (wa - vi)) / om

        # ---- horizontal fin
        w_hf = wa + q * P.d_hf_m - vi
        abs_ua = _abs(ua, eps)
        abs_whf = _abs(w_hf, eps)
        z_hf = -0.5 * rho * P.s_hf_m2 * _stall_blend(
            P.cla_hf_per_rad * abs_ua * w_hf, abs_whf * w_hf, 0.3 * abs_ua - abs_whf, eps)
        m_hf = z_hf * P.d_hf_m

        # ---- yaw-rate gyro and tail rotor
        gyro_err = P.k_a_rad_s * d_ped - r
        ped_act = P.k_i * ped_int + P.k_p * gyro_err
        theta_ped = P.k_ped_rad * ped_act + P.theta_ped0_rad
        v_tr = va - r * P.d_tr_m + p * P.h_tr_m
        v_bl = v_tr + (2.0 / 3.0) * P.omega_tr_rad_s * P.r_tr_m * theta_ped
        two_rho_a_tr = 2.0 * rho * P.area_tr_m2
        k_tr = P.k_thrust_tr / two_rho_a_tr
        inplane_tr = ua * ua + (wa + q * P.d_tr_m) ** 2
        if z is None:
            vi_tr = _inflow_newton(inplane_tr, v_tr, v_bl, k_tr, -n_mr / P.d_tr_m,
                                   two_rho_a_tr)
        else:
            vi_tr = z[1]
        thrust_tr = (v_bl - vi_tr) * P.k_thrust_tr
        y_tr = -thrust_tr
        l_tr = y_tr * P.h_tr_m
        n_tr = -y_tr * P.d_tr_m

        # ---- vertical fin
        v_vf = va - r * P.d_vf_m + p * P.h_vf_m - P.lambda_vf * vi_tr
        abs_vvf = _abs(v_vf, eps)
        y_vf = -0.5 * rho * P.s_vf_m2 * _stall_blend(
            P.cla_vf_per_rad * abs_ua * v_vf, abs_vvf * v_vf, 0.3 * abs_ua - abs_vvf, eps)
        l_vf = y_vf * P.h_vf_m
        n_vf = -y_vf * P.d_vf_m

        fx = x_mr + x_fus
        fy = y_mr + y_fus + y_tr + y_vf
        fz = z_mr + z_fus + z_hf
        mx = l_mr + l_tr + l_vf
        my = m_mr + m_hf
        mz = n_mr + n_tr + n_vf

        # ---- flapping (main blades lumped with the stabiliser bar)
        tau = P.tau_s
        damp = (P.tau_m_s + P.k_sb * P.tau_s_s) / tau
        a_s_dot = (-a_s / tau - damp * q + (P.a_lon_rad + P.k_sb * P.c_lon_rad) / tau * d_lon
                   + P.a_bs_per_s * b_s)
        b_s_dot = (-b_s / tau - damp * p + (P.b_lat_rad + P.k_sb * P.d_lat_rad) / tau * d_lat
                   - P.a_bs_per_s * a_s)

        # ---- rigid body
        pos_dot = r_nb @ ca.vertcat(ub, vb, wb)
        tth = sth / cth
        phi_dot = p + sph * tth * q + cph * tth * r
        theta_dot = cph * q - sph * r
        psi_dot = (sph * q + cph * r) / cth
        u_dot = fx / m - g * sth - q * wb + r * vb
        v_dot = fy / m + g * sph * cth - r * ub + p * wb
        w_dot = fz / m + g * cph * cth - p * vb + q * ub
        ixx, iyy, izz = P.ixx_kg_m2, P.iyy_kg_m2, P.izz_kg_m2
        p_dot = (mx + (iyy - izz) * q * r) / ixx
        q_dot = (my - (ixx - izz) * p * r) / iyy
        r_dot = (mz + (ixx - iyy) * p * q) / izz

        xdot = ca.vertcat(pos_dot, u_dot, v_dot, w_dot, phi_dot, theta_dot, psi_dot,
                          p_dot, q_dot, r_dot, a_s_dot, b_s_dot, gyro_err)
        residual = ca.vertcat(
            _inflow_residual(vi, inplane_mr, w_r, w_bl, k_mr) / (k_mr * k_mr),
            _inflow_residual(vi_tr, inplane_tr, v_tr, v_bl, k_tr) / (k_tr * k_tr))
        return xdot, residual, ca.vertcat(vi, vi_tr)

    # ---- numeric helpers ----------------------------------------------------------------
    @cached_property
    def _numeric(self) -> ca.Function:
        xs, us, ws = ca.SX.sym("x", 15), ca.SX.sym("u", 4), ca.SX.sym("w", 3)
        return ca.Function("helion_f", [xs, us, ws], [self.f(xs, us, ws, 0.0)])

    def f_numeric(self, x: Any, u: Any, wind_ned_m_s: Any = None) -> FloatArray:
        """The exact model evaluated numerically (a compiled-once CasADi Function)."""
        wind = np.zeros(3) if wind_ned_m_s is None else wind_ned_m_s
        return np.asarray(self._numeric(x, u, wind), dtype=float).reshape(-1)

    def hover_trim(self, position_ned_m: tuple[float, float, float] = (0.0, 0.0, 0.0),
                   yaw_rad: float = 0.0) -> Trim:
        """Hover: u = v = w = p = q = r = 0, delta_ped = 0 (the gyro holds heading).

        Unknowns phi, theta, a_s, b_s, delta_col, delta_lat, delta_lon, delta_ped_int;
        equations: the eight body accelerations and flap rates. Solved to rounding level
        by Newton (scipy ``fsolve`` on the compiled exact model).
        """
        base = np.zeros(15)
        base[0:3] = position_ned_m
        base[8] = yaw_rad
        free_states = [6, 7, 12, 13, 14]
        rows = [3, 4, 5, 9, 10, 11, 12, 13]

        def assemble(y: FloatArray) -> tuple[FloatArray, FloatArray]:
            xs = base.copy()
            xs[free_states] = y[:5]
            return xs, np.array([y[5], y[6], y[7], 0.0])

        def residual(y: FloatArray) -> FloatArray:
            xs, us = assemble(y)
            return self.f_numeric(xs, us)[rows]

        guess = np.array([0.04, 0.001, -0.001, 0.005, 0.0, -0.17, 0.006, -0.003])
        sol, _info, ier, msg = optimize.fsolve(residual, guess, xtol=1e-14, full_output=True)
        if ier != 1:
            raise RuntimeError(f"HeLion hover trim did not converge: {msg}")
        xs, us = assemble(sol)
        res = float(np.max(np.abs(self.f_numeric(xs, us))))
        return Trim(state=xs, control=us, residual=res)

    def default_bounds(self) -> Bounds:
        """The seed's Table 3 (pz <= 0: above the ground in NED)."""
        inf = math.inf
        state = {"px": (-inf, inf), "py": (-inf, inf), "pz": (-inf, 0.0),
                 "u": (-4.0, 4.0), "v": (-4.0, 4.0), "w": (-4.0, 4.0),
                 "phi": (-0.18, 0.18), "theta": (-0.18, 0.18), "psi": (-0.18, 0.18),
                 "p": (-0.4, 0.4), "q": (-0.4, 0.4), "r": (-0.4, 0.4)}
        control = {"delta_col": (-0.28167, -0.086355), "delta_lat": (-0.1, 0.1),
                   "delta_lon": (-0.1, 0.1), "delta_ped": (-0.1, 0.1)}
        return Bounds(state=state, control=control)
