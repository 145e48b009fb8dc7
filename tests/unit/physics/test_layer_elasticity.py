"""Bonded elastic layer on a rigid base: kernel, limits (half-space, thin layer), dry contact."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import integrate, special

from kneetribo.physics import layer_elasticity
from kneetribo.physics.dry_line_contact import contact_half_width, dry_line_contact
from kneetribo.physics.elasticity import (
    line_contact_influence_coefficients,
    line_contact_influence_matrix,
    nonuniform_influence_matrix,
)
from kneetribo.physics.layer_elasticity import (
    bonded_layer_compliance,
    bonded_layer_compliance_minus_one,
    bonded_layer_influence_coefficients,
    bonded_layer_influence_matrix,
    bonded_layer_nonuniform_influence_matrix,
    counterface_compliance_share,
    thin_layer_coefficients,
)


def _hertz(x):
    return np.sqrt(np.clip(1.0 - x**2, 0.0, None))


# ---------------------------------------------------------------------------- compliance K(s)


@pytest.mark.parametrize("nu", [0.0, 0.3, 0.46, 0.5])
def test_compliance_limits_and_stable_forms(nu):
    s = np.array([1e-6, 1e-3, 0.01, 0.3, 1.0, 3.0, 14.9, 15.1, 40.0, 400.0])
    k = bonded_layer_compliance(s, nu)
    kappa = 3.0 - 4.0 * nu
    naive = (2 * kappa * np.sinh(2 * s[:7]) - 4 * s[:7]) / (
        2 * kappa * np.cosh(2 * s[:7]) + 1 + kappa**2 + 4 * s[:7] ** 2
    )
    # the naive formula is fine where it does not cancel (s >= 0.3) or overflow
    np.testing.assert_allclose(k[3:7], naive[3:], rtol=1e-13)
    np.testing.assert_allclose(bonded_layer_compliance_minus_one(s, nu), k - 1.0, atol=2e-16)
    a1, a3 = thin_layer_coefficients(nu)
    np.testing.assert_allclose(k[:3], a1 * s[:3] + a3 * s[:3] ** 3, rtol=3e-4, atol=1e-20)
    assert k[-1] == 1.0
    assert np.all(np.diff(k[:-1]) > 0)


def _navier_fields(z, c, xi, g, lam):
    """``U, W, σ_zz, σ_xz`` of the plane-strain Navier solution with free constants ``c``.

    ``u_x = U(z) sin ξx``, ``u_z = W(z) cos ξx``, ``U, W`` in ``e^{±ξz}`` and ``z e^{±ξz}``; the
    Navier equations fix four of the eight constants (solved symbolically); linear in ``c``.
    """
    c0, c1, c2, c3 = c
    ep, em = math.exp(xi * z), math.exp(-xi * z)
    c4 = (-(g + lam) * c0 * xi + (3 * g + lam) * c1) / ((g + lam) * xi)
    c6 = ((g + lam) * c2 * xi + (3 * g + lam) * c3) / ((g + lam) * xi)
    u = (c0 + c1 * z) * ep + (c2 + c3 * z) * em
    w = (c4 - c1 * z) * ep + (c6 + c3 * z) * em
    du = (c1 + xi * (c0 + c1 * z)) * ep + (c3 - xi * (c2 + c3 * z)) * em
    dw = (-c1 + xi * (c4 - c1 * z)) * ep + (c3 - xi * (c6 + c3 * z)) * em
    szz = lam * (xi * u + dw) + 2 * g * dw
    sxz = g * (du - xi * w)
    return u, w, szz, sxz


@pytest.mark.parametrize(("nu", "s"), [(0.3, 0.7), (0.46, 0.3), (0.1, 6.0), (0.46, 0.0167)])
def test_compliance_matches_navier_solution(nu, s):
    # K from solving the four boundary conditions numerically, independent of the closed
    # form: z into the layer, σ_zz = -p and σ_xz = 0 at z = 0, u = 0 at z = t
    g, xi, t = 1.0, 1.0, s
    lam = 2 * g * nu / (1 - 2 * nu)
    columns = []
    for c in np.eye(4):
        _, _, szz0, sxz0 = _navier_fields(0.0, c, xi, g, lam)
        ut, wt, _, _ = _navier_fields(t, c, xi, g, lam)
        columns.append([szz0, sxz0, ut, wt])
    coeffs = np.linalg.solve(np.array(columns).T, np.array([-1.0, 0.0, 0.0, 0.0]))
    w0 = _navier_fields(0.0, coeffs, xi, g, lam)[1]
    e = 2 * g * (1 + nu)
    assert w0 / (2 * (1 - nu**2) / (e * xi)) == pytest.approx(
        bonded_layer_compliance(s, nu), rel=1e-9
    )


# ---------------------------------------------------------------------- discrete coefficients


def _reference_coefficient(m, dx, tau, nu):
    """``(1/π) ∫_0^∞ K(kτ)/k · (2/k) sin(k dX/2) cos(k m dX) dk`` by adaptive quadrature.

    A different route from the module's (no split into log kernel and remainder): the
    integrand is integrable at 0 because K(s) ~ a1 s; beyond ``A = 60/τ`` K = 1 to 1e-50 and
    the tail is ``∫_A^∞ sin(ck)/k² dk = sin(cA)/A - c Ci(cA)`` (c > 0) in closed form.
    """
    cut = 60.0 / tau

    def f(k):
        return (
            bonded_layer_compliance(k * tau, nu)
            * 2
            * math.sin(0.5 * k * dx)
            * math.cos(k * m * dx)
            / k**2
        )

    edges = np.linspace(0.0, cut, 121)
    head = sum(
        integrate.quad(f, a, b, epsabs=1e-16, epsrel=1e-13, limit=200)[0]
        for a, b in zip(edges[:-1], edges[1:], strict=True)
    )
    tail = 0.0
    # sin(k dX/2) cos(k m dX) = [sin(c1 k) + sin(c2 k)]/2
    for c in (0.5 * dx + m * dx, 0.5 * dx - m * dx):
        if c != 0.0:
            ci = special.sici(abs(c) * cut)[1]
            tail += np.sign(c) * (math.sin(abs(c) * cut) / cut - abs(c) * ci)
    return (head + tail) / math.pi


@pytest.mark.parametrize(
    ("tau", "dx", "nu"), [(0.7, 0.05, 0.3), (0.05, 0.01, 0.46), (5.0, 0.04, 0.5)]
)
def test_coefficients_against_direct_quadrature(tau, dx, nu):
    coeffs = bonded_layer_influence_coefficients(200, dx, tau, nu)
    for m in (0, 1, 10, 150):
        assert coeffs[m] == pytest.approx(
            _reference_coefficient(m, dx, tau, nu), abs=1e-13 * coeffs[0]
        )


@pytest.mark.parametrize("nu", [0.0, 0.3, 0.46, 0.5])
def test_kernel_decays_to_zero_before_its_cut(nu):
    # coefficients beyond |X| = 50 τ are set to zero: the last kept one is already ~1e-14
    tau, dx = 0.05, 0.01
    reach = round(50 * tau / dx)
    coeffs = bonded_layer_influence_coefficients(reach + 10, dx, tau, nu)
    assert abs(coeffs[reach - 1]) < 1e-13 * coeffs[0]
    assert np.all(coeffs[reach + 1 :] == 0.0)


def test_matrix_is_symmetric_toeplitz_linear_and_cached():
    n, dx = 121, 0.05
    k = bonded_layer_influence_matrix(n, dx, 2.5, 0.46)
    np.testing.assert_array_equal(k, k.T)
    np.testing.assert_array_equal(np.diag(k, 7), np.full(n - 7, k[0, 7]))
    rng = np.random.default_rng(3)
    p1, p2 = rng.random(n), rng.random(n)
    np.testing.assert_allclose(k @ (2.0 * p1 - 3.0 * p2), 2.0 * (k @ p1) - 3.0 * (k @ p2))
    # positive definite: the layer stores positive elastic energy for any pressure
    assert np.linalg.eigvalsh(k).min() > 0
    first = bonded_layer_influence_coefficients(n, dx, 2.5, 0.46)
    first[0] = -1.0  # a copy: the cache is not modified
    assert bonded_layer_influence_coefficients(n, dx, 2.5, 0.46)[0] == k[0, 0]


def test_counterface_share_superposes_the_half_space():
    n, dx = 81, 0.05
    share = counterface_compliance_share(240e9, 0.29, 660e6, 0.46)
    assert share == pytest.approx(0.0031846, abs=1e-7)
    mixed = bonded_layer_influence_matrix(n, dx, 3.0, 0.46, half_space_share=share)
    expected = share * line_contact_influence_matrix(n, dx) + (
        1 - share
    ) * bonded_layer_influence_matrix(n, dx, 3.0, 0.46)
    np.testing.assert_allclose(mixed, expected, rtol=1e-14, atol=1e-16)


@pytest.mark.parametrize(
    "kwargs",
    [
        {"nodes": 0},
        {"spacing": 0.0},
        {"spacing": math.nan},
        {"thickness_over_half_width": 0.0},
        {"thickness_over_half_width": math.inf},
        {"poisson_ratio": 0.51},
        {"half_space_share": 1.5},
    ],
)
def test_bad_arguments_are_refused(kwargs):
    args = {"nodes": 11, "spacing": 0.1, "thickness_over_half_width": 1.0, "poisson_ratio": 0.3}
    args.update(kwargs)
    with pytest.raises(ValueError):
        bonded_layer_influence_coefficients(**args)


# --------------------------------------------------------------------------------- the limits


@pytest.mark.parametrize("nu", [0.3, 0.46])
def test_thick_layer_tends_to_the_half_space(nu):
    # δ(x) - δ(0) under the Hertz pressure on [-3, 3]: measured max relative differences over
    # the domain 2.7e-2 / 2.8e-4 / 2.8e-6 (ν = 0.3) and 3.5e-2 / 3.7e-4 / 3.7e-6 (ν = 0.46)
    # for t/a = 10 / 100 / 1000: the layer effect falls as (a/t)²
    x = np.linspace(-3.0, 3.0, 301)
    dx = x[1] - x[0]
    p = _hertz(x)
    half = line_contact_influence_matrix(x.size, dx) @ p
    half -= half[150]
    errors = []
    for tau in (100.0, 1000.0):
        layer = bonded_layer_influence_matrix(x.size, dx, tau, nu) @ p
        layer -= layer[150]
        errors.append(np.max(np.abs(layer - half)) / np.max(np.abs(half)))
    assert errors[0] < 1e-3
    assert errors[1] < 1e-5
    assert errors[0] / errors[1] == pytest.approx(100.0, rel=0.05)


@pytest.mark.parametrize(
    ("nu", "tau", "winkler_limit", "two_term_limit"),
    [
        # measured on |X| <= 0.5 (N = 401 on [-1.5, 1.5]): 1.3e-3 / 1.9e-4 and 3.0e-4 / 1.4e-5
        (0.3, 0.1, 2e-3, 3e-4),
        (0.3, 0.05, 5e-4, 3e-5),
        # UHMWPE: 5.2e-2 / 6.5e-3, 1.2e-2 / 6.5e-4, 1.8e-3 / 1e-5: the Winkler law needs
        # t/a <~ 0.04 for 1 %, the next term (-a3 τ³ P'') takes over near ν = 1/2
        (0.46, 0.1, 6e-2, 8e-3),
        (0.46, 0.05, 1.5e-2, 1e-3),
        (0.46, 0.02, 2.5e-3, 5e-5),
    ],
)
def test_thin_layer_tends_to_the_winkler_law(nu, tau, winkler_limit, two_term_limit):
    # D = a1 τ P (δ = p t (1+ν)(1-2ν)/((1-ν)E)) and with the next term D = a1 τ P - a3 τ³ P''
    x = np.linspace(-1.5, 1.5, 401)
    p = _hertz(x)
    d = bonded_layer_influence_matrix(x.size, x[1] - x[0], tau, nu) @ p
    a1, a3 = thin_layer_coefficients(nu)
    inner = np.abs(x) <= 0.5
    winkler = a1 * tau * p[inner]
    p2 = -((1.0 - x[inner] ** 2) ** -1.5)
    two_term = winkler - a3 * tau**3 * p2
    scale = np.max(winkler)
    assert np.max(np.abs(d[inner] - winkler)) / scale < winkler_limit
    assert np.max(np.abs(d[inner] - two_term)) / scale < two_term_limit


def test_convergence_with_grid_refinement():
    # Hertz pressure on a t/a = 1 layer, N = 101..801 on [-2, 2] against N = 3201: the cell
    # discretisation converges like the half-space one (the edge of the sqrt gives ~1.5)
    def deformation(n):
        x = np.linspace(-2.0, 2.0, n)
        return x, bonded_layer_influence_matrix(n, x[1] - x[0], 1.0, 0.46) @ _hertz(x)

    x_ref, d_ref = deformation(3201)
    errors = []
    for n in (101, 201, 401, 801):
        x, d = deformation(n)
        step = (3201 - 1) // (n - 1)
        inner = np.abs(x) <= 0.5
        errors.append(np.max(np.abs(d - d_ref[::step])[inner]))
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert errors[-1] < 2e-5
    assert np.all(orders > 1.3), orders


# -------------------------------------------------------------------------------- dry contact


def _dry(matrix_fn, n=401, half_domain=1.6):
    x = np.linspace(-half_domain, half_domain, n)
    p, h0 = dry_line_contact(matrix_fn(n, x[1] - x[0]), x)
    return x, p, h0


def test_dry_contact_on_half_space_is_hertz():
    x, p, _ = _dry(line_contact_influence_matrix)
    assert p.max() == pytest.approx(1.0, abs=2e-3)
    assert contact_half_width(x, p) == pytest.approx(1.0, abs=x[1] - x[0])
    np.testing.assert_allclose(p, _hertz(x), atol=0.03)
    assert (x[1] - x[0]) * p.sum() == pytest.approx(0.5 * math.pi, rel=1e-12)


@pytest.mark.parametrize("nu", [0.3, 0.46])
def test_dry_contact_tends_to_hertz_for_thick_layers_and_stiffens_for_thin(nu):
    # measured (N = 801 on [-1.6, 1.6], ν = 0.46): P0/p_H = 1.0000 1.0046 1.0275 1.0652 1.1530
    # 1.2756 1.6200, b/a = 1.002 0.998 0.974 0.942 0.878 0.806 0.666 for t/a = 100 10 4 2.5
    # 1.5 1 0.5
    peaks, widths = [], []
    for tau in (100.0, 4.0, 1.5, 0.5):
        x, p, _ = _dry(lambda n, dx, tau=tau: bonded_layer_influence_matrix(n, dx, tau, nu))
        peaks.append(p.max())
        widths.append(contact_half_width(x, p))
    assert peaks[0] == pytest.approx(1.0, abs=2e-3)
    assert widths[0] == pytest.approx(1.0, abs=0.01)
    assert np.all(np.diff(peaks) > 0) and np.all(np.diff(widths) < 0)
    assert peaks[-1] > 1.4 and widths[-1] < 0.75


@pytest.mark.parametrize(
    ("tau", "rel_peak", "rel_width"), [(0.05, 3e-3, 0.025), (0.02, 1e-3, 0.012)]
)
def test_dry_contact_on_thin_compressible_layer_is_winkler(tau, rel_peak, rel_width):
    # Winkler foundation D = a1 τ P under the parabola: P = (b² - X²)/(2 a1 τ),
    # b = (3π a1 τ / 4)^(1/3). Measured (ν = 0.3, dX = 0.001): P0 3.2346 vs 3.2397 (0.16 %),
    # b 0.3575 vs 0.3636 at τ = 0.05; 4.3951 vs 4.3970, 0.2655 vs 0.2679 at τ = 0.02
    a1, _ = thin_layer_coefficients(0.3)
    b = (0.75 * math.pi * a1 * tau) ** (1.0 / 3.0)
    x, p, h0 = _dry(
        lambda n, dx: bonded_layer_influence_matrix(n, dx, tau, 0.3), n=1201, half_domain=0.6
    )
    assert p.max() == pytest.approx(b**2 / (2 * a1 * tau), rel=rel_peak)
    assert contact_half_width(x, p) == pytest.approx(b, rel=rel_width)
    # absolute datum: the rigid approach of the parabola is b²/2 on a Winkler foundation
    assert -h0 == pytest.approx(0.5 * b**2, rel=2 * rel_width)


def test_dry_contact_on_thin_incompressible_layer_approaches_the_thin_layer_solution():
    # ν = 1/2: D = -(2/3) τ³ P'' gives P = (b² - X²)²/(16 τ³), b⁵ = 7.5 π τ³. The correction
    # is O(τ/b): measured peak ratios 1.144, 1.087, 1.043 for τ = 0.1, 0.05, 0.02
    ratios = []
    for tau in (0.05, 0.02):
        b = (7.5 * math.pi * tau**3) ** 0.2
        x, p, _ = _dry(
            lambda n, dx, tau=tau: bonded_layer_influence_matrix(n, dx, tau, 0.5),
            n=1201,
            half_domain=0.6,
        )
        ratios.append(p.max() / (b**4 / (16 * tau**3)))
    assert 1.0 < ratios[1] < ratios[0] < 1.1
    assert ratios[1] < 1.05


# ------------------------------------------------------------ arbitrary grid (hat functions)


def _gaussian_deformation(x, sigma, tau, nu):
    """Exact ``D(X)`` of the layer under ``P = exp(-X²/σ²)``, a route without the log split.

    ``D = (1/π) ∫_0^∞ K(kτ)/k · √π σ e^{-k²σ²/4} cos kX dk`` (``K/k -> a1 τ`` at 0, no
    singularity): 20-point Gauss–Legendre panels of width 0.25 on ``[0, 14/σ]``; agrees with
    adaptive quadrature to 2e-16.
    """
    edges = np.arange(0.0, 14.0 / sigma + 0.25, 0.25)
    g, w = np.polynomial.legendre.leggauss(20)
    half = 0.5 * np.diff(edges)
    mid = 0.5 * (edges[1:] + edges[:-1])
    k = (mid[:, None] + half[:, None] * g).ravel()
    weights = (half[:, None] * w).ravel()
    spectrum = (
        bonded_layer_compliance(k * tau, nu)
        / k
        * math.sqrt(math.pi)
        * sigma
        * np.exp(-0.25 * (k * sigma) ** 2)
    )
    return np.cos(np.outer(np.asarray(x), k)) @ (weights * spectrum) / math.pi


def _geometric_grid(elements, ratio, start=-3.0, end=3.0):
    """Nodes on ``[start, end]`` whose spacing grows geometrically by ``ratio`` overall."""
    q = ratio ** (1.0 / (elements - 1))
    return start + (end - start) * (q ** np.arange(elements + 1) - 1.0) / (q**elements - 1.0)


def _bisect(x, times):
    for _ in range(times):
        finer = np.empty(2 * x.size - 1)
        finer[::2] = x
        finer[1::2] = 0.5 * (x[1:] + x[:-1])
        x = finer
    return x


def test_remainder_table_against_its_integral_and_the_uniform_cells():
    # the tabulated r(y) (quintic spline, step 0.02) against its wavenumber integral off the
    # table nodes (measured 1.4e-13), and the cell integrals of R = ln(τ)/π + r(|X|/τ) against
    # the uniform coefficients L_m - H_m, which use another regulariser (e^{-s}) and
    # integrate the cells in wavenumber (measured 6e-14 of L_0)
    nu, tau, dx = 0.46, 0.7, 0.05
    table = layer_elasticity._remainder_table(nu, 60.0)
    y = np.random.default_rng(1).uniform(0.0, 45.0, 400)
    direct = layer_elasticity._remainder_fourier(y, nu)
    assert np.max(np.abs(layer_elasticity._evaluate_table(table, y) - direct)) < 1e-12
    m = np.arange(60)
    g, w = np.polynomial.legendre.leggauss(10)
    points = m[:, None] * dx + 0.5 * dx * g[None, :]
    remainder = math.log(tau) / math.pi + layer_elasticity._evaluate_table(
        table, np.abs(points) / tau
    )
    cells = remainder @ (0.5 * dx * w)
    uniform = bonded_layer_influence_coefficients(60, dx, tau, nu)
    half_space = line_contact_influence_coefficients(60, dx)
    np.testing.assert_allclose(cells, uniform - half_space, rtol=0, atol=2e-13 * uniform[0])


@pytest.mark.parametrize(
    ("tau", "nu", "min_order", "finest"), [(1.0, 0.46, 1.95, 4e-5), (0.05, 0.3, 1.6, 4e-5)]
)
def test_on_a_uniform_grid_both_matrices_converge_to_the_exact_deformation(
    tau, nu, min_order, finest
):
    # Gaussian pressure (σ = 0.5) on [-3, 3], max error at 21 common nodes over max|D|.
    # Measured, hat functions: 2.0e-3 5.1e-4 1.3e-4 3.2e-5 (τ = 1, ν = 0.46), 1.6e-3 5.0e-4
    # 1.4e-4 3.6e-5 (τ = 0.05, ν = 0.3; orders 1.7 1.9 1.9: h/τ = 1.2 .. 0.15); cells:
    # 9.5e-4 .. 1.6e-5 (τ = 1); the two differ by 1.1e-3 .. 1.6e-5: O(h²), both converging
    sigma = 0.5
    reference = _gaussian_deformation(np.linspace(-3.0, 3.0, 21), sigma, tau, nu)
    scale = np.max(np.abs(reference))
    errors, differences = [], []
    for n in (101, 201, 401, 801):
        x = np.linspace(-3.0, 3.0, n)
        p = np.exp(-((x / sigma) ** 2))
        hats = bonded_layer_nonuniform_influence_matrix(x, tau, nu) @ p
        cells = bonded_layer_influence_matrix(n, x[1] - x[0], tau, nu) @ p
        step = (n - 1) // 20
        errors.append(np.max(np.abs(hats[::step] - reference)) / scale)
        differences.append(np.max(np.abs(hats - cells)) / scale)
        assert np.max(np.abs(cells[::step] - reference)) / scale < 0.6 * errors[-1] + 2e-4
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all(orders > min_order), orders
    assert errors[-1] < finest
    assert differences[-1] < 0.1 * differences[0]
    assert differences[-1] < 2.5e-5


@pytest.mark.parametrize(("tau", "nu"), [(1.0, 0.46), (3.0, 0.46), (0.2, 0.3)])
def test_second_order_on_a_strongly_non_uniform_grid(tau, nu):
    # geometric grid on [-3, 3], spacing 0.017 .. 0.52 (ratio 30), bisected 3 times; the
    # Gaussian pressure sits where the spacing changes. Measured errors 3.4e-2 9.5e-3 2.5e-3
    # 6.3e-4 (τ = 1), 2.0e-2 .. 3.7e-4 (τ = 3), 2.5e-2 8.8e-3 2.5e-3 6.6e-4 (τ = 0.2; the
    # coarse grid does not resolve t there: orders 1.5, 1.8, 1.9)
    sigma = 0.5
    coarse = _geometric_grid(40, 30.0)
    reference = _gaussian_deformation(coarse, sigma, tau, nu)
    scale = np.max(np.abs(reference))
    errors = []
    for level in range(4):
        x = _bisect(coarse, level)
        d = bonded_layer_nonuniform_influence_matrix(x, tau, nu) @ np.exp(-((x / sigma) ** 2))
        errors.append(np.max(np.abs(d[:: 2**level] - reference)) / scale)
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert orders[-1] > 1.9, orders
    assert np.all(orders > 1.4), orders
    assert errors[-1] < 7e-4


def test_thin_layer_on_a_coarse_non_uniform_grid_is_still_accurate():
    # τ = 0.05 on geometric grids with h up to 3.8 τ: the sub-panels of the remainder keep
    # the kernel integrals exact; the error (7.9e-3 5.7e-3 3.3e-3 1.6e-3 for 20 .. 160
    # elements) is below 1 % and falls, reaching second order only once h << τ
    sigma, tau, nu = 0.5, 0.05, 0.3
    coarse = _geometric_grid(20, 30.0)
    reference = _gaussian_deformation(coarse, sigma, tau, nu)
    errors = []
    for level in range(4):
        x = _bisect(coarse, level)
        d = bonded_layer_nonuniform_influence_matrix(x, tau, nu) @ np.exp(-((x / sigma) ** 2))
        errors.append(np.max(np.abs(d[:: 2**level] - reference)) / np.max(np.abs(reference)))
    assert np.all(np.diff(errors) < 0)
    assert errors[0] < 1e-2
    assert errors[-1] < 2e-3


@pytest.mark.parametrize("nu", [0.3, 0.46])
def test_non_uniform_thick_layer_tends_to_the_half_space(nu):
    # as the uniform test, on a geometric grid (spacing ratio 30, 301 nodes): measured
    # 2.8e-4 / 2.8e-6 (ν = 0.3) and 3.7e-4 / 3.7e-6 (ν = 0.46) for t/a = 100 / 1000
    x = _geometric_grid(300, 30.0)
    p = _hertz(x)
    centre = int(np.argmin(np.abs(x)))
    half = nonuniform_influence_matrix(x) @ p
    half -= half[centre]
    errors = []
    for tau in (100.0, 1000.0):
        layer = bonded_layer_nonuniform_influence_matrix(x, tau, nu) @ p
        layer -= layer[centre]
        errors.append(np.max(np.abs(layer - half)) / np.max(np.abs(half)))
    assert errors[0] < 1e-3
    assert errors[1] < 1e-5
    assert errors[0] / errors[1] == pytest.approx(100.0, rel=0.05)


@pytest.mark.parametrize(
    ("elements", "ratio", "limit"),
    # measured 2.8e-4 (h/τ = 0.04 .. 0.38), 2.8e-4 (uniform, h/τ = 0.15), 3.9e-4 (h/τ up to 3.8)
    [(400, 10.0, 1e-3), (400, 1.0, 1e-3), (40, 10.0, 1e-3)],
)
def test_non_uniform_thin_layer_is_winkler(elements, ratio, limit):
    # τ = 0.05, ν = 0.3, Hertz pressure on [-1.5, 1.5], |X| <= 0.5: D = a1 τ P, i.e.
    # δ = p t (1+ν)(1-2ν)/((1-ν)E), within 0.1 % (the brief's bound is 1 %)
    tau, nu = 0.05, 0.3
    if ratio == 1.0:
        x = np.linspace(-1.5, 1.5, elements + 1)
    else:
        x = _geometric_grid(elements, ratio, -1.5, 1.5)
    p = _hertz(x)
    d = bonded_layer_nonuniform_influence_matrix(x, tau, nu) @ p
    a1, _ = thin_layer_coefficients(nu)
    inner = np.abs(x) <= 0.5
    winkler = a1 * tau * p[inner]
    assert np.max(np.abs(d[inner] - winkler)) / np.max(winkler) < limit


def test_non_uniform_kernel_vanishes_beyond_its_cut():
    tau = 0.05
    x = _geometric_grid(200, 5.0)
    k = bonded_layer_nonuniform_influence_matrix(x, tau, 0.46)
    distance = np.abs(x[:, None] - x[None, :])
    h = np.max(np.diff(x))
    assert np.all(k[distance > 50 * tau + h] == 0.0)
    # G(X) is 8e-12 at |X| = 30 τ and falls like e^{-0.77 |X|/τ}; beyond 40 τ what is left
    # (measured 4e-12 of the diagonal) is the rounding of the half-space hat integrals
    # (~eps |X|²/h, the log part cancels the remainder there)
    near_cut = (distance > 40 * tau) & (distance <= 50 * tau + h)
    assert np.max(np.abs(k[near_cut])) < 2e-11 * np.max(np.abs(np.diag(k)))
    assert np.all(np.diag(k) > 0)


def test_non_uniform_counterface_share_superposes_the_half_space():
    x = _geometric_grid(80, 8.0)
    share = counterface_compliance_share(240e9, 0.29, 660e6, 0.46)
    mixed = bonded_layer_nonuniform_influence_matrix(x, 3.0, 0.46, counterface_share=share)
    expected = share * nonuniform_influence_matrix(x) + (
        1 - share
    ) * bonded_layer_nonuniform_influence_matrix(x, 3.0, 0.46)
    np.testing.assert_allclose(mixed, expected, rtol=1e-13, atol=1e-16)
    only_half_space = bonded_layer_nonuniform_influence_matrix(x, 3.0, 0.46, 1.0)
    np.testing.assert_array_equal(only_half_space, nonuniform_influence_matrix(x))


@pytest.mark.parametrize(
    "kwargs",
    [
        {"nodes_x": [0.0]},
        {"nodes_x": [0.0, 1.0, 1.0]},
        {"nodes_x": [0.0, math.nan, 1.0]},
        {"nodes_x": np.zeros((2, 2))},
        {"thickness_over_half_width": 0.0},
        {"thickness_over_half_width": math.inf},
        {"poisson_ratio": 0.51},
        {"counterface_share": -0.1},
    ],
)
def test_non_uniform_bad_arguments_are_refused(kwargs):
    args = {
        "nodes_x": np.linspace(-1.0, 1.0, 11),
        "thickness_over_half_width": 1.0,
        "poisson_ratio": 0.3,
    }
    args.update(kwargs)
    with pytest.raises(ValueError):
        bonded_layer_nonuniform_influence_matrix(**args)
