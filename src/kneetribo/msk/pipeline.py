"""Stage 1 pipeline: gait trial → scaled Rajagopal model → IK → ID → SO → knee reaction.

Route chosen for each subject (:mod:`kneetribo.msk.scaling`):

- **with a static trial** (subject01, knee-healthy): Rajagopal's anatomical markers are
  renamed to the lab's names where a known alias exists, the model is scaled from
  marker distances measured on the static trial (ScaleTool "measurements"), the markers are
  placed on the static frames, and the trial's remaining (cluster) markers are attached to
  the body named by their label at their static-pose location.
- **without a static trial** (DM): a subject-specific model that carries the markers
  (DM.osim, stripped of its OpenSim-JAM components) gives the segment dimensions — Rajagopal
  is scaled by the ratio of joint-centre distances (hip–knee for the femur, knee–ankle for
  the tibia, hip–hip for the pelvis, ...) — and the marker locations in the body frames
  (Rajagopal's body frames coincide with DM.osim's at the default pose within a few mm);
  then the markers are re-placed on a mid-stance frame of the trial itself, the only
  quasi-static posture available (no DM frame has all leg markers slower than 50 mm/s).

Steps (each a function with typed inputs and outputs, each cached by
:class:`kneetribo.msk.cache.StepCache` under ``<cache>/<step>-<hash>``):

1. :func:`~kneetribo.msk.ground_reactions.read_plates` (measured plates) and
   :func:`~kneetribo.msk.trial.read_trial` (markers, gait cycles, simulated window);
2. :func:`~kneetribo.msk.markers.clean_markers` (``markers``) and
   :func:`~kneetribo.msk.scaling.scale_model` (``scale``);
3. :func:`~kneetribo.msk.markers.tracked_markers` and
   :func:`~kneetribo.msk.inverse_kinematics.run_inverse_kinematics` (``ik``);
4. without plates, :func:`~kneetribo.msk.ground_reactions.predict_plates` (``grfpred``);
   then :func:`~kneetribo.msk.ground_reactions.prepare_loads` (``grf``);
5. :func:`~kneetribo.msk.inverse_dynamics.run_inverse_dynamics` (``id``),
   :func:`~kneetribo.msk.static_optimization.run_static_optimization` (``so``),
   :func:`~kneetribo.msk.joint_reaction.run_joint_reaction` (``jr``);
6. :func:`~kneetribo.msk.knee_pose.knee_pose_table` and
   :func:`~kneetribo.msk.outputs.write_outputs` (per-cycle files, figure, summary);
7. with ``settings.knee_model == "force-dependent"``,
   :func:`~kneetribo.msk.knee.contact_step.run_contact_step` per cycle (``contact``: muscles and
   DM's implant knee solved together per frame, written into the cycle files).

:func:`run_msk` runs them all; :func:`run_grf_prediction` stops after step 4 (ground
reactions predicted from the kinematics, for ``kneetribo grf predict``).

References
----------
.. [1] Rajagopal A et al. (2016). Full-body musculoskeletal model for muscle-driven
   simulation of human gait. IEEE Trans Biomed Eng 63(10):2068–2079.
.. [2] Kristianslund E, Krosshaug T, van den Bogert AJ (2012). Effect of low pass filtering
   on joint moments from inverse dynamics: implications for injury prevention. J Biomech
   45(4):666–671 (filter kinematics and ground reactions alike).
.. [3] Hicks JL et al. (2015). Is my model good enough? Best practices for verification and
   validation of musculoskeletal models and simulations of movement. J Biomech Eng
   137(2):020905 (residual and marker-error thresholds).
"""

from __future__ import annotations

