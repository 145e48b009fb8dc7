"""Greenwood–Tripp asperity contact pressure of two rough surfaces.

The asperity (solid) contact pressure of two nominally flat rough surfaces with a combined
Gaussian height distribution of RMS ``sigma`` separated by the mean gap ``h``
(Greenwood & Tripp 1970; form as in docs/specification.md) is

    p_a(lambda) = K * E* * F_{5/2}(lambda),      lambda = h / sigma,
    K = (16 sqrt(2) / 15) * pi * (n beta sigma)**2 * sqrt(sigma / beta),

with ``n`` the asperity density [1/m²], ``beta`` the asperity summit radius [m], ``E*``
Johnson's contact modulus (``E' / 2``, see :mod:`kneetribo.physics.materials`) and

    F_n(lambda) = (2 pi)^(-1/2) * integral_lambda^inf (s - lambda)^n exp(-s²/2) ds.

``F_{5/2}`` is tabulated here from the integral itself — evaluated exactly through its
parabolic-cylinder-function form (:func:`greenwood_tripp_closed_form`), which the tests check
against adaptive quadrature (:func:`greenwood_tripp_integral`) — and interpolated
with cubic Hermite polynomials on ``log F_{5/2}`` using the exact derivative
``dF_{5/2}/dlambda = -(5/2) F_{3/2}``. The widely used power-law and polynomial fits are off by
10–70 % above lambda = 2 (docs/specification.md), where a knee implant operates.

References
----------
Greenwood, J. A., Tripp, J. H. (1970). The contact of two nominally flat rough surfaces.
*Proc. Inst. Mech. Eng.* 185, 625–633.
Greenwood, J. A., Williamson, J. B. P. (1966). Contact of nominally flat surfaces.
*Proc. R. Soc. Lond. A* 295, 300–319.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from scipy import integrate, special

#: Range and spacing of the F_{5/2} table in lambda. Below the range (interpenetration of more
#: than 10 sigma, never reached by a converged solution) log F is extrapolated linearly; above
#: it F_{5/2} < 1e-34 and is taken as 0.
TABLE_LAMBDA_MIN = -10.0
TABLE_LAMBDA_MAX = 12.0
TABLE_LAMBDA_STEP = 0.02


def greenwood_tripp_integral(order: float, film_parameter: float) -> float:
    """``F_n(lambda)`` by adaptive quadrature (slow; for tables and tests).

    Parameters
    ----------
    order : float
        ``n`` (5/2 for the asperity pressure, 3/2 for its derivative, 1 for the contact area).
    film_parameter : float
        ``lambda = h / sigma`` [-].
    """
    lam = float(film_parameter)

    def integrand(t: float) -> float:
        return t**order * np.exp(-0.5 * (t + lam) ** 2)

    # The integrand lives on a scale of min(1, 1/|lambda|) next to t = max(0, -lambda):
    # splitting there keeps quad accurate in the far tail, where F is ~1e-30.
    scale = 1.0 / max(1.0, abs(lam))
    peak = max(0.0, -lam)
    breaks = [0.0, peak + scale, peak + 10.0 * scale + 10.0]
    total = 0.0
    for lo, hi in zip(breaks[:-1], breaks[1:], strict=True):
        value, _ = integrate.quad(integrand, lo, hi, epsabs=0.0, epsrel=1e-13, limit=200)
        total += value
    value, _ = integrate.quad(integrand, breaks[-1], np.inf, epsabs=0.0, epsrel=1e-13)
    return (total + value) / np.sqrt(2.0 * np.pi)


@dataclass(frozen=True)
class HermiteTable:
    lam0: float
    step: float
    log_f: np.ndarray
    dlog_f: np.ndarray
    #: Per interval, the cubic's coefficients in t ∈ [0, 1] (Horner form, shape (n-1, 4)):
    #: evaluating them is a third of the array operations of the Hermite basis, and the
    #: asperity term is evaluated at every Newton iteration.
    coefficients: np.ndarray
    #: The same coefficients as four contiguous columns (``c0``, ``c1``, ``c2``, ``c3``) and
    #: ``2 c2`` (exact: a product by 2), gathered with ``take`` by
    #: :func:`f52_with_derivative` — cheaper than the fancy-indexed rows of ``coefficients``
    #: and the same numbers.
    c0: np.ndarray
    c1: np.ndarray
    c2: np.ndarray
    c3: np.ndarray
    c2_twice: np.ndarray


def greenwood_tripp_closed_form(order: float, film_parameter) -> np.ndarray:
    """``F_n(lambda)`` through the parabolic cylinder function ``D_{-(n+1)}``.

    With ``t = s - lambda`` the integral is ``integral_0^inf t^n exp(-(t+lambda)²/2) dt
    = Gamma(n+1) exp(-lambda²/4) D_{-(n+1)}(lambda)`` (Gradshteyn & Ryzhik 3.462.1), so
    ``F_n = Gamma(n+1) / sqrt(2 pi) * exp(-lambda²/4) * D_{-(n+1)}(lambda)``. Vectorised;
    scipy's ``pbdv`` is accurate to a few 1e-9 relative here (largest near lambda ≈ 6), which
    :func:`greenwood_tripp_integral` checks by quadrature.
    """
    lam = np.asarray(film_parameter, dtype=float)
    cylinder, _ = special.pbdv(-(order + 1.0), lam)
    return special.gamma(order + 1.0) / np.sqrt(2.0 * np.pi) * np.exp(-0.25 * lam**2) * cylinder


@lru_cache(maxsize=1)
def f52_table() -> HermiteTable:
    """The cubic Hermite table of ``log F_{5/2}`` (built once per process, then cached)."""
    lam = np.arange(TABLE_LAMBDA_MIN, TABLE_LAMBDA_MAX + 0.5 * TABLE_LAMBDA_STEP, TABLE_LAMBDA_STEP)
    f52 = greenwood_tripp_closed_form(2.5, lam)
    f32 = greenwood_tripp_closed_form(1.5, lam)
    log_f = np.log(f52)
    dlog_f = -2.5 * f32 / f52
    h = TABLE_LAMBDA_STEP
    y0, y1, m0, m1 = log_f[:-1], log_f[1:], h * dlog_f[:-1], h * dlog_f[1:]
    coefficients = np.column_stack(
        [y0, m0, 3.0 * (y1 - y0) - 2.0 * m0 - m1, 2.0 * (y0 - y1) + m0 + m1]
    )
    c0, c1, c2, c3 = (np.ascontiguousarray(coefficients[:, k]) for k in range(4))
    return HermiteTable(
        lam0=float(lam[0]),
        step=h,
        log_f=log_f,
        dlog_f=dlog_f,
        coefficients=coefficients,
        c0=c0,
        c1=c1,
        c2=c2,
        c3=c3,
        c2_twice=2.0 * c2,
    )


def f52(film_parameter) -> np.ndarray:
    """``F_{5/2}(lambda)`` from the table (relative error < 1e-6 on the table's range)."""
    return f52_with_derivative(film_parameter)[0]


def f52_with_derivative(film_parameter) -> tuple[np.ndarray, np.ndarray]:
    """``F_{5/2}(lambda)`` and ``dF_{5/2}/dlambda``, interpolated consistently.

    The derivative is that of the interpolant itself (C¹ cubic Hermite in ``log F``), so a
    Newton solver using it sees exactly the function it solves with.

    Parameters
    ----------
    film_parameter : array_like
        ``lambda = h / sigma`` [-].

    Returns
    -------
    value, derivative : numpy.ndarray
        ``F_{5/2}`` [-] and its derivative [-], same shape as ``film_parameter``.
    """
    table = f52_table()
    lam = np.asarray(film_parameter, dtype=float)
    scalar = lam.ndim == 0
    if scalar:
        lam = lam.reshape(1)
    last = table.log_f.size - 1
    u = (lam - table.lam0) / table.step
    # The interval index, clamped to [0, last - 1]. fmax/fmin return the non-NaN operand, so
    # a NaN (a diverged Newton iterate) picks interval 0 and stays NaN through t. The
    # arithmetic below is that of the Horner forms
    #     log F = c0 + t (c1 + t (c2 + t c3)),  dlog F/dlambda = (c1 + t (2 c2 + (3 t) c3)) / step
    # operation by operation (in place, so fewer temporaries): the same numbers to the bit
    # (tests/unit/physics/test_greenwood_tripp.py checks against the plain evaluation).
    cell = np.floor(u)
    np.fmax(cell, 0.0, out=cell)
    np.fmin(cell, last - 1, out=cell)
    t = u - cell
    # clip to [0, 1] as np.clip does (max, then min) but without np.clip's Python wrapper
    np.maximum(t, 0.0, out=t)
    np.minimum(t, 1.0, out=t)
    i = cell.astype(np.intp)
    c1, c3 = table.c1.take(i), table.c3.take(i)
    log_f = c3 * t
    log_f += table.c2.take(i)
    log_f *= t
    log_f += c1
    log_f *= t
    log_f += table.c0.take(i)
    dlog_f = 3.0 * t
    dlog_f *= c3
    dlog_f += table.c2_twice.take(i)
    dlog_f *= t
    dlog_f += c1
    dlog_f /= table.step
    # "any u < 0" as fmin's reduction (which skips NaNs, as the comparison does): one call
    # (none for an empty array, which the reduction has no value for)
    if u.size and np.fmin.reduce(u, axis=None) < 0.0:
        below = u < 0.0
        # linear extrapolation of log F keeps F positive, smooth and monotone
        log_f = np.where(below, table.log_f[0] + (lam - table.lam0) * table.dlog_f[0], log_f)
        dlog_f = np.where(below, table.dlog_f[0], dlog_f)
    value = np.exp(log_f, out=log_f)
    derivative = dlog_f
    derivative *= value
    if u.size and np.fmax.reduce(u, axis=None) > last:  # "any u > last" (NaNs skipped), as above
        above = u > last
        value[above] = 0.0
        derivative[above] = 0.0
    if scalar:
        return value[0], derivative[0]
    return value, derivative


@dataclass(frozen=True)
class AsperityParameters:
    """Greenwood–Tripp surface parameters, named and with their source.

    Attributes
    ----------
    name : str
        Short name used on the command line (``--asperity NAME``).
    density_radius_roughness : float
        ``n beta sigma`` [-], the product of asperity density [1/m²], summit radius [m] and
        combined RMS roughness [m].
    roughness_over_radius : float
        ``sigma / beta`` [-].
    source : str
        Where the values come from, or how they were calibrated.
    """

    name: str
    density_radius_roughness: float
    roughness_over_radius: float
    source: str

    def __post_init__(self) -> None:
        if not self.density_radius_roughness > 0 or not self.roughness_over_radius > 0:
            raise ValueError(f"asperity set {self.name!r}: n*beta*sigma and sigma/beta must be > 0")

    @property
    def coefficient(self) -> float:
        """``K = (16 sqrt 2 / 15) pi (n beta sigma)² sqrt(sigma/beta)`` [-]."""
        return (
            16.0
            * np.sqrt(2.0)
            / 15.0
            * np.pi
            * self.density_radius_roughness**2
            * np.sqrt(self.roughness_over_radius)
        )


def asperity_pressure_Pa(
    film_thickness_m, roughness_rms_m: float, parameters: AsperityParameters, johnson_modulus_Pa
) -> np.ndarray:
    """Greenwood–Tripp asperity contact pressure ``p_a`` [Pa].

    Parameters
    ----------
    film_thickness_m : array_like
        Mean separation ``h`` [m].
    roughness_rms_m : float
        Combined RMS roughness ``sigma = sqrt(sigma_1² + sigma_2²)`` [m].
    parameters : AsperityParameters
    johnson_modulus_Pa : float
        ``E* = E'/2`` [Pa].
    """
    lam = np.asarray(film_thickness_m, dtype=float) / roughness_rms_m
    return parameters.coefficient * johnson_modulus_Pa * f52(lam)


def calibrate_density_radius_roughness(
    target_pressure_Pa: float,
    target_film_parameter: float,
    johnson_modulus_Pa: float,
    roughness_over_radius: float,
) -> float:
    """``n beta sigma`` for which ``p_a(lambda_target) = p_target`` at a given ``sigma/beta``.

    A closed-form, reproducible one-point calibration: ``K E* F_{5/2}(lambda) = p`` solved for
    ``n beta sigma``.
    """
    k = target_pressure_Pa / (johnson_modulus_Pa * float(f52(target_film_parameter)))
    return float(np.sqrt(k / (16.0 * np.sqrt(2.0) / 15.0 * np.pi * np.sqrt(roughness_over_radius))))
