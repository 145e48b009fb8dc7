"""Stage-1 step ``contact``: the force-dependent knee on DM's implant, per cycle.

With ``MskSettings.knee_model = "force-dependent"`` the pipeline runs, after the per-cycle
files are written, on every cycle:
:func:`~kneetribo.msk.knee.force_dependent_knee.solve_force_dependent_cycle` (muscle recruitment
and DM's secondary knee equilibrium together, per frame) or, with
``knee_muscle_coupling = False``, :func:`~kneetribo.msk.knee.contact_split.solve_contact_cycle`
(the 1-DOF reaction placed on the implant, muscles as the static optimisation left them).
The cycle's knee reaction (femur on tibia, the 101 points of the cycle file) is placed on
DM's implant knee (:meth:`~kneetribo.msk.knee.equilibrium.KneeEquilibrium.from_dm`: DM.osim's
ligaments, the elastic-foundation contact of the implant meshes) at the point
:meth:`~kneetribo.msk.knee.contact_split.ReactionFrameMap.from_scaled_model` reads from the
scaled model. **Every subject gets DM's implant knee** (the only one in the data).

Each cycle is a cached step (``contact-<hash>``: the reaction, the pose, the scaled model,
the IK motion and static-optimisation files, DM's model and meshes by content, the settings
and the code version) holding ``contact.npz`` (:meth:`ContactSplitCycle.save_npz`) and, when
coupled, ``muscles.npz`` (:func:`save_muscle_arrays`). The cycle file is then rewritten with the
``contact_*`` variables (:func:`contact_variables`, names of :mod:`kneetribo.variables`)
and the attribute ``knee_split = "contact"``; non-converged frames are listed with their
reasons in the attribute ``contact_failed_frames`` and in the run's summary.
"""

from __future__ import annotations

import hashlib
import json
import time
from collections.abc import Callable
from dataclasses import dataclass, fields
from functools import partial
from pathlib import Path

import numpy as np

from kneetribo.msk.cache import StepCache, StepResult
from kneetribo.msk.knee.contact_split import ContactSplitCycle
from kneetribo.msk.settings import MskSettings

#: DM's files the contact step reads, under the data root.
DM_MODEL = "grand-challenge-dm/model/DM.osim"
DM_MESHES = (
    "grand-challenge-dm/implant/tibial_insert_contact.stl",
    "grand-challenge-dm/implant/femoral_component_contact.stl",
)
#: The cycle-file attribute that names the split (absent: the free-body split of stage 2).
SPLIT_ATTR = "knee_split"
NOTE = (
    "force-dependent knee on DM's implant (DM.osim ligaments, elastic-foundation contact of "
    "the implant meshes; muscles re-recruited with the implant's knee-flexion equation, "
    "experimental) whatever the subject"
)
NOTE_UNCOUPLED = (
    "force-dependent knee on DM's implant (secondary kinematics from the equilibrium of "
    "DM.osim's ligaments and the elastic-foundation contact of the implant meshes under the "
    "1-DOF knee's reaction; muscle forces from the 1-DOF knee's static optimisation) "
    "whatever the subject"
)


def knee_note(settings: MskSettings) -> str:
    """What the contact step computed, for the summary and the cycle files."""
    return NOTE if settings.knee_muscle_coupling else NOTE_UNCOUPLED


@dataclass(frozen=True)
class MuscleInputs:
    """The stage-1 files the muscle-coupled knee reads.

    Attributes
    ----------
    motion : Path
        Inverse-kinematics motion (``ik.mot``).
    so_forces, so_activations : Path
        Static-optimisation forces and activations (``.sto``).
    """

    motion: Path
    so_forces: Path
    so_activations: Path


#: Per-frame arrays of the muscle coupling saved next to ``contact.npz``.
MUSCLE_ARRAYS = ("muscle_force_N", "so_muscle_force_N", "passive_flexion_moment_Nm",
                 "flexion_residual_Nm", "outer_iterations", "outer_converged")


@dataclass(frozen=True)
class ContactStep:
    """The contact split of one cycle file.

    Attributes
    ----------
    cycle_file : Path
    split : ContactSplitCycle
    step : StepResult
    """

    cycle_file: Path
    split: ContactSplitCycle
    step: StepResult
    muscles: dict | None = None

    def failed(self) -> list[dict]:
        """The frames that did not converge (secondary equilibrium, or with the muscle
        coupling the knee-flexion equation): percent index, time and reason."""
        out = {f: {"frame": f, "time_s": t, "reason": r}
               for f, t, r in self.split.failed_frames()}
        if self.muscles is not None:
            for j, f in enumerate(self.split.frames):
                f = int(f)
                if f not in out and not bool(self.muscles["outer_converged"][j]):
                    out[f] = {"frame": f, "time_s": float(self.split.time_s[j]),
                              "reason": "flexion equation open after "
                                        f"{int(self.muscles['outer_iterations'][j])} outer "
                                        "iterations (|residual| = "
                                        f"{abs(self.muscles['flexion_residual_Nm'][j]):.2f}"
                                        " N m)"}
        return [out[k] for k in sorted(out)]


