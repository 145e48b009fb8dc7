"""Initial guesses and cold starts: the Hertz and dry-contact guesses, the mixed
(asperity-carried) start of a rough JFO solve, the balanced cavitated nodes and cavitated outlet
of a cold steady start, and the automatic initial separation of a transient run.
"""

from __future__ import annotations

import math

import numpy as np

from kneetribo.physics import reynolds
from kneetribo.solvers.ehl.contact import Conditions, LineContact, moes_central_film_dimensionless
from kneetribo.solvers.ehl.discretisation import LineContactDiscretisation

#: Guess: film at least this many roughness RMS (docs/solver.md, "Tuning constants").
GUESS_FILM_SIGMA_MULTIPLE = 2.0

#: Guess: film at least this (in a^2/R) (docs/solver.md, "Tuning constants").
GUESS_FILM_FLOOR = 1e-6

#: Guess: thinnest gap lifted to this fraction of the film (docs/solver.md, "Tuning constants").
GUESS_THINNEST_FRACTION = 0.5

#: Dry guess: fewer Hertz nodes and the ellipse is used (docs/solver.md, "Tuning constants").
GUESS_MIN_CONTACT_NODES = 5

#: Dry guess: active-set iterations (docs/solver.md, "Tuning constants").
GUESS_ACTIVE_SET_ITERATIONS = 30

#: Dry guess: gap undershoot that activates a node (docs/solver.md, "Tuning constants").
GUESS_GAP_TOLERANCE = 1e-9

#: Dry guess: film as this multiple of Moes' central film (docs/solver.md, "Tuning constants").
GUESS_FILM_FACTOR = 2.0

#: Cold start: balance passes over the cavitated nodes (docs/solver.md, "Tuning constants").
GUESS_BALANCE_PASSES = 1

#: Cold start: skip nodes conducting more than the penalty (docs/solver.md, "Tuning constants").
BALANCE_CONDUCTANCE_LIMIT = 1.0

#: Mixed guess: gaps beyond this many RMS carry nothing (docs/solver.md, "Tuning constants").
MIXED_GUESS_FREE_GAP_SIGMAS = 6.0

#: Mixed guess: Newton iterations (docs/solver.md, "Tuning constants").
MIXED_GUESS_ITERATIONS = 5

#: Mixed guess: relative film tolerance (docs/solver.md, "Tuning constants").
MIXED_GUESS_TOLERANCE = 1e-3

#: Mixed guess: largest pressure change per iteration (docs/solver.md, "Tuning constants").
MIXED_GUESS_PRESSURE_FACTOR = math.exp(5.0)

#: Automatic h0 without entrainment, in a_H^2/R (docs/solver.md, "Tuning constants").
AUTOMATIC_SEPARATION_HERTZ_FRACTION = 1e-2

#: Automatic h0: at least this many roughness RMS (docs/solver.md, "Tuning constants").
AUTOMATIC_SEPARATION_SIGMA_MULTIPLE = 3.0


def automatic_initial_separation(
    contact: LineContact, load_per_length_N_per_m: float, entrainment_m_per_s: float
) -> float:
    """Rigid-body separation ``h0`` [m] to start a run from where no steady state is found.

    The film is Moes' central film at the load and entrainment given (the steady film it
    would have); with no entrainment it is :data:`AUTOMATIC_SEPARATION_HERTZ_FRACTION` of the
    Hertz film scale ``a²/R``; never below :data:`AUTOMATIC_SEPARATION_SIGMA_MULTIPLE`
    ``sigma``. The run starts at zero pressure with the undeformed gap ``h0 + x²/2R``: the
    first steps are then a squeeze film that builds the pressure up, whatever ``h0``.
    """
    from kneetribo.physics import film_thickness, hertz

    h = hertz.hertz_line_contact(
        load_per_length_N_per_m, contact.radius_m, contact.reduced_modulus_Pa
    )
    film = AUTOMATIC_SEPARATION_HERTZ_FRACTION * h.film_scale_m
    if entrainment_m_per_s != 0:
        film = film_thickness.moes_central_film_thickness_m(
            load_per_length_N_per_m,
            abs(entrainment_m_per_s),
            contact.viscosity_Pa_s,
            contact.radius_m,
            contact.reduced_modulus_Pa,
        )
    return float(max(film, AUTOMATIC_SEPARATION_SIGMA_MULTIPLE * contact.roughness_rms_m))


