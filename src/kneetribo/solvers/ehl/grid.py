"""Grids and domains of the line contact: the graded and core grids, the steady domain
fitted to Moes' load parameter, and the automatic grid choice of a transient run
(docs/solver.md, "Accuracy per node", "Automatic grid").
"""

from __future__ import annotations

import math

import numpy as np

from kneetribo.physics import film_thickness

#: Steady domain: inlet length in pressure-zone widths (docs/solver.md, "Tuning constants").
DOMAIN_INLET_ZONES = 20.0

#: Steady domain: outlet length in pressure-zone widths (docs/solver.md, "Tuning constants").
DOMAIN_OUTLET_ZONES = 4.0

#: Steady domain: shortest inlet (in a) (docs/solver.md, "Tuning constants").
DOMAIN_MIN_INLET = 1.5

#: Steady domain: shortest outlet (in a) (docs/solver.md, "Tuning constants").
DOMAIN_MIN_OUTLET = 1.25

#: Graded grid: edge clustering width / H_c^(2/3) (docs/solver.md, "Tuning constants").
GRID_EDGE_SCALE = 0.5

#: Graded grid: exponent of the node density (docs/solver.md, "Tuning constants").
GRID_EXPONENT = 1.25

#: Graded grid: outlet edge scale, times the inlet's (docs/solver.md, "Tuning constants").
GRID_OUTLET_FACTOR = 4.0

#: Graded grid: equidistribution samples per node (docs/solver.md, "Tuning constants").
GRID_SAMPLES_PER_NODE = 20

#: Core grid: half-width of the uniform core (in a) (docs/solver.md, "Tuning constants").
CORE_GRID_HALF_WIDTH = 1.2

#: Core grid: share of the cells in the core (docs/solver.md, "Tuning constants").
CORE_GRID_CELL_FRACTION = 0.7


def steady_domain(moes_load: float, film_floor: float = 0.0) -> tuple[float, float]:
    """Domain ``(X_start, X_end)`` in Hertz half-widths for a steady solve at Moes' ``M``.

    With Moes' central film ``H_c = pi H_Moes(M) / (8 M)`` in Hertz units (``h R / a²``),
    or ``film_floor`` (Hertz units) if larger — a rough contact's film is set by the
    roughness — the rigid pressure-zone width is ``z = sqrt(2 H_c)``; the domain is
    ``[-max(DOMAIN_MIN_INLET, 1 + DOMAIN_INLET_ZONES z), max(DOMAIN_MIN_OUTLET,
    1 + DOMAIN_OUTLET_ZONES z)]`` for entrainment in +x: [-35.5, 7.9] at M = 1,
    [-8.2, 2.5] at M = 10, [-2.8, 1.4] at M = 100, [-1.6, 1.25] at M = 590 and
    [-1.5, 1.25] from M ≈ 700 up (smooth).
    """
    if not moes_load > 0:
        raise ValueError(f"Moes' load parameter must be > 0, got {moes_load}")
    h_c = math.pi * film_thickness.moes_central_film_dimensionless(moes_load) / (8.0 * moes_load)
    zone = math.sqrt(2.0 * max(h_c, film_floor))
    return (
        -max(DOMAIN_MIN_INLET, 1.0 + DOMAIN_INLET_ZONES * zone),
        max(DOMAIN_MIN_OUTLET, 1.0 + DOMAIN_OUTLET_ZONES * zone),
    )


def graded_grid(
    nodes: int, start: float, end: float, film: float, edges: tuple[float, float] = (1.0, 1.0)
) -> np.ndarray:
    """Nodes on ``[start, end]`` (Hertz half-widths) clustered at the Hertz edges ``X = ±1``.

    The node density is ``max((l_in + |X + 1|)^-a, (l_out + |X - 1|)^-a)``, ``a =``
    :data:`GRID_EXPONENT`, with ``l_in = GRID_EDGE_SCALE film^(2/3)`` (``film``: the central
    film in Hertz units, ``h R/a²``) and ``l_out = GRID_OUTLET_FACTOR l_in`` when the domain
    is longer on the -x side (the inlet side of a steady solve with ``u > 0``), ``l_in``
    on a domain symmetric about 0; equidistributed over ``nodes`` nodes, both ends and
    ``X = 0`` (where the central film is reported) included. A thick film (low M, ``l`` ≳ 1)
    gives a mildly graded grid, a thin one a grid with spacing ~``0.05 l`` at the inlet
    edge at 201 nodes. The grid of the mirrored domain is the mirror image, to the bit (the
    construction runs on the orientation with the longer side first).

    ``edges = (inner, outer)`` other than ``(1, 1)``: the Hertz edges of a transient run
    range over ``inner <= |X| <= outer`` (its smallest and largest load's half-widths);
    the density is then ``(l + d)^-a`` with ``d`` the distance to that band on the same
    side of ``X = 0`` (``l_in`` for ``X < 0``, ``l_out`` else): flat over the band,
    falling away from it.
    """
    if end > -start:  # build on the mirrored domain and mirror back
        return -graded_grid(nodes, -end, -start, film, edges)[::-1]
    scale = max(GRID_EDGE_SCALE * max(film, 0.0) ** (2.0 / 3.0), 1e-12)
    outlet_scale = scale * (GRID_OUTLET_FACTOR if end < -start else 1.0)
    # samples for the equidistribution: uniform, plus geometric towards each edge (they
    # must resolve the density peak of width ~scale)
    samples = GRID_SAMPLES_PER_NODE * nodes
    offsets = np.geomspace(1e-3 * scale, end - start, samples)
    inner, outer = edges
    band = (inner, outer) != (1.0, 1.0)
    samples_at = [
        np.linspace(start, 0.0, samples + 1),
        np.linspace(0.0, end, samples + 1),
        -1.0 - offsets,
        -1.0 + offsets,
        1.0 - offsets,
        1.0 + offsets,
        [-1.0, 1.0],
    ]
    if band:  # ... and towards each end of the band of edges
        for edge in (-outer, -inner, inner, outer):
            samples_at += [edge - offsets, edge + offsets, [edge]]
    sample = np.concatenate(samples_at)
    sample = np.unique(sample[(sample >= start) & (sample <= end)])
    if band:
        # the distance to the band inner <= |X| <= outer on the same side of X = 0
        distance = np.maximum(np.abs(sample) - outer, 0.0) + np.maximum(inner - np.abs(sample), 0.0)
        density = np.where(
            sample < 0.0,
            (scale + distance) ** -GRID_EXPONENT,
            (outlet_scale + distance) ** -GRID_EXPONENT,
        )
    else:
        density = np.maximum(
            (scale + np.abs(sample + 1.0)) ** -GRID_EXPONENT,
            (outlet_scale + np.abs(sample - 1.0)) ** -GRID_EXPONENT,
        )
    cumulative = np.concatenate(
        [[0.0], np.cumsum(0.5 * (density[1:] + density[:-1]) * np.diff(sample))]
    )
    at_zero = cumulative[int(np.searchsorted(sample, 0.0))]
    left = min(max(int(round((nodes - 1) * at_zero / cumulative[-1])), 1), nodes - 2)
    x = np.concatenate(
        [
            np.interp(np.linspace(0.0, at_zero, left + 1), cumulative, sample),
            np.interp(np.linspace(at_zero, cumulative[-1], nodes - left), cumulative, sample)[1:],
        ]
    )
    x[0], x[left], x[-1] = start, 0.0, end
    return x


