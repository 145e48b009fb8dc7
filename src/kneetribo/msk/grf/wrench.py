"""The wrench the ground must supply and its distribution over contact points (NumPy/SciPy).

See :mod:`kneetribo.msk.grf` for the method and references.
"""

from __future__ import annotations

import numpy as np

from kneetribo.errors import InputError
from kneetribo.msk.grf.settings import STANDARD_GRAVITY_M_S2, GrfSettings


def _smooth_step(x: np.ndarray) -> np.ndarray:
    """C¹ ramp: 0 for x ≤ 0, 1 for x ≥ 1, 3x² − 2x³ in between."""
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


def contact_strength(
    height_m: np.ndarray, speed_m_s: np.ndarray, settings: GrfSettings
) -> np.ndarray:
    """Strength (0–1) of contact points from their height above the floor and speed.

    The product of two smooth ramps, each 1 below its "full" and 0 above its "zero"
    threshold (Skals et al. 2017: strength "as a function of the distance to the ground
    and the velocity" so that contacts switch on and off without jumps in the forces).
    Points below the floor (negative height) have full strength.
    """
    h = np.asarray(height_m, dtype=float)
    v = np.asarray(speed_m_s, dtype=float)
    s_h = _smooth_step(
        (settings.height_zero_m - h) / (settings.height_zero_m - settings.height_full_m)
    )
    s_v = _smooth_step(
        (settings.speed_zero_m_s - v) / (settings.speed_zero_m_s - settings.speed_full_m_s)
    )
    return s_h * s_v


