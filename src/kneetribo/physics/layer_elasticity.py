"""Elastic deformation of a layer bonded to a rigid base under a line-contact pressure.

The UHMWPE tibial insert is a layer of thickness ``t`` (6–10 mm) on a rigid metal tray, not a
half-space. This module gives the plane-strain influence matrix of such a layer for the same
cell discretisation, normalisation and matrix shape as
:func:`kneetribo.physics.elasticity.line_contact_influence_matrix`, so that it is a drop-in
replacement in the film equation ``H = H0 + X²/2 + K Q``.

Layer compliance in Fourier space
---------------------------------
A layer ``0 <= z <= t`` (``z`` into the layer) with a frictionless surface loaded by a
pressure ``p(x)`` and perfectly bonded to a rigid base (``u_x = u_z = 0`` at ``z = t``) has the
surface normal displacement, for ``p = p̂ cos(ξx)``, ``δ = δ̂ cos(ξx)`` with

    δ̂(ξ) = 2 (1 - ν²) / (E |ξ|) · K(|ξ| t) · p̂,

    K(s) = (2κ sinh 2s - 4s) / (2κ cosh 2s + 1 + κ² + 4s²),     κ = 3 - 4ν.

``K -> 1`` for ``s -> ∞`` (the half-space, ``δ̂ = 2(1-ν²) p̂ / (E|ξ|)``) and
``K(s) = a1 s + a3 s³ + ...`` for ``s -> 0`` with

    a1 = (1 - 2ν) / (2 (1 - ν)²),     a3 = ν (1 - 4ν) / (6 (ν - 1)³)  (= 2/3 at ν = 1/2),

that is, ``δ = p t (1+ν)(1-2ν) / ((1-ν) E)`` for a thin compressible layer (the layer
compressed in uniaxial strain, the oedometric modulus: a Winkler foundation), and
``δ = -(t³/(3G)) d²p/dx²`` for a thin incompressible one, where the Winkler stiffness
diverges (the thin-layer limits discussed by Johnson 1985, ch. 5, and Jaffar 1989). The
closed form above was derived here from the Navier equations in Fourier space
(``u_x = U(z) sin ξx``, ``u_z = W(z) cos ξx``, ``U, W`` combinations of ``e^{±ξz}`` and
``z e^{±ξz}``, four boundary conditions) and agrees with a numerical 4×4 solve of those
conditions to 15 digits (tests); it is the bonded-layer compliance of the plane problem
treated by Meijers (1968) and Gladwell (1980), whose texts were not available here to compare
their printed forms (``docs/layer_elasticity.md``).

Dimensionless form and discretisation
-------------------------------------
With the Hertz scales of :mod:`kneetribo.physics.elasticity` (``x = aX``, ``p = p_H P``,
``δ = (a²/R) D``, ``p_H = E' a/(4R)``, and ``E' = 2E/(1-ν²)`` of the elastic body) and
``τ = t/a``, the half-space operator ``D = -(1/π) ∫ P ln|X-S| dS`` has the transform
``D̂ = P̂/|k|`` and the layer's is ``D̂ = K(|k|τ) P̂/|k|``. Splitting the layer kernel into the
exact log kernel and a smooth remainder (with the regulariser ``e^{-kτ}``, using
``∫_0^∞ (cos kX - e^{-kτ}) dk/k = -ln(|X|/τ)``):

    G(X) = (1/π) ∫_0^∞ K(kτ) cos(kX) dk/k
         = -(1/π) ln|X| + (1/π) ln τ + (1/π) ∫_0^∞ [(K(kτ) - 1) cos kX + e^{-kτ}] dk/k.

The pressure is piecewise constant on cells of width ``dX`` around the nodes (as for the
half-space), so the coefficient ``L_m = ∫_cell G(m dX - S) dS`` is the exact half-space cell
integral ``H_m`` (:func:`~kneetribo.physics.elasticity.line_contact_influence_coefficients`)
plus a remainder whose cell integral is exact in wavenumber (``∫_cell cos k(X-S) dS =
dX sinc(k dX/2) cos kX``). With ``s = kτ``, ``η = dX/τ`` and ``y = m dX/τ``:

    L_m = H_m + (dX/π) ln τ + (τ/π) [ ∫_0^∞ q(s) cos(s y) ds + (η/2) ln(1 + y²) ],
    q(s) = η [ (K(s) - 1) sinc(sη/2) + e^{-s} ] / s,

where ``∫_0^∞ e^{-s} (1 - cos sy) ds/s = ln(1 + y²)/2`` took the part of the regulariser that
is not smooth at ``s = 0``. ``q`` is smooth, finite at 0 and decays like ``e^{-s}``: the
integral is done by Gauss–Legendre panels on ``[0, 40]`` that resolve ``cos(sy)``. The layer
kernel decays exponentially in ``X/τ`` (the poles of ``K(s)/s`` are off the real axis), so the
coefficients beyond ``|X| > 50 τ`` are below 1e-13 of the central one and are set to zero (the
bonded layer does not feel a load that far away; tested).

Datum
-----
Unlike the half-space (whose displacement is defined only up to a constant, ``const = 0`` in
:mod:`~kneetribo.physics.elasticity`), the layer's displacement is absolute: it is the
displacement of the surface towards the rigid base, and it vanishes far from the load. The
matrix here keeps that datum (no constant is added or removed). In the film equation
``H = H0 + X²/2 + K Q`` the datum of ``K`` only shifts ``H0`` (the separation, an unknown of
the Newton system): ``H``, ``P`` and the load balance are unchanged by it, and with this matrix
``H0`` becomes the physical approach of the bodies measured from the undeformed layer surface
(``-H0`` = the rigid-body interference of the femur with the undeformed insert). For
``τ -> ∞`` the layer coefficients differ from the half-space ones by ``(dX/π) ln τ + O(1/τ)``
per cell: the same matrix up to a constant, which is the half-space's undetermined constant.

Arbitrary grids
---------------
:func:`bonded_layer_nonuniform_influence_matrix` is the same layer on any increasing grid with
the piecewise-linear (hat-function) pressure and nodal collocation of
:func:`kneetribo.physics.elasticity.nonuniform_influence_matrix`: that exact log part plus the
hat integrals of the smooth remainder ``R(X) = G(X) + (1/π) ln|X|`` (tabulated in ``|X|/τ``,
Gauss rules on sub-panels of at most ``τ/4``). Second order on any grid.

References
----------
Johnson, K. L. (1985). *Contact Mechanics*. Cambridge University Press, ch. 2 (line load
on a half-space) and ch. 5 (elastic-foundation model, thin layers). Meijers, P. (1968). The
contact problem of a rigid cylinder on an elastic layer. *Appl. Sci. Res.* 18, 353–383.
Gladwell, G. M. L. (1980). *Contact Problems in the Classical Theory of Elasticity*. Sijthoff
& Noordhoff. Jaffar, M. J. (1989). Asymptotic behaviour of thin elastic layers bonded and
unbonded to a rigid foundation. *Int. J. Mech. Sci.* 31, 229–235.
"""

