"""Cold steady solves at the default settings: at most 10 Newton iterations over Moes'
M = 1 ... 10000 (smooth, 201 nodes), with the same solutions as before the cold start's
nodal balance of the cavitated nodes (docs/solver.md, "Accuracy per node", cold start);
rough points of the convergence map without continuation; grid sequencing on finer
graded grids with the same solution as the plain cold solve (docs/solver.md, "Large N")."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from kneetribo.solvers.ehl import newton, steady
from kneetribo.solvers.ehl import start as guesses
from kneetribo.solvers.ehl.contact import (
    STEADY_DEFAULT_SETTINGS,
    Conditions,
    LineContact,
    NewtonReport,
    SolverSettings,
)
from kneetribo.solvers.ehl.discretisation import discretise
from kneetribo.solvers.ehl.linalg import Factorisation
from kneetribo.solvers.ehl.start import (
    balance_cavitated,
    cold_start,
    contact_guess,
    hertz_guess,
    mixed_guess,
)
from kneetribo.solvers.ehl.steady import (
    STEADY_VERIFIED_MOES_RANGE,
    outside_verified_range,
    sequenced,
    solve_steady,
)

R, E_REDUCED, ETA, SPEED = 0.1102, 1.669e9, 0.1, 0.05
#: The default steady settings with the penalty cavitation (the solutions pinned below are
#: the penalty's; JFO has been the default since)
PENALTY = replace(STEADY_DEFAULT_SETTINGS, cavitation="penalty")

#: Central film [m] and p_max [Pa] of the cold solve at STEADY_DEFAULT_SETTINGS, smooth knee
#: pair, u = 0.05 m/s, w from M, computed before the balance was added (8-13 iterations).
BEFORE = {
    1.0: (2.6340047096975864e-06, 1049128.0492511748),
    10.0: (1.3633708359248487e-06, 5567042.346471671),
    100.0: (8.120159642476339e-07, 18084754.976133693),
    1000.0: (5.074138281490736e-07, 57369644.07321016),
    10000.0: (3.194839974874775e-07, 182505330.78904256),
}


def _load_for(moes_load: float) -> float:
    return moes_load * math.sqrt(ETA * 2.0 * SPEED / (E_REDUCED * R)) * E_REDUCED * R


@pytest.mark.parametrize("moes_load", sorted(BEFORE))
def test_cold_steady_solve_takes_at_most_ten_iterations_and_the_same_solution(moes_load):
    sol = solve_steady(LineContact(R, E_REDUCED, ETA), _load_for(moes_load), SPEED, PENALTY)
    assert sol.settings.nodes == 201 and sol.settings.grid == "graded"
    assert sol.newton.iterations <= 10
    central, p_max = BEFORE[moes_load]
    assert sol.summary.central_film_thickness_m == pytest.approx(central, rel=1e-6)
    assert sol.summary.max_total_pressure_Pa == pytest.approx(p_max, rel=1e-6)


#: JFO (the default) against the penalty's solutions above: central film and p_max, relative.
#: Measured at M = 1: film +0.79 %, p_max -2.1 % (JFO is the closer to the grid-converged
#: solution there: the penalty's 201-node p_max is +2.3 % from it, docs/solver.md);
#: M = 10: -2.4e-4; M >= 100 within 1e-4. The models differ only at the outlet (the
#: rupture), which matters where the film is thick.
JFO_AGAINST_PENALTY = {1.0: 0.025, 10.0: 5e-4, 100.0: 1e-4, 1000.0: 1e-4, 10000.0: 1e-4}


@pytest.mark.parametrize("moes_load", sorted(BEFORE))
def test_jfo_cold_steady_solve_takes_at_most_eight_iterations(moes_load):
    sol = solve_steady(LineContact(R, E_REDUCED, ETA), _load_for(moes_load), SPEED)
    assert sol.settings.cavitation == "jfo"
    # measured 8 / 7 / 7 / 7 / 8 with the cavitated outlet start (outlet_content_guess;
    # 8 / 10 / 7 / 10 / 9 from the full film)
    assert sol.newton.iterations <= 8
    central, p_max = BEFORE[moes_load]
    tolerance = JFO_AGAINST_PENALTY[moes_load]
    assert sol.summary.central_film_thickness_m == pytest.approx(central, rel=tolerance)
    assert sol.summary.max_total_pressure_Pa == pytest.approx(p_max, rel=tolerance)


def test_balance_of_the_cavitated_nodes_leaves_a_converged_state_alone():
    contact = LineContact(R, E_REDUCED, ETA)
    sol = solve_steady(contact, _load_for(100.0), SPEED, PENALTY)
    disc = discretise(contact, sol.settings, _load_for(100.0), SPEED)
    cond = Conditions(entrainment=1.0, load=math.pi / 2)
    z = sol.unknowns
    balanced = balance_cavitated(disc, z, cond)
    assert np.allclose(balanced, z, rtol=0.0, atol=1e-9 * np.max(np.abs(z[:-1])))
    # a start: the dry-contact guess's cavitated nodes get a slightly negative pressure
    start = cold_start(disc, cond)
    guess = contact_guess(disc, cond.load, 1.0)
    assert start[-1] == guess[-1]
    assert np.all(start[: disc.n] <= guess[: disc.n])
    assert np.any(start[: disc.n] < 0.0)


#: Cold-solve Newton iterations of the rough knee contact (sigma = 1.95 um) at the default
#: settings over the convergence map (benchmarks/maps/ehl_steady_map.py --rough), measured
#: 8-15 (were 8-83 before the rough cold start balanced the cavitated nodes: the direct
#: iteration failed at u = 0.5-1 m/s, M >= 10, and the speed continuation ran). A few
#: points of the map with their measured counts; the bound has two iterations of slack.
ROUGH_POINTS = {  # (M, u_m): iterations measured
    (10.0, 0.5): 10,  # was 43 (direct failed, speed continuation)
    (100.0, 1.0): 11,  # was 47
    (1000.0, 0.5): 11,  # was 83
    (10000.0, 5e-3): 15,  # was 15
}


@pytest.mark.parametrize(("moes_load", "speed"), sorted(ROUGH_POINTS))
def test_rough_cold_solve_needs_no_continuation(rough_contact, moes_load, speed):
    w = moes_load * math.sqrt(ETA * 2.0 * speed / (E_REDUCED * R)) * E_REDUCED * R
    sol = solve_steady(rough_contact, w, speed)
    assert sol.newton.converged and sol.newton.coarse_iterations == 0
    assert sol.newton.iterations <= ROUGH_POINTS[(moes_load, speed)] + 2
    assert float(sol.summary.load_balance_residual) < 1e-8


@pytest.mark.parametrize(
    ("contact_name", "moes_load", "fine_bound", "cavitation", "agreement"),
    [
        ("smooth_contact", 26.0, 5, "penalty", 1e-10),
        ("smooth_contact", 10000.0, 9, "penalty", 1e-10),
        ("rough_contact", 100.0, 10, "penalty", 1e-10),
        ("smooth_contact", 26.0, 6, "jfo", 1e-8),
        ("rough_contact", 100.0, 10, "jfo", 1e-8),
    ],
)
def test_grid_sequencing_gives_the_plain_cold_solution(
    request, monkeypatch, contact_name, moes_load, fine_bound, cavitation, agreement
):
    # 801 nodes: started from the 401-node graded grid (itself from 201); the converged
    # discrete solution does not depend on the start. Measured fine-grid iterations: 3, 7
    # and 8 (the plain cold solve: 12, 7 and 14); JFO: 6 and 6. Agreement: the penalty's two
    # solutions agree to ~1e-12; JFO's stop (mass residual and a 1e-9 correction) to 2e-9.
    contact = request.getfixturevalue(contact_name)
    settings = replace(STEADY_DEFAULT_SETTINGS, nodes=801, cavitation=cavitation)
    w = _load_for(moes_load)
    seq = solve_steady(contact, w, SPEED, settings)
    assert seq.newton.coarse_iterations > 0
    assert seq.newton.iterations <= fine_bound
    monkeypatch.setattr(steady, "sequenced", lambda disc: False)
    plain = solve_steady(contact, w, SPEED, settings)
    assert plain.newton.coarse_iterations == 0
    q_seq, q_plain = seq.unknowns[: settings.nodes], plain.unknowns[: settings.nodes]
    assert np.max(np.abs(q_seq - q_plain)) <= agreement * np.max(q_plain)
    for name in ("central_film_thickness_m", "min_film_thickness_m"):
        assert getattr(seq.summary, name) == pytest.approx(
            getattr(plain.summary, name), rel=agreement
        )


def test_grid_sequencing_only_on_fine_graded_grids():
    disc = discretise(
        LineContact(R, E_REDUCED, ETA),
        replace(STEADY_DEFAULT_SETTINGS, nodes=401),
        _load_for(100.0),
        SPEED,
    )
    assert sequenced(disc)
    for settings in (STEADY_DEFAULT_SETTINGS, SolverSettings(nodes=801, grid="uniform")):
        disc = discretise(LineContact(R, E_REDUCED, ETA), settings, _load_for(100.0), SPEED)
        assert not sequenced(disc)  # 201 nodes (the coarsest level); the uniform grid


#: Cold-solve Newton iterations of the rough knee contact with JFO cavitation at the default
#: settings (benchmarks/maps/ehl_steady_map.py --rough --cavitation jfo), measured with the mixed
#: dry-contact start (start.mixed_guess) and the content projected onto
#: [0, 1] (JFO_NEWTON_CONTENT_RANGE); before both: 15, 13, 11, 10; the mixed start alone:
#: 11, 10, 10, 10.
ROUGH_JFO_POINTS = {  # (M, u_m): iterations measured (cavitated outlet start, exact Newton)
    (10000.0, 5e-4): 11,
    (1000.0, 5e-3): 8,  # 9 with the chord's dropped couplings
    (100.0, 5e-2): 8,  # 9 with them
    (10.0, 0.5): 7,  # 8 from the full film at the outlet
}


@pytest.mark.parametrize(("moes_load", "speed"), sorted(ROUGH_JFO_POINTS))
def test_rough_jfo_cold_solve_from_the_mixed_start(rough_contact, moes_load, speed):
    w = moes_load * math.sqrt(ETA * 2.0 * speed / (E_REDUCED * R)) * E_REDUCED * R
    settings = replace(STEADY_DEFAULT_SETTINGS, cavitation="jfo")
    sol = solve_steady(rough_contact, w, speed, settings)
    assert sol.newton.converged and sol.newton.coarse_iterations == 0
    assert sol.newton.iterations <= ROUGH_JFO_POINTS[(moes_load, speed)]
    # the same solution as from the dry-contact guess (the start before the mixed one)
    disc = discretise(rough_contact, sol.settings, w, speed)
    guess = contact_guess(disc, math.pi / 2, 1.0)
    old = solve_steady(rough_contact, w, speed, sol.settings, initial_unknowns=guess)
    assert old.newton.iterations >= sol.newton.iterations
    for name in ("central_film_thickness_m", "min_film_thickness_m", "max_total_pressure_Pa"):
        assert getattr(sol.summary, name) == pytest.approx(getattr(old.summary, name), rel=1e-8)


@pytest.mark.parametrize(("moes_load", "speed"), [(1000.0, 5e-3), (100.0, 5e-2)])
def test_steady_newton_factors_the_exact_jacobian(rough_contact, monkeypatch, moes_load, speed):
    # the chord iteration's dropped asperity couplings (JFO_COUPLING_DROP_FRACTION) make a
    # full Newton's last iterations linear; the steady solve factors the exact Jacobian
    w = moes_load * math.sqrt(ETA * 2.0 * speed / (E_REDUCED * R)) * E_REDUCED * R
    settings = replace(STEADY_DEFAULT_SETTINGS, cavitation="jfo")
    calls = []
    factorise = Factorisation.factorise_jfo

    def spy(self, parts, exact=False):
        calls.append(exact)
        factorise(self, parts, exact)
        if exact:  # nothing dropped: the factored parts are the Jacobian's
            assert self.schur["parts"] is parts

    monkeypatch.setattr(Factorisation, "factorise_jfo", spy)
    exact = solve_steady(rough_contact, w, speed, settings)
    assert calls and all(calls)
    monkeypatch.setattr(
        Factorisation, "factorise_jfo", lambda self, parts, exact=False: factorise(self, parts)
    )
    dropped = solve_steady(rough_contact, w, speed, settings)
    assert exact.newton.converged and dropped.newton.converged
    # measured: 9 -> 8 at both points (benchmarks/maps/ehl_steady_map.py --rough --cavitation jfo)
    assert exact.newton.iterations <= dropped.newton.iterations - 1
    for name in ("central_film_thickness_m", "min_film_thickness_m", "max_total_pressure_Pa"):
        expected = getattr(dropped.summary, name)
        assert getattr(exact.summary, name) == pytest.approx(expected, rel=1e-8)


@pytest.mark.parametrize(("moes_load", "speed"), [(1000.0, 0.5), (10.0, 0.5)])
def test_jfo_content_projection_keeps_the_solution_in_fewer_iterations(
    rough_contact, monkeypatch, moes_load, speed
):
    w = moes_load * math.sqrt(ETA * 2.0 * speed / (E_REDUCED * R)) * E_REDUCED * R
    settings = replace(STEADY_DEFAULT_SETTINGS, cavitation="jfo")
    projected = solve_steady(rough_contact, w, speed, settings)
    monkeypatch.setattr(newton, "JFO_NEWTON_CONTENT_RANGE", (-math.inf, math.inf))
    free = solve_steady(rough_contact, w, speed, settings)
    assert projected.newton.converged and free.newton.converged
    # measured: 11 -> 9 and 10 -> 8 (benchmarks/maps/ehl_steady_map.py --rough --cavitation jfo)
    assert projected.newton.iterations <= free.newton.iterations - 2
    for name in ("central_film_thickness_m", "min_film_thickness_m", "max_total_pressure_Pa"):
        assert getattr(projected.summary, name) == pytest.approx(
            getattr(free.summary, name), rel=1e-8
        )
    theta = projected.unknowns[projected.unknowns.size // 2 : -1]
    assert theta.min() >= 0.0 and theta.max() <= 1.0


def test_mixed_guess_carries_the_load_with_the_asperity_film(rough_contact):
    # M = 10000 at 0.5 mm/s: the asperities carry ~98 % of the load (lambda 0.33)
    speed = 5e-4
    w = 10000.0 * math.sqrt(ETA * 2.0 * speed / (E_REDUCED * R)) * E_REDUCED * R
    settings = replace(STEADY_DEFAULT_SETTINGS, cavitation="jfo")
    sol = solve_steady(rough_contact, w, speed, settings)
    disc = discretise(rough_contact, sol.settings, w, speed)
    guess = mixed_guess(disc, math.pi / 2, 1.0)
    assert disc.load_weights @ guess[: disc.n] == pytest.approx(math.pi / 2, rel=1e-3)
    film = disc.film(guess)
    pressure = guess[: disc.n] - disc.asperity(film)[0]
    assert np.min(pressure) > -1e-3 * np.max(guess[: disc.n])  # no P = -P_a outside contact
    converged = disc.film(sol.unknowns)
    assert np.min(film) == pytest.approx(np.min(converged), rel=0.05)  # 2 sigma was 6x
    # a smooth contact: the dry-contact guess itself
    smooth = discretise(LineContact(R, E_REDUCED, ETA), sol.settings, w, speed)
    assert np.array_equal(
        mixed_guess(smooth, math.pi / 2, 1.0), contact_guess(smooth, math.pi / 2, 1.0)
    )


@pytest.mark.parametrize(("speed", "outside"), [(1e-9, True), (0.05, False)])
def test_a_failed_steady_solve_says_when_moes_m_is_outside_the_verified_range(
    rough_contact, monkeypatch, speed, outside
):
    from kneetribo.errors import ConvergenceError

    # 35 kN/m on the knee pair: M = 1.8e5 at 1e-9 m/s (measured to fail), 26 at 0.05 m/s
    moes_load = 35e3 / (E_REDUCED * R) * (2.0 * ETA * speed / (E_REDUCED * R)) ** -0.5
    low, high = STEADY_VERIFIED_MOES_RANGE
    assert (not low <= moes_load <= high) is outside

    def not_converged(disc, initial_unknowns, cond):  # the failure itself is not under test
        report = NewtonReport(message="no convergence (stub)")
        report.last_correction = 1.0
        return hertz_guess(disc, cond.load, cond.entrainment), report

    monkeypatch.setattr(steady, "solve_steady_robust", not_converged)
    with pytest.raises(ConvergenceError) as failure:
        solve_steady(rough_contact, 35e3, speed)
    message = str(failure.value)
    assert message.startswith("steady EHL solve did not converge: no convergence (stub)")
    assert ("outside the range the steady solver is verified for" in message) is outside
    if outside:
        assert f"M = {moes_load:.3g}" in message and "--initial-separation" in message
    # a dry contact has no Moes parameter: no hint
    assert outside_verified_range(replace(rough_contact, lubricated=False), 35e3, speed) == ""


@pytest.mark.parametrize(
    ("contact_name", "moes_load", "speed", "fewer"),
    [
        # measured: 10 -> 7 and 9 -> 8 (smooth), 8 -> 7 (rough), and the mirrored runs alike
        ("smooth_contact", 10.0, 0.05, 3),
        ("smooth_contact", 10000.0, -0.05, 1),
        ("rough_contact", 10.0, 0.5, 1),
    ],
)
def test_cavitated_outlet_start_keeps_the_solution_in_fewer_iterations(
    request, monkeypatch, contact_name, moes_load, speed, fewer
):
    contact = request.getfixturevalue(contact_name)
    w = moes_load * math.sqrt(ETA * 2.0 * abs(speed) / (E_REDUCED * R)) * E_REDUCED * R
    sol = solve_steady(contact, w, speed)
    # the start itself: theta H = H_e downstream of the last pressurised node, Q kept
    disc = discretise(contact, sol.settings, w, abs(speed))
    cond = Conditions(entrainment=math.copysign(1.0, speed), load=math.pi / 2)
    start = cold_start(disc, cond)
    n = disc.n
    film = disc.film(start)
    fluid = start[:n] - disc.asperity(film)[0]
    pressurised = np.flatnonzero(fluid[1:-1] > 0.0) + 1
    outlet = pressurised[-1] if speed > 0 else pressurised[0]
    downstream = np.arange(outlet + 1, n - 1) if speed > 0 else np.arange(1, outlet)
    content = start[n : 2 * n]
    assert content[downstream] == pytest.approx(np.minimum(1.0, film[outlet] / film[downstream]))
    assert content[downstream].min() < 0.5  # the gap opens several-fold past the outlet
    upstream = np.setdiff1d(np.arange(n), downstream)
    assert np.all(content[upstream] == 1.0)
    # against the full-film start: the same solution, fewer iterations
    monkeypatch.setattr(guesses, "outlet_content_guess", lambda disc, z, u: z)
    full = solve_steady(contact, w, speed)
    assert sol.newton.converged and full.newton.converged
    assert sol.newton.iterations <= full.newton.iterations - fewer
    for name in ("central_film_thickness_m", "min_film_thickness_m", "max_total_pressure_Pa"):
        assert getattr(sol.summary, name) == pytest.approx(getattr(full.summary, name), rel=1e-8)