def dm_data_dir() -> Path:
    """The data root holding DM's model and implant meshes (``$KNEETRIBO_DATA`` or the
    example-data cache, as :func:`kneetribo.data.example_file`)."""
    from kneetribo.data import example_file

    return example_file(DM_MODEL).parents[2]


def check_implant_knee(model, settings: MskSettings) -> None:
    """Raise :class:`~kneetribo.errors.InputError` (one line) if the force-dependent knee
    cannot be placed in ``model``: it needs the 1-DOF knee ``walker_knee_<s>`` of the
    Rajagopal family (its joint reaction and child frame) and DM's implant knee (DM.osim and
    the implant contact meshes under the data root)."""
    from kneetribo.errors import InputError
    from kneetribo.msk.knee.contact_split import ReactionFrameMap

    joint = f"walker_knee_{settings.suffix}"
    try:
        ReactionFrameMap.from_scaled_model(model, joint=joint, side=settings.side)
    except InputError as exc:
        raise InputError(f"--knee force-dependent needs a model with the 1-DOF knee {joint!r} "
                         f"(Rajagopal family) to place DM's implant knee in: {exc} "
                         "(use --knee free-body)") from None
    root = dm_data_dir()
    missing = [p for p in (DM_MODEL, *DM_MESHES) if not (root / p).is_file()]
    if missing:
        raise InputError(f"--knee force-dependent needs DM's implant knee: {', '.join(missing)} "
                         f"not found under {root}")


def _array_digest(*arrays) -> str:
    h = hashlib.sha256()
    for a in arrays:
        a = np.ascontiguousarray(np.asarray(a, dtype=float))
        h.update(str(a.shape).encode())
        h.update(a.tobytes())
    return h.hexdigest()


def load_contact_cycle(path) -> ContactSplitCycle:
    """A :class:`ContactSplitCycle` back from :meth:`ContactSplitCycle.save_npz`."""
    with np.load(path, allow_pickle=False) as data:
        stored = dict(data)
    values = {}
    for f in fields(ContactSplitCycle):
        if f.name in stored:
            v = stored[f.name]
            if f.name in ("secondary_names", "status"):
                v = tuple(str(x) for x in v)
            elif f.name == "source":
                v = str(v)
            values[f.name] = v
        else:  # a dict field, stored per compartment
            prefix = f.name + "_"
            values[f.name] = {k[len(prefix):]: v for k, v in stored.items()
                              if k.startswith(prefix) and k[len(prefix):] in
                              ("medial", "lateral", "total")}
    values["converged"] = np.asarray(values["converged"], dtype=bool)
    return ContactSplitCycle(**values)


#: Frames between two progress lines of the contact step.
PROGRESS_EVERY = 10


def _frame_progress(progress, start: float):
    if progress is None:
        return None

    def report(j, n, _row):
        if (j + 1) % PROGRESS_EVERY == 0 or j + 1 == n:
            progress(f"contact: frame {j + 1}/{n} ({time.perf_counter() - start:.0f} s)")

    return report


def _solve(folder: Path, *, cycle_file: Path, model: Path, settings: MskSettings,
           data_dir: Path, muscles: MuscleInputs | None, progress=None) -> dict:
    from kneetribo.io.cycle_files import read_stage1_cycle
    from kneetribo.msk.knee.contact_split import ReactionFrameMap, solve_contact_cycle
    from kneetribo.msk.knee.equilibrium import KneeEquilibrium

    reaction = read_stage1_cycle(cycle_file)
    knee = KneeEquilibrium.from_dm(data_dir, folder / "model")
    fmap = ReactionFrameMap.from_scaled_model(
        model, joint=f"walker_knee_{settings.suffix}", side=settings.side)
    extra = {}
    if settings.knee_muscle_coupling:
        from kneetribo.msk.knee.force_dependent_knee import (
            FdkSettings,
            MuscleCycle,
            solve_force_dependent_cycle,
        )
        from kneetribo.msk.knee.muscle_levers import MuscleLeverEvaluator

        if muscles is None:
            raise ValueError("the muscle-coupled knee needs the IK motion and the static "
                             "optimisation's files (MuscleInputs)")
        levers = MuscleLeverEvaluator(model, muscles.motion, side=settings.side)
        so = MuscleCycle.from_static_optimization(muscles.so_forces, muscles.so_activations,
                                                  levers.muscles, reaction.time_s)
        fdk = solve_force_dependent_cycle(
            knee, reaction, levers, so, frame_map=fmap,
            settings=FdkSettings(exponent=settings.activation_exponent),
            progress=_frame_progress(progress, time.perf_counter()))
        split = fdk.contact
        np.savez_compressed(folder / "muscles.npz", muscles=np.asarray(fdk.muscles),
                            **{k: getattr(fdk, k) for k in MUSCLE_ARRAYS})
        extra = {
            "outer_iterations_mean": float(np.mean(fdk.outer_iterations)),
            "flexion_residual_max_Nm": float(np.max(np.abs(fdk.flexion_residual_Nm))),
            "flexion_open_frames": int(np.sum(~fdk.outer_converged)),
        }
    else:
        split = solve_contact_cycle(knee, reaction, frame_map=fmap,
                                    progress=_frame_progress(progress, time.perf_counter()))
    split.save_npz(folder / "contact.npz")
    return {
        **extra,
        "frames": int(len(split.time_s)),
        "converged": int(np.sum(split.converged)),
        "seconds_per_frame_median": float(np.median(split.time_per_frame_s)),
        "seconds_per_frame_max": float(np.max(split.time_per_frame_s)),
        "failed": [list(x) for x in split.failed_frames()],
    }


