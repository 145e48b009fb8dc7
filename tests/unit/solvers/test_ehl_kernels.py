"""The compiled kernels of the JFO chord iteration against the NumPy code they replace.

:mod:`kneetribo.solvers.ehl.kernels` does the arithmetic of
:meth:`LineContactDiscretisation.residual`, :meth:`Factorisation._solve_jfo`,
:func:`solve_with_fresh_complementarity` and the chord update in compiled loops; the
NumPy code (``SolverSettings(kernels="numpy")``) is the reference. Piece by piece on
states and factorisations of a real run, then whole runs.
"""

from __future__ import annotations

import builtins
import dataclasses

import numpy as np
import pytest

pytest.importorskip("numba")

from kneetribo.parameters import asperity_set  # noqa: E402
from kneetribo.solvers.ehl import kernels, linalg, newton  # noqa: E402
from kneetribo.solvers.ehl.contact import Conditions, LineContact, SolverSettings, TimeSettings
from kneetribo.solvers.ehl.discretisation import (
    CORRECTION_NORM_FLOOR,
    LineContactDiscretisation,
    discretise,
)
from kneetribo.solvers.ehl.linalg import Factorisation, kernel_module, resolve_kernels
from kneetribo.solvers.ehl.newton import (
    FILM_THINNING_LIMIT,
    damped_update,
)
from kneetribo.solvers.ehl.start import hertz_guess
from kneetribo.solvers.ehl.transient import RunStatus, TransientStepper

LIMITS = (FILM_THINNING_LIMIT, CORRECTION_NORM_FLOOR)


def _run(gait_args, kernels: str, nodes: int = 101):
    stepper = TransientStepper(
        *gait_args,
        settings=SolverSettings(nodes=nodes, kernels=kernels),
        time_settings=TimeSettings(min_steps=100),
    )
    assert stepper.run() == RunStatus.COMPLETED
    return stepper


@pytest.fixture(scope="module")
def numpy_run_calls(gait_args):
    """Every 4th Woodbury chord solve of a NumPy run: its discretisation, the factors'
    state, the residual and fields, and the NumPy correction."""
    calls = []
    original = newton.solve_with_fresh_complementarity

    def spy(disc, factors, r, fields):
        dz = original(disc, factors, r, fields)
        if len(calls) < 400:
            schur = {k: v for k, v in factors.schur.items() if not k.startswith("update_")}
            calls.append((disc, schur, factors.lu, factors.row_scale, r.copy(), fields, dz))
        return dz

    newton.solve_with_fresh_complementarity = spy
    try:
        stepper = _run(gait_args, "numpy")
    finally:
        newton.solve_with_fresh_complementarity = original
    return stepper, calls[::4]


@pytest.fixture(scope="module")
def factorised_parts(gait_args):
    """Every 8th Jacobian a NumPy run factored (its parts, and ``exact``)."""
    seen = []
    original = Factorisation.factorise_jfo

    def spy(self, parts, exact=False):
        seen.append((parts, exact))
        return original(self, parts, exact)

    Factorisation.factorise_jfo = spy
    try:
        _run(gait_args, "numpy")
    finally:
        Factorisation.factorise_jfo = original
    return seen[::8]


def _compiled_twin(disc):
    """A discretisation equal to ``disc`` but for its kernels (the compiled ones)."""
    twin = LineContactDiscretisation(
        disc.contact, dataclasses.replace(disc.settings, kernels="numba"), disc.scales
    )
    assert twin.kernels is kernels and disc.kernels is None
    np.testing.assert_array_equal(twin.kernel, disc.kernel)
    return twin


def _factors(schur, lu, row_scale, kernels):
    factors = Factorisation(kernels)
    factors.schur, factors.lu, factors.row_scale = dict(schur), lu, row_scale
    return factors


