"""Mass-conserving (JFO / Elrod–Adams) cavitation: Jacobian, steady agreement, mass balance."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from kneetribo.solvers.ehl import linalg
from kneetribo.solvers.ehl.balance import mass_balance
from kneetribo.solvers.ehl.contact import (
    CAVITATION_MODELS,
    STEADY_DEFAULT_SETTINGS,
    Conditions,
    LineContact,
    SolverSettings,
    TimeSettings,
)
from kneetribo.solvers.ehl.discretisation import discretise
from kneetribo.solvers.ehl.linalg import JFO_COUPLING_DROP_FRACTION, Factorisation, JfoJacobian
from kneetribo.solvers.ehl.newton import (
    JFO_ROW_UPDATE_CHANGE,
    JFO_ROW_UPDATE_MAX,
    newton_chord,
    solve_with_fresh_complementarity,
)
from kneetribo.solvers.ehl.start import contact_guess, hertz_guess
from kneetribo.solvers.ehl.steady import solve_steady, solve_steady_state
from kneetribo.solvers.ehl.transient import solve_transient

from .conftest import _entrainment_for_moes_load


@pytest.mark.parametrize("rough", [False, True])
@pytest.mark.parametrize("direction", [1.0, -1.0])
def test_jfo_jacobian_matches_finite_differences(
    smooth_contact, rough_contact, knee, rough, direction, check_jacobian
):
    contact = rough_contact if rough else smooth_contact
    disc = discretise(
        contact,
        SolverSettings(grid="core", nodes=31, cavitation="jfo"),
        knee.load_per_length_N_per_m,
        0.05,
    )
    check_jacobian(disc, direction, 1)


def test_jfo_is_the_default_everywhere():
    from kneetribo.cli.ehl import _CAVITATION_CHOICES
    from kneetribo.study.config_models import SolverConfig

    assert SolverSettings(grid="core").cavitation == "jfo"
    assert STEADY_DEFAULT_SETTINGS.cavitation == "jfo"
    assert SolverConfig().cavitation == "jfo"
    assert set(_CAVITATION_CHOICES) == set(CAVITATION_MODELS)
    with pytest.raises(ValueError):
        SolverSettings(grid="core", cavitation="elrod")


@pytest.mark.parametrize("moes_load", [10.0, 100.0])
def test_steady_jfo_agrees_with_penalty_and_conserves_mass(smooth_contact, knee, moes_load):
    w = knee.load_per_length_N_per_m
    u = _entrainment_for_moes_load(moes_load)
    sols = {
        cav: solve_steady(
            smooth_contact,
            w,
            u,
            SolverSettings(grid="core", nodes=401, adaptive_domain=True, cavitation=cav),
        )
        for cav in ("penalty", "jfo")
    }
    a, b = sols["penalty"].summary, sols["jfo"].summary
    # measured: 5e-5 / 1.3e-4 (M = 10), 2e-6 / 5e-6 (M = 100)
    assert b.central_film_thickness_m == pytest.approx(a.central_film_thickness_m, rel=1e-3)
    assert b.max_fluid_pressure_Pa == pytest.approx(a.max_fluid_pressure_Pa, rel=1e-3)
    jfo = sols["jfo"]
    n = jfo.settings.nodes
    theta = jfo.unknowns[n : 2 * n]
    p = jfo.profiles.fluid_pressure_Pa / jfo.scales.pressure_Pa
    x = jfo.profiles.x_m / jfo.scales.half_width_m
    assert p.min() >= 0.0
    assert np.all(1.0 - theta[p > 1e-4] < 1e-7)  # full film where pressurised
    outlet = (x > 1.0) & (theta < 0.99)
    assert outlet.any() and p[outlet].max() < 1e-5  # a cavitated outlet at P = 0
    # steady: what enters leaves (the penalty loses most of it at the outlet)
    assert b.outlet_mass_flow_kg_per_m_s == pytest.approx(b.inlet_mass_flow_kg_per_m_s, rel=1e-8)
    assert a.outlet_mass_flow_kg_per_m_s > 10 * a.inlet_mass_flow_kg_per_m_s


def test_transient_reversal_conserves_mass(smooth_contact, knee):
    """u_m = u0 cos(2 pi t/T) at constant load: two reversals, film reformation."""
    w = knee.load_per_length_N_per_m
    u0 = _entrainment_for_moes_load(10.0)
    t = np.linspace(0.0, 0.5, 201)
    u = u0 * np.cos(2 * np.pi * t / 0.5)
    out = {}
    for cav in ("penalty", "jfo"):
        out[cav] = solve_transient(
            smooth_contact,
            t,
            np.full_like(t, w),
            u,
            settings=SolverSettings(grid="core", nodes=101, cavitation=cav),
            time_settings=TimeSettings(min_steps=100),  # default Newton tolerance
        )
    jfo, pen = mass_balance(out["jfo"]), mass_balance(out["penalty"])
    # measured: jfo max 4.9e-8 (the mass-residual stop, JFO_MASS_TOLERANCE); penalty 7.4e-2,
    # the penalty removing up to 49 % of a step's flow
    assert np.nanmax(jfo.relative_error) < 1e-6
    assert np.nanmax(pen.relative_error) > 1e-3
    assert np.nanmax(jfo.source_share) == 0.0
    assert np.nanmax(pen.source_share) > 0.3
    # theta in the step-size control keeps BDF2's undershoot at the fronts small (measured
    # -6e-4; without it -1.1 after the second reversal; -5.9e-3 since the clipped predictor
    # and the chord row update, with 127 steps instead of 517)
    assert out["jfo"].film_content.min() > -0.01
    # reformation: the film is full again at the end (steady at u0), as with the penalty
    hc = [out[c].summary.central_film_thickness_m for c in ("penalty", "jfo")]
    assert hc[1][-1] == pytest.approx(hc[0][-1], rel=2e-3)
    assert out["jfo"].film_content[-1].min() > -1e-3


def test_rigid_jfo_matches_martin_with_the_reynolds_outlet(knee):
    """Rigid cylinder, flooded: steady JFO is the Reynolds (Swift–Stieber) outlet exactly.

    Closed form (``_martin_finite_inlet``, finite inlet at the first node): the film ruptures
    at ``x_c = b tan(g_c)`` and downstream only Couette flow is left, so ``theta h`` is the
    film at rupture, ``h0 sec²(g_c)``. Measured (201/401/801 nodes on [-4, 1.5] a): film
    -0.79/-0.30/-0.085 % and p_max +0.50/+0.14/+0.046 % from the closed form (the penalty:
    -0.81/-0.32/-0.094 %, +0.53/+0.16/+0.059 %); rupture within a cell of x_c; theta h within
    -3.8..-1.5 % of h(x_c) on 401 nodes, first order in dX (-8.3/-3.8/-1.8 % at worst).
    """
    from scipy import optimize

    from .test_ehl_limits import _martin_finite_inlet

    contact = LineContact(
        knee.radius_m, knee.reduced_modulus_Pa, knee.viscosity_Pa_s, elastic=False
    )
    w, u = 1e4, 0.0566
    settings = SolverSettings(
        grid="core", nodes=401, domain_start=-4.0, domain_end=1.5, cavitation="jfo"
    )
    sol = solve_steady(contact, w, u, settings)
    x, h = sol.profiles.x_m, sol.profiles.film_thickness_m
    h0, p_max = _martin_finite_inlet(x[0], w, u, knee.viscosity_Pa_s, knee.radius_m)
    assert float(sol.summary.central_film_thickness_m) == pytest.approx(h0, rel=5e-3)
    assert float(sol.summary.max_total_pressure_Pa) == pytest.approx(p_max, rel=3e-3)
    b = math.sqrt(2 * knee.radius_m * h0)
    g_in = math.atan(x[0] / b)

    def c2(t):
        return 0.5 * t + 0.25 * math.sin(2 * t)

    def c4(t):
        return 3 / 8 * t + 0.25 * math.sin(2 * t) + math.sin(4 * t) / 32

    g_c = optimize.brentq(
        lambda g: (c2(g) - c2(g_in)) - (c4(g) - c4(g_in)) / math.cos(g) ** 2, 1e-3, 1.4
    )
    n = settings.nodes
    theta = sol.unknowns[n : 2 * n]
    cavitated = theta < 1.0 - 1e-3
    first = int(np.flatnonzero(cavitated)[0])
    assert abs(x[first] - b * math.tan(g_c)) < x[1] - x[0]
    content = (theta * h)[cavitated] / (h0 / math.cos(g_c) ** 2)
    assert np.all(np.abs(content - 1.0) < 0.05)
    assert np.all(np.diff(theta[first:-1]) < 0)  # the gap opens (the last node: theta = 1)


def test_jfo_restart_is_bitwise_the_uninterrupted_run(smooth_contact, knee, tmp_path):
    from kneetribo.solvers.ehl.transient import RunStatus, TransientStepper

    w = knee.load_per_length_N_per_m
    t = np.linspace(0.0, 0.2, 41)
    u = _entrainment_for_moes_load(10.0) * np.cos(2 * np.pi * t / 0.5)  # through zero at 0.125

    def stepper():
        return TransientStepper(
            smooth_contact,
            t,
            np.full_like(t, w),
            u,
            settings=SolverSettings(grid="core", nodes=101, cavitation="jfo"),
            time_settings=TimeSettings(min_steps=40),
        )

    whole = stepper()
    assert whole.run() == RunStatus.COMPLETED
    first = stepper()
    assert first.run(max_steps=30) == RunStatus.STOPPED_STEPS
    path = first.save(tmp_path / "jfo.npz")
    second = TransientStepper.restart(path)
    assert second.run() == RunStatus.COMPLETED
    a, b = whole.solution(), second.solution()
    np.testing.assert_array_equal(a.time_s, b.time_s)
    np.testing.assert_array_equal(a.film_content, b.film_content)
    np.testing.assert_array_equal(a.profiles.fluid_pressure_Pa, b.profiles.fluid_pressure_Pa)
    assert mass_balance(b).relative_error[1:].max() < 1e-6


def test_jfo_steady_starts_from_a_penalty_solution(smooth_contact, knee):
    w, u = knee.load_per_length_N_per_m, _entrainment_for_moes_load(10.0)
    settings = SolverSettings(grid="core", nodes=201, domain_start=-6.0, domain_end=3.0)
    penalty = solve_steady(smooth_contact, w, u, settings)
    cold = solve_steady(smooth_contact, w, u, replace(settings, cavitation="jfo"))
    warm = solve_steady(
        smooth_contact, w, u, replace(settings, cavitation="jfo"), initial_unknowns=penalty.unknowns
    )
    assert warm.unknowns.size == 2 * 201 + 1
    np.testing.assert_allclose(warm.unknowns, cold.unknowns, rtol=1e-7, atol=1e-9)


@pytest.mark.parametrize("rough", [False, True])
@pytest.mark.parametrize("direction", [1.0, -1.0])
@pytest.mark.parametrize("converged", [False, True])
def test_jfo_schur_solve_equals_the_full_solve(
    smooth_contact, rough_contact, knee, rough, direction, converged, monkeypatch
):
    """The N+1 Schur complement of the film content gives the full 2N+1 solve to round-off:
    at the Jacobian test's random states (both sides of the Fischer–Burmeister corner at
    random) and at a converged steady state (sharp cavitation front, P_a' != 0 there when
    rough), with nodes of every class of the elimination (cavitated without and with
    asperity slope, full film with and without: c0, c1, full, fg), for one right-hand
    side and several. The exact Jacobian factored (no dropped asperity couplings); with
    the default drop, the solve is the full solve of the factored parts, which differ from
    the exact Jacobian only in the dropped (small) couplings."""
    contact = rough_contact if rough else smooth_contact
    disc = discretise(
        contact,
        SolverSettings(grid="core", nodes=61, cavitation="jfo"),
        knee.load_per_length_N_per_m,
        0.05,
    )
    n = disc.n
    rng = np.random.default_rng(3)
    cond = Conditions(direction, math.pi / 2, 3.0, 0.1 * rng.random(n))
    if converged:
        cond = Conditions(direction, math.pi / 2)
        z, rep = solve_steady_state(disc, hertz_guess(disc, math.pi / 2, 1.0), cond)
        assert rep.converged
        z = z + 1e-3 * rng.standard_normal(z.size) * np.abs(z)  # off the solution a little
    else:
        z = contact_guess(disc, math.pi / 2, 1.0)
        z[:n] += 0.05 * rng.standard_normal(n)
        z[n : 2 * n] = 1.0 - 0.5 * rng.random(n)
        z[n : 2 * n][rng.random(n) < 0.3] = 1.0  # full-film nodes too
    r, fields = disc.residual(z, cond)
    parts = disc.jfo_jacobian(fields, cond)
    jac = disc.jacobian(fields, cond)
    np.testing.assert_array_equal(parts.full(), jac)
    again = JfoJacobian.from_full(jac, disc.kernel)  # the checkpoint's round trip
    for name in ("top", "pivot_q", "pivot_theta", "asperity_slope"):
        np.testing.assert_array_equal(getattr(again, name), getattr(parts, name))
    assert again.theta.keys() == parts.theta.keys()
    for o, band in parts.theta.items():
        np.testing.assert_array_equal(again.theta[o], band)
    dropped = Factorisation()
    dropped.factorise_jfo(parts)  # the default: negligible couplings out of the factors
    used = dropped.schur["parts"]
    off = used.asperity_slope != parts.asperity_slope
    np.testing.assert_array_equal(used.asperity_slope[off], 0.0)
    weak = np.abs(parts.asperity_slope) * np.max(np.abs(disc.kernel), axis=1)
    pivots = np.where(dropped.schur["cav"], parts.pivot_q, parts.pivot_theta)
    assert np.all(weak[off] < JFO_COUPLING_DROP_FRACTION * np.abs(pivots[off]))
    used_full = Factorisation()
    used_full.factorise(used.full())
    expected, got = used_full.solve(r), dropped.solve(r)
    assert np.max(np.abs(got - expected)) <= 1e-10 * np.max(np.abs(expected))
    monkeypatch.setattr(linalg, "JFO_COUPLING_DROP_FRACTION", 0.0)
    full, schur = Factorisation(), Factorisation()
    full.factorise(jac)
    schur.factorise_jfo(parts)
    assert schur.schur["parts"] is parts
    s = schur.schur
    cav = s["cav"]
    assert 0 < cav.sum() < n  # both pivots in use
    assert s["c0_mask_col"].sum() > 0
    if rough:  # the dense rows: cavitated (c1) and full film (fg) with asperity slope
        assert s["c1"].size > 0 and s["fg"].size > 0
    rhs = np.column_stack([r, rng.standard_normal((r.size, 3))])
    got_columns = schur.solve(rhs)
    for k in range(rhs.shape[1]):
        expected, got = full.solve(rhs[:, k]), schur.solve(rhs[:, k])
        scale = np.abs(expected[:n]).max(), np.abs(expected[n : 2 * n]).max(), abs(expected[-1])
        parts_of = (slice(0, n), slice(n, 2 * n), slice(2 * n, None))
        for part, sc in zip(parts_of, scale, strict=True):
            assert np.max(np.abs(got[part] - expected[part])) <= 1e-10 * sc
            assert np.max(np.abs(got_columns[part, k] - expected[part])) <= 1e-10 * sc


@pytest.mark.parametrize("rough", [False, True])
def test_jfo_chord_row_update_equals_the_updated_jacobian(
    smooth_contact, rough_contact, knee, rough
):
    """The chord correction with fresh complementarity rows (Woodbury on the Schur factors)
    is the solve with the factored Jacobian whose rows of the changed nodes are replaced by
    the current ones (the factored Jacobian: the exact one less the dropped asperity
    couplings, :data:`~kneetribo.solvers.ehl.linalg.JFO_COUPLING_DROP_FRACTION`)."""
    contact = rough_contact if rough else smooth_contact
    disc = discretise(
        contact,
        SolverSettings(grid="core", nodes=61, cavitation="jfo"),
        knee.load_per_length_N_per_m,
        0.05,
    )
    n = disc.n
    rng = np.random.default_rng(5)
    cond = Conditions(1.0, math.pi / 2, 3.0, 0.1 * rng.random(n))
    z = contact_guess(disc, math.pi / 2, 1.0)
    z[:n] += 0.05 * rng.standard_normal(n)
    z[n : 2 * n] = 1.0 - 0.5 * rng.random(n)
    _, fields = disc.residual(z, cond)
    jac = disc.jacobian(fields, cond)
    factors = Factorisation()
    factors.factorise_jfo(disc.jfo_jacobian(fields, cond))
    # a few nodes across the Fischer–Burmeister corner: full film where they were cavitated
    z2 = z.copy()
    pressurised = np.flatnonzero(fields["p"] > 0.05)
    moved = pressurised[:: max(1, pressurised.size // 3)][:3]
    z2[n + moved] = 1.0
    r2, fields2 = disc.residual(z2, cond)
    a_new, d_new = disc.complementarity_pivots(fields2)
    idx = np.arange(n)
    change = np.abs(a_new - jac[n + idx, idx]) + np.abs(d_new - jac[n + idx, n + idx])
    changed = np.flatnonzero(change > JFO_ROW_UPDATE_CHANGE)
    assert 0 < changed.size <= JFO_ROW_UPDATE_MAX
    updated = factors.schur["parts"].full()
    updated[n + changed] = disc.jacobian(fields2, cond)[n + changed]
    expected = np.linalg.solve(updated, r2)
    got = solve_with_fresh_complementarity(disc, factors, r2, fields2)
    assert np.max(np.abs(got - expected)) <= 1e-9 * np.max(np.abs(expected))


def test_jfo_chord_with_dropped_asperity_couplings_converges_to_the_same_state(
    rough_contact, knee, monkeypatch
):
    """Dropping the negligible asperity couplings from the factored matrix
    (:data:`~kneetribo.solvers.ehl.linalg.JFO_COUPLING_DROP_FRACTION`) changes the chord
    iteration, not what it converges to: from the same perturbed rough steady state both
    converge, to the same state within the Newton tolerance, with no more iterations."""
    disc = discretise(
        rough_contact,
        SolverSettings(grid="core", nodes=101, cavitation="jfo"),
        knee.load_per_length_N_per_m,
        0.02,
    )
    n = disc.n
    cond = Conditions(1.0, math.pi / 2)
    z, rep = solve_steady_state(disc, hertz_guess(disc, math.pi / 2, 1.0), cond)
    assert rep.converged
    rng = np.random.default_rng(7)
    z0 = z.copy()
    z0[:n] *= 1.0 + 1e-3 * rng.standard_normal(n)
    tol = 1e-9
    results = {}
    for fraction in (0.0, JFO_COUPLING_DROP_FRACTION):
        monkeypatch.setattr(linalg, "JFO_COUPLING_DROP_FRACTION", fraction)
        factors = Factorisation()
        factors.factorise_jfo(disc.jfo_jacobian(disc.residual(z0, cond)[1], cond))
        if fraction > 0.0:  # couplings were dropped: the test exercises the drop
            assert factors.schur["parts"].asperity_slope.tolist() != (
                disc.jfo_jacobian(disc.residual(z0, cond)[1], cond).asperity_slope.tolist()
            )
        results[fraction] = newton_chord(disc, z0, cond, factors, 30, tol)
    (z_exact, rep_exact), (z_drop, rep_drop) = results.values()
    assert rep_exact.converged and rep_drop.converged
    assert rep_drop.iterations <= rep_exact.iterations + 1
    assert disc.correction_norm(z_drop - z_exact, z_exact) <= 100 * tol