import json
import os
import sys
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from kneetribo.errors import InputError
from kneetribo.io.sto import read_sto
from kneetribo.msk import opensim_tools as ot
from kneetribo.msk.cache import StepCache, StepResult
from kneetribo.msk.ground_reactions import PlateData, predict_plates, prepare_loads, read_plates
from kneetribo.msk.inputs import (
    GroundReactions,
    MeasuredGrf,
    PredictedGrf,
    TrialInputs,
    inputs_from_options,
)
from kneetribo.msk.inverse_dynamics import dynamics_inputs, run_inverse_dynamics
from kneetribo.msk.inverse_kinematics import IkResult, run_inverse_kinematics
from kneetribo.msk.joint_reaction import run_joint_reaction
from kneetribo.msk.knee.contact_step import MuscleInputs
from kneetribo.msk.knee_pose import knee_pose_table
from kneetribo.msk.markers import clean_markers, tracked_markers
from kneetribo.msk.outputs import MskResult, StageOneTables, write_outputs, write_summary
from kneetribo.msk.scaling import scale_model
from kneetribo.msk.settings import MskSettings
from kneetribo.msk.static_optimization import run_static_optimization
from kneetribo.msk.trial import TrialData, detect_cycles, read_trial


def _progress(message: str) -> None:
    print(f"[kneetribo msk] {message}", file=sys.stderr, flush=True)


@dataclass
class StepLog:
    """Wall times, cache hits and notes of a run's steps, each echoed to ``progress``."""

    progress: Callable[[str], None] = _progress
    seconds: dict[str, float] = field(default_factory=dict)
    hits: dict[str, bool] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)

    def record(self, name: str, step: StepResult) -> None:
        """Record a cache step's time and hit."""
        self.seconds[name] = step.seconds
        self.hits[name] = step.hit
        self.progress(
            f"{name:6s} {'cached' if step.hit else 'done'} ({step.seconds:.1f} s) → {step.folder}"
        )

    def note(self, *messages: str) -> None:
        """Add notes to the summary, and show them."""
        for message in messages:
            self.notes.append(message)
            self.progress(f"note: {message}")


@dataclass(frozen=True)
class Kinematics:
    """A trial up to inverse kinematics.

    Attributes
    ----------
    trial : TrialData
        Markers, cycles, simulated window.
    model : Path
        The scaled subject model.
    ik : IkResult
    """

    trial: TrialData
    model: Path
    ik: IkResult


def generic_model_of(trial: TrialInputs) -> Path:
    """The generic model to scale: ``trial.generic_model`` or Rajagopal 2016 (example data).

    Raises
    ------
    InputError
        If it does not exist.
    """
    from kneetribo.data import example_file

    generic = trial.generic_model or example_file("opensim-models/Rajagopal/Rajagopal2016.osim")
    if not generic.is_file():
        raise InputError(f"generic model {generic} does not exist")
    return generic


def run_kinematics(
    trial: TrialInputs,
    plates: PlateData | None,
    *,
    cache: StepCache,
    settings: MskSettings,
    log: StepLog,
) -> Kinematics:
    """Cycles, scaled model and IK of a trial (``plates``: None when they are predicted)."""
    generic = generic_model_of(trial)
    data = read_trial(trial.markers_trc, plates, settings)
    log.note(*data.notes)
    log.progress(
        f"{len(data.cycles)} {settings.side} cycle(s): "
        + ", ".join(f"{a:.3f}–{b:.3f} s" for a, b in data.cycles)
    )
    marker_file = clean_markers(cache, trial.markers_trc, data.markers)
    placement = tuple(data.events["placement_cycle"])
    scaled = scale_model(cache, trial, generic, data.markers, marker_file, placement)
    log.note(*scaled.notes)
    log.record("scale", scaled.step)
    tracked = tracked_markers(ot.model_markers(scaled.model), data.markers, scaled.static, settings)
    log.note(*tracked.notes)
    ik = run_inverse_kinematics(
        cache,
        model=scaled.model,
        marker_file=marker_file,
        window=data.window,
        tracked=tracked.names,
        settings=settings,
    )
    log.record("ik", ik.step)
    return Kinematics(data, scaled.model, ik)


def _predicted_plates(
    cache: StepCache, kinematics: Kinematics, mass_kg: float, ground: PredictedGrf, log: StepLog
) -> PlateData:
    predicted = predict_plates(
        cache, model=kinematics.model, motion=kinematics.ik.motion, mass_kg=mass_kg, ground=ground
    )
    log.record("grfpred", predicted.step)
    log.note(predicted.note)
    return predicted.plates


