"""Per-step mass balance of a transient EHL solution, from its stored results only.

The finite-volume Reynolds equation conserves volume cell by cell, so over the interior
control volumes (nodes 1..N-2) of every accepted step

    inflow - outflow = d/dt (film volume) + cavitation source,

with the face flows of the discretisation (arithmetic mean of ``h³``, second-order upwind
Couette film, first order next to the boundary behind it), ``d/dt`` the solver's own rule
(backward Euler for the first step, variable-step BDF2 after) and the source the penalty
term ``xi min(P, 0)`` of the cavitated cells (:mod:`kneetribo.physics.reynolds`): the flow
the penalty (Reynolds) cavitation condition removes, which is not mass conserving. The
residual of that balance measures how far the accepted steps are from the discrete
equations (the Newton tolerance), the source how much mass the cavitation model loses.

With the mass-conserving model (``SolverSettings(cavitation="jfo")``) the stored film is
``theta h`` in the Couette flows (content first-order upwind) and the storage term, and
there is no source.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from kneetribo.physics.reynolds import negative_part


@dataclass(frozen=True)
class MassBalance:
    """Volume flows per unit length [m²/s] per accepted step (row 0, the start, is NaN).

    Attributes
    ----------
    inflow_m2_per_s, outflow_m2_per_s : numpy.ndarray
        Flow in +x through the first and the last face.
    storage_m2_per_s : numpy.ndarray
        Rate of change of the film volume over the interior cells.
    cavitation_source_m2_per_s : numpy.ndarray
        Flow removed by the penalty cavitation term.
    relative_error : numpy.ndarray
        ``|in - out - storage - source|`` over the sum of the four magnitudes.
    source_share : numpy.ndarray
        ``|source|`` over the same sum.
    """

    inflow_m2_per_s: np.ndarray
    outflow_m2_per_s: np.ndarray
    storage_m2_per_s: np.ndarray
    cavitation_source_m2_per_s: np.ndarray
    relative_error: np.ndarray
    source_share: np.ndarray


def film_rate(time_s: np.ndarray, film: np.ndarray) -> np.ndarray:
    """``dh/dt`` at every step by the solver's rule (row 0 is NaN)."""
    rate = np.full_like(film, np.nan)
    for n in range(1, len(time_s)):
        dt = time_s[n] - time_s[n - 1]
        if n == 1:
            rate[n] = (film[n] - film[n - 1]) / dt
            continue
        w = dt / (time_s[n - 1] - time_s[n - 2])
        rate[n] = (
            (1 + 2 * w) / (1 + w) * film[n] - (1 + w) * film[n - 1] + w * w / (1 + w) * film[n - 2]
        ) / dt
    return rate


def _nonuniform(solution) -> bool:
    """Whether the run's grid has per-cell spacings (core, graded); older results: uniform."""
    return getattr(solution.settings, "grid", "uniform") != "uniform"


def _face_flow(solution, face: int) -> np.ndarray:
    h, p = solution.profiles.film_thickness_m, solution.profiles.fluid_pressure_Pa
    u = solution.entrainment_velocity_m_per_s
    x = solution.profiles.x_m
    nonuniform = _nonuniform(solution)
    dx = x[face + 1] - x[face] if nonuniform else x[1] - x[0]
    n = h.shape[1]
    s = np.diff(x)
    # second-order upwind weights r/2 (reynolds.couette_face_film): 0.5 on a uniform grid
    r_pos = 0.5 * s[face] / s[face - 1] if nonuniform and face > 0 else 0.5
    r_neg = 0.5 * s[face] / s[face + 1] if nonuniform and face < n - 2 else 0.5
    up_pos = h[:, 0] if face == 0 else (1 + r_pos) * h[:, face] - r_pos * h[:, face - 1]
    up_neg = h[:, n - 1] if face == n - 2 else (1 + r_neg) * h[:, face + 1] - r_neg * h[:, face + 2]
    h_up = np.where(u >= 0, up_pos, up_neg)
    content = getattr(solution, "film_content", None)
    if content is not None:  # JFO: theta first-order upwind (reynolds.jfo_couette_face_film)
        h_up = h_up * np.where(u >= 0, content[:, face], content[:, face + 1])
    h3 = 0.5 * (h[:, face] ** 3 + h[:, face + 1] ** 3)
    eta = solution.contact.viscosity_Pa_s
    return u * h_up - h3 / (12 * eta) * (p[:, face + 1] - p[:, face]) / dx


def mass_balance(solution) -> MassBalance:
    """The per-step balance of a :class:`~kneetribo.solvers.ehl.results.TransientSolution`."""
    prof, sc = solution.profiles, solution.scales
    n = prof.x_m.size
    if _nonuniform(solution):
        s = np.diff(prof.x_m)
        dx = 0.5 * (s[1:] + s[:-1])  # the interior control volumes
    else:
        dx = prof.x_m[1] - prof.x_m[0]
    content = getattr(solution, "film_content", None)
    mass_film = prof.film_thickness_m if content is None else prof.film_thickness_m * content
    rate = film_rate(solution.time_s, mass_film)[:, 1:-1]
    storage = (dx * rate).sum(axis=1) if np.ndim(dx) else dx * rate.sum(axis=1)
    if content is None:
        negative, _ = negative_part(prof.fluid_pressure_Pa[:, 1:-1] / sc.pressure_Pa)
        # the penalty term xi dX min(P, 0) of a cell, in dimensional volume flow
        source = solution.settings.cavitation_penalty * sc.velocity_m_per_s * sc.film_m
        source = source * negative.sum(axis=1)
    else:  # JFO: theta h is stored and advected, nothing is removed
        source = np.zeros(len(solution.time_s))
    inflow, outflow = _face_flow(solution, 0), _face_flow(solution, n - 2)
    scale = np.abs(inflow) + np.abs(outflow) + np.abs(storage) + np.abs(source)
    with np.errstate(invalid="ignore", divide="ignore"):
        error = np.abs(inflow - outflow - storage - source) / scale
        share = np.abs(source) / scale
    error[0] = share[0] = np.nan
    return MassBalance(inflow, outflow, storage, source, error, share)
