"""Half-space line-contact deformation operator: closed form, quadrature, observed orders."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import integrate

from kneetribo.physics.elasticity import (
    hertz_deformation_inside,
    line_contact_influence_coefficients,
    line_contact_influence_matrix,
)
from kneetribo.solvers.ehl.reference import influence_matrix


def _observed_orders(errors):
    errors = np.asarray(errors)
    return np.log2(errors[:-1] / errors[1:])


def test_toeplitz_matrix_matches_direct_double_loop():
    # the reference solver's matrix is assembled entry by entry from the same closed-form
    # cell integral: agreement to round-off
    x = np.linspace(-4.0, 4.0, 41)
    np.testing.assert_allclose(
        line_contact_influence_matrix(41, x[1] - x[0]), influence_matrix(x), rtol=0, atol=1e-14
    )


def test_cell_integral_against_quadrature():
    # K_0m = -(1/pi) int_{(m-1/2)dx}^{(m+1/2)dx} ln|s| ds, log singularity handled by quad
    dx = 0.05
    k = line_contact_influence_coefficients(6, dx)
    for m in range(6):
        lo, hi = (m - 0.5) * dx, (m + 0.5) * dx
        pieces = [(lo, 0.0), (0.0, hi)] if m == 0 else [(lo, hi)]
        value = sum(
            integrate.quad(lambda s: math.log(abs(s)), a, b, epsabs=1e-15)[0] for a, b in pieces
        )
        assert k[m] == pytest.approx(-value / math.pi, rel=1e-12, abs=1e-15)


def test_hertz_pressure_gives_closed_form_deformation_with_order_1p5():
    # D = -X²/2 + 1/4 + ln2/2 inside the contact (Johnson 1985). Piecewise-constant cells on
    # the sqrt edge: measured max errors on |X| <= 0.5 for N = 101..1601 on [-2, 2]:
    # 2.7e-4, 9.4e-5, 3.1e-5, 1.1e-5 (orders 1.52, 1.59, 1.56): expect 1.5 ± 0.15.
    errors = []
    for n in (101, 201, 401, 801):
        x = np.linspace(-2.0, 2.0, n)
        p = np.sqrt(np.clip(1.0 - x**2, 0.0, None))
        d = line_contact_influence_matrix(n, x[1] - x[0]) @ p
        inner = np.abs(x) <= 0.5
        errors.append(np.max(np.abs(d - hertz_deformation_inside(x))[inner]))
    orders = _observed_orders(errors)
    assert errors[-1] < 2e-5
    assert np.all(np.abs(orders - 1.5) < 0.15), orders


def _deformation_by_quadrature(pressure, x, support=4.0):
    total = 0.0
    for a, b in ((-support, x), (x, support)):
        value, _ = integrate.quad(
            lambda s: pressure(s) * math.log(abs(x - s)), a, b, limit=400, epsabs=1e-14
        )
        total += value
    return -total / math.pi


def test_smooth_pressure_converges_with_order_2():
    # an asymmetric smooth pressure, negligible (< 1e-27) at the domain ends; quadrature of
    # the log kernel is accurate to ~1e-13. Measured max errors on 9 nodes for N = 81..641:
    # 8.2e-4, 2.2e-4, 5.7e-5, 1.4e-5 (orders 1.90, 1.95, 1.98): expect 2 ± 0.15.
    def pressure(s):
        return np.exp(-4.0 * s**2) * (1.0 + 0.5 * s)

    errors = []
    for n in (81, 161, 321, 641):
        x = np.linspace(-4.0, 4.0, n)
        d = line_contact_influence_matrix(n, x[1] - x[0]) @ pressure(x)
        idx = np.arange(0, n, (n - 1) // 8)
        exact = np.array([_deformation_by_quadrature(pressure, xi) for xi in x[idx]])
        errors.append(np.max(np.abs(d[idx] - exact)))
    orders = _observed_orders(errors)
    assert errors[-1] < 2e-5
    assert np.all(np.abs(orders - 2.0) < 0.15), orders
