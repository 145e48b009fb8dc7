"""Generalized forces of ligaments, contact and loads on the knee's coordinates (no OpenSim).

The equilibrium residual of the secondary knee coordinates
(:mod:`kneetribo.msk.knee.equilibrium`) is a sum of generalized forces (virtual work, all
conservative except the follower load):

- ligaments: ``tau_lig,k = -sum_i F_i dl_i/dq_k`` (``= -dU_lig/dq_k``) with OpenSim's wrapped
  ``GeometryPath`` lengths (the model keeps its ``Blankevoort1991Ligament`` bundles) and the
  Blankevoort law of :mod:`kneetribo.physics.ligament`; ``dl/dq`` by central differences of
  the lengths (step 1e-5 m / 1e-4 rad), which is the exact gradient of the energy of the
  lengths OpenSim reports (OpenSim's own virtual-power moment arms, ``getLengtheningSpeed``,
  differ by up to 1.5 % on the ellipsoid-wrapped pMC bundles);
- contact: the elastic-foundation pressures of :mod:`kneetribo.physics.elastic_foundation`
  on the insert (target, pressure-carrying) with the femoral component (rigid casting mesh)
  placed by the OpenSim frame transforms. The load on the tibia ``[F; M_O]`` (insert frame,
  moment about its origin) becomes ``tau_k = F . v_k + M_O . omega_k`` with ``(v_k, omega_k)``
  the twist of the insert relative to the femoral component per unit ``q_k`` (insert
  coordinates, central differences of the relative transform);
- a load on the tibia (e.g. the compressive load of a passive sweep along the tibia's long
  axis) by the same twist; coordinate springs ``-k (q - q_rest)``; and given constant
  generalized forces (later: muscles and the inverse-dynamics demand).

Jacobian ``dR/dq_s``: ligaments ``-A diag(dF/dl) A^T - diag(sum_i F_i d2l_i/dq_k2)`` (the
Gauss-Newton term plus the diagonal path curvature, both from the same length differences),
contact ``-G^T J6 G`` with ``J6`` the exact derivative of the contact load for a rigid motion
(:func:`~kneetribo.physics.elastic_foundation.contact_jacobian`) and ``G`` the twists. Missing:
the off-diagonal path curvature and the variation of the twists; when the Levenberg-Marquardt
iteration stalls (:mod:`kneetribo.solvers.equilibrium`) the Jacobian is replaced by central
finite differences of the residual.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from kneetribo.physics.elastic_foundation import ContactLoad, ContactMesh


class EquilibriumError(RuntimeError):
    """The equilibrium problem is set up inconsistently (not a non-converged frame)."""


@dataclass(frozen=True)
class Evaluation:
    """Generalized forces at one ``q_s`` (arrays over the secondary coordinates).

    ``residual = ligament_gf + contact_gf + load_gf + spring_gf + external_gf``; ``jacobian`` its
    (approximate) derivative ``dR/dq_s``. ``contact`` holds the contact loads on the insert
    (insert frame, moments about its origin) per compartment and ``"total"``.
    """

    q: np.ndarray
    residual: np.ndarray
    jacobian: np.ndarray
    ligament_gf: np.ndarray
    contact_gf: np.ndarray
    load_gf: np.ndarray
    spring_gf: np.ndarray
    external_gf: np.ndarray
    ligament_force_N: np.ndarray
    contact: Mapping[str, ContactLoad]
    max_depth_m: float


def _vee_skew(r: np.ndarray) -> np.ndarray:
    """Axial vector of the skew part of a 3x3 matrix (``sin(angle) * axis`` of a rotation)."""
    return 0.5 * np.array([r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1]])


def relative_pose(r_casting, p_casting, r_target, p_target):
    """Pose of the target frame in the casting frame from both poses in ground."""
    r = r_casting.T @ r_target
    p = r_casting.T @ (p_target - p_casting)
    return r, p


def twist_central_difference(pose_plus, pose_minus, pose_0, step: float) -> np.ndarray:
    """Body-frame twist ``[v; omega]`` per unit coordinate from poses at ``q +- step``.

    Poses ``(R, p)`` of the moving frame (target) in the reference frame (casting). The
    increment ``M0^-1 M(q +- h)`` in moving-frame coordinates gives the velocity of the moving
    frame's origin and the angular velocity, both in the moving frame.
    """
    r0, p0 = pose_0
    out = np.empty(6)
    (rp, pp), (rm, pm) = pose_plus, pose_minus
    out[:3] = r0.T @ (pp - pm) / (2.0 * step)
    out[3:] = (_vee_skew(r0.T @ rp) - _vee_skew(r0.T @ rm)) / (2.0 * step)
    return out


def length_derivatives(l_plus, l_minus, l_0, step: float) -> tuple[np.ndarray, np.ndarray]:
    """First and second central differences of the path lengths along one coordinate:
    ``(dl/dq, d2l/dq2)`` per bundle."""
    return (l_plus - l_minus) / (2 * step), (l_plus - 2 * l_0 + l_minus) / step**2


def wrench_generalized_forces(force, moment, twists) -> np.ndarray:
    """``tau_k = F . v_k + M . omega_k`` for a wrench ``(F, M)`` on the moving body.

    ``force`` and ``moment`` (about the moving frame's origin) and the twists ``(n, 6)`` must be
    in the same coordinates (the moving frame's).
    """
    g = np.asarray(twists, dtype=float).reshape(-1, 6)
    return g[:, :3] @ np.asarray(force, dtype=float) + g[:, 3:] @ np.asarray(moment, dtype=float)


def contact_generalized_stiffness(jacobian6, twists) -> np.ndarray:
    """``d tau_contact / d q = -G^T J6 G`` (twist variation neglected).

    ``jacobian6`` is :func:`~kneetribo.physics.elastic_foundation.contact_jacobian` of the load
    on the target for a motion of the casting body (about the target origin); the target
    moving by ``G dq`` relative to the casting body is the casting body moving by ``-G dq``.
    """
    g = np.asarray(twists, dtype=float).reshape(-1, 6)
    return -g @ np.asarray(jacobian6, dtype=float) @ g.T


def ligament_spring_stiffness(moment_arms, curvatures, force, stiffness, spring_k):
    """``dR/dq`` of ligaments and coordinate springs: ``-A diag(dF/dl) A^T
    - diag(sum_i F_i d2l_i/dq_k2) - diag(k)`` (``A``: ``dl/dq``, one row per coordinate)."""
    return (-(moment_arms * stiffness) @ moment_arms.T - np.diag(curvatures @ force)
            - np.diag(spring_k))


def external_generalized_forces(external, secondary: Sequence[str]) -> np.ndarray:
    """Constant generalized forces on ``secondary`` from ``None``, an array in that order or a
    mapping ``{coordinate: value}``."""
    if external is None:
        return np.zeros(len(secondary))
    if isinstance(external, Mapping):
        unknown = set(external) - set(secondary)
        if unknown:
            raise EquilibriumError(f"external forces on unsolved coordinates {unknown}")
        return np.array([float(external.get(c, 0.0)) for c in secondary])
    out = np.asarray(external, dtype=float)
    if out.shape != (len(secondary),):
        raise EquilibriumError(f"external forces need shape ({len(secondary)},)")
    return out


def foundation_energy_J(mesh: ContactMesh, depth_m) -> float:
    """Strain energy of the linear elastic foundation ``sum K d² A / (2 h)`` [J]."""
    d = np.clip(np.asarray(depth_m, dtype=float), 0.0, None)
    return float(0.5 * mesh.foundation_modulus_Pa / mesh.thickness_m * (d * d) @ mesh.areas_m2)


def path_wrench_on_bodies(points_m, bodies: Sequence[str], tension_N: float,
                          on_bodies, origin_m) -> tuple[np.ndarray, np.ndarray]:
    """Force and moment of one tensioned path on a set of bodies (all vectors in one frame).

    As OpenSim's ``GeometryPath::addInEquivalentForces``: wherever two consecutive points of
    the current path lie on different bodies, the tension pulls each point toward the other.
    Only the points on a body of ``on_bodies`` count, and only where the neighbouring point is
    *not* in the set (a segment between two bodies of the set is internal to it). With
    ``on_bodies = {tibia}`` this is the load on the tibia; with all the bodies distal to the
    knee it is the load a muscle puts on the leg below the knee (a gastrocnemius pulls on the
    calcaneus).

    Parameters
    ----------
    points_m : (n, 3) array
        Current path points (wrap points included) [m].
    bodies : sequence of str
        Base body of each point.
    tension_N : float
    on_bodies : collection of str
    origin_m : (3,) array
        Point about which the moment is taken [m].

    Returns
    -------
    force_N, moment_Nm : (3,) arrays
    """
    pts = np.asarray(points_m, dtype=float)
    origin = np.asarray(origin_m, dtype=float)
    on = set(on_bodies)
    force = np.zeros(3)
    moment = np.zeros(3)
    for k in range(len(pts) - 1):
        a, b = bodies[k], bodies[k + 1]
        if a == b or ((a in on) == (b in on)):
            continue
        d = pts[k + 1] - pts[k]
        norm = np.linalg.norm(d)
        if not norm > 0:
            continue
        u = d / norm
        idx, direction = (k, u) if a in on else (k + 1, -u)
        f = tension_N * direction
        force += f
        moment += np.cross(pts[idx] - origin, f)
    return force, moment
