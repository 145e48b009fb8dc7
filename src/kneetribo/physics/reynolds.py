"""Finite-volume discretisation of the transient 1-D Reynolds equation with penalty cavitation.

Dimensional equation (isoviscous, incompressible; docs/specification.md restores the minus
signs the paper lost):

    d/dx( rho h³/(12 eta) dp/dx ) - d/dx( rho h u_m ) - d/dt( rho h ) = 0.

With ``x = a X``, ``p = p_H P``, ``h = (a²/R) H``, ``t = (a / u_ref) T`` and ``U = u_m / u_ref``
it reads

    d/dX( eps H³ dP/dX - U H ) - dH/dT = 0,       eps = a³ p_H / (12 eta R² u_ref).

The unknowns live on the nodes of a uniform grid; the flux
``Phi = eps H³ dP/dX - U H`` is evaluated on the faces between nodes — the Poiseuille part
with centred differences (arithmetic face mean of ``H³``), the Couette part with a
second-order upwind face film (:func:`couette_face_film`) — so the discrete equation is the
exact balance of the fluxes through the faces of each node's control volume: mass is
conserved cell by cell. ``-Phi`` is the dimensionless volume flow per unit length in +x.

Cavitation uses the penalty method of Wu (1986): the term ``- xi * min(P, 0)`` added to each
node's balance makes the Reynolds residual unsatisfiable with ``P < 0`` except at
``P ~ -O(1/xi)``, which approximates the complementarity problem ``P >= 0``, Reynolds ``<= 0``
(the Reynolds / Swift–Stieber outlet condition) without tracking the free boundary.

References
----------
Wu, S. R. (1986). A penalty formulation and numerical approximation of the Reynolds–Hertz
problem of elastohydrodynamic lubrication. *Int. J. Eng. Sci.* 24, 1001–1013.
Habchi, W. (2018). *Finite Element Modeling of Elastohydrodynamic Lubrication Problems*.
Wiley, ch. 4.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class ReynoldsBands:
    """Banded partial derivatives of the node residuals with respect to P and H.

    ``p[o][i] = dR_i/dP_{i+o}`` for offsets ``o`` in -1..1 and ``h[o][i] = dR_i/dH_{i+o}``
    for ``o`` in -2..2 (length-N arrays; entries pointing outside the grid are 0).
    """

    p: dict[int, np.ndarray]
    h: dict[int, np.ndarray]


def upwind_weight(spacing, entrainment: float):
    """Weight ``r/2`` of the second-order upwind face value on a graded grid (faces 1..N-2).

    ``H_f = H_up + (r/2) (H_up - H_upup)``, ``r`` = face spacing over the spacing of the
    upwind cell pair (1 on a uniform grid: ``1.5 H_up - 0.5 H_upup``). ``spacing`` is the
    array of the N-1 node spacings.
    """
    s = np.asarray(spacing, dtype=float)
    if entrainment >= 0:
        return 0.5 * s[1:] / s[:-1]  # faces 1..N-2, upwind pair (f-1, f)
    return 0.5 * s[:-1] / s[1:]  # faces 0..N-3, upwind pair (f+1, f+2)


def cell_volumes(spacing):
    """Control-volume widths of the interior nodes: ``dX`` (uniform) or the face-to-face widths."""
    if np.ndim(spacing) == 0:
        return spacing
    s = np.asarray(spacing, dtype=float)
    return 0.5 * (s[1:] + s[:-1])


def couette_face_film(film, entrainment: float, spacing=None) -> np.ndarray:
    """Film on the N-1 faces for the Couette flux: second-order upwind.

    ``H_{i+1/2} = (3 H_i - H_{i-1})/2`` for ``U >= 0`` (mirrored for ``U < 0``), first-order
    upwind on the face next to the boundary it has no second upwind node for. Central
    differences of the wedge term oscillate once the cell Péclet number ``U dX / (eps H²)``
    exceeds 2, which happens in the thin outlet constriction of a soft contact; second-order
    upwinding (Venner & Lubrecht 2000, sec. 4.5) keeps second-order accuracy and stays
    stable there. At ``U = 0`` the flux vanishes for either choice, so it is continuous
    through an entrainment reversal.

    ``spacing``: None or a scalar for a uniform grid, else the N-1 node spacings of a graded
    grid (the linear extrapolation from the two upwind nodes to the face midpoint).
    """
    face = np.empty(film.size - 1)
    if spacing is not None and np.ndim(spacing) == 1:
        r = upwind_weight(spacing, entrainment)
        if entrainment >= 0:
            face[0] = film[0]
            face[1:] = film[1:-1] + r * (film[1:-1] - film[:-2])
        else:
            face[-1] = film[-1]
            face[:-1] = film[1:-1] + r * (film[1:-1] - film[2:])
        return face
    if entrainment >= 0:
        face[0] = film[0]
        face[1:] = 1.5 * film[1:-1] - 0.5 * film[:-2]
    else:
        face[-1] = film[-1]
        face[:-1] = 1.5 * film[1:-1] - 0.5 * film[2:]
    return face


def _poiseuille_face_flux(pressure, film, spacing, eps) -> np.ndarray:
    """``eps <H³> (P_{i+1}-P_i)/dX`` on the N-1 faces (the pressure part of the face fluxes)."""
    h3 = film**3  # one power per node (the same numbers as per face end, half the work)
    h3_face = 0.5 * (h3[:-1] + h3[1:])
    return eps * h3_face * (pressure[1:] - pressure[:-1]) / spacing


def face_flux(pressure, film, spacing: float, eps: float, entrainment: float) -> np.ndarray:
    """Dimensionless face flux ``Phi_{i+1/2} = eps <H³> (P_{i+1}-P_i)/dX - U H_up`` (N-1 faces)."""
    return _poiseuille_face_flux(pressure, film, spacing, eps) - entrainment * (
        couette_face_film(film, entrainment, spacing)
    )


#: Width of the C¹ rounding of min(P, 0) in the penalty term, in units of p_H. The kink of
#: min(P, 0) makes the Jacobian jump when a node's pressure crosses zero, and a Newton
#: iteration can then cycle between two cavitated sets; rounding it over a width far below any
#: pressure of interest (the penalty leaves ~1e-6 p_H of negative pressure anyway) removes that.
PENALTY_ROUNDING = 1e-4


def negative_part(pressure, width: float = PENALTY_ROUNDING) -> tuple[np.ndarray, np.ndarray]:
    """C¹ rounding of ``min(P, 0)`` and its derivative.

    ``P + w/2`` below ``-w``, ``-P²/(2w)`` on ``[-w, 0]`` and 0 above: exact outside the
    rounding interval, continuous with a continuous slope everywhere.
    """
    return negative_part_value(pressure, width), negative_part_slope(pressure, width)


def negative_part_value(pressure, width: float = PENALTY_ROUNDING) -> np.ndarray:
    """The value of :func:`negative_part` alone (the residual needs no slope)."""
    p = np.asarray(pressure)
    return np.where(p < -width, p + 0.5 * width, np.where(p < 0.0, -0.5 * p * p / width, 0.0))


def negative_part_slope(pressure, width: float = PENALTY_ROUNDING) -> np.ndarray:
    """The slope of :func:`negative_part` alone (the Jacobian needs no value)."""
    p = np.asarray(pressure)
    return np.where(p < -width, 1.0, np.where(p < 0.0, -p / width, 0.0))


def cell_residual(
    pressure,
    film,
    film_rate,
    spacing: float,
    eps: float,
    entrainment: float,
    penalty: float,
) -> np.ndarray:
    """Residual of each interior node's volume balance (N-2 values; boundary rows are not here).

    ``R_i = Phi_{i+1/2} - Phi_{i-1/2} - dX * dH_i/dT - penalty * min(P_i, 0)``, with
    ``min(P, 0)`` rounded by :func:`negative_part`.

    Parameters
    ----------
    pressure, film, film_rate : numpy.ndarray
        ``P``, ``H`` and ``dH/dT`` at the N nodes.
    spacing : float or numpy.ndarray
        ``dX`` (uniform grid) or the N-1 node spacings (graded grid: the cell of node i
        spans the face midpoints, width ``(dX_{i-1} + dX_i)/2``).
    eps, entrainment : float
        ``eps`` and ``U`` of the module docstring.
    penalty : float
        Cavitation penalty ``xi * dX`` (dimensionless, large).
    """
    flux = face_flux(pressure, film, spacing, eps, entrainment)
    interior = slice(1, -1)
    out = flux[1:] - flux[:-1]
    out -= cell_volumes(spacing) * film_rate[interior]
    out -= penalty * negative_part_value(pressure[interior])
    return out


def cell_residual_bands(
    pressure,
    film,
    spacing: float,
    eps: float,
    entrainment: float,
    penalty: float,
    film_rate_coefficient: float,
) -> ReynoldsBands:
    """Exact banded Jacobian of :func:`cell_residual` for all N rows.

    Boundary rows (0 and N-1) are the Dirichlet conditions ``P = 0``: ``dR/dP = 1``,
    ``dR/dH = 0``. ``film_rate_coefficient`` is ``d(dH_i/dT)/dH_i`` of the time discretisation
    (``a0`` of BDF; 0 for a steady problem).
    """
    n = film.size
    g, c = _poiseuille_face_partials(pressure, film, spacing, eps)
    u = entrainment
    r = upwind_weight(spacing, u) if np.ndim(spacing) == 1 else 0.5
    if u >= 0:
        c[0, 1] -= u
        c[1:, 1] -= (1.0 + r) * u
        c[1:, 0] += r * u
    else:
        c[-1, 2] -= u
        c[:-1, 2] -= (1.0 + r) * u
        c[:-1, 3] += r * u

    rows = slice(1, n - 1)  # interior node i uses face i (right) and face i-1 (left)
    h = _face_bands(c, n)
    h[0][rows] -= cell_volumes(spacing) * film_rate_coefficient

    p = _pressure_bands(g, n)
    p[0][rows] -= penalty * negative_part_slope(pressure[1:-1])
    return ReynoldsBands(p=p, h=h)


def _poiseuille_face_partials(pressure, film, spacing, eps) -> tuple[np.ndarray, np.ndarray]:
    """Poiseuille face partials: ``g_f`` (``dPhi_f/dP_{f+1} = g_f = -dPhi_f/dP_f``) and the
    (N-1, 4) array ``c[f, k+1] = dPhi_f/dH_{f+k}`` (k = -1..2; the Couette terms are added
    to it by the callers)."""
    h3 = film**3  # per node, as in face_flux
    h3_face = 0.5 * (h3[:-1] + h3[1:])
    dp = (pressure[1:] - pressure[:-1]) / spacing
    g = eps * h3_face / spacing
    c = np.zeros((film.size - 1, 4))
    h2 = 1.5 * eps * film**2  # the factor of both face ends, per node
    c[:, 1] = h2[:-1] * dp
    c[:, 2] = h2[1:] * dp
    return g, c


def _pressure_bands(g: np.ndarray, n: int) -> dict[int, np.ndarray]:
    """``dR_i/dP_{i+o}`` (o = -1..1) of the Poiseuille balances, ``P = 0`` rows at the ends."""
    rows = slice(1, n - 1)
    p = {o: np.zeros(n) for o in (-1, 0, 1)}
    p[0][:] = 1.0
    p[-1][rows] = g[:-1]
    p[1][rows] = g[1:]
    p[0][rows] = -(g[1:] + g[:-1])
    return p


# -- mass-conserving cavitation (Jakobsson–Floberg–Olsson, Elrod–Adams form) ---------------
#: Smoothing ``epsilon`` of the Fischer–Burmeister function of the JFO complementarity, in
#: units of p_H (and of the film content). ``phi(a, b) = 0`` gives ``a, b >= 0`` with
#: ``a b = epsilon²/2``: a cavitated node keeps ``P ~ 5e-13/(1 - theta)`` and a pressurised
#: node ``1 - theta ~ 5e-13/P``, far below anything of interest, while the function stays
#: smooth (Newton does not cycle between two cavitated sets).
JFO_SMOOTHING = 1e-6


def fischer_burmeister(a, b, smoothing: float = JFO_SMOOTHING):
    """``phi(a, b) = a + b - sqrt(a² + b² + eps²)`` and its partials ``(phi, phi_a, phi_b)``."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    root = np.sqrt(a * a + b * b + smoothing * smoothing)
    return a + b - root, 1.0 - a / root, 1.0 - b / root


