"""The contact split as a stage-1 option (kneetribo.msk.knee.contact_step) without OpenSim:
settings and study key, the cycle-file variables, and stage 2 taking the contact loads."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
import xarray as xr
from pydantic import ValidationError

from kneetribo.chain import KneeTriboChain
from kneetribo.cycles import POSE_KEYS
from kneetribo.errors import InputError
from kneetribo.io.cycle_files import read_stage1_cycle
from kneetribo.msk.knee.contact_split import ContactSplitCycle
from kneetribo.msk.knee.contact_step import (
    ContactStep,
    add_contact_to_cycle_file,
    contact_summary,
    contact_variables,
    load_contact_cycle,
)
from kneetribo.msk.settings import MskSettings
from kneetribo.stages.implant import CompartmentGeometry, ImplantGeometry
from kneetribo.study.config_models import MskConfig
from kneetribo.variables import VARIABLES

N = 41


def _implant():
    return ImplantGeometry(
        medial=CompartmentGeometry(0.038, -0.058, 0.025),
        lateral=CompartmentGeometry(0.036, -0.056, 0.024),
        condyle_spacing_m=0.044,
        side="right",
    )


def _cycle_file(path, n=N):
    t = np.linspace(0.0, 1.1, n)
    pc = np.linspace(0.0, 100.0, n)
    data = {"time_s": t}
    for j, a in enumerate("xyz"):
        data[f"knee_force_{a}"] = [0.0, -2000.0, 0.0][j] * (1.2 + np.sin(2 * np.pi * t / 1.1))
        data[f"knee_moment_{a}"] = np.zeros(n)
    for k in POSE_KEYS:
        data[f"knee_pose_{k}"] = np.zeros(n)
    ds = xr.Dataset({k: ("percent", np.asarray(v, float), {"units": "1"}) for k, v in
                     data.items()}, coords={"percent": pc},
                    attrs={"side": "right", "mass_kg": 70.0, "cycle": 1})
    ds.to_netcdf(path)
    return path


def _split(n=N, medial=1500.0, lateral=500.0):
    z = np.zeros(n)
    f = {"medial": np.tile([10.0, -medial, 0.0], (n, 1)),
         "lateral": np.tile([0.0, -lateral, 0.0], (n, 1))}
    f["total"] = f["medial"] + f["lateral"]
    three = {c: np.zeros((n, 3)) for c in f}
    scalar = {c: z + 1.0 for c in f}
    converged = np.ones(n, dtype=bool)
    converged[3] = False
    return ContactSplitCycle(
        time_s=np.linspace(0.0, 1.1, n), flexion_rad=z, frames=np.arange(n),
        reaction_force_N=np.zeros((n, 3)), reaction_moment_Nm=np.zeros((n, 3)),
        applied_force_N=np.zeros((n, 3)), applied_moment_Nm=np.zeros((n, 3)),
        force_N=f, cop_insert_m=three, cop_femur_m=three,
        cop_ap_m={c: z - 0.01 for c in f}, cop_ml_m={c: z + 0.02 for c in f},
        contact_area_m2=scalar, peak_pressure_Pa={c: z + 1e7 for c in f},
        secondary_names=("knee_add_r", "knee_rot_r", "knee_tx_r", "knee_ty_r", "knee_tz_r"),
        secondary=np.tile([0.01, -0.02, 1e-4, 7e-3, -9e-3], (n, 1)),
        implant_rotation=np.tile(np.eye(3), (n, 1, 1)), implant_translation_m=np.zeros((n, 3)),
        ligament_force_total_N=z + 350.0, force_residual_N=z + 0.5,
        moment_residual_Nm=z + 0.05, converged=converged,
        status=tuple("max_iterations" if not c else "converged" for c in converged),
        iterations=np.ones(n, dtype=int), time_per_frame_s=z + 0.3,
        anterior_in_insert=np.array([-1.0, 0.0, 0.0]), source="synthetic")


def test_knee_model_setting_and_study_key():
    assert MskSettings().knee_model == "force-dependent"
    assert MskSettings().knee_muscle_coupling is False  # experimental, docs/knee_model.md
    assert MskSettings(knee_model="free-body").knee_model == "free-body"
    with pytest.raises(InputError, match="knee_model"):
        MskSettings(knee_model="rigid")
    assert MskConfig().knee_model == "force-dependent"
    assert MskConfig(knee_model="free-body").knee_model == "free-body"
    assert MskConfig(knee_muscle_coupling=True).knee_muscle_coupling is True
    with pytest.raises(ValidationError):
        MskConfig(knee_model="rigid")
    with pytest.raises(ValidationError):
        MskConfig(knee_split="contact")  # the round-2 key is gone, not silently ignored


def test_study_passes_the_knee_model_to_the_stage1_settings(tmp_path):
    from kneetribo.study.config import example_study_path, load_study

    text = example_study_path().read_text()
    old = 'recruitment = "volume-weighted-2"'
    assert old in text
    path = tmp_path / "study.toml"
    path.write_text(text.replace(old, old + '\nknee_model = "free-body"', 1))
    try:
        study = load_study(path)
    except InputError as exc:  # the example's data paths may be missing here
        pytest.skip(f"example study does not load here: {exc}")
    assert study.msk_settings("right").knee_model == "free-body"


def test_contact_variables_are_registered_and_the_npz_round_trips(tmp_path):
    split = _split()
    split.save_npz(tmp_path / "contact.npz")
    back = load_contact_cycle(tmp_path / "contact.npz")
    assert back.status == split.status and back.secondary_names == split.secondary_names
    np.testing.assert_array_equal(back.converged, split.converged)
    np.testing.assert_allclose(back.force_N["medial"], split.force_N["medial"])
    assert back.failed_frames() == split.failed_frames()


def test_stage2_takes_the_contact_loads_from_the_cycle_file(tmp_path):
    path = _cycle_file(tmp_path / "DM_right_cycle1.nc")
    chain = KneeTriboChain(implant=_implant())
    free = chain.compartment_inputs(read_stage1_cycle(path))
    assert free.knee_split == "free-body"
    np.testing.assert_allclose(free.medial.load_N, free.lateral.load_N)  # no moment: even

    split = _split()
    # CoP paths that move (rolling back and forth), so the velocities are not zero
    phase = 2 * np.pi * (split.time_s - split.time_s[0]) / np.ptp(split.time_s)
    moving = {c: np.column_stack([0.004 * np.sin(phase) + k * 0.001, 0 * phase, 0 * phase])
              for k, c in enumerate(("medial", "lateral", "total"))}
    split = dataclasses.replace(
        split, cop_femur_m=moving,
        cop_ap_m={c: -0.01 - 0.002 * np.cos(phase) for c in ("medial", "lateral", "total")})
    step = ContactStep(path, split, step=None)
    add_contact_to_cycle_file(step)
    with xr.open_dataset(path) as ds:
        assert ds.attrs["knee_split"] == "contact"
        assert json.loads(ds.attrs["contact_failed_frames"])[0]["frame"] == 3
        for name in ds.data_vars:
            if name.startswith("contact_"):
                assert name in VARIABLES and ds[name].attrs["units"] == VARIABLES[name].units
        np.testing.assert_allclose(ds["contact_force_normal_medial_N"], 1500.0)
        assert ds["contact_converged"].values[3] == 0
    assert (tmp_path / "DM_right_cycle1.csv").read_text().count("contact_cop_ap_medial_m") == 1

    reaction = read_stage1_cycle(path)
    assert reaction.knee_split == "contact" and not reaction.contact_converged[3]
    inputs = chain.compartment_inputs(reaction)
    assert inputs.knee_split == "contact" and "contact split" in inputs.source
    np.testing.assert_allclose(inputs.medial.load_N, np.hypot(10.0, 1500.0))
    np.testing.assert_allclose(inputs.lateral.load_N, 500.0)
    np.testing.assert_allclose(inputs.knee_force_total_N, np.hypot(10.0, 1500.0) + 500.0)
    # the velocities come from the contact's CoP paths (written by the contact step)
    from kneetribo.msk.knee.contact_paths import contact_velocities

    assert "contact-path velocities" in inputs.source
    assert np.abs(inputs.medial.u_fem_m_per_s).max() > 1e-3
    expected = contact_velocities(split, 6.0)
    for c in ("medial", "lateral"):
        np.testing.assert_allclose(inputs.compartment(c).u_fem_m_per_s, expected[c][0],
                                   atol=1e-12)
        np.testing.assert_allclose(inputs.compartment(c).u_tib_m_per_s, expected[c][1],
                                   atol=1e-12)


def test_summary_lists_the_frames_that_did_not_converge(tmp_path):
    from types import SimpleNamespace

    step = ContactStep(tmp_path / "c_cycle1.nc", _split(),
                       SimpleNamespace(seconds=3.0, hit=False))
    s = contact_summary([step])
    assert "force-dependent knee on DM's implant" in s["knee"]
    c = s["cycles"]["c_cycle1.nc"]
    assert c["frames"] == N and c["converged"] == N - 1
    t3 = pytest.approx(3 * 1.1 / (N - 1))
    assert c["failed"] == [{"frame": 3, "time_s": t3, "reason": "max_iterations"}]


def test_muscle_coupling_variables_and_open_flexion_frames_are_listed(tmp_path):
    split = _split()
    n = len(split.time_s)
    muscles = {
        "muscle_force_N": np.full((n, 2), 300.0), "so_muscle_force_N": np.full((n, 2), 400.0),
        "passive_flexion_moment_Nm": np.full(n, 12.0), "flexion_residual_Nm": np.zeros(n),
        "outer_iterations": np.full(n, 3), "outer_converged": np.ones(n, dtype=bool),
    }
    muscles["outer_converged"][1] = False
    muscles["flexion_residual_Nm"][1] = 2.5
    step = ContactStep(_cycle_file(tmp_path / "DM_right_cycle1.nc"), split, step=None,
                       muscles=muscles)
    reasons = {f["frame"]: f["reason"] for f in step.failed()}
    assert reasons[3].startswith("max_iterations")  # the secondary solve's own reason
    assert "flexion equation open" in reasons[1] and "2.50 N m" in reasons[1]
    out = contact_variables(split, muscles)
    np.testing.assert_allclose(out["contact_muscle_force_change_N"][1], -200.0)
    assert out["contact_flexion_residual_Nm"][2]["units"] == "N m"
    add_contact_to_cycle_file(step)
    with xr.open_dataset(step.cycle_file) as ds:
        assert ds.attrs["knee_muscle_coupling"] == 1
        assert "muscles re-recruited" in ds.attrs["contact_model"]
        np.testing.assert_allclose(ds["contact_passive_flexion_moment_Nm"], 12.0)


def test_a_model_without_the_1dof_knee_is_refused_in_one_line(tmp_path):
    from kneetribo.msk.knee.contact_step import check_implant_knee

    model = tmp_path / "gait2392.osim"
    model.write_text('<OpenSimDocument><Model name="m"><JointSet><objects>'
                     '<CustomJoint name="knee_r"/></objects></JointSet></Model>'
                     '</OpenSimDocument>')
    with pytest.raises(InputError, match="walker_knee_r") as info:
        check_implant_knee(model, MskSettings())
    assert "\n" not in str(info.value) and "--knee free-body" in str(info.value)


def test_contact_force_peaks_in_body_weights():
    from kneetribo.msk.knee.contact_step import contact_force_peaks

    split = _split()
    n = len(split.time_s)
    pc = np.linspace(0.0, 100.0, n)
    two = 1000.0 + 800.0 * np.exp(-0.5 * ((pc - 15) / 5) ** 2) \
        + 700.0 * np.exp(-0.5 * ((pc - 50) / 5) ** 2)
    med = np.column_stack([0 * two, -0.6 * two, 0 * two])
    lat = np.column_stack([0 * two, -0.4 * two, 0 * two])
    split = dataclasses.replace(split, force_N={"medial": med, "lateral": lat,
                                                "total": med + lat})
    out = contact_force_peaks(split, 700.0)
    assert out["peak1"]["clear"] and out["peak2"]["clear"]
    assert out["peak1"]["bw"] == pytest.approx(two.max() / 700.0)
    assert out["peak1"]["medial_share"] == pytest.approx(0.6)
    assert 15 < out["trough"]["percent"] < 50
