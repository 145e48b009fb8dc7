"""The knee-and-muscle solve on synthetic knees whose coupled equilibrium has a closed form."""

from dataclasses import dataclass

import numpy as np
import pytest
from scipy.optimize import minimize

from kneetribo.solvers.muscle_knee import (
    PAPER,
    RECRUITMENT_PRESETS,
    VOLUME_WEIGHTED_2,
    MuscleKneeSettings,
    RecruitmentCriterion,
    recruit,
    solve_frame,
    solve_secondary,
)


@dataclass(frozen=True)
class Lin:
    n_primary: int
    passive_gf: np.ndarray
    stiffness: np.ndarray
    muscle_gf_per_N: np.ndarray


# One primary coordinate (a flexion angle, N m) and one secondary (a translation x, N):
# muscle 1 (a "quadriceps") acts on the flexion with arm R1 and pulls on x with factor S1;
# muscle 2 acts on the flexion only. Passive structures: a spring k on x about X0, coupled to
# the flexion by c (a tendon whose stretch x also extends the knee).
R1, R2, S1 = 0.04, 0.03, 0.9
K, C_COUPLE, X0 = 2.0e4, 30.0, 0.01
CAP = np.array([3000.0, 2000.0])
ARMS = np.array([[R1, R2], [S1, 0.0]])


def linear_knee(q, cubic=0.0):
    dx = q[0] - X0
    tau_s = -K * dx - cubic * dx**3
    tau_p = -C_COUPLE * dx
    stiff = np.array([[-C_COUPLE], [-K - 3 * cubic * dx**2]])
    return Lin(1, np.array([tau_p, tau_s]), stiff, ARMS)


def closed_form(tau_id, weights=(1.0, 1.0)):
    """Optimum of sum w a^2 for the linear knee (no reserves needed, bounds inactive)."""
    # secondary: S1 F1 - K dx = tau_s  ->  dx = (S1 F1 - tau_s) / K
    # primary: R1 F1 + R2 F2 - C dx = tau_p  ->  (R1 - C S1/K) F1 + R2 F2 = tau_p - C tau_s/K
    b = np.array([(R1 - C_COUPLE * S1 / K) * CAP[0], R2 * CAP[1]])
    d = tau_id[0] - C_COUPLE * tau_id[1] / K
    w = np.asarray(weights)
    a = (b / w) * d / np.sum(b**2 / w)
    dx = (S1 * a[0] * CAP[0] - tau_id[1]) / K
    return a, X0 + dx


SETTINGS = MuscleKneeSettings(criterion=RecruitmentCriterion("p2", 2.0, False, 1e3),
                              force_tolerance_N=1e-6, moment_tolerance_Nm=1e-6,
                              step_tolerance_m=0.0, step_tolerance_rad=0.0,
                              max_step_translation_m=1.0, min_activation=0.0,
                              damping_translation_N_per_m=0.0, damping_rotation_Nm_per_rad=0.0)


def test_linear_knee_matches_the_closed_form():
    tau_id = np.array([20.0, -50.0])  # flexion moment to produce, load on x
    sol = solve_frame(linear_knee, capacity_N=CAP, passive_N=np.zeros(2),
                      volume_m3=np.ones(2), inverse_dynamics_gf=tau_id, q0=np.array([X0]),
                      rotational=np.array([True, False]), settings=SETTINGS)
    a, x = closed_form(tau_id)
    assert sol.converged and sol.iterations <= 3
    np.testing.assert_allclose(sol.activation, a, rtol=1e-5)
    np.testing.assert_allclose(sol.q_secondary, [x], rtol=1e-7)
    assert np.all(np.abs(sol.residual) < 1e-5)
    assert np.all(np.abs(sol.reserve_gf) < 1e-3)


def test_damping_changes_the_path_not_the_solution():
    """The stiffness floor (Levenberg damping) slows the iteration, the answer stays."""
    tau_id = np.array([20.0, -50.0])
    damped = MuscleKneeSettings(criterion=SETTINGS.criterion, force_tolerance_N=1e-6,
                                moment_tolerance_Nm=1e-6, step_tolerance_m=0.0,
                                step_tolerance_rad=0.0, max_step_translation_m=1.0,
                                min_activation=0.0, max_iterations=80,
                                damping_translation_N_per_m=K)
    sol = solve_frame(linear_knee, capacity_N=CAP, passive_N=np.zeros(2),
                      volume_m3=np.ones(2), inverse_dynamics_gf=tau_id, q0=np.array([X0]),
                      rotational=np.array([True, False]), settings=damped)
    a, x = closed_form(tau_id)
    assert sol.converged and sol.iterations > 3
    np.testing.assert_allclose(sol.activation, a, rtol=1e-4)
    np.testing.assert_allclose(sol.q_secondary, [x], rtol=1e-6)


def test_the_muscles_load_the_secondary_equation():
    """The quadriceps' pull moves x by S1 F1 / K: a solve that left the muscles out of the
    secondary equations would put x at the passive position (and give other forces)."""
    tau_id = np.array([20.0, -50.0])
    sol = solve_frame(linear_knee, capacity_N=CAP, passive_N=np.zeros(2),
                      volume_m3=np.ones(2), inverse_dynamics_gf=tau_id, q0=np.array([X0]),
                      rotational=np.array([True, False]), settings=SETTINGS)
    x_without_muscles = X0 - tau_id[1] / K
    muscle_shift = S1 * sol.muscle_force_N[0] / K
    assert abs(muscle_shift) > 1e-3  # 1 mm and more: far above the solve's tolerance
    assert sol.q_secondary[0] == pytest.approx(x_without_muscles + muscle_shift, rel=1e-7)
    assert abs(sol.q_secondary[0] - x_without_muscles) > 1e3 * 1e-6


