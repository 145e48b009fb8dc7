"""The graded grid (``SolverSettings(grid="graded")``): construction, exact Jacobian, mass
conservation, grid convergence and the accuracy at 201 nodes over Moes' M (docs/solver.md,
"Accuracy per node"; the full map is benchmarks/maps/ehl_accuracy.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from kneetribo.physics.elasticity import hertz_deformation_inside, nonuniform_influence_matrix
from kneetribo.solvers.ehl.contact import LineContact, SolverSettings
from kneetribo.solvers.ehl.discretisation import discretise
from kneetribo.solvers.ehl.grid import graded_grid
from kneetribo.solvers.ehl.steady import solve_steady

R, E_REDUCED, ETA, SPEED = 0.1102, 1.669e9, 0.1, 0.05

#: Grid-converged central films [m] at u = 0.05 m/s, smooth knee pair, w from M
#: (benchmarks/maps/ehl_accuracy.py: Richardson from the graded grid at 401/801/1601 nodes;
#: observed orders in the docstring of test_graded_grid_converges_at_second_order).
REFERENCE_CENTRAL_FILM_M = {10.0: 1.36513e-06, 100.0: 8.13710e-07, 1000.0: 5.08960e-07}


def _load_for(moes_load: float, speed: float = SPEED) -> float:
    return moes_load * math.sqrt(ETA * 2.0 * speed / (E_REDUCED * R)) * E_REDUCED * R


def _solve(moes_load: float, nodes: int, **kw):
    settings = SolverSettings(nodes=nodes, grid="graded", adaptive_domain=True, **kw)
    contact = LineContact(R, E_REDUCED, ETA)
    return solve_steady(contact, _load_for(moes_load), SPEED, settings)


def test_graded_grid_has_its_ends_a_centre_node_and_mirrors_exactly():
    for film in (1.3, 1.8e-2, 2.6e-4, 1.6e-5):
        x = graded_grid(201, -1.5, 1.25, film)
        assert x[0] == -1.5 and x[-1] == 1.25 and 0.0 in x
        assert np.all(np.diff(x) > 0)
        mirrored = graded_grid(201, -1.25, 1.5, film)
        assert np.array_equal(mirrored, -x[::-1])
    # thinner film: finer at the Hertz edges
    fine = np.diff(graded_grid(201, -1.5, 1.25, 1.6e-5)).min()
    coarse = np.diff(graded_grid(201, -1.5, 1.25, 1.8e-2)).min()
    assert fine < 0.1 * coarse


def test_nonuniform_kernel_deforms_the_hertz_pressure_as_the_closed_form():
    # piecewise-linear pressure on a graded grid: second order (measured max errors over the
    # interior 5.7e-5 / 1.4e-5 / 3.6e-6 on 101 / 201 / 401 nodes of x = sin(pi t/2))
    errors = []
    for n in (101, 201, 401):
        x = np.sin(0.5 * np.pi * np.linspace(-1.0, 1.0, n))
        p = np.sqrt(np.clip(1.0 - x**2, 0.0, None))
        d = nonuniform_influence_matrix(x) @ p
        errors.append(np.max(np.abs(d - hertz_deformation_inside(x))[1:-1]))
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all(orders > 1.9), orders
    assert errors[-1] < 1e-5


@pytest.mark.parametrize("cavitation", ["penalty", "jfo"])
@pytest.mark.parametrize("direction", [1.0, -1.0])
def test_graded_jacobian_matches_finite_differences(
    smooth_contact, knee, cavitation, direction, check_jacobian
):
    settings = SolverSettings(
        nodes=31, grid="graded", domain_start=-2.5, domain_end=1.5, cavitation=cavitation
    )
    disc = discretise(smooth_contact, settings, knee.load_per_length_N_per_m, 0.05)
    assert np.ptp(np.diff(disc.x)) > 0.5 * np.diff(disc.x).max()  # really non-uniform
    check_jacobian(disc, direction, 2)


def test_graded_jfo_conserves_mass_and_agrees_with_the_penalty():
    # the non-uniform cell fluxes telescope: with JFO the outlet mass flow equals the inlet
    # flow (measured to ~1e-12 relative)
    pen = _solve(100.0, 201)
    jfo = _solve(100.0, 201, cavitation="jfo")
    inflow = float(jfo.summary.inlet_mass_flow_kg_per_m_s)
    outflow = float(jfo.summary.outlet_mass_flow_kg_per_m_s)
    assert outflow == pytest.approx(inflow, rel=1e-8)
    assert float(jfo.summary.central_film_thickness_m) == pytest.approx(
        float(pen.summary.central_film_thickness_m), rel=1e-3
    )


def test_steady_default_is_the_graded_adaptive_grid():
    sol = solve_steady(LineContact(R, E_REDUCED, ETA), _load_for(26.0), SPEED)
    assert sol.settings.grid == "graded" and sol.settings.adaptive_domain
    assert sol.settings.nodes == 201
    assert sol.newton.converged and sol.newton.iterations <= 15


@pytest.mark.parametrize("moes_load", sorted(REFERENCE_CENTRAL_FILM_M))
def test_central_film_within_one_percent_at_201_nodes(moes_load):
    # measured -0.13 % (M = 10), -0.21 % (100), -0.30 % (1000); the uniform grid on [-4, 4]
    # was -1.5 %, -87 %, no convergence
    sol = _solve(moes_load, 201)
    film = float(sol.summary.central_film_thickness_m)
    assert abs(film / REFERENCE_CENTRAL_FILM_M[moes_load] - 1.0) < 0.01
    assert sol.newton.iterations <= 15


def test_moes_load_10000_converges_at_201_nodes():
    # M = 10000 (smooth): measured 13 iterations, h_c -0.38 % from the grid-converged
    # 3.2069e-7 m (uniform grids did not converge on <= 801 nodes)
    sol = _solve(10000.0, 201)
    assert sol.newton.converged and sol.newton.iterations <= 15
    assert float(sol.summary.central_film_thickness_m) == pytest.approx(3.2069e-7, rel=0.01)
    assert float(sol.summary.load_balance_residual) < 1e-9


@pytest.mark.slow
@pytest.mark.parametrize("moes_load", [26.0, 1000.0])
def test_graded_grid_converges_at_second_order(moes_load, richardson):
    films = [float(_solve(moes_load, n).summary.central_film_thickness_m) for n in (401, 801, 1601)]
    order, limit = richardson(films)
    assert 1.5 < order < 2.6, order
    coarse = float(_solve(moes_load, 201).summary.central_film_thickness_m)
    assert abs(coarse / limit - 1.0) < 0.01


def test_graded_grid_over_a_band_of_edges():
    # a transient run's Hertz edges range over inner <= |X| <= outer: the density is flat over
    # that band and falls away from it; the band (1, 1) is the one-load grid, to the bit
    film = 1e-3
    plain = graded_grid(201, -4.0, 4.0, film)
    np.testing.assert_array_equal(graded_grid(201, -4.0, 4.0, film, (1.0, 1.0)), plain)
    x = graded_grid(201, -4.0, 4.0, film, (0.8, 1.0))
    s = np.diff(x)
    assert x.size == 201 and x[0] == -4.0 and x[-1] == 4.0 and 0.0 in x and np.all(s > 0)
    np.testing.assert_allclose(x, -x[::-1], atol=1e-12)
    mid = (x[:-1] + x[1:]) / 2
    band = (np.abs(mid) > 0.82) & (np.abs(mid) < 0.98)
    assert s[band].max() < 1.2 * s[band].min()  # flat over the band
    assert s[band].max() < 0.5 * np.abs(s[np.abs(mid) < 0.5]).min()  # finer than the centre
    # the band spreads the nodes that the one-load grid packs at X = +-1
    assert np.min(np.diff(plain)) < 0.2 * s[band].min()
