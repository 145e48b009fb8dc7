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
  your own loads", e.g. exported from AnyBody, read by :meth:`CompartmentInputs.from_csv`)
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
from pathlib import Path
from typing import Any

import numpy as np

from kneetribo.cycles import COMPARTMENTS, CompartmentCycle
from kneetribo.errors import InputError
from kneetribo.parameters import NUMERICS
from kneetribo.physics import contact_kinematics as ck
from kneetribo.physics.load_split import split_medial_lateral
from kneetribo.stages.implant import ImplantGeometry
from kneetribo.stages.tribo import TriboContactResult, TriboContactStage

#: The clinical pose of the femur in the tibia's knee frame, as keyword names of
#: :func:`kneetribo.physics.contact_kinematics.knee_pose_from_clinical` (flexion first).
POSE_KEYS = (
    "flexion_angle_rad",
    "adduction_rad",
    "internal_rotation_rad",
    "anterior_m",
    "superior_m",
    "lateral_m",
)

#: Column names of the bring-your-own-loads CSV (one row per time sample).
LOADS_CSV_COLUMNS = ("time_s",) + tuple(
    f"{c}_{q}" for c in COMPARTMENTS for q in ("load_N", "u_fem_m_per_s", "u_tib_m_per_s")
)


# ------------------------------------------------------------------------------------------
# data objects


@dataclass(frozen=True)
class KneeReactionCycle:
    """Stage-1 output for one gait cycle: the knee joint reaction and the knee pose.

    Attributes
    ----------
    time_s : numpy.ndarray, shape (n,)
        Sample times, heel strike to heel strike [s].
    force_N : numpy.ndarray, shape (n, 3)
        Force of the femur on the tibia, tibia frame (x anterior, y superior, z right) [N].
    moment_Nm : numpy.ndarray, shape (n, 3)
        Moment of the femur on the tibia about the knee centre, tibia frame [N·m].
    side : {"right", "left"}
    body_mass_kg : float
    pose : dict of str to numpy.ndarray
        The clinical pose (:data:`POSE_KEYS`; rad and m) at ``time_s``.
    source : str
        Where the cycle comes from (file, cycle number).
    contact_force_N : dict of str to numpy.ndarray, optional
        Per compartment (``medial``, ``lateral``) the contact force vector on the insert at
        ``time_s``, shape (n, 3) [N], when stage 1 ran the force-dependent knee
        (``MskSettings.knee_model = "force-dependent"``); stage 2 then uses ``|F|`` instead
        of the free-body split.
    contact_converged : numpy.ndarray, optional
        Per sample, whether the contact equilibrium converged.
    contact_velocity_m_per_s : dict of str to numpy.ndarray, optional
        Per compartment ``(n, 2)``: the femoral and tibial surface velocities from the
        centre-of-pressure paths of the contact (``u_fem``, ``u_tib``, positive anterior;
        :func:`kneetribo.msk.knee.contact_paths.contact_velocities`) [m/s]; stage 2 uses them
        instead of the single-circle rolling model.
    contact_cop_ap_m : dict of str to numpy.ndarray, optional
        Per compartment the centre of pressure along the tibia's anterior axis from the
        insert origin [m] (the contact path on the insert, for the wear map).
    contact_ie_rotation_rad : numpy.ndarray, optional
        The solved internal rotation of DM's knee (``contact_knee_rot_r_rad`` of the cycle
        file) at ``time_s``: the secondary kinematics for cross-shear
        (:class:`kneetribo.stages.wear.CrossShearKinematics`).
    """

    time_s: np.ndarray
    force_N: np.ndarray
    moment_Nm: np.ndarray
    side: str
    body_mass_kg: float
    pose: dict[str, np.ndarray]
    source: str = ""
    contact_force_N: dict[str, np.ndarray] | None = None
    contact_converged: np.ndarray | None = None
    contact_velocity_m_per_s: dict[str, np.ndarray] | None = None
    contact_cop_ap_m: dict[str, np.ndarray] | None = None
    contact_ie_rotation_rad: np.ndarray | None = None

    @property
    def knee_split(self) -> str:
        """``"contact"`` when the cycle carries contact loads, else ``"free-body"``."""
        return "free-body" if self.contact_force_N is None else "contact"

    def __post_init__(self) -> None:
        n = len(self.time_s)
        if n < 3 or np.any(np.diff(self.time_s) <= 0):
            raise InputError(f"{self.source}: time must increase strictly over ≥ 3 samples")
        for name in ("force_N", "moment_Nm"):
            if np.shape(getattr(self, name)) != (n, 3):
                raise InputError(f"{self.source}: {name} must have shape ({n}, 3)")
        missing = [k for k in POSE_KEYS if k not in self.pose]
        if missing:
            raise InputError(f"{self.source}: knee pose lacks {', '.join(missing)}")
        if not self.body_mass_kg > 0:
            raise InputError(f"{self.source}: body mass must be positive [kg]")

    @classmethod
    def from_msk_netcdf(cls, path: str | os.PathLike) -> KneeReactionCycle:
        """Read a per-cycle file of :func:`kneetribo.msk.pipeline.run_msk`."""
        import xarray as xr

        path = Path(path)
        try:
            with xr.open_dataset(path) as ds:
                ds = ds.load()
        except (OSError, ValueError) as exc:
            raise InputError(f"{path}: cannot read the stage-1 cycle file ({exc})") from None
        needed = [f"knee_force_{a}" for a in "xyz"] + [f"knee_pose_{k}" for k in POSE_KEYS]
        missing = [v for v in needed + ["time_s"] if v not in ds]
        if missing:
            raise InputError(
                f"{path}: not a stage-1 cycle file of this kneetribo version: lacks "
                f"{', '.join(missing)} (rerun `kneetribo msk`)"
            )
        return cls(
            time_s=ds["time_s"].values,
            force_N=np.column_stack([ds[f"knee_force_{a}"].values for a in "xyz"]),
            moment_Nm=np.column_stack([ds[f"knee_moment_{a}"].values for a in "xyz"]),
            side=str(ds.attrs["side"]),
            body_mass_kg=float(ds.attrs["mass_kg"]),
            pose={k: ds[f"knee_pose_{k}"].values for k in POSE_KEYS},
            source=f"{path} (cycle {ds.attrs.get('cycle', '?')})",
            **_contact_loads(ds),
        )