@pytest.mark.parametrize("grid", ["core", "uniform", "graded"])
@pytest.mark.parametrize("rough", [False, True])
@pytest.mark.parametrize("entrainment", [0.7, -0.7, 0.0])
def test_residual_fields_and_jacobian_match_numpy(rough, grid, entrainment):
    contact = LineContact(
        0.1102, 1.669e9, 0.1, 1.95e-6 if rough else 0.0, asperity_set("calibrated-marian2023")
    )
    settings = SolverSettings(nodes=61, grid=grid, kernels="numpy")
    disc = discretise(contact, settings, 35.3e3, 0.05)
    twin = _compiled_twin(disc)
    rng = np.random.default_rng(3)
    pressure = hertz_guess(disc, 1.2, 1.0)[: disc.n] * (1 + 0.1 * rng.standard_normal(disc.n))
    content = rng.uniform(0.3, 1.0, disc.n)
    # the separation: a thinnest film of one roughness (rough: asperity contact in the
    # middle, none far out) or of 2 film units (smooth)
    thinnest = float(disc.film(disc.state(pressure, 0.0, content)).min())
    z = disc.state(pressure, (disc.sigma if rough else 2.0) - thinnest, content)
    for history in (0.0, rng.standard_normal(disc.n)):
        cond = Conditions(entrainment, 1.3, rate_coefficient=2.5, rate_history=history)
        r_np, f_np = disc.residual(z, cond)
        r_nb, f_nb = twin.residual(z, cond)
        flow = np.max(np.abs(f_np["flux"]))  # the balances are differences of fluxes
        np.testing.assert_allclose(
            r_nb[1 : disc.n - 1], r_np[1 : disc.n - 1], rtol=0, atol=1e-13 * flow
        )
        np.testing.assert_allclose(r_nb, r_np, rtol=1e-12, atol=1e-13 * flow)
        assert f_nb.keys() == f_np.keys()
        for name in f_np:
            scale = max(np.max(np.abs(f_np[name])), 1e-300)
            np.testing.assert_allclose(
                f_nb[name], f_np[name], rtol=0, atol=1e-13 * scale, err_msg=name
            )
        if rough:  # the asperity table is used, beyond its range too (thick films: 0)
            assert np.any(f_np["pa"] > 0) and np.any(f_np["pa"] == 0)
        j_np = disc.jfo_jacobian(f_np, cond)
        j_nb = twin.jfo_jacobian(f_nb, cond)
        assert j_nb.theta.keys() == j_np.theta.keys()
        full = j_np.full()
        np.testing.assert_allclose(j_nb.full(), full, rtol=0, atol=1e-12 * np.max(np.abs(full)))


def test_schur_solve_matches_numpy(numpy_run_calls):
    _, calls = numpy_run_calls
    assert any(s["c1"].size for _, s, *_ in calls) and any(s["fg"].size for _, s, *_ in calls)
    for _disc, schur, lu, row_scale, r, _fields, _dz in calls:
        x_np = _factors(schur, lu, row_scale, None).solve(r)
        x_nb = _factors(schur, lu, row_scale, kernels).solve(r)
        np.testing.assert_allclose(x_nb, x_np, rtol=0, atol=1e-11 * np.max(np.abs(x_np)))


def test_schur_factorisation_matches_numpy(factorised_parts):
    rng = np.random.default_rng(7)
    assert any(exact for _, exact in factorised_parts)  # the steady start's full Newton
    dense_blocks = 0
    for parts, exact in factorised_parts:
        numpy_factors, compiled = Factorisation(), Factorisation(kernels)
        numpy_factors.factorise_jfo(parts, exact)
        compiled.factorise_jfo(parts, exact)
        a, b = numpy_factors.schur, compiled.schur
        assert a.keys() == b.keys()
        for name in ("cav", "c1", "fg", "order"):
            np.testing.assert_array_equal(b[name], a[name], err_msg=name)
        np.testing.assert_array_equal(b["parts"].asperity_slope, a["parts"].asperity_slope)
        dense_blocks += a["c1"].size > 0
        np.testing.assert_allclose(compiled.row_scale, numpy_factors.row_scale, rtol=1e-13)
        lu_a, lu_b = numpy_factors.lu[0], compiled.lu[0]
        np.testing.assert_array_equal(compiled.lu[1], numpy_factors.lu[1])
        np.testing.assert_allclose(lu_b, lu_a, rtol=0, atol=1e-12 * np.max(np.abs(lu_a)))
        rhs = rng.standard_normal((parts.top.shape[0] * 2 - 1, 3))  # several: LAPACK's
        x = numpy_factors.solve(rhs)
        np.testing.assert_allclose(compiled.solve(rhs), x, rtol=0, atol=1e-10 * np.abs(x).max())
    assert dense_blocks > 0


def test_woodbury_row_update_matches_numpy(numpy_run_calls):
    _, calls = numpy_run_calls
    updated = 0
    for disc, schur, lu, row_scale, r, fields, dz in calls:
        twin = _compiled_twin(disc)
        factors = _factors(schur, lu, row_scale, kernels)
        dz_nb = newton.solve_with_fresh_complementarity(twin, factors, r, fields)
        np.testing.assert_allclose(dz_nb, dz, rtol=0, atol=1e-10 * np.max(np.abs(dz)))
        updated += "update_columns" in factors.schur  # rows were updated, not only solved
    assert updated >= 10


def test_chord_update_matches_numpy(numpy_run_calls):
    _, calls = numpy_run_calls
    rng = np.random.default_rng(5)
    damped = 0
    for disc, _schur, _lu, _row_scale, _r, fields, dz in calls[:40]:
        z = rng.standard_normal(disc.size)
        for scale in (1.0, 1e3):  # 1e3: the film limit damps the step
            z_np, size_np, damping_np = damped_update(disc, z, scale * dz, fields["h"])
            z_nb, size_nb, damping_nb = kernels.chord_update(
                z,
                scale * dz,
                fields["h"],
                disc.kernel,
                FILM_THINNING_LIMIT,
                CORRECTION_NORM_FLOOR,
            )
            assert damping_nb == pytest.approx(damping_np, rel=1e-12)
            assert size_nb == pytest.approx(size_np, rel=1e-12)
            np.testing.assert_allclose(z_nb, z_np, rtol=1e-12, atol=1e-14)
            damped += damping_np < 1.0
    assert damped > 0


