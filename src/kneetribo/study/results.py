"""Collect a study's finished tasks into one dataset (``study.nc``), figures and a report.

The dataset's layout (dimensions subject × cycle × compartment × percent, variables, units,
provenance attributes) is documented in ``docs/results.md``.
"""

from __future__ import annotations

import datetime as _dt
import json
from collections.abc import Callable
from pathlib import Path

import numpy as np

from kneetribo import __version__
from kneetribo.cycles import COMPARTMENTS
from kneetribo.msk.gait_cycles import body_weight_n
from kneetribo.study.tasks import PERCENT
from kneetribo.variables import attrs as variable_attrs

#: Per-percent variables of a tribo task file (the keys of
#: :func:`kneetribo.chain.cycle_percent_summary`), named as in :mod:`kneetribo.variables`.
CURVES = (
    "contact_load_N",
    "femur_velocity_m_per_s",
    "tibia_velocity_m_per_s",
    "entrainment_velocity_m_per_s",
    "sliding_velocity_m_per_s",
    "max_total_pressure_Pa",
    "film_parameter_min",
    "film_parameter_central",
    "min_film_thickness_m",
    "asperity_load_share",
)


#: Per-percent variables of the force-dependent knee copied from the stage-1 cycle files:
#: per (subject, cycle) and, for ``contact_cop_{ap,ml}_m``, per compartment.
KNEE_CURVES = ("contact_ligament_force_total_N", "contact_medial_share",
               "contact_passive_flexion_moment_Nm", "contact_converged")
KNEE_COMPARTMENT_CURVES = ("contact_cop_ap_m", "contact_cop_ml_m")


def _secondary_names() -> tuple[str, ...]:
    from kneetribo.variables import CONTACT_SECONDARY

    return tuple(f"contact_{n}_{u}" for n, u, _ in CONTACT_SECONDARY)


def _knee_model_curves(task_files, subjects, n_cycles) -> dict:
    """The force-dependent knee's curves from the stage-1 cycle files the tribo tasks read
    (``{name: (dims, array)}``; empty when no cycle has them)."""
    import xarray as xr

    names = (*_secondary_names(), *KNEE_CURVES)
    out2 = {n: np.full((len(subjects), n_cycles, len(PERCENT)), np.nan) for n in names}
    out3 = {n: np.full((len(subjects), n_cycles, 2, len(PERCENT)), np.nan)
            for n in KNEE_COMPARTMENT_CURVES}
    seen, found = set(), False
    for task, _ in task_files:
        key = (task.subject, task.cycle)
        if task.source_kind != "knee_reaction" or key in seen:
            continue
        seen.add(key)
        i, j = subjects.index(task.subject), task.cycle - 1
        try:
            ds = xr.open_dataset(task.source_path)
        except (OSError, ValueError):
            continue
        with ds:
            if "contact_converged" not in ds or len(ds["percent"]) != len(PERCENT):
                continue
            found = True
            for n in names:
                if n in ds:
                    out2[n][i, j] = ds[n].values
            for n in KNEE_COMPARTMENT_CURVES:
                for k, c in enumerate(COMPARTMENTS):
                    per = n[: -len("_m")] + f"_{c}_m"  # contact_cop_ap_medial_m
                    if per in ds:
                        out3[n][i, j, k] = ds[per].values
    if not found:
        return {}
    dims2, dims3 = ("subject", "cycle", "percent"), ("subject", "cycle", "compartment", "percent")
    # a curve no cycle has (e.g. the muscle coupling's, when it was off) is left out
    return {**{n: (dims2, v) for n, v in out2.items() if np.isfinite(v).any()},
            **{n: (dims3, v) for n, v in out3.items() if np.isfinite(v).any()}}


