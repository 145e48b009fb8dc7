"""Surface velocities from the CoP paths of a contact cycle (``msk.knee.contact_paths``; synthetic
rolling and spinning, no OpenSim)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from kneetribo.msk.knee.contact_paths import contact_velocities
from kneetribo.msk.knee.contact_split import ContactSplitCycle


def _synthetic_cycle(theta, x_c, radius, n_per_cycle):
    """A femoral circle (radius ``radius``, centre at height ``radius`` above the insert's
    plane y = 0, flexion ``theta`` about the insert's z) whose centre is at ``x_c``; the CoP
    is the lowest point of the circle. Anterior = insert +x."""
    n = len(theta)
    t = np.linspace(0.0, 1.0, n)
    cop_i = np.column_stack([x_c, np.zeros(n), np.zeros(n)])
    rot = Rotation.from_euler("z", theta[:, None]).as_matrix()  # femur in insert
    c = np.column_stack([x_c, np.full(n, radius), np.zeros(n)])
    r_if = np.transpose(rot, (0, 2, 1))  # insert in femur
    p_if = -np.einsum("nij,nj->ni", r_if, c)
    cop_f = np.einsum("nij,nj->ni", r_if, cop_i) + p_if
    z = np.zeros(n)
    z3 = np.zeros((n, 3))
    both = {"medial": cop_i, "lateral": cop_i, "total": cop_i}
    return ContactSplitCycle(
        time_s=t, flexion_rad=theta, frames=np.arange(n), reaction_force_N=z3,
        reaction_moment_Nm=z3, applied_force_N=z3, applied_moment_Nm=z3,
        force_N={"medial": z3, "lateral": z3, "total": z3}, cop_insert_m=both,
        cop_femur_m={"medial": cop_f, "lateral": cop_f, "total": cop_f},
        cop_ap_m={k: v[:, 0] for k, v in both.items()},
        cop_ml_m={k: v[:, 2] for k, v in both.items()},
        contact_area_m2={"medial": z, "lateral": z}, peak_pressure_Pa={"medial": z,
                                                                        "lateral": z},
        secondary_names=("a",), secondary=z[:, None], implant_rotation=r_if,
        implant_translation_m=p_if, ligament_force_total_N=z, force_residual_N=z,
        moment_residual_Nm=z, converged=np.ones(n, bool), status=("converged",) * n,
        iterations=np.zeros(n, int), time_per_frame_s=z,
        anterior_in_insert=np.array([1.0, 0.0, 0.0]))


@pytest.mark.parametrize("motion", ["rolling", "spinning"])
def test_cop_path_velocities_rolling_and_spinning(motion):
    n = 401
    t = np.linspace(0.0, 1.0, n)
    theta = 0.3 * np.sin(2 * np.pi * t)
    theta_dot = 0.3 * 2 * np.pi * np.cos(2 * np.pi * t)
    radius = 0.04
    x_c = -radius * theta if motion == "rolling" else np.zeros(n)
    vel = contact_velocities(_synthetic_cycle(theta, x_c, radius, n), cutoff_hz=None)
    u_fem, u_tib = vel["medial"]
    inner = slice(5, -5)
    # femoral surface relative to the contact point: omega R in both cases
    assert np.allclose(u_fem[inner], radius * theta_dot[inner], atol=2e-4)
    expected_tib = radius * theta_dot if motion == "rolling" else np.zeros(n)
    assert np.allclose(u_tib[inner], expected_tib[inner], atol=2e-4)


def test_bridge_gaps_interpolates_inside_and_over_the_cycle_end():
    from kneetribo.msk.knee.contact_paths import bridge_gaps

    t = np.linspace(0.0, 1.0, 11)
    x = 2.0 * t
    x[[4, 5]] = np.nan  # inside: the straight line back
    np.testing.assert_allclose(bridge_gaps(t, x), 2.0 * t)
    y = np.column_stack([t, -t])
    y[[9, 10, 0]] = np.nan  # over the end: from frame 8 (0.8) to frame 1 (0.1) one period on
    out = bridge_gaps(t, y)
    np.testing.assert_allclose(out[[9, 10, 0], 0], [0.8 - 0.7 / 3, 0.8 - 1.4 / 3, 0.8 - 1.4 / 3])
    assert np.all(np.isfinite(out)) and bridge_gaps(t, np.full(11, np.nan)).shape == (11,)


def test_a_lifted_off_frame_leaves_the_velocities_finite_and_rolling_elsewhere():
    """A compartment without contact in one frame (CoP NaN): the other frames' velocities are
    those of the full path (without bridging, the filter made the whole cycle NaN)."""
    n = 401
    t = np.linspace(0.0, 1.0, n)
    theta = 0.3 * np.sin(2 * np.pi * t)
    radius = 0.04
    full = _synthetic_cycle(theta, -radius * theta, radius, n)
    gap = _synthetic_cycle(theta, -radius * theta, radius, n)
    gap.cop_ap_m["lateral"] = gap.cop_ap_m["lateral"].copy()
    gap.cop_ap_m["lateral"][200] = np.nan
    gap.cop_femur_m["lateral"] = gap.cop_femur_m["lateral"].copy()
    gap.cop_femur_m["lateral"][200] = np.nan
    a = contact_velocities(full, cutoff_hz=6.0)["lateral"]
    b = contact_velocities(gap, cutoff_hz=6.0)["lateral"]
    assert all(np.all(np.isfinite(v)) for v in b)
    np.testing.assert_allclose(b[1], a[1], atol=1e-3)
    np.testing.assert_allclose(b[0], a[0], atol=1e-3)


def test_the_reaction_with_its_contact_split_goes_through_stage_2_of_the_chain():
    """Stage 2 (the chain) takes each compartment's load as |F| of its contact force (floored)
    and the CoP-path velocities; a result missing frames is refused."""
    from kneetribo.chain import KneeTriboChain
    from kneetribo.cycles import POSE_KEYS, KneeReactionCycle
    from kneetribo.errors import InputError
    from kneetribo.msk.knee.contact_paths import reaction_with_contact
    from kneetribo.stages.implant import ImplantGeometry

    n = 101
    t = np.linspace(0.0, 1.0, n)
    theta = 0.3 * np.sin(2 * np.pi * t)
    split = _synthetic_cycle(theta, -0.04 * theta, 0.04, n)
    medial = np.column_stack([np.zeros(n), 900.0 + 400.0 * np.sin(np.pi * t), np.zeros(n)])
    lateral = np.column_stack([10.0 * np.ones(n), 5.0 * np.ones(n), np.zeros(n)])  # 11 N
    split.force_N.update({"medial": medial, "lateral": lateral})
    zero = np.zeros(n)
    reaction = KneeReactionCycle(time_s=t, force_N=np.zeros((n, 3)), moment_Nm=np.zeros((n, 3)),
                                 side="right", body_mass_kg=70.0,
                                 pose={k: zero for k in POSE_KEYS}, source="synthetic")
    chain = KneeTriboChain(ImplantGeometry.paper_marian2023())
    inputs = chain.compartment_inputs(reaction_with_contact(reaction, split, cutoff_hz=None))
    np.testing.assert_allclose(inputs.medial.load_N, np.linalg.norm(medial, axis=1))
    np.testing.assert_allclose(inputs.lateral.load_N,
                               np.maximum(np.linalg.norm(lateral, axis=1), chain.minimum_load_N))
    u_fem, u_tib = contact_velocities(split, cutoff_hz=None)["medial"]
    np.testing.assert_allclose(inputs.medial.u_tib_m_per_s, u_tib)
    assert inputs.lift_off_fraction == {"medial": 0.0, "lateral": 1.0}  # under the floor
    assert inputs.knee_split == "contact"
    short = _synthetic_cycle(theta[:50], -0.04 * theta[:50], 0.04, 50)
    with pytest.raises(InputError, match="every frame"):
        reaction_with_contact(reaction, short)
