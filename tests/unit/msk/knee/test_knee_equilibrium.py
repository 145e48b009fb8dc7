"""Generalized forces of the knee equilibrium solve on a synthetic case (no OpenSim).

A rigid flat block (casting) presses on a flat linear elastic foundation (target, the moving
body) of area ``A``, thickness ``h`` and modulus ``K``; the foundation moves relative to the
block by three coordinates ``q = (tz, rx, ry)`` (normal approach and two tilts). A load ``W``
pushes the foundation into the block at a point ``(e, 0)`` of its surface. The lumped model
puts each face's force ``K d A_i / h`` at the face centre, so the equilibrium is, in closed
form (small angles):

* ``sum K d_i A_i / h = W`` with ``d_i = tz + ...`` linear in the face centre:
  ``tz = W h / (K A)`` at the centre;
* moment about the centre: ``K theta I_y / h = W e`` with ``I_y = sum x_i² A_i`` (over the
  face centres): the tilt ``theta = W e h / (K I_y)``; no tilt about ``x``.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from kneetribo.msk.knee.generalized_forces import (
    Evaluation,
    contact_generalized_stiffness,
    foundation_energy_J,
    twist_central_difference,
    wrench_generalized_forces,
)
from kneetribo.physics import elastic_foundation as ef
from kneetribo.solvers.equilibrium import EquilibriumSettings, solve_equilibrium

E_PA, NU, H_M = 46.3e6, 0.46, 0.01
HALF_M, SPACING_M = 0.02, 0.002
LOAD_N, OFFSET_M = 100.0, 0.004
ROT = np.array([False, True, True])


def _grid(half, spacing, *, up, **layer):
    n = int(round(2 * half / spacing))
    x = np.linspace(-half, half, n + 1)
    xx, yy = np.meshgrid(x, x, indexing="ij")
    vertices = np.column_stack([xx.ravel(), yy.ravel(), np.zeros(xx.size)])
    idx = np.arange((n + 1) ** 2).reshape(n + 1, n + 1)
    a, b = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel()
    c, d = idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    faces = np.concatenate([np.column_stack([a, b, c]), np.column_stack([a, c, d])])
    if not up:
        faces = faces[:, ::-1]
    return ef.ContactMesh.from_arrays(vertices, faces, **layer)


@pytest.fixture(scope="module")
def meshes():
    target = _grid(HALF_M, SPACING_M, up=True, thickness_m=H_M, youngs_modulus_Pa=E_PA,
                   poisson_ratio=NU)
    casting = _grid(2 * HALF_M, 4 * SPACING_M, up=False)  # larger than the target
    return target, casting


def _pose(q):
    """Target (foundation) frame in the casting (block) frame: the foundation surface at
    ``z = tz`` (penetrating the block's face at z = 0 for tz > 0), tilted by rx, ry."""
    r = Rotation.from_euler("XY", q[1:]).as_matrix()
    return r, np.array([0.0, 0.0, q[0]])


class BlockProblem:
    def __init__(self, target, casting, load_point=(OFFSET_M, 0.0, 0.0), load_N=LOAD_N):
        self.target, self.casting = target, casting
        self.force = np.array([0.0, 0.0, load_N])  # on the foundation, towards the block
        self.moment = np.cross(np.asarray(load_point, dtype=float), self.force)

    def twists(self, q, h=1e-6):
        out = np.empty((3, 6))
        for k in range(3):
            dq = np.zeros(3)
            dq[k] = h
            out[k] = twist_central_difference(_pose(q + dq), _pose(q - dq), _pose(q), h)
        return out

    def pressures(self, q):
        r, p = _pose(q)
        # casting pose in the target frame
        return ef.contact_pressures(self.target, self.casting, r.T, -r.T @ p,
                                    max_depth_m=0.002)

    def __call__(self, q) -> Evaluation:
        q = np.asarray(q, dtype=float)
        g = self.twists(q)
        fp = self.pressures(q)
        load = ef.contact_load(self.target, fp)
        tau_c = wrench_generalized_forces(load.force_N, load.moment_Nm, g)
        tau_l = wrench_generalized_forces(self.force, self.moment, g)
        jac = contact_generalized_stiffness(ef.contact_jacobian(self.target, fp), g)
        zero = np.zeros(3)
        return Evaluation(q=q, residual=tau_c + tau_l, jacobian=jac, ligament_gf=zero,
                          contact_gf=tau_c, load_gf=tau_l, spring_gf=zero, external_gf=zero,
                          ligament_force_N=np.zeros(0), contact={"total": load},
                          max_depth_m=float(fp.depth_m.max()))


def test_twist_of_known_motions():
    q = np.array([0.001, 0.02, -0.03])
    r0, _ = _pose(q)
    g = BlockProblem.twists(None, q)
    # tz moves the target origin along the casting z axis: in target coordinates R0^T e_z
    np.testing.assert_allclose(g[0, :3], r0.T @ [0, 0, 1], atol=1e-9)
    np.testing.assert_allclose(g[0, 3:], 0.0, atol=1e-9)
    # ry (second, intrinsic rotation of X-Y) is a rotation about the target's own y axis
    np.testing.assert_allclose(g[2, 3:], [0, 1, 0], atol=1e-8)
    np.testing.assert_allclose(g[2, :3], 0.0, atol=1e-12)


def test_wrench_virtual_work_matches_energy_gradient(meshes):
    """tau_contact = -dU/dq with U = sum K d² A / (2 h) (an independent evaluation)."""
    target, casting = meshes
    prob = BlockProblem(target, casting)
    q = np.array([2e-5, 0.0004, -0.0003])
    tau = prob(q).contact_gf
    grad = np.empty(3)
    for k, h in enumerate((1e-8, 1e-7, 1e-7)):
        dq = np.zeros(3)
        dq[k] = h
        up = foundation_energy_J(target, prob.pressures(q + dq).depth_m)
        um = foundation_energy_J(target, prob.pressures(q - dq).depth_m)
        grad[k] = (up - um) / (2 * h)
    np.testing.assert_allclose(tau, -grad, rtol=2e-3, atol=1e-3 * np.abs(tau).max())


def test_jacobian_matches_finite_differences(meshes):
    target, casting = meshes
    prob = BlockProblem(target, casting)
    q = np.array([2e-5, 0.0004, -0.0003])
    jac = prob(q).jacobian
    fd = np.empty((3, 3))
    for k, h in enumerate((1e-8, 1e-7, 1e-7)):
        dq = np.zeros(3)
        dq[k] = h
        fd[:, k] = (prob(q + dq).contact_gf - prob(q - dq).contact_gf) / (2 * h)
    np.testing.assert_allclose(jac, fd, rtol=1e-2, atol=1e-3 * np.abs(fd).max())


def test_block_equilibrium_closed_form(meshes):
    target, casting = meshes
    prob = BlockProblem(target, casting)
    k_pa = target.foundation_modulus_Pa
    area = target.areas_m2.sum()
    i_y = (target.centres_m[:, 0] ** 2 * target.areas_m2).sum()
    settings = EquilibriumSettings(force_tolerance_N=1e-3, moment_tolerance_Nm=1e-5,
                                   translation_scale_m=1e-5, rotation_scale_rad=1e-3,
                                   max_step_translation_m=1e-4, max_step_rotation_rad=1e-2)
    ev, report = solve_equilibrium(prob, np.array([1e-6, 0.0, 0.0]), ROT, settings)
    assert report.converged, report.summary()
    assert report.force_residual_N <= 1e-3 and report.moment_residual_Nm <= 1e-5
    tz, rx, ry = ev.q
    assert tz == pytest.approx(LOAD_N * H_M / (k_pa * area), rel=1e-3)
    theta = LOAD_N * OFFSET_M * H_M / (k_pa * i_y)
    assert abs(ry) == pytest.approx(theta, rel=2e-3)
    assert abs(rx) < 1e-3 * theta
    # the loaded side (x = +e) penetrates deeper
    fp = prob.pressures(ev.q)
    x = target.centres_m[:, 0]
    assert fp.depth_m[x > 0].mean() > fp.depth_m[x < 0].mean()
    # contact force balances the load
    np.testing.assert_allclose(ev.contact["total"].force_N, -prob.force, atol=2e-3)


def test_non_convergence_is_reported(meshes):
    target, casting = meshes
    prob = BlockProblem(target, casting)
    settings = EquilibriumSettings(max_iterations=1, force_tolerance_N=1e-6,
                                   moment_tolerance_Nm=1e-8)
    _, report = solve_equilibrium(prob, np.array([1e-6, 0.0, 0.0]), ROT, settings)
    assert not report.converged
    assert report.reason == "max_iterations"
    assert report.force_residual_N > 0
