"""``kneetribo msk``: stage 1, gait trial → knee joint reaction per gait cycle (OpenSim 4.6)."""

from __future__ import annotations

import sys
from pathlib import Path

import click

from kneetribo.cli.options import option_group
from kneetribo.errors import InputError


def _grf_settings(friction: float):
    from kneetribo.msk.grf.settings import GrfSettings

    return GrfSettings(friction_coefficient=friction)


#: ``--height``, ``--static``, ``--subject-model``, ``--side`` (``msk`` and ``grf``).
subject_options = option_group(
    click.option(
        "--height",
        type=click.FloatRange(min=0.5, max=2.6),
        default=None,
        help="Subject height [m].",
    ),
    click.option(
        "--static",
        "static",
        type=click.Path(exists=True, dir_okay=False, path_type=Path),
        help="Static trial (.trc) for scaling and marker placement.",
    ),
    click.option(
        "--subject-model",
        type=click.Path(exists=True, dir_okay=False, path_type=Path),
        help="Without a static trial: a subject model carrying the markers (e.g. DM.osim).",
    ),
    click.option(
        "--side", type=click.Choice(["right", "left"]), default="right", show_default=True
    ),
)


def _convert_c3d(trial: Path, out: Path, grf, external_loads, *, predict_grf: bool):
    """Markers (and plates, unless given or predicted) of a C3D into OUT/c3d/; echoes how."""
    from kneetribo.msk.inputs import convert_c3d_trial

    if external_loads is None and grf is not None:
        return trial, grf, external_loads  # inputs_from_options reports it
    plates = external_loads is None and not predict_grf
    converted = convert_c3d_trial(trial, out / "c3d", plates=plates)
    click.echo(f"{trial.name}: markers → {converted.trc} (lab up axis {converted.vertical})")
    if converted.grf is None:
        return converted.trc, grf, external_loads
    for contact in converted.grf.contacts:
        click.echo(
            f"  {contact.plate} {contact.start_s:.3f}–{contact.end_s:.3f} s: {contact.side} "
            f"foot (centre of pressure {contact.distance_m[contact.side] * 1e3:.0f} mm from "
            "its heel–toe line)"
        )
    for note in converted.grf.notes:
        click.echo(f"  note: {note}", err=True)
    click.echo(f"  plates → {converted.grf.grf}, {converted.grf.external_loads}")
    return converted.trc, converted.grf.grf, converted.grf.external_loads