def _contact_loads(ds) -> dict:
    """The contact split of a stage-1 cycle file, when it has one (keyword arguments)."""
    names = [f"contact_force_{c}_{a}_N" for c in COMPARTMENTS for a in "xyz"]
    if not all(n in ds for n in names):
        return {}
    force = {
        c: np.column_stack([ds[f"contact_force_{c}_{a}_N"].values for a in "xyz"])
        for c in COMPARTMENTS
    }
    converged = ds["contact_converged"].values > 0.5 if "contact_converged" in ds else None
    rotation = ds["contact_knee_rot_r_rad"].values if "contact_knee_rot_r_rad" in ds else None
    out = {"contact_force_N": force, "contact_converged": converged,
           "contact_ie_rotation_rad": rotation}
    speeds = [f"contact_{w}_{c}_m_per_s" for c in COMPARTMENTS for w in ("u_fem", "u_tib")]
    if all(n in ds for n in speeds):
        out["contact_velocity_m_per_s"] = {
            c: np.column_stack([ds[f"contact_{w}_{c}_m_per_s"].values
                                for w in ("u_fem", "u_tib")])
            for c in COMPARTMENTS
        }
    if all(f"contact_cop_ap_{c}_m" in ds for c in COMPARTMENTS):
        out["contact_cop_ap_m"] = {c: ds[f"contact_cop_ap_{c}_m"].values for c in COMPARTMENTS}
    return out


