"""Stage 1 on the subject's own model: ``kneetribo msk TRIAL --model DM.osim``.

The route of :mod:`kneetribo.msk.knee.subject_model` run end to end on one trial, cached
step by step (``markers``, ``dmmodel``, ``ik``, ``grf``, ``id``, then ``kneemuscle`` per
cycle), writing per cycle ``<trial>_<side>_cycle<k>.nc`` / ``.csv`` with the variables stage 2
reads (``knee_force_*`` = the tibiofemoral contact force on the tibia, the ``contact_*``
variables per compartment with the CoP-path surface velocities) and, per frame, the
patellofemoral contact force, every muscle's force and activation, every ligament's force,
the reserves and the residuals; and ``<trial>_<side>_summary.json``.
"""

from __future__ import annotations

import json
import os
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from functools import partial
from pathlib import Path

import numpy as np

from kneetribo.errors import InputError
from kneetribo.io.atomic import atomic_write_text
from kneetribo.msk import gait_cycles as gc
from kneetribo.msk import opensim_tools as ot
from kneetribo.msk.cache import StepCache
from kneetribo.msk.ground_reactions import prepare_loads, read_plates
from kneetribo.msk.inputs import MeasuredGrf, TrialInputs
from kneetribo.msk.inverse_dynamics import dynamics_inputs, run_inverse_dynamics
from kneetribo.msk.inverse_kinematics import run_inverse_kinematics
from kneetribo.msk.markers import clean_markers, tracked_markers
from kneetribo.msk.settings import MskSettings
from kneetribo.msk.trial import read_trial

#: IK accuracy of the retry when the coupled model does not assemble at the settings' one.
IK_RETRY_ACCURACY = 1e-4
#: Version of the per-cycle solve's cached arrays (bump when the solve changes).
SOLVE_VERSION = 1


def _progress(message: str) -> None:
    print(f"[kneetribo msk] {message}", file=sys.stderr, flush=True)


@dataclass
class SubjectModelResult:
    """What a run on the subject's model wrote, with its headline numbers."""

    subject: str
    side: str
    mass_kg: float
    recruitment: str
    cycles_s: list
    cycle_files: list
    peaks: list = field(default_factory=list)
    frames: list = field(default_factory=list)
    marker_rms_m: dict = field(default_factory=dict)
    step_seconds: dict = field(default_factory=dict)
    notes: list = field(default_factory=list)
    summary_file: str = ""


def _data_root_for(model: Path) -> Path:
    """The data root holding DM's implant meshes: the model's own tree when it is DM.osim of
    a data folder, else the example data."""
    root = model.resolve().parents[2]
    if (root / "grand-challenge-dm" / "implant").is_dir():
        return root
    from kneetribo.data import example_file
    from kneetribo.msk.knee.contact_step import dm_data_dir
    from kneetribo.msk.knee.implant_knee import DM_IMPLANT_MESHES

    for mesh in DM_IMPLANT_MESHES:  # fetched on first use where $KNEETRIBO_DATA is not set
        example_file(f"grand-challenge-dm/implant/{mesh}")
    return dm_data_dir()


def check_subject_model(model: Path) -> None:
    """Fail early, naming the file, when ``model`` is not a model this route can solve: it
    needs DM.osim's primary and secondary knee coordinates, Blankevoort ligaments, muscles
    and the three contact meshes (read from the XML, no OpenSim).

    Raises
    ------
    InputError
    """
    from kneetribo.msk.knee.implant_knee import DM_PRIMARY, DM_SECONDARY
    from kneetribo.msk.knee.osim_model import OsimModelError
    from kneetribo.msk.knee.osim_reader import read_osim_model

    try:
        definition = read_osim_model(model)
    except OsimModelError as exc:
        raise InputError(f"--model {model}: {exc}") from None
    names = {c.name for c in definition.coordinates}
    missing = [c for c in DM_PRIMARY + DM_SECONDARY if c not in names]
    meshes = {m.name for m in definition.contact_meshes}
    lacking = [m for m in ("tibia_implant", "femur_implant", "patella_implant")
               if m not in meshes]
    problems = []
    if missing:
        problems.append(f"coordinates {', '.join(missing)}")
    if lacking:
        problems.append(f"contact meshes {', '.join(lacking)}")
    if not definition.ligaments:
        problems.append("ligaments (Blankevoort1991Ligament)")
    if not definition.muscles:
        problems.append("muscles")
    if problems:
        raise InputError(
            f"--model {model}: not a model with an implant knee like DM.osim; it lacks "
            + "; ".join(problems) + " (use --knee force-dependent or free-body for other models)")


