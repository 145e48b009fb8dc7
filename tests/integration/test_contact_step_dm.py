"""``kneetribo msk --knee force-dependent`` on ONE DM treadmill cycle, then stages 2 and 3.

Stage 1 of DM's ``tmf_slow1`` trial with ``--max-cycles 1`` (≈ 100 s on 2 shared cores: IK,
SO, JR ≈ 60 s, the contact step ≈ 40 s for the 101 frames); ``KNEETRIBO_TEST_MSK_CACHE``
may name a step cache to copy from (its entries are reused only if written by this code).
Asserted: every frame of the contact split converged or is listed in the summary; the
medial share of the contact force at the first peak of the reaction exceeds 0.55; stage 3
with the example study's chain gives a lateral/medial solid-friction impulse below 0.9 on
the contact loads (the free-body split gives ≈ 1.0). The numbers are printed (``-s``).
"""

from __future__ import annotations

import json
import os
import shutil

import numpy as np
import pytest
from click.testing import CliRunner

from kneetribo.cli.main import cli

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def stage1(shared_data, tmp_path_factory):
    pytest.importorskip("opensim", reason="OpenSim 4.6 (pip install opensim) not installed")
    if not (shared_data / "grand-challenge-dm" / "implant" / "tibial_insert_contact.stl").is_file():
        pytest.skip("grand-challenge-dm/implant meshes not found")
    out = tmp_path_factory.mktemp("dm_contact_step")
    cache = out / "cache"
    given = os.environ.get("KNEETRIBO_TEST_MSK_CACHE")
    if given:
        shutil.copytree(given, cache, symlinks=True)
    m = shared_data / "grand-challenge-dm" / "motion"
    run = CliRunner().invoke(cli, [
        "msk", str(m / "DM_ngait_tmf_slow1_new.trc"),
        "--external-loads", str(m / "DM_ngait_tmf_slow1_external_loads.xml"),
        "--grf", str(m / "DM_ngait_tmf_slow1_grf_filt.sto"),
        "--mass", "70", "--side", "right", "--max-cycles", "1",
        "--knee", "force-dependent", "--out", str(out / "out"), "--cache", str(cache),
    ])
    print(run.output)
    assert run.exit_code == 0, run.output
    summary = json.loads(
        (out / "out" / "DM_ngait_tmf_slow1_new_right_summary.json").read_text())
    return out / "out", summary


def test_every_frame_converged_or_is_listed(stage1):
    import xarray as xr

    out, summary = stage1
    assert summary["knee_split"] == "contact"
    assert "force-dependent knee on DM's implant" in summary["contact_split"]["knee"]
    (name, cycle), = summary["contact_split"]["cycles"].items()
    with xr.open_dataset(out / name) as ds:
        converged = ds["contact_converged"].values > 0.5
        assert ds.attrs["knee_split"] == "contact"
        listed = json.loads(ds.attrs["contact_failed_frames"])
    assert cycle["frames"] == 101 == len(converged)
    assert sorted(f["frame"] for f in cycle["failed"]) == list(np.flatnonzero(~converged))
    assert [f["frame"] for f in listed] == [f["frame"] for f in cycle["failed"]]
    print(f"contact step: {cycle['converged']}/101 converged in {cycle['seconds']:.1f} s")