def jfo_couette_face_film(film, content, entrainment: float, spacing=None) -> np.ndarray:
    """Lubricant on the N-1 faces for the JFO Couette flux: ``theta_up * H_face``.

    The film ``H_face`` is the second-order upwind value of :func:`couette_face_film` (the
    penalty scheme's, so both agree where ``theta = 1``); the content ``theta`` is taken
    first-order upwind. Second-order upwinding of ``theta H`` itself undershoots at the
    jumps of ``theta`` (the cavitation and reformation fronts) and made ``theta`` negative
    after an entrainment reversal; with the content upwinded, a cell's outflow is
    proportional to its own ``theta`` and the transport keeps ``theta >= 0``.
    """
    face = couette_face_film(film, entrainment, spacing)
    return face * (content[:-1] if entrainment >= 0 else content[1:])


def jfo_cell_residual(
    pressure, film, content, content_rate, spacing: float, eps: float, entrainment: float
) -> np.ndarray:
    """Interior node balances (N-2) with the film content ``theta`` (Elrod–Adams).

    ``R_i = Phi_{i+1/2} - Phi_{i-1/2} - dX d(theta H)_i/dT`` with
    ``Phi = eps <H³> dP/dX - U (theta H)_face`` (:func:`jfo_couette_face_film`): the
    Couette and squeeze terms carry the lubricant actually present, ``theta H``
    (``theta < 1`` in a cavitated zone, where ``P = 0``), the Poiseuille term the pressure.
    ``content_rate`` is ``d(theta H)/dT`` at the nodes.
    """
    flux = jfo_face_flux(pressure, film, content, spacing, eps, entrainment)
    return jfo_cell_balance(flux, content_rate, spacing)