def _place_markers(folder: Path, *, model: Path, markers, marker_file: Path, stance) -> dict:
    """DM.osim's markers re-placed on a mid-stance frame of the trial (no static trial
    exists for DM; the model's markers are from another session), model not scaled."""
    from kneetribo.msk.markers import mid_stance_frame
    from kneetribo.msk.scale_tool import scale_and_place

    on_model = ot.model_markers(model)
    used = sorted(set(markers.marker_names) & set(on_model))
    t_static = mid_stance_frame(markers, stance, used)
    window = markers.select(t_static, t_static + 1.01 / markers.rate_hz)
    present = [n for n in used if np.all(np.isfinite(window.marker(n)))]
    osim = ot.import_opensim()
    source = osim.Model(str(model))
    mass = source.getTotalMass(source.initSystem())
    # unit scale factors and the model's own mass: the ScaleTool then only places markers
    # (with scaling switched off it reports an error line, though it places them)
    scale_and_place(
        folder, generic_model=model, marker_set=None, mass_kg=mass, height_m=None,
        manual_scales={"pelvis": np.ones(3)}, measurements=None, static_trc=marker_file,
        static_time_range=(t_static, t_static + 1.0 / markers.rate_hz),
        marker_weights={n: 1.0 for n in present})
    # only the placed marker set is taken over; the model (coordinate defaults, couplers)
    # stays the IK model as written by the dmmodel step
    out = osim.Model(str(model))
    out.updateMarkerSet(osim.MarkerSet(str(folder / "placed_markers.xml")))
    out.finalizeConnections()
    out.printToXML(str(folder / "placed.osim"))
    return {"placement_time_s": float(t_static), "markers_placed": present}


def _solve_cycle_step(folder: Path, *, models, motion, id_table, cycle, settings: MskSettings,
                      data_root: Path, dm_path: Path, progress) -> dict:
    from kneetribo.msk.knee.equilibrium import TIBIOFEMORAL_SECONDARY
    from kneetribo.msk.knee.implant_knee import ImplantKnee
    from kneetribo.msk.knee.subject_model import cycle_contact_split, frame_inputs, solve_cycle
    from kneetribo.solvers.muscle_knee import RECRUITMENT_PRESETS, MuscleKneeSettings

    knee = ImplantKnee.from_dm(data_root, folder, model=models.ligaments, dm_path=dm_path)
    times, names, q, u, gf = frame_inputs(motion, id_table, cycle, knee.coordinates,
                                          settings.lowpass_hz,
                                          translational=knee.translational_coordinates)
    solve_settings = MuscleKneeSettings(criterion=RECRUITMENT_PRESETS[settings.recruitment])
    out = solve_cycle(knee, times, names, q, u, gf, solve_settings, progress=progress)
    flex = q[:, names.index("knee_flex_r")]
    split = cycle_contact_split(knee, times, flex, out, TIBIOFEMORAL_SECONDARY)
    split.save_npz(folder / "contact.npz")
    np.savez_compressed(
        folder / "frames.npz", q_secondary=np.array(out["q_secondary"]),
        secondary_names=np.array(knee.secondary), activation=np.array(out["activation"]),
        muscle_force_N=np.array(out["muscle_force_N"]), muscle_names=np.array(knee.muscle_names),
        reserve_gf=np.array(out["reserve_gf"]), primary_names=np.array(knee.primary),
        residual=np.array(out["residual"]), equation_names=np.array(knee.coordinates),
        ligament_force_N=np.array(out["ligament_force_N"]),
        ligament_names=np.array(knee.ligament_names), pf_force_N=np.array(out["pf_force_N"]),
        inverse_dynamics_gf=gf)
    return {"frames": len(times), "converged": int(np.sum(out["converged"])),
            "seconds": float(np.sum(out["seconds"])), "work": out["work"],
            "iterations": int(np.sum(out["iterations"])),
            "failed": [{"frame": i, "reason": r} for i, (r, ok) in
                       enumerate(zip(out["reason"], out["converged"], strict=True)) if not ok]}


