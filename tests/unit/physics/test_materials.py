"""Equivalent body, reduced moduli and equivalent radius against SPEC.md and closed forms."""

from __future__ import annotations

import math

import numpy as np
import pytest

from kneetribo.physics.hertz import equivalent_radius
from kneetribo.physics.materials import (
    equivalent_body,
    johnson_contact_modulus,
    reduced_modulus,
)

COCR = (240e9, 0.29)
UHMWPE = (660e6, 0.46)


def test_paper_pair_matches_spec_values():
    # SPEC.md: E_eq ≈ 658 MPa, nu_eq ≈ 0.460, E' ≈ 1669 MPa (three or four printed digits;
    # measured 658.21 MPa, 0.45959, 1668.95 MPa): tolerance half a unit of the last digit.
    body = equivalent_body(*COCR, *UHMWPE)
    assert abs(body.youngs_modulus_Pa / 1e6 - 658) <= 0.5
    assert abs(body.poisson_ratio - 0.460) <= 0.0005
    assert abs(reduced_modulus(*COCR, *UHMWPE) / 1e6 - 1669) <= 0.5


def test_reduced_modulus_closed_form():
    e1, n1 = COCR
    e2, n2 = UHMWPE
    expected = 2.0 / ((1 - n1**2) / e1 + (1 - n2**2) / e2)
    assert reduced_modulus(*COCR, *UHMWPE) == pytest.approx(expected, rel=1e-15)
    assert johnson_contact_modulus(expected) == pytest.approx(expected / 2, rel=1e-15)


def test_equivalent_body_deforms_like_the_pair():
    # Habchi's equivalent body is built so that its plane-strain modulus 2 E_eq/(1 - nu_eq²)
    # equals the pair's E'; an algebraic identity, so round-off only (measured < 3e-16).
    rng = np.random.default_rng(7)
    for _ in range(50):
        e1, e2 = 10 ** rng.uniform(8, 12, 2)
        n1, n2 = rng.uniform(0.0, 0.49, 2)
        body = equivalent_body(e1, n1, e2, n2)
        assert body.plane_strain_modulus_Pa == pytest.approx(
            reduced_modulus(e1, n1, e2, n2), rel=1e-12
        )


def test_identical_bodies_give_the_same_material():
    body = equivalent_body(200e9, 0.3, 200e9, 0.3)
    # E_eq = (2 E³ (1+nu)²) / (2E(1+nu))² = E/2, nu_eq = nu
    assert body.youngs_modulus_Pa == pytest.approx(100e9, rel=1e-14)
    assert body.poisson_ratio == pytest.approx(0.3, rel=1e-14)


def test_equivalent_radius_conforming_and_convex():
    # SPEC.md: R = R_f R_t/(R_t - R_f) = 110.2 mm for a 38 mm condyle in a 58 mm dish
    conforming = equivalent_radius(0.038, -0.058)
    assert conforming == pytest.approx(0.038 * 0.058 / (0.058 - 0.038), rel=1e-14)
    assert round(conforming * 1e3, 1) == 110.2
    # the paper's printed (convex) formula: 22.96 mm
    assert round(equivalent_radius(0.038, 0.058) * 1e3, 2) == 22.96
    assert equivalent_radius(0.038, math.inf) == pytest.approx(0.038, rel=1e-15)


def test_equivalent_radius_rejects_non_touching_pair():
    with pytest.raises(ValueError):
        equivalent_radius(0.058, -0.038)  # concave radius smaller than the convex one
    with pytest.raises(ValueError):
        equivalent_radius(0.0, 0.05)
