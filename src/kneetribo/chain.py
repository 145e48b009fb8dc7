"""The multiscale chain, stage by stage: gait → knee reaction → compartments → mixed EHL.

:class:`KneeTriboChain` is the one object that joins the three scales (after pvlib's
``ModelChain``): it holds the implant geometry, the tribo-contact parameters and the
musculoskeletal settings, and has an entry point per stage, so a user can start wherever
their data start:

- :meth:`KneeTriboChain.run_gait_trial` — marker trajectories (+ force plates) through
  OpenSim (stage 1, needs the ``msk`` extra) to one :class:`KneeReactionCycle` per cycle;
- :meth:`KneeTriboChain.compartment_inputs` — a knee joint reaction and kinematics (stage 1
  output, or another tool's) to both compartments' loads and surface velocities (stage 2);
- :meth:`KneeTriboChain.run_compartment` — one compartment's loads and velocities ("bring
  your own loads", e.g. exported from AnyBody, read by
  :func:`kneetribo.io.cycle_files.read_loads_csv`)
  through the transient mixed-EHL solver (stage 3);
- :meth:`KneeTriboChain.run_cycle` — stages 2 and 3 for one cycle, both compartments,
  returning a :class:`ChainCycleResult`.

Nothing here imports OpenSim at import time; stage 1 loads it when called.

References
----------
Rothammer B., Wolf A., Winkler A., Schulte-Hubbert F., Bartz M., Wartzack S., Miehling J.,
Marian M. (2023). Subject-specific tribo-contact conditions in total knee replacements: a
simulation framework across scales. *Biomech. Model. Mechanobiol.* (the reference paper).
Holmgren W. F., Hansen C. W., Mikofski M. A. (2018). pvlib python. *J. Open Source Softw.* 3,
884 (the ModelChain design).
"""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from kneetribo.cycles import (
    COMPARTMENTS,
    CompartmentCycle,
    CompartmentInputs,
    KneeReactionCycle,
)
from kneetribo.errors import InputError
from kneetribo.parameters import NUMERICS
from kneetribo.physics import contact_kinematics as ck
from kneetribo.physics.load_split import split_medial_lateral
from kneetribo.stages.implant import ImplantGeometry
from kneetribo.stages.tribo import TriboContactResult, TriboContactStage


@dataclass(frozen=True)
class ChainCycleResult:
    """Stages 2 and 3 of one gait cycle.

    Attributes
    ----------
    inputs : CompartmentInputs
    tribo : dict of str to TriboContactResult
        Per compartment (a run that stopped early has ``solution.completed = False``).
    reaction : KneeReactionCycle or None
        The stage-1 input, when the cycle started from one.
    """

    inputs: CompartmentInputs
    tribo: dict[str, TriboContactResult]
    reaction: KneeReactionCycle | None = None


# ------------------------------------------------------------------------------------------
# the chain


