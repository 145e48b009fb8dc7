"""GRF prediction numerics on synthetic motion with a known answer (no OpenSim)."""

from __future__ import annotations

import numpy as np
import pytest

from kneetribo.errors import InputError
from kneetribo.io.external_loads import read_external_loads
from kneetribo.io.sto import read_sto
from kneetribo.msk.grf.contact_points import contact_points_from_markers
from kneetribo.msk.grf.output import write_prediction
from kneetribo.msk.grf.predict import predict_from_kinematics
from kneetribo.msk.grf.settings import ContactPoint, GrfSettings
from kneetribo.msk.grf.wrench import (
    contact_strength,
    distribute_wrench,
    foot_wrench,
    required_wrench,
)

G = 9.80665
MASS = 70.0
BW = MASS * G
UP = np.array([0.0, 1.0, 0.0])


def _foot(x0: float, z0: float, foot: str, y: float = 0.0) -> tuple[list, np.ndarray]:
    """Four contact points of a 20 cm × 8 cm foot with its heel at (x0, z0)."""
    local = np.array([[0.0, 0.0, -0.04], [0.0, 0.0, 0.04], [0.2, 0.0, -0.04], [0.2, 0.0, 0.04]])
    points = [ContactPoint(f"p{i}_{foot}", f"calcn_{foot}", local[i], foot) for i in range(4)]
    return points, local + np.array([x0, y, z0])


def _standing(n=60, rate=100.0, left_y=0.0, com_x=0.1, com_z=0.0, accel_x=0.0, com_y=1.0):
    """A rigid body over two feet: still (or accelerating along x), feet fixed."""
    t = np.arange(n) / rate
    right_pts, right_pos = _foot(0.0, 0.1, "r")
    left_pts, left_pos = _foot(0.0, -0.1, "l", y=left_y)
    points = right_pts + left_pts
    pos = np.concatenate([right_pos, left_pos])
    positions = np.broadcast_to(pos, (n, len(points), 3)).copy()
    com = np.column_stack([com_x + 0.5 * accel_x * t**2, np.full(n, com_y), np.full(n, com_z)])
    linear = MASS * np.column_stack([accel_x * t, np.zeros(n), np.zeros(n)])
    # A point mass has angular momentum r × p about the origin.
    angular = np.cross(com, linear)
    return t, points, positions, com, linear, angular


def _predict(t, points, positions, com, linear, angular, **settings):
    return predict_from_kinematics(
        t,
        mass_kg=MASS,
        com_m=com,
        linear_momentum=linear,
        angular_momentum=angular,
        point_positions_m=positions,
        points=points,
        settings=GrfSettings(floor_height_m=0.0, **settings),
    )


def test_standing_still_weight_split_between_the_feet():
    t, points, positions, com, linear, angular = _standing(com_x=0.1, com_z=0.0)
    pred = _predict(t, points, positions, com, linear, angular)
    k = 30
    total = pred.force_n["r"][k] + pred.force_n["l"][k]
    assert total == pytest.approx([0.0, BW, 0.0], abs=1e-3 * BW)
    # Mass centre midway between the feet: each carries half the weight.
    assert pred.force_n["r"][k][1] == pytest.approx(0.5 * BW, rel=0.01)
    assert pred.force_n["l"][k][1] == pytest.approx(0.5 * BW, rel=0.01)
    # Each foot's centre of pressure lies under the mass centre's x, on the floor.
    for foot in "rl":
        assert pred.cop_m[foot][k][0] == pytest.approx(0.1, abs=2e-3)
        assert pred.cop_m[foot][k][1] == pytest.approx(0.0, abs=1e-9)
    assert np.linalg.norm(pred.residual_force_n[k]) < 1e-3 * BW


def test_standing_off_centre_shifts_load_to_the_nearer_foot():
    # Mass centre 5 cm towards the right foot (feet centred at z = ±0.1, 8 cm wide): the
    # moment balance puts the total centre of pressure under it. With point feet the split
    # would be 75/25; the feet's width leaves some freedom, but the right foot must carry
    # at least (0.05 + 0.06)/(0.14 + 0.06) = 55 % and at most 100 %.
    t, points, positions, com, linear, angular = _standing(com_z=0.05)
    pred = _predict(t, points, positions, com, linear, angular)
    k = 30
    right, left = pred.force_n["r"][k][1], pred.force_n["l"][k][1]
    assert right + left == pytest.approx(BW, rel=1e-3)
    assert 0.6 * BW < right < 0.8 * BW
    cop_z = (right * pred.cop_m["r"][k][2] + left * pred.cop_m["l"][k][2]) / (right + left)
    assert cop_z == pytest.approx(0.05, abs=1e-3)


def test_single_support_all_load_on_the_stance_foot():
    # Left foot lifted 10 cm: no strength; the mass centre over the right foot.
    t, points, positions, com, linear, angular = _standing(left_y=0.10, com_z=0.1)
    pred = _predict(t, points, positions, com, linear, angular)
    assert pred.force_n["r"][30] == pytest.approx([0.0, BW, 0.0], abs=2e-3 * BW)
    assert np.allclose(pred.force_n["l"], 0.0)
    assert np.all(pred.strength[:, 4:] == 0.0)


