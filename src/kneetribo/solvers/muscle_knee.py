"""The knee-and-muscle solve of one gait frame (COMAK class), on plain arrays.

Unknowns: the activations ``a`` of the muscles, reserve generalized forces ``r`` on the
primary coordinates, and the secondary coordinates ``q_s`` (knee and patella). Equations, one
per equation coordinate ``k`` (primary P, then secondary S)::

    sum_i A_ki (a_i C_i + P_i) + tau_passive,k(q_s) + [r_k if k in P] = tau_ID,k

with ``A`` the muscles' generalized force per newton (moment arms), ``C`` their force at full
activation, ``P`` their passive force, ``tau_passive`` the ligaments' and contacts'
generalized forces and ``tau_ID`` the inverse-dynamics generalized forces of the frame (what
all internal forces together must supply). Objective: the recruitment criterion
``sum_i w_i a_i^p + w_r sum_k (r_k / 1 N m)^2``.

Scheme: sequential linearisation, as COMAK (Smith et al. 2019; ``COMAKTool.cpp``) — at the
current ``q_s`` the passive forces are linearised, ``tau(q_s + dq) = tau_0 + K dq``, the
secondary equations are solved for ``dq`` *as a function of the muscle forces* and eliminated,

    dq = -K_SS^-1 (A_S F + tau_S0 - tau_ID,S),
    (A_P - K_PS K_SS^-1 A_S) F + r = tau_ID,P - tau_P0 + K_PS K_SS^-1 (tau_S0 - tau_ID,S),

so the muscles are recruited knowing what their pull does to the secondary equilibrium (the
quadriceps, which insert on the patella, get their knee-extension lever through the patellar
tendon's stiffness; hamstrings and gastrocnemii load the tibiofemoral contact). The
recruitment problem is then one small convex optimisation (SciPy SLSQP), ``q_s`` takes the step
``dq`` (limited per iteration), and the pose is re-linearised until the full nonlinear
residuals at the current pose and forces are within tolerance. Differences from COMAK: the
secondary step is eliminated exactly instead of being an optimisation variable (same optimum of
the linearised problem, fewer variables), and convergence is tested on the residuals, not only
on the step.

References
----------
Smith CR, Brandon SCE, Thelen DG (2019). Can altered neuromuscular coordination restore soft
tissue loading patterns in anterior cruciate ligament and menisci deficient knees during
walking? *J Biomech* 82:124-133.
Crowninshield RD, Brand RA (1981). A physiologically based criterion of muscle force
prediction in locomotion. *J Biomech* 14:793-801.
Happee R (1994). Inverse dynamic optimization including muscular dynamics, a new simulation
method applied to goal directed movements. *J Biomech* 27:953-960 (volume-weighted criterion).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Protocol

import numpy as np
from scipy.optimize import minimize

from kneetribo.solvers.recruitment import MIN_ACTIVATION


class Linearized(Protocol):
    """What the solve needs of one pose (:class:`kneetribo.msk.knee.implant_knee.Linearization`)."""

    n_primary: int
    passive_gf: np.ndarray
    stiffness: np.ndarray
    muscle_gf_per_N: np.ndarray


@dataclass(frozen=True)
class RecruitmentCriterion:
    """``sum_i w_i a_i^p`` with ``w_i = 1`` or ``w_i = V_i / mean(V)`` (muscle volumes).

    Attributes
    ----------
    name : str
    exponent : float
        ``p`` (>= 1).
    volume_weighted : bool
    reserve_weight : float
        Weight of ``(r / 1 N m)^2`` per reserve (a reserve of 10 N m costs as much as
        ``100 / reserve_weight`` muscles at full activation).
    """

    name: str
    exponent: float
    volume_weighted: bool
    reserve_weight: float = 1.0

    def __post_init__(self):
        if not self.exponent >= 1:
            raise ValueError(f"recruitment exponent must be >= 1, not {self.exponent}")

    def weights(self, volume_m3) -> np.ndarray:
        v = np.asarray(volume_m3, dtype=float)
        return v / v.mean() if self.volume_weighted else np.ones_like(v)


#: The seed paper's AnyBody criterion: polynomial, exponent 5, unweighted.
PAPER = RecruitmentCriterion("paper", 5.0, False)
#: COMAK's criterion on DM (jam-resources exampleWalkingTKA.m; COMAKTarget.cpp): exponent 2,
#: weighted by muscle volume.
VOLUME_WEIGHTED_2 = RecruitmentCriterion("volume-weighted-2", 2.0, True)
#: Named presets (``--recruitment``, study key ``[msk] recruitment``).
RECRUITMENT_PRESETS = {c.name: c for c in (PAPER, VOLUME_WEIGHTED_2)}


@dataclass(frozen=True)
class MuscleKneeSettings:
    """Stop limits and step limits of the per-frame solve.

    Attributes
    ----------
    criterion : RecruitmentCriterion
    max_iterations : int
        Linearisations per frame.
    max_step_translation_m, max_step_rotation_rad : float
        Largest change of a secondary coordinate per iteration (the contact ray depth, 3 mm,
        stays well above it).
    force_tolerance_N, moment_tolerance_Nm : float
        Converged when every equation's residual at the current pose and forces is below
        these (translations in N, rotations in N m) ...
    step_tolerance_m, step_tolerance_rad : float
        ... or when the Newton step that remains is below these (the faceted contact makes
        the residual piecewise smooth: it may stall at a few N while the pose is settled to
        well below fluoroscopy's 0.5 mm / 0.5 deg).
    min_activation : float
    damping_translation_N_per_m, damping_rotation_Nm_per_rad : float
        Stiffness floor added to the secondary equations' Jacobian (not to the residual):
        Levenberg damping for directions the passive structures barely hold.
    stall_iterations : int
        A frame whose best residual has not fallen by 1 % over this many iterations stops
        as ``stalled``.
    polish_iterations : int
        Iterations without damping in the muscles' levers after a damped solve converged
        (if they do not converge, the damped equilibrium is kept, reason
        ``converged (damped levers)``).
    """

    criterion: RecruitmentCriterion = VOLUME_WEIGHTED_2
    max_iterations: int = 30
    max_step_translation_m: float = 1e-3
    max_step_rotation_rad: float = 0.02
    force_tolerance_N: float = 2.0
    moment_tolerance_Nm: float = 0.2
    step_tolerance_m: float = 2e-5
    step_tolerance_rad: float = 2e-4
    min_activation: float = MIN_ACTIVATION
    damping_translation_N_per_m: float = 2e4
    damping_rotation_Nm_per_rad: float = 5.0
    stall_iterations: int = 8
    polish_iterations: int = 6


@dataclass(frozen=True)
class FrameSolution:
    """One frame's muscles and secondary coordinates.

    Attributes
    ----------
    q_secondary : numpy.ndarray
        Secondary coordinates at the solution [rad, m].
    activation : numpy.ndarray
    muscle_force_N : numpy.ndarray
        ``a C + P`` [N].
    reserve_gf : numpy.ndarray
        Reserves on the primary coordinates [N m].
    residual : numpy.ndarray
        All equations at the solution [N, N m] (reserves included).
    step : numpy.ndarray
        The Newton step left at the solution [rad, m].
    linearization : object
        The pose's linearisation (contact and ligament loads).
    iterations : int
    converged : bool
    reason : str
        ``converged``, ``step`` (settled by the step test), ``converged (damped levers)``
        (an equilibrium within tolerance whose muscle levers used the damped stiffness),
        ``max_iterations``, ``stalled`` or ``non_finite``.
    history : list of float
        Largest scaled residual per iteration.
    """

    q_secondary: np.ndarray
    activation: np.ndarray
    muscle_force_N: np.ndarray
    reserve_gf: np.ndarray
    residual: np.ndarray
    step: np.ndarray
    linearization: object
    iterations: int
    converged: bool
    reason: str
    history: list = field(default_factory=list)


def recruit(gf_per_activation, demand, weights, *, exponent: float, reserve_weight: float,
            min_activation: float = MIN_ACTIVATION, initial=None):
    """``min sum w a^p + w_r sum r^2`` s.t. ``B a + r = d``, ``a_min <= a <= 1``.

    Returns ``(a, r, success, message)``; ``r`` in the units of ``demand``.
    """
    b = np.atleast_2d(np.asarray(gf_per_activation, dtype=float))
    d = np.atleast_1d(np.asarray(demand, dtype=float))
    w = np.asarray(weights, dtype=float)
    m, k = b.shape[1], b.shape[0]
    scale = np.maximum(np.abs(b).max(axis=1), 1.0)  # O(1) constraint rows for SLSQP
    bs, ds = b / scale[:, None], d / scale
    # reserves in units of sqrt(cost): r = r' / sqrt(w_r), so both terms are O(1) for SLSQP
    root = np.sqrt(reserve_weight)
    x0 = np.zeros(m + k)
    x0[:m] = (np.full(m, 0.05) if initial is None
              else np.clip(np.asarray(initial, dtype=float), min_activation, 1.0))
    x0[m:] = root * (d - b @ x0[:m])
    p = exponent

    def objective(x):
        return float(w @ x[:m] ** p + x[m:] @ x[m:])

    def gradient(x):
        return np.concatenate([w * p * x[:m] ** (p - 1), 2 * x[m:]])

    jac = np.hstack([bs, np.diag(1.0 / (scale * root))])
    res = minimize(objective, x0, jac=gradient, method="SLSQP",
                   bounds=[(min_activation, 1.0)] * m + [(None, None)] * k,
                   constraints=[{"type": "eq", "fun": lambda x: jac @ x - ds,
                                 "jac": lambda x: jac}],
                   options={"ftol": 1e-12, "maxiter": 300})
    a = np.clip(res.x[:m], min_activation, 1.0)
    r = d - b @ a  # the reserves close the constraints exactly
    return a, r, bool(res.success), str(res.message)


def solve_frame(linearize: Callable[[np.ndarray], Linearized], *, capacity_N, passive_N,
                volume_m3, inverse_dynamics_gf, q0, rotational,
                settings: MuscleKneeSettings = MuscleKneeSettings(),
                initial_activation=None) -> FrameSolution:
    """Solve one frame from ``q0`` (see the module docstring).

    Parameters
    ----------
    linearize : callable
        ``q_s -> Linearized`` at the frame's primary pose.
    capacity_N, passive_N, volume_m3 : (m,) arrays
        Muscle force at full activation (active part), passive force, volume.
    inverse_dynamics_gf : (|E|,) array
        Inverse-dynamics generalized forces, equation coordinates in the linearisation's
        order [N, N m].
    q0 : (|S|,) array
        Start of the secondary coordinates (the previous frame's solution).
    rotational : (|E|,) bool array
        Which equation coordinates are rotations.
    """
    s = settings
    first = _iterate(linearize, capacity_N, passive_N, volume_m3, inverse_dynamics_gf, q0,
                     rotational, s, initial_activation, damped=True,
                     max_iterations=s.max_iterations)
    if not first.converged:
        return first
    # polish without damping (Newton from a converged point): the damped stiffness in the
    # muscles' levers leaves an equilibrium that is not the criterion's optimum (the unit
    # tests measure the difference)
    polish = _iterate(linearize, capacity_N, passive_N, volume_m3, inverse_dynamics_gf,
                      first.q_secondary, rotational, s, first.activation, damped=False,
                      max_iterations=s.polish_iterations)
    if polish.converged:
        return replace(polish, iterations=first.iterations + polish.iterations,
                       history=first.history + polish.history)
    return replace(first, reason="converged (damped levers)")


def _iterate(linearize, capacity_N, passive_N, volume_m3, inverse_dynamics_gf, q0, rotational,
             s: MuscleKneeSettings, initial_activation, *, damped: bool,
             max_iterations: int) -> FrameSolution:
    """Sequential linearisation from ``q0`` (see :func:`solve_frame`)."""
    c = np.asarray(capacity_N, dtype=float)
    pas = np.asarray(passive_N, dtype=float)
    tau_id = np.asarray(inverse_dynamics_gf, dtype=float)
    rot = np.asarray(rotational, dtype=bool)
    weights = s.criterion.weights(volume_m3)
    q = np.asarray(q0, dtype=float).copy()
    tol = np.where(rot, s.moment_tolerance_Nm, s.force_tolerance_N)
    a = initial_activation
    history = []
    reason = "max_iterations"
    relax = 1.0
    iterations = 0
    for iterations in range(1, max_iterations + 1):  # noqa: B007 - the count is reported
        lin = linearize(q)
        n_p = lin.n_primary
        rot_s = rot[n_p:]
        arms = lin.muscle_gf_per_N
        k_ps, k_ss = lin.stiffness[:n_p], lin.stiffness[n_p:]
        tau0 = lin.passive_gf
        if not (np.all(np.isfinite(tau0)) and np.all(np.isfinite(lin.stiffness))):
            reason = "non_finite"
            if iterations == 1:  # nothing solved yet: the frame's arrays as NaN
                a, force = np.full(len(c), np.nan), np.full(len(c), np.nan)
                r, residual = np.full(n_p, np.nan), np.full(len(tau_id), np.nan)
                dq = np.full(len(q), np.nan)
            break
        # K_SS is negative definite at a stable equilibrium; a floor of stiffness on every
        # secondary coordinate (Levenberg damping: it shortens the step, not the residual)
        # keeps a direction without stiffness (an unloaded patella) from an unbounded step
        # and the muscles' levers through it from jumping between iterations
        floor = (np.where(rot_s, s.damping_rotation_Nm_per_rad, s.damping_translation_N_per_m)
                 if damped else 1e-9 * np.abs(np.diag(k_ss)).max())
        k_inv = step_inv = np.linalg.inv(k_ss - np.diag(np.broadcast_to(floor, len(q))))
        mix = k_ps @ k_inv
        a_eff = arms[:n_p] - mix @ arms[n_p:]
        sec_rhs = tau0[n_p:] - tau_id[n_p:]
        demand = tau_id[:n_p] - tau0[:n_p] + mix @ sec_rhs - a_eff @ pas
        a, r, ok, message = recruit(a_eff * c, demand, weights,
                                    exponent=s.criterion.exponent,
                                    reserve_weight=s.criterion.reserve_weight,
                                    min_activation=s.min_activation, initial=a)
        force = a * c + pas
        residual = arms @ force + tau0 - tau_id
        residual[:n_p] += r
        dq = -step_inv @ (arms[n_p:] @ force + sec_rhs)
        history.append(float(np.max(np.abs(residual) / tol)))
        step_tol = np.where(rot_s, s.step_tolerance_rad, s.step_tolerance_m)
        if not (np.all(np.isfinite(residual)) and np.all(np.isfinite(dq))):
            reason = "non_finite"
            break
        if np.all(np.abs(residual) <= tol):
            reason = "converged"
            break
        if np.all(np.abs(dq) <= step_tol) and np.all(np.abs(residual[:n_p]) <= tol[:n_p]):
            reason = "step"
            break
        if (len(history) > s.stall_iterations
                and min(history[-s.stall_iterations:]) > 0.99 * min(history[:-s.stall_iterations])):
            reason = "stalled"  # no 1 % progress over the last stall_iterations
            break
        # relaxation: halved when the residual grew (a soft patellar rotation otherwise
        # makes the full step oscillate between two poses), regrown when it falls
        # and a pose much worse than the best so far is abandoned for the best one
        if len(history) > 1:
            relax = max(0.5 * relax, 0.05) if history[-1] > history[-2] else min(1.0, 1.5 * relax)
        if history[-1] <= min(history):
            best = (q.copy(), dq.copy())
        elif history[-1] > 2.0 * min(history):
            q, dq = best[0].copy(), best[1].copy()
        limit = np.where(rot_s, s.max_step_rotation_rad, s.max_step_translation_m)
        q = q + relax * dq / max(1.0, float(np.max(np.abs(dq) / limit)))
        reason = "max_iterations"
    converged = reason in ("converged", "step")
    return FrameSolution(q_secondary=q, activation=a, muscle_force_N=force, reserve_gf=r,
                         residual=residual, step=dq, linearization=lin, iterations=iterations,
                         converged=converged, reason=reason, history=history)


def solve_secondary(linearize: Callable[[np.ndarray], Linearized], *, muscle_force_N,
                    external_gf, q0, rotational,
                    settings: MuscleKneeSettings = MuscleKneeSettings()):
    """Equilibrium of the secondary equations alone, muscle forces given (a passive settle).

    Newton on ``A_S F + tau_S(q_s) + external_S = 0`` with the step limits of ``settings``.
    Returns ``(q, residual_S, converged, iterations, linearization)``.
    """
    s = settings
    q = np.asarray(q0, dtype=float).copy()
    force = np.asarray(muscle_force_N, dtype=float)
    rot = np.asarray(rotational, dtype=bool)
    ext = np.asarray(external_gf, dtype=float)
    lin = None
    for it in range(1, s.max_iterations + 1):
        lin = linearize(q)
        n_p = lin.n_primary
        rot_s = rot[n_p:]
        res = lin.muscle_gf_per_N[n_p:] @ force + lin.passive_gf[n_p:] + ext[n_p:]
        k_ss = lin.stiffness[n_p:]
        shift = 1e-8 * np.abs(np.diag(k_ss)).max() * np.eye(len(q))
        dq = -np.linalg.solve(k_ss - shift, res)
        tol = np.where(rot_s, s.moment_tolerance_Nm, s.force_tolerance_N)
        step_tol = np.where(rot_s, s.step_tolerance_rad, s.step_tolerance_m)
        if np.all(np.abs(res) <= tol) or np.all(np.abs(dq) <= step_tol):
            return q, res, True, it, lin
        limit = np.where(rot_s, s.max_step_rotation_rad, s.max_step_translation_m)
        q = q + dq / max(1.0, float(np.max(np.abs(dq) / limit)))
    return q, res, False, it, lin


__all__ = ["PAPER", "RECRUITMENT_PRESETS", "VOLUME_WEIGHTED_2", "FrameSolution",
           "MuscleKneeSettings", "RecruitmentCriterion", "recruit", "solve_frame",
           "solve_secondary"]