def _tangents(normal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    normal = np.asarray(normal, dtype=float)
    helper = np.array([1.0, 0.0, 0.0]) if abs(normal[0]) < 0.9 else np.array([0.0, 0.0, 1.0])
    t1 = helper - normal * (helper @ normal)
    t1 /= np.linalg.norm(t1)
    return t1, np.cross(normal, t1)


def distribute_wrench(
    points_m: np.ndarray,
    strength: np.ndarray,
    force_n: np.ndarray,
    moment_nm: np.ndarray,
    *,
    normal: np.ndarray,
    friction_coefficient: float,
    body_weight_n: float,
    regularisation: float = 0.02,
    moment_length_m: float = 0.1,
    max_point_force_bw: float = 2.0,
    toward_m: np.ndarray | None = None,
    alignment: float = 0.0,
) -> tuple[np.ndarray, np.ndarray]:
    """Contact forces that best supply a required wrench (one frame).

    Each point's force is a non-negative combination of the four edges
    ``n ± μ t1``, ``n ± μ t2`` of the friction pyramid, so it is unilateral and inside the
    (inscribed, linearised) friction cone by construction. The edge multipliers ``c`` solve

        min ‖D (A c − w)‖² + α² Σ (c_k / s_k)²,   0 ≤ c_k ≤ s_k F_max / 4,

    with ``A`` the map of ``c`` to the force and the moment about the points' centroid,
    ``D`` the scaling by body weight (and ``moment_length_m`` for moments), ``α`` the
    regularisation and ``s_k`` the strength of the point that edge belongs to (a weak
    point is expensive, and carries at most its share of ``max_point_force_bw``).

    Parameters
    ----------
    points_m : ndarray, shape (n, 3)
        Contact positions in ground [m] (on the floor).
    strength : ndarray, shape (n,)
        0–1; points with strength below 1e-6 carry nothing.
    force_n, moment_nm : ndarray, shape (3,)
        Required force [N] and moment about the ground origin [N·m].
    normal : ndarray, shape (3,)
        Upward floor normal.
    friction_coefficient : float
    body_weight_n : float
        Scale of the problem [N].
    regularisation, moment_length_m, max_point_force_bw : float
        See :class:`GrfSettings`.
    toward_m : ndarray, shape (3,), optional
        With ``alignment > 0``: each point's force component across the line from the point
        to ``toward_m`` (the mass centre) is penalised with weight ``alignment`` [1/BW].

    Returns
    -------
    forces : ndarray, shape (n, 3)
        Force on the foot at each point [N].
    residual : ndarray, shape (6,)
        Required minus supplied force [N] and moment about the ground origin [N·m].
    """
    from scipy.optimize import lsq_linear

    points_m = np.asarray(points_m, dtype=float)
    strength = np.asarray(strength, dtype=float)
    force_n = np.asarray(force_n, dtype=float)
    moment_nm = np.asarray(moment_nm, dtype=float)
    n_points = points_m.shape[0]
    forces = np.zeros((n_points, 3))
    active = np.flatnonzero(strength > 1e-6)
    if active.size == 0:
        return forces, np.concatenate([force_n, moment_nm])
    normal = np.asarray(normal, dtype=float)
    t1, t2 = _tangents(normal)
    mu = friction_coefficient
    edges = np.stack([normal + mu * t1, normal - mu * t1, normal + mu * t2, normal - mu * t2])
    # The moment about the active points' centroid keeps the columns well scaled.
    centre = points_m[active].mean(axis=0)
    target = np.concatenate([force_n, moment_nm - np.cross(centre, force_n)])
    columns = []
    for i in active:
        arm = points_m[i] - centre
        for e in edges:
            columns.append(np.concatenate([e, np.cross(arm, e)]))
    a = np.array(columns).T  # (6, 4 * n_active), in N per unit multiplier
    scale = np.array([1.0] * 3 + [1.0 / moment_length_m] * 3) / body_weight_n
    weights = np.repeat(strength[active], 4)
    # Unknowns in body weights: the balance rows are O(1), the penalty rows O(α).
    blocks = [scale[:, None] * a * body_weight_n, np.diag(regularisation / weights)]
    if toward_m is not None and alignment > 0:
        # Penalise each point's force component across the line to ``toward_m`` (the mass
        # centre): the legs push roughly along themselves, so in double support the
        # trailing foot pushes forward while the leading one brakes, which a plain
        # minimum-norm sharing would not produce (it avoids opposing shear forces).
        rows = np.zeros((3 * active.size, weights.size))
        for j, i in enumerate(active):
            u = np.asarray(toward_m, dtype=float) - points_m[i]
            u /= np.linalg.norm(u)
            across = np.eye(3) - np.outer(u, u)
            rows[3 * j : 3 * j + 3, 4 * j : 4 * j + 4] = alignment * across @ edges.T
        blocks.append(rows)
    lhs = np.vstack(blocks)
    rhs = np.concatenate([scale * target, np.zeros(lhs.shape[0] - 6)])
    upper = weights * max_point_force_bw / 4.0
    solution = lsq_linear(lhs, rhs, bounds=(np.zeros_like(upper), upper), method="bvls")
    c = solution.x * body_weight_n
    per_edge = c[:, None] * np.tile(edges, (active.size, 1))
    forces[active] = per_edge.reshape(active.size, 4, 3).sum(axis=1)
    supplied_force = forces.sum(axis=0)
    supplied_moment = np.cross(points_m, forces).sum(axis=0)
    return forces, np.concatenate([force_n - supplied_force, moment_nm - supplied_moment])


def foot_wrench(
    points_m: np.ndarray,
    forces_n: np.ndarray,
    *,
    normal: np.ndarray,
    floor_height_m: float,
    min_force_n: float = 1.0,
    fallback_point_m: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Resultant of point forces as force, centre of pressure and free torque.

    The centre of pressure p is the point of the floor plane about which the moment of the
    forces has no component in the floor plane; what remains is the free torque ``T n``.
    With M the moment about the origin and F the resultant: ``M − p × F = T n``.

    Returns
    -------
    force, cop, torque : ndarray, shape (3,)
        [N], [m] (on the floor), [N·m] (along ``normal``). Below ``min_force_n`` of
        normal force all three are zero except the CoP, which is ``fallback_point_m`` (or
        the mean of the points) projected on the floor.
    """
    normal = np.asarray(normal, dtype=float)
    force = np.asarray(forces_n, dtype=float).sum(axis=0)
    points_m = np.asarray(points_m, dtype=float)
    fn = float(force @ normal)
    if fn < min_force_n:
        base = points_m.mean(axis=0) if fallback_point_m is None else fallback_point_m
        cop = base - normal * (base @ normal - floor_height_m)
        return np.zeros(3), cop, np.zeros(3)
    moment = np.cross(points_m, forces_n).sum(axis=0)
    origin = normal * floor_height_m
    m0 = moment - np.cross(origin, force)  # moment about a point of the floor
    # p = origin + q with q ⟂ n: (M0 − q × F) ∥ n. The in-plane part gives
    # q = (n × M0) / (F·n) projected in the plane (a standard CoP formula, any floor tilt).
    q = np.cross(normal, m0) / fn
    q -= normal * (q @ normal)
    cop = origin + q
    torque = (m0 - np.cross(q, force)) @ normal * normal
    return force, cop, torque


def required_wrench(
    time_s: np.ndarray,
    com_m: np.ndarray,
    linear_momentum: np.ndarray,
    angular_momentum: np.ndarray,
    mass_kg: float,
    gravity_m_s2: np.ndarray = (0.0, -STANDARD_GRAVITY_M_S2, 0.0),
) -> tuple[np.ndarray, np.ndarray]:
    """External wrench the ground must supply, from the momentum rates (Newton–Euler).

    Parameters
    ----------
    time_s : ndarray, shape (n,)
    com_m : ndarray, shape (n, 3)
        Whole-body mass centre in ground [m].
    linear_momentum : ndarray, shape (n, 3)
        [kg·m/s].
    angular_momentum : ndarray, shape (n, 3)
        About the ground origin [kg·m²/s].
    mass_kg : float
    gravity_m_s2 : array-like, shape (3,)

    Returns
    -------
    force_n, moment_nm : ndarray, shape (n, 3)
        Ground force and its moment about the ground origin.
    """
    from scipy.interpolate import CubicSpline

    time_s = np.asarray(time_s, dtype=float)
    weight = float(mass_kg) * np.asarray(gravity_m_s2, dtype=float)
    dp = CubicSpline(time_s, np.asarray(linear_momentum, dtype=float), axis=0)(time_s, 1)
    dh = CubicSpline(time_s, np.asarray(angular_momentum, dtype=float), axis=0)(time_s, 1)
    force = dp - weight
    moment = dh - np.cross(np.asarray(com_m, dtype=float), weight)
    return force, moment


def fit_floor_height(
    heights_m: np.ndarray, speeds_m_s: np.ndarray, *, speed_max_m_s: float = 0.2
) -> float:
    """Floor height from contact points that are slow (in stance) [m].

    The 5th percentile of the heights of all points while slower than ``speed_max_m_s``:
    a foot in stance is still and its lowest points touch the floor; a percentile rather
    than the minimum so that one noisy frame does not set it.

    Raises
    ------
    InputError
        If no point is ever slow (no ground contact in the trial).
    """
    heights_m = np.asarray(heights_m, dtype=float)
    slow = np.asarray(speeds_m_s, dtype=float) < speed_max_m_s
    values = heights_m[slow & np.isfinite(heights_m)]
    if values.size < 3:
        raise InputError(
            "no ground contact: no foot contact point is ever slower than "
            f"{speed_max_m_s} m/s, so there is no stance to find the floor from"
        )
    return float(np.percentile(values, 5.0))


def lowpass(time_s: np.ndarray, values: np.ndarray, cutoff_hz: float | None) -> np.ndarray:
    """Zero-lag 4th-order Butterworth low-pass along axis 0 (2nd order, run both ways)."""
    from scipy.signal import butter, filtfilt

    values = np.asarray(values, dtype=float)
    if cutoff_hz is None or values.shape[0] < 16:
        return values.copy()
    rate = 1.0 / float(np.median(np.diff(time_s)))
    if cutoff_hz >= 0.5 * rate:
        return values.copy()
    b, a = butter(2, cutoff_hz / (0.5 * rate))
    return filtfilt(b, a, values, axis=0, padtype="odd", padlen=min(values.shape[0] - 1, 60))