def test_horizontal_acceleration_gives_m_a_within_the_friction_cone():
    # A low box (mass centre 5 cm up) pushed forwards at 2 m/s²: it needs a shear of m·a
    # (0.2 BW, inside μ = 0.5) and a centre of pressure only a·h/g = 1 cm ahead of the
    # mass centre, which stays over the feet for the 0.3 s simulated.
    a = 2.0
    t, points, positions, com, linear, angular = _standing(n=30, com_x=0.05, accel_x=a, com_y=0.05)
    pred = _predict(t, points, positions, com, linear, angular)
    total = pred.force_n["r"] + pred.force_n["l"]
    inner = slice(3, -3)  # away from the spline ends
    assert total[inner, 0] == pytest.approx(MASS * a, rel=0.01)
    assert total[inner, 1] == pytest.approx(BW, rel=0.01)
    assert np.abs(total[inner, 2]).max() < 1e-3 * BW


def test_friction_cone_is_respected_when_the_demand_exceeds_it():
    # 8 m/s² forwards needs 0.82 BW of shear; μ = 0.3 allows only 0.3 per unit normal
    # force (pyramid): every point stays in its cone and the balance is left unmet.
    t, points, positions, com, linear, angular = _standing(
        n=30, com_x=0.05, accel_x=8.0, com_y=0.05
    )
    pred = _predict(t, points, positions, com, linear, angular, friction_coefficient=0.3)
    for foot in "rl":
        f = pred.force_n[foot][3:-3]
        shear = np.abs(f[:, 0]) + np.abs(f[:, 2])
        assert np.all(shear <= 0.3 * f[:, 1] + 1e-6)
        assert np.all(f[:, 1] > 0.1 * BW)
    total = pred.force_n["r"][15] + pred.force_n["l"][15]
    assert total[0] < MASS * 8.0 - 0.2 * BW
    assert pred.residual_force_n[15][0] > 0.2 * BW


def test_distribute_wrench_unilateral_and_in_cone_per_point():
    rng = np.random.default_rng(3)
    points = rng.uniform(-0.1, 0.1, size=(6, 3))
    points[:, 1] = 0.0
    forces, residual = distribute_wrench(
        points,
        np.ones(6),
        np.array([0.3 * BW, BW, -0.1 * BW]),
        np.zeros(3),
        normal=UP,
        friction_coefficient=0.5,
        body_weight_n=BW,
    )
    assert np.all(forces[:, 1] >= -1e-9)
    assert np.all(np.abs(forces[:, 0]) + np.abs(forces[:, 2]) <= 0.5 * forces[:, 1] + 1e-6)
    # Shear 0.32 BW of 1 BW: inside the pyramid, so the force balance is met.
    assert np.linalg.norm(residual[:3]) < 1e-3 * BW


def test_foot_wrench_cop_and_free_torque():
    # Two equal vertical forces at x = 0 and 0.2 plus opposite shears at z = ±0.05:
    # CoP at x = 0.1 and a free torque about y of 2 · 0.05 · 10 N.
    points = np.array([[0.0, 0.0, 0.05], [0.2, 0.0, -0.05]])
    forces = np.array([[10.0, 100.0, 0.0], [-10.0, 100.0, 0.0]])
    force, cop, torque = foot_wrench(points, forces, normal=UP, floor_height_m=0.0)
    assert force == pytest.approx([0.0, 200.0, 0.0])
    assert cop == pytest.approx([0.1, 0.0, 0.0], abs=1e-12)
    # r × f: (0,0,0.05)×(10,100,0) has y = 0.05·10 = 0.5; (0.2,0,−0.05)×(−10,100,0) has
    # y = −0.05·(−10)... = 0.5: total 1.0 N·m about +y.
    assert torque == pytest.approx([0.0, 1.0, 0.0], abs=1e-12)


def test_contact_strength_ramps():
    s = GrfSettings(
        height_full_m=0.01, height_zero_m=0.05, speed_full_m_s=0.4, speed_zero_m_s=1.4
    )
    h = np.array([-0.01, 0.0, 0.01, 0.03, 0.05, 0.2])
    assert contact_strength(h, np.zeros(6), s) == pytest.approx([1, 1, 1, 0.5, 0, 0])
    v = np.array([0.0, 0.4, 0.9, 1.4, 3.0])
    assert contact_strength(np.zeros(5), v, s) == pytest.approx([1, 1, 0.5, 0, 0])


