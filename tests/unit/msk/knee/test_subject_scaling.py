"""DM.osim scaled to another subject: marker checks, the implant restored to DM's size."""

from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np
import pytest

from kneetribo.msk.knee.subject_scaling import (
    IMPLANT_FRAMES,
    MIRROR_TOLERANCE_M,
    _joint_frame,
    _offset_frames,
    _vector,
    implausible_markers,
    restore_implant,
)


def test_a_marker_far_from_its_mirrored_partner_is_implausible_both_spellings():
    markers = {"R_Knee_Medial": ("femur_r", np.array([-0.58, -0.96, 0.33])),
               "L_Knee_Medial": ("femur_l", np.array([0.0, -0.41, 0.05])),
               "R.Ankle.Lat": ("tibia_r", np.array([0.0, -0.41, 0.05])),
               "L.Ankle.Lat": ("tibia_l", np.array([0.0, -0.41 - 0.9 * MIRROR_TOLERANCE_M, 0.0])),
               "RankleMedial": ("tibia_r", np.array([0.0, -0.40, -0.03])),
               "L_Ankle_Medial": ("tibia_l", np.array([0.0, -0.40, 0.03])),
               "Sacral": ("pelvis", np.array([-0.2, 0.0, 0.0]))}
    assert implausible_markers(markers) == ["L_Knee_Medial", "R_Knee_Medial"]


def test_dm_osims_own_markers_flag_only_its_misplaced_knee_and_shank_markers(shared_data):
    from kneetribo.msk.knee.osim_reader import read_osim_model

    model = shared_data / "grand-challenge-dm" / "model" / "DM.osim"
    root = ET.parse(model).getroot()
    markers = {}
    for m in root.iter("Marker"):
        body = m.findtext("socket_parent_frame").rsplit("/", 1)[-1]
        location = np.array([float(x) for x in m.findtext("location").split()])
        markers[m.get("name")] = (body, location)
    assert len(markers) == 64 and read_osim_model(model).muscles
    assert set(implausible_markers(markers)) <= {
        "R_Knee_Medial", "L_Knee_Medial", "R_Shank_Superior", "L_Shank_Superior"}
    assert "R_Knee_Medial" in implausible_markers(markers)


def test_restore_implant_puts_the_implant_back_at_dms_offsets_from_its_joints(
        shared_data, tmp_path):
    """A model whose bones were scaled by 1.1 (frames and joint offsets): the implant frames
    return to DM's offsets from the knee and patellofemoral joint frames, the contact
    elements come back unscaled."""
    dm_path = shared_data / "grand-challenge-dm" / "model" / "DM.osim"
    tree = ET.parse(dm_path)
    for frame in tree.getroot().iter("PhysicalOffsetFrame"):
        t = _vector(frame, "translation")
        frame.find("translation").text = " ".join(str(x) for x in 1.1 * t)
    for parent in tree.getroot().iter():
        for child in list(parent):
            if child.tag.startswith("Smith2018"):
                parent.remove(child)
    scaled = tmp_path / "scaled.osim"
    tree.write(scaled)
    out = tmp_path / "restored.osim"
    placed = restore_implant(dm_path, scaled, out)
    dm, new = ET.parse(dm_path).getroot(), ET.parse(out).getroot()
    for name, (joint, side) in IMPLANT_FRAMES.items():
        offset_dm = _vector(_offset_frames(dm)[name], "translation") - _vector(
            _joint_frame(dm, joint, side), "translation")
        offset_new = _vector(_offset_frames(new)[name], "translation") - _vector(
            _joint_frame(new, joint, side), "translation")
        np.testing.assert_allclose(offset_new, offset_dm, atol=1e-15)
        np.testing.assert_allclose(placed[name], _vector(_offset_frames(new)[name], "translation"))
    # the femoral component follows the scaled femur's knee frame (1.1 x 0.427 m from the hip)
    assert placed["femur_implant"][1] == pytest.approx(
        1.1 * _vector(_joint_frame(dm, "knee_r", "parent"), "translation")[1]
        + _vector(_offset_frames(dm)["femur_implant"], "translation")[1]
        - _vector(_joint_frame(dm, "knee_r", "parent"), "translation")[1])
    tags = sorted(e.tag for e in new.iter() if e.tag.startswith("Smith2018"))
    assert tags == sorted(e.tag for e in dm.iter() if e.tag.startswith("Smith2018"))
    assert tags.count("Smith2018ContactMesh") == 3
