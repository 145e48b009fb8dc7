"""Greenwood–Tripp F_{5/2}: table vs quadrature vs the parabolic-cylinder closed form."""

from __future__ import annotations

import math

import numpy as np
import pytest

from kneetribo.parameters import asperity_set
from kneetribo.physics.greenwood_tripp import (
    AsperityParameters,
    asperity_pressure_Pa,
    calibrate_density_radius_roughness,
    f52,
    f52_with_derivative,
    greenwood_tripp_integral,
)
from kneetribo.solvers.ehl.reference import f52_closed_form

# points off the 0.02 table knots (the interpolant is worst between knots)
LAMBDA = np.linspace(-3.0, 10.0, 131) + 0.0037


def test_closed_form_oracle_matches_quadrature():
    # Two independent evaluations of the same integral: measured max relative difference
    # 3.4e-9, at lambda = 5.8; a 400-panel quadrature puts the error in scipy's pbdv there
    # (3.4e-9 near lambda = 5.7-6.2, < 1e-13 elsewhere; the adaptive quadrature is within
    # 3e-15). Both far below the 1e-6 asked of the table.
    closed = np.array([f52_closed_form(v) for v in LAMBDA])
    quad = np.array([greenwood_tripp_integral(2.5, v) for v in LAMBDA])
    np.testing.assert_allclose(closed, quad, rtol=1e-7)


def test_table_is_accurate_to_1e6_against_both_oracles():
    # Requirement (issue 2): 1e-6 relative over the operating range. Measured on these 131
    # off-knot points of [-3, 10]: 3.2e-9 against the closed form, 1.9e-9 against quadrature
    # (the table is built from pbdv, whose own error near lambda = 6 it inherits).
    table = f52(LAMBDA)
    closed = np.array([f52_closed_form(v) for v in LAMBDA])
    quad = np.array([greenwood_tripp_integral(2.5, v) for v in LAMBDA])
    np.testing.assert_allclose(table, closed, rtol=1e-6)
    np.testing.assert_allclose(table, quad, rtol=1e-6)


def test_derivative_is_minus_five_halves_f32():
    # dF_{5/2}/dlambda = -(5/2) F_{3/2}; the interpolant's own derivative, measured within
    # 2.2e-8 relative of the quadrature value
    _, derivative = f52_with_derivative(LAMBDA)
    f32 = np.array([greenwood_tripp_integral(1.5, v) for v in LAMBDA])
    np.testing.assert_allclose(derivative, -2.5 * f32, rtol=1e-6)


def test_derivative_is_that_of_the_interpolant():
    # central differences of the table itself (step 1e-5: truncation ~1e-10 relative;
    # measured 1.7e-9)
    lam = LAMBDA[::5]
    step = 1e-5
    numeric = (f52(lam + step) - f52(lam - step)) / (2 * step)
    _, derivative = f52_with_derivative(lam)
    np.testing.assert_allclose(derivative, numeric, rtol=1e-6)


@pytest.mark.parametrize(
    ("lam", "printed"),
    [(0.0, 0.61663), (1.0, 0.080562), (2.0, 5.4237e-3), (3.0, 1.7087e-4)],
)
def test_spec_values(lam, printed):
    # SPEC.md prints five significant digits: agree within half a unit of the last one
    # (measured relative differences 6.8e-6, 4.2e-6, 9.6e-7, 1.8e-5 — all rounding)
    last_digit = 10.0 ** (math.floor(math.log10(printed)) - 4)
    assert abs(float(f52(lam)) - printed) <= 0.5 * last_digit


def test_f52_is_positive_and_decreasing():
    values = f52(np.linspace(-10.0, 11.9, 500))
    assert np.all(values > 0)
    assert np.all(np.diff(values) < 0)
    assert float(f52(13.0)) == 0.0  # beyond the table: below 1e-34, taken as 0


