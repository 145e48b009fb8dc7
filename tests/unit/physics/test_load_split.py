"""Medial/lateral split of the knee joint reaction: closed forms, mirror symmetry, lift-off."""

from __future__ import annotations

import numpy as np
import pytest

from kneetribo.errors import InputError
from kneetribo.physics.load_split import split_medial_lateral

D = 0.04  # m, compartment spacing used by OpenCap after Lerner et al. 2015


@pytest.mark.parametrize("side", ["right", "left"])
def test_pure_axial_load_is_shared_equally(side):
    loads = split_medial_lateral(np.array([-1000.0, -2500.0]), np.zeros(2), D, side)
    np.testing.assert_allclose(loads.medial_N, [500.0, 1250.0])
    np.testing.assert_allclose(loads.lateral_N, [500.0, 1250.0])
    assert not loads.medial_lift_off.any() and not loads.lateral_lift_off.any()
    np.testing.assert_allclose(loads.unbalanced_moment_Nm, 0.0)


def test_right_knee_adduction_moment_closed_form():
    # gait: the femur-on-tibia moment balancing the external adduction moment is M_x < 0
    # for a right knee; F_med = -F_y/2 - M_x/d = 1000 + 500, F_lat = 1000 - 500
    loads = split_medial_lateral(np.array([-2000.0]), np.array([-20.0]), D, "right")
    np.testing.assert_allclose(loads.medial_N, [1500.0])
    np.testing.assert_allclose(loads.lateral_N, [500.0])
    np.testing.assert_allclose(loads.total_N, [2000.0])


def test_free_body_moment_balance_is_satisfied():
    # reconstruct M_x from the contact forces at z = -d/2 (medial) and +d/2 (lateral),
    # force (0, -F, 0) on the tibia: moment r x F = (z F, 0, 0)
    rng = np.random.default_rng(1)
    fy = -rng.uniform(500, 3000, 50)
    mx = rng.uniform(-0.4, 0.4, 50) * (-fy) * D / 2  # within the no-lift-off range
    loads = split_medial_lateral(fy, mx, D, "right")
    np.testing.assert_allclose(loads.medial_N + loads.lateral_N, -fy)
    np.testing.assert_allclose(-D / 2 * loads.medial_N + D / 2 * loads.lateral_N, mx)


def test_left_knee_is_the_mirror_image():
    fy = np.array([-1800.0, -1200.0, -600.0])
    mx = np.array([-15.0, 5.0, 2.0])
    right = split_medial_lateral(fy, mx, D, "right")
    left = split_medial_lateral(fy, -mx, D, "left")
    np.testing.assert_allclose(left.medial_N, right.medial_N)
    np.testing.assert_allclose(left.lateral_N, right.lateral_N)
    # the same M_x loads the other compartment in the other knee (OpenCap's +M_x/d, left)
    left_same = split_medial_lateral(fy, mx, D, "left")
    np.testing.assert_allclose(left_same.medial_N, right.lateral_N)


def test_lift_off_moves_all_load_to_the_other_compartment_and_flags_it():
    # right knee, F_y = -1000, M_x = -30: F_lat would be 500 - 750 = -250 (tension)
    loads = split_medial_lateral(np.array([-1000.0, -1000.0]), np.array([-30.0, 30.0]), D, "right")
    np.testing.assert_allclose(loads.lateral_N, [0.0, 1000.0])
    np.testing.assert_allclose(loads.medial_N, [1000.0, 0.0])
    np.testing.assert_array_equal(loads.lateral_lift_off, [True, False])
    np.testing.assert_array_equal(loads.medial_lift_off, [False, True])
    # the contacts can carry at most F d/2 = 20 N m of the 30 N m
    np.testing.assert_allclose(loads.unbalanced_moment_Nm, [-10.0, 10.0])


def test_tension_in_the_joint_lifts_both_compartments():
    loads = split_medial_lateral(np.array([150.0, 0.0]), np.array([1.0, 0.0]), D, "left")
    np.testing.assert_allclose(loads.medial_N, 0.0)
    np.testing.assert_allclose(loads.lateral_N, 0.0)
    assert loads.medial_lift_off.all() and loads.lateral_lift_off.all()


def test_never_negative_and_always_sums_to_the_compressive_load():
    rng = np.random.default_rng(7)
    fy = rng.uniform(-3000, 200, 500)
    mx = rng.uniform(-80, 80, 500)
    for side in ("right", "left"):
        loads = split_medial_lateral(fy, mx, D, side)
        assert (loads.medial_N >= 0).all() and (loads.lateral_N >= 0).all()
        np.testing.assert_allclose(loads.medial_N + loads.lateral_N, np.clip(-fy, 0, None))


def test_moment_transferred_to_the_contact_plane():
    # M_x about a point 20 mm above the contacts; an ML shear F_z = 100 N adds -h F_z = +2 N m
    loads = split_medial_lateral(
        np.array([-1000.0]),
        np.array([0.0]),
        D,
        "right",
        ml_force_N=np.array([100.0]),
        contact_height_m=-0.02,
    )
    np.testing.assert_allclose(loads.medial_N, [500.0 - 2.0 / D])
    np.testing.assert_allclose(loads.lateral_N, [500.0 + 2.0 / D])


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"condyle_spacing_m": 0.0}, "spacing"),
        ({"side": "middle"}, "side"),
        ({"frontal_moment_Nm": np.zeros(3)}, "shape"),
        ({"axial_force_N": np.array([np.nan, 1.0])}, "NaN"),
        ({"contact_height_m": -0.02}, "F_z"),
    ],
)
def test_bad_input_raises_input_error(kwargs, match):
    args = {
        "axial_force_N": np.array([-1.0, -2.0]),
        "frontal_moment_Nm": np.zeros(2),
        "condyle_spacing_m": D,
        "side": "right",
    }
    args.update(kwargs)
    with pytest.raises(InputError, match=match):
        split_medial_lateral(**args)
