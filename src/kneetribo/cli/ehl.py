"""``kneetribo ehl`` — the tribo-contact stage from the command line (SI units throughout)."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import click

from kneetribo.cli.options import (
    CONTACT_FLAGS,
    TRANSIENT_FLAGS,
    ChainOption,
    chain_options,
    load_chain_study,
    pop_chain_values,
)
from kneetribo.cycles import COMPARTMENTS
from kneetribo.errors import ConvergenceError, InputError
from kneetribo.parameters import MARIAN2023, NUMERICS


def _positive(name: str, value: float | None, allow_zero: bool = False) -> None:
    if value is None:
        return
    if not (value > 0 or (allow_zero and value == 0)) or value != value:
        wanted = ">= 0" if allow_zero else "> 0"
        raise InputError(f"option {name}: expected a number {wanted} (SI units), got {value}")


#: Physical ranges of the steady-only options [SI]: wide enough for any lubricated line
#: contact (from a watch bearing to a rolling mill, from a rigid body to a soft hydrogel),
#: narrow enough that the Hertz scales neither overflow nor vanish.
_PHYSICAL_RANGES = {
    "--radius": (1e-5, 100.0, "m"),
    "--load-per-length": (1e-3, 1e8, "N/m"),
    "--reduced-modulus": (1e3, 1e16, "Pa"),
    "--entrainment-velocity": (1e-9, 100.0, "m/s (its magnitude; a steady film needs u_m != 0)"),
}


def _in_physical_range(name: str, value: float | None) -> None:
    if value is None:
        return
    low, high, unit = _PHYSICAL_RANGES[name]
    if not low <= abs(value) <= high or (name != "--entrainment-velocity" and value < 0):
        sign = "±" if name == "--entrainment-velocity" else ""
        raise InputError(
            f"option {name}: expected {sign}{low:g} … {sign}{high:g} {unit}, got {value:g}"
        )


def _parameter_option(flag: str, dest: str, key: str, what: str):
    """A stage-level option (default None) with its help text from MARIAN2023."""
    return click.option(
        flag,
        dest,
        type=float,
        default=None,
        help=f"{MARIAN2023.help(key)}; {what}.",
    )


_compartment_option = click.option(
    "--compartment",
    type=click.Choice(list(COMPARTMENTS)),
    default="medial",
    show_default=True,
    help="Compartment of the implant (--study, else the paper's) whose radii and contact "
    "length are used.",
)
_radius_option = click.option(
    "--radius",
    "radius_m",
    type=float,
    default=None,
    help="Equivalent radius R [m]; overrides the radii [default: from R_f and R_t].",
)
_modulus_option = click.option(
    "--reduced-modulus",
    "reduced_modulus",
    type=float,
    default=None,
    help="Reduced modulus E' [Pa]; overrides the materials [default: from the materials].",
)


def _compartment_stage(study, compartment, femur_radius=None, tibia_radius=None, **override):
    """The study's chain stage for one compartment, with stage-level overrides, and the
    implant geometry."""
    from dataclasses import replace

    chain = study.chain()
    stage = chain.compartment_stage(compartment)
    changes = {k: v for k, v in override.items() if v is not None}
    if femur_radius is not None:
        changes["femur_radius_m"] = femur_radius
    if tibia_radius is not None:
        changes["tibia_radius_m"] = tibia_radius
    stage = replace(stage, **changes)
    try:
        stage.contact()
    except ValueError as exc:
        raise InputError(f"contact parameters: {exc}") from None
    return stage, chain.implant


_elasticity_option = click.option(
    "--elasticity",
    type=click.Choice(["half-space", "layer"]),
    default="half-space",
    show_default=True,
    help="elastic model: two half-spaces, or the tibial insert as a layer of "
    "--layer-thickness bonded to a rigid tray (the femur a half-space).",
)
_layer_thickness_option = click.option(
    "--layer-thickness",
    "layer_thickness",
    type=click.FloatRange(min=1e-4, max=0.1),
    default=None,
    help="thickness of the insert layer [m] (with --elasticity layer).",
)


_CAVITATION_CHOICES = ("jfo", "penalty")  # kneetribo.solvers.ehl.contact.CAVITATION_MODELS

_cavitation_option = click.option(
    "--cavitation",
    type=click.Choice(_CAVITATION_CHOICES),
    default=None,
    help="cavitation model: the mass-conserving JFO / Elrod–Adams film content, or the "
    "penalty on negative pressure (Wu 1986; Reynolds outlet, not mass conserving) "
    "[default: jfo (SolverSettings), or [solver] cavitation of --study; docs/solver.md]",
)


_GRID_CHOICES = ("auto", "core", "uniform", "graded")  # kneetribo.solvers.ehl.contact.GRID_KINDS


def _grid_option(default_help: str):
    return click.option(
        "--grid",
        type=click.Choice(_GRID_CHOICES),
        default=None,
        help="grid kind: 'core' (uniform over the contact zone |X| <= 1.2, stretched "
        "outside), 'uniform', 'graded' (clustered at the band of the run's Hertz edges), "
        "or 'auto' (graded where the load varies by less than a factor 0.56, else core) "
        f"[default: {default_help}; docs/solver.md].",
    )


def _elastic_model(elasticity: str, layer_thickness: float | None) -> dict:
    """Stage overrides of --elasticity / --layer-thickness (InputError when inconsistent)."""
    _positive("--layer-thickness", layer_thickness)
    if elasticity == "layer" and layer_thickness is None:
        raise InputError("option --elasticity layer needs --layer-thickness [m]")
    if elasticity != "layer" and layer_thickness is not None:
        raise InputError("option --layer-thickness needs --elasticity layer")
    return {"elasticity": elasticity, "layer_thickness_m": layer_thickness}


@click.group()
def ehl() -> None:
    """Stage 3: transient mixed-EHL line contact of one compartment."""


_STEADY_FLAGS = tuple(f for f in CONTACT_FLAGS if f != "--friction-coefficient") + ("--nodes",)


@ehl.command()
@_radius_option
@click.option(
    "--load-per-length", "load_per_length", type=float, required=True, help="w = F/l [N/m]"
)
@_modulus_option
@click.option(
    "--entrainment-velocity",
    "entrainment",
    type=float,
    required=True,
    help="u_m = (u_1+u_2)/2 [m/s], non-zero",
)
@chain_options(
    *_STEADY_FLAGS,
    replace=(ChainOption("--nodes", "solver.nodes", NUMERICS, "steady_nodes", int),),
)
@_compartment_option
@_elasticity_option
@_layer_thickness_option
@click.option("--json", "as_json", is_flag=True, help="print one JSON object")
@_cavitation_option
@_grid_option("graded, on the domain fitted to Moes' M")
def steady(
    radius_m,
    load_per_length,
    reduced_modulus,
    entrainment,
    elasticity,
    layer_thickness,
    cavitation,
    grid,
    **kwargs,
):
    """Steady mixed-EHL line contact of one compartment (--roughness 0: smooth surfaces).

    Values come from --study (its implant compartment, lubricant, materials, roughness,
    solver nodes), else from the paper's parameter set; the flags override them. Without
    --study and --nodes the grid has NUMERICS steady_nodes (201) nodes, graded and fitted
    to the contact (STEADY_DEFAULT_SETTINGS).
    """
    from dataclasses import replace

    from kneetribo.io.results import finite_or_none
    from kneetribo.solvers.ehl.contact import STEADY_DEFAULT_SETTINGS
    from kneetribo.solvers.ehl.steady import solve_steady

    given = pop_chain_values(kwargs, _STEADY_FLAGS)
    study_file, compartment, as_json = (
        kwargs.pop("study_file"),
        kwargs.pop("compartment"),
        kwargs.pop("as_json"),
    )
    for name, value in (
        ("--radius", radius_m),
        ("--load-per-length", load_per_length),
        ("--reduced-modulus", reduced_modulus),
        ("--entrainment-velocity", entrainment),
    ):
        _in_physical_range(name, value)
    study = load_chain_study(study_file, given)
    if study_file is not None or "--nodes" in given:
        nodes = study.config.solver.nodes
    else:
        nodes = NUMERICS["steady_nodes"]
    stage, _ = _compartment_stage(
        study,
        compartment,
        radius_m=radius_m,
        reduced_modulus_Pa=reduced_modulus,
        **_elastic_model(elasticity, layer_thickness),
    )
    contact = stage.contact()
    parameters = contact.asperity
    try:
        settings = replace(
            STEADY_DEFAULT_SETTINGS,
            nodes=nodes,
            cavitation=cavitation or study.config.solver.cavitation,
            grid=grid or STEADY_DEFAULT_SETTINGS.grid,
        )
        sol = solve_steady(contact, load_per_length, entrainment, settings)
    except ConvergenceError as exc:
        click.echo(f"kneetribo: {exc}", err=True)
        sys.exit(1)
    s = sol.summary
    # keys: the names of the variable registry (kneetribo.variables)
    out = {
        "central_film_thickness_m": finite_or_none(s.central_film_thickness_m),
        "min_film_thickness_m": finite_or_none(s.min_film_thickness_m),
        "separation_m": finite_or_none(sol.profiles.separation_m),
        "max_total_pressure_Pa": finite_or_none(s.max_total_pressure_Pa),
        "max_fluid_pressure_Pa": finite_or_none(s.max_fluid_pressure_Pa),
        "hertz_pressure_Pa": sol.scales.pressure_Pa,
        "hertz_half_width_m": sol.scales.half_width_m,
        "asperity_load_share": finite_or_none(s.asperity_load_share),
        "film_parameter_central": finite_or_none(s.film_parameter_central),
        "film_parameter_min": finite_or_none(s.film_parameter_min),
        "load_balance_residual": finite_or_none(s.load_balance_residual),
        "iterations": sol.newton.iterations,
        "nodes": nodes,
        "grid": sol.settings.grid,
        "cavitation": sol.settings.cavitation,
        "asperity_set": parameters.name if parameters else None,
    }
    if as_json:
        click.echo(json.dumps(out))
        return
    width = max(len(k) for k in out)
    for key, value in out.items():
        text = f"{value:.6g}" if isinstance(value, float) else str(value)
        click.echo(f"{key:<{width}}  {text}")


_TRANSIENT_FLAGS = CONTACT_FLAGS + TRANSIENT_FLAGS + ("--minimum-load",)


@ehl.command()
@click.argument("input_csv", required=False, type=click.Path(path_type=Path))
@click.option(
    "--example",
    type=click.Choice(["gait"]),
    help="use the built-in gait-like cycle (kneetribo.examples) instead of INPUT.csv",
)
@chain_options(*_TRANSIENT_FLAGS)
@_compartment_option
@click.option(
    "--contact-length",
    type=float,
    default=None,
    help="medial-lateral contact length l [m] [default: the compartment's, from --study or "
    f"the paper: {MARIAN2023['contact_length_medial_m']:g} medial, "
    f"{MARIAN2023['contact_length_lateral_m']:g} lateral].",
)
@_parameter_option("--femur-radius", "femur_radius", "femur_radius_m", "overrides the implant's")
@_parameter_option("--tibia-radius", "tibia_radius", "tibia_radius_m", "overrides the implant's")
@_radius_option
@_modulus_option
@click.option(
    "--out",
    type=click.Path(path_type=Path),
    default=Path("kneetribo-results/ehl.nc"),
    show_default=True,
    help="NetCDF result; the figure goes next to it (.png)",
)
@click.option(
    "--initial-separation",
    "initial_separation",
    type=click.FloatRange(min=0.0, min_open=True, max=1e-3),
    default=None,
    help="start from this rigid-body separation h0 [m] at zero pressure (a squeeze film) "
    "instead of the steady state at the first time [default: the steady state, or an "
    "automatic separation where none exists, e.g. without entrainment].",
)
@click.option(
    "--domain-half-width",
    "domain_half_width",
    type=click.FloatRange(min=0.0, min_open=True, max=1e4),
    default=None,
    help="grid from -D to +D Hertz half-widths of the largest load [default: 4, "
    "SolverSettings]; a film much thicker than the Hertz film a²/R (e.g. "
    "a rigid squeeze film) has a pressure zone of ~sqrt(2 h R) and needs a wider grid.",
)
@_elasticity_option
@_layer_thickness_option
@click.option("--progress/--no-progress", default=True, show_default=True)
@_cavitation_option
@_grid_option("auto, or [solver] grid of --study")
def transient(
    input_csv,
    example,
    contact_length,
    femur_radius,
    tibia_radius,
    radius_m,
    reduced_modulus,
    out,
    progress,
    initial_separation,
    domain_half_width,
    elasticity,
    layer_thickness,
    cavitation,
    grid,
    **kwargs,
):
    """Transient mixed-EHL run of one compartment over INPUT.csv.

    INPUT.csv has the columns time_s, load_N, u_fem_m_per_s, u_tib_m_per_s. Values come
    from --study (the compartment's radii and contact length, lubricant, materials,
    roughness, solver settings), else from the reference paper's parameter set
    (docs/specification.md: CoCr on UHMWPE, R_f = 38 mm on a concave R_t = -58 mm,
    eta = 0.1 Pa s, sigma = 1.95 um, the calibrated asperity set) and kneetribo's
    numerics; the flags override them.
    """
    from kneetribo.examples import gait_like_cycle
    from kneetribo.io.contact_inputs import read_compartment_cycle
    from kneetribo.io.results import write_netcdf_atomic
    from kneetribo.plotting.ehl import plot_transient

    given = pop_chain_values(kwargs, _TRANSIENT_FLAGS)
    study_file, compartment = kwargs.pop("study_file"), kwargs.pop("compartment")
    if (input_csv is None) == (example is None):
        raise InputError("give either INPUT.csv or --example gait (not both, not neither)")
    _all_positive({"--contact-length": contact_length, "--femur-radius": femur_radius,
                   "--radius": radius_m, "--reduced-modulus": reduced_modulus,
                   "--initial-separation": initial_separation,
                   "--domain-half-width": domain_half_width})
    study = load_chain_study(study_file, given)
    stage, implant = _transient_stage(
        study, compartment, femur_radius, tibia_radius, radius_m=radius_m,
        reduced_modulus=reduced_modulus, initial_separation=initial_separation,
        domain_half_width=domain_half_width, elasticity=elasticity,
        layer_thickness=layer_thickness, cavitation=cavitation, grid=grid)
    if contact_length is None:
        contact_length = implant.contact_length_m(compartment)
    cycle = gait_like_cycle() if example else read_compartment_cycle(input_csv)
    floor_N = study.config.solver.minimum_load_N
    cycle, lift_off_fraction = _floored(cycle, floor_N)
    result = _run_with_bar(stage, cycle, contact_length, progress)
    sol = result.solution
    dataset = _transient_dataset(result, stage, study, compartment, floor_N, lift_off_fraction,
                                 "example:gait" if example else str(input_csv))
    nc_path = write_netcdf_atomic(dataset, out)
    png_path = plot_transient(result, Path(out).with_suffix(".png"),
                              title=f"kneetribo ehl transient — {dataset.attrs['input']}")
    _echo_transient(result, stage)
    click.echo(f"wrote {nc_path} and {png_path}")
    if not sol.completed:  # a stopped run: its steps are written, the status says why
        click.echo(f"kneetribo: {sol.message} (the steps computed so far are saved)", err=True)
        sys.exit(1)


def _all_positive(values: dict) -> None:
    for name, value in values.items():
        _positive(name, value)


def _floored(cycle, floor_N: float):
    """The cycle at the load floor, with a note when samples were below it (lift-off)."""
    cycle, lift_off_fraction = cycle.with_load_floor(floor_N)
    if lift_off_fraction > 0:
        click.echo(
            f"note: {100 * lift_off_fraction:.1f} % of the samples are below the "
            f"{floor_N:g} N load floor (lift-off) and run at it (--minimum-load)",
            err=True,
        )
    return cycle, lift_off_fraction


def _run_with_bar(stage, cycle, contact_length: float, progress: bool):
    """The stage's run with a progress bar; a run that computed no step ends the command
    (exit 1, nothing written)."""
    bar = _progress_bar(progress)
    try:
        result = stage.run(cycle, contact_length, progress=bar.update_to)
    finally:
        bar.close()
    sol = result.solution
    if not sol.completed and len(sol.time_s) < 2:
        click.echo(f"kneetribo: {sol.message} (no time step computed, nothing written)", err=True)
        sys.exit(1)
    return result


def _transient_stage(study, compartment, femur_radius, tibia_radius, *, radius_m,
                     reduced_modulus, initial_separation, domain_half_width, elasticity,
                     layer_thickness, cavitation, grid):
    """The compartment's stage from the study and the flags (which override the study's
    solver settings only where given), and the implant."""
    from dataclasses import replace

    stage, implant = _compartment_stage(
        study, compartment, femur_radius, tibia_radius, radius_m=radius_m,
        reduced_modulus_Pa=reduced_modulus, **_elastic_model(elasticity, layer_thickness))
    stage = _with_start_and_domain(stage, initial_separation, domain_half_width)
    changes = {"grid": grid} if grid is not None else {}
    if cavitation is not None:
        changes["cavitation"] = cavitation
    if changes:
        stage = replace(stage, solver=replace(stage.solver, **changes))
    return stage, implant


def _transient_dataset(result, stage, study, compartment, floor_N, lift_off_fraction, source):
    """The run's dataset with what it ran on in the attributes."""
    from kneetribo.io.results import tribo_result_dataset

    sol = result.solution
    dataset = tribo_result_dataset(result)
    dataset.attrs.update({
        "input": source, "study": study.where, "compartment": compartment,
        "lift_off_fraction": lift_off_fraction, "minimum_load_N": floor_N,
        "status": sol.status,
        "initial_separation_m": ("none" if stage.initial_separation_m is None
                                 else stage.initial_separation_m),
        "start_note": sol.start_note, "elasticity": stage.elasticity,
        "layer_thickness_m": ("none" if stage.layer_thickness_m is None
                              else stage.layer_thickness_m)})
    return dataset