def test_asperity_pressure_formula():
    # p_a = (16 sqrt2/15) pi (n beta sigma)² sqrt(sigma/beta) E* F_{5/2}(h/sigma)
    par = AsperityParameters("t", 0.05, 1e-3, "test")
    sigma, e_star = 1.95e-6, 834.5e6
    h = np.array([0.0, 1.95e-6, 3.9e-6])
    k = 16 * math.sqrt(2) / 15 * math.pi * 0.05**2 * math.sqrt(1e-3)
    expected = k * e_star * np.array([f52_closed_form(v) for v in h / sigma])
    np.testing.assert_allclose(asperity_pressure_Pa(h, sigma, par, e_star), expected, rtol=1e-6)


def test_calibrated_set_reproduces_its_target():
    # parameters.py: p_a(lambda = 1) = 13.6 MPa with E* = E'/2 of the paper's pair
    par = asperity_set("calibrated-marian2023")
    e_star = 0.5 * 2.0 / ((1 - 0.29**2) / 240e9 + (1 - 0.46**2) / 660e6)
    p = asperity_pressure_Pa(1.95e-6, 1.95e-6, par, e_star)
    assert float(p) == pytest.approx(13.6e6, rel=1e-12)
    nbs = calibrate_density_radius_roughness(13.6e6, 1.0, e_star, 1e-3)
    assert nbs == pytest.approx(par.density_radius_roughness, rel=1e-14)


def _f52_with_derivative_plain(film_parameter):
    """The table's interpolant evaluated the plain way (fancy-indexed coefficient rows,
    ``np.where`` masks): the evaluation :func:`f52_with_derivative` replaced."""
    from kneetribo.physics.greenwood_tripp import f52_table

    table = f52_table()
    lam = np.asarray(film_parameter, dtype=float)
    last = table.log_f.size - 1
    u = (lam - table.lam0) / table.step
    i = np.clip(np.nan_to_num(np.floor(u), nan=0.0), 0, last - 1).astype(np.intp)
    t = np.clip(u - i, 0.0, 1.0)
    c = table.coefficients[i]
    c0, c1, c2, c3 = c[..., 0], c[..., 1], c[..., 2], c[..., 3]
    log_f = c0 + t * (c1 + t * (c2 + t * c3))
    dlog_f = (c1 + t * (2.0 * c2 + 3.0 * t * c3)) / table.step
    below = u < 0.0
    log_f = np.where(below, table.log_f[0] + (lam - table.lam0) * table.dlog_f[0], log_f)
    dlog_f = np.where(below, table.dlog_f[0], dlog_f)
    value = np.exp(log_f)
    derivative = value * dlog_f
    above = u > last
    return np.where(above, 0.0, value), np.where(above, 0.0, derivative)


def test_f52_evaluation_is_bitwise_the_plain_one():
    # the in-place evaluation does the same floating-point operations in the same order:
    # equal to the bit everywhere, including the knots, both ends of the table, beyond them
    # and NaN / infinite arguments
    rng = np.random.default_rng(5)
    knots = -10.0 + 0.02 * np.arange(1101)
    lam = np.concatenate(
        [
            rng.uniform(-14.0, 14.0, 20000),
            knots,
            knots + 1e-13,
            [-10.0, 12.0, 12.0 + 1e-12, 11.99, -10.01, 0.0, -0.0],
            [np.nan, np.inf, -np.inf],
        ]
    )
    value, derivative = f52_with_derivative(lam)
    plain_value, plain_derivative = _f52_with_derivative_plain(lam)
    assert np.array_equal(value, plain_value, equal_nan=True)
    assert np.array_equal(derivative, plain_derivative, equal_nan=True)
    # scalars and 2-d arrays
    assert f52_with_derivative(1.2345) == tuple(_f52_with_derivative_plain(1.2345))
    grid = lam[:20000].reshape(100, 200)
    for new, old in zip(f52_with_derivative(grid), _f52_with_derivative_plain(grid), strict=True):
        assert new.shape == grid.shape and np.array_equal(new, old)