def hertz_guess(disc: LineContactDiscretisation, load: float, entrainment: float) -> np.ndarray:
    """Initial state: Hertz pressure for load ``W`` and Moes' central film (or ~2 sigma)."""
    half_width = math.sqrt(2.0 * load / math.pi)  # W = (pi/2) (a/a_ref)²
    q = half_width * np.sqrt(np.clip(1.0 - (disc.x / half_width) ** 2, 0.0, None))
    q[[0, -1]] = 0.0
    film = moes_central_film_dimensionless(load, abs(entrainment), disc.eps)
    if not disc.contact.lubricated:
        film = 0.0
    film = max(film, GUESS_FILM_SIGMA_MULTIPLE * disc.sigma, GUESS_FILM_FLOOR)
    deformation = disc.kernel @ q
    h0 = film - deformation[disc.n // 2]
    # the discrete Hertz deformation is not exactly flat at the contact edges; with a
    # thin film that alone can make the guessed gap negative there
    thinnest = float(np.min(h0 + disc.rigid_gap + deformation))
    h0 += max(0.0, GUESS_THINNEST_FRACTION * film - thinnest)
    return disc.state(q, h0)


def contact_guess(disc: LineContactDiscretisation, load: float, entrainment: float) -> np.ndarray:
    """Cold start of a steady solve: the discrete dry contact, lifted by a film.

    The total pressure solves the discrete contact problem with the gap offset by
    ``H_c`` = :data:`GUESS_FILM_FACTOR` times Moes' central film (at least
    :data:`GUESS_FILM_SIGMA_MULTIPLE` roughness RMS): ``Q >= 0``,
    ``H = H0 + X²/2 + K Q >= H_c``, ``Q (H - H_c) = 0`` and ``integral Q dX = W``,
    by an active-set iteration started on the Hertz zone (each pass one small dense
    solve). Unlike the sampled Hertz ellipse, whose discrete gap is flat only to
    O(dX) — far more than a thin film at large M — its gap is flat to round-off where
    it carries load. Falls back to :func:`hertz_guess` for a rigid contact, an
    unresolved Hertz zone or no convergence of the active set.
    """
    film = GUESS_FILM_FACTOR * moes_central_film_dimensionless(load, abs(entrainment), disc.eps)
    if not disc.contact.lubricated:
        film = 0.0
    film = max(film, GUESS_FILM_SIGMA_MULTIPLE * disc.sigma, GUESS_FILM_FLOOR)
    half_width = math.sqrt(2.0 * load / math.pi)
    active = np.zeros(disc.n, dtype=bool)
    active[1:-1] = np.abs(disc.x[1:-1]) < half_width
    if not disc.contact.elastic or active.sum() < GUESS_MIN_CONTACT_NODES:
        return hertz_guess(disc, load, entrainment)
    for _ in range(GUESS_ACTIVE_SET_ITERATIONS):
        idx = np.flatnonzero(active)
        m = idx.size
        system = disc.loaded_nodes_system(idx)
        solution = np.linalg.solve(system, np.append(film - disc.rigid_gap[idx], load))
        q = np.zeros(disc.n)
        q[idx] = solution[:m]
        h0 = float(solution[m])
        gap = h0 + disc.rigid_gap + disc.kernel @ q
        new = (q > 0) | (gap < film * (1.0 - GUESS_GAP_TOLERANCE))
        new[[0, -1]] = False
        if np.array_equal(new, active) and np.all(q >= 0):
            return disc.state(q, h0)
        active = new & ~(q < 0) if np.any(q < 0) else new
        if active.sum() < GUESS_MIN_CONTACT_NODES:
            break
    return hertz_guess(disc, load, entrainment)


def mixed_guess(disc: LineContactDiscretisation, load: float, entrainment: float) -> np.ndarray:
    """Cold start of a rough solve: the dry contact with the asperity pressure included.

    :func:`contact_guess` lifts the dry contact by a film of at least
    :data:`GUESS_FILM_SIGMA_MULTIPLE` roughness RMS, flat where it carries load, and
    leaves ``Q = 0`` (so ``P = -P_a``) where the asperities touch outside it. Here the
    total pressure carries the load with the film ``H_i = max(H_f, H_a(Q_i))`` on the
    loaded nodes, ``H_f`` = :data:`GUESS_FILM_FACTOR` times Moes' central film (the
    fluid's) and ``H_a(Q)`` the film at which the asperities alone carry ``Q``
    (:meth:`asperity_film`): the fluid pressure ``P = Q - P_a(H)`` is ``>= 0`` where the
    film is ``H_f`` and 0 elsewhere. Where the asperities carry most of the load (small
    lambda) the film is theirs, within a few per cent of the converged one, instead of
    the 2 sigma that Newton had to thin in 4-6 iterations (M = 10000 at 0.5 mm/s:
    lambda 0.33). Nodes whose gap exceeds :data:`MIXED_GUESS_FREE_GAP_SIGMAS` RMS carry
    nothing. Semismooth Newton from the dry contact's pressure,
    :data:`MIXED_GUESS_ITERATIONS` dense solves on the loaded nodes at most; a smooth
    contact gets :func:`contact_guess`.
    """
    z = contact_guess(disc, load, entrainment)
    if disc.asperity_scale == 0.0 or not disc.contact.lubricated:
        return z
    n = disc.n
    film = max(
        GUESS_FILM_FACTOR * moes_central_film_dimensionless(load, abs(entrainment), disc.eps),
        GUESS_FILM_FLOOR,
    )
    fluid_pressure = float(disc.asperity(np.array([film]))[0][0])  # P_a at the fluid film
    free_gap = MIXED_GUESS_FREE_GAP_SIGMAS * disc.sigma
    least = float(disc.asperity(np.array([free_gap]))[0][0])
    q = z[:n].copy()
    h0 = float(z[-1])
    for _ in range(MIXED_GUESS_ITERATIONS + 1):
        gap = h0 + disc.rigid_gap + disc.kernel @ q
        loaded = (q > least) | (gap < free_gap)
        loaded[[0, -1]] = False
        idx = np.flatnonzero(loaded)
        q_a = np.maximum(q[idx], least)
        film_a, slope = disc.asperity_film(q_a)
        fluid = q_a >= fluid_pressure
        target = np.where(fluid, film, film_a)
        residual = np.append(gap[idx] - target, disc.load_weights @ q - load)
        if (
            np.max(np.abs(residual[:-1]) / target) < MIXED_GUESS_TOLERANCE
            and abs(residual[-1]) < MIXED_GUESS_TOLERANCE * load
        ):
            break
        if _ == MIXED_GUESS_ITERATIONS:
            break
        system = disc.loaded_nodes_system(idx)
        # d target/dQ = 1/P_a'(H_a) on the asperity nodes, 0 on the fluid ones
        system[np.arange(idx.size), np.arange(idx.size)] -= np.where(fluid, 0.0, 1.0 / slope)
        try:
            step = np.linalg.solve(system, -residual)
        except np.linalg.LinAlgError:
            return z
        factor = MIXED_GUESS_PRESSURE_FACTOR
        change = np.clip(step[:-1] / q_a, -math.log(factor), math.log(factor))
        new = np.where(fluid, q_a + step[:-1], q_a * np.exp(change))
        # a fluid node whose pressure falls below P_a(H_f) becomes an asperity node
        new = np.where(fluid & (new < fluid_pressure), 0.999 * fluid_pressure, new)
        q = np.zeros(n)
        q[idx] = np.maximum(new, 0.0)
        h0 += float(step[-1])
    if not (np.all(np.isfinite(q)) and math.isfinite(h0)):
        return z
    return disc.state(q, h0)


def balance_cavitated(
    disc, z: np.ndarray, cond: Conditions, guess: bool = False
) -> np.ndarray:
    """Nodal balance of the penalised (``P < 0``) nodes: a cheap correction of Newton's.

    In the cavitated zone the penalty ``-xi min(P, 0)`` balances the cell's Couette flux
    imbalance at ``P ~ -1e-6``, inside the C¹ rounding (width ``w`` =
    :data:`kneetribo.physics.reynolds.PENALTY_ROUNDING`) where ``min(P, 0) = -P²/(2w)``:
    Newton approaches that root of a quadratic from below by halving ``P`` per
    iteration (from ``P = -w`` about six iterations). Here each interior node with
    ``-w < P < 0`` gets the ``P`` that zeroes its own cell residual with every other
    unknown frozen (the rounding inverted), and ``Q = P + P_a``, where that makes ``P``
    larger (towards 0). With ``guess`` (a start), every interior node with ``P <= 0``
    gets it, ``P = 0`` where the cell would need ``P > 0``. The solution is a fixed
    point: it changes the path, not the converged state. Penalty cavitation of a
    lubricated contact with entrainment only (else ``z`` is returned unchanged).
    """
    if disc.jfo or not disc.contact.lubricated or cond.entrainment == 0:
        return z
    penalty = disc.settings.cavitation_penalty
    width = reynolds.PENALTY_ROUNDING
    r, fields = disc.residual(z, cond)
    interior = np.arange(1, disc.n - 1)
    p = fields["p"][interior]
    # R = flux part - penalty * negpart(P): the negpart that zeroes the cell residual
    value = np.minimum(
        (r[interior] + penalty * reynolds.negative_part(p, width)[0]) / penalty, 0.0
    )
    balanced = np.where(
        value < -0.5 * width, value - 0.5 * width, -np.sqrt(-2.0 * width * value)
    )
    if guess:
        nodes = p <= 0.0
    else:
        nodes = (p < 0.0) & (balanced > p) & (p > -width)
        # the nodal root assumes the cell's flows frozen: not where the Poiseuille
        # conductance of the node's faces is comparable with the penalty
        h = fields["h"]
        conductance = disc.eps * 0.5 * (h[:-1] ** 3 + h[1:] ** 3) / disc.spacing
        nodes &= conductance[:-1] + conductance[1:] < BALANCE_CONDUCTANCE_LIMIT * penalty
    if not np.any(nodes):
        return z
    q = z[: disc.n].copy()
    q[interior[nodes]] = balanced[nodes] + fields["pa"][interior[nodes]]
    out = z.copy()
    out[: disc.n] = q
    return out


def cold_start(disc: LineContactDiscretisation, cond: Conditions) -> np.ndarray:
    """Cold start of :func:`solve_steady`: :func:`contact_guess` with a balanced outlet.

    The dry-contact guess leaves the fluid pressure at ``P = 0`` where the gap opens;
    the converged cavitated zone has ``P ~ -1e-6``, which Newton reaches by halving
    steps (:func:`balance_cavitated`). Here :data:`GUESS_BALANCE_PASSES` passes of
    :func:`balance_cavitated` (``guess=True``) set those nodes to their own cell
    balance first. On a rough contact (``P = -P_a`` wherever the asperities touch
    outside the Hertz zone) on the non-uniform grids too (measured on the graded one,
    the steady default): there it takes the direct Newton
    iteration from 8-83 to 8-15 over the convergence map (without it the cavitation
    boundary crept one node per iteration and the direct iteration failed at
    u = 0.5-1 m/s, M >= 10, so the speed continuation ran). Not on a rough contact
    on the uniform grid, where it was no better (docs/solver.md): the guess is
    returned as it is there. A rough contact with JFO cavitation on the non-uniform
    grids starts from :func:`mixed_guess` instead (the asperity pressure in the film
    condition: 8-15 -> 9-11 iterations over the convergence map; with the penalty it
    was 6-20 against 8-15 and is not used there, docs/solver.md). A JFO start has its
    outlet cavitated (:func:`outlet_content_guess`).
    """
    if disc.jfo and disc.contact.rough and disc.nonuniform:
        return outlet_content_guess(
            disc, mixed_guess(disc, cond.load, abs(cond.entrainment)), cond.entrainment
        )
    z = contact_guess(disc, cond.load, abs(cond.entrainment))
    if disc.contact.rough and not disc.nonuniform:  # docs/solver.md: no gain on uniform
        return z
    for _ in range(GUESS_BALANCE_PASSES):
        z = balance_cavitated(disc, z, cond, guess=True)
    return outlet_content_guess(disc, z, cond.entrainment) if disc.jfo else z


def outlet_content_guess(
    disc: LineContactDiscretisation, z: np.ndarray, entrainment: float
) -> np.ndarray:
    """A JFO start with the outlet cavitated: ``theta = min(1, H_e / H)`` downstream of
    the pressurised zone.

    Past the last node ``e`` (in the entrainment direction) with fluid pressure
    ``P > 0`` the gap diverges; in a cavitated zone the film is at ``P = 0`` and carries
    the Couette flux alone, which is constant, so ``theta H = H_e`` there (the
    Swift–Stieber outlet of the JFO theory; Elrod 1981, *J. Lubr. Technol.* 103,
    350–354). The full-film start ``theta = 1`` (:meth:`state`) left Newton to form
    that zone, in corrections of ``theta`` of 0.5–2 over 3–5 iterations. ``Q`` and
    ``H0`` are kept. Smooth convergence map 7–10 → 7–8 iterations, rough 8–11 → 7–11
    (docs/solver.md, "Convergence map"), the same solutions.
    """
    n = disc.n
    film = disc.film(z)
    fluid = z[:n] - disc.asperity(film)[0]
    pressurised = np.flatnonzero(fluid[1:-1] > 0.0) + 1
    if pressurised.size == 0:
        return z
    if entrainment >= 0.0:
        outlet, downstream = pressurised[-1], slice(pressurised[-1] + 1, n - 1)
    else:
        outlet, downstream = pressurised[0], slice(1, pressurised[0])
    out = z.copy()
    content = out[n : 2 * n]
    content[downstream] = np.minimum(1.0, film[outlet] / film[downstream])
    return out
