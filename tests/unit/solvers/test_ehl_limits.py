"""Limits of the steady solver with closed forms: Hertz (dry, slow EHL) and Martin (rigid)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import integrate, optimize

from kneetribo.physics.film_thickness import martin_film_thickness_m
from kneetribo.physics.greenwood_tripp import AsperityParameters
from kneetribo.physics.hertz import hertz_line_contact
from kneetribo.solvers.ehl.contact import LineContact, SolverSettings
from kneetribo.solvers.ehl.steady import solve_steady


def _hertz_deviation(sol, knee, hertz_measures):
    h = hertz_line_contact(sol.load_per_length_N_per_m, knee.radius_m, knee.reduced_modulus_Pa)
    x = sol.profiles.x_m / h.half_width_m
    p = sol.profiles.total_pressure_Pa / h.max_pressure_Pa
    p_max, half_width = hertz_measures(x, p)
    return abs(p_max - 1.0), abs(half_width - 1.0)


def test_slow_ehl_tends_to_hertz(smooth_contact, knee, moes_speed, solve_on_grids, hertz_measures):
    # Lower entrainment = larger Moes M = thinner film relative to the Hertz gap. Measured on
    # [-1.5, 1.5] with 401 nodes (grid-independent to 1e-5): |p_max/p_H - 1| = 5.3e-3, 7.9e-4,
    # 9.6e-5 and |a/a_H - 1| = 2.05e-2, 3.3e-3, 4.1e-4 for M = 25, 100, 400 (both ∝ M^-1.4).
    w = knee.load_per_length_N_per_m
    deviations = []
    for m, grids in ((25, (201, 401)), (100, (201, 401)), (400, (401,))):
        sol = solve_on_grids(smooth_contact, w, moes_speed(m), grids, domain=(-1.5, 1.5))[-1]
        deviations.append(_hertz_deviation(sol, knee, hertz_measures))
    dev = np.array(deviations)
    assert np.all(np.diff(dev, axis=0) < 0), dev  # monotone approach
    # power law of the approach over a factor 16 in M: measured slopes -1.45 and -1.41
    slopes = np.log(dev[-1] / dev[0]) / math.log(16.0)
    assert np.all((slopes < -1.2) & (slopes > -1.7)), slopes
    assert dev[-1, 0] < 2e-4 and dev[-1, 1] < 1e-3, dev[-1]


def test_dry_stiff_asperity_contact_tends_to_hertz(knee, hertz_measures):
    # Dry contact carried by stiff asperities (n beta sigma = 5): the asperity layer is a thin
    # compliant coating whose thickness scales with sigma, so the deviation from Hertz should
    # be ∝ sigma. Measured (201 nodes): |p_max - 1| = 2.5e-3, 7.6e-4, 2.3e-4 and
    # |a - 1| = 4.8e-3, 1.5e-3, 4.1e-4 for sigma = 1, 0.3, 0.1 um (slopes 1.05, 1.07).
    stiff = AsperityParameters("stiff", 5.0, 1e-3, "test: stiff asperities")
    w = knee.load_per_length_N_per_m
    sigmas = np.array([1e-6, 0.3e-6, 0.1e-6])
    deviations = []
    for sigma in sigmas:
        contact = LineContact(
            knee.radius_m,
            knee.reduced_modulus_Pa,
            knee.viscosity_Pa_s,
            sigma,
            stiff,
            lubricated=False,
        )
        sol = solve_steady(contact, w, 0.0, SolverSettings(grid="core", nodes=201))
        # no fluid: p = Q - p_a is zero up to round-off of the subtraction (measured 1e-13 p_H)
        assert np.max(np.abs(sol.profiles.fluid_pressure_Pa)) < 1e-9 * sol.scales.pressure_Pa
        load = np.trapezoid(sol.profiles.asperity_pressure_Pa, sol.profiles.x_m)
        assert load == pytest.approx(w, rel=1e-12)
        deviations.append(_hertz_deviation(sol, knee, hertz_measures))
    dev = np.array(deviations)
    slopes = np.log(dev[0] / dev[-1]) / np.log(sigmas[0] / sigmas[-1])
    assert np.all(np.abs(slopes - 1.0) < 0.15), slopes
    assert dev[-1, 0] < 5e-4 and dev[-1, 1] < 1e-3, dev[-1]


def _martin_finite_inlet(x_in_m, w, u, eta, r):
    """Rigid isoviscous cylinder flooded from ``x_in`` (p = 0 there), Reynolds outlet.

    The classic Martin solution with the inlet at -inf replaced by the grid's first node:
    with ``x = b tan(g)``, ``b = sqrt(2 R h0)``, ``p(g) = (12 eta u b/h0²) Pi(g)``,
    ``Pi(g) = int_{g_in}^{g} (cos²t - sec²(g_c) cos⁴t) dt`` and ``Pi(g_c) = 0``; the load is
    ``w = (24 eta u R / h0) int Pi sec² dg``. Solved for ``h0`` self-consistently (``g_in``
    depends on ``b``). Returns ``h0`` and the peak pressure ``p(-g_c)``.
    """

    def c2(t):
        return 0.5 * t + 0.25 * math.sin(2 * t)

    def c4(t):
        return 3 / 8 * t + 0.25 * math.sin(2 * t) + math.sin(4 * t) / 32

    def solution(h0):
        b = math.sqrt(2 * r * h0)
        g_in = math.atan(x_in_m / b)

        def pi_(g, gc):
            return (c2(g) - c2(g_in)) - (c4(g) - c4(g_in)) / math.cos(gc) ** 2

        gc = optimize.brentq(lambda g: pi_(g, g), 1e-3, 1.4, xtol=1e-15)
        integral, _ = integrate.quad(
            lambda g: pi_(g, gc) / math.cos(g) ** 2, g_in, gc, epsabs=1e-14, limit=200
        )
        return 24 * integral * eta * u * r / w, 12 * eta * u * b / h0**2 * pi_(-gc, gc)

    h_inf = martin_film_thickness_m(w, u, eta, r)
    h0 = optimize.brentq(lambda h: h - solution(h)[0], 0.5 * h_inf, 1.01 * h_inf, rtol=1e-13)
    return h0, solution(h0)[1]


def test_rigid_isoviscous_film_matches_martin(knee):
    # Rigid surfaces, light load and fast entrainment so that the pressure zone spans many
    # cells: H0 = h0 R/a² ≈ 0.02, the pressure zone width ~ sqrt(2 H0) = 0.2 a (29 cells).
    # Inlet truncation at x = -4a alone makes the exact film 0.60 % thinner than Martin's
    # (inlet at -inf; closed form above). Measured (401 nodes on [-4, 1.5]): film 0.32 %
    # below the finite-inlet closed form (0.92 % below Martin), peak pressure 0.16 % high;
    # discretisation error ∝ dX^1.4-1.8 (0.81 %, 0.32 %, 0.094 % for 201, 401, 801 nodes).
    # Tolerances: 0.6 % against the finite-inlet form, 1.5 % against Martin, 0.5 % on p_max.
    contact = LineContact(
        knee.radius_m, knee.reduced_modulus_Pa, knee.viscosity_Pa_s, elastic=False
    )
    w, u = 1e4, 0.0566
    settings = SolverSettings(grid="core", nodes=401, domain_start=-4.0, domain_end=1.5)
    sol = solve_steady(contact, w, u, settings)
    h0_exact, p_max_exact = _martin_finite_inlet(
        sol.profiles.x_m[0], w, u, knee.viscosity_Pa_s, knee.radius_m
    )
    film = float(sol.summary.central_film_thickness_m)
    # rigid: the minimum is at x = 0
    assert float(sol.summary.min_film_thickness_m) == pytest.approx(film, rel=1e-12)
    assert film == pytest.approx(h0_exact, rel=6e-3)
    assert film == pytest.approx(
        martin_film_thickness_m(w, u, knee.viscosity_Pa_s, knee.radius_m), rel=1.5e-2
    )
    assert float(sol.summary.max_total_pressure_Pa) == pytest.approx(p_max_exact, rel=5e-3)
