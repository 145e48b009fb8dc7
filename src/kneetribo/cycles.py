"""Domain types shared by every stage: the compartments, one compartment's gait cycle, a
cycle's knee reaction (stage 1's output) and both compartments' inputs (stage 2's output).

Light on purpose (NumPy only), so that physics, I/O, stages and plotting can all import it;
the files these types are read from and written to are :mod:`kneetribo.io.cycle_files`.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from kneetribo.errors import InputError

#: The two tibiofemoral compartments, in the order of every per-compartment axis and loop.
COMPARTMENTS = ("medial", "lateral")


@dataclass(frozen=True)
class CompartmentCycle:
    """Per-compartment inputs of the tribo-contact stage, sampled in time (SI).

    Attributes
    ----------
    time_s : numpy.ndarray
    load_N : numpy.ndarray
        Compartment contact force ``F`` [N].
    u_fem_m_per_s, u_tib_m_per_s : numpy.ndarray
        Femoral and tibial surface velocities relative to the contact point [m/s].
    """

    time_s: np.ndarray
    load_N: np.ndarray
    u_fem_m_per_s: np.ndarray
    u_tib_m_per_s: np.ndarray

    @property
    def entrainment_velocity_m_per_s(self) -> np.ndarray:
        """``u_m = (u_fem + u_tib)/2`` [m/s]."""
        return 0.5 * (self.u_fem_m_per_s + self.u_tib_m_per_s)

    @property
    def sliding_velocity_m_per_s(self) -> np.ndarray:
        """``du = u_fem - u_tib`` [m/s]."""
        return self.u_fem_m_per_s - self.u_tib_m_per_s

    def with_load_floor(self, minimum_load_N: float) -> tuple[CompartmentCycle, float]:
        """The cycle with loads below ``minimum_load_N`` raised to it, and the fraction of
        samples that were below (the compartment lifts off there).

        A line contact needs a load to carry: at a vanishing load the film equations lose
        their scale (an asperity "share" of the load grows without bound), so the chain runs
        such samples at a small floor and reports them as lift-off instead.
        """
        low = self.load_N < minimum_load_N
        floored = replace(self, load_N=np.maximum(self.load_N, minimum_load_N))
        return floored, float(np.mean(low))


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


def mean_sd(cycles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Mean and sample standard deviation over cycles (axis 0).

    Parameters
    ----------
    cycles : ndarray, shape (n_cycles, n_points, ...)

    Returns
    -------
    mean, sd : ndarray, shape (n_points, ...)
        ``sd`` uses ``ddof=1`` (an estimate of the population SD from the sampled cycles); it
        is NaN for a single cycle, where it is undefined.
    """
    cycles = np.asarray(cycles, dtype=float)
    if cycles.ndim < 2 or cycles.shape[0] == 0:
        raise ValueError("cycles must have shape (n_cycles, n_points, ...) with n_cycles >= 1")
    mean = np.mean(cycles, axis=0)
    if cycles.shape[0] == 1:
        return mean, np.full_like(mean, np.nan)
    return mean, np.std(cycles, axis=0, ddof=1)
