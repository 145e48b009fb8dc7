"""ImplantGeometry (validation, JSON) and the stage-level velocity computation and outputs."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest

from kneetribo.errors import InputError
from kneetribo.io.kinematics import KneeKinematics
from kneetribo.stages.implant import (
    ImplantGeometry,
    compute_contact_velocities,
    velocity_columns,
    write_velocities_csv,
)


def test_paper_values_and_conforming_equivalent_radius():
    g = ImplantGeometry.paper_marian2023()
    assert (g.femur_radius_medial_m, g.tibia_radius_lateral_m) == (0.038, 0.058)
    assert (g.contact_length_medial_m, g.contact_length_lateral_m) == (0.0283, 0.0273)
    # SPEC: R = R_f R_t / (R_t - R_f) = 110.2 mm for 38/58 mm
    assert g.equivalent_radius_m("medial") == pytest.approx(0.1102, abs=0.05e-3)
    assert g.tibia_radius_signed_m("lateral") == -0.058


def test_json_round_trip(tmp_path):
    g = replace(
        ImplantGeometry.paper_marian2023(),
        femur_fit_rms_medial_m=1.5e-6,
        femur_centre_medial_m=(-0.006, 0.004, -0.022),
        source_files=("a.stl", "b.stl"),
    )
    path = g.to_json(tmp_path / "g.json")
    back = ImplantGeometry.from_json(path)
    assert back == g
    assert isinstance(back.femur_centre_medial_m, tuple)
    assert json.loads(path.read_text())["format"] == "kneetribo.ImplantGeometry"
    assert [p.name for p in tmp_path.iterdir()] == ["g.json"]  # no temporary left behind


@pytest.mark.parametrize(
    "change, match",
    [
        ({"femur_radius_medial_m": -0.038}, "femur_radius_medial_m must be a positive"),
        ({"tibia_radius_lateral_m": 0.030}, "lateral tibial radius .* must exceed"),
        ({"contact_length_medial_m": 28.3}, "millimetres given as metres"),
        ({"condyle_spacing_m": "wide"}, "condyle_spacing_m must be a number"),
        ({"side": "up"}, "side"),
        ({"femur_centre_lateral_m": (1.0, 2.0)}, "three finite numbers"),
        ({"tibia_fit_rms_medial_m": -1.0}, "non-negative"),
    ],
)
def test_validation(change, match):
    with pytest.raises(InputError, match=match):
        replace(ImplantGeometry.paper_marian2023(), **change)


@pytest.mark.parametrize(
    "text, match",
    [
        ("{not json", r"g\.json: not valid JSON .* line 1"),
        ("[1, 2]", r"g\.json: expected a JSON object"),
        ('{"femur_radius_medial_m": 0.038}', r"g\.json: missing field 'femur_radius_lateral_m'"),
    ],
)
def test_bad_json_names_file_and_field(tmp_path, text, match):
    path = tmp_path / "g.json"
    path.write_text(text)
    with pytest.raises(InputError, match=match):
        ImplantGeometry.from_json(path)


def test_unknown_and_invalid_fields_name_file_and_field(tmp_path):
    data = ImplantGeometry.paper_marian2023().to_dict()
    path = tmp_path / "g.json"
    path.write_text(json.dumps({**data, "colour": "red"}))
    with pytest.raises(InputError, match=r"g\.json: unknown field 'colour'"):
        ImplantGeometry.from_json(path)
    path.write_text(json.dumps({**data, "tibia_radius_medial_m": 0.01}))
    with pytest.raises(InputError, match=r"g\.json: the medial tibial radius"):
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
    g = replace(ImplantGeometry.paper_marian2023(), femur_radius_lateral_m=0.030)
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
