"""``kneetribo calibrate`` (asperity parameters over a gait cycle) and ``kneetribo sensitivity``."""

from __future__ import annotations

from pathlib import Path

import click

from kneetribo.cli.options import (
    CONTACT_FLAGS,
    TRANSIENT_FLAGS,
    chain_options,
    load_chain_study,
    option_group,
    pop_chain_values,
    scheduler_options,
)

#: The chain parameters calibrate and sensitivity take (they override --study).
_FLAGS = CONTACT_FLAGS + TRANSIENT_FLAGS + ("--minimum-load",)

_common = option_group(
    click.option(
        "--loads",
        "loads_csv",
        type=click.Path(dir_okay=False, path_type=Path),
        help="Bring-your-own-loads CSV of one cycle [default: the built-in "
        "gait-like cycle, medial peak 2.2 kN, lateral 1.5 kN, 1.1 s].",
    ),
    chain_options(*_FLAGS),
    click.option(
        "--compartment",
        type=click.Choice(["medial", "lateral"]),
        default="medial",
        show_default=True,
    ),
)


def _chain_and_inputs(loads_csv, study_file, kwargs):
    """The chain of --study (or the defaults: the paper's implant and parameter sets) with
    the flags applied, and the cycle to run."""
    from kneetribo.cycles import CompartmentInputs
    from kneetribo.examples import gait_like_cycle
    from kneetribo.io.cycle_files import read_loads_csv

    study = load_chain_study(study_file, pop_chain_values(kwargs, _FLAGS))
    chain = study.chain()
    if loads_csv is not None:
        inputs = read_loads_csv(loads_csv, minimum_load_N=chain.minimum_load_N)
    else:
        medial = gait_like_cycle(peak_load_N=2200.0)
        lateral = gait_like_cycle(peak_load_N=1500.0)
        inputs = CompartmentInputs(
            medial,
            lateral,
            medial.load_N + lateral.load_N,
            source="the built-in gait-like cycle (kneetribo.examples)",
        )
    return chain, inputs


@click.command("calibrate")
@_common
@click.option(
    "--target-min-lambda",
    type=click.FloatRange(0.05, 10),
    default=1.0,
    show_default=True,
    help="Smallest λ_min over the cycle to reach.",
)
@click.option(
    "--sigma-over-beta",
    type=click.FloatRange(1e-5, 1e-1),
    default=1e-3,
    show_default=True,
    help="σ/β, kept fixed (only (nβσ)²√(σ/β) enters p_a).",
)
@click.option("--name", default=None, help="Name of the set [default: calibrated-lambda<T>].")
@click.option(
    "--out",
    "out_file",
    type=click.Path(dir_okay=False, path_type=Path),
    default=Path("asperity_sets.json"),
    show_default=True,
    help="Set file to add the set to (created if missing).",
)
def calibrate(
    loads_csv, study_file, compartment, target_min_lambda, sigma_over_beta, name, out_file, **kw
) -> None:
    """Fit the Greenwood–Tripp nβσ so that the cycle's smallest λ_min meets a target.

    Each trial value is a full transient mixed-EHL run of the cycle (Brent's method on
    log nβσ). The set is stored, labelled "calibrated to <target>", in OUT; a study uses it
    with roughness.asperity_set_file = OUT and roughness.asperity_set = NAME.
    """
    from kneetribo.study.calibration import (
        CalibrationTarget,
        calibrate_asperities,
        write_asperity_set,
    )

    chain, inputs = _chain_and_inputs(loads_csv, study_file, kw)
    target = CalibrationTarget(target_min_lambda, sigma_over_beta)
    name = name or f"calibrated-lambda{target_min_lambda:g}"
    result = calibrate_asperities(
        chain,
        inputs,
        compartment,
        target,
        name=name,
        progress=lambda m: click.echo(f"  {m}", err=True),
    )
    p = result.parameters
    write_asperity_set(
        out_file,
        p,
        min_film_parameter=result.min_film_parameter,
        max_film_parameter=result.max_film_parameter,
        max_total_pressure_range_Pa=list(result.max_total_pressure_range_Pa),
        evaluations=[list(e) for e in result.evaluations],
    )
    lo, hi = result.max_total_pressure_range_Pa
    click.echo(
        f"{p.name}: n*beta*sigma = {p.density_radius_roughness:.5g}, "
        f"sigma/beta = {p.roughness_over_radius:g} ({len(result.evaluations)} runs)"
    )
    click.echo(
        f"  lambda_min over the cycle {result.min_film_parameter:.3f} … "
        f"{result.max_film_parameter:.3f}; max total pressure {lo / 1e6:.2f} … "
        f"{hi / 1e6:.2f} MPa"
    )
    click.echo(f"  {p.source}")
    click.echo(f"  → {out_file}")


@click.command("sensitivity")
@_common
@click.option(
    "--out",
    "out_dir",
    type=click.Path(file_okay=False, path_type=Path),
    default=Path("kneetribo-results/sensitivity"),
    show_default=True,
)
@scheduler_options
def sensitivity(loads_csv, study_file, compartment, out_dir, scheduler, workers, **kw) -> None:
    """One-at-a-time sweep of σ, nβσ, σ/β, viscosity and R_t over a gait cycle (Dask).

    Writes OUT/sensitivity.nc and the tornado chart OUT/sensitivity.png; finished cases are
    kept in OUT/cases/ and skipped on a rerun.
    """
    from kneetribo.study.sensitivity import run_sensitivity

    chain, inputs = _chain_and_inputs(loads_csv, study_file, kw)
    dataset = run_sensitivity(
        chain,
        inputs,
        out_dir,
        compartment=compartment,
        scheduler=scheduler,
        n_workers=workers,
        log=lambda m: click.echo(m, err=True),
    )
    for p in dataset["parameter"].values:
        row = dataset.sel(parameter=p)
        changes = ", ".join(
            f"×{f:g}: p_max {100 * (a - 1):+.1f} %, λ_min {100 * (b - 1):+.1f} %, "
            f"friction {100 * (c - 1):+.1f} %"
            for f, a, b, c in zip(
                row["factor"].values,
                row["max_total_pressure_Pa_relative"].values,
                row["min_film_parameter_relative"].values,
                row["solid_friction_impulse_N_s_relative"].values,
                strict=True,
            )
        )
        click.echo(f"{p}: {changes}")
    click.echo(f"→ {out_dir / 'sensitivity.nc'}, {out_dir / 'sensitivity.png'}")
