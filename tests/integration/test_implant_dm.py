"""Stage 2 on the real Grand Challenge DM implant and its fluoroscopic gait kinematics.

The bounds are physical or come from the reference paper, not from this code's output:

- the paper (Rothammer et al. 2023) measured this implant: R_f = 38 mm, R_t = 58 mm,
  l = 28.3 mm medial, 27.3 mm lateral. Radii are checked to ±2 mm of the paper's (its values
  are rounded to the mm, and R_f depends on where on the J-curve one measures);
- STL facets of ~0.8 mm on these radii deviate by ~1 µm from the circle: a fit residual above
  10 µm would mean the fitted region spans two arcs;
- the paper's contact lengths are matched by the condyles' widest edge-to-edge width
  (posterior condyles), checked to ±0.5 mm; the seated contact length can only be shorter;
- the compartment spacing of a TKR of this size is 40–48 mm (OpenCap takes 40 mm);
- gait: peak knee flexion velocity in walking is 300–450 °/s (5–8 rad/s), so the femoral
  surface speed ω R_f peaks between 0.15 and 0.35 m/s;
- the fluoroscopic pose puts the condyles on the dish in stance: the condyle-to-dish gap must
  be within ±1.5 mm there (pose registration errors of ~1 mm, the ±2° ab/adduction tilting
  the condyles by ±0.7 mm, UHMWPE deformation ~0.1 mm); a wrong frame or axis convention
  misses by centimetres.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from click.testing import CliRunner

from kneetribo.cli.main import cli
from kneetribo.io.kinematics import read_knee_kinematics
from kneetribo.stages.implant import ImplantGeometry, measure_stl
from kneetribo.stages.implant_velocities import compute_contact_velocities

CYCLE_S = 1.2  # DM's gait cycle at 120 Hz is ≈ 1.2 s (notes/findings.md)


@pytest.fixture(scope="module")
def dm(shared_data):
    root = shared_data / "grand-challenge-dm"
    femur = root / "implant" / "femoral_component_contact.stl"
    tibia = root / "implant" / "tibial_insert_contact.stl"
    return {
        "femur": femur,
        "tibia": tibia,
        "fluoro": root / "fluoroscopy" / "fluoroscopic_gait_data.sto",
        "measurement": measure_stl(femur, tibia, side="right"),
    }


def test_dm_radii_near_the_paper_with_small_residuals(dm):
    m = dm["measurement"]
    assert m.length_unit == "m" and m.length_unit_inferred  # the data README says mm: it is m
    for c in (m.medial, m.lateral):
        assert c.femur.radius_m == pytest.approx(0.038, abs=2e-3)
        assert c.tibia.radius_m == pytest.approx(0.058, abs=2e-3)
        assert c.femur.rms_residual_m < 10e-6
        assert c.tibia.rms_residual_m < 10e-6
        # J-curve: the distal arc ends within the stance flexion range, the next arc is smaller
        assert 0.0 < c.femur.arc_deg[1] < 20.0
        local = {a: r for a, r, _ in c.femur_radius_profile}
        assert local[30.0] < c.femur.radius_m - 5e-3


def test_dm_contact_lengths_and_spacing(dm):
    m = dm["measurement"]
    assert m.medial.femur_condyle_max_width_m == pytest.approx(0.0283, abs=0.5e-3)
    assert m.lateral.femur_condyle_max_width_m == pytest.approx(0.0273, abs=0.5e-3)
    for c in (m.medial, m.lateral):
        assert 0.015 < c.contact_length_m <= c.femur_condyle_max_width_m
    # the paper's ordering: the medial contact is the longer one
    assert m.medial.contact_length_m > m.lateral.contact_length_m
    assert 0.040 <= m.condyle_spacing_m <= 0.048


def test_dm_measure_cli_json(dm, tmp_path):
    out = tmp_path / "dm_geometry.json"
    result = CliRunner().invoke(
        cli, ["implant", "measure", str(dm["femur"]), str(dm["tibia"]), "--json", "--out", str(out)]
    )
    assert result.exit_code == 0, result.output
    printed = json.loads(result.output)
    data = printed["measurement_report"]
    for key in (
        "R_femur_medial_m",
        "R_femur_lateral_m",
        "contact_length_medial_m",
        "contact_length_lateral_m",
        "condyle_spacing_m",
        "R_femur_medial_rms_residual_m",
        "R_femur_lateral_rms_residual_m",
        "R_tibia_medial_rms_residual_m",
        "R_tibia_lateral_rms_residual_m",
    ):
        assert isinstance(data[key], float) and data[key] > 0
    for key in ("R_tibia_medial_m", "R_tibia_lateral_m"):  # concave: negative
        assert isinstance(data[key], float) and data[key] < 0
    assert ImplantGeometry.from_json(out).medial.femur_centre_m is not None
    # what is printed is the geometry file (plus the report)
    assert {k: v for k, v in printed.items() if k != "measurement_report"} == json.loads(
        out.read_text()
    )


def test_dm_fluoroscopic_velocities_for_both_compartments(dm):
    geometry = ImplantGeometry.from_measurement(dm["measurement"])
    kinematics = read_knee_kinematics(dm["fluoro"], cycle_duration_s=CYCLE_S)
    result = compute_contact_velocities(kinematics, geometry)
    pct = result.time_s / CYCLE_S * 100
    stance = pct <= 60
    for c in (result.medial, result.lateral):
        peak = np.max(np.abs(c.u_fem_m_per_s))
        assert 0.15 < peak < 0.35
        # femoral surface velocity follows the flexion rate: positive while flexing in
        # loading response (5-10 %), negative in terminal swing extension (85-95 %)
        assert np.all(c.u_fem_m_per_s[(pct >= 5) & (pct <= 10)] > 0)
        assert np.all(c.u_fem_m_per_s[(pct >= 85) & (pct <= 95)] < 0)
        assert np.all(np.abs(c.gap_m[stance]) < 1.5e-3)
        assert np.all(np.isfinite(c.u_tib_m_per_s))
    # medial and lateral differ through tibial rotation (the femoral term ω R_f barely does)
    d_tib = np.abs(result.medial.u_tib_m_per_s - result.lateral.u_tib_m_per_s)
    assert d_tib.max() > 0.05
    d_fem = np.abs(result.medial.u_fem_m_per_s - result.lateral.u_fem_m_per_s)
    assert d_fem.max() < 0.01 * np.abs(result.medial.u_fem_m_per_s).max()


def test_dm_velocities_cli_writes_csv_and_figure(dm, tmp_path):
    geometry = tmp_path / "g.json"
    ImplantGeometry.from_measurement(dm["measurement"]).to_json(geometry)
    out = tmp_path / "dm_velocities.csv"
    result = CliRunner().invoke(
        cli,
        [
            "implant",
            "velocities",
            str(dm["fluoro"]),
            "--geometry",
            str(geometry),
            "--cycle-duration",
            str(CYCLE_S),
            "--out",
            str(out),
        ],
    )
    assert result.exit_code == 0, result.output
    table = np.genfromtxt(out, delimiter=",", names=True)
    assert len(table) == 101
    assert table["time_s"][-1] == pytest.approx(CYCLE_S)
    assert (tmp_path / "dm_velocities.png").stat().st_size > 10_000
