"""The steady solver: :func:`solve_steady` and its cold-start strategies (damped Newton, grid
sequencing, continuation in entrainment speed, pseudo-transient continuation).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import replace

import numpy as np

from kneetribo.errors import ConvergenceError
from kneetribo.physics import film_thickness, hertz
from kneetribo.solvers.ehl.contact import (
    STEADY_DEFAULT_SETTINGS,
    Conditions,
    LineContact,
    NewtonReport,
    SolverSettings,
)
from kneetribo.solvers.ehl.discretisation import LineContactDiscretisation, discretise
from kneetribo.solvers.ehl.grid import steady_domain
from kneetribo.solvers.ehl.linalg import resolve_kernels
from kneetribo.solvers.ehl.newton import newton_damped
from kneetribo.solvers.ehl.results import (
    LOADED_ZONE_FRACTION,
    ContactProfiles,
    ContactSummary,
    SteadySolution,
    contact_profiles,
    contact_summary,
)
from kneetribo.solvers.ehl.start import cold_start, contact_guess

#: Moes M range the cold steady solve is verified for (docs/solver.md, "Tuning constants").
STEADY_VERIFIED_MOES_RANGE = (1.0, 1.0e4)

#: Steady: damped Newton iterations before continuation (docs/solver.md, "Tuning constants").
STEADY_DIRECT_ITERATIONS = 25

#: Speed continuation: first speed, times the target (docs/solver.md, "Tuning constants").
SPEED_CONTINUATION_START = 4.0

#: Speed continuation: tries of the first solve (docs/solver.md, "Tuning constants").
SPEED_CONTINUATION_TRIES = 4

#: Speed continuation: speed ratio per solve (docs/solver.md, "Tuning constants").
SPEED_CONTINUATION_RATIO = 4.0

#: Speed continuation: smallest ratio before failing (docs/solver.md, "Tuning constants").
SPEED_CONTINUATION_MIN_RATIO = 1.05

#: Continuation: damped Newton iterations per solve (docs/solver.md, "Tuning constants").
CONTINUATION_NEWTON_ITERATIONS = 20

#: Pseudo-transient: first pseudo-time step (a/u_ref) (docs/solver.md, "Tuning constants").
PSEUDO_STEP_INITIAL = 1e-2

#: Pseudo-transient: growth after a converged step (docs/solver.md, "Tuning constants").
PSEUDO_STEP_GROWTH = 4.0

#: Pseudo-transient: cut after a failed step (docs/solver.md, "Tuning constants").
PSEUDO_STEP_CUT = 16.0

#: Pseudo-transient: smallest step (stalled below) (docs/solver.md, "Tuning constants").
PSEUDO_STEP_MIN = 1e-8

#: Pseudo-transient: beyond this step, solve steady (docs/solver.md, "Tuning constants").
PSEUDO_STEP_STEADY = 1e8

#: Pseudo-transient: budget of pseudo-steps (docs/solver.md, "Tuning constants").
PSEUDO_STEPS_MAX = 200

#: Pseudo-transient: Newton iterations per step (docs/solver.md, "Tuning constants").
PSEUDO_STEP_NEWTON_ITERATIONS = 12

#: Grid sequencing: coarsest level's nodes (docs/solver.md, "Tuning constants").
GRID_SEQUENCE_MIN_NODES = 201

#: Grid sequencing: correct a transfer thinner than this (docs/solver.md, "Tuning constants").
GRID_SEQUENCE_FILM_FRACTION = 0.5


def solve_steady_state(
    disc: LineContactDiscretisation, z0: np.ndarray, cond: Conditions
) -> tuple[np.ndarray, NewtonReport]:
    """Steady state: damped Newton, and pseudo-transient continuation where that fails.

    From a Hertzian start Newton converges in ~10–30 iterations for most loads, but not
    always (light loads on fine grids, where the pressure must leave the Hertz shape far
    behind). The fallback marches the real transient equations with backward Euler at fixed
    operating conditions and pseudo-time steps growing fourfold from ``1e-2`` (in units of
    ``a/u_ref``) — the squeeze term regularises each step — until the steady equations
    (infinite step) converge from the marched state (pseudo-transient continuation, Kelley &
    Keyes 1998, *SIAM J. Numer. Anal.* 35, 508–523).
    """
    direct_iterations = min(STEADY_DIRECT_ITERATIONS, disc.settings.max_newton_iterations)
    z, report = newton_damped(disc, z0, cond, direct_iterations)
    if report.converged:
        return z, report
    total = NewtonReport(iterations=report.iterations, factorisations=report.factorisations)
    z = z0.copy()
    dtau = PSEUDO_STEP_INITIAL
    for _ in range(PSEUDO_STEPS_MAX):
        steady = dtau > PSEUDO_STEP_STEADY
        if steady:
            step_cond = cond
        else:
            h_old = disc.mass_film(z)
            step_cond = replace(cond, rate_coefficient=1.0 / dtau, rate_history=-h_old / dtau)
        z_new, rep = newton_damped(disc, z, step_cond, PSEUDO_STEP_NEWTON_ITERATIONS)
        total.iterations += rep.iterations
        total.factorisations += rep.factorisations
        if not rep.converged:
            dtau /= PSEUDO_STEP_CUT
            if dtau < PSEUDO_STEP_MIN:
                total.message = f"pseudo-transient continuation stalled: {rep.message}"
                return z, total
            continue
        if steady:
            total.converged = True
            total.last_correction = rep.last_correction
            return z_new, total
        z = z_new
        dtau *= PSEUDO_STEP_GROWTH
    total.message = "pseudo-transient continuation did not reach a steady state"
    return z, total


def continue_in_speed(
    disc: LineContactDiscretisation, cond: Conditions
) -> tuple[np.ndarray, NewtonReport]:
    """Steady state by continuation in the entrainment speed from a faster, easier one.

    Faster entrainment is a smaller Moes load parameter ``M ∝ U^(-1/2)``: a thicker film,
    smoother pressure and a wider basin of attraction of Newton. The first solve is at
    :data:`SPEED_CONTINUATION_START` times the target speed (cold start); the speed then
    steps down geometrically, each solve started from the previous solution, the step ratio
    shrinking on failure. Everything is on the target's grid and scales.
    """
    total = NewtonReport()
    speed = cond.entrainment * SPEED_CONTINUATION_START
    z = None
    for _ in range(SPEED_CONTINUATION_TRIES):
        start_cond = replace(cond, entrainment=speed)
        z, rep = newton_damped(
            disc,
            contact_guess(disc, cond.load, abs(speed)),
            start_cond,
            STEADY_DIRECT_ITERATIONS,
            confirm_stall=True,
        )
        total.iterations += rep.iterations
        total.factorisations += rep.factorisations
        if rep.converged:
            break
        speed *= SPEED_CONTINUATION_START
    else:
        total.message = "speed continuation found no converging start"
        return z, total
    ratio = SPEED_CONTINUATION_RATIO
    while True:
        target = max(abs(speed) / ratio, abs(cond.entrainment))
        step_cond = replace(cond, entrainment=math.copysign(target, cond.entrainment))
        z_new, rep = newton_damped(
            disc, z, step_cond, CONTINUATION_NEWTON_ITERATIONS, confirm_stall=True
        )
        total.iterations += rep.iterations
        total.factorisations += rep.factorisations
        if not rep.converged:
            ratio = math.sqrt(ratio)
            if ratio < SPEED_CONTINUATION_MIN_RATIO:
                total.message = f"speed continuation stalled at U = {speed:.4g}: {rep.message}"
                return z, total
            continue
        z, speed = z_new, step_cond.entrainment
        if target == abs(cond.entrainment):
            total.converged = True
            total.last_correction = rep.last_correction
            return z, total


def sequenced(disc: LineContactDiscretisation) -> bool:
    """Whether a cold steady solve on ``disc`` starts from a coarser grid (grid sequencing).

    The graded grid with half-space (or rigid) elasticity and a lubricated contact, either
    cavitation model, when the coarser grid has at least :data:`GRID_SEQUENCE_MIN_NODES`
    nodes. The uniform grid is not sequenced (its coarse grids cannot resolve the thin films
    that its fine grids do, and its results stay as they were), nor the transient's core
    grid (not checked).
    """
    contact = disc.contact
    return (
        disc.settings.grid == "graded"
        and contact.lubricated
        and contact.elasticity == "half-space"
        and (disc.n - 1) // 2 + 1 >= GRID_SEQUENCE_MIN_NODES
    )


def transfer_from_coarse(
    disc: LineContactDiscretisation,
    coarse: LineContactDiscretisation,
    z_coarse: np.ndarray,
    cond: Conditions,
) -> np.ndarray:
    """Start on ``disc`` from a solution on the ``coarse`` grid of the same domain and scales.

    The total pressure ``Q`` (and with JFO the film content ``theta``) is interpolated
    linearly and ``H0`` kept (the kernel datum does not depend on the grid). Where that
    leaves the fine film thinner than
    :data:`GRID_SEQUENCE_FILM_FRACTION` of the coarse minimum film somewhere in the loaded
    zone (thin films: the film is far more sensitive to ``Q`` than ``Q``'s grid error), ``Q``
    on the loaded nodes and ``H0`` are corrected so that the fine film equals the linearly
    interpolated coarse film there and the load is carried: one dense solve.
    """
    q = np.interp(disc.x, coarse.x, z_coarse[: coarse.n])
    theta = np.interp(disc.x, coarse.x, coarse.content(z_coarse))
    z = disc.state(q, float(z_coarse[-1]), theta)
    film_coarse = coarse.film(z_coarse)
    loaded = q > LOADED_ZONE_FRACTION * float(np.max(q))
    loaded[[0, -1]] = False
    q_coarse = z_coarse[: coarse.n]
    thinnest = float(np.min(film_coarse[q_coarse > LOADED_ZONE_FRACTION * np.max(q_coarse)]))
    film = disc.film(z)
    if float(np.min(film[loaded])) >= GRID_SEQUENCE_FILM_FRACTION * thinnest:
        return z
    idx = np.flatnonzero(loaded)
    m = idx.size
    system = disc.loaded_nodes_system(idx)
    target = np.interp(disc.x[idx], coarse.x, film_coarse)
    rhs = np.append(target - film[idx], cond.load - disc.load_weights @ q)
    correction = np.linalg.solve(system, rhs)
    q = q.copy()
    q[idx] += correction[:m]
    return disc.state(q, float(z_coarse[-1]) + float(correction[m]), theta)


def sequenced_start(
    disc: LineContactDiscretisation, cond: Conditions
) -> tuple[np.ndarray | None, NewtonReport]:
    """Grid sequencing: the steady state on the graded grid of ``(N - 1)/2 + 1`` nodes.

    Solved by :func:`solve_steady_robust` (itself sequenced while :func:`sequenced`),
    transferred by :func:`transfer_from_coarse`. Returns ``(None, report)`` when the
    coarse solve does not converge (the report counts its iterations).
    """
    settings = replace(disc.settings, nodes=(disc.n - 1) // 2 + 1)
    coarse = LineContactDiscretisation(disc.contact, settings, disc.scales)
    z_coarse, report = solve_steady_robust(coarse, None, cond)
    if not report.converged:
        return None, report
    return transfer_from_coarse(disc, coarse, z_coarse, cond), report


def solve_steady_robust(
    disc: LineContactDiscretisation, z0: np.ndarray | None, cond: Conditions
) -> tuple[np.ndarray, NewtonReport]:
    """Steady state of :func:`solve_steady`: direct, then speed continuation, then pseudo-time.

    Damped Newton from ``z0`` (default: the interpolated solution on a coarser grid,
    :func:`sequenced_start`, where :func:`sequenced`, else
    :func:`~kneetribo.solvers.ehl.start.cold_start`); where that fails and the contact is
    lubricated, :func:`continue_in_speed`; where that fails too, the pseudo-transient
    continuation of :func:`solve_steady_state`. A sequenced start that does not converge
    in :data:`STEADY_DIRECT_ITERATIONS` falls back to the cold start first.
    """
    if z0 is not None or not sequenced(disc):
        return solve_steady_robust_cold(disc, cond, z0)
    start, coarse = sequenced_start(disc, cond)
    spent = NewtonReport(coarse_iterations=coarse.iterations + coarse.coarse_iterations)
    if start is not None:
        direct_iterations = min(STEADY_DIRECT_ITERATIONS, disc.settings.max_newton_iterations)
        # the balance of the cavitated nodes as in the smooth cold solve (not rough: it cycles)
        z, report = newton_damped(
            disc,
            start,
            cond,
            direct_iterations,
            balance=not disc.contact.rough,
            confirm_stall=True,
        )
        report.coarse_iterations = spent.coarse_iterations
        if report.converged:
            return z, report
        spent.iterations, spent.factorisations = report.iterations, report.factorisations
    z, report = solve_steady_robust_cold(disc, cond)
    report.iterations += spent.iterations
    report.factorisations += spent.factorisations
    report.coarse_iterations = spent.coarse_iterations
    return z, report


def solve_steady_robust_cold(
    disc: LineContactDiscretisation, cond: Conditions, z0: np.ndarray | None = None
) -> tuple[np.ndarray, NewtonReport]:
    """:func:`solve_steady_robust` without grid sequencing (from ``z0`` or the cold start)."""
    start = z0 if z0 is not None else cold_start(disc, cond)
    direct_iterations = min(STEADY_DIRECT_ITERATIONS, disc.settings.max_newton_iterations)
    # the nodal balance of the cavitated nodes after each step helps a smooth cold solve
    # (M = 1 ... 10000: 7-9 iterations); on a rough contact it cycles (docs/solver.md)
    balance = z0 is None and not disc.contact.rough
    z, report = newton_damped(
        disc, start, cond, direct_iterations, balance=balance, confirm_stall=True
    )
    if report.converged:
        return z, report
    total = NewtonReport(iterations=report.iterations, factorisations=report.factorisations)
    messages = [f"direct Newton: {report.message}"]
    if disc.contact.lubricated and cond.entrainment != 0:
        z, rep = continue_in_speed(disc, cond)
        total.iterations += rep.iterations
        total.factorisations += rep.factorisations
        if rep.converged:
            total.converged, total.last_correction = True, rep.last_correction
            return z, total
        messages.append(rep.message)
    z, rep = solve_steady_state(disc, start, cond)
    total.iterations += rep.iterations
    total.factorisations += rep.factorisations
    total.converged, total.last_correction = rep.converged, rep.last_correction
    if not rep.converged:
        messages.append(rep.message)
        total.message = "; ".join(messages)
    return z, total


def outside_verified_range(contact: LineContact, load_per_length_N_per_m: float, u: float) -> str:
    """A hint for a failed steady solve whose Moes load parameter lies outside
    :data:`STEADY_VERIFIED_MOES_RANGE` ("" inside it, or for a dry contact)."""
    if not contact.lubricated:
        return ""
    moes_load, _ = film_thickness.moes_parameters(
        load_per_length_N_per_m,
        u,
        contact.viscosity_Pa_s,
        contact.radius_m,
        contact.reduced_modulus_Pa,
    )
    low, high = STEADY_VERIFIED_MOES_RANGE
    if low <= moes_load <= high:
        return ""
    return (
        f" (Moes' load parameter M = {moes_load:.3g} is outside the range the steady solver is "
        f"verified for, M = {low:g} … {high:g}; a transient run from a given separation "
        "(initial_separation_m, CLI --initial-separation) needs no steady start)"
    )


def solve_steady(
    contact: LineContact,
    load_per_length_N_per_m: float,
    entrainment_velocity_m_per_s: float,
    settings: SolverSettings | None = None,
    initial_unknowns: np.ndarray | None = None,
) -> SteadySolution:
    """Steady mixed-EHL line contact under load ``w`` and entrainment ``u_m``.

    Parameters
    ----------
    contact : LineContact
    load_per_length_N_per_m : float
        ``w = F/l`` [N/m] > 0.
    entrainment_velocity_m_per_s : float
        ``u_m = (u_1 + u_2)/2`` [m/s]; its sign sets the inlet side. Must be non-zero for a
        lubricated contact (a steady film needs entrainment).
    settings : SolverSettings, optional
        Default :data:`STEADY_DEFAULT_SETTINGS`: 201 nodes (``NUMERICS["steady_nodes"]``) on
        the graded grid of the adaptive domain (central film within 0.4 % of the
        grid-converged value for M = 10 ... 10000; docs/solver.md). ``SolverSettings()``
        itself is the transient solver's core grid on [-4, 4].
    initial_unknowns : numpy.ndarray, optional
        Start from a previous solution's ``unknowns`` (same grid and scales); with
        ``cavitation="jfo"`` a penalty solution's ``(Q, H0)`` is taken with ``theta = 1``.

    Notes
    -----
    Cold start: :func:`~kneetribo.solvers.ehl.start.contact_guess` (the discrete dry contact
    with twice Moes' central film); where damped Newton fails from it, continuation in
    entrainment speed from a faster (smaller-M) state (:func:`continue_in_speed`), and
    pseudo-transient continuation last. ``settings.adaptive_domain`` fits the domain to
    Moes' M (:func:`steady_domain`). Convergence map and accuracy vs Moes: docs/solver.md.

    Raises
    ------
    ConvergenceError
        When Newton does not converge (the message names the residual).
    """
    settings = settings or STEADY_DEFAULT_SETTINGS
    if settings.grid == "auto":  # one load: its Hertz edges are the graded grid's
        settings = replace(settings, grid="graded")
    if settings.kernels == "auto":  # the solution says which ran
        settings = replace(settings, kernels=resolve_kernels(settings.kernels))
    if not (math.isfinite(load_per_length_N_per_m) and load_per_length_N_per_m > 0):
        raise ValueError(f"load per length must be > 0, got {load_per_length_N_per_m} N/m")
    u = float(entrainment_velocity_m_per_s)
    if contact.lubricated and not (math.isfinite(u) and u != 0):
        raise ValueError("a steady lubricated contact needs a non-zero entrainment velocity")
    if settings.adaptive_domain and contact.lubricated:
        moes_load, _ = film_thickness.moes_parameters(
            load_per_length_N_per_m,
            u,
            contact.viscosity_Pa_s,
            contact.radius_m,
            contact.reduced_modulus_Pa,
        )
        hertz_film = hertz.hertz_line_contact(
            load_per_length_N_per_m, contact.radius_m, contact.reduced_modulus_Pa
        ).film_scale_m
        start, end = steady_domain(moes_load, contact.roughness_rms_m / hertz_film)
        if u < 0:  # the inlet is on the +x side
            start, end = -end, -start
        settings = replace(settings, domain_start=start, domain_end=end)
    disc = discretise(contact, settings, load_per_length_N_per_m, abs(u) or 1.0)
    cond = Conditions(entrainment=math.copysign(1.0, u) if u else 0.0, load=math.pi / 2)
    if initial_unknowns is not None and disc.jfo and initial_unknowns.size == disc.n + 1:
        # a penalty solution's (Q, H0): start from it with a full film
        initial_unknowns = disc.state(initial_unknowns[:-1], float(initial_unknowns[-1]))
    z, report = solve_steady_robust(disc, initial_unknowns, cond)
    if not report.converged:
        r, _ = disc.residual(z, cond)
        raise ConvergenceError(
            f"steady EHL solve did not converge: {report.message}; "
            f"last correction {report.last_correction:.3g}, "
            f"max residual {np.max(np.abs(r)):.3g}"
            + outside_verified_range(contact, load_per_length_N_per_m, u)
        )
    prof = contact_profiles(disc, z)
    summ = contact_summary(
        disc,
        prof,
        np.array([load_per_length_N_per_m]),
        np.array([u]),
        disc.content(z) if disc.jfo else None,
    )
    # one state: drop the step axis of every per-state field, by name (the grid has none)
    prof = dataclasses.replace(
        prof,
        **{
            f.name: np.asarray(getattr(prof, f.name))[0]
            for f in dataclasses.fields(ContactProfiles)
            if f.name != "x_m"
        },
    )
    summ = ContactSummary(
        **{f.name: np.asarray(getattr(summ, f.name))[0] for f in dataclasses.fields(ContactSummary)}
    )
    return SteadySolution(
        contact, settings, disc.scales, float(load_per_length_N_per_m), u, prof, summ, report, z
    )