@click.command()
@click.argument("trial", type=click.Path(exists=True, dir_okay=False, path_type=Path))
@click.option(
    "--grf",
    type=click.Path(exists=True, dir_okay=False, path_type=Path),
    help="Force-plate data (.mot/.sto); default: the external-loads file's datafile (or, "
    "for a .c3d trial, its force platforms).",
)
@click.option(
    "--external-loads",
    type=click.Path(exists=True, dir_okay=False, path_type=Path),
    help="OpenSim ExternalLoads XML mapping the plates to the feet.",
)
@click.option(
    "--mass", type=click.FloatRange(min=10.0, max=400.0), required=True, help="Subject mass [kg]."
)
@subject_options
@click.option(
    "--out",
    "out",
    type=click.Path(file_okay=False, path_type=Path),
    required=True,
    help="Output folder (results, figure, summary, and the step cache in cache/).",
)
@click.option(
    "--cache",
    "cache",
    type=click.Path(file_okay=False, path_type=Path),
    default=None,
    help="Step cache folder (default OUT/cache).",
)
@click.option(
    "--max-cycles",
    type=click.IntRange(min=1),
    default=None,
    help="Simulate at most this many cycles.",
)
@click.option(
    "--study",
    "study_file",
    type=click.Path(exists=True, dir_okay=False, path_type=Path),
    default=None,
    help="Study TOML whose [msk] section gives the stage-1 settings; the flags override it.",
)
@click.option(
    "--activation-exponent",
    type=float,
    default=None,
    help="Exponent of the polynomial muscle recruitment [default: the study's, else 5].",
)
@click.option(
    "--grf-lowpass",
    type=click.FloatRange(min=0.0, max=100.0),
    default=None,
    help="Low-pass cut-off of the ground reactions [Hz]; 0 keeps them unfiltered "
    "[default: the study's, else 6].",
)
@click.option(
    "--knee",
    "knee_model",
    type=click.Choice(["force-dependent", "free-body"]),
    default=None,
    help="Knee model: force-dependent (muscles and DM's implant knee - ligaments, contact, "
    "secondary kinematics - solved together per frame; any subject gets DM's implant) or "
    "free-body (the 1-DOF knee's reaction, split over the condyle spacing by stage 2) "
    "[default: the study's, else force-dependent].",
)
@click.option(
    "--knee-muscle-coupling/--no-knee-muscle-coupling",
    default=None,
    help="With the force-dependent knee: also re-recruit the muscles with the implant's "
    "flexion equation (experimental), or keep the 1-DOF static optimisation's forces "
    "[default: the study's, else no coupling].",
)
@click.option(
    "--model",
    "own_model",
    type=click.Path(exists=True, dir_okay=False, path_type=Path),
    default=None,
    help="Run every step on this subject model itself (DM.osim: its skeleton, muscles, "
    "ligaments and implant knee; IK with its markers, ID, then muscles and both implant "
    "contacts solved together per frame). No scaling of a generic model.",
)
@click.option(
    "--recruitment",
    type=click.Choice(["volume-weighted-2", "paper"]),
    default=None,
    help="With --model: muscle recruitment criterion (volume-weighted-2: exponent 2, "
    "volume-weighted, validated on DM; paper: exponent 5) [default: the study's, else "
    "volume-weighted-2].",
)
@click.option(
    "--predict-grf",
    is_flag=True,
    default=False,
    help="No force plates: predict the ground reactions from the kinematics (contact "
    "points under the feet, Skals et al. 2017); --grf/--external-loads are then not needed.",
)
@click.option(
    "--friction",
    type=click.FloatRange(min=0.05, max=2.0),
    default=0.5,
    show_default=True,
    help="Foot-floor friction coefficient of the GRF prediction.",
)
def msk(
    trial,
    grf,
    external_loads,
    mass,
    height,
    static,
    subject_model,
    side,
    out,
    cache,
    max_cycles,
    study_file,
    activation_exponent,
    grf_lowpass,
    knee_model,
    knee_muscle_coupling,
    own_model,
    recruitment,
    predict_grf,
    friction,
) -> None:
    """Scale → IK → ID → static optimisation → knee joint reaction for TRIAL.trc or .c3d.

    A TRIAL.c3d gives the markers and, unless --grf/--external-loads or --predict-grf are
    given, the force plates: both are rotated into OpenSim's frame (y up) and written into
    OUT/c3d/ (TRC, GRF .sto, ExternalLoads .xml; each plate contact applied to the foot
    whose heel and toe markers are over the centre of pressure). A --static .c3d gives its
    markers the same way.

    Writes, per complete gait cycle of SIDE, a NetCDF dataset and a CSV (knee reaction force
    and moment in the tibia frame, total force in N and BW, knee coordinates, residuals,
    marker errors), a figure of the total knee force in BW (mean ± SD) and a summary JSON.
    """
    from dataclasses import replace

    from kneetribo.cli.options import load_chain_study
    from kneetribo.msk.opensim_tools import OpenSimToolError
    from kneetribo.msk.pipeline import MskSettings, inputs_from_options, run_msk

    base = load_chain_study(study_file, {}).msk_settings(side) if study_file else MskSettings()
    changes: dict = {"side": side, "max_cycles": max_cycles}
    if activation_exponent is not None:
        changes["activation_exponent"] = activation_exponent
    if grf_lowpass is not None:
        if 0 < grf_lowpass < 0.5:
            raise InputError(
                f"option --grf-lowpass: expected 0 (no filter) or 0.5 … 100 Hz, got {grf_lowpass:g}"
            )
        changes["grf_lowpass_hz"] = grf_lowpass if grf_lowpass > 0 else None
    if knee_model is not None:
        changes["knee_model"] = knee_model
    if knee_muscle_coupling is not None:
        changes["knee_muscle_coupling"] = knee_muscle_coupling
    if recruitment is not None:
        changes["recruitment"] = recruitment
    settings = replace(base, **changes)
    try:
        if trial.suffix.lower() == ".c3d":
            trial, grf, external_loads = _convert_c3d(
                trial, out, grf, external_loads, predict_grf=predict_grf
            )
        inputs, ground = inputs_from_options(
            trial_trc=trial,
            mass_kg=mass,
            grf_file=grf,
            external_loads_file=external_loads,
            static_trc=static,
            subject_model=subject_model,
            height_m=height,
            predict_grf=predict_grf,
            grf_settings=_grf_settings(friction) if predict_grf else None,
            c3d_dir=out / "c3d",
        )
        if own_model is not None:
            from kneetribo.msk.subject_pipeline import run_subject_model_msk

            own = run_subject_model_msk(inputs, ground, model=own_model, out_dir=out,
                                        settings=settings, cache_dir=cache)
            _echo_subject_model(own)
            click.echo(f"results in {out}")
            return
        result = run_msk(inputs, ground, out_dir=out, settings=settings, cache_dir=cache)
    except OpenSimToolError as exc:
        click.echo(f"kneetribo: OpenSim failed: {exc}", err=True)
        sys.exit(1)
    for k, (a, b) in enumerate(result.cycles_s, start=1):
        click.echo(
            f"cycle {k} ({a:.3f}–{b:.3f} s): peak knee force {result.peak_force_bw[k - 1]:.2f} BW "
            f"(first peak {result.peak_force_bw_first_half[k - 1]:.2f}, second "
            f"{result.peak_force_bw_second_half[k - 1]:.2f}{_clear_note(result, k - 1)})"
        )
    click.echo(
        f"pelvis residual force mean {result.residual_force_n['mean']:.1f} N, max "
        f"{result.residual_force_n['max']:.1f} N; moment mean "
        f"{result.residual_moment_nm['mean']:.1f} N·m, max "
        f"{result.residual_moment_nm['max']:.1f} N·m"
    )
    click.echo(
        f"marker error RMS mean {1e3 * result.marker_rms_m['mean']:.1f} mm, max marker error "
        f"{1e3 * result.marker_max_m['max']:.1f} mm; SO failed frames: "
        f"{len(result.so_failed_times_s)}"
        + (
            f" (re-solved with the looser retry tolerance: {len(result.so_retried_times_s)})"
            if result.so_retried_times_s
            else ""
        )
    )
    if result.contact_split:
        for name, c in result.contact_split["cycles"].items():
            lo, hi = c["medial_share_range"]
            click.echo(
                f"force-dependent knee {name}: {c['converged']}/{c['frames']} frames converged, "
                f"medial share {lo:.2f}–{hi:.2f} ({c['seconds']:.0f} s)"
                + (f"; not converged: {c['failed']}" if c["failed"] else "")
            )
            if c.get("force_peaks"):
                click.echo(_peaks_line(c["force_peaks"]))
        click.echo(f"note: {result.contact_split['knee']}")
    click.echo(f"results in {out}")


