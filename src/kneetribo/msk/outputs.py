"""Stage-1 outputs: per cycle a NetCDF dataset and a CSV, the figure of the total knee force,
and the run's summary (:class:`MskResult`, also written as JSON)."""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from kneetribo.io.atomic import atomic_write_text
from kneetribo.io.sto import Table
from kneetribo.msk import gait_cycles as gc
from kneetribo.msk.knee_pose import KNEE_POSE_VARIABLES
from kneetribo.msk.settings import MskSettings


@dataclass
class MskResult:
    """Summary of a pipeline run (also written as ``summary.json``)."""

    subject: str
    side: str
    mass_kg: float
    cycles_s: list[tuple[float, float]]
    peak_force_bw: list[float]
    peak_force_bw_first_half: list[float]
    peak_force_bw_second_half: list[float]
    residual_force_n: dict
    residual_moment_nm: dict
    marker_rms_m: dict
    marker_max_m: dict
    so_failed_times_s: list[float]
    step_seconds: dict
    cache_hits: dict
    outputs: dict = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)
    #: Peaks of the axial compressive force −F_y (tibia frame) [BW], first / second peak.
    peak_axial_bw_first_half: list[float] = field(default_factory=list)
    peak_axial_bw_second_half: list[float] = field(default_factory=list)
    #: Per cycle, whether each window maximum above is a clear stance peak of the total force
    #: (:func:`kneetribo.msk.gait_cycles.stance_peaks`: a local maximum rising ≥ 3 % above
    #: the trough between them) and the trough [BW] (None with fewer than two clear peaks).
    stance_peaks: list[dict] = field(default_factory=list)
    #: Largest reserve torque of the chosen leg (any coordinate) over the cycles [N·m].
    reserve_max_nm: float = 0.0
    #: Frames first left unsolved by the optimiser and solved by the retry [s].
    so_retried_times_s: list[float] = field(default_factory=list)
    #: ``"free-body"`` (stage 2 splits the reaction) or ``"contact"`` (the cycle files carry
    #: the contact split on DM's implant knee, :mod:`kneetribo.msk.knee.contact_step`).
    knee_split: str = "free-body"
    #: With the contact split: per cycle file its frames, converged count, the frames that
    #: did not converge with their reasons, time; and which knee was used.
    contact_split: dict = field(default_factory=dict)

    def cycle_files(self) -> list[Path]:
        """The per-cycle NetCDF files, in cycle order."""
        paths = [Path(v[0]) for k, v in self.outputs.items() if k.startswith("cycle")]
        return sorted(paths, key=lambda p: int(p.stem.rsplit("cycle", 1)[1]))


@dataclass(frozen=True)
class StageOneTables:
    """What the outputs are made of.

    Attributes
    ----------
    motion : Table
        IK coordinates.
    ik_errors : Table
        IK marker errors.
    inverse_dynamics : Table
        ID generalised forces (the pelvis residuals).
    reaction : Table
        Joint reaction of ``joint`` on the tibia, in the tibia frame.
    so_forces : Table
        Static-optimisation actuator forces (the reserves).
    so_failed_times_s : list of float
        Frames static optimisation left unsolved [s].
    joint : str
        The knee joint (``walker_knee_r`` / ``_l``).
    knee_pose : dict or None
        The model's femur-in-tibia pose over the knee angle
        (:func:`kneetribo.msk.knee_pose.knee_pose_table`); it is interpolated over the
        trial's knee angle and written as ``knee_pose_*`` variables for stage 2.
    """

    motion: Table
    ik_errors: Table
    inverse_dynamics: Table
    reaction: Table
    so_forces: Table
    so_failed_times_s: list[float]
    joint: str
    knee_pose: dict[str, np.ndarray] | None = None


@dataclass(frozen=True)
class _Series:
    """The time series the cycles are cut from, and the labels written."""

    time_s: np.ndarray
    force: np.ndarray
    moment: np.ndarray
    total: np.ndarray
    knee_coordinates: list[str]
    residual_force_labels: list[str]
    residual_moment_labels: list[str]
    reserve_labels: list[str]