def run_contact_step(cache: StepCache, cycle_file: Path, *, model: Path,
                     settings: MskSettings, data_dir: Path | None = None,
                     muscles: MuscleInputs | None = None,
                     progress: Callable[[str], None] | None = None) -> ContactStep:
    """Solve (or take from the cache) the force-dependent knee of one cycle file
    (``progress`` gets a line every :data:`PROGRESS_EVERY` frames)."""
    from kneetribo.io.cycle_files import read_stage1_cycle

    data_dir = Path(data_dir) if data_dir is not None else dm_data_dir()
    reaction = read_stage1_cycle(cycle_file)
    parts = {
        "reaction": _array_digest(reaction.time_s, reaction.force_N, reaction.moment_Nm,
                                  *(reaction.pose[k] for k in sorted(reaction.pose))),
        "side": settings.side,
        "model": Path(model),
        "dm": Path(data_dir) / DM_MODEL,
        "meshes": [Path(data_dir) / m for m in DM_MESHES],
        "knee_model": settings.knee_model,
        "muscle_coupling": settings.knee_muscle_coupling,
    }
    if settings.knee_muscle_coupling:
        if muscles is None:
            raise ValueError("the muscle-coupled knee needs the IK motion and the static "
                             "optimisation's files (MuscleInputs)")
        parts.update({"motion": Path(muscles.motion), "so_forces": Path(muscles.so_forces),
                      "so_activations": Path(muscles.so_activations),
                      "exponent": settings.activation_exponent})
    work = partial(_solve, cycle_file=Path(cycle_file), model=Path(model), settings=settings,
                   data_dir=data_dir, muscles=muscles, progress=progress)
    step = cache.run("contact", parts, work)
    muscle_arrays = None
    if (step.folder / "muscles.npz").exists():
        with np.load(step.folder / "muscles.npz", allow_pickle=False) as data:
            muscle_arrays = dict(data)
    return ContactStep(Path(cycle_file), load_contact_cycle(step.folder / "contact.npz"), step,
                       muscle_arrays)


def contact_variables(split: ContactSplitCycle, muscles: dict | None = None, *,
                      cutoff_hz: float | None = 6.0) -> dict:
    """The ``contact_*`` cycle variables: name → (dims, values, attrs) on ``percent``
    (with ``muscles``, the arrays of ``muscles.npz``, the muscle-coupling ones too). The
    surface velocities from the CoP paths are low-passed at ``cutoff_hz`` (stage 1's
    ``lowpass_hz``) as a periodic cycle."""
    from kneetribo.msk.knee.contact_paths import contact_velocities
    from kneetribo.variables import CONTACT_SECONDARY, attrs

    dims = ("percent",)
    out = {}

    def put(name, values):
        out[name] = (dims, np.asarray(values, dtype=float), attrs(name))

    for c in ("medial", "lateral", "total"):
        f = np.asarray(split.force_N[c], dtype=float)
        put(f"contact_force_normal_{c}_N", -f[:, 1])
        for j, a in enumerate("xyz"):
            put(f"contact_force_{c}_{a}_N", f[:, j])
    for c in ("medial", "lateral"):
        put(f"contact_cop_ap_{c}_m", split.cop_ap_m[c])
        put(f"contact_cop_ml_{c}_m", split.cop_ml_m[c])
        put(f"contact_area_{c}_m2", split.contact_area_m2[c])
        put(f"contact_peak_pressure_{c}_Pa", split.peak_pressure_Pa[c])
    names = list(split.secondary_names)
    for n, unit, _ in CONTACT_SECONDARY:
        put(f"contact_{n}_{unit}", split.secondary[:, names.index(n)])
    put("contact_medial_share", split.medial_share)
    put("contact_ligament_force_total_N", split.ligament_force_total_N)
    put("contact_force_residual_N", split.force_residual_N)
    put("contact_moment_residual_Nm", split.moment_residual_Nm)
    put("contact_converged", split.converged.astype(float))
    for c, (u_fem, u_tib) in contact_velocities(split, cutoff_hz).items():
        put(f"contact_u_fem_{c}_m_per_s", u_fem)
        put(f"contact_u_tib_{c}_m_per_s", u_tib)
    if muscles is not None:
        put("contact_passive_flexion_moment_Nm", muscles["passive_flexion_moment_Nm"])
        put("contact_flexion_residual_Nm", muscles["flexion_residual_Nm"])
        put("contact_muscle_force_change_N", np.sum(muscles["muscle_force_N"]
                                                    - muscles["so_muscle_force_N"], axis=1))
        put("contact_outer_iterations", muscles["outer_iterations"])
    return out