def test_required_wrench_free_fall_and_standing():
    t = np.linspace(0, 1, 101)
    com = np.column_stack([np.zeros_like(t), 1.0 - 0.5 * G * t**2, np.zeros_like(t)])
    linear = MASS * np.column_stack([np.zeros_like(t), -G * t, np.zeros_like(t)])
    force, moment = required_wrench(t, com, linear, np.cross(com, linear), MASS)
    assert np.abs(force).max() < 1e-6 * BW and np.abs(moment).max() < 1e-6 * BW
    still = np.tile([0.2, 1.0, 0.0], (t.size, 1))
    force, moment = required_wrench(t, still, np.zeros_like(still), np.zeros_like(still), MASS)
    assert force[50] == pytest.approx([0, BW, 0])
    # The ground must hold the weight's moment about the origin: −r × (m g).
    assert moment[50] == pytest.approx([0, 0, 0.2 * BW])


def test_bad_input_errors():
    t, points, positions, com, linear, angular = _standing()
    with pytest.raises(InputError, match="mass"):
        predict_from_kinematics(
            t,
            mass_kg=0.0,
            com_m=com,
            linear_momentum=linear,
            angular_momentum=angular,
            point_positions_m=positions,
            points=points,
        )
    with pytest.raises(InputError, match="mass"):
        predict_from_kinematics(
            t,
            mass_kg=-70.0,
            com_m=com,
            linear_momentum=linear,
            angular_momentum=angular,
            point_positions_m=positions,
            points=points,
        )
    # Feet always 30 cm above a given floor: no ground contact.
    with pytest.raises(InputError, match="no ground contact"):
        _predict(t, points, positions + [0.0, 0.3, 0.0], com, linear, angular)
    # Floor fitted from the data but every point moving fast (2 m/s): no stance.
    moving = positions + 2.0 * t[:, None, None] * np.array([1.0, 0.0, 0.0])
    with pytest.raises(InputError, match="no ground contact"):
        predict_from_kinematics(
            t,
            mass_kg=MASS,
            com_m=com,
            linear_momentum=linear,
            angular_momentum=angular,
            point_positions_m=moving,
            points=points,
        )
    with pytest.raises(InputError, match="friction"):
        GrfSettings(friction_coefficient=0.0)


def test_contact_points_from_markers_and_missing_foot_markers():
    mtp = {"r": np.array([0.18, 0.0, 0.0]), "l": np.array([0.18, 0.0, 0.0])}
    markers = {
        "R_Heel": ("calcn_r", np.array([-0.03, 0.0, 0.0])),
        "R_Toe": ("calcn_r", np.array([0.26, 0.0, 0.01])),
        "R_ToeLateral": ("calcn_r", np.array([0.22, -0.01, 0.06])),
        "L_Heel": ("calcn_l", np.array([-0.03, 0.01, 0.0])),
        "L_Toe": ("calcn_l", np.array([0.26, 0.01, -0.01])),
    }
    points = contact_points_from_markers(markers, mtp)
    assert len(points) == 14
    by_name = {p.name: p for p in points}
    # Lateral is +z on the right foot and −z on the left.
    assert by_name["mt5_r"].location_m[2] > by_name["mt1_r"].location_m[2]
    assert by_name["mt5_l"].location_m[2] < by_name["mt1_l"].location_m[2]
    assert by_name["hallux_r"].body == "toes_r"
    # Toe points re-expressed in the toes frame through the MTP joint.
    assert by_name["hallux_r"].location_m[0] == pytest.approx(0.26 - 0.01 - 0.18, abs=1e-3)
    # All right-foot points in one sole plane at the lowest marker (y = −0.01).
    sole = {
        round(p.location_m[1] + (0.0 if p.body.startswith("calcn") else 0.0), 6)
        for p in points
        if p.foot == "r"
    }
    assert sole == {-0.01}
    # No toe marker: the tip from the geometry, 0.3 of the heel–MTP length ahead of the MTP.
    del markers["L_Toe"]
    by_name = {p.name: p for p in contact_points_from_markers(markers, mtp)}
    tip_in_calcn = by_name["hallux_l"].location_m + mtp["l"]
    assert tip_in_calcn[0] == pytest.approx(0.18 + 0.3 * 0.21 - 0.01, abs=1e-3)
    assert by_name["hallux_l"].body == "toes_l"
    del markers["L_Heel"]
    with pytest.raises(InputError, match="DM.osim: no heel marker of the left foot"):
        contact_points_from_markers(markers, mtp, source="DM.osim")


def test_written_external_loads_round_trip(tmp_path):
    t, points, positions, com, linear, angular = _standing()
    pred = _predict(t, points, positions, com, linear, angular)
    sto, xml = write_prediction(pred, tmp_path / "g" / "grf.sto", tmp_path / "loads.xml")
    spec = read_external_loads(xml)
    table = read_sto(spec.datafile)
    spec.check_against(table)
    assert [f.applied_to_body for f in spec.forces] == ["calcn_l", "calcn_r"]
    assert all(f.force_expressed_in_body == "ground" for f in spec.forces)
    assert spec.datafile.resolve() == sto.resolve()
    right = spec.forces_on("calcn_r")[0]
    fy = table.column(right.columns("force")[1])
    assert fy[30] == pytest.approx(0.5 * BW, rel=0.01)
    assert table.column(right.columns("point")[0])[30] == pytest.approx(0.1, abs=2e-3)
