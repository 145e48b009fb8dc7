"""``kneetribo grf``: ground reactions predicted from kinematics alone (no force plates)."""

from __future__ import annotations

import shutil
import sys
from pathlib import Path

import click

from kneetribo.cli.msk import subject_options


@click.group(name="grf")
def grf() -> None:
    """Ground reaction forces and moments without force plates."""


@grf.command(name="predict")
@click.argument("trial", type=click.Path(exists=True, dir_okay=False, path_type=Path))
@click.option(
    "--mass", type=click.FloatRange(min=10.0, max=400.0), required=True, help="Subject mass [kg]."
)
@click.option(
    "--out",
    "out",
    type=click.Path(dir_okay=False, path_type=Path),
    required=True,
    help="Predicted GRF table (.sto); the ExternalLoads XML is written next to it "
    "(same name, _external_loads.xml).",
)
@subject_options
@click.option(
    "--cache",
    "cache",
    type=click.Path(file_okay=False, path_type=Path),
    default=None,
    help="Step cache folder (default: a 'cache' folder next to --out).",
)
@click.option(
    "--friction",
    type=click.FloatRange(min=0.05, max=2.0),
    default=0.5,
    show_default=True,
    help="Foot-floor friction coefficient (friction pyramid of each contact point).",
)
def predict(trial, mass, out, height, static, subject_model, side, cache, friction) -> None:
    """Predict per-foot GRF, centre of pressure and free torque for TRIAL.trc or .c3d.

    A .c3d trial gives its markers (rotated into OpenSim's y-up frame, written into a c3d/
    folder next to --out); its force plates, if any, are not used.

    Scales the model and runs IK as ``kneetribo msk`` does (cached), then distributes the
    whole-body external wrench over contact points under both feet (Skals et al. 2017;
    Fluit et al. 2014). The output is in OpenSim's ExternalLoads form (force and point in
    ground, applied to calcn_r / calcn_l): pass it to ``kneetribo msk --external-loads``.
    """
    from kneetribo.msk.grf.settings import GrfSettings
    from kneetribo.msk.opensim_tools import OpenSimToolError
    from kneetribo.msk.pipeline import MskSettings, PredictedGrf, TrialInputs, run_grf_prediction

    out = Path(out)
    if out.suffix.lower() not in (".sto", ".mot"):
        out = out.with_suffix(".sto")
    try:
        if trial.suffix.lower() == ".c3d":
            from kneetribo.msk.inputs import convert_c3d_trial

            # markers only: the plates of a C3D are what a prediction stands in for
            converted = convert_c3d_trial(trial, out.parent / "c3d", plates=False)
            click.echo(f"{trial.name}: markers → {converted.trc}")
            trial = converted.trc
        inputs = TrialInputs(
            trial, mass, static_trc=static, subject_model=subject_model, height_m=height
        )
        result = run_grf_prediction(
            inputs,
            PredictedGrf(GrfSettings(friction_coefficient=friction)),
            cache_dir=cache or out.parent / "cache",
            settings=MskSettings(side=side),
        )
    except OpenSimToolError as exc:
        click.echo(f"kneetribo: OpenSim failed: {exc}", err=True)
        sys.exit(1)
    from kneetribo.io.external_loads import read_external_loads, write_external_loads

    out.parent.mkdir(parents=True, exist_ok=True)  # with --cache elsewhere nothing made it
    shutil.copyfile(result.grf_file, out)
    xml = out.with_name(out.stem + "_external_loads.xml")
    spec = read_external_loads(result.external_loads_file)
    write_external_loads(xml, spec.forces, out.name)
    for note in result.notes:
        if note.startswith("ground reactions predicted"):
            click.echo(note)
    click.echo(f"predicted GRF: {out}\nexternal loads: {xml}")
