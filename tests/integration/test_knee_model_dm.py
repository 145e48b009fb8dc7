"""The knee of DM.osim: XML reader, OpenSim-loadable copy, ligament paths and forces.

Expected counts are those of the file (opensim-jam-org/jam-resources, Grand Challenge DM):
23 bodies, 52 coordinates, 44 Millard muscles, 149 Blankevoort1991Ligament bundles in 12
ligaments, 3 Smith2018ContactMesh (UHMWPE layer E = 46.3 MPa, nu = 0.46, 5 mm) and 2
Smith2018ArticularContactForce. The slack lengths of DM.osim were set from reference strains
in the default pose (the strains there are round numbers from -0.06 to 0.08), so OpenSim's own
path lengths must reproduce those strains; the force law is checked against OpenSim 4.6's
``Blankevoort1991Ligament`` (core class) on the same paths.
"""

from __future__ import annotations

import numpy as np
import pytest

from kneetribo.msk.knee.model import (
    LigamentPathEvaluator,
    OsimModelError,
    load_stripped_model,
    read_osim_model,
    write_stripped_model,
)
from kneetribo.physics.ligament import blankevoort_force_N

KNEE_COORDINATES = ("knee_flex_r", "knee_add_r", "knee_rot_r", "knee_tx_r", "knee_ty_r",
                    "knee_tz_r")


@pytest.fixture(scope="module")
def dm_path(shared_data):
    path = shared_data / "grand-challenge-dm" / "model" / "DM.osim"
    if not path.is_file():
        pytest.skip(f"{path} not found")
    return path


@pytest.fixture(scope="module")
def dm(dm_path):
    return read_osim_model(dm_path)


@pytest.fixture(scope="module")
def osim():
    return pytest.importorskip("opensim", reason="OpenSim 4.6 (pip install opensim) not installed")


@pytest.fixture(scope="module")
def evaluator(dm, osim, tmp_path_factory):
    folder = tmp_path_factory.mktemp("dm_model")
    return LigamentPathEvaluator(write_stripped_model(dm.path, folder, keep_ligaments=True), dm)


def test_counts(dm):
    assert len(dm.bodies) == 23
    assert len(dm.coordinates) == 52
    assert len(dm.muscles) == 44
    assert len(dm.ligaments) == 149
    assert sum(b.mass_kg for b in dm.bodies) == pytest.approx(70.0, abs=0.1)
    groups = {}
    for b in dm.ligaments:
        groups[b.group] = groups.get(b.group, 0) + 1
    assert groups == {"pCAP": 8, "ITB_r": 1, "MCLd": 10, "MCLs": 20, "PCLal": 10, "PCLpm": 10,
                      "LCL": 10, "PT": 30, "lPFL": 15, "mPFL": 15, "pMC": 10, "PFL": 10}
    assert sum(1 for b in dm.ligaments if b.path_wraps) == 83
    used = {w.name: w.wrap_type for w in dm.ligament_wrap_objects()}
    assert used == {"lPFL_r": "WrapEllipsoid", "Capsule_r": "WrapCylinder",
                    "PatTen_r": "WrapEllipsoid", "Med_Lig_r": "WrapEllipsoid",
                    "Med_LigP_r": "WrapEllipsoid"}
    assert all(b.linear_stiffness_N > 0 and b.slack_length_m > 0 for b in dm.ligaments)
    # DM.osim leaves transition strain and damping at the class defaults
    assert {b.transition_strain for b in dm.ligaments} == {0.06}
    assert {b.damping_coefficient_N_s for b in dm.ligaments} == {0.003}


def test_knee_joints(dm):
    knee = dm.joint("knee_r")
    assert knee.coordinate_names == KNEE_COORDINATES
    assert (knee.parent_body, knee.child_body) == ("femur_r", "tibia_r")
    assert [a.coordinates[0] for a in knee.transform_axes] == list(KNEE_COORDINATES)
    # flexion is a negative rotation about the femoral z axis
    assert knee.transform_axes[0].function_parameters["coefficients"] == (-1.0, 0.0)
    assert not any(c.locked for c in knee.coordinates)
    pf = dm.joint("pf_r")
    assert pf.coordinate_names == ("pf_flex_r", "pf_rot_r", "pf_tilt_r", "pf_tx_r", "pf_ty_r",
                                   "pf_tz_r")
    assert (pf.parent_body, pf.child_body) == ("femur_r", "patella_r")
    damped = {s.coordinate for s in dm.coordinate_springs}
    assert set(KNEE_COORDINATES[1:]) <= damped


def test_contact_elements(dm):
    meshes = {m.name: m for m in dm.contact_meshes}
    assert set(meshes) == {"femur_implant", "tibia_implant", "patella_implant"}
    for m in meshes.values():
        assert m.elastic_modulus_Pa == pytest.approx(46.3e6)
        assert m.poissons_ratio == pytest.approx(0.46)
        assert m.thickness_m == pytest.approx(0.005)
    assert meshes["tibia_implant"].body == "tibia_r"
    assert meshes["femur_implant"].mesh_file == "Femoral Component contact.stl"
    forces = {f.name: f for f in dm.contact_forces}
    assert forces["knee_contact"].casting_mesh == "/contactgeometryset/tibia_implant"
    assert forces["knee_contact"].target_mesh == "/contactgeometryset/femur_implant"
    assert forces["pf_contact"].casting_mesh == "/contactgeometryset/patella_implant"


