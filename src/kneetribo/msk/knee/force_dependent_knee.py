"""The force-dependent knee: muscle recruitment and DM's secondary knee equilibrium, per frame.

Stage 1 first runs the whole-body chain on the subject's scaled model with a 1-DOF knee
(inverse kinematics, inverse dynamics, static optimisation, joint reaction). For every frame
of a cycle this module then solves the muscle forces and DM's five secondary tibiofemoral
coordinates *together*, on DM's implant knee (ligaments and elastic-foundation contact,
:class:`~kneetribo.msk.knee.equilibrium.KneeEquilibrium`), by an outer fixed-point iteration
in the manner of AnyBody's force-dependent kinematics (Andersen et al. 2017) and COMAK
(Smith et al. 2018):

1. secondary equilibrium of ligaments + contact under the load the rest of the body puts on
   the tibia: minus the 1-DOF joint reaction ``JR`` placed on DM's tibia
   (:class:`~kneetribo.msk.knee.contact_split.ReactionFrameMap`, its flexion couple removed) plus
   the change of the muscles' pull on the leg below the knee, ``Σ ΔF_i w_i`` (``w_i`` the
   force and moment of one newton of muscle ``i`` on tibia + foot,
   :class:`~kneetribo.msk.knee.muscle_levers.MuscleLevers`): the knee reaction of the 1-DOF
   model with the muscle forces ``F0 + ΔF`` is ``JR - Σ ΔF_i w_i``;
2. the knee-flexion moment that is left unbalanced about DM's flexion axis at that pose,
   ``τ_p``: the generalized force on ``knee_flex_r`` of ligaments, contact and that load
   (:meth:`~kneetribo.msk.knee.equilibrium.KneeEquilibrium.primary_generalized_forces`;
   the load's forces act at the 1-DOF knee centre, its couples without their flexion
   component, which the muscles' moment arms ``r_i`` about the 1-DOF knee already carry).
   In the 1-DOF model the knee reaction has no moment about its own axis; on DM's implant the
   contact acts at its centre of pressure, and a force at the 1-DOF knee centre has a moment
   about DM's axis;
3. muscle recruitment with the polynomial criterion (:func:`~kneetribo.solvers.recruitment.
   recruit_muscles`, exponent of the settings) from the static-optimisation forces ``F0``,
   keeping every leg coordinate's inverse-dynamics equation (hip ×3, ankle, subtalar, mtp) and
   adding ``-τ_p`` to the knee's: ``Σ ΔF_i r_i,knee = -τ_p``;

repeated until the knee's flexion equation closes, ``|Σ ΔF_i r_i + τ_p| ≤``
:attr:`FdkSettings.flexion_tolerance_Nm`, at a converged secondary equilibrium. A frame that
does not close within :attr:`FdkSettings.max_outer_iterations` is kept, flagged and listed
with the reason.

What this is not (docs/knee_model.md): the patella is not solved (no patellar-button mesh in
the data: the quadriceps act on the tibia through the stage-1 model's patellar path and
coupler), the muscles do not balance the *secondary* equations directly (contact and
ligaments do; COMAK and AnyBody's FDK let the muscles act there too), and the muscles'
moment arms are those of the 1-DOF model at the IK pose (the secondary motion is not fed
back into the muscle paths).

References
----------
.. [1] Andersen MS, de Zee M, Damsgaard M, Nolte D, Rasmussen J (2017). Introduction to
   force-dependent kinematics: theory and application to mandible modeling. J Biomech Eng
   139:091001.
.. [2] Smith CR, Brandon SCE, Thelen DG (2019). Can altered neuromuscular coordination restore
   soft tissue loading patterns in anterior cruciate ligament and menisci deficient knees
   during walking? J Biomech 82:124-133 (COMAK, as in Lenhart et al. 2015).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from kneetribo.io.sto import read_sto
from kneetribo.msk.knee.contact_split import (
    DM_FLEXION_COORDINATE,
    DM_TIBIA_FRAME,
    ContactSplitCycle,
    ReactionFrameMap,
    _cycle_from_rows,
    _flexion_axis_in_tibia,
    _frame_row,
    _retry_from_default,
    remove_axis_component,
)
from kneetribo.msk.knee.equilibrium import KneeEquilibrium, TibiaLoad
from kneetribo.solvers.recruitment import recruit_muscles


@dataclass(frozen=True)
class FdkSettings:
    """Settings of the outer (muscles ↔ secondary equilibrium) iteration.

    Attributes
    ----------
    exponent : float
        Polynomial exponent of the muscle recruitment (the paper's 5).
    flexion_tolerance_Nm : float
        Closure of the knee-flexion equation [N m].
    max_outer_iterations : int
    relaxation : float
        Under-relaxation of the muscle-force update (1 = none); halved automatically when the
        flexion residual grows.
    keep_reaction_flexion_couple : bool
        Keep the 1-DOF reaction's couple about DM's flexion axis in the load (default): the
        walker knee's reaction has no moment about its own, moving axis, so its couple about
        the fixed knee centre is part of its line of action; the flexion equation is closed
        by the muscles here, so nothing needs to be removed.
    """

    exponent: float = 5.0
    flexion_tolerance_Nm: float = 0.5
    max_outer_iterations: int = 15
    relaxation: float = 1.0
    keep_reaction_flexion_couple: bool = True


@dataclass(frozen=True)
class MuscleCycle:
    """Static-optimisation muscle forces and capacities at the cycle's frames.

    Attributes
    ----------
    time_s : (n,)
    muscles : tuple of str
    force_N, capacity_N : (n, m)
        Force and force at full activation (``F / a``, the optimiser's own capacity) [N].
    """

    time_s: np.ndarray
    muscles: tuple[str, ...]
    force_N: np.ndarray
    capacity_N: np.ndarray

    @classmethod
    def from_static_optimization(cls, forces_sto, activations_sto, muscles, time_s):
        """Read OpenSim's ``*_force.sto`` / ``*_activation.sto``, interpolated at ``time_s``."""
        f_tab, a_tab = read_sto(forces_sto), read_sto(activations_sto)
        t = np.asarray(time_s, dtype=float)
        force = np.column_stack([np.interp(t, f_tab.time_s, f_tab.column(m)) for m in muscles])
        act = np.column_stack([np.interp(t, a_tab.time_s, a_tab.column(m)) for m in muscles])
        if np.any(act <= 0):
            raise ValueError(f"{activations_sto}: activations must be > 0 to give capacities")
        return cls(t, tuple(muscles), force, force / act)


@dataclass(frozen=True)
class ForceDependentCycle:
    """A cycle of the force-dependent knee.

    Attributes
    ----------
    contact : ContactSplitCycle
        Contact per compartment, secondary coordinates and residuals (the load of each frame
        includes the re-recruited muscles).
    muscles : tuple of str
    muscle_force_N : (n, m)
        Re-recruited muscle forces [N].
    so_muscle_force_N : (n, m)
        The static-optimisation forces of the 1-DOF knee [N].
    passive_flexion_moment_Nm : (n,)
        ``τ_p`` at the solution [N m] (positive flexing the tibia).
    flexion_residual_Nm : (n,)
        ``Σ ΔF_i r_i + τ_p`` at the solution [N m].
    outer_iterations : (n,) int
    outer_converged : (n,) bool
    """

    contact: ContactSplitCycle
    muscles: tuple[str, ...]
    muscle_force_N: np.ndarray
    so_muscle_force_N: np.ndarray
    passive_flexion_moment_Nm: np.ndarray
    flexion_residual_Nm: np.ndarray
    outer_iterations: np.ndarray
    outer_converged: np.ndarray
    settings: FdkSettings = field(default_factory=FdkSettings)

    @property
    def converged(self) -> np.ndarray:
        return self.contact.converged & self.outer_converged

    def failed_frames(self) -> list[tuple[int, float, str]]:
        """``(frame, time, reason)`` of every frame whose secondary equilibrium or flexion
        equation did not close."""
        out = []
        for j, (f, t) in enumerate(zip(self.contact.frames, self.contact.time_s, strict=True)):
            if not self.contact.converged[j]:
                out.append((int(f), float(t), self.contact.status[j]))
            elif not self.outer_converged[j]:
                out.append((int(f), float(t),
                            f"flexion equation open after {int(self.outer_iterations[j])} "
                            f"outer iterations (|residual| = "
                            f"{abs(self.flexion_residual_Nm[j]):.2f} N m)"))
        return out


def _coupled_load(fmap: ReactionFrameMap, jr_force, jr_moment, muscle_force, muscle_moment,
                  axis, keep_reaction_couple: bool) -> TibiaLoad:
    """The load on DM's tibia: minus the 1-DOF reaction plus the muscles' extra pull below the
    knee, forces at the 1-DOF knee centre. The muscles' flexion couple is left out (their
    moment arms carry it in the flexion equation); the reaction's is kept when
    ``keep_reaction_couple`` (its line of action then stays the 1-DOF joint's), else removed
    as in the uncoupled contact split."""
    f_jr, m_jr = fmap.reaction_in_dm(jr_force, jr_moment)
    f_mu, m_mu = fmap.reaction_in_dm(muscle_force, muscle_moment)
    m_ext = -m_jr if keep_reaction_couple else remove_axis_component(-m_jr, axis)
    m_ext = m_ext + remove_axis_component(m_mu, axis)
    return TibiaLoad(force_N=tuple(map(float, f_mu - f_jr)),
                     point_m=tuple(map(float, fmap.point_m)), body=DM_TIBIA_FRAME,
                     moment_Nm=tuple(map(float, m_ext)))


def _solve_secondary(knee, primary, q, load, retry):
    res = knee.solve(primary, initial=q, load=load)
    status, iters = res.report.reason, res.report.iterations
    if not res.report.converged and retry:
        res, status, iters = _retry_from_default(knee, primary, load, res)
    return res, status, iters


def solve_force_dependent_cycle(
    knee: KneeEquilibrium,
    reaction,
    levers,
    so: MuscleCycle,
    *,
    frame_map: ReactionFrameMap | None = None,
    settings: FdkSettings | None = None,
    frames=None,
    retry: bool = True,
    progress: Callable[[int, int, object], None] | None = None,
) -> ForceDependentCycle:
    """Muscles and DM's secondary knee coordinates together, frame by frame.

    Parameters
    ----------
    knee : KneeEquilibrium
        DM's knee (:meth:`KneeEquilibrium.from_dm`).
    reaction : kneetribo.cycles.KneeReactionCycle
        The stage-1 cycle: the 1-DOF knee's joint reaction (femur on tibia) and pose.
    levers : kneetribo.msk.knee.muscle_levers.MuscleLeverEvaluator
        Moment arms and loads below the knee on the stage-1 model along its IK motion.
    so : MuscleCycle
        Static-optimisation forces and capacities at the cycle's frames (``levers.muscles``).
    frame_map : ReactionFrameMap, optional
    settings : FdkSettings, optional
    frames : sequence of int, optional
        Frames to solve (default all), each warm-started from the previous.
    retry : bool
        Retry a non-converged secondary solve from DM's default pose.
    progress : callable, optional
        ``progress(i, n, row)`` after each frame.
    """
    s = settings or FdkSettings()
    fmap = frame_map or ReactionFrameMap(side=reaction.side)
    if tuple(so.muscles) != tuple(levers.muscles):
        raise ValueError("the static-optimisation muscles and the levers' muscles differ")
    idx = np.arange(len(reaction.time_s)) if frames is None else np.asarray(frames, dtype=int)
    flex = np.asarray(reaction.pose["flexion_angle_rad"], dtype=float)
    suffix = "r" if fmap.side == "right" else "l"
    knee_row = levers.coordinates.index(f"knee_angle_{suffix}")
    n, m = len(idx), len(levers.muscles)
    rows, forces, tau_ps, resid, outer, closed = [], np.zeros((n, m)), [], [], [], []
    q = None
    knee.set_primary({DM_FLEXION_COORDINATE: float(flex[idx[0]])})
    for j, i in enumerate(idx):
        t0 = time.perf_counter()
        primary = {DM_FLEXION_COORDINATE: float(flex[i])}
        lev = levers.evaluate(float(reaction.time_s[i]))
        f0, cap = so.force_N[i], so.capacity_N[i]
        jr_f = np.asarray(reaction.force_N[i], dtype=float)
        jr_m = np.asarray(reaction.moment_Nm[i], dtype=float)
        d_force = np.zeros(m)
        relax = s.relaxation
        last_abs = np.inf
        iters_total = 0
        ok = False
        outer_done = 0
        for _ in range(s.max_outer_iterations):
            outer_done += 1
            axis = _flexion_axis_in_tibia(knee)
            load = _coupled_load(fmap, jr_f, jr_m, d_force @ lev.distal_force_N_per_N,
                                 d_force @ lev.distal_moment_Nm_per_N, axis,
                                 s.keep_reaction_flexion_couple)
            res, status, iters = _solve_secondary(knee, primary, q, load, retry)
            iters_total += iters
            q = np.array([res.coordinates[c] for c in knee.secondary])
            tau_p = knee.primary_generalized_forces(res.evaluation, [DM_FLEXION_COORDINATE],
                                                    load=load)[DM_FLEXION_COORDINATE]
            r_flex = float(lev.moment_arms_m[knee_row] @ d_force + tau_p)
            if abs(r_flex) <= s.flexion_tolerance_Nm and res.report.converged:
                ok = True
                break
            if abs(r_flex) > last_abs:
                relax = max(0.125, 0.5 * relax)
            last_abs = abs(r_flex)
            demand = np.zeros(len(levers.coordinates))
            demand[knee_row] = -tau_p
            rec = recruit_muscles(f0, cap, lev.moment_arms_m, demand, exponent=s.exponent,
                                  initial=f0 + d_force)
            d_force = d_force + relax * (rec.force_N - f0 - d_force)
        row = _frame_row(knee, res, load, status, iters_total, t0)
        rows.append(row)
        forces[j] = f0 + d_force
        tau_ps.append(tau_p)
        resid.append(r_flex)
        outer.append(outer_done)
        closed.append(ok)
        if progress is not None:
            progress(j, n, row)
    contact = _cycle_from_rows(knee, reaction, idx, flex, rows)
    return ForceDependentCycle(
        contact=contact, muscles=tuple(levers.muscles), muscle_force_N=forces,
        so_muscle_force_N=so.force_N[idx], passive_flexion_moment_Nm=np.array(tau_ps),
        flexion_residual_Nm=np.array(resid), outer_iterations=np.array(outer, dtype=int),
        outer_converged=np.array(closed, dtype=bool), settings=s)


__all__ = ["FdkSettings", "ForceDependentCycle", "MuscleCycle", "solve_force_dependent_cycle"]
