"""Closed-form film thickness oracles checked against independent derivations."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import integrate
from scipy.optimize import brentq

from kneetribo.physics.film_thickness import (
    martin_film_thickness_m,
    martin_load_coefficient,
    moes_central_film_thickness_m,
    moes_parameters,
    rigid_squeeze_film_separation_m,
)

R, E_RED, ETA = 0.1102, 1669e6, 0.1


def test_martin_coefficient_from_the_reynolds_equation_directly():
    # Independent route: integrate p'(x) = 12 eta u (h - h*)/h³ in x (not in the tan
    # substitution), with h* from the Reynolds condition p(x_c) = 0 = p'(x_c), h* = h(x_c).
    # Units: h0 = 1, R = 1/2 (so h = 1 + x²), 12 eta u = 1; then w = C eta u R / h0 = C/24.
    def pressure_at(xc: float) -> float:
        hstar = 1.0 + xc**2
        value, _ = integrate.quad(
            lambda x: ((1 + x * x) - hstar) / (1 + x * x) ** 3, -np.inf, xc, epsabs=1e-14
        )
        return value

    xc = brentq(pressure_at, 0.1, 2.0, xtol=1e-14)

    def p(x: float) -> float:
        hstar = 1.0 + xc**2
        value, _ = integrate.quad(
            lambda s: ((1 + s * s) - hstar) / (1 + s * s) ** 3, -np.inf, x, epsabs=1e-14
        )
        return value

    load, _ = integrate.quad(p, -np.inf, xc, epsabs=1e-13, limit=200)
    coefficient, gamma_c = martin_load_coefficient()
    assert math.atan(xc) == pytest.approx(gamma_c, rel=1e-9)
    assert 24.0 * load == pytest.approx(coefficient, rel=1e-7)
    # the classical value C ≈ 4.9 (Hamrock, Schmid & Jacobson 2004, sec. 8.6); measured 4.89497
    assert coefficient == pytest.approx(4.9, abs=6e-3)


def test_martin_film_scaling():
    h = martin_film_thickness_m(1e4, 0.05, ETA, R)
    assert h == pytest.approx(martin_load_coefficient()[0] * ETA * 0.05 * R / 1e4, rel=1e-15)
    assert martin_film_thickness_m(1e4, -0.05, ETA, R) == h  # either direction


def test_squeeze_film_closed_form_solves_its_ode_and_carries_the_load():
    # dh0/dt = -w h0^(3/2) / (3 pi eta R sqrt(2R)) integrated numerically (rtol 1e-11)
    w, h00 = 7.77e4, 20e-6
    k = w / (3 * math.pi * ETA * R * math.sqrt(2 * R))
    t = np.linspace(0.0, 3e-4, 7)
    sol = integrate.solve_ivp(
        lambda _t, h: -k * h**1.5, (0, t[-1]), [h00], t_eval=t, rtol=1e-11, atol=1e-20
    )
    np.testing.assert_allclose(
        rigid_squeeze_film_separation_m(t, h00, w, ETA, R), sol.y[0], rtol=1e-8
    )
    # and the pressure p = -6 eta R dh0/dt / h² integrates to w (quadrature to 1e-10)
    h0 = 8e-6
    dh0 = -k * h0**1.5
    load, _ = integrate.quad(
        lambda x: -6 * ETA * R * dh0 / (h0 + x * x / (2 * R)) ** 2, -np.inf, np.inf, epsabs=0
    )
    assert load == pytest.approx(w, rel=1e-9)


def test_moes_isoviscous_asymptotes():
    # L = 0: H = (H_RI^(7/3) + H_EI^(7/3))^(3/7), H_RI = 3/M, H_EI = 2.621 M^-(1/5);
    # h = R H sqrt(2U). Check the dimensional assembly at one point by hand.
    w, u = 7.77e4, 0.03
    m, lub = moes_parameters(w, u, ETA, R, E_RED)
    two_u = 2 * ETA * u / (E_RED * R)
    assert lub == 0.0
    assert m == pytest.approx(w / (E_RED * R) / math.sqrt(two_u), rel=1e-14)
    h = (((3 / m) ** (7 / 3) + (2.621 * m**-0.2) ** (7 / 3)) ** (3 / 7)) * R * math.sqrt(two_u)
    assert moes_central_film_thickness_m(w, u, ETA, R, E_RED) == pytest.approx(h, rel=1e-13)
