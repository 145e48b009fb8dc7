"""The wear stage: closed forms through the stage object, the friction identity, per-Mc units."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from kneetribo.examples import gait_like_cycle
from kneetribo.physics import wear as wear_law
from kneetribo.solvers.ehl.contact import SolverSettings, TimeSettings
from kneetribo.stages.tribo import TriboContactResult, TriboContactStage
from kneetribo.stages.wear import CrossShearKinematics, WearStage

K = wear_law.wear_factor_m3_per_N_m(1e-6)  # 1e-15 m³/(N m); any value (V ∝ k)


def _flat(p_Pa=5e6, half_width_m=2e-3, du=0.05, duration_s=2.0, length_m=0.028, nt=41):
    """A flat pin: constant p_a over |x| <= b, constant sliding speed (a fake stage-3 run)."""
    x = np.linspace(-4e-3, 4e-3, 801)
    t = np.linspace(0.0, duration_s, nt)
    p = np.where(np.abs(x) <= half_width_m + 1e-12, p_Pa, 0.0)
    p_a = np.tile(p, (nt, 1))
    solution = SimpleNamespace(
        time_s=t,
        profiles=SimpleNamespace(x_m=x, asperity_pressure_Pa=p_a),
        sliding_velocity_m_per_s=np.full(nt, du),
        completed=True,
    )
    return TriboContactResult(TriboContactStage(), solution, length_m, np.nan, np.nan), x


def test_flat_pin_gives_archards_volume_exactly_and_per_Mc_units():
    p, b, du, T, l = 5e6, 2e-3, 0.05, 2.0, 0.028
    tribo, x = _flat(p, b, du, T, l)
    fine = tuple(np.linspace(-0.01, 0.01, 2001))  # the pin's grid: the map is exact
    out = WearStage(K, insert_ap_m=fine).run(tribo)
    # the grid holds the edges ±b exactly, so the trapezoid area is 2b p up to one cell's ramp
    dx = x[1] - x[0]
    load = p * (2 * b + dx) * l  # trapezoid rule: the two edge cells add dx/2 each
    assert out.wear_volume_per_cycle_m3 == pytest.approx(K * load * du * T, rel=1e-12)
    assert out.wear_volume_rate_mm3_per_Mc == pytest.approx(
        out.wear_volume_per_cycle_m3 * 1e6 * 1e9, rel=1e-14
    )
    # fixed contact: the depth under the pin is k p du T, zero away from it
    X = out.insert_ap_m
    inside = np.abs(X) < b - 1e-6
    np.testing.assert_allclose(out.wear_depth_per_cycle_m[inside], K * p * du * T, rtol=1e-12)
    assert np.all(out.wear_depth_per_cycle_m[np.abs(X) > b + 1e-3] == 0)
    np.testing.assert_allclose(out.wear_depth_rate_m_per_Mc, out.wear_depth_per_cycle_m * 1e6)
    assert out.map_volume_fraction == pytest.approx(1.0, rel=1e-9)
    assert np.isnan(out.cross_shear_ratio) and "no cross shear" in out.cross_shear_note


def test_moving_pin_spreads_the_depth_and_keeps_the_volume():
    # the pin moves at c = 20 mm/s over the insert: a traversed point sees it for 2b/c, so
    # its depth is k p du 2b/c; the volume does not depend on the motion
    p, b, du, T, l, c = 5e6, 2e-3, 0.05, 1.0, 0.028, 0.02
    tribo, _ = _flat(p, b, du, T, l, nt=2001)
    still = WearStage(K).run(tribo)
    moving = WearStage(K).run(tribo, contact_position_m=lambda t: -0.01 + c * t)
    X = moving.insert_ap_m
    traversed = (X > -0.01 + b + 1e-3) & (X < 0.01 - b - 1e-3)
    np.testing.assert_allclose(
        moving.wear_depth_per_cycle_m[traversed], K * p * du * 2 * b / c, rtol=3e-3
    )
    assert moving.wear_volume_per_cycle_m3 == still.wear_volume_per_cycle_m3
    assert moving.map_volume_fraction == pytest.approx(1.0, abs=2e-3)


def test_volume_is_k_over_mu_times_friction_energy_of_a_real_stage3_run():
    stage = TriboContactStage(solver=SolverSettings(nodes=101), time=TimeSettings(min_steps=150))
    cycle = gait_like_cycle(samples=101)
    tribo = stage.run(cycle, 0.028)
    assert tribo.solution.completed
    out = WearStage(K).run(tribo, contact_position_m=(cycle.time_s, np.zeros_like(cycle.time_s)))
    mu = stage.solid_friction_coefficient
    assert out.wear_volume_per_cycle_m3 == pytest.approx(
        K / mu * tribo.solid_friction_energy_J, rel=1e-12
    )
    assert out.wear_volume_per_cycle_m3 > 0
    # twice the wear factor, twice the volume (the sensitivity to k is linear)
    assert WearStage(2 * K).run(tribo).wear_volume_per_cycle_m3 == pytest.approx(
        2 * out.wear_volume_per_cycle_m3, rel=1e-14
    )


def test_cross_shear_through_the_stage_matches_the_knee_closed_form():
    # du = D w cos(wt) (AP sliding), theta = Theta sin(wt): a point at X sees the velocity
    # (D w cos, Theta w X cos), i.e. linear motion along a tilted line: CS = 0 with the
    # max-aligned rule; with a quarter-period phase shift the path is an ellipse with
    # semi-axes D and Theta X: CS = min/(D + Theta X)
    p, b, T = 5e6, 2e-3, 1.0
    w = 2 * np.pi / T
    D, Theta = 5e-3, 0.05
    tribo, _ = _flat(p, b, 1.0, T, 0.028, nt=4001)
    t = tribo.solution.time_s
    tribo.solution.sliding_velocity_m_per_s = D * w * np.cos(w * t)
    stage = WearStage(K, insert_ap_m=(-0.001, 0.0005, 0.001))
    in_phase = stage.run(tribo, kinematics=CrossShearKinematics(t, Theta * np.sin(w * t), "x"))
    assert in_phase.cross_shear_ratio == pytest.approx(0.0, abs=1e-6)
    shifted = stage.run(tribo, kinematics=CrossShearKinematics(t, -Theta * np.cos(w * t), "t"))
    # weights: depth is the same at the three points (inside the pin): mean of the three
    r = Theta * np.abs(np.array([-0.001, 0.0005, 0.001]))
    expected = np.mean(np.minimum(D, r) / (D + r))
    assert shifted.cross_shear_ratio == pytest.approx(expected, rel=1e-4)
    assert shifted.cross_shear_note == "IE rotation: t"


def test_bad_settings_are_refused():
    with pytest.raises(ValueError, match="wear factor"):
        WearStage(0.0)
    with pytest.raises(ValueError, match="increasing"):
        WearStage(K, insert_ap_m=(0.0, 0.0))
    with pytest.raises(ValueError, match="wear_coefficient"):
        WearStage(K, cross_shear_law="abdelgaied2011-conventional")
