"""``kneetribo implant`` commands: measure the implant geometry, compute contact velocities."""

from __future__ import annotations

import json
from pathlib import Path

import click

from kneetribo.cli.options import chain_options, load_chain_study
from kneetribo.errors import InputError

_AXIS_CHOICES = ["+x", "-x", "+y", "-y", "+z", "-z"]


@click.group()
def implant() -> None:
    """Stage 2: implant geometry from STL and per-compartment contact velocities."""


@implant.command("measure")
@click.argument("femoral", type=click.Path(dir_okay=False, path_type=Path))
@click.argument("tibial", type=click.Path(dir_okay=False, path_type=Path))
@click.option("--side", type=click.Choice(["right", "left"]), default="right", show_default=True)
@click.option(
    "--units",
    type=click.Choice(["auto", "m", "mm"]),
    default="auto",
    show_default=True,
    help="Length unit of the STL coordinates; 'auto' infers it from the part's size.",
)
@click.option("--anterior-axis", type=click.Choice(_AXIS_CHOICES), default="-x", show_default=True)
@click.option("--superior-axis", type=click.Choice(_AXIS_CHOICES), default="+y", show_default=True)
@click.option(
    "--medial-axis",
    type=click.Choice(_AXIS_CHOICES),
    default=None,
    help="File axis pointing medial [default: +z for a right knee, -z for a left one, as in "
    "the Grand Challenge files].",
)
@click.option(
    "--gap-tolerance-mm",
    type=float,
    default=0.25,
    show_default=True,
    help="Gap below which the seated frontal profiles count as the line contact.",
)
@click.option(
    "--json",
    "as_json",
    is_flag=True,
    help="Print the geometry JSON (the file 'implant velocities --geometry' reads), with the "
    "measurement report under 'measurement_report'.",
)
@click.option(
    "--out",
    type=click.Path(dir_okay=False, path_type=Path),
    default=None,
    help="Write the ImplantGeometry JSON (input of 'implant velocities' and stage 3).",
)
def measure(
    femoral: Path,
    tibial: Path,
    side: str,
    units: str,
    anterior_axis: str,
    superior_axis: str,
    medial_axis: str | None,
    gap_tolerance_mm: float,
    as_json: bool,
    out: Path | None,
) -> None:
    """Measure radii, contact lengths and condyle spacing from FEMORAL and TIBIAL surfaces.

    Give the articulating surfaces (e.g. the Grand Challenge *_contact.stl files), in frames
    that share their axes and medial-lateral origin.
    """
    from kneetribo.stages.implant import ImplantGeometry, measure_stl, measurement_summary

    measurement = measure_stl(
        femoral,
        tibial,
        side=side,
        units=units,
        anterior_axis=anterior_axis,
        superior_axis=superior_axis,
        medial_axis=medial_axis,
        gap_tolerance_m=gap_tolerance_mm * 1e-3,
    )
    summary = measurement_summary(measurement)
    geometry = ImplantGeometry.from_measurement(measurement, (femoral.name, tibial.name))
    if out is not None:
        geometry.to_json(out)
    if as_json:
        # one schema: the geometry file that `implant velocities --geometry` reads, with the
        # measurement report (fit residuals, contact-line details) as an extra field
        click.echo(json.dumps({**geometry.to_dict(), "measurement_report": summary}, indent=2))
    else:
        click.echo(_measurement_table(summary, measurement))
    if out is not None and not as_json:
        click.echo(f"geometry written to {out}")


def _measurement_table(summary: dict, measurement) -> str:
    def mm(value: float) -> str:
        return f"{value * 1e3:8.2f}"

    def um(value: float) -> str:
        return f"{value * 1e6:8.2f}"

    rows = [
        f"{'':34s}{'medial':>10s}{'lateral':>10s}",
        f"{'femoral sagittal radius R_f [mm]':34s}  {mm(summary['R_femur_medial_m'])}"
        f"  {mm(summary['R_femur_lateral_m'])}",
        f"{'  fit RMS residual [um]':34s}  {um(summary['R_femur_medial_rms_residual_m'])}"
        f"  {um(summary['R_femur_lateral_rms_residual_m'])}",
        f"{'tibial dish radius R_t [mm], < 0':34s}  {mm(summary['R_tibia_medial_m'])}"
        f"  {mm(summary['R_tibia_lateral_m'])}",
        f"{'  fit RMS residual [um]':34s}  {um(summary['R_tibia_medial_rms_residual_m'])}"
        f"  {um(summary['R_tibia_lateral_rms_residual_m'])}",
        f"{'contact length l [mm]':34s}  {mm(summary['contact_length_medial_m'])}"
        f"  {mm(summary['contact_length_lateral_m'])}",
    ]
    arcs = [measurement.medial.femur.arc_deg, measurement.lateral.femur.arc_deg]
    rows.append(
        f"{'femoral arc fitted [deg]':34s}" + "".join(f"  {a[0]:4.0f}..{a[1]:<3.0f}" for a in arcs)
    )
    rows.append(f"condyle spacing d [mm]            {mm(summary['condyle_spacing_m'])}")
    unit = measurement.length_unit + (" (inferred)" if measurement.length_unit_inferred else "")
    rows.append(f"input unit: {unit}; gap tolerance {measurement.gap_tolerance_m * 1e3:g} mm")
    return "\n".join(rows)


