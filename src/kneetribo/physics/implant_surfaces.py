"""Measure a knee implant's articulating geometry from its triangle surfaces.

Pure NumPy/SciPy on vertex and face arrays (no file I/O). What is measured, per compartment:

- the **sagittal radius of the femoral condyle** ``R_f`` and of the **tibial dish** ``R_t``
  in the load-bearing region, with the circle centres and the RMS fit residuals;
- the **medial–lateral contact length** ``l`` of the line contact;
- the **condyle spacing** ``d``, the medial–lateral distance between the two compartments'
  contact centres (the lever arm of the medial/lateral load split).

Coordinates
-----------
All measurements are made in the *knee frame*: ``x`` anterior, ``y`` superior, ``z`` lateral.
For a left knee this frame is the mirror image of the right knee's (``z`` is lateral for both
sides), which keeps every formula side-independent. The mapping from the file's axes is an
input (:func:`axes_to_knee_frame`); the defaults fit the Sixth Grand Challenge (DM) implant
files, whose part frames are OpenSim body frames turned 180° about the vertical: ``x``
posterior (anterior = ``-x``), ``y`` superior, ``z`` medial for the right knee.

Method
------
1. *Compartments.* The medial–lateral mid-plane is the middle of the femoral component's
   bounding box (the intercondylar notch). In each half, the femoral vertices within 1 mm of
   that half's lowest point (the distal band) give a seed ML position ``z0``.
2. *Lowest points.* The sagittal section ``z = z0`` of each surface is cut from the triangles.
   The femoral lowest point is the lowest point of the section's lower envelope (the
   articulating side of the femoral component faces down); the tibial dish bottom is the
   lowest point of the insert section's upper envelope (its articulating side faces up).
3. *Contact length.* Frontal sections (``x`` = const) are cut through the femoral lowest
   point and through the dish bottom; the two profiles are brought into contact (shifted in
   ``y`` until they touch) with their ML positions as given in the files (the DM files share
   a common neutral frame). The contact length ``l`` is the ML extent of the connected
   interval around the first touching point over which the gap between the profiles stays
   below ``gap_tolerance_m``. The default, 0.25 mm, lies on the plateau of ``l(δ)``: the
   length is then bounded by the steep outer edge fillet and the intercondylar edge, whereas
   below ~0.15 mm it depends on small (0.05–0.15 mm) mismatches between the gently rising
   inner flanks of the two parts, and jumps. ``l`` for 0.1, 0.25, 0.5 and 1 mm is reported
   too. The compartment's contact centre ``z_c`` is the middle of that interval;
   ``d = |z_c,medial − z_c,lateral|``. Also reported: the femoral condyle's edge-to-edge width
   in the same frontal section (it includes the rounded edges, which never touch the insert)
   and the largest edge-to-edge width over frontal sections from 35 mm posterior of the
   lowest point up to it (the posterior condyles are wider than the distal ones).
4. *Sagittal radii.* ``n_slices`` sagittal sections are cut over the central
   ``slice_fraction`` of the contact interval. In each, a circle is fitted first
   algebraically (Kåsa: linear least squares on ``x² + y² + D x + E y + F = 0``), then
   geometrically (:func:`scipy.optimize.least_squares` on the distances to the circle). The
   fit starts on the points within ±5° of the lowest point (seen from the centre of a first
   fit to the points within 6 mm AP and 1 mm height of it) and the arc is grown 1° at a time
   on each side for as long as the points of the new 1° strip lie within
   ``max(arc_tolerance_m, 4 × the RMS residual of the starting fit)`` of the current circle
   (refitting after each step), up to
   ``max_arc_half_angle_deg``. This finds *the single circular arc through the lowest point*:
   on a multi-radius (J-curve) femoral condyle the growth stops at the junction with the next
   arc, and the reported arc extent says where that is. A fixed angular window can be given
   instead (``femur_window_deg``, ``tibia_window_deg``). Per compartment the median radius
   over the slices is reported, with the spread (max − min) over slices and the pooled RMS
   residual.
5. *J-curve.* On the central slice, the local femoral radius is fitted in ±5° windows about
   the distal arc's centre every 10° of arc; a point of the femoral surface at arc angle φ
   (from straight down, positive posterior) is the one that touches a level tibia at φ of
   flexion.

The surfaces should be the articulating ones (such as the Grand Challenge ``*_contact.stl``);
a whole femoral component works too (its bone side is far from the fitted circles), a whole
tibial insert does not (its rim lies lower than the dish bottom), which is reported as an
error.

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

#: Sides understood everywhere in stage 2.
SIDES = ("right", "left")

_AXIS_INDEX = {"x": 0, "y": 1, "z": 2}


def default_medial_axis(side: str) -> str:
    """Medial direction of the DM-style implant files for a knee side.

    The Grand Challenge part frames are OpenSim body frames (``z`` to the subject's right)
    turned 180° about the vertical, so ``+z`` points to the subject's left: medial for a right
    knee, lateral for a left one.
    """
    _check_side(side)
    return "+z" if side == "right" else "-z"


def _check_side(side: str) -> None:
    if side not in SIDES:
        raise InputError(f"side must be 'right' or 'left', not {side!r}")


def _axis_vector(spec: str, role: str) -> np.ndarray:
    text = spec.strip().lower()
    if len(text) == 1:
        text = "+" + text
    if len(text) != 2 or text[0] not in "+-" or text[1] not in _AXIS_INDEX:
        raise InputError(f"{role} axis must be one of +x, -x, +y, -y, +z, -z, not {spec!r}")
    vector = np.zeros(3)
    vector[_AXIS_INDEX[text[1]]] = 1.0 if text[0] == "+" else -1.0
    return vector


def axes_to_knee_frame(
    anterior: str = "-x", superior: str = "+y", medial: str = "+z"
) -> np.ndarray:
    """Matrix ``S`` with ``v_knee = S @ v_file`` (knee frame: x anterior, y superior, z lateral).

    Parameters
    ----------
    anterior, superior, medial : str
        The file axis that points anterior, superior and medial, e.g. ``"-x"``.

    Raises
    ------
    InputError
        If an axis is malformed or two roles share a file axis.
    """
    rows = [
        _axis_vector(anterior, "anterior"),
        _axis_vector(superior, "superior"),
        -_axis_vector(medial, "medial"),
    ]
    matrix = np.vstack(rows)
    if not np.allclose(np.abs(matrix).sum(axis=0), 1.0):
        raise InputError(
            f"anterior {anterior!r}, superior {superior!r} and medial {medial!r} must name "
            "three different file axes"
        )
    return matrix


def infer_length_unit(*vertex_arrays: np.ndarray) -> str:
    """Guess whether implant coordinates are in metres or millimetres from their size.

    A knee implant is 40–100 mm across: a largest bounding-box extent between 5 mm and
    0.5 m means metres if written as 0.005–0.5, millimetres if written as 5–500.

    Raises
    ------
    InputError
        If the extent fits neither (give the unit explicitly).
    """
    extent = max(float(np.ptp(np.asarray(v), axis=0).max()) for v in vertex_arrays)
    if 0.005 <= extent <= 0.5:
        return "m"
    if 5.0 <= extent <= 500.0:
        return "mm"
    raise InputError(
        f"cannot infer the length unit from a largest extent of {extent:g} "
        "(expected 0.005–0.5 for metres or 5–500 for millimetres); give the unit explicitly"
    )


_UNIT_SCALE = {"m": 1.0, "mm": 1e-3}


def length_unit_scale(unit: str) -> float:
    """Factor from ``unit`` ("m" or "mm") to metres."""
    try:
        return _UNIT_SCALE[unit]
    except KeyError:
        raise InputError(f"length unit must be 'm', 'mm' or 'auto', not {unit!r}") from None


# --------------------------------------------------------------------------------------------
# sections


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


def _section_points(segments: np.ndarray, plane_axes: tuple[int, int]) -> np.ndarray:
    """Distinct segment end points, projected on the two in-plane axes."""
    points = segments.reshape(-1, 3)[:, list(plane_axes)]
    if len(points) == 0:
        return points
    return np.unique(np.round(points, 12), axis=0)


def _envelope(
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

    x0 = np.array([start.centre_m[0] - shift[0], start.centre_m[1] - shift[1], start.radius_m])
    result = least_squares(residual, x0, method="lm", xtol=1e-14, ftol=1e-14, gtol=1e-14)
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


# --------------------------------------------------------------------------------------------
# the whole implant


@dataclass(frozen=True)
class SurfaceRadius:
    """Sagittal radius of one surface in one compartment (median over sagittal slices).

    Attributes
    ----------
    radius_m : float
        Median radius over the slices [m].
    spread_m : float
        Max − min of the slice radii [m].
    rms_residual_m : float
        RMS geometric residual pooled over all slices' fitted points [m].
    centre_m : tuple of float
        Median circle centre (AP, SI, ML) in the knee frame [m].
    arc_deg : tuple of float
        Median angular extent of the fitted arcs [deg] (0 straight down, positive posterior).
    n_slices : int
        Number of sagittal slices fitted.
    slice_radii_m : tuple of float
        Radius of each slice [m].
    """

    radius_m: float
    spread_m: float
    rms_residual_m: float
    centre_m: tuple[float, float, float]
    arc_deg: tuple[float, float]
    n_slices: int
    slice_radii_m: tuple[float, ...]


@dataclass(frozen=True)
class CompartmentMeasurement:
    """Geometry of one compartment (knee frame, metres).

    Attributes
    ----------
    compartment : str
        ``"medial"`` or ``"lateral"``.
    femur, tibia : SurfaceRadius
        Sagittal radius of the femoral condyle (convex) and of the tibial dish (concave; the
        radius is a positive number and the dish centre lies above the dish).
    contact_length_m : float
        ML length over which the seated profiles are closer than the gap tolerance [m].
    contact_interval_m : tuple of float
        ML (lateral-positive) coordinates of the ends of that interval [m].
    femur_condyle_width_m : float
        Edge-to-edge ML width of the femoral condyle's surface in the same frontal section [m].
    femur_condyle_max_width_m, femur_condyle_max_width_ap_m : float
        Largest edge-to-edge width of the condyle over frontal sections 1 mm apart from 35 mm
        posterior of the lowest point up to it (anterior of it the intercondylar notch closes
        into the trochlea), and the AP position of that section [m].
    contact_length_by_gap_m : tuple of (gap_m, length_m)
        The contact length for several gap tolerances (its sensitivity to the definition).
    femur_lowest_point_m, tibia_lowest_point_m : tuple of float
        (AP, SI, ML) of the femoral lowest point and of the dish bottom [m].
    femur_radius_profile : tuple of (angle_deg, radius_m, rms_residual_m)
        Local femoral radius along the arc (J-curve); angle = flexion angle at which that
        part of the condyle touches a level tibia.
    """

    compartment: str
    femur: SurfaceRadius
    tibia: SurfaceRadius
    contact_length_m: float
    contact_interval_m: tuple[float, float]
    femur_condyle_width_m: float
    femur_condyle_max_width_m: float
    femur_condyle_max_width_ap_m: float
    contact_length_by_gap_m: tuple[tuple[float, float], ...]
    femur_lowest_point_m: tuple[float, float, float]
    tibia_lowest_point_m: tuple[float, float, float]
    femur_radius_profile: tuple[tuple[float, float, float], ...]


@dataclass(frozen=True)
class ImplantMeasurement:
    """Result of :func:`measure_implant`.

    Attributes
    ----------
    medial, lateral : CompartmentMeasurement
    condyle_spacing_m : float
        ML distance between the two compartments' contact centres [m].
    length_unit : str
        Unit of the input coordinates (``"m"`` or ``"mm"``).
    length_unit_inferred : bool
        Whether the unit was inferred from the coordinate magnitudes.
    side : str
    to_knee_frame : tuple
        Rows of the matrix from file axes to the knee frame.
    gap_tolerance_m : float
    """

    medial: CompartmentMeasurement
    lateral: CompartmentMeasurement
    condyle_spacing_m: float
    length_unit: str
    length_unit_inferred: bool
    side: str
    to_knee_frame: tuple[tuple[float, float, float], ...]
    gap_tolerance_m: float


def _lowest_on_section(segments, lower, grid_step=2e-4):
    """(AP, SI) of the lowest point of a sagittal section's lower/upper envelope."""
    if len(segments) == 0:
        return None
    ap = segments[..., 0]
    grid = np.arange(ap.min(), ap.max() + grid_step, grid_step)
    env = _envelope(segments, 0, 1, grid, lower=lower)
    if np.all(np.isnan(env)):
        return None
    i = int(np.nanargmin(env))
    return float(grid[i]), float(env[i])


def _run_around(mask: np.ndarray, index: int) -> tuple[int, int]:
    """First and last index of the run of True values in ``mask`` that contains ``index``."""
    lo = index
    while lo > 0 and mask[lo - 1]:
        lo -= 1
    hi = index
    while hi < len(mask) - 1 and mask[hi + 1]:
        hi += 1
    return lo, hi


def _crossing(grid, values, i_in, i_out, level):
    """Grid position where ``values`` crosses ``level`` between two neighbouring indices."""
    if i_out < 0 or i_out >= len(grid) or not np.isfinite(values[i_out]):
        return float(grid[i_in])
    v0, v1 = values[i_in], values[i_out]
    t = (level - v0) / (v1 - v0) if v1 != v0 else 0.0
    return float(grid[i_in] + t * (grid[i_out] - grid[i_in]))


#: Gap tolerances for which the contact length is also reported [m].
REPORTED_GAP_TOLERANCES_M = (1e-4, 2.5e-4, 5e-4, 1e-3)


def _contact_interval(grid, gap, gap_in, i_touch, delta):
    """ML ends of the connected interval around ``i_touch`` where the gap is within ``delta``."""
    level = gap_in[i_touch] + delta
    i0, i1 = _run_around(gap_in <= level, i_touch)
    return _crossing(grid, gap, i0, i0 - 1, level), _crossing(grid, gap, i1, i1 + 1, level)


def _widest_condyle_section(fv, ff, ap_lowest, z_seed, z_mid, step=1e-4, margin=2e-3):
    """(AP, width) of the widest frontal section of one femoral condyle.

    Sections whose condyle run comes within ``margin`` of the ML mid-plane (where the
    condyles have merged into the trochlea) are skipped.
    """
    best = (float(ap_lowest), 0.0)
    for ap in ap_lowest + np.arange(-35e-3, 1e-9, 1e-3):
        segments = plane_section(fv, ff, 0, float(ap))
        if len(segments) == 0:
            continue
        grid = np.arange(segments[..., 2].min(), segments[..., 2].max() + step, step)
        profile = np.isfinite(_envelope(segments, 2, 1, grid, lower=True))
        i_seed = int(np.argmin(np.abs(grid - z_seed)))
        if not profile[i_seed]:
            continue
        i0, i1 = _run_around(profile, i_seed)
        if (
            np.sign(grid[i0] - z_mid) != np.sign(grid[i1] - z_mid)
            or min(abs(grid[i0] - z_mid), abs(grid[i1] - z_mid)) < margin
        ):
            continue
        # a run that touches its section's end may continue beyond it: still a lower bound
        width = float(grid[i1] - grid[i0])
        if width > best[1]:
            best = (float(ap), width)
    return best


def measure_implant(
    femur_vertices: np.ndarray,
    femur_faces: np.ndarray,
    tibia_vertices: np.ndarray,
    tibia_faces: np.ndarray,
    *,
    side: str = "right",
    units: str = "auto",
    anterior_axis: str = "-x",
    superior_axis: str = "+y",
    medial_axis: str | None = None,
    gap_tolerance_m: float = 2.5e-4,
    n_slices: int = 5,
    slice_fraction: float = 0.5,
    arc_tolerance_m: float = 5e-6,
    max_arc_half_angle_deg: float = 30.0,
    femur_window_deg: tuple[float, float] | None = None,
    tibia_window_deg: tuple[float, float] | None = None,
) -> ImplantMeasurement:
    """Measure radii, contact lengths and condyle spacing of a femoral component on an insert.

    The method is described in the module docstring.

    Parameters
    ----------
    femur_vertices, femur_faces : numpy.ndarray
        Femoral component (articulating surface, or the whole part) in its file frame.
    tibia_vertices, tibia_faces : numpy.ndarray
        Tibial insert, in a frame that shares the femoral file frame's axes and ML origin.
    side : {"right", "left"}
    units : {"auto", "m", "mm"}
        Unit of the coordinates; ``"auto"`` infers it (:func:`infer_length_unit`).
    anterior_axis, superior_axis, medial_axis : str
        File axes pointing anterior, superior and medial; ``medial_axis=None`` takes
        :func:`default_medial_axis` of ``side``.
    gap_tolerance_m : float
        Gap below which the seated frontal profiles count as in contact [m].
    n_slices : int
        Sagittal slices per compartment.
    slice_fraction : float
        Fraction of the contact interval (centred) that the slices span.
    arc_tolerance_m, max_arc_half_angle_deg : float
        Arc-growth settings, see :func:`fit_sagittal_arc`.
    femur_window_deg, tibia_window_deg : tuple of float, optional
        Fixed angular fit windows instead of the grown arc.

    Returns
    -------
    ImplantMeasurement

    Raises
    ------
    InputError
        For bad axes, units or settings, or a surface in which a compartment, a lowest point
        or a concave dish cannot be found.
    """
    _check_side(side)
    if not gap_tolerance_m > 0:
        raise InputError(f"gap tolerance must be positive, not {gap_tolerance_m}")
    if n_slices < 1:
        raise InputError(f"the number of sagittal slices must be at least 1, not {n_slices}")
    if not 0 <= slice_fraction <= 1:
        raise InputError(f"slice fraction must be within [0, 1], not {slice_fraction}")
    to_knee = axes_to_knee_frame(
        anterior_axis, superior_axis, medial_axis or default_medial_axis(side)
    )
    inferred = units == "auto"
    unit = infer_length_unit(femur_vertices, tibia_vertices) if inferred else units
    scale = length_unit_scale(unit)
    fv = np.asarray(femur_vertices, dtype=float) @ to_knee.T * scale
    tv = np.asarray(tibia_vertices, dtype=float) @ to_knee.T * scale
    ff = np.asarray(femur_faces, dtype=np.int64)
    tf = np.asarray(tibia_faces, dtype=np.int64)

    z_mid = 0.5 * (fv[:, 2].min() + fv[:, 2].max())
    results = {}
    for name, sign in (("lateral", 1.0), ("medial", -1.0)):
        results[name] = _measure_compartment(
            name,
            fv,
            ff,
            tv,
            tf,
            in_half=lambda z, s=sign: s * (z - z_mid) > 0,
            z_mid=z_mid,
            gap_tolerance_m=gap_tolerance_m,
            n_slices=n_slices,
            slice_fraction=slice_fraction,
            arc_tolerance_m=arc_tolerance_m,
            max_arc_half_angle_deg=max_arc_half_angle_deg,
            femur_window_deg=femur_window_deg,
            tibia_window_deg=tibia_window_deg,
        )
    medial, lateral = results["medial"], results["lateral"]
    centre_med = 0.5 * sum(medial.contact_interval_m)
    centre_lat = 0.5 * sum(lateral.contact_interval_m)
    return ImplantMeasurement(
        medial=medial,
        lateral=lateral,
        condyle_spacing_m=float(abs(centre_lat - centre_med)),
        length_unit=unit,
        length_unit_inferred=inferred,
        side=side,
        to_knee_frame=tuple(tuple(float(v) for v in row) for row in to_knee),
        gap_tolerance_m=float(gap_tolerance_m),
    )


def _measure_compartment(
    name,
    fv,
    ff,
    tv,
    tf,
    *,
    in_half,
    z_mid,
    gap_tolerance_m,
    n_slices,
    slice_fraction,
    arc_tolerance_m,
    max_arc_half_angle_deg,
    femur_window_deg,
    tibia_window_deg,
) -> CompartmentMeasurement:
    half = in_half(fv[:, 2])
    if not half.any():
        raise InputError(f"no femoral condyle surface on the {name} side")
    y_low = fv[half, 1].min()
    band = half & (fv[:, 1] <= y_low + 1e-3)
    z0 = float(np.median(fv[band, 2]))

    f_low = _lowest_on_section(plane_section(fv, ff, 2, z0), lower=True)
    t_section = plane_section(tv, tf, 2, z0)
    t_low = _lowest_on_section(t_section, lower=False)
    if f_low is None:
        raise InputError(f"the {name} sagittal section misses the femoral surface")
    if t_low is None:
        raise InputError(f"the {name} sagittal section misses the tibial surface")
    ap_ends = (t_section[..., 0].min(), t_section[..., 0].max())
    if min(abs(t_low[0] - ap_ends[0]), abs(t_low[0] - ap_ends[1])) < 1e-3:
        raise InputError(
            f"the {name} tibial surface has no dish: its lowest point is at its AP edge "
            "(a convex or flat surface, or a whole insert whose rim is lower than the dish); "
            "only concave (conforming) dishes are supported"
        )

    # frontal sections through the femoral lowest point and the dish bottom, seated
    f_front = plane_section(fv, ff, 0, f_low[0])
    t_front = plane_section(tv, tf, 0, t_low[0])
    if len(f_front) == 0 or len(t_front) == 0:
        raise InputError(f"the {name} frontal section misses a surface")
    step = 2e-5
    lo = min(f_front[..., 2].min(), t_front[..., 2].min())
    hi = max(f_front[..., 2].max(), t_front[..., 2].max())
    grid = np.arange(lo, hi + step, step)
    yf = _envelope(f_front, 2, 1, grid, lower=True)
    yt = _envelope(t_front, 2, 1, grid, lower=False)
    gap = yf - yt
    usable = np.isfinite(gap) & in_half(grid)
    if not usable.any():
        raise InputError(f"the {name} femoral and tibial surfaces do not overlap medio-laterally")
    gap_in = np.where(usable, gap, np.inf)
    i_touch = int(np.argmin(gap_in))
    z_lo, z_hi = _contact_interval(grid, gap, gap_in, i_touch, gap_tolerance_m)
    by_gap = tuple(
        (
            float(delta),
            float(np.subtract(*_contact_interval(grid, gap, gap_in, i_touch, delta)[::-1])),
        )
        for delta in REPORTED_GAP_TOLERANCES_M
    )
    f0, f1 = _run_around(np.isfinite(yf), i_touch)
    condyle_width = float(grid[f1] - grid[f0])
    widest = _widest_condyle_section(fv, ff, f_low[0], float(grid[i_touch]), z_mid)
    z_c = 0.5 * (z_lo + z_hi)
    length = z_hi - z_lo

    offsets = np.linspace(-0.5, 0.5, n_slices) * slice_fraction * length if n_slices > 1 else [0.0]
    slices = [z_c + float(o) for o in offsets]
    femur = _surface_radius(
        fv,
        ff,
        slices,
        lower=True,
        window_deg=femur_window_deg,
        arc_tolerance_m=arc_tolerance_m,
        max_arc_half_angle_deg=max_arc_half_angle_deg,
        name=f"{name} femoral",
    )
    tibia = _surface_radius(
        tv,
        tf,
        slices,
        lower=False,
        window_deg=tibia_window_deg,
        arc_tolerance_m=arc_tolerance_m,
        max_arc_half_angle_deg=max_arc_half_angle_deg,
        name=f"{name} tibial",
    )
    t_bottom = _lowest_on_section(plane_section(tv, tf, 2, z_c), lower=False)
    f_bottom = _lowest_on_section(plane_section(fv, ff, 2, z_c), lower=True)
    if not tibia.centre_m[1] > t_bottom[1]:
        raise InputError(
            f"the {name} tibial surface is convex in the sagittal plane; only concave "
            "(conforming) dishes are supported"
        )
    central = _section_points(plane_section(fv, ff, 2, z_c), (0, 1))
    profile = local_radius_profile(
        central, femur.centre_m[:2], np.arange(-30.0, 101.0, 10.0), outer=True
    )
    return CompartmentMeasurement(
        compartment=name,
        femur=femur,
        tibia=tibia,
        contact_length_m=float(length),
        contact_interval_m=(float(z_lo), float(z_hi)),
        femur_condyle_width_m=condyle_width,
        femur_condyle_max_width_m=widest[1],
        femur_condyle_max_width_ap_m=widest[0],
        contact_length_by_gap_m=by_gap,
        femur_lowest_point_m=(f_bottom[0], f_bottom[1], z_c),
        tibia_lowest_point_m=(t_bottom[0], t_bottom[1], z_c),
        femur_radius_profile=tuple(profile),
    )


def _surface_radius(
    vertices, faces, slices, *, lower, window_deg, arc_tolerance_m, max_arc_half_angle_deg, name
) -> SurfaceRadius:
    fits = []
    squared = []
    for z in slices:
        segments = plane_section(vertices, faces, 2, z)
        low = _lowest_on_section(segments, lower=lower)
        if low is None:
            raise InputError(f"the {name} sagittal section at ML {z * 1e3:.1f} mm is empty")
        points = _section_points(segments, (0, 1))
        try:
            arc = fit_sagittal_arc(
                points,
                low,
                window_deg=window_deg,
                arc_tolerance_m=arc_tolerance_m,
                max_arc_half_angle_deg=max_arc_half_angle_deg,
            )
        except InputError as exc:
            raise InputError(
                f"the {name} sagittal section at ML {z * 1e3:.1f} mm: {exc} (the measurement "
                "needs the articulating surface; a whole part whose rim lies lower than the "
                "dish, like a complete tibial insert, is not supported)"
            ) from exc
        fits.append((z, arc))
        squared.append(arc.circle.rms_residual_m**2 * arc.circle.n_points)
    radii = np.array([a.circle.radius_m for _, a in fits])
    n_total = sum(a.circle.n_points for _, a in fits)
    return SurfaceRadius(
        radius_m=float(np.median(radii)),
        spread_m=float(radii.max() - radii.min()),
        rms_residual_m=float(np.sqrt(sum(squared) / n_total)),
        centre_m=(
            float(np.median([a.circle.centre_m[0] for _, a in fits])),
            float(np.median([a.circle.centre_m[1] for _, a in fits])),
            float(np.median(slices)),
        ),
        arc_deg=(
            float(np.median([a.arc_deg[0] for _, a in fits])),
            float(np.median([a.arc_deg[1] for _, a in fits])),
        ),
        n_slices=len(fits),
        slice_radii_m=tuple(float(r) for r in radii),
    )