def build_dataset(study, task_files: list[tuple[object, Path | None]], input_files: dict):
    """The study dataset from its tribo tasks' result files.

    Parameters
    ----------
    study : kneetribo.study.config.Study
    task_files : list of (TriboTask, Path or None)
        Every planned tribo task and its result file (None if it failed).
    input_files : dict of str to str
        Input path → SHA-256 (provenance).
    """
    import xarray as xr

    subjects = [s.name for s in study.config.subjects]
    n_cycles = max([t.cycle for t, _ in task_files], default=1)
    shape4 = (len(subjects), n_cycles, 2, len(PERCENT))
    shape3 = shape4[:3]
    curves = {name: np.full(shape4, np.nan) for name in CURVES}
    knee = np.full(shape4[:2] + (len(PERCENT),), np.nan)
    duration = np.full(shape4[:2], np.nan)
    valid = np.zeros(shape4[:2], dtype=np.int8)
    completed = np.full(shape3, -2, dtype=np.int8)  # -2: no such cycle
    impulse = np.full(shape3, np.nan)
    energy = np.full(shape3, np.nan)
    lifted = np.full(shape3, np.nan)
    splits: dict[str, set[str]] = {name: set() for name in subjects}
    wear = _WearArrays(shape3)
    for task, path in task_files:
        i, j, k = subjects.index(task.subject), task.cycle - 1, COMPARTMENTS.index(task.compartment)
        valid[i, j] = 1
        if path is None:
            completed[i, j, k] = -1
            continue
        with xr.open_dataset(path) as ds:
            for name in CURVES:
                curves[name][i, j, k] = ds[name].values
            knee[i, j] = ds["knee_force_total_N"].values
            duration[i, j] = ds.attrs["cycle_duration_s"]
            completed[i, j, k] = int(ds.attrs["completed"])
            impulse[i, j, k] = ds.attrs["solid_friction_impulse_N_s"]
            energy[i, j, k] = ds.attrs["solid_friction_energy_J"]
            lifted[i, j, k] = ds.attrs["lift_off_fraction"]
            default = "free-body" if task.source_kind == "knee_reaction" else "given"
            splits[task.subject].add(str(ds.attrs.get("knee_split", default)))
            wear.read(ds, (i, j, k), f"{task.subject} {task.compartment}")
    # A cycle that did not finish has a partial friction integral: not comparable.
    impulse_complete = np.where(completed == 1, impulse, np.nan)
    largest = np.nanmax(impulse_complete) if np.any(np.isfinite(impulse_complete)) else np.nan
    mass = np.array([s.mass_kg for s in study.config.subjects])
    bw = np.array([body_weight_n(m) for m in mass])  # standard gravity, as stage 1

    def var(dims, values, name):
        return xr.Variable(dims, values, variable_attrs(name))

    d4 = ("subject", "cycle", "compartment", "percent")
    d3 = ("subject", "cycle", "compartment")
    data = {name: var(d4, values, name) for name, values in curves.items()}
    per_subject_cycle = {
        "cycle_valid": valid,
        "cycle_duration_s": duration,
    }
    data["body_mass_kg"] = var(("subject",), mass, "body_mass_kg")
    for name, values in per_subject_cycle.items():
        data[name] = var(("subject", "cycle"), values, name)
    data["knee_force_total_N"] = var(("subject", "cycle", "percent"), knee, "knee_force_total_N")
    data["knee_force_total_bw"] = var(
        ("subject", "cycle", "percent"), knee / bw[:, None, None], "knee_force_total_bw"
    )
    per_compartment = {
        "solid_friction_impulse_N_s": impulse,
        "solid_friction_energy_J": energy,
        "solid_friction_normalised": impulse_complete / largest,
        "tribo_completed": completed,
        "lift_off_fraction": lifted,
    }
    for name, values in per_compartment.items():
        data[name] = var(d3, values, name)
    for name, (dims, values) in _knee_model_curves(task_files, subjects, n_cycles).items():
        data[name] = var(dims, values, name)
    data.update(wear.variables(completed, var))
    return xr.Dataset(
        data,
        coords={
            "subject": ("subject", np.array(subjects, dtype=object)),
            "cycle": ("cycle", np.arange(1, n_cycles + 1)),
            "compartment": ("compartment", np.array(COMPARTMENTS, dtype=object)),
            "percent": ("percent", PERCENT, {"units": "%", "long_name": "percent of gait cycle"}),
            "insert_ap_m": ("insert_ap", wear.insert_ap_m(), variable_attrs("insert_ap_m")),
        },
        attrs={
            "title": f"kneetribo study {study.config.name}",
            "study_name": study.config.name,
            "kneetribo_version": __version__,
            "created_utc": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
            "study_file_sha256": study.sha256,
            "study_toml": study.text,
            "settings_json": study.settings_json(),
            "input_sha256_json": json.dumps(input_files, sort_keys=True),
            # per subject, where the compartment loads came from (free-body split, contact
            # split on DM's implant knee, or given loads)
            "knee_split_json": json.dumps(
                {name: " + ".join(sorted(v)) or "none" for name, v in splits.items()},
                sort_keys=True,
            ),
            "conventions": "SI units; velocities positive anterior (tibia frame); see "
            "docs/results.md",
            **wear.attrs(),
        },
    )