def test_a_run_with_the_kernels_is_the_numpy_run_to_rounding(gait_args, numpy_run_calls):
    reference, _ = numpy_run_calls
    compiled = _run(gait_args, "numba")
    a, b = reference.solution(), compiled.solution()
    assert b.settings.kernels == "numba" and a.settings.kernels == "numpy"
    # the same steps, iterations and factorisations: the decisions of the step control
    # and of the chord iteration are not moved by rounding on this run
    np.testing.assert_allclose(b.time_s, a.time_s, rtol=1e-10)  # step sizes: rounding
    np.testing.assert_array_equal(b.newton_iterations, a.newton_iterations)
    np.testing.assert_array_equal(b.factorisations, a.factorisations)
    for name in ("fluid_pressure_Pa", "asperity_pressure_Pa", "film_thickness_m"):
        x, y = getattr(a.profiles, name), getattr(b.profiles, name)
        np.testing.assert_allclose(y, x, rtol=0, atol=1e-9 * np.max(np.abs(x)), err_msg=name)


def test_auto_resolves_to_what_is_installed(monkeypatch):
    assert resolve_kernels("auto") == "numba"
    assert resolve_kernels("numpy") == "numpy"
    monkeypatch.setattr(linalg.importlib.util, "find_spec", lambda name: None)
    assert resolve_kernels("auto") == "numpy"
    with pytest.raises(ValueError, match="kernels must be one of"):
        SolverSettings(kernels="fortran")


def test_numba_requested_but_missing_says_what_to_install(monkeypatch):
    real_import = builtins.__import__

    def no_kernels(name, globals=None, locals=None, fromlist=(), level=0):
        if name == "kneetribo.solvers.ehl" and fromlist and "kernels" in fromlist:
            raise ImportError("No module named 'numba'")
        return real_import(name, globals, locals, fromlist, level)

    monkeypatch.setattr(builtins, "__import__", no_kernels)
    with pytest.raises(ImportError, match=r"kneetribo\[fast\]"):
        kernel_module("numba")
    assert kernel_module("numpy") is None


def test_asperity_table_at_non_finite_films_matches_numpy():
    # a diverged Newton iterate: NaN stays NaN (the compiled lookup must not index the
    # table with it), films beyond the table carry no asperity pressure
    from kneetribo.physics import greenwood_tripp

    table = greenwood_tripp.f52_table()
    lam = np.array([1.0, np.nan, np.inf, -np.inf, 2.0, -1.0, 1e3])
    coefficients = np.vstack([table.c0, table.c1, table.c2, table.c3, table.c2_twice])
    args = (coefficients, table.lam0, table.step, float(table.log_f[0]), float(table.dlog_f[0]))
    value, slope = kernels.f52_with_derivative(lam, *args)
    expected_value, expected_slope = greenwood_tripp.f52_with_derivative(lam)
    np.testing.assert_allclose(value, expected_value, rtol=1e-13)
    np.testing.assert_allclose(slope, expected_slope, rtol=1e-13)
    assert np.isnan(value[1]) and value[2] == 0.0 and value[-1] == 0.0


def test_woodbury_update_from_non_finite_solves_is_non_finite_not_an_error(numpy_run_calls):
    # a singular factorisation gives non-finite update columns: the correction is then
    # non-finite (the chord iteration rejects it and the step is retried), as with NumPy
    _, calls = numpy_run_calls
    disc, schur, _lu, _row_scale, r, fields, _dz = calls[0]
    n = disc.n
    fb_p, fb_b = disc._complementarity_slopes(fields)
    parts = schur["parts"]
    columns = np.full((disc.size, n), np.nan)
    changed = np.arange(3, dtype=np.intp)
    dz = kernels.woodbury_correction(
        np.ones(disc.size), changed, columns, fb_p, fb_b, fields["dpa"], disc.kernel,
        parts.pivot_q, parts.pivot_theta, parts.asperity_slope,
    )  # fmt: skip
    assert dz.shape == (disc.size,) and not np.isfinite(dz).any()


def test_kernels_divide_by_zero_as_numpy_does():
    # a zero row of the Schur complement: its row scale is inf (then a singular LU and a
    # shorter step), as in the NumPy code, not a ZeroDivisionError from compiled code
    n = 3
    schur = np.eye(n + 1)
    schur[1] = 0.0
    scaled, row_scale, *_ = kernels.schur_finish(
        schur, np.zeros((n + 1, n + 1)), np.zeros((5, n)), np.eye(n),
        np.empty(0, dtype=np.intp), np.empty((0, n + 1), order="F"),
        np.empty(0, dtype=np.intp), np.ones(n), np.zeros(n), np.ones(n),
    )  # fmt: skip
    with np.errstate(divide="ignore"):
        expected = 1.0 / np.max(np.abs(schur), axis=1)
    np.testing.assert_array_equal(row_scale, expected)
    assert np.isinf(row_scale[1]) and np.isfinite(row_scale[[0, 2, 3]]).all()
