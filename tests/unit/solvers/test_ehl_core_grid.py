"""The transient core grid: construction, and the smooth gait cycle it makes possible."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from kneetribo.solvers.ehl.contact import GRID_KINDS, STEADY_DEFAULT_SETTINGS, SolverSettings
from kneetribo.solvers.ehl.discretisation import CORE_GRID_FILM_ZONES, discretise
from kneetribo.solvers.ehl.grid import CORE_GRID_CELL_FRACTION, CORE_GRID_HALF_WIDTH, core_grid
from kneetribo.solvers.ehl.steady import solve_steady
from kneetribo.solvers.ehl.transient import solve_transient


def test_core_grid_is_uniform_in_the_core_and_geometric_outside():
    x = core_grid(201, -4.0, 4.0)
    s = np.diff(x)
    assert x.size == 201 and x[0] == -4.0 and x[-1] == 4.0 and np.all(s > 0)
    assert 0.0 in x
    np.testing.assert_allclose(x, -x[::-1], atol=1e-14)  # symmetric domain: symmetric grid
    core = np.abs(x) <= CORE_GRID_HALF_WIDTH + 1e-12
    core_cells = int(round(CORE_GRID_CELL_FRACTION * 200))
    assert core.sum() == core_cells + 1
    np.testing.assert_allclose(s[core[:-1] & core[1:]], 2 * 1.2 / core_cells, rtol=1e-12)
    # outside: a geometric progression whose first step continues the core's spacing
    left = s[: np.flatnonzero(core)[0]][::-1]
    ratios = left[1:] / left[:-1]
    np.testing.assert_allclose(ratios, ratios[0], rtol=1e-9)
    assert 1.0 < ratios[0] < 1.2
    assert left[0] / s[np.flatnonzero(core)[0]] == pytest.approx(ratios[0], rel=1e-9)


def test_core_grid_on_a_domain_no_wider_than_the_core_is_uniform():
    np.testing.assert_allclose(core_grid(51, -1.0, 1.0), np.linspace(-1.0, 1.0, 51))
    np.testing.assert_allclose(
        core_grid(51, -3.0, 3.0, core_half_width=5.0), np.linspace(-3.0, 3.0, 51)
    )


def test_core_widens_for_a_thick_initial_film(smooth_contact, knee):
    # a squeeze from 20 um: H = h R/a² ~ 0.17, the pressure zone ~ sqrt(2H) ~ 0.6 a wide;
    # the core is 4 of those (2.3 a) instead of 1.2
    settings = SolverSettings(grid="core", nodes=201)
    w = knee.load_per_length_N_per_m
    plain = discretise(smooth_contact, settings, w, 0.05)
    thick = discretise(smooth_contact, settings, w, 0.05, film_hint_m=20e-6)
    film = 20e-6 / thick.scales.film_m
    core = CORE_GRID_FILM_ZONES * np.sqrt(2 * film)
    assert 1.2 < core < 4.0
    assert np.min(np.diff(plain.x)) == pytest.approx(2.4 / 140, rel=1e-9)
    assert np.min(np.diff(thick.x)) == pytest.approx(2 * core / 140, rel=1e-9)


def test_auto_is_the_default_grid_and_picks_graded_for_a_narrow_load_range():
    from kneetribo.examples import gait_like_cycle
    from kneetribo.solvers.ehl.grid import AUTO_GRID_MIN_EDGE_RATIO, automatic_grid

    assert SolverSettings().grid == "auto"
    assert STEADY_DEFAULT_SETTINGS.grid == "graded"
    assert automatic_grid(np.full(5, 35e3)) == "graded"
    # the Hertz half-width goes as sqrt(w): the edges' band is sqrt(w_min / w_max) wide
    ratio = AUTO_GRID_MIN_EDGE_RATIO**2
    assert automatic_grid([35e3 * ratio * 1.001, 35e3]) == "graded"
    assert automatic_grid([35e3 * ratio * 0.999, 35e3]) == "core"
    assert automatic_grid([0.0, 0.0]) == "core"
    cycle = gait_like_cycle()
    assert automatic_grid(cycle.load_N) == "core"  # swing to stance: the edges move


def test_the_cli_offers_every_grid_kind():
    from kneetribo.cli.ehl import _GRID_CHOICES

    assert set(_GRID_CHOICES) == set(GRID_KINDS)


def test_smooth_gait_cycle_completes_on_the_core_grid():
    # docs/solver.md "Transient grid": on the uniform 201-node grid this cycle stalls at
    # t = 0.257 s (a one-node film collapse at the rim of the trapped film after the
    # reversal); on the core grid it completes. Measured: 468 steps, h_min 0.1995 um
    # (uniform 401: 0.189, uniform 801: 0.198), p_max 13.735 MPa (uniform 801: 13.733).
    from kneetribo.examples import gait_like_cycle
    from kneetribo.stages.tribo import TriboContactStage

    stage = dataclasses.replace(TriboContactStage(), roughness_rms_m=0.0)
    result = stage.run(gait_like_cycle(), 0.0283)
    sol = result.solution
    assert sol.completed and sol.settings.grid == "core"
    h_min = float(np.min(sol.summary.min_film_thickness_m))
    assert 0.18e-6 < h_min < 0.21e-6, h_min
    assert float(np.max(sol.summary.max_total_pressure_Pa)) == pytest.approx(13.733e6, rel=2e-3)


def test_a_stalled_run_is_repeated_on_a_finer_grid(smooth_contact):
    # smooth knee contact at 300 kN/m through two reversals of u_m = 0.05 cos(2 pi t): on the
    # 201-node core grid the thin film collapses at one node after the first reversal
    # (measured: stall at t = 0.1936 s); on 401 nodes it completes (measured 271 steps).
    t = np.linspace(0.0, 1.0, 201)
    w, u = np.full_like(t, 300e3), 0.05 * np.cos(2.0 * np.pi * t)
    core = SolverSettings(grid="core")
    stalled = solve_transient(smooth_contact, t, w, u, settings=core, refine_on_stall=False)
    assert stalled.status == "stalled" and not stalled.completed
    assert stalled.settings.nodes == 201
    sol = solve_transient(smooth_contact, t, w, u, settings=core)
    assert sol.completed and sol.settings.nodes == 401
    assert "stalled at t = " in sol.start_note and "on 401" in sol.start_note
    assert sol.profiles.x_m.size == 401
    assert np.all(sol.summary.load_balance_residual < 1e-8)
    # the default grid of a constant load is graded at its Hertz edges: no stall on 201
    # nodes (measured 273 steps), and the start's central film within 0.5 % of the steady
    # solve's (measured -0.2 %; the core grid: -9.2 % on 401 nodes, -1.8 % on 801)
    graded = solve_transient(smooth_contact, t, w, u, refine_on_stall=False)
    assert graded.completed and graded.settings.grid == "graded"
    assert graded.settings.nodes == 201
    steady = solve_steady(smooth_contact, 300e3, 0.05).summary.central_film_thickness_m
    start = graded.summary.central_film_thickness_m[0]
    assert start == pytest.approx(steady, rel=5e-3)
    assert sol.summary.central_film_thickness_m[0] < 0.95 * steady