def jfo_face_flux(
    pressure, film, content, spacing: float, eps: float, entrainment: float
) -> np.ndarray:
    """The N-1 face fluxes ``Phi = eps <H³> dP/dX - U (theta H)_face`` of
    :func:`jfo_cell_residual`."""
    return _poiseuille_face_flux(pressure, film, spacing, eps) - entrainment * (
        jfo_couette_face_film(film, content, entrainment, spacing)
    )


def jfo_cell_balance(flux: np.ndarray, content_rate, spacing) -> np.ndarray:
    """:func:`jfo_cell_residual` from the face fluxes (:func:`jfo_face_flux`)."""
    return flux[1:] - flux[:-1] - cell_volumes(spacing) * content_rate[1:-1]


def _face_bands(c: np.ndarray, n: int) -> dict[int, np.ndarray]:
    """Node bands ``dR_i/dY_{i+o}`` (o = -2..2) from face partials ``c[f, k+1]``.

    ``c[f, k+1] = dPhi_f/dY_{f+k}`` for k = -1..2.
    """
    rows = slice(1, n - 1)
    right, left = c[1:], c[:-1]
    out = {o: np.zeros(n) for o in (-2, -1, 0, 1, 2)}
    # out[o][rows] = (0 + right[:, o + 1]) - left[:, o + 2], written in place: the same
    # operations (0 + x: a -0 becomes +0) as accumulating into a zero array
    np.subtract(0.0, left[:, 0], out=out[-2][rows])
    for o in (-1, 0, 1):
        np.subtract(np.add(0.0, right[:, o + 1]), left[:, o + 2], out=out[o][rows])
    np.add(0.0, right[:, 3], out=out[2][rows])
    out[-2][1] = 0.0
    out[2][n - 2] = 0.0
    return out


