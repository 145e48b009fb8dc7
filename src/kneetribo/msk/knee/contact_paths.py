"""A solved contact cycle as stage 1's output: surface velocities from the centre-of-pressure
paths, and the reaction carrying the contact split.

The contact cycle is :class:`~kneetribo.msk.knee.contact_split.ContactSplitCycle` (DM's implant
knee under a stage-1 reaction, :func:`~kneetribo.msk.knee.contact_split.solve_contact_cycle`).
:func:`contact_velocities` differentiates each compartment's CoP path over the insert and
over the femoral component; :func:`reaction_with_contact` puts the contact forces (and those
velocities) on the reaction, so that stage 2 (:mod:`kneetribo.chain`) alone turns it into
the compartments' inputs.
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


def reaction_with_contact(reaction, result: ContactSplitCycle, *, velocities: bool = True,
                          cutoff_hz: float | None = 6.0):
    """``reaction`` (a :class:`~kneetribo.cycles.KneeReactionCycle`) carrying the contact
    split ``result`` — as stage 1 writes it on the force-dependent knee — so that stage 2
    (:meth:`kneetribo.chain.KneeTriboChain.compartment_inputs`) takes each compartment's load
    as ``|F|`` of its contact force and, with ``velocities``, the CoP-path surface velocities
    (:func:`contact_velocities`, low-passed at ``cutoff_hz``) instead of the kinematic ones.

    Raises
    ------
    InputError
        If ``result`` does not cover every frame of the cycle, in order.
    """
    from dataclasses import replace

    if len(result.frames) != len(reaction.time_s) or np.any(
            result.frames != np.arange(len(reaction.time_s))):
        raise InputError("the contact result must cover every frame of the cycle, in order")
    extra = {}
    if velocities:
        vel = contact_velocities(result, cutoff_hz)
        extra["contact_velocity_m_per_s"] = {c: np.column_stack(vel[c]) for c in COMPARTMENTS}
    return replace(reaction, contact_force_N={c: result.force_N[c] for c in COMPARTMENTS},
                   contact_converged=np.asarray(result.converged, dtype=bool), **extra)