def _series(tables: StageOneTables, settings: MskSettings) -> _Series:
    s = settings.suffix
    child = f"tibia_{s}"
    prefix = f"{tables.joint}_on_{child}_in_{child}_"
    reaction = tables.reaction
    force = np.column_stack([reaction.column(prefix + c) for c in ("fx", "fy", "fz")])
    moment = np.column_stack([reaction.column(prefix + c) for c in ("mx", "my", "mz")])
    return _Series(
        time_s=reaction.time_s,
        force=force,
        moment=moment,
        total=np.linalg.norm(force, axis=1),
        knee_coordinates=[
            c
            for c in tables.motion.labels
            if "knee" in c and c.endswith(f"_{s}") or c.endswith(f"knee_angle_{s}_beta")
        ],
        residual_force_labels=[f"pelvis_t{a}_force" for a in "xyz"],
        residual_moment_labels=[
            "pelvis_tilt_moment",
            "pelvis_list_moment",
            "pelvis_rotation_moment",
        ],
        reserve_labels=[
            lab
            for lab in tables.so_forces.labels
            # the chosen leg's only: the other leg's may be strong on purpose (see MskSettings)
            if lab.startswith("reserve_")
            and not lab.startswith("reserve_pelvis")
            and lab.endswith(f"_{s}")
        ],
    )


def _reaction_variables(series: _Series, norm, bw: float) -> dict:
    variables = {}
    t = series.time_s
    for j, axis in enumerate("xyz"):
        variables[f"knee_force_{axis}"] = (
            ("percent",),
            norm(t, series.force[:, j]),
            {
                "units": "N",
                "long_name": f"knee joint reaction force on the tibia, {axis} (tibia frame)",
            },
        )
        variables[f"knee_moment_{axis}"] = (
            ("percent",),
            norm(t, series.moment[:, j]),
            {
                "units": "N m",
                "long_name": f"knee joint reaction moment on the tibia, {axis} (tibia frame)",
            },
        )
    total_cycle = norm(t, series.total)
    variables["knee_force_total"] = (
        ("percent",),
        total_cycle,
        {"units": "N", "long_name": "magnitude of the tibiofemoral reaction force"},
    )
    variables["knee_force_total_bw"] = (
        ("percent",),
        total_cycle / bw,
        {"units": "1", "long_name": "tibiofemoral reaction force in body weights"},
    )
    variables["knee_force_axial"] = (
        ("percent",),
        -variables["knee_force_y"][1],
        {
            "units": "N",
            "long_name": "compressive tibiofemoral force along the tibia axis (-F_y)",
        },
    )
    return variables


def _kinematic_variables(
    series: _Series, tables: StageOneTables, settings: MskSettings, norm
) -> dict:
    variables = {}
    motion = tables.motion
    for name in series.knee_coordinates:
        values = motion.column(name)
        rotational = not name.endswith(("_tx", "_ty", "_tz"))
        if motion.in_degrees and rotational:
            values = np.deg2rad(values)
        unit = "rad" if rotational else "m"
        variables[name] = (("percent",), norm(motion.time_s, values), {"units": unit})
    knee_pose = tables.knee_pose
    if knee_pose is not None:
        angle = motion.column(f"knee_angle_{settings.suffix}")
        if motion.in_degrees:
            angle = np.deg2rad(angle)
        for name, unit, meaning in KNEE_POSE_VARIABLES:
            values = np.interp(angle, knee_pose["flexion_rad"], knee_pose[name])
            variables[f"knee_pose_{name}"] = (
                ("percent",),
                norm(motion.time_s, values),
                {"units": unit, "long_name": meaning + " (femur in the tibia's knee frame)"},
            )
    return variables


def _residual_variables(series: _Series, tables: StageOneTables, norm) -> dict:
    variables = {}
    id_table, so_forces, ik_errors = tables.inverse_dynamics, tables.so_forces, tables.ik_errors
    for label in series.residual_force_labels:
        variables[f"residual_{label}"] = (
            ("percent",),
            norm(id_table.time_s, id_table.column(label)),
            {"units": "N"},
        )
    for label in series.residual_moment_labels:
        variables[f"residual_{label}"] = (
            ("percent",),
            norm(id_table.time_s, id_table.column(label)),
            {"units": "N m"},
        )
    for label in series.reserve_labels:
        variables[label] = (
            ("percent",),
            norm(so_forces.time_s, so_forces.column(label)),
            {"units": "N m", "long_name": "reserve actuator torque from static optimisation"},
        )
    variables["marker_error_rms"] = (
        ("percent",),
        norm(ik_errors.time_s, ik_errors.column("marker_error_RMS")),
        {"units": "m"},
    )
    variables["marker_error_max"] = (
        ("percent",),
        norm(ik_errors.time_s, ik_errors.column("marker_error_max")),
        {"units": "m"},
    )
    return variables


