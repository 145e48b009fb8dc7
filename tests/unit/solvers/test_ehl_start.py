"""Starts where no steady state exists: pure squeeze film from a given or automatic separation.

Rigid squeeze film of a cylinder on a plane (constant load per length ``w``, no entrainment):
with ``h = h0 + x²/(2R)``, Reynolds ``d/dx(h³/(12 eta) dp/dx) = dh0/dt`` and ``p(±inf) = 0``
give ``p = -6 eta R (dh0/dt)/h²`` and ``w = -3 pi eta R sqrt(2R) h0^(-3/2) dh0/dt``, so

    h0(t) = [h_i^(-1/2) + w t / (6 sqrt(2) pi eta R^(3/2))]^(-2).

The contact is elastic with ``E' = 1.669e14 Pa`` (10^5 x the knee's): the deformation
across the pressure zone, ~ 2w/(pi E') = 1.3e-10 m, is 0.1-0.5 % of the film from
``h_i = 100 nm`` to 25 nm, so the closed form holds for the central film ``h(x = 0)``
(the separation ``h0`` of the solver has the log-kernel datum of the deformation added).
The pressure zone ~ sqrt(2 R h) = 0.15 mm is ~20 Hertz half-widths (a_H = 7.7 um), hence
the grid of ±100 a_H.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from kneetribo.physics.film_thickness import rigid_squeeze_film_separation_m
from kneetribo.solvers.ehl.contact import LineContact, SolverSettings
from kneetribo.solvers.ehl.transient import solve_transient

R, E_STIFF, ETA, W = 0.1102, 1.669e14, 0.1, 1000.0 / 0.0283
H_INITIAL = 1e-7


def squeeze_closed_form(time_s, h_initial=H_INITIAL, w=W, eta=ETA, r=R):
    """The formula of the module docstring, written out (not the library's function)."""
    rate = w / (6.0 * math.sqrt(2.0) * math.pi * eta * r**1.5)
    return (h_initial**-0.5 + rate * np.asarray(time_s)) ** -2.0


def squeeze_span(thinning=4.0, h_initial=H_INITIAL, w=W, eta=ETA, r=R):
    """Time for the film to thin by ``thinning``."""
    rate = w / (6.0 * math.sqrt(2.0) * math.pi * eta * r**1.5)
    return (math.sqrt(thinning) - 1.0) / math.sqrt(h_initial) / rate


def test_closed_form_is_the_library_oracle():
    t = np.linspace(0.0, squeeze_span(), 7)
    np.testing.assert_allclose(
        squeeze_closed_form(t), rigid_squeeze_film_separation_m(t, H_INITIAL, W, ETA, R), rtol=1e-13
    )


def test_squeeze_film_from_a_given_separation_matches_the_closed_form():
    # Measured (201 nodes on ±100 a_H, adaptive steps, 260 steps): max |h_c/exact - 1| =
    # 2.7e-3 over the run (film 100 -> 25 nm); 6.2e-3 on ±150 a_H, 3.7e-3 with 401 nodes.
    span = squeeze_span()
    sol = solve_transient(
        LineContact(R, E_STIFF, ETA),
        [0.0, 0.5 * span, span],
        [W, W, W],
        [0.0, 0.0, 0.0],
        settings=SolverSettings(nodes=201, domain_start=-100.0, domain_end=100.0),
        initial_separation_m=H_INITIAL,
    )
    assert sol.completed and sol.status == "completed" and sol.start_note == ""
    exact = squeeze_closed_form(sol.time_s)
    error = np.abs(sol.summary.central_film_thickness_m[1:] / exact[1:] - 1.0)
    assert error.max() < 2e-2, error.max()
    assert sol.summary.central_film_thickness_m[-1] == pytest.approx(H_INITIAL / 4, rel=2e-2)
    assert np.all(sol.summary.load_balance_residual[1:] < 1e-9)
    # pure approach: no suction, except 4e-4 of the peak near the grid end at step 2 (the
    # BDF2 history still holds the undeformed imposed start; measured), none afterwards
    p = sol.profiles.fluid_pressure_Pa
    assert np.min(p[1:]) > -1e-3 * np.max(p)
    assert np.min(p[3:]) >= 0.0


@pytest.mark.parametrize("first_load", [W, 1e-320])
def test_pure_squeeze_without_a_separation_starts_automatically(first_load):
    # the squeeze run (1000 N on 28.3 mm, u = 0, 1 s), coarser grid: no steady state
    # exists at t = 0, so it starts from the automatic separation (1e-2 a_H²/R of the first
    # load, floored at 1e-2 of the largest one) and completes
    sol = solve_transient(
        LineContact(R, E_STIFF, ETA),
        [0.0, 0.5, 1.0],
        [first_load, W, W],
        [0.0, 0.0, 0.0],
        settings=SolverSettings(nodes=101),
    )
    assert sol.completed
    assert "automatic separation" in sol.start_note and "no entrainment" in sol.start_note
    assert np.all(sol.summary.load_balance_residual[1:] < 1e-9)
    assert np.all(np.isfinite(sol.summary.central_film_thickness_m))


def test_an_impossible_first_row_is_a_stalled_status_with_the_start_kept():
    # 1e30 N first: the grid (Hertz half-width of the largest load, 2e4 km) cannot resolve
    # the 1000 N that follow; a stalled run with the start kept, not a crash
    partial = solve_transient(
        LineContact(R, E_STIFF, ETA),
        [0.0, 0.5, 1.0],
        [1e30, W, W],
        [0.0, 0.0, 0.0],
        settings=SolverSettings(nodes=51),
    )
    assert partial.status == "stalled" and not partial.completed and len(partial.time_s) == 1
    assert "transient EHL solve stopped" in partial.message