def _cycle_variables(split, frames: dict, settings: MskSettings, bw: float) -> dict:
    from kneetribo.msk.knee.contact_step import contact_variables
    from kneetribo.msk.knee.subject_model import ligament_groups

    dims = ("percent",)
    v = {"time_s": (dims, split.time_s, {"units": "s"})}
    for j, a in enumerate("xyz"):
        v[f"knee_force_{a}"] = (dims, split.reaction_force_N[:, j], {
            "units": "N", "long_name": f"tibiofemoral contact force on the tibia, {a} "
                                       "(tibia frame)"})
        v[f"knee_moment_{a}"] = (dims, split.reaction_moment_Nm[:, j], {
            "units": "N m", "long_name": f"moment of that force about the tibia origin, {a}"})
    total = np.linalg.norm(split.reaction_force_N, axis=1)
    v["knee_force_total"] = (dims, total, {"units": "N"})
    v["knee_force_total_bw"] = (dims, total / bw, {"units": "1"})
    v["knee_force_axial"] = (dims, -split.reaction_force_N[:, 1], {"units": "N"})
    names = [str(x) for x in frames["secondary_names"]]
    q = frames["q_secondary"]
    pose = {"flexion_angle_rad": split.flexion_rad,
            "adduction_rad": q[:, names.index("knee_add_r")],
            "internal_rotation_rad": q[:, names.index("knee_rot_r")],
            "anterior_m": q[:, names.index("knee_tx_r")],
            "superior_m": q[:, names.index("knee_ty_r")],
            "lateral_m": q[:, names.index("knee_tz_r")]}
    for k, values in pose.items():
        v[f"knee_pose_{k}"] = (dims, values, {
            "units": "rad" if k.endswith("rad") else "m",
            "long_name": "DM.osim knee_r coordinate (solved)"})
    v.update(contact_variables(split, cutoff_hz=settings.lowpass_hz))
    for j, n in enumerate(names):
        unit = "m" if n.endswith(("_tx_r", "_ty_r", "_tz_r")) else "rad"
        v[f"secondary_{n}_{unit}"] = (dims, q[:, j], {"units": unit})
    v["pf_contact_force_N"] = (dims, frames["pf_force_N"], {
        "units": "N", "long_name": "patellofemoral contact force (button on femur)"})
    for j, n in enumerate(str(x) for x in frames["muscle_names"]):
        v[f"muscle_force_{n}_N"] = (dims, frames["muscle_force_N"][:, j], {"units": "N"})
        v[f"activation_{n}"] = (dims, frames["activation"][:, j], {"units": "1"})
    lig = frames["ligament_force_N"]
    for g, idx in ligament_groups(str(x) for x in frames["ligament_names"]).items():
        v[f"ligament_force_{g}_N"] = (dims, lig[:, idx].sum(axis=1), {
            "units": "N", "long_name": f"sum of the {len(idx)} bundles of {g}"})
    for j, n in enumerate(str(x) for x in frames["primary_names"]):
        v[f"reserve_{n}"] = (dims, frames["reserve_gf"][:, j], {"units": "N m"})
    for j, n in enumerate(str(x) for x in frames["equation_names"]):
        unit = "N" if n.endswith(("_tx_r", "_ty_r", "_tz_r")) else "N m"
        v[f"residual_equation_{n}"] = (dims, frames["residual"][:, j], {"units": unit})
    return v


