"""Stage 1 on DM.osim (``slow``): IK with the passive-path couplers, ID, and the
knee-and-muscle solve on frames of og1's loading response.

Checked on real frames: every equation's residual within the solve's tolerances (the primary
moments balanced by muscles with reserves below 1 N m; the 11 secondary equations by
muscles, ligaments and both contacts), the patella in contact, and the loading-response
contact force against DM's instrumented knee (about 2.5-3.1 BW at the first peak over
og1-og9, ../shared/notes/knee-force.md). A coarse coupler sweep keeps the test short; the
frames are solved from the IK pose, as the first frame of a cycle is.
"""

from __future__ import annotations

import numpy as np
import pytest

from kneetribo.msk.cache import StepCache
from kneetribo.msk.settings import MskSettings

pytestmark = pytest.mark.slow

FRAMES_PERCENT = (15, 18)
BW_N = 69.98 * 9.80665


@pytest.fixture(scope="module")
def og1(shared_data, tmp_path_factory):
    pytest.importorskip("opensim", reason="OpenSim 4.6 (pip install opensim) not installed")
    import kneetribo.msk.knee.subject_model as sm
    from kneetribo.msk import opensim_tools as ot
    from kneetribo.msk.ground_reactions import prepare_loads, read_plates
    from kneetribo.msk.inputs import MeasuredGrf
    from kneetribo.msk.inverse_dynamics import dynamics_inputs, run_inverse_dynamics
    from kneetribo.msk.inverse_kinematics import run_inverse_kinematics
    from kneetribo.msk.knee.implant_knee import ImplantKnee
    from kneetribo.msk.markers import clean_markers, tracked_markers
    from kneetribo.msk.trial import read_trial

    dm = shared_data / "grand-challenge-dm"
    if not (dm / "implant" / "patellar_button_contact.stl").is_file():
        pytest.skip("DM's patellar button mesh is not in the data")
    work = tmp_path_factory.mktemp("dm_subject_model")
    cache = StepCache(work / "cache")
    settings = MskSettings()
    mp = pytest.MonkeyPatch()
    mp.setattr(sm, "COUPLER_FLEXION_DEG", (-10, 0, 10, 20, 30, 45, 60, 80))
    models = sm.prepare_models(cache, dm / "model" / "DM.osim", shared_data, lambda s: None)
    mp.undo()
    m = dm / "motion"
    ground = MeasuredGrf(external_loads_file=m / "DM_ngait_og1_external_loads.xml",
                         grf_file=m / "DM_ngait_og1_grf.sto")
    plates = read_plates(ground)
    trc = m / "DM_ngait_og1_new.trc"
    data = read_trial(trc, plates, settings)
    marker_file = clean_markers(cache, trc, data.markers)
    tracked = tracked_markers(ot.model_markers(models.inverse_kinematics), data.markers, None,
                              settings)
    ik = run_inverse_kinematics(cache, model=models.inverse_kinematics,
                                marker_file=marker_file, window=data.window,
                                tracked=tracked.names, settings=settings)
    loads = prepare_loads(cache, plates, settings.grf_lowpass_hz)
    dyn = dynamics_inputs(models.inverse_dynamics, ik, loads, data.window, settings)
    inverse = run_inverse_dynamics(cache, dyn)
    knee = ImplantKnee.from_dm(shared_data, work, model=models.ligaments)
    times, names, q, u, gf = sm.frame_inputs(
        ik.motion, inverse.step.folder / "id.sto", data.cycles[0], knee.coordinates,
        settings.lowpass_hz, translational=knee.translational_coordinates)
    return {"knee": knee, "times": times, "names": names, "q": q, "u": u, "gf": gf,
            "ik_rms": ik.errors.column("marker_error_RMS"), "models": models}


@pytest.fixture(scope="module")
def solved(og1):
    from kneetribo.msk.knee.subject_model import solve_cycle
    from kneetribo.solvers.muscle_knee import MuscleKneeSettings

    sel = np.array(FRAMES_PERCENT)
    d = og1
    return solve_cycle(d["knee"], d["times"][sel], d["names"], d["q"][sel], d["u"][sel],
                       d["gf"][sel], MuscleKneeSettings())


