"""Implant surface measurements on synthetic meshes with known radii, widths and spacing."""

from __future__ import annotations

import numpy as np
import pytest

from kneetribo.errors import InputError
from kneetribo.physics.implant_frames import axes_to_knee_frame, infer_length_unit
from kneetribo.physics.implant_surfaces import measure_implant
from kneetribo.physics.surface_fitting import fit_circle, fit_circle_algebraic, plane_section


def _grid_surface(profile, angles_deg, z_lo, z_hi, dz=1e-3):
    """Triangulated extrusion along z of a sagittal profile (AP, SI) sampled at angles."""
    pts = np.array([profile(a) for a in angles_deg])  # (m, 2)
    zs = np.linspace(z_lo, z_hi, max(2, int(round((z_hi - z_lo) / dz)) + 1))
    m, k = len(pts), len(zs)
    vertices = np.array([[p[0], p[1], z] for p in pts for z in zs])
    faces = []
    for i in range(m - 1):
        for j in range(k - 1):
            a, b, c, d = i * k + j, i * k + j + 1, (i + 1) * k + j, (i + 1) * k + j + 1
            faces += [[a, c, b], [b, c, d]]
    return vertices, np.array(faces)


def _circle_profile(radius, centre):
    """Point at arc angle a (deg, 0 straight down, positive posterior = -x) about centre."""

    def point(a):
        r = np.radians(a)
        return centre[0] - radius * np.sin(r), centre[1] - radius * np.cos(r)

    return point


def _j_curve_profile(r1, r2, junction_deg):
    """Distal arc r1 (centre (0, r1)) up to the junction, then an internally tangent arc r2."""
    c1 = np.array([0.0, r1])
    u = np.array([-np.sin(np.radians(junction_deg)), -np.cos(np.radians(junction_deg))])
    c2 = c1 + (r1 - r2) * u  # internally tangent: centres and junction point aligned

    def point(a):
        if a <= junction_deg:
            return _circle_profile(r1, c1)(a)
        return _circle_profile(r2, c2)(a)

    return point


def _merge(*parts):
    vertices, faces, offset = [], [], 0
    for v, f in parts:
        vertices.append(v)
        faces.append(f + offset)
        offset += len(v)
    return np.vstack(vertices), np.vstack(faces)


def synthetic_implant(
    r_f=(0.038, 0.036),
    r_t=(0.058, 0.060),
    width=(0.0283, 0.0273),
    spacing=0.044,
    femur_profiles=None,
    step_deg=0.5,
):
    """(femur V, F, tibia V, F) in the knee frame: x anterior, y superior, z lateral.

    Compartments: (medial, lateral) at z = ∓spacing/2; flat in ML (flat-on-flat), the femoral
    strips ``width`` wide, the tibial strips 6 mm wider; lowest femoral and tibial points at
    y = 0 (seated).
    """
    femur, tibia = [], []
    for k, sign in enumerate((-1.0, 1.0)):
        zc = sign * spacing / 2
        profile = femur_profiles[k] if femur_profiles else _circle_profile(r_f[k], (0.0, r_f[k]))
        femur.append(
            _grid_surface(
                profile, np.arange(-40, 60 + 1e-9, step_deg), zc - width[k] / 2, zc + width[k] / 2
            )
        )
        tibia.append(
            _grid_surface(
                _circle_profile(r_t[k], (0.0, r_t[k])),
                np.arange(-20, 20 + 1e-9, step_deg),
                zc - width[k] / 2 - 3e-3,
                zc + width[k] / 2 + 3e-3,
            )
        )
    return (*_merge(*femur), *_merge(*tibia))


def to_dm_file_axes(v, side="right"):
    """Knee frame → DM-style file axes (anterior -x, superior +y, medial +z right / -z left)."""
    out = np.array(v, dtype=float)
    out[:, 0] *= -1
    if side == "right":
        out[:, 2] *= -1
    return out


# ------------------------------------------------------------------------------ circle fits


def test_exact_circle_points_are_fitted_exactly():
    a = np.radians(np.linspace(-30, 30, 61))
    pts = np.column_stack([0.01 + 0.038 * np.sin(a), 0.05 - 0.038 * np.cos(a)])
    fit = fit_circle(pts)
    assert fit.radius_m == pytest.approx(0.038, abs=1e-12)
    np.testing.assert_allclose(fit.centre_m, (0.01, 0.05), atol=1e-12)
    assert fit.rms_residual_m < 1e-12