def _echo_transient(result, stage) -> None:
    """The run's headline numbers on the terminal."""
    sol = result.solution
    s = sol.summary
    click.echo(
        f"{len(sol.time_s)} steps ({sol.rejected_steps} retried) over "
        f"{sol.time_s[-1] - sol.time_s[0]:.4g} s on the {sol.settings.grid} grid of "
        f"{sol.settings.nodes} nodes; max total pressure "
        f"{s.max_total_pressure_Pa.min() / 1e6:.2f}-{s.max_total_pressure_Pa.max() / 1e6:.2f} MPa"
    )
    if sol.contact.rough:
        central = s.film_parameter_central
        click.echo(
            f"film_parameter_central {central.min():.2f}-{central.max():.2f}, "
            f"film_parameter_min >= {s.film_parameter_min.min():.2f}; asperity load share up "
            f"to {s.asperity_load_share.max():.2f}"
        )
    click.echo(
        f"solid friction impulse {result.solid_friction_impulse_N_s:.4g} N s, "
        f"energy {result.solid_friction_energy_J:.4g} J "
        f"(mu = {stage.solid_friction_coefficient})"
    )
    if sol.start_note:
        click.echo(f"note: {sol.start_note}")


def _with_start_and_domain(stage, initial_separation, domain_half_width):
    """The stage with the --initial-separation and --domain-half-width overrides."""
    from dataclasses import replace

    if initial_separation is not None:
        stage = replace(stage, initial_separation_m=initial_separation)
    if domain_half_width is not None:
        solver = replace(
            stage.solver, domain_start=-domain_half_width, domain_end=domain_half_width
        )
        stage = replace(stage, solver=solver)
    return stage


class _NoBar:
    def update_to(self, fraction: float) -> None:
        pass

    def close(self) -> None:
        pass


class _TqdmBar:
    def __init__(self) -> None:
        from tqdm import tqdm

        self._bar = tqdm(
            total=1000,
            desc="ehl transient",
            unit="‰",
            file=sys.stderr,
            bar_format="{desc}: {percentage:3.0f}%|{bar}| {elapsed}<{remaining}",
        )
        self._done = 0

    def update_to(self, fraction: float) -> None:
        target = int(round(1000 * fraction))
        if target > self._done:
            self._bar.update(target - self._done)
            self._done = target

    def close(self) -> None:
        self._bar.close()


def _progress_bar(enabled: bool):
    return _TqdmBar() if enabled else _NoBar()
