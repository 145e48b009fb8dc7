"""Transient solver: squeeze film, time-step order, conservation, steady limit, mirror symmetry.

Invariants are checked at every accepted step from the stored results only: the load balance
and the discrete mass balance of the whole film, inlet flow - outlet flow = d/dt(volume)
(+ the cavitation penalty's source, zero when nothing cavitates), with d/dt the solver's own
variable-step BDF2 rule written out here from the stored times.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from kneetribo.examples import gait_like_cycle
from kneetribo.physics.film_thickness import rigid_squeeze_film_separation_m
from kneetribo.physics.reynolds import negative_part
from kneetribo.solvers.ehl.contact import LineContact, SolverSettings, TimeSettings
from kneetribo.solvers.ehl.steady import solve_steady
from kneetribo.solvers.ehl.transient import solve_transient

#: tight Newton tolerance for the invariant tests (the default, 1e-5, leaves per-step mass
#: balance errors of up to ~1e-2 of the inlet flow: it trades them for speed)
TIGHT = 1e-9


# -- helpers ----------------------------------------------------------------------------------


def _rigid(knee):
    return LineContact(knee.radius_m, knee.reduced_modulus_Pa, knee.viscosity_Pa_s, elastic=False)


def _squeeze_span(knee, h_start, h_end, w):
    """Time for the rigid squeeze film to thin from ``h_start`` to ``h_end`` (closed form)."""
    k = w / (3 * math.pi * knee.viscosity_Pa_s * knee.radius_m * math.sqrt(2 * knee.radius_m))
    return 2 * (1 / math.sqrt(h_end) - 1 / math.sqrt(h_start)) / k


def _film_rate(time_s, film):
    """dh/dt at every step by the solver's rule: BDF1 first, then variable-step BDF2.

    ``dh/dt_{n+1} = [(1+2w)/(1+w) h_{n+1} - (1+w) h_n + w²/(1+w) h_{n-1}] / dt``,
    ``w = dt / dt_previous`` (Hairer & Wanner 1996, III.5). Row 0 (initial state) is unused.
    """
    rate = np.zeros_like(film)
    for n in range(1, len(time_s)):
        dt = time_s[n] - time_s[n - 1]
        if n == 1:
            rate[n] = (film[n] - film[n - 1]) / dt
        else:
            w = dt / (time_s[n - 1] - time_s[n - 2])
            rate[n] = (
                (1 + 2 * w) / (1 + w) * film[n]
                - (1 + w) * film[n - 1]
                + w * w / (1 + w) * film[n - 2]
            ) / dt
    return rate


def _face_flow(sol, face):
    """Volume flow per length in +x through ``face`` (between nodes face, face+1) [m²/s].

    ``u_m h_up - h³/(12 eta) dp/dx`` with the discretisation's face values: arithmetic mean
    of h³, second-order upwind film (first order next to the boundary behind it): on a
    non-uniform grid ``h_up + (r/2)(h_up - h_upup)`` with ``r`` the face's spacing over that
    of the upwind node pair (``r = 1`` on a uniform grid: ``1.5 h_up - 0.5 h_upup``).
    """
    h, p = sol.profiles.film_thickness_m, sol.profiles.fluid_pressure_Pa
    u = sol.entrainment_velocity_m_per_s
    s = np.diff(sol.profiles.x_m)
    dx = s[face]
    n = h.shape[1]
    if face == 0:
        up_pos = h[:, 0]
    else:
        r = s[face] / s[face - 1]
        up_pos = (1 + r / 2) * h[:, face] - r / 2 * h[:, face - 1]
    if face == n - 2:
        up_neg = h[:, n - 1]
    else:
        r = s[face] / s[face + 1]
        up_neg = (1 + r / 2) * h[:, face + 1] - r / 2 * h[:, face + 2]
    h_up = np.where(u >= 0, up_pos, up_neg)
    h3 = 0.5 * (h[:, face] ** 3 + h[:, face + 1] ** 3)
    return u * h_up - h3 / (12 * sol.contact.viscosity_Pa_s) * (p[:, face + 1] - p[:, face]) / dx


def _mass_balance_error(sol):
    """Per-step |inflow - outflow - d/dt volume - source| / (sum of the terms' magnitudes).

    Normalised by the terms of the balance at that step, not by the inflow alone, which
    vanishes when the entrainment reverses.

    The volume is that of the interior control volumes (nodes 1..N-2, from face to face:
    width ``(x_{i+1} - x_{i-1})/2``). The penalty term ``xi * min(P, 0)`` of each interior
    cell (the same on any cell width) is a source in the discrete balance; in dimensional
    volume flow it is ``xi u_ref a²/R min(p/p_H, 0)``.
    """
    prof, sc = sol.profiles, sol.scales
    s = np.diff(prof.x_m)
    volumes = 0.5 * (s[1:] + s[:-1])
    n = prof.x_m.size
    storage = (volumes * _film_rate(sol.time_s, prof.film_thickness_m)[:, 1:-1]).sum(axis=1)
    negative, _ = negative_part(prof.fluid_pressure_Pa[:, 1:-1] / sc.pressure_Pa)
    source = sol.settings.cavitation_penalty * sc.velocity_m_per_s * sc.film_m * negative.sum(1)
    inflow, outflow = _face_flow(sol, 0), _face_flow(sol, n - 2)
    scale = np.abs(inflow) + np.abs(outflow) + np.abs(storage) + np.abs(source)
    error = np.abs(inflow - outflow - storage - source) / scale
    return error[1:], (np.abs(source) / scale)[1:]


# -- rigid squeeze film -----------------------------------------------------------------------


def test_rigid_squeeze_film_matches_closed_form(knee):
    # Constant load, no entrainment, start at rest (zero pressure) at h0 = 20 um, down to
    # 5 um (H0 = 0.04: pressure zone ~ 0.3 a). Adaptive steps. Measured max relative error
    # of h0(t) over all steps: 4.3e-2 (101 nodes), 1.2e-2 (201): spatial error, order 1.8
    # (the closed form assumes an infinite domain; truncation at 4a is estimated < 1e-4).
    w, h00 = knee.load_per_length_N_per_m, 20e-6
    span = _squeeze_span(knee, h00, 5e-6, w)
    errors = []
    for nodes in (101, 201):
        sol = solve_transient(
            _rigid(knee),
            [0.0, span],
            [w, w],
            [0.0, 0.0],
            settings=SolverSettings(grid="core", nodes=nodes),
            time_settings=TimeSettings(newton_tolerance=TIGHT),
            initial_separation_m=h00,
        )
        assert sol.completed
        exact = rigid_squeeze_film_separation_m(
            sol.time_s, h00, w, knee.viscosity_Pa_s, knee.radius_m
        )
        errors.append(np.max(np.abs(sol.profiles.separation_m / exact - 1.0)))
        assert np.min(sol.profiles.fluid_pressure_Pa[1:]) >= 0.0  # pure approach: no suction
    assert errors[1] < 2e-2, errors
    assert 1.5 < math.log2(errors[0] / errors[1]) < 2.3, errors


def test_rigid_squeeze_film_time_step_order(knee):
    # Fixed steps n = 20, 40, 80 (BDF1 first step, then BDF2) on 101 nodes, h0: 20 -> 10 um.
    # Measured: final h0 errors vs the closed form -1.647e-2, -1.698e-2, -1.711e-2 (spatial
    # error dominates), differences 5.1e-4, 1.3e-4: observed order 2.02 (2.01 for 40/80/160).
    # Before 1f35c81 these runs "completed" with h0 ~ 1 mm. 30 chord iterations: with the
    # default 12 the 20-step run stalls at the 1e-9 tolerance.
    w, h00 = knee.load_per_length_N_per_m, 20e-6
    span = _squeeze_span(knee, h00, 10e-6, w)
    finals = []
    for steps in (20, 40, 80):
        sol = solve_transient(
            _rigid(knee),
            [0.0, span],
            [w, w],
            [0.0, 0.0],
            # uniform: the final film's spatial error (bounded below) is that grid's
            settings=SolverSettings(nodes=101, grid="uniform"),
            time_settings=TimeSettings(
                adaptive=False, min_steps=steps, newton_tolerance=TIGHT, max_chord_iterations=30
            ),
            initial_separation_m=h00,
        )
        assert len(sol.time_s) == steps + 1
        finals.append(float(sol.profiles.separation_m[-1]))
    exact = float(rigid_squeeze_film_separation_m(span, h00, w, knee.viscosity_Pa_s, knee.radius_m))
    assert abs(finals[-1] / exact - 1.0) < 2.5e-2
    order = math.log2((finals[0] - finals[1]) / (finals[1] - finals[2]))
    assert 1.8 < order < 2.2, (order, finals)


def _rigid_squeeze(knee, settings, time_settings):
    """Constant load, no entrainment, from rest at 20 um down to ~5 um (rigid cylinder)."""
    w, h00 = knee.load_per_length_N_per_m, 20e-6
    return solve_transient(
        _rigid(knee),
        [0.0, _squeeze_span(knee, h00, 5e-6, w)],
        [w, w],
        [0.0, 0.0],
        settings=settings,
        time_settings=time_settings,
        initial_separation_m=h00,
    )


def test_squeeze_film_load_and_mass_balance_at_every_step(knee):
    # Pure approach: nothing cavitates, so inflow - outflow must equal the BDF2 rate of the
    # film volume at every step. The reported inlet/outlet mass flows are used here (with
    # u_m = 0 they are exactly the discrete end-face fluxes). Measured max error 1.9e-7 of
    # the inlet flow at Newton tolerance 1e-9 (2.6e-5 before 1f35c81); steps of relative film
    # change ~1e-3 make the balance error ~1e2-1e3 x the Newton tolerance. Tolerance 1e-5.
    # Load balance: measured 1.1e-15 (the load row is linear); tol 1e-12.
    # Penalty cavitation: this file's balance (_mass_balance_error) stores the film H; the JFO
    # balance (theta H) is kneetribo.solvers.ehl.balance's, tested below and in test_ehl_jfo.py.
    sol = _rigid_squeeze(
        knee,
        SolverSettings(grid="core", nodes=101, cavitation="penalty"),
        TimeSettings(min_steps=50, newton_tolerance=TIGHT),
    )
    assert np.all(sol.summary.load_balance_residual[1:] < 1e-12)
    rho = sol.contact.density_kg_per_m3
    s = np.diff(sol.profiles.x_m)
    rate = _film_rate(sol.time_s, sol.profiles.film_thickness_m)[:, 1:-1]
    storage = (0.5 * (s[1:] + s[:-1]) * rate).sum(axis=1)
    net = (sol.summary.inlet_mass_flow_kg_per_m_s - sol.summary.outlet_mass_flow_kg_per_m_s) / rho
    inflow = sol.summary.inlet_mass_flow_kg_per_m_s / rho
    error = np.abs(net - storage)[1:] / np.abs(inflow[1:])
    assert np.all(error < 1e-5), error.max()
    # symmetric squeeze: as much leaves through the left face as through the right one
    # (measured to 1e-14)
    np.testing.assert_allclose(inflow[1:], net[1:] / 2, rtol=1e-9)
    assert np.all(inflow[1:] < 0)  # outward through the left face
    errors, source = _mass_balance_error(sol)
    assert np.all(errors < 1e-5) and np.all(source == 0.0)


def test_jfo_squeeze_film_mass_balance_at_every_step(knee):
    # The same squeeze with the default (JFO) cavitation at the default tolerances: the
    # balance of the film content theta H (kneetribo.solvers.ehl.balance.mass_balance) per
    # step. Near the ends, where P -> 0, the smoothed complementarity leaves 1 - theta ~
    # 5e-13/P, which the stored content includes. Measured max 3.7e-9; tolerance 1e-6 (the
    # issue's bound).
    from kneetribo.solvers.ehl.balance import mass_balance

    sol = _rigid_squeeze(knee, SolverSettings(grid="core", nodes=101), TimeSettings(min_steps=50))
    assert sol.settings.cavitation == "jfo" and sol.completed
    report = mass_balance(sol)
    assert np.nanmax(report.relative_error) < 1e-6, np.nanmax(report.relative_error)


# -- mixed lubrication over a gait-like cycle -------------------------------------------------


@pytest.fixture(scope="module")
def gait_run(rough_contact):
    # the built-in gait-like cycle (two stance peaks, four entrainment reversals, swing at
    # 150 N) on the medial compartment, calibrated asperities, 101 nodes; ~1-2 s
    cycle = gait_like_cycle()
    return solve_transient(
        rough_contact,
        cycle.time_s,
        cycle.load_N / 0.0283,
        cycle.entrainment_velocity_m_per_s,
        cycle.sliding_velocity_m_per_s,
        # penalty: this file's balance is the penalty's (H stored, the penalty source)
        settings=SolverSettings(grid="core", nodes=101, cavitation="penalty"),
        time_settings=TimeSettings(newton_tolerance=1e-10, max_chord_iterations=30),
    )


def test_gait_cycle_load_balance_at_every_step(gait_run):
    # measured max 1.5e-15 over ~700-850 steps; tolerance 1e-12
    assert gait_run.completed
    assert np.all(gait_run.summary.load_balance_residual < 1e-12)
    # the load the profiles carry is the input load, also through the 150 N swing phase
    total = np.trapezoid(gait_run.profiles.total_pressure_Pa, gait_run.profiles.x_m, axis=1)
    np.testing.assert_allclose(total, gait_run.load_per_length_N_per_m, rtol=1e-12)


def test_gait_cycle_mass_balance_at_every_step(gait_run):
    # With cavitation the penalty source is up to ~43 % of the balance's terms here (the
    # Reynolds outlet condition is not mass conserving: the source is the flow lost in the
    # cavitated zone). The balance error is Newton-limited: measured max 1.0e-4 / 2.3e-7 /
    # 1.4e-8 of the step's flow terms at Newton tolerance 1e-9 / 1e-10 / 1e-11 (4.1e-2 at the
    # default 1e-5); 0.64 before 1f35c81 (accepted unconverged steps).
    # Tolerance 1e-5 at 1e-10.
    errors, source = _mass_balance_error(gait_run)
    assert np.max(source) > 1e-3  # the test exercises the cavitation source
    assert np.all(errors < 1e-5), (errors.max(), gait_run.time_s[1 + np.argmax(errors)])


# -- steady limit and symmetry ----------------------------------------------------------------


def test_constant_inputs_converge_to_the_steady_solution(rough_contact, knee):
    # Start at rest at h0 = 5 um with the paper's peak load and u_m = 0.03 m/s held constant
    # for 0.5 s (~ 100 squeeze-film time constants): the run must end at the steady solution.
    # Measured max film difference 1.5e-9 and pressure 7.5e-11 of the peak (the approach is
    # exponential); 8.5e-5 to 1e-2 before 1f35c81. Tolerance 1e-6.
    w, u = knee.load_per_length_N_per_m, 0.03
    settings = SolverSettings(grid="core", nodes=101)
    steady = solve_steady(rough_contact, w, u, settings)
    run = solve_transient(
        rough_contact,
        [0.0, 0.5],
        [w, w],
        [u, u],
        settings=settings,
        # JFO (the default) from rest under the full load: the first step's chord iteration
        # needs more than 12 iterations to reach the tight tolerance (12 failed at every step
        # size, 13 suffice; with 30 the first step takes 19, the run at most 26; the default
        # tolerance needs no more than 12). Measured film 4.0e-9 of the steady.
        time_settings=TimeSettings(min_steps=100, newton_tolerance=TIGHT, max_chord_iterations=30),
        initial_separation_m=5e-6,
    )
    film = np.max(np.abs(run.profiles.film_thickness_m[-1] / steady.profiles.film_thickness_m - 1))
    peak = np.max(steady.profiles.total_pressure_Pa)
    pressure = np.max(
        np.abs(run.profiles.total_pressure_Pa[-1] - steady.profiles.total_pressure_Pa)
    )
    assert film < 1e-6 and pressure < 1e-6 * peak, (film, pressure / peak)


def test_velocity_reversal_mirrors_a_transient(rough_contact, knee):
    # u(t) -> -u(t) (here through a reversal of the entrainment) must mirror the whole run:
    # same accepted steps, p(x, t) -> p(-x, t). Measured 5e-14 (pressure, to the peak) and
    # 2.3e-13 (film) over 43 steps; tolerance 1e-9.
    w = knee.load_per_length_N_per_m
    args = ([0.0, 0.1], [0.8 * w, w])
    settings = SolverSettings(grid="core", nodes=101)
    ts = TimeSettings(min_steps=40)
    fwd = solve_transient(rough_contact, *args, [0.03, -0.01], settings=settings, time_settings=ts)
    bwd = solve_transient(rough_contact, *args, [-0.03, 0.01], settings=settings, time_settings=ts)
    np.testing.assert_allclose(fwd.time_s, bwd.time_s, rtol=0, atol=1e-12)
    p_fwd = fwd.profiles.total_pressure_Pa
    p_bwd = bwd.profiles.total_pressure_Pa[:, ::-1]
    assert np.max(np.abs(p_fwd - p_bwd)) < 1e-9 * np.max(p_fwd)
    np.testing.assert_allclose(
        fwd.profiles.film_thickness_m, bwd.profiles.film_thickness_m[:, ::-1], rtol=1e-9
    )


def test_step_limit_stops_the_run_and_keeps_the_accepted_steps():
    from kneetribo.examples import gait_like_cycle
    from kneetribo.parameters import asperity_set
    from kneetribo.solvers.ehl.contact import LineContact, SolverSettings, TimeSettings
    from kneetribo.solvers.ehl.transient import solve_transient

    cycle = gait_like_cycle(samples=101)
    contact = LineContact(0.1102, 1.669e9, 0.1, 1.95e-6, asperity_set("calibrated-marian2023"))
    partial = solve_transient(
        contact,
        cycle.time_s,
        cycle.load_N / 0.0283,
        cycle.entrainment_velocity_m_per_s,
        cycle.sliding_velocity_m_per_s,
        settings=SolverSettings(grid="core", nodes=101),
        time_settings=TimeSettings(min_steps=100, max_attempts=120),
    )
    assert not partial.completed and partial.status == "stopped_max_attempts"
    assert "step limit of 120 attempts" in partial.message
    assert len(partial.time_s) - 1 + partial.rejected_steps == 120
    assert 0 < partial.time_s[-1] < cycle.time_s[-1]


def test_library_mass_balance_is_this_file_s_balance(gait_run):
    # kneetribo.solvers.ehl.balance.mass_balance reports the same per-step balance as the
    # helper above (written independently here)
    from kneetribo.solvers.ehl.balance import mass_balance

    errors, source = _mass_balance_error(gait_run)
    report = mass_balance(gait_run)
    assert np.isnan(report.relative_error[0])
    np.testing.assert_allclose(report.relative_error[1:], errors, rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(report.source_share[1:], source, rtol=1e-9, atol=1e-15)
