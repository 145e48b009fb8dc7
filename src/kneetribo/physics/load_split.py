"""Medial/lateral split of the tibiofemoral contact force from the knee joint reaction.

Pure functions of NumPy arrays (SI units).

Conventions
-----------
The input is the joint reaction of the knee as OpenSim's JointReaction analysis reports it
with ``onBody = child`` and ``inFrame = child``: the force and moment **of the femur on the
tibia**, expressed in the **tibia frame** and taken about the knee joint centre. OpenSim body
frames have ``x`` anterior, ``y`` superior and ``z`` to the subject's right, so ``z`` is
lateral for a right knee and medial for a left knee. A compressive joint force pushes the tibia
down: ``F_y < 0``.

Free body
---------
Two contact forces carry the axial load and the frontal-plane moment: ``F_med`` and ``F_lat``
(compressive, ≥ 0), acting on the tibia along ``−y`` at the two compartments' contact points,
which lie ``d`` apart in ML, ``d/2`` either side of the joint centre. A force ``(0, −F, 0)``
at ``(0, 0, z)`` has the moment ``(z F, 0, 0)`` about the origin, so

- force balance: ``F_med + F_lat = −F_y``;
- moment about ``x`` (frontal plane), right knee (``z_lat = +d/2``, ``z_med = −d/2``):
  ``M_x = (d/2)(F_lat − F_med)``, hence

  ``F_med = −F_y/2 − M_x/d``,  ``F_lat = −F_y/2 + M_x/d``;

- left knee (``z_med = +d/2``): ``M_x = (d/2)(F_med − F_lat)``, hence
  ``F_med = −F_y/2 + M_x/d``.

These are the formulas of OpenCap's ``computeJointLoading`` (Uhlrich et al. 2023, after Lerner
et al. 2015) for the right and left knee. In level walking the ground reaction passes medial
to the knee; its external adduction moment on the shank, ``+e F_GRF`` about ``x`` for a right
knee (medial offset ``e``), is balanced by a femur-on-tibia ``M_x < 0``, which by the formulas
loads the medial compartment, as expected. For a left knee the signs of ``M_x`` flip.

If the moment is reported about a point above or below the contact plane, the ML shear force
``F_z`` contributes to the frontal moment about the contact points: give ``F_z`` and the
height of the contact plane ``h`` relative to the moment's reference point (``y`` of the
contacts, usually negative), and the moment is first transferred to the contact plane,
``M_x ← M_x − h F_z``.

Lift-off
--------
The split assumes both contacts push. When the moment is too large for that (``|M_x| > −F_y
d/2``), one compartment would have to pull: it lifts off, the whole axial load goes to the
other compartment, the flag of the lifted compartment is set, and the part of the moment that
the contacts cannot carry (carried by ligaments in reality) is reported as
``unbalanced_moment_Nm``. When the axial force itself is tensile or zero, both compartments
carry zero and both flags are set. A negative contact force is never returned.

References
----------
Schipplein, O. D., Andriacchi, T. P. (1991). Interaction between active and passive knee
stabilizers during level walking. *J. Orthop. Res.* 9, 113–119.
Winby, C. R., Lloyd, D. G., Besier, T. F., Kirk, T. B. (2009). Muscle and external load
contribution to knee joint contact loads during normal gait. *J. Biomech.* 42, 2294–2300.
Lerner, Z. F., DeMers, M. S., Delp, S. L., Browning, R. C. (2015). How tibiofemoral alignment
and contact locations affect predictions of medial and lateral tibiofemoral contact forces.
*J. Biomech.* 48, 644–650.
Uhlrich, S. D., et al. (2023). OpenCap: human movement dynamics from smartphone videos.
*PLoS Comput. Biol.* 19, e1011462.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from kneetribo.errors import InputError


@dataclass(frozen=True)
class CompartmentLoads:
    """Medial and lateral tibiofemoral contact forces over time (compressive ≥ 0).

    Attributes
    ----------
    medial_N, lateral_N : numpy.ndarray
        Contact force of each compartment [N].
    total_N : numpy.ndarray
        Compressive axial force ``−F_y`` clipped at zero [N]; equals ``medial_N + lateral_N``.
    medial_lift_off, lateral_lift_off : numpy.ndarray of bool
        The compartment would be in tension (or the whole joint is): its force was set to 0.
    unbalanced_moment_Nm : numpy.ndarray
        Frontal moment not carried by the two contacts (0 unless a compartment lifts off)
        [N·m].
    """

    medial_N: np.ndarray
    lateral_N: np.ndarray
    total_N: np.ndarray
    medial_lift_off: np.ndarray
    lateral_lift_off: np.ndarray
    unbalanced_moment_Nm: np.ndarray


def split_medial_lateral(
    axial_force_N: np.ndarray,
    frontal_moment_Nm: np.ndarray,
    condyle_spacing_m: float,
    side: str,
    *,
    ml_force_N: np.ndarray | None = None,
    contact_height_m: float = 0.0,
) -> CompartmentLoads:
    """Split the knee joint reaction into medial and lateral contact forces.

    Parameters
    ----------
    axial_force_N : array_like
        ``F_y`` of the femur on the tibia in the tibia frame [N] (negative in compression).
    frontal_moment_Nm : array_like
        ``M_x`` of the femur on the tibia in the tibia frame, about the joint centre [N·m].
    condyle_spacing_m : float
        ML distance ``d`` between the medial and lateral contact points [m].
    side : {"right", "left"}
        Knee side (fixes whether tibia-frame ``z`` is lateral or medial).
    ml_force_N : array_like, optional
        ``F_z`` of the femur on the tibia [N], needed with a non-zero ``contact_height_m``.
    contact_height_m : float
        ``y`` of the contact plane relative to the moment's reference point [m].

    Returns
    -------
    CompartmentLoads

    Raises
    ------
    InputError
        For a non-positive spacing, an unknown side, non-finite values or mismatched shapes.
    """
    if side not in ("right", "left"):
        raise InputError(f"side must be 'right' or 'left', not {side!r}")
    if not (np.isfinite(condyle_spacing_m) and condyle_spacing_m > 0):
        raise InputError(f"condyle spacing must be positive, not {condyle_spacing_m} m")
    fy = np.asarray(axial_force_N, dtype=float)
    mx = np.asarray(frontal_moment_Nm, dtype=float)
    if fy.shape != mx.shape:
        raise InputError(f"axial force {fy.shape} and frontal moment {mx.shape} differ in shape")
    if contact_height_m != 0.0:
        if ml_force_N is None:
            raise InputError("a contact height needs the ML force F_z to transfer the moment")
        fz = np.asarray(ml_force_N, dtype=float)
        if fz.shape != fy.shape:
            raise InputError(f"ML force {fz.shape} and axial force {fy.shape} differ in shape")
        mx = mx - contact_height_m * fz
    if not (np.all(np.isfinite(fy)) and np.all(np.isfinite(mx))):
        raise InputError("the joint reaction contains NaN or infinite values")

    d = float(condyle_spacing_m)
    total = -fy
    # moment that loads the medial side positive, for either side
    medial_moment = -mx if side == "right" else mx
    medial = 0.5 * total + medial_moment / d
    lateral = 0.5 * total - medial_moment / d

    distracted = total <= 0
    medial_off = (medial < 0) | distracted
    lateral_off = (lateral < 0) | distracted
    carried = np.clip(total, 0.0, None)
    medial_out = np.where(medial_off, 0.0, np.where(lateral_off, carried, medial))
    lateral_out = np.where(lateral_off, 0.0, np.where(medial_off, carried, lateral))
    # the moment the two contacts actually carry, in the medial-positive sense
    carried_moment = 0.5 * d * (medial_out - lateral_out)
    unbalanced = medial_moment - carried_moment
    unbalanced_mx = -unbalanced if side == "right" else unbalanced
    return CompartmentLoads(
        medial_N=medial_out,
        lateral_N=lateral_out,
        total_N=carried,
        medial_lift_off=medial_off,
        lateral_lift_off=lateral_off,
        unbalanced_moment_Nm=np.where(medial_off | lateral_off, unbalanced_mx, 0.0),
    )
