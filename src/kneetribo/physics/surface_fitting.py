"""Sections of triangle surfaces and the circles fitted to them.

Plane sections of a triangle mesh and their envelopes; circles fitted algebraically (Kåsa)
and geometrically (:func:`scipy.optimize.least_squares`); the single circular arc through a
section's lowest point (:func:`fit_sagittal_arc`) and the local radius along an arc
(:func:`local_radius_profile`). The method is described in
:mod:`kneetribo.physics.implant_surfaces`.

References
----------
Kåsa, I. (1976). A circle fitting procedure and its error analysis. *IEEE Trans. Instrum.
Meas.* IM-25(1), 8–14.
Chernov, N. (2010). *Circular and Linear Regression: Fitting Circles and Lines by Least
Squares*, CRC Press (geometric fit).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares

from kneetribo.errors import InputError


def plane_section(vertices: np.ndarray, faces: np.ndarray, axis: int, offset: float) -> np.ndarray:
    """Segments where the plane ``coordinate[axis] = offset`` cuts the triangles.

    Returns
    -------
    numpy.ndarray, shape (k, 2, 3)
        End points of the ``k`` intersection segments.
    """
    vertices = np.asarray(vertices, dtype=float)
    distance = vertices[:, axis] - offset
    scale = float(np.ptp(vertices, axis=0).max()) or 1.0
    # A vertex exactly on the plane makes a triangle cut in a point; nudging the plane by a
    # negligible amount turns every such case into a proper crossing.
    if np.any(np.abs(distance) < 1e-12 * scale):
        offset = offset + 1e-9 * scale
        distance = vertices[:, axis] - offset
    d = distance[faces]  # (m, 3)
    positive = d > 0
    n_positive = positive.sum(axis=1)
    cut = (n_positive == 1) | (n_positive == 2)
    if not cut.any():
        return np.empty((0, 2, 3))
    tri = vertices[faces[cut]]  # (c, 3, 3)
    dc = d[cut]
    pc = positive[cut]
    # the lone vertex is on the other side from the two others
    lone = np.where(pc.sum(axis=1) == 1, np.argmax(pc, axis=1), np.argmin(pc, axis=1))
    rows = np.arange(len(lone))
    others = np.stack([(lone + 1) % 3, (lone + 2) % 3], axis=1)
    p_lone = tri[rows, lone]
    d_lone = dc[rows, lone]
    ends = []
    for k in range(2):
        p_other = tri[rows, others[:, k]]
        d_other = dc[rows, others[:, k]]
        t = d_lone / (d_lone - d_other)
        ends.append(p_lone + t[:, None] * (p_other - p_lone))
    return np.stack(ends, axis=1)


def section_points(segments: np.ndarray, plane_axes: tuple[int, int]) -> np.ndarray:
    """Distinct segment end points, projected on the two in-plane axes."""
    points = segments.reshape(-1, 3)[:, list(plane_axes)]
    if len(points) == 0:
        return points
    return np.unique(np.round(points, 12), axis=0)


def section_envelope(
    segments: np.ndarray, along: int, height: int, grid: np.ndarray, lower: bool
) -> np.ndarray:
    """Lowest (``lower``) or highest height of the section polyline at each grid position.

    NaN where no segment spans the grid position.
    """
    a0 = segments[:, 0, along][:, None]
    a1 = segments[:, 1, along][:, None]
    h0 = segments[:, 0, height][:, None]
    h1 = segments[:, 1, height][:, None]
    lo = np.minimum(a0, a1)
    hi = np.maximum(a0, a1)
    span = hi - lo
    inside = (grid[None, :] >= lo) & (grid[None, :] <= hi) & (span > 0)
    t = np.where(span > 0, (grid[None, :] - a0) / np.where(a1 - a0 == 0, 1.0, a1 - a0), 0.0)
    h = h0 + t * (h1 - h0)
    fill = np.inf if lower else -np.inf
    h = np.where(inside, h, fill)
    out = h.min(axis=0) if lower else h.max(axis=0)
    out[~np.isfinite(out)] = np.nan
    return out


# --------------------------------------------------------------------------------------------
# circle fits


@dataclass(frozen=True)
class CircleFit:
    """A circle fitted to points in a plane.

    Attributes
    ----------
    centre_m : tuple of float
        Centre (first, second in-plane coordinate) [m].
    radius_m : float
        Radius [m].
    rms_residual_m : float
        RMS of the geometric residuals (distance to the circle) [m].
    n_points : int
        Number of points fitted.
    """

    centre_m: tuple[float, float]
    radius_m: float
    rms_residual_m: float
    n_points: int


def fit_circle_algebraic(points: np.ndarray) -> CircleFit:
    """Kåsa's algebraic circle fit (linear least squares); a starting point for
    :func:`fit_circle`, biased toward small radii on short arcs with noise."""
    p = np.asarray(points, dtype=float)
    if len(p) < 3:
        raise ValueError("a circle fit needs at least three points")
    shift = p.mean(axis=0)  # conditioning: fit about the centroid
    q = p - shift
    a = np.column_stack([q[:, 0], q[:, 1], np.ones(len(q))])
    b = -(q[:, 0] ** 2 + q[:, 1] ** 2)
    (d, e, f), *_ = np.linalg.lstsq(a, b, rcond=None)
    centre = np.array([-d / 2.0, -e / 2.0])
    radius = float(np.sqrt(max(centre @ centre - f, 0.0)))
    residual = np.hypot(q[:, 0] - centre[0], q[:, 1] - centre[1]) - radius
    centre = centre + shift
    return CircleFit(
        (float(centre[0]), float(centre[1])),
        radius,
        float(np.sqrt(np.mean(residual**2))),
        len(p),
    )


def fit_circle(points: np.ndarray, initial: CircleFit | None = None) -> CircleFit:
    """Geometric least-squares circle fit: minimise the sum of squared distances to the circle.

    Parameters
    ----------
    points : numpy.ndarray, shape (k, 2)
        Points in a plane [m].
    initial : CircleFit, optional
        Starting circle; the algebraic fit by default.
    """
    p = np.asarray(points, dtype=float)
    start = initial if initial is not None else fit_circle_algebraic(p)
    shift = p.mean(axis=0)
    q = p - shift

    def residual(c: np.ndarray) -> np.ndarray:
        return np.hypot(q[:, 0] - c[0], q[:, 1] - c[1]) - c[2]

    def jacobian(c: np.ndarray) -> np.ndarray:
        # d/d(cx, cy, R) of |q - c| - R: minus the unit vector from the centre, and -1
        # (analytic: the finite-difference one cost a quarter of measuring DM's implant)
        dx, dy = q[:, 0] - c[0], q[:, 1] - c[1]
        distance = np.hypot(dx, dy)
        safe = np.where(distance > 0.0, distance, 1.0)  # a point at the centre: no direction
        return np.column_stack([-dx / safe, -dy / safe, -np.ones(len(q))])

    x0 = np.array([start.centre_m[0] - shift[0], start.centre_m[1] - shift[1], start.radius_m])
    result = least_squares(
        residual, x0, jac=jacobian, method="lm", xtol=1e-14, ftol=1e-14, gtol=1e-14
    )
    cx, cy, radius = result.x
    return CircleFit(
        (float(cx + shift[0]), float(cy + shift[1])),
        float(abs(radius)),
        float(np.sqrt(np.mean(result.fun**2))),
        len(p),
    )


def _arc_angles(points: np.ndarray, centre: tuple[float, float]) -> np.ndarray:
    """Angle [deg] of sagittal points about a centre: 0 straight down, positive posterior.

    In the knee frame (x anterior, y superior), posterior is ``-x``.
    """
    return np.degrees(np.arctan2(-(points[:, 0] - centre[0]), -(points[:, 1] - centre[1])))


@dataclass(frozen=True)
class ArcFit:
    """The circular arc through the lowest point of one sagittal section.

    Attributes
    ----------
    circle : CircleFit
        The geometric fit over the arc (centre in (AP, SI) of the knee frame).
    arc_deg : tuple of float
        Angular extent of the fitted points about the centre [deg]: 0 straight down,
        positive posterior.
    lowest_point_m : tuple of float
        (AP, SI) of the section's lowest point [m].
    """

    circle: CircleFit
    arc_deg: tuple[float, float]
    lowest_point_m: tuple[float, float]


def _select(points, fit, window, band_m):
    angles = _arc_angles(points, fit.centre_m)
    distance = np.hypot(points[:, 0] - fit.centre_m[0], points[:, 1] - fit.centre_m[1])
    keep = (
        (angles >= window[0]) & (angles <= window[1]) & (np.abs(distance - fit.radius_m) < band_m)
    )
    return points[keep], angles[keep]


def fit_sagittal_arc(
    points: np.ndarray,
    lowest_point: tuple[float, float],
    *,
    window_deg: tuple[float, float] | None = None,
    arc_tolerance_m: float = 5e-6,
    max_arc_half_angle_deg: float = 30.0,
    band_m: float = 1e-3,
) -> ArcFit:
    """Fit the circular arc through ``lowest_point`` of a sagittal section.

    Parameters
    ----------
    points : numpy.ndarray, shape (k, 2)
        Section points (AP, SI) in the knee frame [m].
    lowest_point : tuple of float
        (AP, SI) of the articulating surface's lowest point [m].
    window_deg : tuple of float, optional
        Fixed angular window (from straight down, positive posterior) [deg]. By default the
        arc is grown from ±5° while new points stay on the circle (see the module docstring).
    arc_tolerance_m : float
        Smallest distance from the current circle at which a new point stops the growth [m]
        (the facets of a fine STL mesh deviate by ~1 µm from the true surface).
    max_arc_half_angle_deg : float
        Largest angle on either side of straight down that the grown arc may reach [deg].
    band_m : float
        Points farther than this from the current circle are ignored [m] (other surfaces of
        a solid part, such as the bone side of a femoral component).

    Raises
    ------
    InputError
        If there are too few points near the lowest point for a fit.
    """
    points = np.asarray(points, dtype=float)
    x_low, y_low = lowest_point
    near = (np.abs(points[:, 0] - x_low) <= 6e-3) & (np.abs(points[:, 1] - y_low) <= band_m)
    if near.sum() < 4:
        raise InputError("too few surface points near the lowest point for a circle fit")
    fit = fit_circle(points[near])
    start = (-5.0, 5.0) if window_deg is None else tuple(map(float, window_deg))
    window = start
    for _ in range(3):  # settle the point selection on the fitted circle
        selected, _ = _select(points, fit, window, band_m)
        if len(selected) < 4:
            raise InputError("too few surface points in the fit window for a circle fit")
        fit = fit_circle(selected, fit)
    if window_deg is None:
        tolerance = max(arc_tolerance_m, 4.0 * fit.rms_residual_m)
        _, available = _select(points, fit, (-180.0, 180.0), band_m)
        frozen = [False, False]
        while not all(frozen):
            for side in (0, 1):
                if frozen[side]:
                    continue
                trial = list(window)
                trial[side] += 1.0 if side == 1 else -1.0
                reached_end = (
                    trial[1] > available.max() if side == 1 else trial[0] < available.min()
                )
                if abs(trial[side]) > max_arc_half_angle_deg or reached_end:
                    frozen[side] = True
                    continue
                # judge the new strip against the current circle before refitting, so that a
                # junction with the next arc of a J-curve is caught within a degree or two
                strip = (
                    (trial[side] - 1.0, trial[side]) if side == 1 else (trial[0], trial[0] + 1.0)
                )
                new_points, _ = _select(points, fit, strip, band_m)
                if len(new_points):
                    deviation = np.abs(
                        np.hypot(
                            new_points[:, 0] - fit.centre_m[0], new_points[:, 1] - fit.centre_m[1]
                        )
                        - fit.radius_m
                    ).max()
                    if deviation > tolerance:
                        frozen[side] = True
                        continue
                window = (trial[0], trial[1])
                candidate, _ = _select(points, fit, window, band_m)
                fit = fit_circle(candidate, fit)
    selected, angles = _select(points, fit, window, band_m)
    fit = fit_circle(selected, fit)
    return ArcFit(fit, (float(angles.min()), float(angles.max())), (float(x_low), float(y_low)))


def local_radius_profile(
    points: np.ndarray,
    centre: tuple[float, float],
    angles_deg: np.ndarray,
    *,
    half_window_deg: float = 5.0,
    outer: bool = True,
    band_m: float = 1e-3,
) -> list[tuple[float, float, float]]:
    """Local radius of a sagittal profile along its arc (the J-curve of a femoral condyle).

    For each angle, a circle is fitted to the points within ``half_window_deg`` (seen from
    ``centre``) that lie within ``band_m`` of the outermost (``outer``) or innermost point of
    that window, which keeps only the articulating side of a solid part.

    Returns
    -------
    list of (angle_deg, radius_m, rms_residual_m)
        Windows with fewer than six points are left out.
    """
    points = np.asarray(points, dtype=float)
    angles = _arc_angles(points, centre)
    distance = np.hypot(points[:, 0] - centre[0], points[:, 1] - centre[1])
    out = []
    for angle in np.asarray(angles_deg, dtype=float):
        inside = np.abs(angles - angle) <= half_window_deg
        if inside.sum() < 6:
            continue
        ref = distance[inside].max() if outer else distance[inside].min()
        keep = inside & (np.abs(distance - ref) <= band_m)
        if keep.sum() < 6:
            continue
        fit = fit_circle(points[keep])
        out.append((float(angle), fit.radius_m, fit.rms_residual_m))
    return out
