"""Hertz line contact against its closed forms (Johnson 1985, sec. 5.6)."""

from __future__ import annotations

import math

import pytest
from scipy import integrate

from kneetribo.physics.hertz import hertz_line_contact

R = 0.1102  # m, conforming knee radius (SPEC)
E_RED = 1669e6  # Pa
W = 2200.0 / 0.0283  # N/m, the paper's S3 medial peak


def test_half_width_and_peak_pressure_closed_forms():
    h = hertz_line_contact(W, R, E_RED)
    assert h.half_width_m == pytest.approx(math.sqrt(8 * W * R / (math.pi * E_RED)), rel=1e-14)
    assert h.max_pressure_Pa == pytest.approx(math.sqrt(W * E_RED / (2 * math.pi * R)), rel=1e-14)
    # the two Hertz identities p_H = 2w/(pi a) and p_H = E' a/(4R)
    assert h.max_pressure_Pa == pytest.approx(2 * W / (math.pi * h.half_width_m), rel=1e-14)
    assert h.max_pressure_Pa == pytest.approx(E_RED * h.half_width_m / (4 * R), rel=1e-14)
    assert h.film_scale_m == pytest.approx(h.half_width_m**2 / R, rel=1e-15)


def test_spec_example_values():
    # SPEC.md: ≈ 13.8 MPa for the paper's 13.6 MPa (S3 medial); hand value 13.69 MPa, 3.615 mm
    h = hertz_line_contact(W, R, E_RED)
    assert h.max_pressure_Pa / 1e6 == pytest.approx(13.69, abs=0.005)
    assert h.half_width_m * 1e3 == pytest.approx(3.615, abs=0.0005)


def test_pressure_profile_carries_the_load():
    # integral of p_H sqrt(1 - x²/a²) = pi a p_H / 2 = w; quadrature accurate to ~1e-10 with
    # the square-root end points given to quad as breakpoints
    h = hertz_line_contact(W, R, E_RED)
    a = h.half_width_m
    load, _ = integrate.quad(lambda x: float(h.pressure_Pa(x)), -a, a, epsrel=1e-12, limit=200)
    assert load == pytest.approx(W, rel=1e-8)
    assert float(h.pressure_Pa(1.5 * a)) == 0.0
    assert float(h.pressure_Pa(0.0)) == pytest.approx(h.max_pressure_Pa, rel=1e-15)


def test_scaling_laws():
    base = hertz_line_contact(W, R, E_RED)
    four = hertz_line_contact(4 * W, R, E_RED)
    assert four.half_width_m == pytest.approx(2 * base.half_width_m, rel=1e-14)
    assert four.max_pressure_Pa == pytest.approx(2 * base.max_pressure_Pa, rel=1e-14)


@pytest.mark.parametrize("args", [(-1.0, R, E_RED), (W, 0.0, E_RED), (W, R, math.nan)])
def test_rejects_non_physical_input(args):
    with pytest.raises(ValueError):
        hertz_line_contact(*args)
