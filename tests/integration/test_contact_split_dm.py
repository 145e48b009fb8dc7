"""Contact-based medial/lateral split on DM's implant knee under stage-1 gait loads.

Three frames of DM's treadmill cycle 1 (stage 1 as in docs/msk.md: scaled Rajagopal, static
optimisation, JointReaction of ``walker_knee_r`` on the tibia in the tibia frame; the values
below are copied from ``DM_ngait_tmf_slow1_new_right_cycle1.nc``: the first force peak
(27 %), mid-stance (36 %) and the second peak (54 %)) are placed on DM's knee at their
flexion and the five secondary coordinates solved (``msk.knee.contact_split``). Asserted:

* every frame converges below the equilibrium tolerance (1 N, 0.1 N m, 50 µm / 0.1°);
* the contact carries the applied axial load: the compressive contact force along the tibia
  axis exceeds the applied one by the ligaments' share only (0 ≤ excess ≤ total ligament
  tension; the ligaments pull the tibia onto the femur);
* the sign of the frontal moment: an extra adduction (varus) moment on the tibia raises the
  medial share, an abduction (valgus) one lowers it.
"""

from __future__ import annotations

import numpy as np
import pytest

from kneetribo.cycles import POSE_KEYS, KneeReactionCycle
from kneetribo.msk.knee.contact_split import ReactionFrameMap, solve_contact_cycle
from kneetribo.msk.knee.equilibrium import KneeEquilibrium, TibiaLoad

pytestmark = pytest.mark.slow

#: DM treadmill cycle 1, frames 27 / 36 / 54 of 101: time [s], femur-on-tibia force [N] and
#: moment about the walker knee centre [N m] (tibia frame), knee flexion [rad].
TIME_S = (1.1507902672612735, 1.2939886678226462, 1.5803854689453911)
FORCE_N = ((-926.2, -2798.24, 59.4), (-770.74, -2361.84, 60.74), (-810.26, -2688.08, 79.7))
MOMENT_NM = ((-11.505, 0.822, -18.365), (-3.27, 1.04, -14.438), (8.657, 2.055, -16.019))
FLEXION_RAD = (0.02323, 0.01202, 0.00819)
#: The scaled model's walker_knee_r child-frame origin in tibia_r (JointReaction's point).
JR_POINT_M = (-0.0081704354, -0.003570148, -0.0014995874)


@pytest.fixture(scope="module")
def knee(shared_data, tmp_path_factory):
    pytest.importorskip("opensim", reason="OpenSim 4.6 (pip install opensim) not installed")
    if not (shared_data / "grand-challenge-dm" / "implant" / "tibial_insert_contact.stl").is_file():
        pytest.skip("grand-challenge-dm/implant meshes not found")
    return KneeEquilibrium.from_dm(shared_data, tmp_path_factory.mktemp("dm_contact_split"))


@pytest.fixture(scope="module")
def frames(knee):
    zero = np.zeros(3)
    pose = {k: zero for k in POSE_KEYS}
    pose["flexion_angle_rad"] = np.array(FLEXION_RAD)
    reaction = KneeReactionCycle(time_s=np.array(TIME_S), force_N=np.array(FORCE_N),
                                 moment_Nm=np.array(MOMENT_NM), side="right",
                                 body_mass_kg=70.0, pose=pose, source="DM tmf c01 (3 frames)")
    out = solve_contact_cycle(knee, reaction, frame_map=ReactionFrameMap(point_m=JR_POINT_M))
    for row in out.table():
        print({k: (round(v, 3) if isinstance(v, float) else v) for k, v in row.items()})
    return out


def test_frames_converge_below_the_tolerance(knee, frames):
    s = knee.settings
    assert frames.failed_frames() == []
    assert np.all(frames.force_residual_N <= s.force_tolerance_N)
    assert np.all(frames.moment_residual_Nm <= s.moment_tolerance_Nm)


def test_contact_carries_the_axial_load_plus_the_ligament_share(knee, frames):
    r_it = knee.frame_rotation(knee.contact.target_frame, "/bodyset/tibia_r")
    on_tibia = frames.force_N["medial"] + frames.force_N["lateral"]
    contact_axial = -(on_tibia @ r_it.T)[:, 1]  # compressive, along the tibia axis
    applied_axial = frames.applied_force_N[:, 1]
    excess = contact_axial - applied_axial
    assert np.all(applied_axial > 2000.0)
    assert np.all(excess >= -knee.settings.force_tolerance_N)
    assert np.all(excess <= frames.ligament_force_total_N)
    # the two compartments together are the whole contact
    total = frames.force_N["total"]
    assert np.allclose(frames.force_N["medial"] + frames.force_N["lateral"], total, atol=1e-6)


def test_varus_moment_raises_the_medial_share(knee, frames):
    i = 1  # mid-stance: both compartments loaded
    q = frames.secondary[i]
    base = TibiaLoad(force_N=tuple(frames.applied_force_N[i]), point_m=JR_POINT_M,
                     moment_Nm=tuple(frames.applied_moment_Nm[i]))
    shares = {}
    for extra in (-10.0, 0.0, 10.0):  # N m about +x of the tibia: + = adduction (varus)
        m = np.array(base.moment_Nm) + (extra, 0.0, 0.0)
        res = knee.solve({"knee_flex_r": FLEXION_RAD[i]}, initial=q,
                         load=TibiaLoad(force_N=base.force_N, point_m=base.point_m,
                                        moment_Nm=tuple(m)))
        assert res.report.converged, res.report.summary()
        f = res.contact_force_N
        shares[extra] = f["medial"] / (f["medial"] + f["lateral"])
    print(shares)
    assert shares[-10.0] < shares[0.0] < shares[10.0]
    assert shares[0.0] == pytest.approx(frames.medial_share[i], abs=0.01)