from __future__ import annotations

import functools
import math

import numpy as np
from scipy.linalg import toeplitz

from kneetribo.physics.elasticity import (
    line_contact_influence_coefficients,
    nonuniform_influence_matrix,
)

#: Upper limit of the wavenumber integral ``s = kτ`` (the integrand is below ``η e^{-40}``).
_S_MAX = 40.0
#: Kernel range: coefficients at ``|X| > _Y_CUT τ`` are zero to below 1e-13 of the centre.
_Y_CUT = 50.0
#: Gauss–Legendre points per panel.
_GAUSS_POINTS = 12


def _check_poisson(poisson_ratio: float) -> None:
    if not -1.0 < poisson_ratio <= 0.5:
        raise ValueError(f"Poisson's ratio must lie in (-1, 0.5], got {poisson_ratio}")


def _sinh2s_minus_2s(s: np.ndarray) -> np.ndarray:
    """``sinh(2s) - 2s`` without cancellation for small ``s``."""
    u = 2.0 * s
    out = np.sinh(u) - u
    small = np.abs(u) < 0.5
    us = u[small]
    u2 = us * us
    # u³/3! + u⁵/5! + ... + u¹⁵/15!: relative error < 1e-17 for |u| < 0.5
    term = us * u2 / 6.0
    total = term.copy()
    for n in range(5, 17, 2):
        term = term * u2 / ((n - 1) * n)
        total += term
    out[small] = total
    return out