def test_reader_names_the_missing_element(tmp_path):
    bad = tmp_path / "bad.osim"
    bad.write_text(
        "<OpenSimDocument><Model name='m'><BodySet><objects>"
        "<Body name='femur'><mass_center>0 0 0</mass_center></Body>"
        "</objects></BodySet></Model></OpenSimDocument>")
    with pytest.raises(OsimModelError, match=r"Body name='femur'.*<mass>"):
        read_osim_model(bad)


def test_stripped_copy_refuses_the_data_folder(dm_path):
    with pytest.raises(ValueError, match="own folder"):
        write_stripped_model(dm_path, dm_path.parent)


def test_stripped_model_loads(dm, osim, tmp_path):
    path = write_stripped_model(dm.path, tmp_path)
    info = load_stripped_model(path)
    assert len(info.coordinate_names) == 52
    assert info.n_muscles == 44
    assert info.n_ligaments == 0
    assert set(KNEE_COORDINATES) <= set(info.coordinate_names)
    with_ligaments = load_stripped_model(write_stripped_model(dm.path, tmp_path,
                                                              keep_ligaments=True))
    assert with_ligaments.n_ligaments == 149
    assert with_ligaments.coordinate_names == info.coordinate_names


def test_default_pose_strains(evaluator):
    pose = evaluator.evaluate()
    assert pose.coordinates["knee_flex_r"] == pytest.approx(3.47e-5, rel=1e-3)
    strain = pose.strain
    # actual distribution (not tuned): -0.06 .. +0.08, 122 of 149 taut, 33 beyond eps_t
    assert np.all(np.abs(strain) < 0.1)
    assert strain.min() == pytest.approx(-0.06, abs=1e-3)
    assert strain.max() == pytest.approx(0.08, abs=2e-3)
    assert 110 <= np.count_nonzero(strain > 0) <= 135
    # wrapping: the 66 bundles without wrap objects have polyline = path length
    wraps = np.array([bool(b.path_wraps) for b in evaluator.bundles])
    np.testing.assert_allclose(pose.wrapping_effect_m[~wraps], 0.0, atol=1e-12)
    assert np.all(pose.wrapping_effect_m[wraps] >= -1e-9)
    assert pose.wrapping_effect_m.max() < 0.01
    # total ligament load ≈ 0.5 kN; the tibia is pulled proximally (+y of the tibia frame)
    assert 300 < pose.force_N.sum() < 800
    assert pose.tibia_force_N[1] > 0.8 * np.linalg.norm(pose.tibia_force_N)


def test_force_law_matches_opensim(evaluator, osim):
    pose = evaluator.evaluate()
    np.testing.assert_allclose(pose.force_N, evaluator.opensim_ligament_forces(),
                               rtol=1e-10, atol=1e-9)
    # with velocity: the damping term (taut and lengthening, smooth step in strain)
    evaluator.set_pose({"knee_flex_r": 0.3})
    state = evaluator.state
    evaluator.model.getCoordinateSet().get("knee_flex_r").setSpeedValue(state, 2.0)
    evaluator.model.realizeVelocity(state)
    forces = evaluator.model.getForceSet()
    ours, theirs = [], []
    for b in evaluator.bundles:
        lig = osim.Blankevoort1991Ligament.safeDownCast(forces.get(b.name))
        ours.append(blankevoort_force_N(
            lig.getLength(state), b.slack_length_m, b.linear_stiffness_N, b.transition_strain,
            lig.getLengtheningSpeed(state), b.damping_coefficient_N_s))
        theirs.append(lig.getTotalForce(state))
    evaluator.model.getCoordinateSet().get("knee_flex_r").setSpeedValue(state, 0.0)
    np.testing.assert_allclose(ours, theirs, rtol=1e-10, atol=1e-9)


def test_tibia_resultant_by_virtual_work(evaluator):
    """The generalized force of the ligaments on a knee translation, -sum F dl/dq, equals the
    tibia resultant projected on that translation's axis (the femoral joint frame's axis)."""
    pose = evaluator.evaluate()
    force_ground = evaluator.rotation_in_ground("/bodyset/tibia_r") @ pose.tibia_force_N
    r_par = evaluator.rotation_in_ground("/jointset/knee_r/femur_r_offset")
    base = dict(pose.coordinates)
    h = 1e-6
    for axis, name in enumerate(("knee_tx_r", "knee_ty_r", "knee_tz_r")):
        lp = evaluator.evaluate({**base, name: base[name] + h}).path_length_m
        lm = evaluator.evaluate({**base, name: base[name] - h}).path_length_m
        tau = -np.sum(pose.force_N * (lp - lm) / (2 * h))
        assert tau == pytest.approx(force_ground @ r_par[:, axis], abs=0.01 * 450)


def test_flexion_sweep_and_figure(evaluator, tmp_path):
    from kneetribo.plotting.knee_model import plot_ligament_strain_sweep

    sweep = evaluator.flexion_sweep(np.radians([0.0, 30.0, 60.0, 90.0]))
    assert sweep.strain.shape == (4, 149)
    pt = [i for i, g in enumerate(sweep.groups) if g == "PT"]
    # with the patella held at its default pose relative to the femur, flexion stretches the
    # patellar tendon far beyond physiological strains: the secondary coordinates must move
    assert np.all(np.diff(sweep.strain[:, pt].mean(axis=1)) > 0)
    assert sweep.strain[-1, pt].min() > 0.5
    out = plot_ligament_strain_sweep(sweep, tmp_path / "sweep.png")
    assert out.stat().st_size > 10_000
