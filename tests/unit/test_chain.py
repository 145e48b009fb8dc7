"""The multiscale chain (kneetribo.chain): stage 2 against closed forms, I/O, stage 3."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from kneetribo.chain import (
    KneeTriboChain,
    cycle_percent_summary,
)
from kneetribo.cycles import POSE_KEYS, CompartmentInputs, KneeReactionCycle
from kneetribo.errors import InputError
from kneetribo.examples import gait_like_cycle
from kneetribo.io.cycle_files import read_loads_csv, write_loads_csv
from kneetribo.solvers.ehl.contact import SolverSettings, TimeSettings
from kneetribo.stages.implant import CompartmentGeometry, ImplantGeometry
from kneetribo.stages.tribo import TriboContactStage

PERIOD_S = 1.2


def _implant(spacing=0.044, side="right"):
    return ImplantGeometry(
        medial=CompartmentGeometry(0.038, -0.058, 0.025),
        lateral=CompartmentGeometry(0.036, -0.056, 0.024),
        condyle_spacing_m=spacing,
        side=side,
    )


def _reaction(n=241, *, axial=2000.0, mx=0.0, pose=None, side="right"):
    t = np.linspace(0.0, PERIOD_S, n)
    force = np.zeros((n, 3))
    force[:, 1] = -axial * (1.2 + np.sin(2 * np.pi * t / PERIOD_S)) / 2.2
    moment = np.zeros((n, 3))
    moment[:, 0] = mx
    full = {k: np.zeros(n) for k in POSE_KEYS}
    full.update(pose or {})
    return KneeReactionCycle(t, force, moment, side, 70.0, full, source="synthetic")


def test_axial_force_without_moment_splits_evenly_and_conserves_load():
    chain = KneeTriboChain(_implant(), minimum_load_N=1.0)
    reaction = _reaction()
    inputs = chain.compartment_inputs(reaction)
    axial = -reaction.force_N[:, 1]
    np.testing.assert_allclose(inputs.medial.load_N, axial / 2, rtol=1e-12)
    np.testing.assert_allclose(inputs.medial.load_N + inputs.lateral.load_N, axial, rtol=1e-12)
    np.testing.assert_allclose(inputs.knee_force_total_N, axial, rtol=1e-12)


def test_frontal_moment_loads_the_medial_side_of_a_right_knee():
    # M_x < 0 (femur on tibia, right knee) balances the external adduction moment:
    # F_med - F_lat = -2 M_x / d
    d, mx = 0.044, -5.0
    chain = KneeTriboChain(_implant(spacing=d), minimum_load_N=1.0)
    inputs = chain.compartment_inputs(_reaction(axial=5000.0, mx=mx))
    np.testing.assert_allclose(inputs.medial.load_N - inputs.lateral.load_N, -2 * mx / d)


def test_flexion_alone_is_spin_about_the_condyle_centres():
    # θ(t) only, no translation: the contact point stays put on the tibia (u_tib = 0) and
    # the femoral surface moves at θ' R_f.
    n = 481
    t = np.linspace(0.0, PERIOD_S, n)
    amplitude = np.deg2rad(25.0)
    theta = amplitude * (1 - np.cos(2 * np.pi * t / PERIOD_S))
    rate = amplitude * 2 * np.pi / PERIOD_S * np.sin(2 * np.pi * t / PERIOD_S)
    chain = KneeTriboChain(_implant(), kinematics_cutoff_hz=None, minimum_load_N=1.0)
    inputs = chain.compartment_inputs(_reaction(n, pose={"flexion_angle_rad": theta}))
    for name, radius in (("medial", 0.038), ("lateral", 0.036)):
        cycle = inputs.compartment(name)
        np.testing.assert_allclose(cycle.u_tib_m_per_s, 0.0, atol=1e-12)
        np.testing.assert_allclose(cycle.u_fem_m_per_s, rate * radius, atol=2e-4 * rate.max())


def test_anterior_translation_alone_is_pure_sliding():
    # The femur slides forward without rotating: relative to the moving contact point the
    # femoral surface is at rest and the tibia moves back, so du = v.
    n = 481
    t = np.linspace(0.0, PERIOD_S, n)
    amp = 0.005
    x = amp * np.sin(2 * np.pi * t / PERIOD_S)
    v = amp * 2 * np.pi / PERIOD_S * np.cos(2 * np.pi * t / PERIOD_S)
    chain = KneeTriboChain(_implant(), kinematics_cutoff_hz=None, minimum_load_N=1.0)
    inputs = chain.compartment_inputs(_reaction(n, pose={"anterior_m": x}))
    cycle = inputs.medial
    np.testing.assert_allclose(cycle.u_fem_m_per_s, 0.0, atol=1e-12)
    np.testing.assert_allclose(cycle.sliding_velocity_m_per_s, v, atol=2e-4 * v.max())


def test_internal_rotation_moves_the_compartments_in_opposite_directions():
    n = 481
    t = np.linspace(0.0, PERIOD_S, n)
    beta = np.deg2rad(5.0) * np.sin(2 * np.pi * t / PERIOD_S)
    chain = KneeTriboChain(_implant(), kinematics_cutoff_hz=None, minimum_load_N=1.0)
    inputs = chain.compartment_inputs(_reaction(n, pose={"internal_rotation_rad": beta}))
    u_med, u_lat = inputs.medial.u_tib_m_per_s, inputs.lateral.u_tib_m_per_s
    np.testing.assert_allclose(u_med, -u_lat, atol=1e-9)
    assert np.max(np.abs(u_med)) > 1e-3


def test_lift_off_is_floored_and_counted():
    # a moment larger than F d / 2 lifts the lateral compartment off all cycle long
    chain = KneeTriboChain(_implant(), minimum_load_N=25.0)
    inputs = chain.compartment_inputs(_reaction(axial=500.0, mx=-100.0))
    assert inputs.lift_off_fraction["lateral"] == 1.0
    assert np.all(inputs.lateral.load_N == 25.0)
    assert inputs.lift_off_fraction["medial"] == 0.0


def test_loads_read_below_the_floor_are_floored_and_counted_as_lift_off(tmp_path):
    path = tmp_path / "loads.csv"
    rows = [
        "time_s,medial_load_N,medial_u_fem_m_per_s,medial_u_tib_m_per_s,"
        "lateral_load_N,lateral_u_fem_m_per_s,lateral_u_tib_m_per_s"
    ]
    for i, (med, lat) in enumerate([(500, 0), (600, 10), (700, 30), (800, 5)]):
        rows.append(f"{0.1 * i},{med},0.05,0.01,{lat},0.05,0.01")
    path.write_text("\n".join(rows) + "\n")
    inputs = read_loads_csv(path, minimum_load_N=20.0)
    assert inputs.lift_off_fraction == {"medial": 0.0, "lateral": 0.75}
    np.testing.assert_array_equal(inputs.lateral.load_N, [20.0, 20.0, 30.0, 20.0])
    np.testing.assert_array_equal(inputs.knee_force_total_N, [500, 610, 730, 805])  # as read


def test_side_mismatch_and_bad_reaction_are_input_errors():
    with pytest.raises(InputError, match="left knee"):
        KneeTriboChain(_implant()).compartment_inputs(_reaction(side="left"))
    t = np.linspace(0, 1, 5)
    with pytest.raises(InputError, match="knee pose lacks"):
        KneeReactionCycle(t, np.zeros((5, 3)), np.zeros((5, 3)), "right", 70.0, {})


def test_loads_csv_round_trip_and_errors(tmp_path):
    m, lat = gait_like_cycle(samples=21), gait_like_cycle(samples=21, peak_load_N=1500.0)
    inputs = CompartmentInputs(m, lat, m.load_N + lat.load_N)
    path = write_loads_csv(inputs, tmp_path / "loads.csv")
    back = read_loads_csv(path, body_mass_kg=70.0)
    np.testing.assert_allclose(back.lateral.load_N, lat.load_N, rtol=1e-9)
    np.testing.assert_allclose(back.medial.u_tib_m_per_s, m.u_tib_m_per_s, rtol=1e-9)

    lines = path.read_text().splitlines()
    bad = tmp_path / "bad.csv"
    bad.write_text("\n".join([lines[0], lines[1], lines[2].replace(",", ",x", 1), *lines[3:]]))
    with pytest.raises(InputError, match=r"bad.csv, row 3, column medial_load_N"):
        read_loads_csv(bad)
    missing = tmp_path / "missing.csv"
    missing.write_text(lines[0].replace("lateral_u_tib_m_per_s", "lateral_u_tib") + "\n")
    with pytest.raises(InputError, match="missing column.*lateral_u_tib_m_per_s"):
        read_loads_csv(missing)


def test_percent_summary_is_nan_where_a_stopped_run_did_not_reach():
    cycle = gait_like_cycle(samples=11, cycle_duration_s=1.0)
    t = np.linspace(0.0, 0.5, 6)  # the run stopped half-way
    ones = np.ones_like(t)
    summary = SimpleNamespace(
        max_total_pressure_Pa=1e6 * (1 + t),
        film_parameter_min=ones,
        film_parameter_central=ones,
        min_film_thickness_m=ones,
        asperity_load_share=ones,
    )
    result = SimpleNamespace(solution=SimpleNamespace(time_s=t, summary=summary))
    out = cycle_percent_summary(result, cycle, np.linspace(0, 100, 11))
    p = out["max_total_pressure_Pa"]
    np.testing.assert_allclose(p[:6], 1e6 * (1 + t))
    assert np.all(np.isnan(p[6:]))
    # the inputs are known over the whole cycle
    np.testing.assert_allclose(out["contact_load_N"], cycle.load_N)


def test_stage3_through_the_chain_uses_each_compartments_geometry():
    # The medial and lateral runs see the implant's own radii and contact lengths: with the
    # same load per compartment the smaller lateral radius and length give the higher
    # pressure, in the ratio the Hertz line-contact formula predicts at the load peak.
    from kneetribo.physics import hertz

    tribo = TriboContactStage(solver=SolverSettings(nodes=101), time=TimeSettings(min_steps=150))
    chain = KneeTriboChain(_implant(), tribo=tribo)
    cycle = gait_like_cycle(samples=101)
    result = chain.run_cycle(CompartmentInputs(cycle, cycle, 2 * cycle.load_N))
    peak = {}
    for name in ("medial", "lateral"):
        sol = result.tribo[name].solution
        assert sol.completed
        peak[name] = sol.summary.max_total_pressure_Pa.max()
    e = chain.compartment_stage("medial").effective_reduced_modulus_Pa()
    w = cycle.load_N.max()
    hertz_ratio = (
        hertz.hertz_line_contact(
            w / 0.024, chain.compartment_stage("lateral").equivalent_radius_m(), e
        ).max_pressure_Pa
        / hertz.hertz_line_contact(
            w / 0.025, chain.compartment_stage("medial").equivalent_radius_m(), e
        ).max_pressure_Pa
    )
    assert peak["lateral"] / peak["medial"] == pytest.approx(hertz_ratio, rel=0.03)
