"""ImplantGeometry (validation, JSON) and the stage-level velocity computation and outputs."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest

from kneetribo.errors import InputError
from kneetribo.io.kinematics import KneeKinematics
from kneetribo.parameters import MARIAN2023
from kneetribo.stages.implant import ImplantGeometry
from kneetribo.stages.implant_velocities import (
    compute_contact_velocities,
    velocity_columns,
    write_velocities_csv,
)


def test_paper_values_and_conforming_equivalent_radius():
    g = ImplantGeometry.paper_marian2023()
    assert (g.medial.femur_radius_m, g.lateral.tibia_radius_m) == (0.038, -0.058)
    assert (g.contact_length_m("medial"), g.contact_length_m("lateral")) == (0.0283, 0.0273)
    # SPEC: 1/R = 1/R_f + 1/R_t with R_t = -58 mm (concave) gives R = 110.2 mm
    assert g.equivalent_radius_m("medial") == pytest.approx(0.1102, abs=0.05e-3)
    assert g.tibia_radius_m("lateral") == MARIAN2023["tibia_radius_m"] == -0.058


def _with(geometry, compartment=None, **change):
    if compartment is None:
        return replace(geometry, **change)
    return replace(geometry, **{compartment: replace(getattr(geometry, compartment), **change)})


def test_json_round_trip(tmp_path):
    g = _with(
        _with(
            ImplantGeometry.paper_marian2023(),
            "medial",
            femur_fit_rms_m=1.5e-6,
            femur_centre_m=(-0.006, 0.004, -0.022),
        ),
        source_files=("a.stl", "b.stl"),
    )
    path = g.to_json(tmp_path / "g.json")
    back = ImplantGeometry.from_json(path)
    assert back == g
    assert isinstance(back.medial.femur_centre_m, tuple)
    data = json.loads(path.read_text())
    assert data["format"] == "kneetribo.ImplantGeometry" and data["format_version"] == 2
    assert data["medial"]["tibia_radius_m"] == -0.058
    assert [p.name for p in tmp_path.iterdir()] == ["g.json"]  # no temporary left behind


def test_format_version_1_is_read_with_the_tibial_sign_converted(tmp_path):
    old = {
        "format": "kneetribo.ImplantGeometry",
        "format_version": 1,
        "femur_radius_medial_m": 0.038,
        "femur_radius_lateral_m": 0.036,
        "tibia_radius_medial_m": 0.058,
        "tibia_radius_lateral_m": 0.056,
        "contact_length_medial_m": 0.0283,
        "contact_length_lateral_m": 0.0273,
        "condyle_spacing_m": 0.044,
        "side": "right",
        "femur_centre_medial_m": [0.0, 0.01, -0.02],
    }
    path = tmp_path / "old.json"
    path.write_text(json.dumps(old))
    g = ImplantGeometry.from_json(path)
    assert (g.medial.tibia_radius_m, g.lateral.tibia_radius_m) == (-0.058, -0.056)
    assert g.lateral.femur_radius_m == 0.036 and g.medial.femur_centre_m == (0.0, 0.01, -0.02)
    path.write_text(json.dumps({**old, "tibia_radius_lateral_m": -0.056}))
    with pytest.raises(InputError, match="tibia_radius_lateral_m = -0.056: format_version 1"):
        ImplantGeometry.from_json(path)


@pytest.mark.parametrize(
    "compartment, change, match",
    [
        ("medial", {"femur_radius_m": -0.038}, "femur_radius_m must be a positive"),
        ("lateral", {"tibia_radius_m": -0.030}, "must conform"),
        ("lateral", {"tibia_radius_m": 0.058}, "must be negative: the tibial dish is concave"),
        ("medial", {"contact_length_m": 28.3}, "millimetres given as metres"),
        (None, {"condyle_spacing_m": "wide"}, "condyle_spacing_m must be a number"),
        (None, {"side": "up"}, "side"),
        ("lateral", {"femur_centre_m": (1.0, 2.0)}, "three finite numbers"),
        ("medial", {"tibia_fit_rms_m": -1.0}, "non-negative"),
    ],
)
def test_validation(compartment, change, match):
    with pytest.raises(InputError, match=match):
        _with(ImplantGeometry.paper_marian2023(), compartment, **change)


@pytest.mark.parametrize(
    "text, match",
    [
        ("{not json", r"g\.json: not valid JSON .* line 1"),
        ("[1, 2]", r"g\.json: expected a JSON object"),
        ('{"medial": {"femur_radius_m": 0.038}}', r"g\.json: missing key 'lateral'"),
    ],
)
def test_bad_json_names_file_and_field(tmp_path, text, match):
    path = tmp_path / "g.json"
    path.write_text(text)
    with pytest.raises(InputError, match=match):
        ImplantGeometry.from_json(path)


def test_unknown_and_invalid_fields_name_file_and_key(tmp_path):
    data = ImplantGeometry.paper_marian2023().to_dict()
    path = tmp_path / "g.json"
    path.write_text(json.dumps({**data, "colour": "red"}))
    with pytest.raises(InputError, match=r"g\.json: unknown key 'colour'"):
        ImplantGeometry.from_json(path)
    path.write_text(json.dumps({**data, "medial": {**data["medial"], "tibia_radius_m": -0.01}}))
    with pytest.raises(InputError, match=r"g\.json: medial\.tibia_radius_m = -0.01 m"):
        ImplantGeometry.from_json(path)
    path.write_text(json.dumps({**data, "lateral": {**data["lateral"], "radius": 1}}))
    with pytest.raises(InputError, match=r"g\.json: unknown key 'lateral\.radius'"):
        ImplantGeometry.from_json(path)
    with pytest.raises(InputError, match="cannot be read"):
        ImplantGeometry.from_json(tmp_path / "absent.json")


def _kinematics(time_s, angles, translation, **kw):
    defaults = dict(
        source="synthetic",
        convention="flexion-only",
        side="right",
        rotation_axes="yxz",
        femur_in_tibia=True,
        to_knee_frame=np.eye(3),
        implant_frames=False,
        periodic=False,
    )
    defaults.update(kw)
    return KneeKinematics(time_s=time_s, angles_rad=angles, translation_m=translation, **defaults)


def test_stage_velocities_use_geometry_radii_and_spacing(tmp_path):
    g = _with(ImplantGeometry.paper_marian2023(), "lateral", femur_radius_m=0.030)
    t = np.linspace(0, 1, 101)
    # flexion at 1 rad/s and internal tibial rotation at 0.2 rad/s (clinical sequence yxz)
    k = _kinematics(t, np.vstack([-0.2 * t, 0 * t, 1.0 * t]), np.zeros((3, t.size)))
    result = compute_contact_velocities(k, g, cutoff_hz=None)
    np.testing.assert_allclose(result.medial.u_fem_m_per_s, 0.038 * np.cos(0.2 * t), rtol=1e-6)
    np.testing.assert_allclose(result.lateral.u_fem_m_per_s, 0.030 * np.cos(0.2 * t), rtol=1e-6)
    np.testing.assert_allclose(
        result.lateral.u_tib_m_per_s, 0.2 * 0.02 * np.cos(0.2 * t), rtol=1e-4
    )
    path = write_velocities_csv(result, tmp_path / "v.csv")
    header = path.read_text().splitlines()[0].split(",")
    assert header[:5] == [
        "time_s",
        "u_fem_medial_m_per_s",
        "u_tib_medial_m_per_s",
        "u_fem_lateral_m_per_s",
        "u_tib_lateral_m_per_s",
    ]
    table = np.loadtxt(path, delimiter=",", skiprows=1)
    np.testing.assert_allclose(table[:, 4], result.lateral.u_tib_m_per_s, rtol=1e-8)
    assert "gap_medial_m" not in velocity_columns(result)  # no dish centres: no gap check


def test_side_mismatch_between_kinematics_and_geometry():
    t = np.linspace(0, 1, 11)
    k = _kinematics(t, np.zeros((3, 11)), np.zeros((3, 11)), side="left")
    with pytest.raises(InputError, match="left knee kinematics with a right"):
        compute_contact_velocities(k, ImplantGeometry.paper_marian2023())