def core_grid(
    nodes: int,
    start: float,
    end: float,
    core_half_width: float = CORE_GRID_HALF_WIDTH,
    core_fraction: float = CORE_GRID_CELL_FRACTION,
) -> np.ndarray:
    """Nodes on ``[start, end]`` (Hertz half-widths): uniform over the core, stretched outside.

    ``round(core_fraction (nodes - 1))`` cells (made even, so that ``X = 0`` is a node) of
    equal width ``d`` cover ``[-c, c]``, ``c = core_half_width`` (clipped to the domain);
    the remaining cells are shared between the two outer parts in proportion to their
    lengths, each a geometric progression starting from ``d`` at the core edge and ending
    exactly at the domain end (the growth ratio solved for; uniform ``d`` if the outer part
    is no longer than its cells at ``d``: then the core absorbs the rest). The spacing is
    continuous at the core edges, and the grid of a symmetric domain is symmetric.
    """
    from scipy.optimize import brentq

    lo, hi = max(start, -core_half_width), min(end, core_half_width)
    cells = nodes - 1
    left_len, right_len = lo - start, end - hi
    core_cells = int(round(core_fraction * cells))
    core_cells = min(max(2, core_cells - core_cells % 2), cells)
    outer = cells - core_cells
    if left_len + right_len <= 0.0 or outer == 0:
        return np.linspace(start, end, nodes)
    n_left = int(round(outer * left_len / (left_len + right_len)))
    n_right = outer - n_left
    spacing = (hi - lo) / core_cells

    def progression(length: float, count: int) -> np.ndarray:
        # spacings spacing*r, spacing*r², ... summing to length (r >= 1)
        if count == 0:
            return np.zeros(0)
        if length <= count * spacing:
            return np.full(count, length / count)
        k = np.arange(1, count + 1)
        ratio = brentq(lambda r: spacing * np.sum(r**k) - length, 1.0, 10.0**(6.0 / count) + 1.0)
        steps = spacing * ratio**k
        return steps * (length / steps.sum())

    core = lo + spacing * np.arange(core_cells + 1)
    core[-1] = hi
    left = lo - np.cumsum(progression(left_len, n_left))[::-1]
    right = hi + np.cumsum(progression(right_len, n_right))
    x = np.concatenate([left, core, right])
    x[0], x[-1] = start, end
    if -lo == hi:  # symmetric core: X = 0 exactly
        x[n_left + core_cells // 2] = 0.0
    return x


#: Grid='auto': graded when the Hertz edges travel less (docs/solver.md, "Tuning constants").
AUTO_GRID_MIN_EDGE_RATIO = 0.75


def hertz_edge_band(load_per_length_N_per_m, reference_load_N_per_m: float) -> tuple[float, float]:
    """The range of a run's Hertz half-widths in those of the reference load:
    ``sqrt(w_min / w_ref)``, ``sqrt(w_max / w_ref)`` (the graded grid's edge band)."""
    w = np.asarray(load_per_length_N_per_m, dtype=float)
    return (
        math.sqrt(max(float(np.min(w)), 0.0) / reference_load_N_per_m),
        math.sqrt(float(np.max(w)) / reference_load_N_per_m),
    )


def automatic_grid(load_per_length_N_per_m) -> str:
    """``"graded"`` when the run's Hertz edges stay within :data:`AUTO_GRID_MIN_EDGE_RATIO`
    of the largest half-width, else ``"core"``."""
    inner, outer = hertz_edge_band(load_per_length_N_per_m, 1.0)  # their ratio is what counts
    return "graded" if outer > 0.0 and inner >= AUTO_GRID_MIN_EDGE_RATIO * outer else "core"
