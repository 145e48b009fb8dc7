"""Stage 2 from a solved contact cycle: surface velocities from the centre-of-pressure paths
and the per-compartment inputs of the lubrication chain.

The contact cycle is :class:`~kneetribo.msk.knee.contact_split.ContactSplitCycle` (DM's implant
knee under a stage-1 reaction, :func:`~kneetribo.msk.knee.contact_split.solve_contact_cycle`).
:func:`contact_velocities` differentiates each compartment's CoP path over the insert and
over the femoral component; :func:`contact_compartment_inputs` pairs those velocities (or the
chain's kinematic ones) with the compartment loads from the contact.
"""

from __future__ import annotations

import numpy as np

from kneetribo.errors import InputError
from kneetribo.msk.knee.contact_split import COMPARTMENTS, ContactSplitCycle


def bridge_gaps(t: np.ndarray, x: np.ndarray) -> np.ndarray:
    """``x`` (frames first) with its non-finite frames linearly interpolated from the finite
    ones, periodically over the cycle ``t`` (a gap at the end is bridged to the start).
    Unchanged when every frame is finite or none is."""
    x = np.asarray(x, dtype=float)
    ok = np.all(np.isfinite(x.reshape(len(t), -1)), axis=1)
    if ok.all() or not ok.any():
        return x
    period = t[-1] - t[0]
    known = t[ok]
    # one period's copies on both sides make the interpolation periodic
    tt = np.concatenate([known - period, known, known + period])
    flat = x.reshape(len(t), -1)
    out = flat.copy()
    for j in range(flat.shape[1]):
        values = flat[ok, j]
        out[~ok, j] = np.interp(t[~ok], tt, np.concatenate([values, values, values]))
    return out.reshape(x.shape)


def contact_velocities(result: ContactSplitCycle, cutoff_hz: float | None = 6.0):
    """Sagittal surface velocities per compartment from the CoP paths (periodic cycle).

    ``s`` is the CoP along the tibia's anterior axis: ``u_tib = −ṡ`` (the tibia at rest in
    its own frame, the contact point moving over it). Over the femur the CoP moves at
    ``w = d/dt(c_f)`` in the femoral-component frame; the femoral surface relative to the
    contact point moves at ``−w``, expressed in the insert frame at that instant and projected
    on the tibia's anterior axis: ``u_fem = −(Rᵀ w) · a``. Pure rolling gives
    ``u_fem = u_tib``; a femur spinning in place (fixed tibial contact) gives ``u_tib = 0``.
    Both positive anterior, as :mod:`kneetribo.physics.contact_kinematics`.

    Where a compartment carries no load (lift-off) its CoP is undefined: the paths are bridged
    there linearly, over the cycle's end if need be (:func:`bridge_gaps`), so that the filter
    does not spread the gap over the whole cycle.

    Returns
    -------
    dict
        ``{compartment: (u_fem, u_tib)}`` [m/s]; NaN only for a compartment never in contact.
    """
    from kneetribo.physics.contact_kinematics import lowpass_and_differentiate

    t = result.time_s
    out = {}
    for c in COMPARTMENTS:
        s_path = bridge_gaps(t, result.cop_ap_m[c])
        f_path = bridge_gaps(t, result.cop_femur_m[c].T)
        _, s_dot = lowpass_and_differentiate(t, s_path, cutoff_hz, periodic=True)
        _, w = lowpass_and_differentiate(t, f_path, cutoff_hz, periodic=True)
        w_ins = np.einsum("nji,jn->ni", result.implant_rotation, w)  # R^T w per frame
        u_fem = -(w_ins @ result.anterior_in_insert)
        out[c] = (u_fem, -s_dot)
    return out


def contact_compartment_inputs(chain, reaction, result: ContactSplitCycle, *,
                               velocities: str = "contact"):
    """Stage-2 :class:`~kneetribo.cycles.CompartmentInputs` with the loads from the contact.

    Loads: ``|F|`` of each compartment's contact force (all frames of the cycle must have
    been solved; non-converged frames are used as solved — check
    :meth:`ContactSplitCycle.failed_frames`). Velocities: ``"contact"`` from the CoP paths
    (:func:`contact_velocities`, filtered at the chain's ``kinematics_cutoff_hz``) or
    ``"kinematic"``, the chain's own ones from the knee pose and the condyle radii. Loads
    below the chain's floor are raised to it and counted in ``lift_off_fraction``.
    """
    from kneetribo.cycles import CompartmentCycle, CompartmentInputs

    if len(result.frames) != len(reaction.time_s) or np.any(
            result.frames != np.arange(len(reaction.time_s))):
        raise InputError("the contact result must cover every frame of the cycle, in order")
    if velocities == "kinematic":
        kin = chain.compartment_inputs(reaction)
        vel = {c: (kin.compartment(c).u_fem_m_per_s, kin.compartment(c).u_tib_m_per_s)
               for c in COMPARTMENTS}
    elif velocities == "contact":
        vel = contact_velocities(result, chain.kinematics_cutoff_hz)
    else:
        raise InputError(f"velocities must be 'contact' or 'kinematic', not {velocities!r}")
    cycles, lifted = {}, {}
    total = np.zeros(len(result.time_s))
    for c in COMPARTMENTS:
        load = result.force_magnitude_N(c)
        total = total + load
        cycles[c], lifted[c] = CompartmentCycle(
            result.time_s, load, np.asarray(vel[c][0], dtype=float),
            np.asarray(vel[c][1], dtype=float)).with_load_floor(chain.minimum_load_N)
    return CompartmentInputs(medial=cycles["medial"], lateral=cycles["lateral"],
                             knee_force_total_N=total, body_mass_kg=reaction.body_mass_kg,
                             lift_off_fraction=lifted,
                             source=f"{result.source} (contact split, {velocities} velocities)")
