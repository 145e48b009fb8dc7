"""DM.osim scaled to subject01's static trial with OpenSim's ScaleTool (the ``dmscale``
step): what scales and what stays DM's, read off the written model."""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from kneetribo.msk.cache import StepCache
from kneetribo.msk.knee.subject_scaling import LOCKED_FOR_PLACEMENT, scale_subject_model


def _muscles(root):
    return {m.get("name"): (float(m.findtext("max_isometric_force")),
                            float(m.findtext("optimal_fiber_length")))
            for m in root.iter() if m.find("max_isometric_force") is not None}


def test_dm_osim_scaled_to_subject01_keeps_dms_strengths_and_ligament_strains(
        shared_data, tmp_path):
    pytest.importorskip("opensim", reason="OpenSim 4.6 (pip install opensim) not installed")
    import opensim as osim

    from kneetribo.io.trc import read_trc

    dm_path = shared_data / "grand-challenge-dm" / "model" / "DM.osim"
    s01 = shared_data / "opensim-models" / "subject01"
    labels = list(read_trc(s01 / "subject01_walk1.trc").marker_names)
    messages = []
    scaled = scale_subject_model(StepCache(tmp_path), dm_path, s01 / "subject01_static.trc",
                                 mass_kg=72.6, height_m=None, labels=labels,
                                 progress=messages.append)
    info = json.loads((scaled.parent / "dmscale.json").read_text())
    # subject01 is taller than DM: longer thigh and shank, by the static markers
    assert 1.05 < info["scale_factors"]["femur_r"] < 1.2
    assert 1.0 < info["scale_factors"]["tibia_r"] < 1.15
    assert "R_Knee_Medial" in info["markers_not_used"] and "femur_r" in messages[0]
    dm, new = ET.parse(dm_path).getroot(), ET.parse(scaled).getroot()
    before, after = _muscles(dm), _muscles(new)
    assert before.keys() == after.keys() and len(after) == 44
    assert all(after[m][0] == before[m][0] for m in before)  # DM's strengths
    assert any(after[m][1] != before[m][1] for m in before)  # fibre lengths scaled
    slack = {b.get("name"): float(b.findtext("slack_length"))
             for b in dm.iter("Blankevoort1991Ligament")}
    ratio = np.array([float(b.findtext("slack_length")) / slack[b.get("name")]
                      for b in new.iter("Blankevoort1991Ligament")])
    assert ratio.size == 149 and 0.95 < ratio.min() and ratio.max() < 1.2 and ratio.std() > 0
    locked = {c.get("name"): c.findtext("locked") for c in new.iter("Coordinate")}
    assert all(locked[c] == "false" for c in LOCKED_FOR_PLACEMENT)
    # the loadable copy: the subject's mass; every ligament's strain at the default pose is DM's
    from kneetribo.msk.knee.model import write_stripped_model

    def strains(path, folder):
        model = osim.Model(str(write_stripped_model(path, folder, keep_ligaments=True)))
        state = model.initSystem()
        out = {}
        for force in model.getForceSet():
            ligament = osim.Blankevoort1991Ligament.safeDownCast(force)
            if ligament is not None:
                out[ligament.getName()] = ligament.getStrain(state)
        return model.getTotalMass(state), out

    mass, scaled_strain = strains(scaled, tmp_path / "a")
    _, dm_strain = strains(dm_path, tmp_path / "b")
    assert mass == pytest.approx(72.6, rel=1e-6)
    difference = np.array([scaled_strain[k] - dm_strain[k] for k in dm_strain])
    assert np.abs(difference).max() < 1e-3