def bonded_layer_compliance(wavenumber_times_thickness, poisson_ratio: float) -> np.ndarray:
    """Bonded-layer compliance function ``K(s)``, ``s = |ξ| t`` [-].

    ``K(s) = (2κ sinh 2s - 4s) / (2κ cosh 2s + 1 + κ² + 4s²)``, ``κ = 3 - 4ν``: the ratio of
    the layer's surface displacement to the half-space's under the same harmonic pressure.
    ``K(0) = 0``, ``K -> 1`` for ``s -> ∞``; computed without overflow or cancellation.
    """
    _check_poisson(poisson_ratio)
    s = np.abs(np.asarray(wavenumber_times_thickness, dtype=float))
    kappa = 3.0 - 4.0 * poisson_ratio
    scalar = s.ndim == 0
    s = np.atleast_1d(s)
    out = np.empty_like(s)
    big = s > 15.0
    sb = s[big]
    # divide numerator and denominator by kappa e^{2s}
    eb = np.exp(-2.0 * sb)
    out[big] = (1.0 - eb * eb - 4.0 * sb * eb / kappa) / (
        1.0 + eb * eb + (1.0 + kappa**2 + 4.0 * sb**2) * eb / kappa
    )
    sm = s[~big]
    numerator = 2.0 * kappa * _sinh2s_minus_2s(sm) + 4.0 * (kappa - 1.0) * sm
    out[~big] = numerator / (2.0 * kappa * np.cosh(2.0 * sm) + 1.0 + kappa**2 + 4.0 * sm**2)
    return out[0] if scalar else out


def bonded_layer_compliance_minus_one(s: np.ndarray, poisson_ratio: float) -> np.ndarray:
    """``K(s) - 1 = -(2κ e^{-2s} + (1+2s)² + κ²) / (2κ cosh 2s + 1 + κ² + 4s²)``, stable."""
    s = np.abs(np.asarray(s, dtype=float))
    kappa = 3.0 - 4.0 * poisson_ratio
    e = np.exp(-2.0 * s)
    numerator = 2.0 * kappa * e * e + ((1.0 + 2.0 * s) ** 2 + kappa**2) * e
    denominator = kappa * (1.0 + e * e) + (1.0 + kappa**2 + 4.0 * s**2) * e
    return -numerator / denominator


def thin_layer_coefficients(poisson_ratio: float) -> tuple[float, float]:
    """``(a1, a3)`` of ``K(s) = a1 s + a3 s³ + O(s⁵)``.

    ``a1 = (1-2ν)/(2(1-ν)²)`` gives the thin compressible layer (Winkler, oedometric
    modulus): dimensionless ``D = a1 τ P``, i.e. ``δ = p t (1+ν)(1-2ν)/((1-ν)E)``;
    ``a3 = ν(1-4ν)/(6(ν-1)³)`` the next term ``D ≈ a1 τ P - a3 τ³ P''`` (``a1 = 0``,
    ``a3 = 2/3`` at ``ν = 1/2``: ``δ = -(t³/(3G)) p''``).
    """
    _check_poisson(poisson_ratio)
    nu = poisson_ratio
    return (1.0 - 2.0 * nu) / (2.0 * (1.0 - nu) ** 2), nu * (1.0 - 4.0 * nu) / (
        6.0 * (nu - 1.0) ** 3
    )


def _sinc(u: np.ndarray) -> np.ndarray:
    return np.sinc(u / np.pi)


def _one_minus_sinc(u: np.ndarray) -> np.ndarray:
    """``1 - sin(u)/u`` without cancellation for small ``u``."""
    out = 1.0 - _sinc(u)
    small = np.abs(u) < 0.1
    u2 = u[small] ** 2
    out[small] = u2 / 6.0 * (1.0 - u2 / 20.0 * (1.0 - u2 / 42.0 * (1.0 - u2 / 72.0)))
    return out