@dataclass(frozen=True)
class CompartmentInputs:
    """Stage-2 output for one cycle: both compartments' loads and surface velocities.

    Attributes
    ----------
    medial, lateral : CompartmentCycle
        Contact force [N] and femoral/tibial surface velocities [m/s] (positive anterior).
    knee_force_total_N : numpy.ndarray
        Sum of the two compartment forces before any floor was applied [N].
    body_mass_kg : float or None
    lift_off_fraction : dict
        Per compartment, the fraction of samples whose force was below the load floor
        ``minimum_load_N`` (a split that put the compartment in tension, or a given load
        under the floor) and was raised to it: stage 3 ran those samples at the floor.
    source : str
    knee_split : str
        Where the loads come from: ``"free-body"`` (the reaction split over the condyle
        spacing), ``"contact"`` (stage 1's contact split on DM's implant knee) or ``"given"``
        (read or built elsewhere).
    contact_ap_m : dict of str to numpy.ndarray, optional
        Per compartment, the contact point's AP position on the insert (tibia frame) at
        ``time_s`` [m], from stage 2's kinematics; None for given loads.
    ie_rotation_rad : numpy.ndarray, optional
        The femur's internal–external rotation on the insert at ``time_s`` [rad] when the
        cycle carries secondary kinematics (the contact split), for cross-shear.
    """

    medial: CompartmentCycle
    lateral: CompartmentCycle
    knee_force_total_N: np.ndarray
    body_mass_kg: float | None = None
    lift_off_fraction: dict[str, float] = field(default_factory=dict)
    source: str = ""
    knee_split: str = "given"
    contact_ap_m: dict[str, np.ndarray] | None = None
    ie_rotation_rad: np.ndarray | None = None

    def compartment(self, name: str) -> CompartmentCycle:
        """The named compartment's cycle."""
        if name not in COMPARTMENTS:
            raise InputError(f"compartment must be one of {COMPARTMENTS}, not {name!r}")
        return getattr(self, name)

    @property
    def time_s(self) -> np.ndarray:
        return self.medial.time_s

    @classmethod
    def from_csv(
        cls,
        path: str | os.PathLike,
        body_mass_kg: float | None = None,
        minimum_load_N: float = NUMERICS["minimum_load_N"],
    ):
        """Read a bring-your-own-loads CSV (columns :data:`LOADS_CSV_COLUMNS`, any order).

        Loads below ``minimum_load_N`` (the chain's floor; give the chain's own value when it
        is not the default) are raised to it, as stage 3 runs them, and counted per
        compartment in :attr:`lift_off_fraction`; ``knee_force_total_N`` is the sum of the
        loads as read.

        Raises
        ------
        InputError
            Naming the file, row (header = row 1) and column for a missing column, a
            non-number, a non-increasing time or a negative load.
        """
        from kneetribo.io.contact_inputs import read_numeric_columns

        path = Path(path)
        data = read_numeric_columns(path, LOADS_CSV_COLUMNS, min_rows=3)
        t = data["time_s"]
        cycles, lifted = {}, {}
        for c in COMPARTMENTS:
            load = data[f"{c}_load_N"]
            neg = np.flatnonzero(load < 0)
            if neg.size:
                raise InputError(
                    f"{path}, row {neg[0] + 2}, column {c}_load_N: a contact force cannot be "
                    f"negative ({load[neg[0]]:g} N)"
                )
            cycles[c], lifted[c] = CompartmentCycle(
                t, load, data[f"{c}_u_fem_m_per_s"], data[f"{c}_u_tib_m_per_s"]
            ).with_load_floor(minimum_load_N)
        return cls(
            medial=cycles["medial"],
            lateral=cycles["lateral"],
            knee_force_total_N=data["medial_load_N"] + data["lateral_load_N"],
            body_mass_kg=body_mass_kg,
            lift_off_fraction=lifted,
            source=str(path),
        )

    def to_csv(self, path: str | os.PathLike) -> Path:
        """Write the bring-your-own-loads CSV that :meth:`from_csv` reads."""
        from kneetribo.io.atomic import atomic_write_text

        cols = [self.time_s]
        for c in COMPARTMENTS:
            cyc = self.compartment(c)
            cols += [cyc.load_N, cyc.u_fem_m_per_s, cyc.u_tib_m_per_s]
        lines = [",".join(LOADS_CSV_COLUMNS)]
        lines += [",".join(f"{v:.10g}" for v in row) for row in np.column_stack(cols)]
        return atomic_write_text(Path(path), "\n".join(lines) + "\n")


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
        :meth:`KneeReactionCycle.from_msk_netcdf`.
        """
        from kneetribo.msk.pipeline import MskSettings, inputs_from_options, run_msk

        settings = self.msk_settings or MskSettings(side=self.implant.side)
        run = {k: msk_options.pop(k) for k in ("cache_dir",) if k in msk_options}
        if progress is not None:
            run["progress"] = progress
        inputs, ground = inputs_from_options(trial_trc=trial, mass_kg=mass_kg, **msk_options)
        result = run_msk(inputs, ground, out_dir=out_dir, settings=settings, **run)
        return [KneeReactionCycle.from_msk_netcdf(p) for p in result.cycle_files()]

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
            low = load < self.minimum_load_N
            lifted[c] = float(np.mean(low))
            cycles[c] = CompartmentCycle(
                reaction.time_s, np.maximum(load, self.minimum_load_N), u_fem, u_tib)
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
