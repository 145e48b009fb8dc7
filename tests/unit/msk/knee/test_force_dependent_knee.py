"""The outer muscles ↔ secondary-equilibrium iteration on a synthetic knee (no OpenSim).

The synthetic knee balances any load with its contact (secondary equilibrium exact) and
leaves a flexion moment ``τ_p = τ0 + c F_y`` (``F_y`` the compressive load on the tibia):
a passive moment plus a centre of pressure off the flexion axis. The muscles must close
``Σ ΔF_i r_i + τ_p = 0``; the fixed point is checked against its closed form.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from kneetribo.msk.knee.contact_split import ReactionFrameMap
from kneetribo.msk.knee.force_dependent_knee import (
    FdkSettings,
    MuscleCycle,
    solve_force_dependent_cycle,
)
from kneetribo.msk.knee.muscle_levers import MuscleLevers
from kneetribo.solvers.recruitment import recruit_muscles

N = 5
# knee_angle_r flexion positive (OpenSim's convention): the vastus extends, the hamstring
# and the gastrocnemius flex
ARMS = np.array([[-0.045, 0.035, 0.030],
                 [0.000, 0.040, 0.000],       # hip_flexion_r: the hamstring only
                 [0.000, 0.000, 0.050]])      # ankle_angle_r: the gastrocnemius only
COORDS = ("knee_angle_r", "hip_flexion_r", "ankle_angle_r")
MUSCLES = ("vas_r", "ham_r", "gas_r")
# one newton of each muscle on the leg below the knee: all pull the tibia up (compressive)
DISTAL_FORCE = np.array([[0.3, 0.95, 0.0], [-0.2, 0.97, 0.0], [0.0, 1.0, 0.0]])


class _Contact:
    def __init__(self, force):
        self.force_N = force
        self.centre_of_pressure_m = np.array([0.0, 0.0, 0.02])
        self.contact_area_m2 = 1e-4
        self.peak_pressure_Pa = 1e7


class SyntheticKnee:
    secondary = ("knee_tx_r",)
    anterior_in_target = np.array([-1.0, 0.0, 0.0])

    def __init__(self, tau0, c):
        self.tau0, self.c = tau0, c

    def set_primary(self, primary):
        pass

    def frame_rotation(self, frame, in_frame):
        return np.eye(3)

    def implant_pose(self, q=None):
        return np.eye(3), np.zeros(3)

    def solve(self, primary, *, initial=None, load=None):
        f = -np.asarray(load.force_N)  # the contact balances the load exactly
        half = {"medial": _Contact(0.6 * f), "lateral": _Contact(0.4 * f), "total": _Contact(f)}
        ev = SimpleNamespace(ligament_force_N=np.zeros(3), contact=half, load=load)
        report = SimpleNamespace(converged=True, reason="converged", iterations=1,
                                 force_residual_N=0.0, moment_residual_Nm=0.0)
        return SimpleNamespace(coordinates={"knee_tx_r": 0.0}, report=report, evaluation=ev)

    def primary_generalized_forces(self, evaluation, names, *, load=None):
        return {names[0]: self.tau0 + self.c * load.force_N[1]}


class Levers:
    muscles, coordinates = MUSCLES, COORDS

    def evaluate(self, time_s):
        return MuscleLevers(MUSCLES, COORDS, ARMS, DISTAL_FORCE, np.zeros((3, 3)))


def _so_cycle():
    cap = np.array([6000.0, 3000.0, 2500.0])
    target = np.array([-30.0, 20.0, 40.0])  # the ID moments [N m]
    f0 = recruit_muscles(np.full(3, 100.0), cap, ARMS, target - ARMS @ np.full(3, 100.0),
                         exponent=5.0).force_N
    t = np.linspace(0.0, 0.4, N)
    return MuscleCycle(t, MUSCLES, np.tile(f0, (N, 1)), np.tile(cap, (N, 1))), f0


def _reaction(t):
    return SimpleNamespace(time_s=t, force_N=np.tile([-300.0, -2000.0, 0.0], (N, 1)),
                           moment_Nm=np.zeros((N, 3)), side="right", source="synthetic",
                           pose={"flexion_angle_rad": np.full(N, 0.2)})


def test_no_passive_moment_keeps_the_static_optimisation_forces():
    so, f0 = _so_cycle()
    out = solve_force_dependent_cycle(SyntheticKnee(0.0, 0.0), _reaction(so.time_s), Levers(),
                                      so, frame_map=ReactionFrameMap())
    assert out.outer_converged.all() and out.failed_frames() == []
    np.testing.assert_allclose(out.muscle_force_N, np.tile(f0, (N, 1)), rtol=1e-3, atol=0.5)


@pytest.mark.parametrize("tau0, c", [(20.0, 0.0), (20.0, 0.005), (-15.0, 0.01)])
def test_the_knee_flexion_equation_closes_at_the_fixed_point(tau0, c):
    so, f0 = _so_cycle()
    knee = SyntheticKnee(tau0, c)
    settings = FdkSettings(flexion_tolerance_Nm=1e-3)
    out = solve_force_dependent_cycle(knee, _reaction(so.time_s), Levers(), so,
                                      frame_map=ReactionFrameMap(), settings=settings)
    assert out.outer_converged.all()
    d = out.muscle_force_N[0] - f0
    # the load the contact carries: minus the reaction plus the muscles' extra pull
    fy = 2000.0 + d @ DISTAL_FORCE[:, 1]
    np.testing.assert_allclose(ARMS[0] @ d, -(tau0 + c * fy), atol=2e-3)
    np.testing.assert_allclose(ARMS[1:] @ d, 0.0, atol=1e-6)  # hip and ankle unchanged
    np.testing.assert_allclose(out.flexion_residual_Nm, 0.0, atol=1e-3)
    # the contact carries the changed reaction
    np.testing.assert_allclose(out.contact.force_N["total"][0, 1], -fy, rtol=1e-9)
    # hip and ankle each have one muscle here, so only the vastus can change: a flexing
    # passive moment needs more extensor force, an extending one less
    assert np.sign(d[0]) == np.sign(tau0 + c * fy) and np.allclose(d[1:], 0.0, atol=1e-3)


def test_an_open_flexion_equation_is_listed_with_its_reason():
    so, _ = _so_cycle()
    # a passive moment no muscle set can balance within the activation bounds
    out = solve_force_dependent_cycle(SyntheticKnee(500.0, 0.0), _reaction(so.time_s),
                                      Levers(), so, frame_map=ReactionFrameMap(),
                                      settings=FdkSettings(max_outer_iterations=4))
    assert not out.outer_converged.any()
    (frame, _, reason), *_ = out.failed_frames()
    assert frame == 0 and "flexion equation open after 4 outer iterations" in reason