def cycle_variables(
    tables: StageOneTables,
    settings: MskSettings,
    cycle: tuple[float, float],
    bw: float,
    percent: np.ndarray,
    series: _Series | None = None,
) -> dict:
    """The variables written for one cycle: name → (dims, values at ``percent``, attrs).

    In file order: time, the knee reaction (force and moment per axis, total, total in BW,
    axial), the knee coordinates, the knee pose, the pelvis residuals, the chosen leg's
    reserves and the marker errors. ``series`` (the tables' series, made once for all
    cycles) is made from ``tables`` when not given.
    """
    if series is None:
        series = _series(tables, settings)
    a, b = cycle

    def norm(time, values):
        return gc.normalise_cycle(time, values, a, b)

    return {
        "time_s": (("percent",), a + (b - a) * percent / 100.0, {"units": "s"}),
        **_reaction_variables(series, norm, bw),
        **_kinematic_variables(series, tables, settings, norm),
        **_residual_variables(series, tables, norm),
    }


def write_cycle_files(stem: Path, variables: dict, percent: np.ndarray, attrs: dict) -> list[str]:
    """``<stem>.nc`` and ``<stem>.csv`` of one cycle (both written atomically)."""
    import xarray as xr

    dataset = xr.Dataset(
        {name: xr.DataArray(v[1], dims=v[0], attrs=v[2]) for name, v in variables.items()},
        coords={
            "percent": (
                "percent",
                percent,
                {"units": "%", "long_name": "percent of gait cycle"},
            )
        },
        attrs=attrs,
    )
    from kneetribo.io.results import write_netcdf_atomic

    write_netcdf_atomic(dataset, stem.with_suffix(".nc"))
    header = ["percent", *variables]
    units = ["%", *(v[2]["units"] for v in variables.values())]
    rows = np.column_stack([percent, *(v[1] for v in variables.values())])
    lines = [",".join(header), ",".join(units)]
    lines += [",".join(f"{x:.6g}" for x in row) for row in rows]
    atomic_write_text(stem.with_suffix(".csv"), "\n".join(lines) + "\n")
    return [str(stem.with_suffix(".nc")), str(stem.with_suffix(".csv"))]


@dataclass
class _Statistics:
    """Statistics over the raw frames of the cycles (not the resampled curves)."""

    peaks: list[float] = field(default_factory=list)
    peaks1: list[float] = field(default_factory=list)
    peaks2: list[float] = field(default_factory=list)
    stance: list[dict] = field(default_factory=list)
    axial1: list[float] = field(default_factory=list)
    axial2: list[float] = field(default_factory=list)
    reserve_max: float = 0.0
    residual_f: list[np.ndarray] = field(default_factory=list)
    residual_m: list[np.ndarray] = field(default_factory=list)
    rms: list[np.ndarray] = field(default_factory=list)
    max: list[np.ndarray] = field(default_factory=list)

    def add(
        self,
        series: _Series,
        tables: StageOneTables,
        cycle: tuple[float, float],
        bw: float,
    ) -> None:
        a, b = cycle
        t = series.time_s
        in_cycle = (t >= a - 1e-9) & (t <= b + 1e-9)
        total_bw = series.total[in_cycle] / bw
        phase = (t[in_cycle] - a) / (b - a)
        self.peaks.append(float(np.max(total_bw)))
        # The two peaks of stance: loading response (0–35 %) and push-off (35–65 %).
        self.peaks1.append(float(np.max(total_bw[phase <= 0.35])))
        self.peaks2.append(float(np.max(total_bw[(phase > 0.35) & (phase <= 0.65)])))
        self.stance.append(_stance_peaks(100.0 * phase, total_bw))
        axial_bw = -series.force[:, 1][in_cycle] / bw
        self.axial1.append(float(np.max(axial_bw[phase <= 0.35])))
        self.axial2.append(float(np.max(axial_bw[(phase > 0.35) & (phase <= 0.65)])))
        so_forces = tables.so_forces
        in_so = (so_forces.time_s >= a - 1e-9) & (so_forces.time_s <= b + 1e-9)
        for label in series.reserve_labels:
            self.reserve_max = max(
                self.reserve_max, float(np.max(np.abs(so_forces.column(label)[in_so])))
            )
        id_table = tables.inverse_dynamics
        ids = (id_table.time_s >= a - 1e-9) & (id_table.time_s <= b + 1e-9)
        for labels, into in (
            (series.residual_force_labels, self.residual_f),
            (series.residual_moment_labels, self.residual_m),
        ):
            into.append(
                np.linalg.norm(np.column_stack([id_table.column(x)[ids] for x in labels]), axis=1)
            )
        ik_errors = tables.ik_errors
        iks = (ik_errors.time_s >= a - 1e-9) & (ik_errors.time_s <= b + 1e-9)
        self.rms.append(ik_errors.column("marker_error_RMS")[iks])
        self.max.append(ik_errors.column("marker_error_max")[iks])


