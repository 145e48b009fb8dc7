"""Newton iterations: the damped full Newton of the steady solves and the chord (simplified
Newton) iteration of the transient steps with reused factorisations and Woodbury row updates.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.linalg.lapack import dgesv as _gesv

from kneetribo.solvers.ehl.contact import Conditions, NewtonReport
from kneetribo.solvers.ehl.discretisation import CORRECTION_NORM_FLOOR, LineContactDiscretisation
from kneetribo.solvers.ehl.linalg import Factorisation
from kneetribo.solvers.ehl.start import balance_cavitated

#: A stalled full step below this correction has converged (docs/solver.md, "Tuning constants").
ROUNDING_FLOOR = 1e-6

#: Newton damping: most a step may thin the film anywhere (docs/solver.md, "Tuning constants").
FILM_THINNING_LIMIT = 0.75

#: Chord: refactor when the contraction rate exceeds this (docs/solver.md, "Tuning constants").
CHORD_REFACTOR_CONTRACTION = 0.5

#: Chord: ... after this many iterations on one factorisation (docs/solver.md, "Tuning constants").
CHORD_REFACTOR_AGE = 2

#: Chord: a fresh first iteration converges below this (docs/solver.md, "Tuning constants").
CHORD_FIRST_ITERATION_FRACTION = 0.1

#: JFO chord: keep factors when one more iteration should do (docs/solver.md, "Tuning constants").
JFO_MASS_KEEP_FACTORS = True

#: JFO chord: solve through the N+1 Schur complement (docs/solver.md, "Tuning constants").
JFO_SCHUR = True

#: JFO chord: Woodbury-update rows whose pivots moved more (docs/solver.md, "Tuning constants").
JFO_ROW_UPDATE_CHANGE = 0.1

#: JFO chord: at most this many updated rows (docs/solver.md, "Tuning constants").
JFO_ROW_UPDATE_MAX = 64

#: JFO steady Newton: film content projected on this range (docs/solver.md, "Tuning constants").
JFO_NEWTON_CONTENT_RANGE = (0.0, 1.0)


def newton_damped(
    disc: LineContactDiscretisation,
    z0: np.ndarray,
    cond: Conditions,
    max_iterations: int | None = None,
    balance: bool = False,
    confirm_stall: bool = False,
) -> tuple[np.ndarray, NewtonReport]:
    """Full Newton, damped so that no step thins the film anywhere by more than 75 %.

    A merit-function line search stalls on the kinks of the cavitation penalty; limiting the
    film change is what keeps the iterates physical (``H > 0``) from a Hertzian start, and
    full steps are taken as soon as they are safe, which restores quadratic convergence.

    A full step whose correction is below :data:`ROUNDING_FLOOR` and less than halved counts
    as converged (stalled at the rounding floor). With ``confirm_stall`` (the steady solves
    of :func:`solve_steady`) the previous correction must have been below the floor too:
    the single test also stopped iterations that were still converging (correction 1e-6,
    the next two 6e-9 and 8e-12; the state then differs from the converged one by ~1e-6,
    and depends on the start).
    """
    report = NewtonReport()
    tol = disc.settings.newton_tolerance
    max_iterations = max_iterations or disc.settings.max_newton_iterations
    z = z0.copy()
    for it in range(1, max_iterations + 1):
        r, fields = disc.residual(z, cond)
        if not np.all(np.isfinite(r)):
            report.message = "non-finite residual"
            break
        factors = Factorisation(disc.kernels)
        try:
            if disc.jfo and JFO_SCHUR:  # the N+1 Schur complement, not the 2N+1 LU
                factors.factorise_jfo(disc.jfo_jacobian(fields, cond), exact=True)
            else:
                factors.factorise(disc.jacobian(fields, cond))
        except (ValueError, np.linalg.LinAlgError) as exc:
            report.message = f"singular Jacobian: {exc}"
            break
        report.factorisations += 1
        dz = factors.solve(r)
        film = fields["h"]
        film_change = -(disc.kernel @ dz[: disc.n]) - dz[-1]
        with np.errstate(divide="ignore"):
            limit = np.where(film_change < 0, -FILM_THINNING_LIMIT * film / film_change, np.inf)
        step = min(1.0, float(np.min(limit)))
        z = z - step * dz
        if disc.jfo:  # projected onto the content's range (JFO_NEWTON_CONTENT_RANGE)
            content = z[disc.n : 2 * disc.n]
            np.clip(content, *JFO_NEWTON_CONTENT_RANGE, out=content)
        report.iterations = it
        previous, report.last_correction = report.last_correction, disc.correction_norm(dz, z)
        # Thin films make the Jacobian ill-conditioned (condition ~1e10): full steps then
        # stall at a rounding floor above a tight tolerance; a full step that is small and no
        # longer contracting is converged as far as floating point allows.
        stalled = (
            report.last_correction < ROUNDING_FLOOR
            and report.last_correction > 0.5 * previous
            and (not confirm_stall or previous < ROUNDING_FLOOR)
        )
        if step == 1.0 and (report.last_correction < tol or stalled):
            report.converged = True
            break
        if balance:
            z = balance_cavitated(disc, z, cond)
    else:
        report.message = f"no convergence in {max_iterations} iterations"
    return z, report


def solve_with_fresh_complementarity(
    disc: LineContactDiscretisation, factors: Factorisation, r: np.ndarray, fields: dict
) -> np.ndarray:
    """JFO chord correction with the complementarity rows of the nodes that changed updated.

    Where the pivot entries of a node's row ``phi_i(P_i, 1 - theta_i)`` moved by more than
    :data:`JFO_ROW_UPDATE_CHANGE` since the factorisation (a node crossing the corner of
    the Fischer–Burmeister function: cavitation or reformation), the stale row is replaced
    by the current one through the Woodbury formula on the factors: ``k`` more solves and a
    ``k × k`` system (the solves ``J^-1 e_{N+i}`` are kept with the factors: a node's
    column is solved once per factorisation). With more than :data:`JFO_ROW_UPDATE_MAX`
    such nodes the plain chord correction is returned. Only the iteration matrix changes,
    not the residual or the stop.
    """
    n = disc.n
    schur = factors.schur
    parts = schur["parts"]
    a_ref, d_ref = parts.pivot_q, parts.pivot_theta
    # the slopes once, for the pivots and the rows
    fb_p, fb_b = disc._complementarity_slopes(fields)
    dpa = fields["dpa"]
    if disc.kernels is not None:  # the same, compiled
        changed = disc.kernels.changed_complementarity_rows(
            fb_p, fb_b, dpa, disc.kernel_diagonal, a_ref, d_ref, JFO_ROW_UPDATE_CHANGE
        )
        x0 = factors.solve(r)
        if changed.size == 0 or changed.size > JFO_ROW_UPDATE_MAX:
            return x0
        columns = update_columns(disc, factors, changed)
        return disc.kernels.woodbury_correction(
            x0, changed, columns, fb_p, fb_b, dpa, disc.kernel, a_ref, d_ref, parts.asperity_slope
        )
    a_new, d_new = disc.complementarity_pivots(fields, (fb_p, fb_b))
    changed = np.flatnonzero(np.abs(a_new - a_ref) + np.abs(d_new - d_ref) > JFO_ROW_UPDATE_CHANGE)
    x0 = factors.solve(r)
    if changed.size == 0 or changed.size > JFO_ROW_UPDATE_MAX:
        return x0
    # J_new = J + E v: v = the current complementarity rows of the changed nodes less the
    # stale ones of the factored parts, made directly as their difference entry by entry
    # (off the rows' nonzeros both are 0, and 0 - 0 is the 0 of the difference)
    fb_p, dpa = fb_p[changed], dpa[changed]
    slope, slope_ref = fb_p * dpa, parts.asperity_slope[changed]
    kernel_rows = disc.kernel[changed]
    k = np.arange(changed.size)
    v = np.zeros((changed.size, disc.size))
    np.subtract(-slope[:, None] * kernel_rows, -slope_ref[:, None] * kernel_rows, out=v[:, :n])
    v[k, changed] = (fb_p - slope * kernel_rows[k, changed]) - a_ref[changed]
    v[k, n + changed] = -fb_b[changed] - d_ref[changed]
    v[:, -1] = -slope - -slope_ref
    w = update_columns(disc, factors, changed).take(changed, axis=1)
    m = np.eye(changed.size) + v @ w
    # the k x k system by LAPACK gesv directly (what np.linalg.solve calls, the same
    # solution to the bit, without its argument handling: ~5 us of a ~10 us call)
    solution, info = _gesv(m, v @ x0)[2:]
    if info > 0:
        raise np.linalg.LinAlgError("Singular matrix")
    return x0 - w @ solution


def damped_update(
    disc: LineContactDiscretisation, z: np.ndarray, dz: np.ndarray, film: np.ndarray
) -> tuple[np.ndarray, float, float]:
    """The chord iteration's update ``z - damping dz``, its correction norm and damping."""
    film_change = -(disc.kernel @ dz[: disc.n]) - dz[-1]
    # the step limit -FILM_THINNING_LIMIT H / dH of the thinning nodes (inf elsewhere)
    thinning = film_change < 0
    damping = 1.0
    if thinning.any():
        limit = -FILM_THINNING_LIMIT * film[thinning] / film_change[thinning]
        damping = min(1.0, float(limit.min()))
    if damping == 1.0:  # the undamped step (most): 1.0 * x is x, to the bit
        z_new = z - dz
        thinnest = float((film + film_change).min())
    else:
        z_new = z - damping * dz
        thinnest = float((film + damping * film_change).min())
    return z_new, disc.correction_norm(dz, z_new, thinnest), damping