def _remainder_integrand(s: np.ndarray, eta: float, poisson_ratio: float) -> np.ndarray:
    """``q(s) = η [(K(s) - 1) sinc(sη/2) + e^{-s}] / s``, evaluated without cancellation."""
    half = 0.5 * eta * s
    k = bonded_layer_compliance(s, poisson_ratio)
    # (K-1) sinc + e^{-s} = K sinc + (1 - sinc) + expm1(-s); the sum ~ (a1 - 1) s, no cancellation
    bracket = k * _sinc(half) + _one_minus_sinc(half) + np.expm1(-s)
    return eta * bracket / s


def _gauss_panels(length: float, panel: float) -> tuple[np.ndarray, np.ndarray]:
    """Gauss–Legendre nodes and weights on ``[0, length]`` in panels of width <= ``panel``."""
    count = max(1, math.ceil(length / panel))
    edges = np.linspace(0.0, length, count + 1)
    g, w = np.polynomial.legendre.leggauss(_GAUSS_POINTS)
    half = 0.5 * np.diff(edges)
    mid = 0.5 * (edges[:-1] + edges[1:])
    nodes = (mid[:, None] + half[:, None] * g[None, :]).ravel()
    weights = (half[:, None] * w[None, :]).ravel()
    return nodes, weights


