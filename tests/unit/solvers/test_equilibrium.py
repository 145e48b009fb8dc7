"""The generic Levenberg-Marquardt equilibrium solver on small analytic residuals.

The knee's own residual (ligaments + elastic-foundation contact) is exercised in
``tests/unit/msk/knee/test_knee_equilibrium.py`` (a block on a foundation, closed form) and on DM in
``tests/integration/test_knee_equilibrium_dm.py``.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from kneetribo.solvers.equilibrium import (
    CONVERGED,
    MAX_ITERATIONS,
    NON_FINITE,
    STALLED,
    EquilibriumSettings,
    residual_norms,
    solve_equilibrium,
)

#: Two translations [m] and one rotation [rad].
ROT = np.array([False, False, True])
#: A stiff, coupled linear part [N/m, N m/rad] and a cubic stiffening of the first coordinate.
K = np.array([[2e5, 1e4, 0.0], [1e4, 5e4, 2e2], [0.0, 2e2, 30.0]])
CUBIC = 1e11
LOAD = np.array([120.0, -40.0, 0.5])


class Spring:
    """``R(q) = LOAD - K q - CUBIC q_0³ e_0`` with its exact Jacobian (or a given one)."""

    def __init__(self, jacobian=None):
        self.jacobian = jacobian
        self.points: list[np.ndarray] = []

    def __call__(self, q):
        q = np.asarray(q, dtype=float)
        self.points.append(q.copy())
        r = LOAD - K @ q
        r[0] -= CUBIC * q[0] ** 3
        jac = -K.copy()
        jac[0, 0] -= 3 * CUBIC * q[0] ** 2
        return SimpleNamespace(q=q, residual=r,
                               jacobian=jac if self.jacobian is None else self.jacobian)


def test_converges_to_the_root_in_the_units_of_the_tolerance():
    s = EquilibriumSettings(force_tolerance_N=1e-6, moment_tolerance_Nm=1e-8)
    ev, report = solve_equilibrium(Spring(), np.zeros(3), ROT, s)
    assert report.converged and report.reason == CONVERGED, report.summary()
    f, m = residual_norms(ev.residual, ROT)
    assert f <= 1e-6 and m <= 1e-8
    assert (report.force_residual_N, report.moment_residual_Nm) == (f, m)
    assert report.history[-1][:2] == (f, m) and len(report.history) == report.iterations + 1
    assert report.error_estimate_m < s.translation_tolerance_m
    assert report.n_fd_jacobians == 0 and report.n_evaluations > report.iterations


def test_steps_respect_the_step_limit():
    s = EquilibriumSettings(max_step_translation_m=1e-4, max_step_rotation_rad=1e-3)
    spring = Spring()
    _, report = solve_equilibrium(spring, np.zeros(3), ROT, s)
    assert report.converged, report.summary()
    steps = np.abs(np.diff(np.array(spring.points), axis=0))
    # every trial point (chord steps included) is within one limited step of an iterate
    assert report.step_norm_m <= np.sqrt(2) * 1e-4 + 1e-15
    assert steps[:, ~ROT].max() <= 2 * 1e-4 + 1e-12


def test_wrong_jacobian_falls_back_to_finite_differences():
    spring = Spring(jacobian=K.copy())  # the sign is wrong: every trial step is rejected
    _, report = solve_equilibrium(spring, np.zeros(3), ROT, EquilibriumSettings())
    assert report.n_fd_jacobians >= 1
    assert report.iterations >= 1


def test_stalled_non_finite_and_max_iterations_are_reported():
    def bowl(q):  # |R| >= 5 N everywhere, minimum at q = 0 with a zero Jacobian
        q = np.asarray(q, dtype=float)
        return SimpleNamespace(residual=q**2 + 5.0, jacobian=np.diag(2 * q))

    _, report = solve_equilibrium(bowl, np.zeros(1), np.array([False]))
    assert report.reason == STALLED and not report.converged
    assert report.force_residual_N == pytest.approx(5.0)

    def broken(q):
        return SimpleNamespace(residual=np.full(3, np.nan), jacobian=np.eye(3))

    _, report = solve_equilibrium(broken, np.zeros(3), ROT)
    assert report.reason == NON_FINITE and report.iterations == 0 and report.n_evaluations == 1

    s = EquilibriumSettings(max_iterations=1, force_tolerance_N=1e-9, moment_tolerance_Nm=1e-12)
    _, report = solve_equilibrium(Spring(), np.zeros(3), ROT, s)
    assert report.reason == MAX_ITERATIONS and report.iterations == 1
    assert "max_iterations" in report.summary()
