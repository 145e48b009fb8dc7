"""Settings of the stage-1 pipeline (:class:`MskSettings`), shared by all its steps."""

from __future__ import annotations

from dataclasses import dataclass

from kneetribo.errors import InputError

SIDES = {"right": "r", "left": "l"}
#: Medial/lateral split of the knee reaction: over the implant's condyle spacing in stage 2
#: (``"free-body"``), or from DM's implant contact in stage 1 (``"contact"``,
#: :mod:`kneetribo.msk.knee.contact_step`).
KNEE_MODELS = ("force-dependent", "free-body")


#: Recruitment presets of the knee-and-muscle solve
#: (:data:`kneetribo.solvers.muscle_knee.RECRUITMENT_PRESETS`, checked there by a test).
RECRUITMENT_NAMES = ("volume-weighted-2", "paper")


@dataclass(frozen=True)
class MskSettings:
    """Settings of the stage-1 pipeline (every one of them enters the cache keys).

    Attributes
    ----------
    side : str
        ``"right"`` or ``"left"`` knee.
    activation_exponent : float
        Exponent of the static-optimisation cost (5: the paper's polynomial recruitment).
    so_tolerance : float
        Ipopt convergence criterion of StaticOptimization. The default 1e-4 left 28 of 145
        frames of DM og1 unsolved with exponent 5; 1e-3 with 2000 iterations solves all.
    so_max_iterations : int
        Iteration limit of the optimiser per frame.
    so_retry_tolerance : float or None
        Frames the optimiser leaves unsolved are solved again, warm-started from the five
        frames before them, with this looser convergence criterion (None: no retry).
        Frames still unsolved are reported as failed; retried ones are listed in the summary.
    so_retry_max_iterations : int
        Iteration limit of the retry.
    so_retry_contralateral_reserve_nm : float or None
        Strength of the other leg's reserves in a second retry of frames still unsolved
        (it does not change the chosen leg's solution; None: no second retry).
    contralateral_reserve_nm : float or None
        Strength of the other leg's reserves already in the first pass [N·m] (None: as
        strong as the chosen leg's, ``reserve_optimal_force_nm``). The problem is separable
        (no muscle crosses both legs), so the chosen knee does not depend on it, while weak
        reserves on the other leg left 78 of 1490 DM-treadmill frames unsolved at the left
        heel strikes (hip extensors saturated), each costing thousands of Ipopt iterations.
    track_upper_limbs : bool
        Static-trial route only: track the arm markers in IK. Off by default: Rajagopal's
        shoulder is a ball joint on the thorax with no shoulder girdle, so while walking the
        arm markers (and acromia) cannot all be matched, and IK then tilts the torso and
        pelvis to reach them (subject01: pelvis tilt 23° off what its own markers say,
        marker RMS 23 mm; 13 mm without the arm markers). The arms do not enter the chosen
        knee's loads (another branch of the tree); they change the pelvis residuals a
        little. The DM route always tracks them (its markers were placed on the trial).
    residual_optimal_force_n : float
        Optimal force of the pelvis residual actuators [N or N·m].
    reserve_optimal_force_nm : float
        Optimal force of the joint reserve actuators of the legs [N·m]; small so that with
        the exponent-5 cost a reserve torque of 5 N·m costs as much as 3000 fully active
        muscles.
    driver_optimal_force_nm : float or None
        Optimal force of the actuators of the coordinates no muscle crosses (Rajagopal:
        lumbar and arms) [N·m]; large, because they alone drive those coordinates and a weak
        one only makes the optimisation badly scaled (None: as weak as the leg reserves).
    lowpass_hz : float
        Zero-lag low-pass cut-off of the coordinates in ID/SO/JR [Hz] (6 Hz, Winter 2009).
    grf_lowpass_hz : float or None
        Cut-off applied to the ground reaction forces and torques before ID/SO (None: as
        measured). The same cut-off as the coordinates avoids the impact artefacts of
        mismatched filtering (Kristianslund et al. 2012).
    force_threshold_n : float
        Vertical-force threshold of the heel-strike detection [N].
    pad_s : float
        Margin simulated before the first and after the last cycle [s] (filter edges).
    max_cycles : int or None
        Simulate at most this many complete cycles (the first ones).
    cycle_index : int or None
        Simulate only this one of the usable cycles (1-based, after ``max_cycles``), with
        its own margins: a long trial then splits into independent per-cycle tasks.
    ik_accuracy : float
        Accuracy of the IK solver.
    knee_model : {"force-dependent", "free-body"}
        ``"force-dependent"`` (default): after the joint reaction of the 1-DOF knee, every
        frame of a cycle is solved again on DM's implant knee (ligaments and
        elastic-foundation contact of the implant meshes): the five secondary coordinates
        from force equilibrium under the frame's load (:mod:`kneetribo.msk.knee.contact_step`);
        the cycle files then carry per-compartment contact forces, centres of pressure and
        contact-path velocities, which stage 2 uses. Any subject gets DM's implant knee (the
        paper placed the same implant in every subject). ``"free-body"``: the 1-DOF knee's
        reaction, split by stage 2 over the condyle spacing.
    knee_muscle_coupling : bool
        With the force-dependent knee, also re-recruit the muscles with the implant's
        knee-flexion equation (:mod:`kneetribo.msk.knee.force_dependent_knee`; experimental, off
        by default: on DM's implant grafted onto the 1-DOF model it raises the
        loading-response peak of the overground trials from 4.1 to 5.3 BW,
        docs/knee_model.md). ``False`` keeps the static-optimisation muscle forces.
    recruitment : str
        Muscle recruitment criterion of the knee-and-muscle solve on the subject's own model
        (``kneetribo msk --model``; :data:`kneetribo.solvers.muscle_knee.RECRUITMENT_PRESETS`):
        ``"volume-weighted-2"`` (default: exponent 2, volume-weighted, COMAK's criterion on
        DM; validated against DM's instrumented knee, docs/validation.md) or ``"paper"`` (the
        seed paper's exponent 5, unweighted).
    """

    side: str = "right"
    activation_exponent: float = 5.0
    so_tolerance: float = 1e-3
    so_max_iterations: int = 2000
    residual_optimal_force_n: float = 100.0
    reserve_optimal_force_nm: float = 1.0
    driver_optimal_force_nm: float | None = 100.0
    so_retry_tolerance: float | None = 1e-2
    so_retry_contralateral_reserve_nm: float | None = 100.0
    track_upper_limbs: bool = False
    so_retry_max_iterations: int = 5000
    contralateral_reserve_nm: float | None = 100.0
    lowpass_hz: float = 6.0
    grf_lowpass_hz: float | None = 6.0
    force_threshold_n: float = 20.0
    pad_s: float = 0.05
    max_cycles: int | None = None
    cycle_index: int | None = None
    ik_accuracy: float = 1e-5
    knee_model: str = "force-dependent"
    knee_muscle_coupling: bool = False
    recruitment: str = "volume-weighted-2"

    def __post_init__(self):
        if self.side not in SIDES:
            raise InputError(f"side must be 'right' or 'left', got {self.side!r}")
        if self.cycle_index is not None and self.cycle_index < 1:
            raise InputError(f"cycle_index is 1-based, got {self.cycle_index}")
        if self.recruitment not in RECRUITMENT_NAMES:
            raise InputError(f"recruitment must be one of {', '.join(RECRUITMENT_NAMES)}, "
                             f"got {self.recruitment!r}")
        if self.knee_model not in KNEE_MODELS:
            raise InputError(
                f"knee_model must be one of {', '.join(KNEE_MODELS)}, got {self.knee_model!r}"
            )

    @property
    def suffix(self) -> str:
        """Body-name suffix of the side (``"r"`` or ``"l"``)."""
        return SIDES[self.side]


__all__ = ["KNEE_MODELS", "SIDES", "MskSettings"]
