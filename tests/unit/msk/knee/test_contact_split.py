"""Frame map and angle decomposition of ``msk.knee.contact_split`` (synthetic, no OpenSim; the
CoP-path velocities in ``test_contact_paths.py``)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from kneetribo.errors import InputError
from kneetribo.msk.knee.contact_split import (
    ReactionFrameMap,
    body_fixed_xyz_angles,
    remove_axis_component,
)


def test_remove_axis_component_leaves_the_perpendicular_part():
    m = np.array([3.0, -2.0, 5.0])
    axis = np.array([0.1, 0.2, 1.0])
    out = remove_axis_component(m, axis)
    assert abs(out @ axis) < 1e-12
    # the part perpendicular to the axis is unchanged
    e = axis / np.linalg.norm(axis)
    assert np.allclose(out, m - (m @ e) * e)
    rows = remove_axis_component(np.vstack([m, 2 * m]), axis)
    assert np.allclose(rows[1], 2 * out)
    with pytest.raises(InputError):
        remove_axis_component(m, (0.0, 0.0, 0.0))


def test_external_load_is_minus_the_reaction_compressive_and_varus():
    """Gait at a right knee: femur-on-tibia F_y < 0 (compression) and M_x < 0 (reaction to the
    external adduction moment): the load on the tibia pushes it up (+y, into the femur) and
    is an adduction (varus, +x) moment, which loads the medial compartment."""
    fmap = ReactionFrameMap(point_m=(-0.008, -0.004, -0.0015))
    load = fmap.external_load((-800.0, -2600.0, 60.0), (-17.0, 1.0, -15.0),
                              flexion_axis=(0.0, 0.0, 1.0))
    assert load.force_N == pytest.approx((800.0, 2600.0, -60.0))
    assert load.moment_Nm == pytest.approx((17.0, -1.0, 0.0))  # flexion part removed
    assert load.point_m == pytest.approx((-0.008, -0.004, -0.0015))
    assert load.body == "/bodyset/tibia_r"
    keep = fmap.external_load((0, -1, 0), (1.0, 2.0, 3.0))
    assert keep.moment_Nm == pytest.approx((-1.0, -2.0, -3.0))


def test_rotation_is_applied_to_force_and_moment():
    r = Rotation.from_euler("y", 10, degrees=True).as_matrix()
    fmap = ReactionFrameMap(rotation=r)
    f, m = fmap.reaction_in_dm((1.0, 2.0, 3.0), (0.5, -1.0, 2.0))
    assert np.allclose(f, r @ [1.0, 2.0, 3.0]) and np.allclose(m, r @ [0.5, -1.0, 2.0])
    with pytest.raises(InputError):
        ReactionFrameMap(rotation=np.diag([1.0, 1.0, -1.0]))  # a reflection
    with pytest.raises(InputError):
        ReactionFrameMap(side="middle")


def test_left_knee_is_mirrored_into_a_right_one():
    """Left knee: z is medial, so a medially loaded left knee has femur-on-tibia M_x > 0
    (physics.load_split). Mirrored, it must become the right knee's medially loading case
    (reaction M_x < 0, external M_x > 0); the ML force flips, the AP and axial ones do not."""
    left = ReactionFrameMap(side="left")
    f, m = left.reaction_in_dm((-100.0, -2000.0, 50.0), (12.0, 2.0, -5.0))
    assert np.allclose(f, (-100.0, -2000.0, -50.0))
    assert np.allclose(m, (-12.0, -2.0, -5.0))
    load = left.external_load((-100.0, -2000.0, 50.0), (12.0, 2.0, -5.0))
    assert load.moment_Nm[0] > 0 and load.force_N[1] > 0


def test_from_scaled_model_reads_the_child_frame_origin(tmp_path):
    xml = """<OpenSimDocument><Model><JointSet><objects>
      <CustomJoint name="walker_knee_r">
        <socket_parent_frame>femur_r_offset</socket_parent_frame>
        <socket_child_frame>tibia_r_offset</socket_child_frame>
        <frames>
          <PhysicalOffsetFrame name="femur_r_offset"><translation>0 -0.4 0</translation>
          </PhysicalOffsetFrame>
          <PhysicalOffsetFrame name="tibia_r_offset"><translation>-0.008 -0.0036 -0.0015
          </translation></PhysicalOffsetFrame>
        </frames>
      </CustomJoint></objects></JointSet></Model></OpenSimDocument>"""
    path = tmp_path / "m.osim"
    path.write_text(xml)
    assert ReactionFrameMap.from_scaled_model(path).point_m == pytest.approx(
        (-0.008, -0.0036, -0.0015))
    assert ReactionFrameMap.from_scaled_model(path, side="left").point_m == pytest.approx(
        (-0.008, -0.0036, 0.0015))
    with pytest.raises(InputError):
        ReactionFrameMap.from_scaled_model(path, joint="walker_knee_l")


def test_body_fixed_xyz_angles_round_trip():
    rng = np.random.default_rng(3)
    angles = rng.uniform(-0.6, 0.6, size=(20, 3))
    r = Rotation.from_euler("XYZ", angles).as_matrix()  # intrinsic = body-fixed x-y-z
    assert np.allclose(body_fixed_xyz_angles(r), angles, atol=1e-12)