class _WearArrays:
    """The wear stage's per-task results gathered into study arrays (NaN where absent)."""

    def __init__(self, shape3: tuple[int, int, int]):
        self.shape3 = shape3
        self.volume = np.full(shape3, np.nan)
        self.cross_shear = np.full(shape3, np.nan)
        self.depth: dict[tuple, np.ndarray] = {}
        self.grid: np.ndarray | None = None
        self.factors: set[float] = set()
        self.notes: dict[str, set[str]] = {}

    def read(self, ds, index: tuple, label: str) -> None:
        if "wear_volume_rate_mm3_per_Mc" not in ds.attrs:
            return
        self.volume[index] = ds.attrs["wear_volume_rate_mm3_per_Mc"]
        self.cross_shear[index] = ds.attrs["cross_shear_ratio"]
        self.factors.add(float(ds.attrs["wear_factor_m3_per_N_m"]))
        self.notes.setdefault(label, set()).add(str(ds.attrs["cross_shear_note"]))
        grid = ds["insert_ap_m"].values
        if self.grid is None:
            self.grid = grid
        if grid.shape == self.grid.shape and np.allclose(grid, self.grid):
            self.depth[index] = ds["wear_depth_per_cycle_m"].values

    def insert_ap_m(self) -> np.ndarray:
        if self.grid is not None:
            return self.grid
        from kneetribo.stages.wear import DEFAULT_INSERT_AP_M

        return np.asarray(DEFAULT_INSERT_AP_M)

    def variables(self, completed: np.ndarray, var) -> dict:
        from kneetribo.physics.wear import per_million_cycles

        grid = self.insert_ap_m()
        depth = np.full(self.shape3 + (grid.size,), np.nan)
        for index, values in self.depth.items():
            depth[index] = per_million_cycles(values)
        done = completed == 1  # a stopped cycle's wear is partial: not comparable
        d3 = ("subject", "cycle", "compartment")
        return {
            "wear_volume_rate_mm3_per_Mc": var(
                d3, np.where(done, self.volume, np.nan), "wear_volume_rate_mm3_per_Mc"
            ),
            "wear_depth_rate_m_per_Mc": var(
                d3 + ("insert_ap",),
                np.where(done[..., None], depth, np.nan),
                "wear_depth_rate_m_per_Mc",
            ),
            "cross_shear_ratio": var(d3, self.cross_shear, "cross_shear_ratio"),
        }

    def attrs(self) -> dict:
        if not self.factors:
            return {"wear_note": "no wear stage: the study has no [wear] section"}
        return {
            "wear_factor_m3_per_N_m": ", ".join(f"{k:.6g}" for k in sorted(self.factors)),
            "wear_note": "Archard on the asperity pressure of stage 3; the depth map is a "
            "line-contact map along each compartment's AP contact line (docs/wear.md)",
            "cross_shear_note_json": json.dumps(
                {k: " | ".join(sorted(v)) for k, v in self.notes.items()}, sort_keys=True
            ),
        }


def _input_digests(study) -> dict[str, str]:
    from kneetribo.msk.cache import file_digest

    paths: set[str] = set()
    for subject in study.config.subjects:
        for trial in subject.trials:
            for key in ("markers", "grf", "external_loads", "static", "subject_model"):
                value = getattr(trial, key)
                if value:
                    paths.add(str(study.resolve(value, key)))
            for key in ("compartment_loads", "knee_reaction"):
                for value in getattr(trial, key) or []:
                    paths.add(str(study.resolve(value, key)))
    implant = study.config.implant
    for value in (
        implant.femoral_stl,
        implant.tibial_stl,
        study.config.roughness.asperity_set_file,
    ):
        if value:
            paths.add(str(study.resolve(value, "implant")))
    return {p: file_digest(p) for p in sorted(paths) if Path(p).is_file()}


def collect_study(study, out_dir: Path, tribo_tasks, run, log: Callable[[str], None]) -> None:
    """Write ``study.nc``, the figures and ``report.html``; fills ``run``'s paths."""
    from kneetribo.io.results import write_netcdf_atomic

    files = [
        (t, Path(t.result_path) if Path(t.result_path).is_file() else None) for t in tribo_tasks
    ]
    if not any(p is not None for _, p in files):
        log("no tribo task finished: no dataset written")
        return
    dataset = build_dataset(study, files, _input_digests(study))
    run.dataset_path = write_netcdf_atomic(dataset, out_dir / "study.nc")
    log(f"dataset → {run.dataset_path}")
    try:
        from kneetribo.plotting.study import write_study_figures
        from kneetribo.report import write_html_report
    except ImportError as exc:  # plotting is optional at run time; the dataset is the result
        log(f"figures and report skipped ({exc})")
        return
    run.figures = write_study_figures(dataset, out_dir / "figures")
    run.report_path = write_html_report(
        dataset,
        run.figures,
        out_dir / "report.html",
        title=f"kneetribo study “{study.config.name}”",
        failures=run.failures,
    )
    log(f"figures → {out_dir / 'figures'}; report → {run.report_path}")