def _stance_peaks(percent: np.ndarray, total_bw: np.ndarray) -> dict:
    """``stance_peaks`` of one cycle's raw total force as JSON-ready values."""
    p = gc.stance_peaks(percent, total_bw)
    t = p.trough_index
    return {"first_clear": bool(p.peak1_clear), "second_clear": bool(p.peak2_clear),
            "trough_bw": None if t is None else float(total_bw[t]),
            "trough_percent": None if t is None else float(percent[t])}


def _stats(values: np.ndarray) -> dict:
    values = np.asarray(values, dtype=float)
    return {"mean": float(np.nanmean(values)), "max": float(np.nanmax(values))}


def write_outputs(
    tables: StageOneTables,
    *,
    out_dir: Path,
    trial: str,
    settings: MskSettings,
    mass_kg: float,
    cycles: list[tuple[float, float]],
) -> MskResult:
    """Per-cycle NetCDF + CSV and the mean ± SD figure; returns the summary (without the
    run's step times, cache hits and notes)."""
    from kneetribo.plotting.msk import plot_knee_force_cycles

    series = _series(tables, settings)
    bw = gc.body_weight_n(mass_kg)
    child = f"tibia_{settings.suffix}"
    out_dir.mkdir(parents=True, exist_ok=True)
    percent = gc.percent_cycle(101)
    statistics = _Statistics()
    cycle_totals = []
    outputs = {}
    failed = tables.so_failed_times_s
    for k, (a, b) in enumerate(cycles, start=settings.cycle_index or 1):
        variables = cycle_variables(tables, settings, (a, b), bw, percent, series)
        attrs = {
            "trial": trial,
            "side": settings.side,
            "cycle": k,
            "cycle_start_s": a,
            "cycle_end_s": b,
            "mass_kg": mass_kg,
            "body_weight_n": bw,
            "frame": f"forces and moments of the femur on the tibia, in the {child} frame",
            "so_failed_frames_in_cycle": int(sum(a <= f <= b for f in failed)),
            "settings": json.dumps(asdict(settings)),
            "knee_split": "free-body",  # the contact step rewrites it
        }
        stem = out_dir / f"{trial}_{settings.side}_cycle{k}"
        outputs[f"cycle{k}"] = write_cycle_files(stem, variables, percent, attrs)
        statistics.add(series, tables, (a, b), bw)
        cycle_totals.append(variables["knee_force_total_bw"][1])

    figure = out_dir / f"{trial}_{settings.side}_knee_force_bw.png"
    plot_knee_force_cycles(
        figure, percent, np.asarray(cycle_totals), f"{trial} — {settings.side} knee"
    )
    outputs["figure"] = str(figure)
    residual_f = np.concatenate(statistics.residual_f)
    residual_m = np.concatenate(statistics.residual_m)
    return MskResult(
        subject=trial,
        side=settings.side,
        mass_kg=mass_kg,
        cycles_s=cycles,
        peak_force_bw=statistics.peaks,
        peak_force_bw_first_half=statistics.peaks1,
        peak_force_bw_second_half=statistics.peaks2,
        stance_peaks=statistics.stance,
        residual_force_n={**_stats(residual_f), "max_bw": float(np.max(residual_f) / bw)},
        residual_moment_nm=_stats(residual_m),
        marker_rms_m=_stats(np.concatenate(statistics.rms)),
        marker_max_m=_stats(np.concatenate(statistics.max)),
        so_failed_times_s=failed,
        step_seconds={},
        cache_hits={},
        outputs=outputs,
        peak_axial_bw_first_half=statistics.axial1,
        peak_axial_bw_second_half=statistics.axial2,
        reserve_max_nm=statistics.reserve_max,
    )


def write_summary(result: MskResult, out_dir: Path) -> Path:
    """``<trial>_<side>_summary.json`` (the result as JSON)."""
    path = out_dir / f"{result.subject}_{result.side}_summary.json"
    atomic_write_text(path, json.dumps(asdict(result), indent=1))
    return path