@dataclass(frozen=True)
class KneeTriboChain:
    """Implant, tribology and musculoskeletal settings, with an entry point per stage.

    Attributes
    ----------
    implant : ImplantGeometry
        Radii, contact lengths and condyle spacing per compartment (stage 2).
    tribo : TriboContactStage
        Materials, lubricant, roughness, asperity set and solver settings (stage 3); its
        radii are replaced by the implant's per compartment.
    msk_settings : kneetribo.msk.pipeline.MskSettings or None
        Stage-1 settings (defaults when None).
    kinematics_cutoff_hz : float or None
        Low-pass cut-off of the knee pose before differentiation [Hz].
    minimum_load_N : float
        Floor of each compartment's force in stage 3 [N]: the EHL model needs a positive
        load, and a compartment the split lifts off still touches under the ligaments'
        preload; samples raised to it are counted in ``lift_off_fraction``.
    wear : kneetribo.stages.wear.WearStage or None
        The wear stage (stage 4); None: no wear (it needs a wear factor, which has no
        default).
    """

    implant: ImplantGeometry
    tribo: TriboContactStage = field(default_factory=TriboContactStage)
    msk_settings: Any = None
    kinematics_cutoff_hz: float | None = NUMERICS["kinematics_cutoff_hz"]
    minimum_load_N: float = NUMERICS["minimum_load_N"]
    wear: Any = None

    # ---------------------------------------------------------------- stage 1

    def run_gait_trial(
        self,
        trial: str | os.PathLike,
        *,
        mass_kg: float,
        out_dir: str | os.PathLike,
        progress: Callable[[str], None] | None = None,
        **msk_options: Any,
    ) -> list[KneeReactionCycle]:
        """Stage 1: OpenSim from a marker trial to one knee reaction per gait cycle.

        ``msk_options`` are those of :func:`kneetribo.msk.inputs.inputs_from_options`
        (``grf_file``, ``external_loads_file``, ``static_trc``, ``height_m``, …) and
        ``cache_dir`` of :func:`kneetribo.msk.pipeline.run_msk`. The per-cycle files it
        writes are read back, so the result is the same as from a later
        :func:`kneetribo.io.cycle_files.read_stage1_cycle`.
        """
        from kneetribo.msk.pipeline import MskSettings, inputs_from_options, run_msk

        settings = self.msk_settings or MskSettings(side=self.implant.side)
        run = {k: msk_options.pop(k) for k in ("cache_dir",) if k in msk_options}
        if progress is not None:
            run["progress"] = progress
        inputs, ground = inputs_from_options(trial_trc=trial, mass_kg=mass_kg, **msk_options)
        result = run_msk(inputs, ground, out_dir=out_dir, settings=settings, **run)
        from kneetribo.io.cycle_files import read_stage1_cycle

        return [read_stage1_cycle(p) for p in result.cycle_files()]

    # ---------------------------------------------------------------- stage 2

    def compartment_inputs(self, reaction: KneeReactionCycle) -> CompartmentInputs:
        """Stage 2: split the reaction and compute the contact velocities.

        The axial force and the frontal moment are split over the two compartments
        (:func:`kneetribo.physics.load_split.split_medial_lateral`, spacing ``d`` of the
        implant) — or, when the cycle carries stage 1's contact split
        (``reaction.contact_force_N``), each compartment's load is ``|F|`` of its contact
        force (``CompartmentInputs.knee_split`` says which). The surface velocities come
        from the contact's centre-of-pressure paths when the cycle carries them
        (``reaction.contact_velocity_m_per_s``, the force-dependent knee), else from the knee
        pose and the condyle radii (single-circle rolling model,
        :func:`kneetribo.physics.contact_kinematics.contact_kinematics`), filtered as one
        periodic cycle.
        """
        if reaction.side != self.implant.side:
            raise InputError(
                f"{reaction.source}: a {reaction.side} knee cannot use the implant geometry "
                f"of a {self.implant.side} knee"
            )
        loads = self._compartment_loads(reaction)
        # The cycle's first and last samples are the same phase (heel strikes).
        pose = ck.knee_pose_from_clinical(
            reaction.time_s,
            reaction.pose["flexion_angle_rad"],
            reaction.pose["adduction_rad"],
            reaction.pose["internal_rotation_rad"],
            reaction.pose["anterior_m"],
            reaction.pose["superior_m"],
            reaction.pose["lateral_m"],
            cutoff_hz=self.kinematics_cutoff_hz,
            periodic=True,
        )
        kin = ck.contact_kinematics(
            pose,
            femur_radius_m=tuple(self.implant.femur_radius_m(c) for c in COMPARTMENTS),
            condyle_spacing_m=self.implant.condyle_spacing_m,
        )
        from_contact = reaction.contact_velocity_m_per_s is not None
        cycles, lifted = {}, {}
        for c in COMPARTMENTS:
            load = loads[c]
            if from_contact:
                u_fem, u_tib = np.asarray(reaction.contact_velocity_m_per_s[c], dtype=float).T
            else:
                k = getattr(kin, c)
                u_fem, u_tib = k.u_fem_m_per_s, k.u_tib_m_per_s
            cycles[c], lifted[c] = CompartmentCycle(
                reaction.time_s, load, u_fem, u_tib).with_load_floor(self.minimum_load_N)
        velocities = "contact-path" if from_contact else "kinematic"
        return CompartmentInputs(
            medial=cycles["medial"],
            lateral=cycles["lateral"],
            knee_force_total_N=loads["medial"] + loads["lateral"],
            body_mass_kg=reaction.body_mass_kg,
            lift_off_fraction=lifted,
            source=f"{reaction.source} ({reaction.knee_split} split, {velocities} velocities)",
            knee_split=reaction.knee_split,
            contact_ap_m=(reaction.contact_cop_ap_m if reaction.contact_cop_ap_m is not None
                          else {c: getattr(kin, c).contact_ap_m for c in COMPARTMENTS}),
            ie_rotation_rad=reaction.contact_ie_rotation_rad,
        )

    def _compartment_loads(self, reaction: KneeReactionCycle) -> dict[str, np.ndarray]:
        """Per compartment the load [N]: ``|F|`` of the contact split when the cycle has
        one, else the free-body split of the axial force and frontal moment."""
        if reaction.contact_force_N is not None:
            return {
                c: np.linalg.norm(np.asarray(reaction.contact_force_N[c], dtype=float), axis=1)
                for c in COMPARTMENTS
            }
        split = split_medial_lateral(
            reaction.force_N[:, 1],
            reaction.moment_Nm[:, 0],
            self.implant.condyle_spacing_m,
            reaction.side,
        )
        return {c: getattr(split, f"{c}_N") for c in COMPARTMENTS}

    # ---------------------------------------------------------------- stage 3

    def compartment_stage(self, compartment: str) -> TriboContactStage:
        """The tribo-contact parameters with this compartment's radii."""
        if compartment not in COMPARTMENTS:
            raise InputError(f"compartment must be one of {COMPARTMENTS}, not {compartment!r}")
        return replace(
            self.tribo,
            femur_radius_m=self.implant.femur_radius_m(compartment),
            tibia_radius_m=self.implant.tibia_radius_m(compartment),
        )

    def run_compartment(
        self,
        inputs: CompartmentInputs,
        compartment: str,
        progress: Callable[[float], None] | None = None,
    ) -> TriboContactResult:
        """Stage 3: one compartment's transient mixed-EHL run over the cycle.

        A run the solver cannot finish is returned with the steps it accepted
        (``solution.completed = False``, ``solution.status`` and ``solution.message``), never
        lost.
        """
        stage = self.compartment_stage(compartment)
        cycle = inputs.compartment(compartment)
        cycle = replace(cycle, load_N=np.maximum(cycle.load_N, self.minimum_load_N))
        length = self.implant.contact_length_m(compartment)
        return stage.run(cycle, length, progress=progress)

    # ---------------------------------------------------------------- stage 4

    def run_wear(self, inputs: CompartmentInputs, compartment: str, tribo: TriboContactResult):
        """Stage 4: the compartment's wear over the cycle (needs :attr:`wear`).

        The contact path on the insert is stage 2's contact point (``inputs.contact_ap_m``;
        for given loads, ``s(t) = -∫ u_tib dt`` from heel strike, a path relative to its
        start); the cross-shear kinematics are the cycle's IE rotation when it carries one.
        """
        from scipy.integrate import cumulative_trapezoid

        from kneetribo.stages.wear import CrossShearKinematics

        if self.wear is None:
            raise InputError("no wear stage: set a wear factor (study [wear] section)")
        t = inputs.time_s
        if inputs.contact_ap_m is not None:
            s = inputs.contact_ap_m[compartment]
        else:
            s = -cumulative_trapezoid(inputs.compartment(compartment).u_tib_m_per_s, t, initial=0)
        kinematics = (
            None
            if inputs.ie_rotation_rad is None
            else CrossShearKinematics(t, inputs.ie_rotation_rad, "the contact split's knee_rot_r")
        )
        return self.wear.run(tribo, contact_position_m=(t, s), kinematics=kinematics)

    def run_cycle(self, source: KneeReactionCycle | CompartmentInputs) -> ChainCycleResult:
        """Stages 2 (if given a reaction) and 3 for both compartments of one cycle."""
        reaction = source if isinstance(source, KneeReactionCycle) else None
        inputs = self.compartment_inputs(source) if reaction is not None else source
        tribo = {c: self.run_compartment(inputs, c) for c in COMPARTMENTS}
        return ChainCycleResult(inputs=inputs, tribo=tribo, reaction=reaction)