def test_medial_share_and_stage3_friction_ratio(stage1):
    import xarray as xr

    from kneetribo.cycles import KneeReactionCycle
    from kneetribo.io.cycle_files import read_stage1_cycle
    from kneetribo.study.config import example_study_path, load_study

    out, summary = stage1
    path = out / next(iter(summary["contact_split"]["cycles"]))
    with xr.open_dataset(path) as ds:
        total = ds["knee_force_total"].values
        share = ds["contact_medial_share"].values
    first = np.argmax(np.where(ds["percent"].values <= 35, total, -np.inf))
    print(f"first peak at {first} %: |JR| {total[first]:.0f} N, contact medial share "
          f"{share[first]:.3f}")
    assert share[first] > 0.55

    chain = load_study(example_study_path()).chain("right")
    contact = read_stage1_cycle(path)
    assert contact.knee_split == "contact"
    free = KneeReactionCycle(**{**contact.__dict__, "contact_force_N": None,
                                "contact_converged": None})
    ratios = {}
    for label, reaction in (("free-body", free), ("contact", contact)):
        run = chain.run_cycle(reaction)
        assert run.inputs.knee_split == label
        imp = {c: run.tribo[c].solid_friction_impulse_N_s for c in ("medial", "lateral")}
        pmax = {c: float(np.nanmax(run.tribo[c].solution.summary.max_total_pressure_Pa))
                for c in ("medial", "lateral")}
        ratios[label] = (imp["lateral"] / imp["medial"], pmax["lateral"] / pmax["medial"])
        print(f"{label}: friction impulse med/lat {imp['medial']:.1f}/{imp['lateral']:.1f} N s "
              f"(lat/med {ratios[label][0]:.3f}), max pressure med/lat "
              f"{1e-6 * pmax['medial']:.2f}/{1e-6 * pmax['lateral']:.2f} MPa "
              f"(lat/med {ratios[label][1]:.3f})")
    assert ratios["contact"][0] < 0.9
    assert ratios["free-body"][0] > ratios["contact"][0]


def test_muscle_coupled_frames_close_the_flexion_equation(stage1, shared_data, tmp_path):
    """The experimental muscle coupling on two stance frames of the same cycle: the knee's
    flexion equation closes, the hip and ankle equations are kept, and the muscles change."""
    from kneetribo.io.cycle_files import read_stage1_cycle
    from kneetribo.msk.knee.contact_split import ReactionFrameMap
    from kneetribo.msk.knee.equilibrium import KneeEquilibrium
    from kneetribo.msk.knee.force_dependent_knee import MuscleCycle, solve_force_dependent_cycle
    from kneetribo.msk.knee.muscle_levers import MuscleLeverEvaluator

    out, summary = stage1
    cache = out.parent / "cache"
    model = next(cache.glob("scale-*/subject.osim"))
    so = next(p for p in cache.glob("so-*") if (p / "so_StaticOptimization_force.sto").is_file())
    cycle = next(iter(summary["contact_split"]["cycles"]))
    reaction = read_stage1_cycle(out / cycle)
    levers = MuscleLeverEvaluator(model, next(cache.glob("ik-*/ik.mot")))
    muscles = MuscleCycle.from_static_optimization(
        so / "so_StaticOptimization_force.sto", so / "so_StaticOptimization_activation.sto",
        levers.muscles, reaction.time_s)
    knee = KneeEquilibrium.from_dm(shared_data, tmp_path / "model")
    fdk = solve_force_dependent_cycle(knee, reaction, levers, muscles,
                                      frame_map=ReactionFrameMap.from_scaled_model(model),
                                      frames=[25, 45])
    assert fdk.converged.all(), fdk.failed_frames()
    assert np.all(np.abs(fdk.flexion_residual_Nm) <= 0.5)
    k = levers.coordinates.index("knee_angle_r")
    for j, i in enumerate([25, 45]):
        lev = levers.evaluate(float(reaction.time_s[i]))
        d = fdk.muscle_force_N[j] - fdk.so_muscle_force_N[j]
        others = np.delete(lev.moment_arms_m, k, axis=0) @ d
        np.testing.assert_allclose(others, 0.0, atol=0.05)  # hip, ankle, ... [N m]
        assert np.abs(d).max() > 10.0  # the implant's flexion moment changes the muscles
    print("coupled frames 25/45: passive flexion moment", fdk.passive_flexion_moment_Nm,
          "N m; total contact", [float(fdk.contact.force_magnitude_N(c)[0])
                                 for c in ("medial", "lateral")])
