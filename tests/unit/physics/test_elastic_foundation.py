"""Elastic-foundation contact on triangle meshes against closed forms of the lumped model.

Closed forms (rigid indenter on a flat linear foundation, ``p = K d / h`` with ``d`` the local
overlap along the foundation normal):

* flat punch at depth delta over a patch of area A: ``p = K delta / h`` uniform, ``F = p A``;
* sphere of radius R at depth delta: ``d(r) = delta - (R - sqrt(R² - r²))`` for
  ``r <= a = sqrt(2 R delta - delta²)`` and ``F = (K/h) * 2 pi int_0^a d(r) r dr
  = (K/h) pi (R delta² - delta³ / 3)`` (the overlap volume, a spherical cap, times K/h);
* cylinder of radius R over a length L at depth delta: ``d(x)`` as above on
  ``|x| <= b = sqrt(2 R delta - delta²)`` and ``F = (K/h) L int d dx
  = (K/h) L (R² asin(b/R) - b (R - delta))`` (a circular segment's area times K L / h).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from kneetribo.errors import InputError
from kneetribo.io.contact_mesh import read_contact_mesh
from kneetribo.physics import elastic_foundation as ef
from kneetribo.physics import foundation_layer as fl
from kneetribo.physics import ray_casting as rc

E_PA, NU, H_M = 463e6, 0.46, 0.005
K_PA = (1 - NU) * E_PA / ((1 + NU) * (1 - 2 * NU))
R_M, DELTA_M = 0.03, 3e-4
I3 = np.eye(3)


def grid_mesh(half_x_m, half_y_m, spacing_m, height=None, *, up=True, **layer):
    """Triangulated height field ``z = height(x, y)`` on a rectangle, normals +z (or -z)."""
    nx = int(round(2 * half_x_m / spacing_m))
    ny = int(round(2 * half_y_m / spacing_m))
    x = np.linspace(-half_x_m, half_x_m, nx + 1)
    y = np.linspace(-half_y_m, half_y_m, ny + 1)
    xx, yy = np.meshgrid(x, y, indexing="ij")
    zz = np.zeros_like(xx) if height is None else height(xx, yy)
    vertices = np.column_stack([xx.ravel(), yy.ravel(), zz.ravel()])
    idx = np.arange((nx + 1) * (ny + 1)).reshape(nx + 1, ny + 1)
    a, b = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel()
    c, d = idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    faces = np.concatenate([np.column_stack([a, b, c]), np.column_stack([a, c, d])])
    if not up:
        faces = faces[:, ::-1]
    props = dict(thickness_m=H_M, youngs_modulus_Pa=E_PA, poisson_ratio=NU) | layer
    return rc.ContactMesh.from_arrays(vertices, faces, **props)


def sphere_cap(spacing_m, half_m=0.0058, radius_m=R_M):
    """Lower cap of a sphere of radius R touching z = 0 at the origin, outward normals (-z)."""
    return grid_mesh(
        half_m,
        half_m,
        spacing_m,
        lambda x, y: radius_m - np.sqrt(radius_m**2 - x**2 - y**2),
        up=False,
    )


def sphere_force_N(delta_m, radius_m=R_M):
    return K_PA / H_M * math.pi * (radius_m * delta_m**2 - delta_m**3 / 3)


def cylinder_force_N(delta_m, length_m, radius_m=R_M):
    b = math.sqrt(2 * radius_m * delta_m - delta_m**2)
    return (
        K_PA / H_M * length_m * (radius_m**2 * math.asin(b / radius_m) - b * (radius_m - delta_m))
    )


def press(target, casting, delta_m, **kw):
    """Casting mesh lowered by delta (it touches z = 0 at delta = 0)."""
    return ef.contact_pressures(target, casting, I3, [0.0, 0.0, -delta_m], **kw)


# --- material law -----------------------------------------------------------------------


def test_foundation_modulus_and_lumped_layer():
    assert fl.foundation_modulus_Pa(E_PA, NU) == pytest.approx(K_PA, rel=1e-15)
    assert fl.foundation_modulus_Pa(463e6, 0.46) / 1e9 == pytest.approx(2.1406, abs=1e-4)
    # DM.osim: both implant meshes 46.3 MPa, 0.46, 5 mm -> lumped 46.3 MPa, 0.46, 10 mm
    assert fl.lumped_layer(46.3e6, 0.46, 0.005, 46.3e6, 0.46, 0.005) == pytest.approx(
        (46.3e6, 0.46, 0.010)
    )
    for bad in [(0.0, 0.3), (1e6, 0.5), (1e6, -1.0)]:
        with pytest.raises(ValueError):
            fl.foundation_modulus_Pa(*bad)


def test_pressure_laws():
    d = np.array([-1e-4, 0.0, 1e-4, 1e-3])
    lin = fl.foundation_pressure_Pa(d, H_M, K_PA, "linear")
    np.testing.assert_allclose(lin, K_PA * np.clip(d, 0, None) / H_M, rtol=1e-15)
    non = fl.foundation_pressure_Pa(d, H_M, K_PA, "nonlinear")
    np.testing.assert_allclose(non, -K_PA * np.log(1 - np.clip(d, 0, None) / H_M), rtol=1e-14)
    assert non[-1] > lin[-1]  # the nonlinear (Blankevoort) law stiffens
    assert np.isfinite(fl.foundation_pressure_Pa(2 * H_M, H_M, K_PA, "nonlinear"))
    with pytest.raises(ValueError):
        fl.foundation_pressure_Pa(d, H_M, K_PA, "cubic")


# --- flat punch -------------------------------------------------------------------------


@pytest.mark.parametrize("formulation", ["linear", "nonlinear"])
def test_flat_punch_uniform_pressure(formulation):
    patch = grid_mesh(0.005, 0.004, 0.0005)
    plane = grid_mesh(0.008, 0.008, 0.004, up=False)
    delta = 2e-4
    fp = press(patch, plane, delta, formulation=formulation)
    p = K_PA * delta / H_M if formulation == "linear" else -K_PA * math.log(1 - delta / H_M)
    np.testing.assert_allclose(fp.depth_m, delta, rtol=1e-12)
    np.testing.assert_allclose(fp.pressure_Pa, p, rtol=1e-12)
    load = ef.contact_load(patch, fp)
    area = 0.010 * 0.008
    assert load.contact_area_m2 == pytest.approx(area, rel=1e-12)
    np.testing.assert_allclose(load.force_N, [0.0, 0.0, -p * area], rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(load.centre_of_pressure_m, 0.0, atol=1e-15)
    assert load.peak_pressure_Pa == pytest.approx(p, rel=1e-12)
    assert load.mean_pressure_Pa == pytest.approx(p, rel=1e-12)


def test_flat_punch_force_along_the_normal_in_a_rotated_pose():
    # the whole configuration rotated by Q: the target built rotated, the casting (in its own
    # frame) placed by the pose (Q, Q t0); the force must be -p A (Q e_z) and the CoP Q c0
    q = Rotation.from_rotvec([0.4, -0.7, 0.25]).as_matrix()
    c0 = np.array([0.001, -0.002, 0.0])
    patch0 = grid_mesh(0.003, 0.003, 0.0005)
    patch = rc.ContactMesh.from_arrays(
        (patch0.vertices_m + c0) @ q.T,
        patch0.faces,
        thickness_m=H_M,
        youngs_modulus_Pa=E_PA,
        poisson_ratio=NU,
    )
    plane = grid_mesh(0.01, 0.01, 0.005, up=False)
    delta = 1e-4
    fp = ef.contact_pressures(patch, plane, q, q @ np.array([0.0, 0.0, -delta]))
    p = K_PA * delta / H_M
    load = ef.contact_load(patch, fp)
    np.testing.assert_allclose(load.force_N, -p * 0.006**2 * q[:, 2], rtol=1e-10, atol=1e-8)
    np.testing.assert_allclose(load.centre_of_pressure_m, q @ c0, atol=1e-12)
    # moment about the CoP vanishes; about the origin it is CoP x F
    at_cop = ef.contact_load(patch, fp, reference_point_m=q @ c0)
    assert np.abs(at_cop.moment_Nm).max() < 1e-9 * load.force_magnitude_N
    np.testing.assert_allclose(load.moment_Nm, np.cross(q @ c0, load.force_N), atol=1e-10)


def test_no_overlap_no_force():
    patch = grid_mesh(0.003, 0.003, 0.0005)
    fp = press(patch, sphere_cap(0.0005), -1e-5)  # 10 µm gap
    assert not fp.in_contact.any()
    assert (fp.pressure_Pa == 0).all() and (fp.casting_face == -1).all()
    load = ef.contact_load(patch, fp)
    assert load.force_magnitude_N == 0 and load.contact_area_m2 == 0
    assert load.peak_pressure_Pa == 0 and load.n_faces_in_contact == 0
    assert np.isnan(load.centre_of_pressure_m).all()
    np.testing.assert_array_equal(ef.contact_jacobian(patch, fp), 0.0)
    # a casting body far away (outside the search reach) gives no contact either
    far = ef.contact_pressures(patch, sphere_cap(0.0005), I3, [0.0, 0.0, 0.05])
    assert not far.in_contact.any()


# --- sphere and cylinder ----------------------------------------------------------------


def test_sphere_closed_form_on_a_fine_mesh():
    spacing = 0.0001  # 0.1 mm, 42 faces across the 4.2 mm contact radius
    patch = grid_mesh(0.005, 0.005, spacing)
    fp = press(patch, sphere_cap(spacing), DELTA_M)
    load = ef.contact_load(patch, fp)
    force = sphere_force_N(DELTA_M)  # 3.62 kN
    assert -load.force_N[2] == pytest.approx(force, rel=2e-3)
    assert np.abs(load.force_N[:2]).max() < 1e-9 * force
    a = math.sqrt(2 * R_M * DELTA_M - DELTA_M**2)
    assert load.contact_area_m2 == pytest.approx(math.pi * a**2, rel=1e-2)
    assert load.peak_pressure_Pa == pytest.approx(K_PA * DELTA_M / H_M, rel=1e-3)
    np.testing.assert_allclose(load.centre_of_pressure_m[:2], 0.0, atol=1e-6)
    # the contact radius: the farthest contacting face centre is within a face of a
    r = np.hypot(*patch.centres_m[fp.in_contact, :2].T)
    assert abs(r.max() - a) < spacing


def test_sphere_force_converges_at_second_order():
    # The error is dominated by the casting facets: a flat triangle through three points of
    # the sphere lies inside it, by 2 s²/(9 R) at the centroid of a right triangle of legs s
    # (linear interpolation of r²/(2R)); the target centroids sit at the facet centroids on
    # these aligned grids, so the depth is short by that much and F by ~ 2/delta of it:
    # relative error -4 s²/(9 R delta). The face-centre quadrature on the target adds < 2e-4.
    spacings = np.array([0.0004, 0.0002, 0.0001])
    errors = []
    for s in spacings:
        patch = grid_mesh(0.005, 0.005, s)
        load = ef.contact_load(patch, press(patch, sphere_cap(s), DELTA_M))
        errors.append(-load.force_N[2] / sphere_force_N(DELTA_M) - 1)
    errors = np.array(errors)
    rates = np.log(errors[:-1] / errors[1:]) / np.log(2.0)
    print(f"sphere force relative errors {errors}, observed rates {rates}")
    assert (errors < 0).all()
    np.testing.assert_allclose(rates, 2.0, atol=0.15)
    np.testing.assert_allclose(errors, -4 * spacings**2 / (9 * R_M * DELTA_M), rtol=0.1)
    # with a fine casting mesh the target quadrature alone is far smaller
    fine = sphere_cap(0.00005)
    for s in spacings:
        patch = grid_mesh(0.005, 0.005, s)
        load = ef.contact_load(patch, press(patch, fine, DELTA_M))
        assert abs(-load.force_N[2] / sphere_force_N(DELTA_M) - 1) < 3e-4


def test_cylinder_closed_form():
    spacing = 0.0001
    length = 0.008
    patch = grid_mesh(0.005, 0.5 * length, spacing)
    cylinder = grid_mesh(
        0.0055, 0.006, spacing, lambda x, y: R_M - np.sqrt(R_M**2 - x**2), up=False
    )
    load = ef.contact_load(patch, press(patch, cylinder, DELTA_M))
    assert -load.force_N[2] == pytest.approx(cylinder_force_N(DELTA_M, length), rel=2e-3)
    b = math.sqrt(2 * R_M * DELTA_M - DELTA_M**2)
    assert load.contact_area_m2 == pytest.approx(2 * b * length, rel=2e-2)


def test_load_increases_with_depth():
    patch = grid_mesh(0.005, 0.005, 0.0002)
    cap = sphere_cap(0.0002)
    forces = [
        -ef.contact_load(patch, press(patch, cap, d)).force_N[2]
        for d in np.linspace(2e-5, 4e-4, 12)
    ]
    assert forces[0] > 0 and (np.diff(forces) > 0).all()


def test_nonlinear_law_on_the_sphere_is_stiffer():
    patch = grid_mesh(0.005, 0.005, 0.0002)
    cap = sphere_cap(0.0002)
    lin = ef.contact_load(patch, press(patch, cap, DELTA_M))
    non = ef.contact_load(patch, press(patch, cap, DELTA_M, formulation="nonlinear"))
    assert 1 < non.force_N[2] / lin.force_N[2] < 1 + DELTA_M / H_M  # -ln(1-x)/x < 1/(1-x)


# --- regions, search and derivatives ----------------------------------------------------


def test_compartments_partition_and_sum_to_the_total():
    patch = grid_mesh(0.005, 0.005, 0.0002)
    fp = ef.contact_pressures(patch, sphere_cap(0.0002), I3, [0.0, 0.0012, -DELTA_M])
    masks = ef.compartment_masks(patch, axis=(0, 1, 0), names=("plus", "minus"))
    assert (masks["plus"] ^ masks["minus"]).all()
    loads = ef.contact_loads(patch, fp, masks, reference_point_m=(0.001, 0.0, 0.002))
    total = loads["total"]
    np.testing.assert_allclose(loads["plus"].force_N + loads["minus"].force_N, total.force_N)
    np.testing.assert_allclose(loads["plus"].moment_Nm + loads["minus"].moment_Nm, total.moment_Nm)
    assert loads["plus"].contact_area_m2 + loads["minus"].contact_area_m2 == pytest.approx(
        total.contact_area_m2
    )
    assert loads["plus"].force_magnitude_N > loads["minus"].force_magnitude_N > 0
    with pytest.raises(ValueError):
        ef.contact_loads(patch, fp, {"total": masks["plus"]})


@pytest.mark.parametrize("neighbours", [1, 4])
def test_search_matches_the_brute_force_reference(neighbours):
    # a coarse tilted sphere on a curved dish: rays hit edges and vertices of a mesh of a
    # different resolution, in a generic pose
    dish = grid_mesh(0.004, 0.004, 0.0003, lambda x, y: 0.05 - np.sqrt(0.05**2 - x**2 - y**2))
    cap = sphere_cap(0.00045, half_m=0.005, radius_m=0.02)
    rot = Rotation.from_rotvec([0.05, -0.03, 0.4]).as_matrix()
    for shift in ([0.0, 0.0, -2e-4], [0.0007, -0.0003, -4e-4]):
        fp = ef.contact_pressures(dish, cap, rot, shift, neighbours=neighbours)
        ref = rc.reference_depths_m(dish, cap, rot, shift)
        assert fp.in_contact.sum() > 50
        np.testing.assert_allclose(fp.depth_m, ref, rtol=0, atol=1e-15)


def test_only_selected_faces():
    patch = grid_mesh(0.005, 0.005, 0.0002)
    cap = sphere_cap(0.0002)
    full = press(patch, cap, DELTA_M)
    subset = full.in_contact.copy()
    part = press(patch, cap, DELTA_M, faces=subset)
    np.testing.assert_array_equal(part.depth_m, full.depth_m)


def pose_load(target, casting, rot, trans, ref, formulation):
    fp = ef.contact_pressures(target, casting, rot, trans, formulation=formulation)
    load = ef.contact_load(target, fp, None, ref)
    return np.concatenate([load.force_N, load.moment_Nm])


@pytest.mark.parametrize("formulation", ["linear", "nonlinear"])
def test_jacobian_matches_finite_differences(formulation):
    dish = grid_mesh(0.005, 0.005, 0.00015, lambda x, y: 0.05 - np.sqrt(0.05**2 - x**2 - y**2))
    cap = sphere_cap(0.00015, radius_m=0.02)
    rot0 = Rotation.from_rotvec([0.02, -0.03, 0.1]).as_matrix()
    t0 = np.array([0.0005, -0.0003, -2e-4])
    ref = np.array([0.0, 0.0, 0.02])  # near the sphere centre
    if formulation == "nonlinear":  # a thin layer, d/h up to 0.2: clearly nonlinear
        dish = dish.with_layer(thickness_m=0.001, youngs_modulus_Pa=E_PA, poisson_ratio=NU)
    fp = ef.contact_pressures(dish, cap, rot0, t0, formulation=formulation)
    jac = ef.contact_jacobian(dish, fp, reference_point_m=ref)
    step_m, step_rad = 2e-7, 1e-5
    for j in range(6):
        cols = []
        for sign in (1, -1):
            if j < 3:
                rot, trans = rot0, t0 + sign * step_m * I3[j]
            else:
                qr = Rotation.from_rotvec(sign * step_rad * I3[j - 3]).as_matrix()
                rot, trans = qr @ rot0, qr @ (t0 - ref) + ref
            cols.append(pose_load(dish, cap, rot, trans, ref, formulation))
        fd = (cols[0] - cols[1]) / (2 * (step_m if j < 3 else step_rad))
        scale = np.abs(jac[:, j]).max()
        np.testing.assert_allclose(jac[:, j], fd, rtol=0, atol=0.02 * scale)
    # the normal stiffness of the sphere: dF/d(delta) = (K/h) pi a² = 2 pi R (K/h) delta
    assert jac[2, 2] > 0


def test_bad_inputs():
    patch = grid_mesh(0.001, 0.001, 0.0005)
    with pytest.raises(ValueError, match="degenerate"):
        rc.ContactMesh.from_arrays(np.zeros((3, 3)), [[0, 1, 2]])
    with pytest.raises(ValueError, match="indices"):
        rc.ContactMesh.from_arrays(np.eye(3), [[0, 1, 3]])
    with pytest.raises(ValueError, match="thickness"):
        rc.ContactMesh.from_arrays(np.eye(3), [[0, 1, 2]], thickness_m=0.0)
    with pytest.raises(ValueError, match="orthogonal"):
        ef.contact_pressures(patch, patch, 2 * I3, [0, 0, 0])
    with pytest.raises(ValueError, match="formulation"):
        ef.contact_pressures(patch, patch, I3, [0, 0, 0], formulation="hertz")
    with pytest.raises(ValueError, match="boolean"):
        ef.contact_load(patch, ef.contact_pressures(patch, patch, I3, [0, 0, 0]), mask=[1, 2])
    thin = patch.with_layer(thickness_m=0.001, youngs_modulus_Pa=1e6, poisson_ratio=0.3)
    assert thin.thickness_m == 0.001 and thin.faces is patch.faces
    assert patch.vertices_m.flags.writeable is False


# --- the DM implant ---------------------------------------------------------------------


@pytest.fixture(scope="module")
def dm_meshes(request):
    data = request.getfixturevalue("shared_data") / "grand-challenge-dm" / "implant"
    insert = read_contact_mesh(data / "tibial_insert_contact.stl")
    femur = read_contact_mesh(data / "femoral_component_contact.stl")
    return insert, femur


def test_dm_insert_under_the_femoral_component(dm_meshes):
    insert, femur = dm_meshes
    assert insert.normals[:, 1] @ insert.areas_m2 > 0.9 * insert.areas_m2.sum()  # up, +y
    # lowered until the deepest face overlaps by 0.3 mm (identity rotation; the DM frames'
    # axes agree: x anterior-posterior, y superior, z medial for this right knee)
    ty = 0.0419127  # m, found by bisection (benchmarks/speed/contact.py)
    fp = ef.contact_pressures(insert, femur, I3, [0.0, ty, 0.0])
    assert fp.depth_m.max() == pytest.approx(3e-4, rel=2e-3)
    masks = ef.compartment_masks(insert)  # +z medial
    loads = ef.contact_loads(insert, fp, masks)
    total = loads["total"]
    np.testing.assert_allclose(
        loads["medial"].force_N + loads["lateral"].force_N, total.force_N, rtol=1e-12
    )
    assert total.force_N[1] < 0 and -total.force_N[1] > 0.9 * total.force_magnitude_N
    assert total.peak_pressure_Pa == pytest.approx(insert.foundation_modulus_Pa * 3e-4 / H_M, 2e-3)
    # a subset of faces around the contact patch agrees with the brute-force reference
    # (the femur cut to the triangles that can reach those faces)
    cop = total.centre_of_pressure_m
    near = np.linalg.norm(insert.centres_m - cop, axis=1) < 0.006
    sub = rc.ContactMesh.from_arrays(insert.vertices_m, insert.faces[near])
    reach = np.linalg.norm(femur.centres_m + [0.0, ty, 0.0] - cop, axis=1) < 0.012
    femur_sub = rc.ContactMesh.from_arrays(femur.vertices_m, femur.faces[reach])
    ref = rc.reference_depths_m(sub, femur_sub, I3, [0.0, ty, 0.0])
    np.testing.assert_allclose(fp.depth_m[near], ref, rtol=0, atol=1e-15)


def test_read_contact_mesh_errors(tmp_path):
    with pytest.raises(InputError, match="does not exist"):
        read_contact_mesh(tmp_path / "missing.stl")


def test_warm_start_from_a_previous_pose_gives_the_same_result():
    dish = grid_mesh(0.004, 0.004, 0.0002, lambda x, y: 0.05 - np.sqrt(0.05**2 - x**2 - y**2))
    cap = sphere_cap(0.00025, half_m=0.005, radius_m=0.02)
    rot0 = Rotation.from_rotvec([0.01, -0.02, 0.3]).as_matrix()
    t0 = np.array([0.0002, -0.0001, -2e-4])
    first = ef.contact_pressures(dish, cap, rot0, t0)
    assert (first.ray_face[first.in_contact] == first.casting_face[first.in_contact]).all()
    assert (first.ray_face >= 0).sum() > first.in_contact.sum()  # gap rays are recorded too
    for step in ([2e-5, 0, -1e-5], [-3e-4, 2e-4, -1e-4]):  # small and large pose changes
        rot = Rotation.from_rotvec([0.0, 0.01, 0.0]).as_matrix() @ rot0
        t1 = t0 + step
        warm = ef.contact_pressures(dish, cap, rot, t1, previous=first)
        cold = ef.contact_pressures(dish, cap, rot, t1)
        np.testing.assert_array_equal(warm.depth_m, cold.depth_m)
        np.testing.assert_array_equal(warm.casting_face, cold.casting_face)
        np.testing.assert_allclose(
            warm.depth_m, rc.reference_depths_m(dish, cap, rot, t1), rtol=0, atol=1e-15
        )
    with pytest.raises(ValueError, match="previous"):
        ef.contact_pressures(grid_mesh(0.001, 0.001, 0.0005), cap, I3, [0, 0, 0], previous=first)