# ------------------------------------------------------------------------------------------
# per-cycle summary on the gait-cycle axis


def cycle_percent_summary(
    result: TriboContactResult, inputs: CompartmentCycle, percent: np.ndarray
) -> dict[str, np.ndarray]:
    """A compartment's inputs and contact results on the gait-cycle axis (0–100 %).

    The solver's own (adaptive) time steps are interpolated linearly to the cycle points;
    points a stopped run did not reach are NaN.

    Returns
    -------
    dict
        Keys named as the study dataset's variables (docs/results.md), SI units.
    """
    t0, t1 = float(inputs.time_s[0]), float(inputs.time_s[-1])
    t = t0 + (t1 - t0) * np.asarray(percent, dtype=float) / 100.0
    sol = result.solution
    reached = t <= sol.time_s[-1] + 1e-12

    def at(values):
        out = np.interp(t, sol.time_s, values)
        return np.where(reached, out, np.nan)

    s = sol.summary
    return {
        "contact_load_N": np.interp(t, inputs.time_s, inputs.load_N),
        "femur_velocity_m_per_s": np.interp(t, inputs.time_s, inputs.u_fem_m_per_s),
        "tibia_velocity_m_per_s": np.interp(t, inputs.time_s, inputs.u_tib_m_per_s),
        "entrainment_velocity_m_per_s": np.interp(
            t, inputs.time_s, inputs.entrainment_velocity_m_per_s
        ),
        "sliding_velocity_m_per_s": np.interp(t, inputs.time_s, inputs.sliding_velocity_m_per_s),
        "max_total_pressure_Pa": at(s.max_total_pressure_Pa),
        "film_parameter_min": at(s.film_parameter_min),
        "film_parameter_central": at(s.film_parameter_central),
        "min_film_thickness_m": at(s.min_film_thickness_m),
        "asperity_load_share": at(s.asperity_load_share),
    }