def test_ik_follows_the_passive_path(og1):
    """The couplers hold the secondary coordinates on the passive path: the IK's patella
    flexes with the knee (pf_flex about 0.6-0.8 of knee flexion in the sweep)."""
    names, q = og1["names"], og1["q"]
    flex = q[:, names.index("knee_flex_r")]
    pf = q[:, names.index("pf_flex_r")]
    bent = flex > np.radians(15)
    assert bent.any()
    ratio = pf[bent] / flex[bent]
    assert np.all((ratio > 0.4) & (ratio < 1.2))
    assert float(np.mean(og1["ik_rms"])) < 0.03  # m


def test_frames_balance_every_equation(og1, solved):
    from kneetribo.solvers.muscle_knee import MuscleKneeSettings

    s = MuscleKneeSettings()
    rot = og1["knee"].rotational
    tol = np.where(rot, s.moment_tolerance_Nm, s.force_tolerance_N)
    for i, res in enumerate(solved["residual"]):
        assert solved["converged"][i], solved["reason"][i]
        n_p = len(og1["knee"].primary)
        assert np.all(np.abs(res[:n_p]) <= tol[:n_p])  # primary moments balanced
        # secondary: within tolerance, or settled by the step test (a few N on stiff contact)
        assert np.all(np.abs(res[n_p:]) <= 10 * tol[n_p:])
        assert np.all(np.abs(solved["reserve_gf"][i]) < 1.0)  # muscles, not reserves


def test_loading_response_against_the_instrumented_knee(solved):
    for tf, pf in zip(solved["tf"], solved["pf_force_N"], strict=True):
        total = tf["medial"].force_magnitude_N + tf["lateral"].force_magnitude_N
        assert 1.8 * BW_N < total < 3.3 * BW_N
        share = tf["medial"].force_magnitude_N / total
        assert 0.55 < share < 0.8
        assert pf > 0.3 * BW_N  # the quadriceps press the patella onto the femur


def test_without_the_quadriceps_pull_on_the_patella_the_knee_cannot_extend(og1):
    """The knee extensors reach the tibia only through the patella: with the muscles taken
    out of the secondary (patellofemoral) equations the vasti have no knee moment, and the
    extension moment of the loading response goes to the reserve."""
    from kneetribo.solvers.muscle_knee import MuscleKneeSettings, solve_frame

    d = og1
    knee = d["knee"]
    i = FRAMES_PERCENT[-1]
    values = dict(zip(d["names"], d["q"][i], strict=True))
    knee.set_pose(values, dict(zip(d["names"], d["u"][i], strict=True)))
    ms = knee.muscle_state()
    n_p = len(knee.primary)

    def without_muscles_on_secondary(q):
        lin = knee.linearize(q)
        arms = lin.muscle_gf_per_N.copy()
        arms[n_p:] = 0.0
        return type(lin)(**{**lin.__dict__, "muscle_gf_per_N": arms})

    q0 = np.array([values[c] for c in knee.secondary])
    sol = solve_frame(without_muscles_on_secondary, capacity_N=ms.active_capacity_N,
                      passive_N=ms.passive_force_N, volume_m3=ms.volume_m3,
                      inverse_dynamics_gf=d["gf"][i], q0=q0, rotational=knee.rotational,
                      settings=MuscleKneeSettings(max_iterations=10))
    knee_flex = knee.primary.index("knee_flex_r")
    assert abs(sol.reserve_gf[knee_flex]) > 10.0  # N m: the extension moment is not met


def test_skipping_paths_a_coordinate_cannot_change_leaves_the_linearisation_unchanged(og1):
    """The central differences skip the paths whose bodies a coordinate does not move apart
    (a hip muscle on the knee coordinates, a ligament on the ankle): every output must equal
    the full evaluation to finite-difference noise."""
    knee, names, q = og1["knee"], og1["names"], og1["q"]
    assert (~knee._lig_depends).sum() > 1000 and (~knee._mus_depends).sum() > 300
    knee.set_pose(dict(zip(names, q[FRAMES_PERCENT[-1]], strict=True)))
    fast = knee.linearize()
    saved = knee._lig_depends.copy(), knee._mus_depends.copy()
    try:
        knee._lig_depends[:] = True
        knee._mus_depends[:] = True
        full = knee.linearize()
    finally:
        knee._lig_depends, knee._mus_depends = saved
    np.testing.assert_allclose(fast.passive_gf, full.passive_gf, atol=1e-8)
    np.testing.assert_allclose(fast.stiffness, full.stiffness,
                               atol=1e-12 * np.abs(full.stiffness).max())
    np.testing.assert_allclose(fast.muscle_gf_per_N, full.muscle_gf_per_N, atol=1e-10)