def add_contact_to_cycle_file(result: ContactStep, cutoff_hz: float | None = 6.0) -> list[str]:
    """Rewrite the cycle's NetCDF and CSV with the ``contact_*`` variables and attributes."""
    import xarray as xr

    from kneetribo.msk.outputs import write_cycle_files

    path = result.cycle_file
    with xr.open_dataset(path) as ds:
        ds = ds.load()
    if len(ds["percent"]) != len(result.split.time_s):
        raise ValueError(f"{path}: the contact split has {len(result.split.time_s)} frames, "
                         f"the cycle {len(ds['percent'])}")
    variables = {n: (v.dims, v.values, dict(v.attrs)) for n, v in ds.data_vars.items()
                 if not n.startswith("contact_")}
    variables.update(contact_variables(result.split, result.muscles, cutoff_hz=cutoff_hz))
    attrs = dict(ds.attrs)
    attrs.update({
        SPLIT_ATTR: "contact",
        "knee_model": "force-dependent",
        "knee_muscle_coupling": int(result.muscles is not None),
        "contact_model": NOTE if result.muscles is not None else NOTE_UNCOUPLED,
        "contact_frames_converged": int(np.sum(result.split.converged)),
        "contact_failed_frames": json.dumps(result.failed()),
    })
    return write_cycle_files(path.with_suffix(""), variables, ds["percent"].values, attrs)


def contact_force_peaks(split: ContactSplitCycle, body_weight_N: float) -> dict:
    """Stance peaks and trough of the total contact force ``|F_med| + |F_lat|`` [BW] and the
    medial share at each peak (:func:`kneetribo.msk.gait_cycles.stance_peaks`; a peak that
    is not clear is reported with ``clear = False``, the trough only with two clear peaks)."""
    from kneetribo.msk.gait_cycles import percent_cycle, stance_peaks

    total = (split.force_magnitude_N("medial") + split.force_magnitude_N("lateral"))
    pc = percent_cycle(len(total))
    peaks = stance_peaks(pc, total / body_weight_N)
    share = split.medial_share
    out = {}
    for k, (i, clear) in enumerate(((peaks.peak1_index, peaks.peak1_clear),
                                    (peaks.peak2_index, peaks.peak2_clear)), start=1):
        out[f"peak{k}"] = {"bw": float(total[i] / body_weight_N), "percent": float(pc[i]),
                           "clear": bool(clear), "medial_share": float(share[i])}
    t = peaks.trough_index
    out["trough"] = None if t is None else {"bw": float(total[t] / body_weight_N),
                                            "percent": float(pc[t])}
    return out


def contact_summary(results: list[ContactStep], body_weight_N: float | None = None) -> dict:
    """The summary's ``contact_split`` entry: per cycle frames, convergence, failures, time
    (and with ``body_weight_N`` the stance peaks of the contact force,
    :func:`contact_force_peaks`)."""
    cycles = {}
    for r in results:
        split = r.split
        cycles[r.cycle_file.name] = {
            "frames": int(len(split.time_s)),
            "converged": int(np.sum(split.converged)),
            "failed": r.failed(),
            "seconds": r.step.seconds,
            "cached": r.step.hit,
            "medial_share_range": [float(np.nanmin(split.medial_share)),
                                   float(np.nanmax(split.medial_share))],
        }
        if body_weight_N is not None:
            cycles[r.cycle_file.name]["force_peaks"] = contact_force_peaks(split, body_weight_N)
    coupled = all(r.muscles is not None for r in results)
    return {"knee": NOTE if coupled else NOTE_UNCOUPLED, "cycles": cycles}


__all__ = [
    "ContactStep",
    "add_contact_to_cycle_file",
    "contact_summary",
    "contact_variables",
    "dm_data_dir",
    "load_contact_cycle",
    "run_contact_step",
]