def run_subject_model_msk(
    trial: TrialInputs,
    ground: MeasuredGrf,
    *,
    model: str | os.PathLike,
    out_dir: str | os.PathLike,
    settings: MskSettings | None = None,
    cache_dir: str | os.PathLike | None = None,
    models_cache_dir: str | os.PathLike | None = None,
    progress: Callable[[str], None] = _progress,
) -> SubjectModelResult:
    """IK → ID → knee-and-muscle solve on ``model`` (DM.osim) for one trial; with
    ``trial.static_trc``, on DM.osim scaled to that static trial
    (:mod:`kneetribo.msk.knee.subject_scaling`).

    ``models_cache_dir``: where the ``dmscale`` and ``dmmodel`` steps (the model copies and
    the passive sweep, ~30–70 s, the same for every trial of a subject) are cached; default
    the step cache ``cache_dir``.

    Raises
    ------
    InputError
        Missing files, plates not covering the cycles, no complete cycle, trial markers the
        model lacks, an unknown recruitment preset.
    """
    settings = settings or MskSettings()
    model = Path(model)
    if not model.is_file():
        raise InputError(f"--model {model}: no such model file")
    check_subject_model(model)
    if not isinstance(ground, MeasuredGrf):
        raise InputError("--model needs measured force plates (--grf and --external-loads)")
    out_dir = Path(out_dir)
    cache = StepCache(cache_dir or out_dir / "cache")
    data_root = _data_root_for(model)
    plates = read_plates(ground)
    data = read_trial(trial.markers_trc, plates, settings)
    progress(f"{len(data.cycles)} {settings.side} cycle(s): "
             + ", ".join(f"{a:.3f}–{b:.3f} s" for a, b in data.cycles))
    seconds = {}
    start = time.perf_counter()
    models_cache = StepCache(models_cache_dir) if models_cache_dir else cache
    solved_model, models = _trial_models(models_cache, trial, model, data, data_root, progress)
    seconds["dmmodel"] = time.perf_counter() - start
    marker_file = clean_markers(cache, trial.markers_trc, data.markers)
    ik_model = _ik_model(cache, trial, models, data, marker_file, progress)
    notes = []
    ik = _inverse_kinematics(cache, trial, ik_model, marker_file, data, settings, progress,
                             notes)
    seconds["ik"] = ik.step.seconds
    loads = prepare_loads(cache, plates, settings.grf_lowpass_hz)
    dyn = dynamics_inputs(models.inverse_dynamics, ik, loads, data.window, settings)
    inverse = run_inverse_dynamics(cache, dyn)
    seconds["id"] = inverse.step.seconds
    result = SubjectModelResult(subject=trial.markers_trc.stem, side=settings.side,
                                mass_kg=trial.mass_kg, recruitment=settings.recruitment,
                                cycles_s=[list(c) for c in data.cycles], cycle_files=[])
    rms = ik.errors.column("marker_error_RMS")
    result.marker_rms_m = {"mean": float(rms.mean()), "max": float(rms.max())}
    id_table = inverse.step.folder / "id.sto"
    for k, cycle in enumerate(data.cycles, start=1):
        key = {**dyn.key, "id_table": id_table, "cycle": list(cycle),
               "recruitment": settings.recruitment, "lowpass": settings.lowpass_hz,
               "models": models.folder.name, "version": SOLVE_VERSION}
        progress(f"knee-and-muscle solve, cycle {k} ({settings.recruitment})")
        step = cache.run("kneemuscle", key, partial(
            _solve_cycle_step, models=models, motion=ik.motion, id_table=id_table, cycle=cycle,
            settings=settings, data_root=data_root, dm_path=solved_model, progress=progress))
        seconds[f"kneemuscle_cycle{k}"] = step.seconds
        _record_cycle(result, step, k, trial=trial, model=model, settings=settings,
                      out_dir=out_dir)
    result.step_seconds = seconds
    result.notes = notes
    path = out_dir / f"{trial.markers_trc.stem}_{settings.side}_summary.json"
    result.summary_file = str(path)
    atomic_write_text(path, json.dumps(result.__dict__, indent=1, default=str))
    return result


def _trial_models(models_cache: StepCache, trial: TrialInputs, model: Path, data, data_root,
                  progress):
    """The model solved (DM.osim, or DM.osim scaled to the trial's static trial) and its
    loadable copies (the ``dmmodel`` step)."""
    from kneetribo.msk.knee.subject_model import prepare_models
    from kneetribo.msk.knee.subject_scaling import scale_subject_model

    solved_model = model
    if trial.static_trc is not None:
        # another subject: DM.osim scaled to the static trial, the implant at its own size
        solved_model = scale_subject_model(
            models_cache, model, trial.static_trc, mass_kg=trial.mass_kg,
            height_m=trial.height_m, labels=list(data.markers.marker_names),
            progress=progress)
    return solved_model, prepare_models(models_cache, solved_model, data_root, progress)


