"""Contact points and surface velocities against closed forms."""

from __future__ import annotations

import numpy as np
import pytest

from kneetribo.errors import InputError
from kneetribo.physics.contact_kinematics import (
    body_fixed_rotation,
    contact_kinematics,
    knee_pose,
    knee_pose_from_clinical,
    lowpass_and_differentiate,
)

R_F = 0.038  # m
D = 0.044  # m
T = np.linspace(0.0, 1.0, 201)


def _contact(pose, radii=(R_F, R_F)):
    return contact_kinematics(pose, femur_radius_m=radii, condyle_spacing_m=D)


@pytest.mark.parametrize("cutoff", [None, 6.0])
def test_pure_rolling_has_no_sliding(cutoff):
    omega = 1.5  # rad/s of flexion
    # the femur rolls back on the tibia: its centre moves posterior by R_f per radian
    pose = knee_pose_from_clinical(T, omega * T, anterior_m=-R_F * omega * T, cutoff_hz=cutoff)
    k = _contact(pose)
    for c in (k.medial, k.lateral):
        np.testing.assert_allclose(c.sliding_m_per_s, 0.0, atol=1e-9)
        np.testing.assert_allclose(c.u_fem_m_per_s, omega * R_F, rtol=1e-5)
        np.testing.assert_allclose(c.u_tib_m_per_s, omega * R_F, rtol=1e-5)
        np.testing.assert_allclose(c.slide_roll_ratio, 0.0, atol=1e-6)


def test_spinning_about_the_condyle_centre_keeps_the_contact_point_fixed():
    omega = -2.0  # extension
    pose = knee_pose_from_clinical(T, 0.8 + omega * T, cutoff_hz=None)
    k = _contact(pose)
    for c in (k.medial, k.lateral):
        assert np.ptp(c.contact_ap_m) < 1e-15
        np.testing.assert_allclose(c.u_tib_m_per_s, 0.0, atol=1e-15)
        np.testing.assert_allclose(c.u_fem_m_per_s, omega * R_F, rtol=1e-12)
        np.testing.assert_allclose(c.entrainment_m_per_s, omega * R_F / 2, rtol=1e-12)
        np.testing.assert_allclose(c.slide_roll_ratio, 2.0, rtol=1e-12)


def test_flexion_moves_the_femoral_surface_anteriorly_at_the_contact():
    # sign convention: u > 0 anterior; in flexion the femur's lowest point turns forward
    pose = knee_pose_from_clinical(T, 0.5 * T, cutoff_hz=None)
    assert (_contact(pose).medial.u_fem_m_per_s > 0).all()


def test_pure_ap_translation_is_pure_sliding():
    v = 0.05  # m/s anterior
    pose = knee_pose_from_clinical(T, 0.2, anterior_m=v * T, cutoff_hz=None)
    k = _contact(pose)
    for c in (k.medial, k.lateral):
        np.testing.assert_allclose(c.u_fem_m_per_s, 0.0, atol=1e-12)
        np.testing.assert_allclose(c.u_tib_m_per_s, -v, rtol=1e-9)
        np.testing.assert_allclose(c.sliding_m_per_s, v, rtol=1e-9)
        np.testing.assert_allclose(c.entrainment_m_per_s, -v / 2, rtol=1e-9)
        np.testing.assert_allclose(np.diff(c.contact_ap_m), v * np.diff(T), rtol=1e-9)


def test_tibial_internal_rotation_moves_the_compartments_in_opposite_directions():
    omega = 0.3  # rad/s internal rotation of the tibia
    beta = omega * T
    pose = knee_pose_from_clinical(T, 0.1, internal_rotation_rad=beta, cutoff_hz=None)
    k = _contact(pose)
    # the femur turns externally on the tibia: lateral condyle posterior, medial anterior
    np.testing.assert_allclose(k.lateral.contact_ap_m, -D / 2 * np.sin(beta), atol=1e-12)
    np.testing.assert_allclose(k.medial.contact_ap_m, D / 2 * np.sin(beta), atol=1e-12)
    np.testing.assert_allclose(k.lateral.u_tib_m_per_s, omega * D / 2 * np.cos(beta), rtol=1e-4)
    np.testing.assert_allclose(k.medial.u_tib_m_per_s, -omega * D / 2 * np.cos(beta), rtol=1e-4)
    np.testing.assert_allclose(k.medial.u_fem_m_per_s, 0.0, atol=1e-12)


def test_adduction_lifts_the_lateral_condyle():
    alpha = 0.02
    pose = knee_pose_from_clinical(T, 0.0, adduction_rad=alpha, cutoff_hz=None)
    k = _contact(pose)
    np.testing.assert_allclose(k.lateral.contact_si_m - k.medial.contact_si_m, D * np.sin(alpha))


def test_medial_and_lateral_radii_enter_separately():
    pose = knee_pose_from_clinical(T, 1.2 * T, cutoff_hz=None)
    k = _contact(pose, radii=(0.040, 0.030))
    np.testing.assert_allclose(k.medial.u_fem_m_per_s, 1.2 * 0.040)
    np.testing.assert_allclose(k.lateral.u_fem_m_per_s, 1.2 * 0.030)