@implant.command("velocities")
@click.argument("kinematics", type=click.Path(dir_okay=False, path_type=Path))
@click.option(
    "--geometry",
    "geometry_path",
    type=click.Path(dir_okay=False, path_type=Path),
    default=None,
    help="ImplantGeometry JSON (from 'implant measure --out'); overrides the implant of "
    "--study [default: the study's implant, else the paper's].",
)
@chain_options("--cutoff-hz")
@click.option(
    "--cycle-duration",
    type=click.FloatRange(min=0.2, max=10.0),
    default=None,
    help="Gait-cycle duration [s]; the time column is then read as % of the cycle.",
)
@click.option(
    "--flexion-sign",
    type=click.Choice(["+1", "-1"]),
    default="+1",
    show_default=True,
    help="Sign of knee_angle_* in flexion (+1 Rajagopal 2016, -1 gait2392).",
)
@click.option(
    "--out",
    type=click.Path(dir_okay=False, path_type=Path),
    required=True,
    help="Velocities CSV; the figure is written next to it with a .png suffix.",
)
@click.option("--json", "as_json", is_flag=True, help="Print the peak values as JSON.")
def velocities(
    kinematics: Path,
    geometry_path: Path | None,
    study_file: Path | None,
    cutoff_hz: float | None,
    cycle_duration: float | None,
    flexion_sign: str,
    out: Path,
    as_json: bool,
) -> None:
    """Per-compartment surface velocities from KINEMATICS (.sto/.mot) and an implant geometry.

    The geometry is --geometry, else the implant of --study, else the paper's; the low-pass
    cut-off is --cutoff-hz, else the study's solver.kinematics_cutoff_hz (0 = no filter).
    Writes time_s, u_fem_medial_m_per_s, u_tib_medial_m_per_s, u_fem_lateral_m_per_s,
    u_tib_lateral_m_per_s (+ anterior, relative to the moving contact point), then the
    entrainment, sliding, slide/roll ratio and contact-point columns.
    """
    from kneetribo.io.kinematics import read_knee_kinematics
    from kneetribo.plotting.implant import plot_velocities
    from kneetribo.stages.implant import ImplantGeometry
    from kneetribo.stages.implant_velocities import (
        compute_contact_velocities,
        velocity_summary,
        write_velocities_csv,
    )

    if cutoff_hz is not None and cutoff_hz < 0:
        raise InputError(f"--cutoff-hz must be positive (or 0 for no filter), not {cutoff_hz}")
    # 0 (no filter) is not a study value: apply it after the study
    given = {} if cutoff_hz in (None, 0) else {"--cutoff-hz": cutoff_hz}
    study = load_chain_study(study_file, given)
    cutoff = None if cutoff_hz == 0 else study.config.solver.kinematics_cutoff_hz
    geometry = ImplantGeometry.from_json(geometry_path) if geometry_path is not None else None
    table = read_knee_kinematics(
        kinematics, cycle_duration_s=cycle_duration, flexion_sign=float(flexion_sign)
    )
    if geometry is None:
        geometry = study.implant(table.side)
    result = compute_contact_velocities(table, geometry, cutoff_hz=cutoff)
    csv_path, figure = Path(out), Path(out).with_suffix(".png")
    for target in (csv_path, figure):  # check both targets before writing either
        if not target.parent.is_dir():
            raise InputError(f"{target}: the output folder {target.parent} does not exist")
    write_velocities_csv(result, csv_path)
    plot_velocities(result, figure, title=Path(kinematics).name)
    summary = velocity_summary(result)
    summary["csv"] = str(csv_path)
    summary["figure"] = str(figure)
    if as_json:
        click.echo(json.dumps(summary, indent=2))
        return
    click.echo(f"velocities written to {csv_path}, figure {figure}")
    for name in ("medial", "lateral"):
        parts = []
        for key in ("u_fem", "u_tib", "entrainment", "sliding"):
            value = summary[f"peak_{key}_{name}_m_per_s"]
            parts.append(f"{key} {value * 1e3:+.1f} mm/s")
        click.echo(f"  {name:7s} peaks: " + ", ".join(parts))
