"""Levenberg-Marquardt root of a residual in physical units (generic; no OpenSim, no msk).

The equilibrium of the secondary knee coordinates (:mod:`kneetribo.msk.knee.equilibrium`)
is the root of a residual ``R(q)`` of generalized forces: N for the translations, N m for the
rotations. This module solves ``R(q) = 0`` for any ``evaluate(q)`` that returns an object with
``residual`` and ``jacobian`` (an approximation of ``dR/dq``).

Solver: Levenberg-Marquardt on the scaled residual ``W R`` (``W = 1 / tolerance``: N for the
translations, N m for the rotations) in scaled variables (1 mm, 0.02 rad: a 1 mm slide at a
50 mm lever), a step limit (1 mm, 0.05 rad), a chord (second-order) correction of rejected
steps, and the stop test *in the units of the tolerance*: converged when the norm of the
translational generalized forces is below ``force_tolerance_N`` (1 N), the norm of the
rotational ones below ``moment_tolerance_Nm`` (0.1 N m), and the Newton estimate of the
remaining kinematic error below 50 µm and 0.1°. When no trial step reduces the residual
(:attr:`EquilibriumSettings.max_rejections` in a row) the Jacobian is replaced by central
finite differences of the residual for one step; if that does not help either, the solve
ends as ``stalled``. A solve that does not converge is reported with its reason
(``max_iterations``, ``stalled``, ``non_finite``), never silently.

References
----------
Marquardt, D. W. (1963). An algorithm for least-squares estimation of nonlinear parameters.
*J. SIAM* 11, 431-441.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

#: Stop reasons of :class:`SolveReport`.
CONVERGED, MAX_ITERATIONS, STALLED, NON_FINITE = (
    "converged", "max_iterations", "stalled", "non_finite")

#: Marquardt parameter growth when the damped normal equations are singular or the trial
#: residual is not finite.
DAMPING_GROWTH_FAILED = 4.0
#: Marquardt parameter growth after a trial step that does not reduce the residual.
DAMPING_GROWTH_REJECTED = 8.0
#: Marquardt parameter division after an accepted step, and its floor.
DAMPING_DECREASE = 3.0
MIN_DAMPING = 1e-9
#: Finite-difference Jacobian of the residual: its steps are this many times the inner
#: (path-length, frame-transform) steps ``fd_translation_m`` / ``fd_rotation_rad``.
FD_RESIDUAL_STEP_FACTOR = 10.0


@dataclass(frozen=True)
class EquilibriumSettings:
    """Solver settings.

    Attributes
    ----------
    force_tolerance_N, moment_tolerance_Nm : float
        Convergence: norm of the translational generalized forces [N] and of the rotational
        ones [N m] below these. Defaults 1 N and 0.1 N m: 1 % of a 100 N joint load; 0.1 N m
        moves 2 N between compartments 45 mm apart (the condylar spacing) or the centre of
        pressure of a 100 N load by 1 mm. The solution is resolved much better than the
        residual suggests: the contact stiffness (10^6 N/m) makes 1 N worth < 1 µm normal to
        the insert, but in the soft directions (IE rotation, AP translation at mid-flexion,
        stiffness of order 10-100 N m/rad) 0.1 N m alone would leave up to 0.4° of IE
        rotation undetermined (measured on the DM sweep), hence the second test:
    translation_tolerance_m, rotation_tolerance_rad : float
        Convergence also needs the Newton estimate ``|J^-1 R|`` of the remaining error below
        these (50 µm, 0.1°; the fluoroscopic accuracy of implant kinematics is about 0.5 mm
        and 0.5°). ``inf`` disables the test.
    max_iterations : int
        Levenberg-Marquardt iterations (accepted steps).
    translation_scale_m, rotation_scale_rad : float
        Variable scaling (1 mm, 0.02 rad: a rotation that slides a point 50 mm away by 1 mm).
    max_step_translation_m, max_step_rotation_rad : float
        Largest change per iteration of any translation / rotation (1 mm, 0.05 rad; the
        contact search depth, 3 mm, is larger than the translational step).
    fd_translation_m, fd_rotation_rad : float
        Central-difference steps for the path lengths and the frame transforms.
    max_depth_m : float
        Deepest penetration searched by the contact rays (OpenSim-JAM's max_proximity).
    initial_damping : float
        Initial Marquardt parameter.
    max_rejections : int
        Rejected trial steps in a row (the damping grows 4-8x each time) before the Jacobian
        is replaced by central finite differences of the residual; if that does not help
        either, the solve ends as ``stalled``.
    secant_correction : bool
        Correct the analytic Jacobian by a structured Broyden (secant) update after each
        accepted step: ``J = J_analytic(q) + C``, ``C`` updated so that ``J dq = dR`` for the
        last step (it learns the missing twist-variation and path-curvature terms). Off by
        default: the contact patch changes between steps and the update then misleads.
    second_order_correction : bool
        When a step is rejected, try a chord step from the trial point (same matrix) before
        increasing the damping: a tangential slide on the curved insert creates a normal
        penetration that the linear model does not predict (the first-order step is then
        rejected again and again; with the correction the iteration keeps Newton's rate).
    """

    force_tolerance_N: float = 1.0
    moment_tolerance_Nm: float = 0.1
    translation_tolerance_m: float = 5e-5
    rotation_tolerance_rad: float = float(np.radians(0.1))
    max_iterations: int = 60
    translation_scale_m: float = 1e-3
    rotation_scale_rad: float = 0.02
    max_step_translation_m: float = 1e-3
    max_step_rotation_rad: float = 0.05
    fd_translation_m: float = 1e-5
    fd_rotation_rad: float = 1e-4
    max_depth_m: float = 0.003
    initial_damping: float = 1e-3
    max_rejections: int = 6
    secant_correction: bool = False
    second_order_correction: bool = True


#: The default settings (one immutable instance, the default argument of the solves).
DEFAULT_SETTINGS = EquilibriumSettings()


@dataclass(frozen=True)
class SolveReport:
    """Outcome of one equilibrium solve.

    Attributes
    ----------
    converged : bool
    reason : str
        ``converged``, ``max_iterations``, ``stalled`` (no step reduced the residual, even with
        a finite-difference Jacobian) or ``non_finite``.
    iterations : int
        Accepted steps.
    n_evaluations : int
        Residual evaluations (each: 1 + 2 n poses for the path lengths and transforms, one
        contact evaluation).
    force_residual_N, moment_residual_Nm : float
        Norms of the translational [N] and rotational [N m] generalized-force residual.
    step_norm_m, step_norm_rad : float
        Size of the last accepted step (translations [m], rotations [rad]).
    time_s : float
        Wall time of the solve.
    n_fd_jacobians : int
        Times the analytic Jacobian was replaced by finite differences.
    history : tuple
        Per accepted iterate ``(|R_F| [N], |R_M| [N m], Marquardt parameter)``.
    error_estimate_m, error_estimate_rad : float
        Newton estimate ``|J^-1 R|`` of the distance to the exact root at the end (largest
        translation [m], largest rotation [rad]): what the residual tolerance means in
        kinematics (the soft directions, AP and IE, dominate).
    """

    converged: bool
    reason: str
    iterations: int
    n_evaluations: int
    force_residual_N: float
    moment_residual_Nm: float
    step_norm_m: float
    step_norm_rad: float
    time_s: float
    n_fd_jacobians: int = 0
    history: tuple[tuple[float, float, float], ...] = ()
    error_estimate_m: float = float("nan")
    error_estimate_rad: float = float("nan")

    def summary(self) -> str:
        return (f"{self.reason}: |R_F| {self.force_residual_N:.3g} N, |R_M| "
                f"{self.moment_residual_Nm:.3g} N m, {self.iterations} it, "
                f"{self.n_evaluations} eval, {self.time_s:.2f} s")


class ResidualEvaluation(Protocol):
    """What ``evaluate(q)`` returns: the residual and its (approximate) Jacobian."""

    residual: np.ndarray
    jacobian: np.ndarray


def residual_norms(residual, rotational) -> tuple[float, float]:
    """Norms of the translational [N] and rotational [N m] parts of a residual."""
    r = np.asarray(residual, dtype=float)
    return float(np.linalg.norm(r[~rotational])), float(np.linalg.norm(r[rotational]))


# --------------------------------------------------------------------------------------------
# iteration state and its steps
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Scaling:
    """Per-coordinate scales: variables, residuals (the tolerances) and the step limit."""

    rotational: np.ndarray
    variables: np.ndarray
    residuals: np.ndarray
    max_step: np.ndarray

    @classmethod
    def of(cls, rotational, s: EquilibriumSettings) -> _Scaling:
        rot = np.asarray(rotational, dtype=bool)
        return cls(rot, np.where(rot, s.rotation_scale_rad, s.translation_scale_m),
                   np.where(rot, s.moment_tolerance_Nm, s.force_tolerance_N),
                   np.where(rot, s.max_step_rotation_rad, s.max_step_translation_m))

    def limit(self, dq: np.ndarray) -> np.ndarray:
        """``dq`` shrunk (direction kept) so that no coordinate exceeds its step limit."""
        ratio = np.max(np.abs(dq) / self.max_step)
        return dq / ratio if ratio > 1.0 else dq


@dataclass
class _State:
    """The Levenberg-Marquardt iterate and its bookkeeping."""

    q: np.ndarray
    ev: ResidualEvaluation
    jac: np.ndarray
    lam: float
    step: np.ndarray
    corr: np.ndarray
    n_eval: int = 1
    iterations: int = 0
    n_fd: int = 0
    fd_at: np.ndarray | None = None
    history: list = field(default_factory=list)


def _converged(ev: ResidualEvaluation, jac, sc: _Scaling, s: EquilibriumSettings) -> bool:
    """The residual norms below the tolerances and the Newton error estimate below its own."""
    rot = sc.rotational
    f, m = residual_norms(ev.residual, rot)
    if f > s.force_tolerance_N or m > s.moment_tolerance_Nm:
        return False
    if not (np.isfinite(s.translation_tolerance_m) or np.isfinite(s.rotation_tolerance_rad)):
        return True
    try:
        est = np.abs(np.linalg.solve(jac, ev.residual))
    except np.linalg.LinAlgError:
        return True
    return bool(np.all(est[~rot] <= s.translation_tolerance_m)
                and np.all(est[rot] <= s.rotation_tolerance_rad))


def _fd_jacobian(evaluate, q, sc: _Scaling, s: EquilibriumSettings) -> tuple[np.ndarray, int]:
    """Central finite differences of the residual and the number of evaluations they took."""
    out = np.empty((len(q), len(q)))
    for k in range(len(q)):
        h = s.fd_rotation_rad if sc.rotational[k] else s.fd_translation_m
        h *= FD_RESIDUAL_STEP_FACTOR  # residual differences: larger than the inner steps
        dq = np.zeros_like(q)
        dq[k] = h
        out[:, k] = (evaluate(q + dq).residual - evaluate(q - dq).residual) / (2 * h)
    return out, 2 * len(q)


def _chord_step(evaluate, st: _State, dq, trial, normal, js, sc: _Scaling):
    """Chord step from the trial point with the same matrix: removes the stiff
    (normal-contact) residual that a tangential step creates on curved surfaces.
    Returns the step and its evaluation (the first-order ones if the chord's is not finite)."""
    dz2 = -np.linalg.solve(normal, js.T @ (trial.residual / sc.residuals))
    dq2 = sc.limit(dq + dz2 * sc.variables)
    trial2 = evaluate(st.q + dq2)
    st.n_eval += 1
    if np.all(np.isfinite(trial2.residual)):
        return dq2, trial2
    return dq, trial


def _accept(st: _State, dq, trial, sc: _Scaling, s: EquilibriumSettings) -> None:
    """Move to ``q + dq`` (secant update of the Jacobian correction first, if enabled)."""
    if s.secant_correction:
        # structured secant update: J = J_analytic + C with (J_a + C) dq = dR
        zq = dq / sc.variables
        mismatch = (trial.residual - st.ev.residual) - (trial.jacobian + st.corr) @ dq
        st.corr = st.corr + np.outer(mismatch, zq / sc.variables) / (zq @ zq)
    st.q, st.ev, st.step = st.q + dq, trial, dq
    st.jac = st.ev.jacobian + st.corr
    st.lam = max(st.lam / DAMPING_DECREASE, MIN_DAMPING)
    st.history.append((*residual_norms(st.ev.residual, sc.rotational), st.lam))


def _damped_step(evaluate, st: _State, sc: _Scaling, s: EquilibriumSettings) -> bool:
    """One Levenberg-Marquardt iteration: up to ``max_rejections`` trial steps with growing
    damping (each rejected one first tried with the chord correction). True if one step
    reduced the scaled residual and was accepted."""
    rs = st.ev.residual / sc.residuals
    js = st.jac * sc.variables[None, :] / sc.residuals[:, None]
    a = js.T @ js
    g = js.T @ rs
    d = np.diag(a).copy()
    d[d <= 0] = 1.0
    for _ in range(s.max_rejections):
        normal = a + st.lam * np.diag(d)
        try:
            dz = -np.linalg.solve(normal, g)
        except np.linalg.LinAlgError:
            st.lam *= DAMPING_GROWTH_FAILED
            continue
        dq = sc.limit(dz * sc.variables)
        trial = evaluate(st.q + dq)
        st.n_eval += 1
        if not np.all(np.isfinite(trial.residual)):
            st.lam *= DAMPING_GROWTH_FAILED
            continue
        if (s.second_order_correction
                and np.linalg.norm(trial.residual / sc.residuals) >= np.linalg.norm(rs)):
            dq, trial = _chord_step(evaluate, st, dq, trial, normal, js, sc)
        if np.linalg.norm(trial.residual / sc.residuals) < np.linalg.norm(rs):
            _accept(st, dq, trial, sc, s)
            return True
        st.lam *= DAMPING_GROWTH_REJECTED
    return False


def _switch_to_fd_jacobian(evaluate, st: _State, sc: _Scaling, s: EquilibriumSettings):
    """Replace the Jacobian by finite differences for the next step only (the analytic one
    is back after it) and reset the damping."""
    st.jac, n = _fd_jacobian(evaluate, st.q, sc, s)
    st.n_eval += n
    if s.secant_correction:
        st.corr = st.jac - st.ev.jacobian
    st.fd_at = st.q.copy()
    st.n_fd += 1
    st.lam = s.initial_damping


def _iterate(evaluate, st: _State, sc: _Scaling, s: EquilibriumSettings) -> str:
    """Iterate until converged, stalled or out of iterations; the stop reason."""
    if not np.all(np.isfinite(st.ev.residual)):
        return NON_FINITE
    while st.iterations < s.max_iterations:
        if _converged(st.ev, st.jac, sc, s):
            return CONVERGED
        if _damped_step(evaluate, st, sc, s):
            st.iterations += 1
            continue
        if st.fd_at is not None and np.array_equal(st.q, st.fd_at):
            return STALLED
        _switch_to_fd_jacobian(evaluate, st, sc, s)
    return CONVERGED if _converged(st.ev, st.jac, sc, s) else MAX_ITERATIONS


def _error_estimate(jac, residual, rot) -> tuple[float, float]:
    """Largest translation [m] and rotation [rad] of the Newton step ``|J^-1 R|``."""
    try:
        est = np.abs(np.linalg.solve(jac, residual))
    except np.linalg.LinAlgError:
        return float("nan"), float("nan")
    est_m = float(est[~rot].max()) if (~rot).any() else 0.0
    est_rad = float(est[rot].max()) if rot.any() else 0.0
    return est_m, est_rad


def _report(st: _State, reason: str, sc: _Scaling, t0: float) -> SolveReport:
    rot = sc.rotational
    f, m = residual_norms(st.ev.residual, rot)
    est_m, est_rad = _error_estimate(st.jac, st.ev.residual, rot)
    return SolveReport(
        converged=reason == CONVERGED, reason=reason, iterations=st.iterations,
        n_evaluations=st.n_eval, force_residual_N=f, moment_residual_Nm=m,
        step_norm_m=float(np.linalg.norm(st.step[~rot])), step_norm_rad=float(
            np.linalg.norm(st.step[rot])), time_s=time.perf_counter() - t0,
        n_fd_jacobians=st.n_fd, history=tuple(st.history), error_estimate_m=est_m,
        error_estimate_rad=est_rad)


def solve_equilibrium(
    evaluate: Callable[[np.ndarray], ResidualEvaluation],
    q0,
    rotational,
    settings: EquilibriumSettings = DEFAULT_SETTINGS,
) -> tuple[ResidualEvaluation, SolveReport]:
    """Levenberg-Marquardt root of ``evaluate(q).residual`` (generic; no OpenSim).

    Parameters
    ----------
    evaluate : callable
        ``q -> evaluation`` with ``residual`` and ``jacobian`` (e.g. the knee's
        :class:`~kneetribo.msk.knee.generalized_forces.Evaluation`).
    q0 : array_like
        Start.
    rotational : array_like of bool
        Which coordinates are rotations (their residuals are moments [N m]).
    settings : EquilibriumSettings

    Returns
    -------
    (evaluation, SolveReport)
        The last accepted evaluation and the report.
    """
    t0 = time.perf_counter()
    sc = _Scaling.of(rotational, settings)
    q = np.array(q0, dtype=float)
    ev = evaluate(q)
    st = _State(q=q, ev=ev, jac=ev.jacobian, lam=settings.initial_damping,
                step=np.zeros_like(q), corr=np.zeros((len(q), len(q))))
    st.history.append((*residual_norms(ev.residual, sc.rotational), st.lam))
    reason = _iterate(evaluate, st, sc, settings)
    return st.ev, _report(st, reason, sc, t0)