def update_columns(
    disc: LineContactDiscretisation, factors: Factorisation, changed: np.ndarray
) -> np.ndarray:
    """The solves ``J^-1 e_{N+i}`` of the Woodbury row update, column ``i`` node ``i``'s,
    those of the ``changed`` nodes made where missing.

    ``w = J^-1 E``: a node's column depends on the factors only, so it is kept with them
    (the changed nodes of one factorisation's iterations are mostly the same ones) in a
    (2N+1) × N array; the missing ones are solved together (one LAPACK getrs for all).
    """
    n, schur = disc.n, factors.schur
    if "update_columns" not in schur:
        schur["update_columns"] = np.empty((disc.size, n))
        schur["update_known"] = np.zeros(n, dtype=bool)
    columns, known = schur["update_columns"], schur["update_known"]
    missing = changed[~known[changed]]
    if missing.size:
        unit = np.zeros((disc.size, missing.size))
        unit[n + missing, np.arange(missing.size)] = 1.0
        columns[:, missing] = factors.solve(unit)
        known[missing] = True
    return columns


def newton_chord(
    disc: LineContactDiscretisation,
    z0: np.ndarray,
    cond: Conditions,
    factors: Factorisation,
    max_iterations: int,
    tol: float,
) -> tuple[np.ndarray, NewtonReport]:
    """Simplified Newton reusing ``factors``; refactors when contraction is slow.

    Stopping test of Hairer & Wanner (1996, eq. IV.8.10): with the contraction rate
    ``theta_k = |dz_k| / |dz_{k-1}|`` the remaining error is about
    ``theta/(1-theta) |dz_k|``. A correction from a stale Jacobian that grows
    (``theta >= 1``) is discarded and the Jacobian refactored at the last good iterate; the
    iteration budget bounds the rest, after which the caller shortens the step. JFO: the
    stop needs the cell balances as well (:meth:`LineContactDiscretisation.mass_residual_ratio`);
    after a failed check the factors are refactored unless the last contraction rate
    predicts one more iteration meets them (:data:`JFO_MASS_KEEP_FACTORS`), and the
    factored matrix may lack negligible asperity couplings
    (:data:`JFO_COUPLING_DROP_FRACTION`): only the iteration matrix is approximate.
    """
    report = NewtonReport()
    z = z0.copy()
    previous = math.inf
    age = 1_000  # iterations since the factorisation in `factors` was made
    pending = False  # JFO: converged by the correction, the mass residual still to check
    pending_rate = math.inf  # ... and the contraction rate of the iteration that got there
    evaluated = False  # r and fields are those of the current z (kept over a refactoring)
    for it in range(1, max_iterations + 1):
        if not evaluated:
            r, fields = disc.residual(z, cond)
        evaluated = False
        if not np.isfinite(r).all():
            report.message = "non-finite residual"
            return z, report
        if pending:
            ratio = disc.mass_residual_ratio(r, fields)
            if ratio <= 1.0:
                report.converged = True
                report.state_fields = fields  # those of z
                return z, report
            pending = False
            # a fresh Jacobian meets the balances in one or two iterations; the old one is
            # kept when its contraction rate predicts that one more iteration meets them
            keep = JFO_MASS_KEEP_FACTORS and pending_rate * ratio <= 1.0
            if age > 1 and not keep:
                factors.clear()
                previous = math.inf
        if factors.lu is None:
            try:
                if disc.jfo and JFO_SCHUR:
                    factors.factorise_jfo(disc.jfo_jacobian(fields, cond))
                else:
                    factors.factorise(disc.jacobian(fields, cond))
            except (ValueError, np.linalg.LinAlgError) as exc:
                report.message = f"singular Jacobian: {exc}"
                return z, report
            report.factorisations += 1
            age = 0
        age += 1
        if disc.jfo and age > 1 and factors.schur is not None and JFO_ROW_UPDATE_MAX > 0:
            dz = solve_with_fresh_complementarity(disc, factors, r, fields)
        else:
            dz = factors.solve(r)
        if disc.kernels is not None:  # the same update, compiled
            z_new, size, damping = disc.kernels.chord_update(
                z, dz, fields["h"], disc.kernel, FILM_THINNING_LIMIT, CORRECTION_NORM_FLOOR
            )
        else:
            z_new, size, damping = damped_update(disc, z, dz, fields["h"])
        report.iterations = it
        report.last_correction = size
        theta = size / previous if math.isfinite(previous) else math.nan
        if math.isfinite(theta) and theta >= 1.0 and age > 1:
            factors.clear()  # stale Jacobian: refactor at the last good iterate
            evaluated = True  # z is unchanged: its residual is still r (16 % of them)
            continue
        z = z_new
        if damping < 1.0:  # a damped step says nothing about the contraction rate
            previous = math.inf
            continue
        contracting = math.isfinite(theta) and theta < 1.0
        if (contracting and theta / (1.0 - theta) * size < tol) or (
            age == 1 and size < CHORD_FIRST_ITERATION_FRACTION * tol
        ):
            if disc.jfo:  # the stop also needs the cell balances (mass) to be met
                pending = True
                pending_rate = theta if contracting else math.inf
                previous = size
                continue
            report.converged = True
            return z, report
        if math.isfinite(theta) and theta > CHORD_REFACTOR_CONTRACTION and age > CHORD_REFACTOR_AGE:
            factors.clear()
        previous = size
    if pending:
        r, fields = disc.residual(z, cond)
        if np.all(np.isfinite(r)) and disc.mass_residual_converged(r, fields):
            report.converged = True
            report.state_fields = fields  # those of z
            return z, report
    report.message = f"no convergence in {max_iterations} simplified-Newton iterations"
    return z, report