def _contact_split(
    result: MskResult, cache: StepCache, model: Path, settings: MskSettings, log: StepLog,
    muscles: MuscleInputs,
) -> None:
    """Step ``contact`` for every cycle file (DM's implant knee), written into the files."""
    from kneetribo.msk.knee.contact_step import (
        add_contact_to_cycle_file,
        contact_summary,
        knee_note,
        run_contact_step,
    )

    steps = []
    for k, path in enumerate(result.cycle_files(), start=1):
        contact = run_contact_step(cache, path, model=model, settings=settings,
                                   muscles=muscles, progress=log.progress)
        log.record(f"contact{k}" if len(result.cycle_files()) > 1 else "contact", contact.step)
        add_contact_to_cycle_file(contact, settings.lowpass_hz)
        failed = contact.failed()
        if failed:
            log.note(
                f"{path.name}: {len(failed)} contact frame(s) not converged: "
                + "; ".join(f"frame {f['frame']} ({f['reason']})" for f in failed)
            )
        steps.append(contact)
    result.knee_split = "contact"
    from kneetribo.msk.gait_cycles import body_weight_n

    result.contact_split = contact_summary(steps, body_weight_n(result.mass_kg))
    result.outputs["contact_figure"] = str(_contact_figure(result, steps, settings))
    log.note(knee_note(settings))


def _contact_figure(result: MskResult, steps, settings: MskSettings) -> Path:
    """``<trial>_<side>_knee_contact_force_bw.png``: the force-dependent knee's forces."""
    from kneetribo.msk.gait_cycles import body_weight_n, percent_cycle
    from kneetribo.plotting.msk import plot_knee_contact_forces

    bw = body_weight_n(result.mass_kg)
    med = np.array([s.split.force_magnitude_N("medial") for s in steps]) / bw
    lat = np.array([s.split.force_magnitude_N("lateral") for s in steps]) / bw
    jr = np.array([np.linalg.norm(s.split.reaction_force_N, axis=1) for s in steps]) / bw
    name = f"{result.subject}_{settings.side}_knee_contact_force_bw.png"
    path = result.cycle_files()[0].parent / name
    return plot_knee_contact_forces(path, percent_cycle(len(med[0])), med + lat, med, lat, jr,
                                    f"{result.subject} — {settings.side} knee, DM's implant")


def run_msk(
    trial: TrialInputs,
    ground: GroundReactions,
    *,
    out_dir: str | os.PathLike,
    settings: MskSettings | None = None,
    cache_dir: str | os.PathLike | None = None,
    progress: Callable[[str], None] = _progress,
) -> MskResult:
    """Run stage 1 on one gait trial and write per-cycle results.

    Parameters
    ----------
    trial : TrialInputs
        The walking trial and its subject (mass, static trial or subject model, ...).
    ground : MeasuredGrf or PredictedGrf
        Measured plates, or ground reactions predicted from the IK solution (cycles then
        from heel-marker events), used in ID/SO/JR as measured plates would be.
    out_dir : path-like
        Output folder: per cycle ``<trial>_<side>_cycle<k>.nc`` / ``.csv``, the figure
        ``<trial>_<side>_knee_force_bw.png`` and ``<trial>_<side>_summary.json``.
    settings : MskSettings, optional
    cache_dir : path-like, optional
        Step cache (default ``<out_dir>/cache``).
    progress : callable
        Receives one line per step.

    Returns
    -------
    MskResult

    Raises
    ------
    InputError
        Bad input: missing files, GRF not covering the cycles, no complete cycle, trial
        markers the model lacks.
    kneetribo.msk.opensim_tools.OpenSimToolError
        An OpenSim tool failed (with its log).
    """
    settings = settings or MskSettings()
    out_dir = Path(out_dir)
    cache = StepCache(cache_dir or out_dir / "cache")
    log = StepLog(progress)
    if isinstance(ground, MeasuredGrf):
        plates = read_plates(ground)
    elif isinstance(ground, PredictedGrf):
        plates = None
    else:
        raise TypeError(f"ground must be MeasuredGrf or PredictedGrf, got {type(ground)}")
    kinematics = run_kinematics(trial, plates, cache=cache, settings=settings, log=log)
    if settings.knee_model == "force-dependent":
        from kneetribo.msk.knee.contact_step import check_implant_knee

        check_implant_knee(kinematics.model, settings)  # before the long steps
    if plates is None:
        plates = _predicted_plates(cache, kinematics, trial.mass_kg, ground, log)
    loads = prepare_loads(cache, plates, settings.grf_lowpass_hz)
    dynamics = dynamics_inputs(
        kinematics.model, kinematics.ik, loads, kinematics.trial.window, settings
    )
    inverse = run_inverse_dynamics(cache, dynamics)
    log.record("id", inverse.step)
    so = run_static_optimization(cache, dynamics, settings)
    log.record("so", so.step)
    if so.retried_times_s:
        progress(
            f"static optimisation: re-solved {len(so.retried_times_s)} frame(s) at "
            f"{so.retried_times_s}"
        )
    failed = so.failed_times_s
    progress(
        f"static optimisation: {len(failed)} failed frame(s)" + (f" at {failed}" if failed else "")
    )
    jr = run_joint_reaction(cache, dynamics, so, settings)
    log.record("jr", jr.step)
    tables = StageOneTables(
        motion=read_sto(kinematics.ik.motion),
        ik_errors=kinematics.ik.errors,
        inverse_dynamics=inverse.table,
        reaction=jr.reaction,
        so_forces=read_sto(so.forces),
        so_failed_times_s=failed,
        joint=jr.joint,
        knee_pose=knee_pose_table(kinematics.model, settings.side),
    )
    result = write_outputs(
        tables,
        out_dir=out_dir,
        trial=trial.markers_trc.stem,
        settings=settings,
        mass_kg=trial.mass_kg,
        cycles=kinematics.trial.cycles,
    )
    result.so_retried_times_s = so.retried_times_s
    if settings.knee_model == "force-dependent":
        muscles = MuscleInputs(motion=kinematics.ik.motion, so_forces=so.forces,
                               so_activations=so.activations)
        _contact_split(result, cache, kinematics.model, settings, log, muscles)
    result.step_seconds = log.seconds
    result.cache_hits = log.hits
    result.notes = log.notes + [f"events: {json.dumps(kinematics.trial.events)}"]
    write_summary(result, out_dir)
    return result