def test_volume_weights_shift_load_to_the_large_muscle():
    tau_id = np.array([20.0, -50.0])
    settings = MuscleKneeSettings(criterion=RecruitmentCriterion("v", 2.0, True, 1e3),
                                  force_tolerance_N=1e-6, moment_tolerance_Nm=1e-6,
                                  step_tolerance_m=0.0, step_tolerance_rad=0.0,
                                  max_step_translation_m=1.0, min_activation=0.0,
                                  damping_translation_N_per_m=0.0)
    volumes = np.array([3.0, 1.0])
    sol = solve_frame(linear_knee, capacity_N=CAP, passive_N=np.zeros(2), volume_m3=volumes,
                      inverse_dynamics_gf=tau_id, q0=np.array([X0]),
                      rotational=np.array([True, False]), settings=settings)
    a, _ = closed_form(tau_id, weights=volumes / volumes.mean())
    np.testing.assert_allclose(sol.activation, a, rtol=1e-5)


def test_nonlinear_knee_against_a_direct_constrained_optimum():
    """With a stiffening spring the iteration must reach the optimum of the full nonlinear
    problem, found here independently by SLSQP over (a, x) with the nonlinear constraints."""
    cubic = 4.0e9
    tau_id = np.array([25.0, -400.0])
    knee = lambda q: linear_knee(q, cubic)  # noqa: E731
    sol = solve_frame(knee, capacity_N=CAP, passive_N=np.zeros(2), volume_m3=np.ones(2),
                      inverse_dynamics_gf=tau_id, q0=np.array([X0]),
                      rotational=np.array([True, False]),
                      settings=MuscleKneeSettings(
                          criterion=SETTINGS.criterion, force_tolerance_N=1e-6,
                          moment_tolerance_Nm=1e-6, step_tolerance_m=0.0,
                          step_tolerance_rad=0.0, max_step_translation_m=1e-3,
                          min_activation=0.0, max_iterations=60,
                          damping_translation_N_per_m=0.0))

    def constraints(z):
        a, x = z[:2], z[2]
        lin = knee(np.array([x]))
        return ARMS @ (a * CAP) + lin.passive_gf - tau_id

    ref = minimize(lambda z: z[0] ** 2 + z[1] ** 2, [0.1, 0.1, X0], method="SLSQP",
                   constraints=[{"type": "eq", "fun": constraints}],
                   options={"ftol": 1e-14, "maxiter": 500})
    assert ref.success
    assert sol.converged
    np.testing.assert_allclose(sol.activation, ref.x[:2], rtol=1e-4)
    np.testing.assert_allclose(sol.q_secondary, ref.x[2:], rtol=1e-6)


def test_an_unbalanceable_moment_goes_to_the_reserve_and_is_reported():
    tau_id = np.array([500.0, 0.0])  # beyond both muscles at full activation
    sol = solve_frame(linear_knee, capacity_N=CAP, passive_N=np.zeros(2),
                      volume_m3=np.ones(2), inverse_dynamics_gf=tau_id, q0=np.array([X0]),
                      rotational=np.array([True, False]), settings=SETTINGS)
    assert sol.activation[0] == pytest.approx(1.0)
    assert sol.reserve_gf[0] > 300.0
    assert abs(sol.residual[0]) < 1e-6  # the reserve closes the primary equation


def test_recruit_two_muscle_lagrange_optimum():
    b = np.array([[40.0, 25.0]])
    w = np.array([1.0, 2.0])
    a, r, ok, _ = recruit(b, [20.0], w, exponent=2.0, reserve_weight=1e6, min_activation=0.0)
    expected = (b[0] / w) * 20.0 / np.sum(b[0] ** 2 / w)
    assert ok
    np.testing.assert_allclose(a, expected, rtol=1e-5)
    assert abs(r[0]) < 1e-3


def test_passive_settle_of_the_linear_knee():
    force = np.array([500.0, 0.0])
    q, res, ok, it, _ = solve_secondary(linear_knee, muscle_force_N=force,
                                        external_gf=np.array([0.0, 100.0]),
                                        q0=np.array([X0]), rotational=np.array([True, False]),
                                        settings=SETTINGS)
    assert ok
    assert q[0] == pytest.approx(X0 + (S1 * 500.0 + 100.0) / K, rel=1e-9)


def test_presets_and_criterion_checks():
    assert RECRUITMENT_PRESETS["paper"] is PAPER
    assert PAPER.exponent == 5 and not PAPER.volume_weighted
    assert VOLUME_WEIGHTED_2.exponent == 2 and VOLUME_WEIGHTED_2.volume_weighted
    np.testing.assert_allclose(VOLUME_WEIGHTED_2.weights([1.0, 3.0]), [0.5, 1.5])
    with pytest.raises(ValueError, match="exponent"):
        RecruitmentCriterion("bad", 0.5, False)


def test_a_non_finite_pose_is_reported_with_nan_arrays():
    def broken(q):
        lin = linear_knee(q)
        return Lin(1, np.array([np.nan, 0.0]), lin.stiffness, ARMS)

    sol = solve_frame(broken, capacity_N=CAP, passive_N=np.zeros(2), volume_m3=np.ones(2),
                      inverse_dynamics_gf=np.array([20.0, -50.0]), q0=np.array([X0]),
                      rotational=np.array([True, False]), settings=SETTINGS)
    assert not sol.converged and sol.reason == "non_finite"
    assert sol.activation.shape == (2,) and np.all(np.isnan(sol.activation))
    assert sol.residual.shape == (2,) and sol.reserve_gf.shape == (1,)