def _ik_model(cache: StepCache, trial: TrialInputs, models, data, marker_file: Path,
              progress) -> Path:
    """The IK model with the trial's markers: placed on the static trial by the scaling, or
    (DM, no static trial) re-placed on a mid-stance frame (the ``dmplace`` step)."""
    if trial.static_trc is not None:
        return models.inverse_kinematics
    placement = tuple(data.events["placement_cycle"])
    placed = cache.run("dmplace", {"model": models.inverse_kinematics,
                                   "trc": trial.markers_trc, "stance": list(placement)},
                       partial(_place_markers, model=models.inverse_kinematics,
                               markers=data.markers, marker_file=marker_file,
                               stance=placement))
    progress(f"markers placed on the frame at {placed.info['placement_time_s']:.3f} s")
    return placed.folder / "placed.osim"


def _inverse_kinematics(cache: StepCache, trial: TrialInputs, ik_model: Path,
                        marker_file: Path, data, settings: MskSettings, progress, notes: list):
    """OpenSim IK on the markers the model carries (with a static trial: no arms, no markers
    that moved on their body, as the Rajagopal route); once more at a looser accuracy when
    the coupled model does not assemble. Appends what it left out to ``notes``."""
    static = None
    if trial.static_trc is not None:
        from kneetribo.io.trc import read_trc

        static = read_trc(trial.static_trc)
    tracked = tracked_markers(ot.model_markers(ik_model), data.markers, static, settings)
    notes.extend(tracked.notes)
    run = partial(run_inverse_kinematics, cache, model=ik_model, marker_file=marker_file,
                  window=data.window, tracked=tracked.names)
    try:
        ik = run(settings=settings)
    except ot.OpenSimToolError as exc:
        # the spline couplers cannot always be assembled to the tight constraint tolerance
        # that IK derives from its accuracy (DM og9: 1.5e-6 reached, 1e-6 required)
        note = (f"IK failed at accuracy {settings.ik_accuracy:g} ({str(exc)[:120]}…); "
                f"solved again at {IK_RETRY_ACCURACY:g}")
        progress(note)
        notes.append(note)
        ik = run(settings=replace(settings, ik_accuracy=IK_RETRY_ACCURACY))
    progress(f"ik: {ik.step.seconds:.1f} s{' (cached)' if ik.step.hit else ''}")
    return ik


def _record_cycle(result: SubjectModelResult, step, k: int, *, trial: TrialInputs,
                  model: Path, settings: MskSettings, out_dir: Path) -> None:
    """Write cycle ``k``'s files from its ``kneemuscle`` step and add its peaks and frame
    counts to ``result``."""
    from kneetribo.msk.knee.contact_step import load_contact_cycle
    from kneetribo.msk.outputs import write_cycle_files

    bw = gc.body_weight_n(trial.mass_kg)
    split = load_contact_cycle(step.folder / "contact.npz")
    with np.load(step.folder / "frames.npz") as f:
        frames = dict(f)
    variables = _cycle_variables(split, frames, settings, bw)
    summary = step.info or {}
    attrs = {"side": settings.side, "mass_kg": trial.mass_kg, "cycle": k,
             "subject": result.subject, "knee_split": "contact",
             "knee_model": "subject-model", "model": str(model),
             "scaled_to_static": str(trial.static_trc or ""),
             "recruitment": settings.recruitment,
             "contact_frames_converged": int(np.sum(split.converged)),
             "contact_failed_frames": json.dumps(summary.get("failed", []))}
    percent = np.linspace(0.0, 100.0, len(split.time_s))
    stem = out_dir / f"{trial.markers_trc.stem}_{settings.side}_cycle{k}"
    result.cycle_files.append(write_cycle_files(stem, variables, percent, attrs)[0])
    total = split.force_magnitude_N("medial") + split.force_magnitude_N("lateral")
    result.peaks.append(_peak_summary(gc.stance_peaks(percent, total / bw), split))
    result.frames.append({"frames": len(split.time_s),
                          "converged": int(np.sum(split.converged)),
                          "failed": summary.get("failed", []),
                          "work": summary.get("work", {}),
                          "iterations": summary.get("iterations")})


def _peak_summary(peaks, split) -> dict:
    share = split.medial_share

    def at(i):
        return None if i is None else {"percent": float(peaks.percent[i]),
                                       "bw": float(peaks.values[i]),
                                       "medial_share": float(share[i])}

    return {"first": at(peaks.peak1_index), "second": at(peaks.peak2_index),
            "trough": at(peaks.trough_index), "first_clear": bool(peaks.peak1_clear),
            "second_clear": bool(peaks.peak2_clear)}


__all__ = ["SubjectModelResult", "run_subject_model_msk"]