def test_geometric_fit_recovers_radius_from_noisy_short_arc():
    rng = np.random.default_rng(3)
    a = np.radians(np.linspace(-15, 15, 200))
    r = 0.058 + rng.normal(0, 2e-6, a.size)  # 2 µm radial noise
    pts = np.column_stack([r * np.sin(a), -r * np.cos(a)])
    fit = fit_circle(pts)
    assert fit.radius_m == pytest.approx(0.058, abs=0.2e-3)
    assert fit.rms_residual_m == pytest.approx(2e-6, rel=0.2)
    # the algebraic fit is the starting point and is close too
    assert fit_circle_algebraic(pts).radius_m == pytest.approx(0.058, abs=1e-3)


def test_geometric_fit_is_the_least_squares_minimum():
    # the sum of squared distances is stationary at the fit (its gradient J^T r vanishes,
    # with J the analytic Jacobian) and grows for any small move of the centre or radius
    rng = np.random.default_rng(5)
    a = np.radians(np.linspace(-20, 25, 150))
    r = 0.039 + rng.normal(0, 3e-6, a.size)
    pts = np.column_stack([0.002 + r * np.sin(a), 0.04 - r * np.cos(a)])
    fit = fit_circle(pts)

    def sum_of_squares(cx, cy, radius):
        return float(np.sum((np.hypot(pts[:, 0] - cx, pts[:, 1] - cy) - radius) ** 2))

    best = sum_of_squares(*fit.centre_m, fit.radius_m)
    assert best == pytest.approx(pts.shape[0] * fit.rms_residual_m**2, rel=1e-9)
    d = np.hypot(pts[:, 0] - fit.centre_m[0], pts[:, 1] - fit.centre_m[1])
    resid = d - fit.radius_m
    gradient = np.array(
        [
            np.sum(resid * -(pts[:, 0] - fit.centre_m[0]) / d),
            np.sum(resid * -(pts[:, 1] - fit.centre_m[1]) / d),
            np.sum(-resid),
        ]
    )
    assert np.max(np.abs(gradient)) < 1e-9 * np.sqrt(best)
    for k in range(3):
        for step in (-1e-7, 1e-7):
            moved = [*fit.centre_m, fit.radius_m]
            moved[k] += step
            assert sum_of_squares(*moved) > best


def test_plane_section_of_a_cylinder_lies_on_its_circle():
    v, f = _grid_surface(_circle_profile(0.038, (0.0, 0.038)), np.arange(-30, 31, 1.0), -0.01, 0.01)
    seg = plane_section(v, f, 2, 0.00123)
    pts = seg.reshape(-1, 3)
    np.testing.assert_allclose(pts[:, 2], 0.00123)
    r = np.hypot(pts[:, 0], pts[:, 1] - 0.038)
    # cut points lie on chords: inside the circle by at most R (1 - cos(0.5°))
    assert np.all(r <= 0.038 + 1e-12) and np.all(r >= 0.038 * np.cos(np.radians(0.5)) - 1e-12)


# ------------------------------------------------------------------------------ whole implant


def test_synthetic_implant_radii_lengths_and_spacing_are_recovered():
    fv, ff, tv, tf = synthetic_implant()
    m = measure_implant(to_dm_file_axes(fv), ff, to_dm_file_axes(tv), tf, units="m")
    # faceting (0.5° steps) puts cut points at most 1.4 µm inside the circle
    assert m.medial.femur.radius_m == pytest.approx(0.038, abs=10e-6)
    assert m.lateral.femur.radius_m == pytest.approx(0.036, abs=10e-6)
    assert m.medial.tibia.radius_m == pytest.approx(0.058, abs=20e-6)
    assert m.lateral.tibia.radius_m == pytest.approx(0.060, abs=20e-6)
    for c in (m.medial, m.lateral):
        assert c.femur.rms_residual_m < 1e-6
        assert c.tibia.rms_residual_m < 1e-6
        # the single arc is grown to the angular cap on this single-radius condyle
        assert c.femur.arc_deg[0] == pytest.approx(-30, abs=1.0)
        assert c.femur.arc_deg[1] == pytest.approx(30, abs=1.0)
    # flat-on-flat strips: the contact length is the femoral strip width
    assert m.medial.contact_length_m == pytest.approx(0.0283, abs=0.05e-3)
    assert m.lateral.contact_length_m == pytest.approx(0.0273, abs=0.05e-3)
    assert m.condyle_spacing_m == pytest.approx(0.044, abs=0.05e-3)
    # centres: femoral condyle centre R_f above the lowest point, medial at z = -d/2
    np.testing.assert_allclose(m.medial.femur.centre_m, (0.0, 0.038, -0.022), atol=50e-6)
    np.testing.assert_allclose(m.lateral.tibia.centre_m, (0.0, 0.060, 0.022), atol=50e-6)
    assert m.length_unit == "m"