def _echo_subject_model(result) -> None:
    """The headline lines of a run on the subject's own model."""
    for k, ((a, b), peaks, frames) in enumerate(
            zip(result.cycles_s, result.peaks, result.frames, strict=True), start=1):
        def peak(p, clear=True):
            if p is None:
                return "—"
            note = "" if clear else ", no clear peak"
            return (f"{p['bw']:.2f} BW at {p['percent']:.0f} % (medial share "
                    f"{p['medial_share']:.2f}{note})")
        click.echo(
            f"cycle {k} ({a:.3f}–{b:.3f} s, {result.recruitment}): tibiofemoral contact force "
            f"first peak {peak(peaks['first'], peaks['first_clear'])}, trough "
            f"{peak(peaks['trough'])}, second peak {peak(peaks['second'], peaks['second_clear'])}"
        )
        failed = frames["failed"]
        click.echo(f"  {frames['converged']}/{frames['frames']} frames converged"
                   + (f"; not converged: {[f['frame'] for f in failed]}" if failed else ""))
    click.echo(f"marker error RMS mean {1e3 * result.marker_rms_m['mean']:.1f} mm, max "
               f"{1e3 * result.marker_rms_m['max']:.1f} mm; summary {result.summary_file}")


def _peaks_line(peaks: dict) -> str:
    """One line of the contact force's stance peaks (``contact_force_peaks``)."""

    def peak(p):
        return (f"{p['bw']:.2f} BW at {p['percent']:.0f} % (medial share {p['medial_share']:.2f}"
                + ("" if p["clear"] else ", no clear peak") + ")")

    trough = peaks["trough"]
    return (f"  contact force: first peak {peak(peaks['peak1'])}, second {peak(peaks['peak2'])}"
            + (f", trough {trough['bw']:.2f} BW at {trough['percent']:.0f} %" if trough
               else ", no mid-stance trough (one clear peak)"))


def _clear_note(result, index: int) -> str:
    """``; no clear second peak`` etc. from ``MskResult.stance_peaks`` (empty if both clear)."""
    if index >= len(result.stance_peaks):
        return ""
    p = result.stance_peaks[index]
    missing = [name for name, key in (("first", "first_clear"), ("second", "second_clear"))
               if not p[key]]
    if not missing:
        return f", trough {p['trough_bw']:.2f} at {p['trough_percent']:.0f} %"
    return "; no clear " + " or ".join(missing) + " peak (window maximum on a flank)"
