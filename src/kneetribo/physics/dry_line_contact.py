"""Dry frictionless line contact of a parabola on a discretised elastic body.

The check of an influence matrix against Hertz (half-space) or the bonded-layer theory
(:mod:`kneetribo.physics.layer_elasticity`): the pressure and the loaded width of a dry
contact, in Hertz units.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.linalg import solve


def dry_line_contact(
    matrix: np.ndarray, x: np.ndarray, load: float = 0.5 * math.pi, max_iterations: int = 500
) -> tuple[np.ndarray, float]:
    """Dry frictionless contact of a parabola ``X²/2`` on the discrete body ``matrix``.

    Finds ``P >= 0`` and ``H0`` with gap ``G = H0 + X²/2 + matrix @ P >= 0``, ``P G = 0`` and
    ``dX Σ P = load`` (cells; ``π/2`` is the Hertz load in Hertz units) by an active-set
    iteration (solve on the contact set, drop nodes with negative pressure, add nodes that
    penetrate; a few iterations from the Hertz guess ``|X| < 1``).

    Returns
    -------
    (numpy.ndarray, float)
        ``P`` at the nodes and the separation ``H0`` (in the datum of ``matrix``).
    """
    x = np.asarray(x, dtype=float)
    n = x.size
    dx = float(x[1] - x[0])
    active = np.abs(x) < 1.0
    rigid = 0.5 * x**2
    for _ in range(max_iterations):
        idx = np.flatnonzero(active)
        k = idx.size
        system = np.empty((k + 1, k + 1))
        system[:k, :k] = matrix[np.ix_(idx, idx)]
        system[:k, k] = 1.0
        system[k, :k] = dx
        system[k, k] = 0.0
        rhs = np.append(-rigid[idx], load)
        sol = solve(system, rhs)
        p_active, h0 = sol[:k], float(sol[k])
        if np.any(p_active < 0.0):
            active[idx[p_active < 0.0]] = False
            continue
        p = np.zeros(n)
        p[idx] = p_active
        gap = h0 + rigid + matrix @ p
        penetrating = (~active) & (gap < -1e-12 * max(1.0, float(np.max(np.abs(gap)))))
        if not np.any(penetrating):
            return p, h0
        active |= penetrating
    raise RuntimeError("dry_line_contact: active set did not converge")


def contact_half_width(x: np.ndarray, pressure: np.ndarray) -> float:
    """Half-width of the loaded cells: ``(X_last - X_first + dX)/2`` of the nodes with ``P > 0``."""
    x = np.asarray(x, dtype=float)
    loaded = np.flatnonzero(np.asarray(pressure) > 0.0)
    dx = float(x[1] - x[0])
    return 0.5 * (float(x[loaded[-1]] - x[loaded[0]]) + dx)