@dataclass(frozen=True)
class GrfPredictionResult:
    """Ground reactions predicted for a trial (:func:`run_grf_prediction`).

    Attributes
    ----------
    cycles_s : list of (float, float)
        The trial's cycles of the chosen side, from heel-marker events [s].
    grf_file : Path
        ``predicted_grf.sto`` (per foot: force, point in ground, free torque).
    external_loads_file : Path
        Its ExternalLoads XML (applied to ``calcn_r`` / ``calcn_l``).
    notes : list of str
    step_seconds, cache_hits : dict
    """

    cycles_s: list[tuple[float, float]]
    grf_file: Path
    external_loads_file: Path
    notes: list[str]
    step_seconds: dict
    cache_hits: dict


def run_grf_prediction(
    trial: TrialInputs,
    prediction: PredictedGrf | None = None,
    *,
    cache_dir: str | os.PathLike,
    settings: MskSettings | None = None,
    progress: Callable[[str], None] = _progress,
) -> GrfPredictionResult:
    """Scale, IK and the ground reactions predicted from the kinematics, nothing further.

    The files are those :func:`run_msk` with :class:`PredictedGrf` uses (same cache
    steps); they live in the cache (``<cache_dir>/grfpred-<hash>/``).
    """
    settings = settings or MskSettings()
    cache = StepCache(cache_dir)
    log = StepLog(progress)
    kinematics = run_kinematics(trial, None, cache=cache, settings=settings, log=log)
    plates = _predicted_plates(cache, kinematics, trial.mass_kg, prediction or PredictedGrf(), log)
    return GrfPredictionResult(
        cycles_s=kinematics.trial.cycles,
        grf_file=Path(plates.loads.datafile),
        external_loads_file=Path(plates.loads.path),
        notes=list(log.notes),
        step_seconds=log.seconds,
        cache_hits=log.hits,
    )


__all__ = [
    "GrfPredictionResult",
    "GroundReactions",
    "Kinematics",
    "MeasuredGrf",
    "MskResult",
    "MskSettings",
    "PredictedGrf",
    "StepLog",
    "TrialInputs",
    "detect_cycles",
    "inputs_from_options",
    "run_grf_prediction",
    "run_kinematics",
    "run_msk",
]