def test_inverse_pose_gives_the_same_velocities():
    # a femur-in-tibia motion, written as tibia-in-femur coordinates, must give the same result
    theta = 0.6 * np.sin(2 * np.pi * T)
    x = -0.004 * np.sin(2 * np.pi * T)
    y = 0.001 * T
    direct = knee_pose(
        T, "zxy", np.vstack([theta, 0 * T, 0 * T]), np.vstack([x, y, 0 * T]), cutoff_hz=None
    )
    # inverse: R' = R_z(-θ), p' = -R_z(-θ) p
    c, s = np.cos(-theta), np.sin(-theta)
    xp, yp = -(c * x - s * y), -(s * x + c * y)
    inverse = knee_pose(
        T,
        "zxy",
        np.vstack([-theta, 0 * T, 0 * T]),
        np.vstack([xp, yp, 0 * T]),
        femur_in_tibia=False,
        cutoff_hz=None,
    )
    np.testing.assert_allclose(inverse.translation_m, direct.translation_m, atol=1e-12)
    a, b = _contact(direct), _contact(inverse)
    np.testing.assert_allclose(b.medial.u_fem_m_per_s, a.medial.u_fem_m_per_s, atol=1e-4)
    np.testing.assert_allclose(b.medial.u_tib_m_per_s, a.medial.u_tib_m_per_s, atol=1e-4)


def test_implant_frame_with_posterior_x_and_medial_z():
    # DM implant frames: x posterior, z medial (a half turn about y). Flexion of the femur is
    # then a negative rotation about the file's z: the knee frame must still see +ω R_f.
    omega = 1.0
    pose = knee_pose(
        T,
        "xyz",
        np.vstack([0 * T, 0 * T, -omega * T]),
        np.zeros((3, len(T))),
        to_knee_frame=np.diag([-1.0, 1.0, -1.0]),
        cutoff_hz=None,
    )
    np.testing.assert_allclose(_contact(pose).medial.u_fem_m_per_s, omega * R_F)


def test_mirroring_a_left_knee_keeps_the_clinical_velocity_signs():
    # a left knee in a frame with z medial, mirrored into the knee frame (z lateral); a
    # posterior translation must still read as u_tib > 0 (tibial surface moves anteriorly
    # relative to the posteriorly moving contact point)
    v = -0.02
    pose = knee_pose(
        T,
        "xyz",
        np.zeros((3, len(T))),
        np.vstack([v * T, 0 * T, 0 * T]),
        to_knee_frame=np.diag([1.0, 1.0, -1.0]),
        cutoff_hz=None,
    )
    np.testing.assert_allclose(_contact(pose).lateral.u_tib_m_per_s, -v)


def test_angular_velocity_of_a_rotation_sequence():
    q = np.vstack([0.3 * T, -0.2 * T, 0.5 * T])
    qd = np.vstack([0.3 + 0 * T, -0.2 + 0 * T, 0.5 + 0 * T])
    rot, omega = body_fixed_rotation("yxz", q, qd)
    dt = T[1] - T[0]
    # [ω]x = Ṙ Rᵀ by finite differences
    rdot = np.gradient(rot, dt, axis=0)
    w = np.einsum("nij,nkj->nik", rdot, rot)
    numeric = np.stack([w[:, 2, 1], w[:, 0, 2], w[:, 1, 0]], axis=1)
    np.testing.assert_allclose(omega[5:-5], numeric[5:-5], atol=1e-5)


# ---------------------------------------------------------------------------- filtering


def test_lowpass_is_zero_phase_and_minus_3_db_at_the_cutoff():
    t = np.arange(0, 2.0, 0.005)  # 200 Hz
    fc = 6.0
    x = np.sin(2 * np.pi * fc * t)
    y, _ = lowpass_and_differentiate(t, x, fc, periodic=False)
    mid = slice(100, 300)
    # y = a sin + b cos over the middle: gain sqrt(a² + b²), phase atan2(b, a)
    basis = np.column_stack([np.sin(2 * np.pi * fc * t[mid]), np.cos(2 * np.pi * fc * t[mid])])
    (a, b), *_ = np.linalg.lstsq(basis, y[mid], rcond=None)
    assert np.hypot(a, b) == pytest.approx(1 / np.sqrt(2), rel=0.02)
    assert abs(np.arctan2(b, a)) < 1e-3  # zero phase


def test_lowpass_keeps_a_ramp_and_removes_high_frequency_noise():
    t = np.arange(0, 1.0, 0.01)  # 100 Hz
    ramp = 0.7 * t
    noise = 0.01 * np.sin(2 * np.pi * 35.0 * t)
    y, rate = lowpass_and_differentiate(t, ramp + noise, 6.0)
    # away from the ends (one cut-off period), where a non-periodic series has filter
    # transients: the 35 Hz component is gone and the ramp's slope is kept
    inner = slice(17, -17)
    np.testing.assert_allclose(rate[inner], 0.7, atol=0.01)
    assert np.max(np.abs(y - ramp)[inner]) < 0.03 * 0.01
    clean, clean_rate = lowpass_and_differentiate(t, ramp, 6.0)
    np.testing.assert_allclose(clean_rate, 0.7, rtol=1e-5)  # a ramp passes (odd padding)


def test_periodic_cycle_has_no_end_effects():
    t = np.linspace(0, 1.2, 101)  # one closed cycle, 0 % .. 100 %
    x = np.sin(2 * np.pi * t / 1.2)
    _, rate = lowpass_and_differentiate(t, x, None, periodic=True)
    exact = 2 * np.pi / 1.2 * np.cos(2 * np.pi * t / 1.2)
    np.testing.assert_allclose(rate, exact, atol=3e-3 * np.max(exact))


def test_cutoff_above_nyquist_is_an_input_error():
    t = np.linspace(0, 1, 21)  # 20 Hz sampling
    with pytest.raises(InputError, match="too high"):
        lowpass_and_differentiate(t, np.sin(t), 9.0)


def test_time_must_increase_uniformly():
    t = np.array([0.0, 0.1, 0.2, 0.2, 0.4, 0.5])
    with pytest.raises(InputError, match="does not increase"):
        lowpass_and_differentiate(t, t, None)
    with pytest.raises(InputError, match="uniformly"):
        lowpass_and_differentiate(np.array([0, 0.1, 0.2, 0.35, 0.4, 0.5]), t, None)