def jfo_cell_residual_bands(
    pressure,
    film,
    content,
    spacing: float,
    eps: float,
    entrainment: float,
    film_rate_coefficient: float,
) -> tuple[ReynoldsBands, dict[int, np.ndarray]]:
    """Exact banded Jacobian of :func:`jfo_cell_residual`: ``(d/dP, d/dH)`` and ``d/dtheta``.

    The Poiseuille part is that of :func:`cell_residual_bands` (no Couette or penalty term;
    its face partials summed with the Couette ones before the node bands are made, one
    :func:`_face_bands` for ``d/dH``); the Couette face partials of ``-U theta_up H_face``
    and the squeeze term ``-dX a0 theta_i H_i`` are added. Boundary rows: ``P = 0``
    (``dR/dP = 1``).
    """
    n = film.size
    faces = n - 1
    u = entrainment
    # dPhi_f/dH_{f+k}, column k+1: Poiseuille ...
    g, ch = _poiseuille_face_partials(pressure, film, spacing, eps)
    ct = np.zeros((faces, 4))  # dPhi_f/dtheta_{f+k}
    h_face = couette_face_film(film, u, spacing)
    r = upwind_weight(spacing, u) if np.ndim(spacing) == 1 else 0.5
    if u >= 0:  # ... and Couette
        up = content[:-1]
        ch[0, 1] -= u * up[0]
        ch[1:, 1] -= (1.0 + r) * u * up[1:]
        ch[1:, 0] += r * u * up[1:]
        ct[:, 1] = -u * h_face
    else:
        up = content[1:]
        ch[-1, 2] -= u * up[-1]
        ch[:-1, 2] -= (1.0 + r) * u * up[:-1]
        ch[:-1, 3] += r * u * up[:-1]
        ct[:, 2] = -u * h_face
    h, theta = _face_bands(ch, n), _face_bands(ct, n)
    rows = slice(1, n - 1)
    volumes = cell_volumes(spacing)
    h[0][rows] -= volumes * film_rate_coefficient * content[rows]
    theta[0][rows] -= volumes * film_rate_coefficient * film[rows]
    return ReynoldsBands(p=_pressure_bands(g, n), h=h), theta
