"""Steady mixed EHL: mesh convergence order, mirror symmetry, the smooth-surface limit."""

from __future__ import annotations

import numpy as np
import pytest

from kneetribo.solvers.ehl.contact import LineContact, SolverSettings
from kneetribo.solvers.ehl.reference import f52_closed_form
from kneetribo.solvers.ehl.steady import solve_steady


def test_mesh_convergence_is_second_order(rough_contact, knee, richardson):
    # The paper's medial peak with the calibrated asperity set (mixed lubrication, ~92 % of
    # the load on the asperities) on 101/201/401 nodes. Measured observed orders: central
    # film 2.10, minimum film 2.07, asperity share 2.09 (second-order finite volumes, the
    # Hertz-edge cells of the deformation operator are O(dX^1.5) but carry little weight);
    # the 401-node values are 0.07 %, 0.06 % and 0.18 % from the extrapolated limits.
    w = knee.load_per_length_N_per_m
    sols = [
        solve_steady(rough_contact, w, 0.03, SolverSettings(grid="core", nodes=n))
        for n in (101, 201, 401)
    ]
    for name, limit in (
        ("central_film_thickness_m", 2e-3),
        ("min_film_thickness_m", 2e-3),
        ("asperity_load_share", 5e-3),
    ):
        values = [float(getattr(s.summary, name)) for s in sols]
        order, extrapolated = richardson(values)
        assert 1.8 < order < 2.4, (name, order)
        assert abs(values[-1] / extrapolated - 1.0) < limit, (name, values, extrapolated)


@pytest.mark.parametrize(("rough", "speed"), [(True, 0.03), (False, 0.2)])
def test_velocity_reversal_mirrors_the_solution(rough_contact, smooth_contact, knee, rough, speed):
    # u -> -u on the symmetric grid must give p(x) -> p(-x), h(x) -> h(-x): the upwind faces
    # mirror exactly. Measured differences 1.1e-14 (pressure, to its peak) and 1.5e-14 (film);
    # tolerance 1e-10 (round-off of a 201-unknown Newton solve).
    contact = rough_contact if rough else smooth_contact
    settings = SolverSettings(grid="core", nodes=201)
    fwd = solve_steady(contact, knee.load_per_length_N_per_m, speed, settings)
    bwd = solve_steady(contact, knee.load_per_length_N_per_m, -speed, settings)
    half_width = fwd.scales.half_width_m  # linspace is mirror symmetric to round-off
    np.testing.assert_allclose(
        fwd.profiles.x_m, -bwd.profiles.x_m[::-1], rtol=0, atol=1e-13 * half_width
    )
    p_fwd, p_bwd = fwd.profiles.total_pressure_Pa, bwd.profiles.total_pressure_Pa[::-1]
    assert np.max(np.abs(p_fwd - p_bwd)) < 1e-10 * np.max(p_fwd)
    np.testing.assert_allclose(
        fwd.profiles.film_thickness_m, bwd.profiles.film_thickness_m[::-1], rtol=1e-10
    )
    # and the solution is not trivially symmetric: the centre of pressure lies on the inlet
    # side (x < 0 for u > 0; measured -2.2e-3 a rough, -1.5e-2 a smooth)
    x = fwd.profiles.x_m
    centre = np.trapezoid(p_fwd * x, x) / np.trapezoid(p_fwd, x)
    assert centre < -1e-3 * half_width


def test_asperity_share_vanishes_with_roughness(rough_contact, smooth_contact, knee):
    # Fixed asperity set (n beta sigma and sigma/beta of the calibrated set), sigma -> 0:
    # measured shares 0.74, 0.51, 0.34, 5.8e-3, 3.9e-8 for sigma = 1 .. 0.0625 um (201
    # nodes), and the central film within 1.3e-9 of the smooth solution at 0.0625 um.
    w, u = knee.load_per_length_N_per_m, 0.03
    settings = SolverSettings(grid="core", nodes=201)
    smooth = solve_steady(smooth_contact, w, u, settings)
    asperity = rough_contact.asperity
    k_e_star = asperity.coefficient * 0.5 * knee.reduced_modulus_Pa  # K E*, E* = E'/2
    shares, start = [], None
    for sigma in (1e-6, 0.5e-6, 0.25e-6, 0.125e-6, 0.0625e-6):
        contact = LineContact(
            knee.radius_m, knee.reduced_modulus_Pa, knee.viscosity_Pa_s, sigma, asperity
        )
        sol = solve_steady(contact, w, u, settings, initial_unknowns=start)
        start = sol.unknowns  # same Hertz scales for every sigma: a continuation in sigma
        shares.append(float(sol.summary.asperity_load_share))
        # the reported asperity load is Greenwood–Tripp of the reported film (closed form,
        # pbdv): measured agreement 7e-12
        prof = sol.profiles
        p_a = [k_e_star * f52_closed_form(h / sigma) for h in prof.film_thickness_m]
        w_a = np.trapezoid(p_a, prof.x_m)
        assert float(sol.summary.asperity_load_per_length_N_per_m) == pytest.approx(
            w_a, rel=1e-9, abs=1e-300
        )
        # and it is bounded by p_a at the thinnest loaded film times the loaded width
        loaded = prof.total_pressure_Pa > 1e-3 * prof.total_pressure_Pa.max()
        width = prof.x_m[loaded][-1] - prof.x_m[loaded][0]
        bound = k_e_star * f52_closed_form(float(sol.summary.film_parameter_min)) * width
        outside = np.trapezoid(np.where(loaded, 0.0, p_a), prof.x_m)
        assert w_a <= bound + outside + 1e-12 * w
    assert np.all(np.diff(shares) < 0), shares
    assert shares[-1] < 1e-6
    assert float(sol.summary.central_film_thickness_m) == pytest.approx(
        float(smooth.summary.central_film_thickness_m), rel=1e-6
    )