def test_millimetre_files_are_detected_and_give_the_same_result():
    fv, ff, tv, tf = synthetic_implant()
    in_m = measure_implant(to_dm_file_axes(fv), ff, to_dm_file_axes(tv), tf)
    in_mm = measure_implant(to_dm_file_axes(fv) * 1e3, ff, to_dm_file_axes(tv) * 1e3, tf)
    assert in_m.length_unit == "m" and in_mm.length_unit == "mm"
    assert in_m.length_unit_inferred and in_mm.length_unit_inferred
    assert in_mm.medial.femur.radius_m == pytest.approx(in_m.medial.femur.radius_m, rel=1e-9)
    assert in_mm.condyle_spacing_m == pytest.approx(in_m.condyle_spacing_m, rel=1e-9)


def test_left_knee_assigns_medial_and_lateral_by_its_own_axes():
    fv, ff, tv, tf = synthetic_implant()
    m = measure_implant(
        to_dm_file_axes(fv, "left"), ff, to_dm_file_axes(tv, "left"), tf, side="left"
    )
    assert m.medial.femur.radius_m == pytest.approx(0.038, abs=10e-6)
    assert m.lateral.femur.radius_m == pytest.approx(0.036, abs=10e-6)
    assert m.medial.contact_length_m == pytest.approx(0.0283, abs=0.05e-3)


def test_j_curve_condyle_reports_the_distal_arc_and_where_it_ends():
    junction = 8.0
    profiles = [_j_curve_profile(0.038, 0.027, junction)] * 2
    fv, ff, tv, tf = synthetic_implant(r_f=(0.038, 0.038), femur_profiles=profiles)
    m = measure_implant(to_dm_file_axes(fv), ff, to_dm_file_axes(tv), tf)
    for c in (m.medial, m.lateral):
        assert c.femur.radius_m == pytest.approx(0.038, abs=20e-6)
        # the growth stops within two degrees past the tangent junction
        assert junction - 1.0 <= c.femur.arc_deg[1] <= junction + 2.0
        local = dict((a, r) for a, r, _ in c.femur_radius_profile)
        assert local[-20.0] == pytest.approx(0.038, abs=50e-6)
        assert local[30.0] == pytest.approx(0.027, abs=50e-6)


def test_fixed_window_mixes_the_arcs_of_a_j_curve():
    # a window straddling the junction gives a radius between the two arcs: why the
    # measured radius depends on the region measured
    profiles = [_j_curve_profile(0.038, 0.027, 0.0)] * 2
    fv, ff, tv, tf = synthetic_implant(r_f=(0.038, 0.038), femur_profiles=profiles)
    m = measure_implant(
        to_dm_file_axes(fv), ff, to_dm_file_axes(tv), tf, femur_window_deg=(-15.0, 15.0)
    )
    assert 0.027 < m.medial.femur.radius_m < 0.038
    assert m.medial.femur.rms_residual_m > 10e-6


def test_convex_tibia_is_rejected():
    fv, ff, _, _ = synthetic_implant()
    tv, tf = _merge(
        *[
            _grid_surface(
                _circle_profile(-0.2, (0.0, -0.2)),
                np.arange(-5, 5.01, 0.5),
                s * 0.022 - 0.017,
                s * 0.022 + 0.017,
            )
            for s in (-1, 1)
        ]
    )
    with pytest.raises(InputError, match="convex"):
        measure_implant(to_dm_file_axes(fv), ff, to_dm_file_axes(tv), tf)


def test_axes_and_units_validation():
    np.testing.assert_array_equal(
        axes_to_knee_frame("-x", "+y", "+z"), [[-1, 0, 0], [0, 1, 0], [0, 0, -1]]
    )
    with pytest.raises(InputError, match="three different"):
        axes_to_knee_frame("-x", "+x", "+z")
    with pytest.raises(InputError, match="axis"):
        axes_to_knee_frame("-w", "+y", "+z")
    assert infer_length_unit(np.array([[0, 0, 0], [0.07, 0.05, 0.08]])) == "m"
    assert infer_length_unit(np.array([[0, 0, 0], [70, 50, 80]])) == "mm"
    with pytest.raises(InputError, match="unit"):
        infer_length_unit(np.array([[0, 0, 0], [2.0, 1.0, 1.0]]))
    fv, ff, tv, tf = synthetic_implant()
    with pytest.raises(InputError, match="unit"):
        measure_implant(fv, ff, tv, tf, units="inch")
