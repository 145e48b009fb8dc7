"""Muscle recruitment with the polynomial criterion, as a change from a given solution.

The force-dependent knee (:mod:`kneetribo.msk.knee.force_dependent_knee`) re-recruits the muscles
of one leg in every gait frame: static optimisation (OpenSim's, on the 1-DOF knee) gave forces
``F0``; the implant knee's ligaments and contact add a flexion moment that the muscles must
balance as well. The problem solved here is

    minimise   sum_i (F_i / C_i)^p                  (polynomial criterion, Crowninshield &
    subject to A (F - F0) = d                        Brand 1981; exponent p, e.g. 5)
               a_min C_i <= F_i <= C_i

with ``C_i`` the force of muscle ``i`` at full activation in the frame (its capacity,
``F0_i / a0_i`` from the static optimisation: force-length-velocity included, as OpenSim's
``StaticOptimization`` with muscle physiology), ``A`` the moment arms of the muscles about the
leg's coordinates (rows) and ``d`` the extra generalized forces they must supply. With ``d = 0``
and ``F0`` the optimum of the same criterion, ``F = F0`` (what the unit tests check); the
difference between ``F0`` from Ipopt (tolerance 1e-3) and the optimum to our tolerance is the
"re-recruitment noise" the force-dependent knee reports.

Solved with SciPy's SLSQP on the activations ``a_i = F_i / C_i`` (analytic gradients; a few
tens of variables, a handful of constraints: milliseconds).

References
----------
.. [1] Crowninshield RD, Brand RA (1981). A physiologically based criterion of muscle force
   prediction in locomotion. J Biomech 14:793-801.
.. [2] Rasmussen J, Damsgaard M, Voigt M (2001). Muscle recruitment by the min/max criterion -
   a comparative numerical study. J Biomech 34:409-415 (the polynomial criterion in AnyBody).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize

#: Lower activation bound (OpenSim's default ``min_control`` of the Millard muscle, which its
#: static optimisation uses as the lower bound).
MIN_ACTIVATION = 0.01
#: SLSQP stopping tolerance on the (scaled) objective.
RECRUITMENT_TOLERANCE = 1e-10
#: SLSQP iteration limit.
RECRUITMENT_MAX_ITERATIONS = 200


@dataclass(frozen=True)
class Recruitment:
    """Muscle forces of one frame.

    Attributes
    ----------
    force_N : numpy.ndarray
        Muscle forces [N].
    activation : numpy.ndarray
        ``force_N / capacity_N``.
    constraint_residual : numpy.ndarray
        ``A (F - F0) - d`` [N m or N, per row].
    success : bool
    message : str
    iterations : int
    """

    force_N: np.ndarray
    activation: np.ndarray
    constraint_residual: np.ndarray
    success: bool
    message: str
    iterations: int


def recruit_muscles(force0_N, capacity_N, moment_arms_m, demand, *, exponent: float = 5.0,
                    min_activation: float = MIN_ACTIVATION, initial=None,
                    tolerance: float = RECRUITMENT_TOLERANCE,
                    max_iterations: int = RECRUITMENT_MAX_ITERATIONS) -> Recruitment:
    """Re-recruit muscles from ``force0_N`` so that they supply ``demand`` in addition.

    Parameters
    ----------
    force0_N : (m,) array
        The starting solution's muscle forces [N].
    capacity_N : (m,) array
        Force at full activation in this frame [N] (> 0).
    moment_arms_m : (k, m) array
        Moment arm of each muscle about each coordinate [m] (rotational) or the dimensionless
        factor of a translational coordinate.
    demand : (k,) array
        Extra generalized force the muscles must supply [N m or N].
    exponent : float
        Polynomial exponent ``p`` (≥ 1).
    min_activation : float
        Lower activation bound.
    initial : (m,) array, optional
        Start forces (default ``force0_N`` clipped to the bounds).
    """
    f0 = np.asarray(force0_N, dtype=float)
    cap = np.asarray(capacity_N, dtype=float)
    arms = np.atleast_2d(np.asarray(moment_arms_m, dtype=float))
    d = np.atleast_1d(np.asarray(demand, dtype=float))
    if f0.ndim != 1 or cap.shape != f0.shape:
        raise ValueError("force0_N and capacity_N must be 1-D arrays of the same length")
    if not np.all(cap > 0):
        raise ValueError("every capacity_N must be > 0")
    if arms.shape != (len(d), len(f0)):
        raise ValueError(f"moment_arms_m must have shape ({len(d)}, {len(f0)}), "
                         f"not {arms.shape}")
    if exponent < 1:
        raise ValueError(f"exponent must be >= 1, not {exponent}")
    a_cap = arms * cap  # generalized force per unit activation
    rhs = arms @ f0 + d
    # scale rows so that SLSQP sees O(1) constraints
    scale = np.maximum(np.abs(a_cap).max(axis=1), 1e-12)
    a_cap_s = a_cap / scale[:, None]
    rhs_s = rhs / scale
    start = f0 if initial is None else np.asarray(initial, dtype=float)
    x0 = np.clip(start / cap, min_activation, 1.0)

    def objective(a):
        return float(np.sum(a ** exponent))

    def gradient(a):
        return exponent * a ** (exponent - 1)

    res = minimize(
        objective, x0, jac=gradient, method="SLSQP",
        bounds=[(min_activation, 1.0)] * len(x0),
        constraints=[{"type": "eq", "fun": lambda a: a_cap_s @ a - rhs_s,
                      "jac": lambda a: a_cap_s}],
        options={"ftol": tolerance, "maxiter": max_iterations},
    )
    a = np.clip(res.x, min_activation, 1.0)
    force = a * cap
    return Recruitment(force_N=force, activation=a,
                       constraint_residual=arms @ (force - f0) - d,
                       success=bool(res.success), message=str(res.message),
                       iterations=int(res.nit))


__all__ = ["MIN_ACTIVATION", "Recruitment", "recruit_muscles"]
