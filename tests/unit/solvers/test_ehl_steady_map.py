"""Cold steady solves over Moes' M: iterations, the adaptive domain, the dry-contact start.

The full map (M = 1 ... 10000 × u = 0.5 mm/s ... 1 m/s) is benchmarks/maps/ehl_steady_map.py and
docs/solver.md; here a few fast points.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from kneetribo.physics.film_thickness import moes_central_film_thickness_m, moes_parameters
from kneetribo.solvers.ehl.contact import (
    LineContact,
    SolverSettings,
    moes_central_film_dimensionless,
)
from kneetribo.solvers.ehl.discretisation import discretise
from kneetribo.solvers.ehl.grid import DOMAIN_MIN_INLET, DOMAIN_MIN_OUTLET, steady_domain
from kneetribo.solvers.ehl.start import GUESS_FILM_FACTOR, contact_guess
from kneetribo.solvers.ehl.steady import solve_steady

R, E_REDUCED, ETA = 0.1102, 1.669e9, 0.1


def _load_for(moes_load, speed):
    return moes_load * math.sqrt(ETA * 2.0 * speed / (E_REDUCED * R)) * E_REDUCED * R


@pytest.mark.parametrize(
    ("moes_load", "speed", "moes_ratio"),
    [(10.0, 5e-3, (0.99, 1.02)), (100.0, 0.5, (0.90, 0.97))],
)
def test_cold_steady_solve_converges_in_few_iterations(moes_load, speed, moes_ratio):
    # 401 nodes, adaptive domain. Measured: 9 and 9 iterations; h_c/Moes 1.007 (M = 10) and
    # 0.923 (M = 100; 0.951 / 0.958 on 801 / 1601 nodes: grid-limited)
    w = _load_for(moes_load, speed)
    assert moes_parameters(w, speed, ETA, R, E_REDUCED)[0] == pytest.approx(moes_load)
    sol = solve_steady(
        LineContact(R, E_REDUCED, ETA),
        w,
        speed,
        SolverSettings(grid="core", nodes=401, adaptive_domain=True),
    )
    assert sol.newton.iterations <= 12
    ratio = float(sol.summary.central_film_thickness_m) / moes_central_film_thickness_m(
        w, speed, ETA, R, E_REDUCED
    )
    assert moes_ratio[0] < ratio < moes_ratio[1], ratio
    assert (sol.settings.domain_start, sol.settings.domain_end) == steady_domain(moes_load)


def test_the_issue_case_converges():
    # kneetribo ehl steady --load-per-length 80e3 --entrainment-velocity 0.0005 --roughness 0
    # (801 nodes, M = 590): "pseudo-transient continuation stalled" before; measured 8
    # iterations (the CLI uses the adaptive domain)
    sol = solve_steady(
        LineContact(R, E_REDUCED, ETA),
        80e3,
        5e-4,
        SolverSettings(grid="core", nodes=801, adaptive_domain=True),
    )
    assert sol.newton.converged and sol.newton.iterations <= 12
    assert float(sol.summary.load_balance_residual) < 1e-10


def test_reversed_entrainment_mirrors_the_adaptive_domain():
    w = _load_for(100.0, 0.05)
    contact = LineContact(R, E_REDUCED, ETA)
    settings = SolverSettings(grid="core", nodes=201, adaptive_domain=True)
    fwd = solve_steady(contact, w, 0.05, settings)
    bwd = solve_steady(contact, w, -0.05, settings)
    assert bwd.settings.domain_start == -fwd.settings.domain_end
    np.testing.assert_allclose(
        bwd.profiles.total_pressure_Pa[::-1], fwd.profiles.total_pressure_Pa, atol=1e-9 * 1e7
    )


def test_steady_domain_follows_the_film():
    domains = [steady_domain(m) for m in (1.0, 10.0, 100.0, 1000.0, 10000.0)]
    starts = [d[0] for d in domains]
    assert starts == sorted(starts)  # the inlet shortens as the film thins
    assert domains[-1] == (-DOMAIN_MIN_INLET, DOMAIN_MIN_OUTLET)
    # a rough film (floor in Hertz units) widens it again
    assert steady_domain(1000.0, film_floor=0.05)[0] < domains[-2][0]


def test_contact_guess_is_the_discrete_dry_contact_with_a_flat_gap():
    # where Q > 0 the gap equals the guessed film to round-off; elsewhere it is not thinner;
    # the load is carried
    w, u = _load_for(1000.0, 5e-3), 5e-3
    settings = SolverSettings(grid="core", nodes=401, domain_start=-1.5, domain_end=1.25)
    disc = discretise(LineContact(R, E_REDUCED, ETA), settings, w, u)
    z = contact_guess(disc, math.pi / 2, 1.0)
    q, gap = z[: disc.n], disc.film(z)
    film = GUESS_FILM_FACTOR * moes_central_film_dimensionless(
        math.pi / 2, 1.0, disc.eps
    )
    loaded = q > 0
    assert loaded.sum() > 100
    np.testing.assert_allclose(gap[loaded], film, rtol=1e-8)
    assert np.all(gap >= film * (1 - 1e-8))
    assert disc.load_weights @ q == pytest.approx(math.pi / 2, rel=1e-12)