@functools.lru_cache(maxsize=32)
def _layer_coefficients_cached(
    nodes: int, spacing: float, thickness: float, poisson_ratio: float
) -> np.ndarray:
    dx, tau = spacing, thickness
    eta = dx / tau
    m = np.arange(nodes)
    y = m * eta
    reach = int(min(nodes, math.floor(_Y_CUT / eta) + 1))  # coefficients with y <= _Y_CUT
    y_in = y[:reach]
    # panels resolve cos(s y) (a half period per panel) and the sinc(sη/2) factor
    panel = min(1.0, math.pi / max(float(y_in[-1]) + 0.5 * eta, 1e-300))
    s, w = _gauss_panels(_S_MAX, panel)
    wq = w * _remainder_integrand(s, eta, poisson_ratio)
    integral = np.empty(reach)
    chunk = max(1, 2_000_000 // s.size)
    for start in range(0, reach, chunk):
        yc = y_in[start : start + chunk]
        integral[start : start + chunk] = np.cos(np.outer(yc, s)) @ wq
    remainder = tau / np.pi * (integral + 0.5 * eta * np.log1p(y_in**2))
    out = np.zeros(nodes)
    half_space = line_contact_influence_coefficients(reach, dx)
    out[:reach] = half_space + dx / np.pi * math.log(tau) + remainder
    out.setflags(write=False)
    return out


def bonded_layer_influence_coefficients(
    nodes: int,
    spacing: float,
    thickness_over_half_width: float,
    poisson_ratio: float,
    half_space_share: float = 0.0,
) -> np.ndarray:
    """First row of the dimensionless influence matrix of a bonded layer, ``D_i = Σ_j L_ij P_j``.

    Same cells and normalisation as
    :func:`~kneetribo.physics.elasticity.line_contact_influence_coefficients` (``D = δR/a²``,
    ``P = p/p_H``, ``p_H = E'a/(4R)``); ``L_ij`` depends on ``|i - j|`` only. Cached per
    (nodes, spacing, t/a, ν); the returned array is a copy.

    Parameters
    ----------
    nodes : int
        Number of grid nodes.
    spacing : float
        Uniform node spacing ``dX`` [-].
    thickness_over_half_width : float
        Layer thickness over the Hertz half-width, ``τ = t/a`` [-], > 0.
    poisson_ratio : float
        Poisson's ratio of the layer, in (-1, 0.5].
    half_space_share : float, optional
        Share of the pair's compliance ``4/E'`` that belongs to a counterface treated as a
        half-space (e.g. the CoCr femur, ``(1-ν_f²)/E_f`` over the sum, 0.0032 for
        CoCr on UHMWPE; :func:`counterface_compliance_share`). The matrix is
        ``share · H + (1 - share) · L``. 0 (default) makes the layer the only elastic body,
        with ``E'`` its plane-strain modulus ``2E/(1-ν²)`` (the equivalent body as a layer).

    Returns
    -------
    numpy.ndarray
        ``l[m] = L_{i, i+m}`` for ``m = 0 .. nodes-1``.

    Notes
    -----
    Datum: the layer part is the absolute displacement towards the rigid base (zero far from
    the load); the half-space part keeps the datum of the half-space kernel. See the module
    docstring for how this enters ``H0``.
    """
    if nodes < 1:
        raise ValueError(f"nodes must be >= 1, got {nodes}")
    if not (math.isfinite(spacing) and spacing > 0):
        raise ValueError(f"spacing must be a positive finite number, got {spacing}")
    if not (math.isfinite(thickness_over_half_width) and thickness_over_half_width > 0):
        raise ValueError(
            f"thickness_over_half_width must be positive and finite, got "
            f"{thickness_over_half_width}"
        )
    _check_poisson(poisson_ratio)
    if not 0.0 <= half_space_share <= 1.0:
        raise ValueError(f"half_space_share must lie in [0, 1], got {half_space_share}")
    layer = np.array(
        _layer_coefficients_cached(
            int(nodes), float(spacing), float(thickness_over_half_width), float(poisson_ratio)
        )
    )
    if half_space_share == 0.0:
        return layer
    half_space = line_contact_influence_coefficients(int(nodes), float(spacing))
    return half_space_share * half_space + (1.0 - half_space_share) * layer


def bonded_layer_influence_matrix(
    nodes: int,
    spacing: float,
    thickness_over_half_width: float,
    poisson_ratio: float,
    half_space_share: float = 0.0,
) -> np.ndarray:
    """Dense symmetric Toeplitz influence matrix of a bonded layer (``nodes × nodes``).

    Drop-in for :func:`~kneetribo.physics.elasticity.line_contact_influence_matrix`; see
    :func:`bonded_layer_influence_coefficients` for the parameters and the datum.
    """
    return toeplitz(
        bonded_layer_influence_coefficients(
            nodes, spacing, thickness_over_half_width, poisson_ratio, half_space_share
        )
    )


def counterface_compliance_share(
    youngs_modulus_counterface_Pa: float,
    poisson_ratio_counterface: float,
    youngs_modulus_layer_Pa: float,
    poisson_ratio_layer: float,
) -> float:
    """Share of the pair's compliance in the counterface, ``c_f / (c_f + c_l)``, ``c = (1-ν²)/E``.

    Examples
    --------
    >>> round(counterface_compliance_share(240e9, 0.29, 660e6, 0.46), 5)
    0.00318
    """
    c_f = (1.0 - poisson_ratio_counterface**2) / youngs_modulus_counterface_Pa
    c_l = (1.0 - poisson_ratio_layer**2) / youngs_modulus_layer_Pa
    return float(c_f / (c_f + c_l))


# ------------------------------------------------------------------ arbitrary (non-uniform) grid

#: Table of the smooth remainder ``r(y)``, ``y = |X|/τ``: spacing (quintic spline, interpolation
#: error < 2e-13) and the range of the Fourier evaluation; beyond it ``r = ln(y)/π`` to 1e-14.
_TABLE_STEP = 0.02
_TABLE_FOURIER_END = 40.0
#: Upper limit of the wavenumber integral of ``r`` (regulariser ``e^{-2s}``: the integrand
#: ``(K - 1 + e^{-2s})/s ~ 4s e^{-2s}/κ`` is below 1e-18 there).
_TABLE_S_MAX = 24.0
#: Gauss points per sub-panel, and sub-panels no longer than this fraction of ``τ``: the hat
#: integrals of the remainder are then exact to ~1e-11 of ``max|K|`` (measured against 8
#: points on ``τ/10``, up to ``h/τ = 10``).
_HAT_GAUSS_POINTS = 4
_HAT_PANEL_OVER_TAU = 0.25
#: Matrix entries evaluated per row chunk (memory of the temporary arrays).
_CHUNK_ENTRIES = 65_536


def _remainder_fourier(y: np.ndarray, poisson_ratio: float) -> np.ndarray:
    """``r(y) = R(τy) - ln(τ)/π`` by its wavenumber integral (``y >= 0``, any ``τ``).

    ``r(y) = (1/π) [ln 2 + ∫_0^∞ (K(s) - 1 + e^{-2s}) cos(sy) ds/s + ½ ln(1 + y²/4)]``: the
    split of the module docstring with the regulariser ``e^{-2kτ}`` (``∫_0^∞ (cos kX -
    e^{-2kτ}) dk/k = -ln(|X|/(2τ))``) and ``∫_0^∞ e^{-2s} (1 - cos sy) ds/s = ½ ln(1 + y²/4)``.
    The integrand is smooth, finite at 0 (``a1 - 2``) and decays like ``s e^{-2s}``.
    """
    y = np.asarray(y, dtype=float)
    panel = min(1.0, math.pi / max(float(np.max(y)), 1e-300))
    s, w = _gauss_panels(_TABLE_S_MAX, panel)
    wq = w * (bonded_layer_compliance(s, poisson_ratio) + np.expm1(-2.0 * s)) / s
    integral = np.empty(y.size)
    chunk = max(1, 2_000_000 // s.size)
    for start in range(0, y.size, chunk):
        integral[start : start + chunk] = np.cos(np.outer(y[start : start + chunk], s)) @ wq
    return (math.log(2.0) + integral + 0.5 * np.log1p(0.25 * y * y)) / np.pi


@functools.lru_cache(maxsize=8)
def _remainder_fourier_table(poisson_ratio: float) -> np.ndarray:
    """``r`` at ``y = 0, Δy, ..., _TABLE_FOURIER_END`` (the costly part, cached per ν)."""
    count = round(_TABLE_FOURIER_END / _TABLE_STEP) + 1
    values = _remainder_fourier(np.arange(count) * _TABLE_STEP, poisson_ratio)
    values.setflags(write=False)
    return values


@functools.lru_cache(maxsize=16)
def _remainder_table(poisson_ratio: float, y_end: float) -> np.ndarray:
    """Taylor coefficients (highest power first) of the quintic spline of ``r`` on ``[0, y_end]``.

    Row ``m`` is the polynomial on ``[mΔy, (m+1)Δy)`` in ``y - mΔy``. Beyond
    ``_TABLE_FOURIER_END`` the values are ``ln(y)/π`` (``r - ln(y)/π = G(τy) < 1e-14`` there).
    """
    from scipy.interpolate import make_interp_spline

    fourier = _remainder_fourier_table(poisson_ratio)
    count = max(round(y_end / _TABLE_STEP) + 1, fourier.size)
    y = np.arange(count) * _TABLE_STEP
    values = np.empty(count)
    values[: fourier.size] = fourier
    values[fourier.size :] = np.log(y[fourier.size :]) / np.pi
    # r is even: fit through the mirrored values too, so that y = 0 is an interior point
    pad = 8
    spline = make_interp_spline(
        np.concatenate([-y[pad:0:-1], y]), np.concatenate([values[pad:0:-1], values]), k=5
    )
    coefficients = np.stack([spline(y[:-1], nu=k) / math.factorial(k) for k in range(5, -1, -1)])
    coefficients.setflags(write=False)
    return coefficients


def _evaluate_table(coefficients: np.ndarray, y: np.ndarray) -> np.ndarray:
    """The tabulated spline at ``y >= 0`` (clipped to the last interval beyond its end)."""
    scaled = y * (1.0 / _TABLE_STEP)
    index = scaled.astype(np.intp)
    np.minimum(index, coefficients.shape[1] - 1, out=index)
    local = scaled - index
    local *= _TABLE_STEP
    out = coefficients[0][index]
    for row in coefficients[1:]:
        out *= local
        out += row[index]
    return out


def _hat_quadrature(x: np.ndarray, tau: float):
    """Gauss points of the elements for the hat-function integrals of a function smooth on ``τ``.

    Each element ``[x_e, x_{e+1}]`` is split into ``ceil(h_e / (τ/4))`` equal sub-panels with
    :data:`_HAT_GAUSS_POINTS` Gauss–Legendre points each. Returns the points ``s``, and the
    sparse ``(points × nodes)`` matrix ``B`` with ``B[q, e] = w_q (1 - ξ_q)`` (falling hat of
    node ``e``) and ``B[q, e+1] = w_q ξ_q`` (rising hat of node ``e+1``), ``ξ`` the local
    coordinate in the element: ``∫ φ_j(S) f(S) dS ≈ Σ_q B[q, j] f(s_q)``.
    """
    from scipy.sparse import csr_matrix

    n = x.size
    h = np.diff(x)
    panels = np.maximum(1, np.ceil(h / (_HAT_PANEL_OVER_TAU * tau))).astype(np.intp)
    g, gw = np.polynomial.legendre.leggauss(_HAT_GAUSS_POINTS)
    element = np.repeat(np.arange(n - 1), panels)  # element of each sub-panel
    first = np.repeat(np.cumsum(panels) - panels, panels)
    per = panels[element].astype(float)
    lower = (np.arange(element.size) - first) / per  # sub-panel start in ξ
    xi = (lower[:, None] + 0.5 * (g[None, :] + 1.0) / per[:, None]).ravel()
    weight = ((h[element] / per)[:, None] * (0.5 * gw)[None, :]).ravel()
    element = np.repeat(element, _HAT_GAUSS_POINTS)
    s = x[element] + xi * h[element]
    rows = np.arange(s.size)
    b = csr_matrix(
        (
            np.concatenate([weight * (1.0 - xi), weight * xi]),
            (np.concatenate([rows, rows]), np.concatenate([element, element + 1])),
        ),
        shape=(s.size, n),
    )
    return s, b


def bonded_layer_nonuniform_influence_matrix(
    nodes_x,
    thickness_over_half_width: float,
    poisson_ratio: float,
    counterface_share: float = 0.0,
) -> np.ndarray:
    """Dense influence matrix of a bonded layer on an arbitrary grid, piecewise-linear pressure.

    The layer counterpart of :func:`kneetribo.physics.elasticity.nonuniform_influence_matrix`
    (same hat functions, collocation at the nodes, normalisation and matrix shape), so that
    ``H = H0 + X²/2 + K Q`` is unchanged on graded and stretched grids:

        D_i = Σ_j K_ij P_j,     K_ij = ∫ φ_j(S) G(X_i - S) dS,

    with ``φ_j`` the hat function of node ``j`` (zero beyond the end nodes) and ``G`` the
    layer's line-load kernel of the module docstring (``D = δR/a²``, ``P = p/p_H``,
    ``X = x/a``, ``p_H = E'a/(4R)``, ``τ = t/a``).

    Derivation. ``G(X) = -(1/π) ln|X| + R(X)`` with the smooth remainder
    ``R(X) = (1/π) ln τ + (1/π) ∫_0^∞ [(K(kτ) - 1) cos kX + e^{-kτ}] dk/k``, analytic in a
    strip of half-width ~τ about the real axis and equal to ``(1/π) ln|X|`` to 1e-14 for
    ``|X| > 40 τ`` (``G`` decays exponentially). Hence

        K_ij = K^{hs}_ij + ∫ φ_j(S) R(X_i - S) dS,

    where ``K^{hs}`` is the exact hat-function integral of the log kernel
    (:func:`~kneetribo.physics.elasticity.nonuniform_influence_matrix`). ``R(X) = (1/π) ln τ +
    r(|X|/τ)`` with ``r`` independent of ``τ``; ``r`` is evaluated by its wavenumber integral
    (Gauss–Legendre panels, regulariser ``e^{-2kτ}``) on a table of step 0.02 in ``|X|/τ`` and
    interpolated by a quintic spline (error < 2e-13; cached per ν). The hat integrals of
    ``R`` are done by 4-point Gauss–Legendre rules on sub-panels no longer than ``τ/4`` (so a
    thin layer on a coarse grid is still integrated correctly; entries exact to ~1e-11 of
    ``max|K|`` up to ``h/τ = 10``, measured). The constant ``(1/π) ln τ`` enters as
    ``(1/π) ln τ · w_j`` with the trapezoid load weights ``w_j = ∫ φ_j``. Node pairs whose
    hat support is farther than ``50 τ`` from ``X_i`` are set to zero, as in the uniform
    matrix.

    Parameters
    ----------
    nodes_x : array_like
        Strictly increasing node positions ``X`` [-] (Hertz half-widths), at least 2.
    thickness_over_half_width : float
        Layer thickness over the Hertz half-width, ``τ = t/a`` [-], > 0.
    poisson_ratio : float
        Poisson's ratio of the layer, in (-1, 0.5].
    counterface_share : float, optional
        Share of the pair's compliance ``4/E'`` in a counterface treated as a half-space
        (:func:`counterface_compliance_share`; ``half_space_share`` of
        :func:`bonded_layer_influence_matrix`). The matrix is ``share · K^{hs} + (1 - share) ·
        K^{layer}``; 0 (default) makes the layer the only elastic body.

    Returns
    -------
    numpy.ndarray
        ``K`` (``N × N``), not symmetric and not Toeplitz on a non-uniform grid.

    Notes
    -----
    Datum as in :func:`bonded_layer_influence_coefficients`: the layer part is the absolute
    displacement towards the rigid base; the half-space part keeps ``const = 0``. Accuracy:
    second order in the element length on any grid (the error of the piecewise-linear
    pressure; the kernel integrals are exact to ~1e-11). Cost O(N² · points per element):
    4 ms at 201 nodes, 0.06–0.09 s at 801, ~1 s at 3201 (of which 0.4–1.1 s is the
    half-space part, :func:`~kneetribo.physics.elasticity.nonuniform_influence_matrix`;
    shared machine), plus ~0.1 s once per ν for the table; memory O(N²).
    """
    x = np.asarray(nodes_x, dtype=float)
    if x.ndim != 1 or x.size < 2:
        raise ValueError("nodes_x must be a 1-D array of at least 2 nodes")
    if not (np.all(np.isfinite(x)) and np.all(np.diff(x) > 0)):
        raise ValueError("nodes_x must be finite and strictly increasing")
    tau = float(thickness_over_half_width)
    if not (math.isfinite(tau) and tau > 0):
        raise ValueError(f"thickness_over_half_width must be positive and finite, got {tau}")
    _check_poisson(poisson_ratio)
    if not 0.0 <= counterface_share <= 1.0:
        raise ValueError(f"counterface_share must lie in [0, 1], got {counterface_share}")

    n = x.size
    half_space = nonuniform_influence_matrix(x)
    h = np.diff(x)
    reach = _Y_CUT * tau
    # farthest point of a hat support within reach: the table must cover it
    y_end = min((x[-1] - x[0]) / tau, _Y_CUT + 2.0 * float(h.max()) / tau)
    table = _remainder_table(float(poisson_ratio), 10.0 * math.ceil(y_end / 10.0))
    s, b = _hat_quadrature(x, tau)
    weights = np.zeros(n)
    weights[:-1] += 0.5 * h
    weights[1:] += 0.5 * h
    support_lo = np.concatenate([x[:1], x[:-1]])  # hat support [x_{j-1}, x_{j+1}]
    support_hi = np.concatenate([x[1:], x[-1:]])

    layer = half_space.copy() if counterface_share > 0.0 else half_space
    layer += (math.log(tau) / np.pi) * weights[None, :]
    rows = max(1, _CHUNK_ENTRIES // s.size)
    for start in range(0, n, rows):
        xi = x[start : start + rows, None]
        y = np.abs(xi - s[None, :])
        y *= 1.0 / tau
        layer[start : start + rows] += np.asarray(b.T @ _evaluate_table(table, y).T).T
        far = (support_lo[None, :] - xi > reach) | (xi - support_hi[None, :] > reach)
        layer[start : start + rows][far] = 0.0
    if counterface_share == 0.0:
        return layer
    layer *= 1.0 - counterface_share
    layer += counterface_share * half_space
    return layer
