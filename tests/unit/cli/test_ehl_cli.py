"""``kneetribo ehl steady|transient`` through click's test runner."""

from __future__ import annotations

import json

import numpy as np
import pytest
import xarray as xr
from click.testing import CliRunner

from kneetribo.cli.main import cli
from kneetribo.cycles import CompartmentCycle
from kneetribo.io.contact_inputs import write_compartment_cycle
from kneetribo.physics.hertz import hertz_line_contact

STEADY = [
    "ehl", "steady", "--radius", "0.1102", "--load-per-length", "71e3",
    "--reduced-modulus", "1.669e9", "--viscosity", "0.1", "--entrainment-velocity", "0.05",
]  # fmt: skip
STEADY_KEYS = {
    "central_film_thickness_m", "min_film_thickness_m", "max_total_pressure_Pa",
    "hertz_pressure_Pa", "hertz_half_width_m", "asperity_load_share", "film_parameter_central",
    "film_parameter_min", "load_balance_residual", "iterations",
}  # fmt: skip


def _write_small_study(folder, sections: str):
    """A study file with a two-compartment implant of its own (no example data), one
    subject, and ``sections`` (TOML tables) between them."""
    study = folder / "study.toml"
    study.write_text(
        'name = "s"\n[implant]\ncondyle_spacing_m = 0.044\n'
        "[implant.medial]\nfemur_radius_m = 0.036\ntibia_radius_m = -0.06\n"
        "contact_length_m = 0.028\n"
        "[implant.lateral]\nfemur_radius_m = 0.037\ntibia_radius_m = -0.061\n"
        "contact_length_m = 0.026\n"
        + sections
        + '[[subjects]]\nname = "A"\nmass_kg = 70.0\n'
        '[[subjects.trials]]\ncompartment_loads = ["a.csv"]\n'
    )
    return study


def test_steady_json_has_the_promised_keys_and_hertz_values():
    result = CliRunner().invoke(cli, [*STEADY, "--roughness", "0", "--json"])
    assert result.exit_code == 0, result.output
    out = json.loads(result.output)
    assert STEADY_KEYS <= set(out)
    hertz = hertz_line_contact(71e3, 0.1102, 1.669e9)
    assert out["hertz_pressure_Pa"] == pytest.approx(hertz.max_pressure_Pa, rel=1e-12)
    assert out["hertz_half_width_m"] == pytest.approx(hertz.half_width_m, rel=1e-12)
    # smooth surfaces: no asperity load, no film parameter
    assert out["asperity_load_share"] == 0.0
    assert out["film_parameter_central"] is None
    assert out["load_balance_residual"] < 1e-10
    assert 0 < out["min_film_thickness_m"] < out["central_film_thickness_m"]
    assert out["cavitation"] == "jfo" and out["grid"] == "graded"  # the steady defaults


def test_steady_takes_the_cavitation_of_the_study_unless_a_flag_says_otherwise(tmp_path):
    # before the JFO default, `ehl steady` ignored a study's [solver] cavitation
    study = _write_small_study(tmp_path, '[solver]\ncavitation = "penalty"\n')
    runs = {}
    for flags in ([], ["--cavitation", "jfo"]):
        result = CliRunner().invoke(cli, [*STEADY, "--study", str(study), *flags, "--json"])
        assert result.exit_code == 0, result.output
        runs[tuple(flags)] = json.loads(result.output)["cavitation"]
    assert runs == {(): "penalty", ("--cavitation", "jfo"): "jfo"}


def test_steady_rough_reports_film_parameter():
    result = CliRunner().invoke(cli, [*STEADY, "--roughness", "1.95e-6", "--json"])
    assert result.exit_code == 0, result.output
    out = json.loads(result.output)
    film = out["central_film_thickness_m"]
    assert out["film_parameter_central"] == pytest.approx(film / 1.95e-6, rel=1e-12)
    assert 0 < out["asperity_load_share"] < 1


@pytest.mark.parametrize(
    ("extra", "expected"),
    [
        (["--asperity", "nonsense", "--roughness", "1e-6"], "option --asperity: unknown"),
        (["--viscosity", "-1"], "option --viscosity"),
        (["--nodes", "3"], "option --nodes"),
    ],
)
def test_steady_bad_options_exit_2_with_one_line(extra, expected):
    result = CliRunner().invoke(cli, [*STEADY, *extra])
    assert result.exit_code == 2
    assert expected in result.output
    assert "Traceback" not in result.output
    assert len(result.output.strip().splitlines()) == 1


def test_transient_writes_dataset_with_units_and_figure(tmp_path):
    time = np.linspace(0.0, 0.02, 5)
    csv = tmp_path / "in.csv"
    write_compartment_cycle(
        csv, CompartmentCycle(time, np.full(5, 1500.0), np.full(5, 0.06), np.full(5, 0.02))
    )
    out = tmp_path / "run.nc"
    result = CliRunner().invoke(
        cli, ["ehl", "transient", str(csv), "--min-steps", "20", "--out", str(out), "--no-progress"]
    )
    assert result.exit_code == 0, result.output
    assert out.exists() and out.with_suffix(".png").exists()
    with xr.open_dataset(out) as ds:
        assert ds["fluid_pressure_Pa"].dims == ("time", "x")
        assert ds["fluid_pressure_Pa"].attrs["units"] == "Pa"
        assert ds["film_thickness_m"].attrs["units"] == "m"
        assert ds.attrs["completed"] == 1
        # the load written back is the input load at every step
        np.testing.assert_allclose(ds["contact_load_N"].values, 1500.0, rtol=1e-12)
        assert float(ds["load_balance_residual"].max()) < 1e-8
        assert ds.sizes["time"] >= 21


@pytest.mark.parametrize(
    ("body", "expected"),
    [
        ("time_s,load_N\n0,1\n", "missing column"),
        ("time_s,load_N,u_fem_m_per_s,u_tib_m_per_s\n0,1,0,0\n0,1,0,0\n", "time must increase"),
    ],
)
def test_transient_bad_csv_exits_2(tmp_path, body, expected):
    csv = tmp_path / "bad.csv"
    csv.write_text(body)
    result = CliRunner().invoke(
        cli, ["ehl", "transient", str(csv), "--out", str(tmp_path / "x.nc")]
    )
    assert result.exit_code == 2
    assert expected in result.output and str(csv) in result.output
    assert not (tmp_path / "x.nc").exists()


def test_transient_needs_exactly_one_input(tmp_path):
    result = CliRunner().invoke(cli, ["ehl", "transient", "--out", str(tmp_path / "x.nc")])
    assert result.exit_code == 2
    assert "either INPUT.csv or --example gait" in result.output


def test_transient_takes_a_study_and_its_flags_override_it(tmp_path):
    time = np.linspace(0.0, 0.02, 5)
    csv = tmp_path / "in.csv"
    write_compartment_cycle(
        csv, CompartmentCycle(time, np.full(5, 1500.0), np.full(5, 0.06), np.full(5, 0.02))
    )
    study = _write_small_study(
        tmp_path, "[lubricant]\nviscosity_Pa_s = 0.2\n[solver]\nnodes = 101\nmin_steps = 20\n"
    )
    out = tmp_path / "run.nc"
    args = ["ehl", "transient", str(csv), "--study", str(study), "--out", str(out)]
    result = CliRunner().invoke(
        cli, [*args, "--compartment", "lateral", "--viscosity", "0.3", "--no-progress"]
    )
    assert result.exit_code == 0, result.output
    with xr.open_dataset(out) as ds:
        assert ds.attrs["viscosity_Pa_s"] == 0.3  # the flag over the study's 0.2
        assert ds.attrs["contact_length_m"] == 0.026  # the study's lateral compartment
        assert ds.attrs["equivalent_radius_m"] == pytest.approx(0.037 * 0.061 / (0.061 - 0.037))
        assert ds.sizes["x"] == 101 and ds.attrs["time_min_steps"] == 20
        assert ds["min_film_thickness_m"].attrs["units"] == "m"
    bad = CliRunner().invoke(cli, [*args, "--viscosity", "-1"])
    assert bad.exit_code == 2 and "option --viscosity (lubricant.viscosity_Pa_s)" in bad.output


# -- starts without a steady state: pure squeeze film -----------------------------------------

SQUEEZE = [
    "--contact-length", "0.0283", "--radius", "0.1102", "--reduced-modulus", "1.669e14",
    "--viscosity", "0.1", "--roughness", "0", "--no-progress",
]  # fmt: skip


def _squeeze_csv(path, times, first_load=1000.0):
    rows = [f"{t!r},{first_load if i == 0 else 1000.0!r},0,0" for i, t in enumerate(times)]
    path.write_text("time_s,load_N,u_fem_m_per_s,u_tib_m_per_s\n" + "\n".join(rows) + "\n")


def test_squeeze_film_from_initial_separation_matches_closed_form(tmp_path, monkeypatch):
    # relative paths from a scratch folder; the closed form of tests/unit/solvers/
    # test_ehl_start.py (h: 100 -> 25 nm; measured max error of the central film 2.7e-3)
    import math

    monkeypatch.chdir(tmp_path)
    w, eta, r, h_i = 1000.0 / 0.0283, 0.1, 0.1102, 1e-7
    rate = w / (6.0 * math.sqrt(2.0) * math.pi * eta * r**1.5)
    span = (2.0 - 1.0) / math.sqrt(h_i) / rate
    _squeeze_csv(tmp_path / "sq.csv", [0.0, 0.5 * span, span])
    args = ["ehl", "transient", "sq.csv", *SQUEEZE, "--out", "out/sq.nc"]
    result = CliRunner().invoke(
        cli, [*args, "--initial-separation", "1e-7", "--domain-half-width", "100"]
    )
    assert result.exit_code == 0, result.output
    assert "note:" not in result.output  # the start was the one asked for
    with xr.open_dataset(tmp_path / "out" / "sq.nc") as ds:
        t = ds["time"].values
        exact = (h_i**-0.5 + rate * t) ** -2.0
        film = ds["central_film_thickness_m"].values
        assert ds.attrs["solver_domain_end"] == 100.0
        assert ds.attrs["initial_separation_m"] == 1e-7 and ds.attrs["status"] == "completed"
    error = np.abs(film[1:] / exact[1:] - 1.0)
    assert error.max() < 2e-2, error.max()


@pytest.mark.parametrize("first_load", [1000.0, 1e-320])
def test_squeeze_without_steady_state_runs_from_the_automatic_separation(tmp_path, first_load):
    # the run (no entrainment at all): it used to end in an AttributeError
    csv = tmp_path / "sq.csv"
    _squeeze_csv(csv, [0.0, 0.5, 1.0], first_load)
    result = CliRunner().invoke(
        cli,
        ["ehl", "transient", str(csv), *SQUEEZE, "--nodes", "101", "--out", str(tmp_path / "s.nc")],
    )
    assert result.exit_code == 0, result.output
    assert "note: started from the automatic separation" in result.output
    with xr.open_dataset(tmp_path / "s.nc") as ds:
        assert ds.attrs["start_note"].startswith("started from the automatic separation")
        assert ds.attrs["initial_separation_m"] == "none"


def test_failure_with_nothing_computed_is_one_line_exit_1(tmp_path, monkeypatch):
    # A 1e30 N load is refused at the input now (exit 2); a run that stops before its
    # first step stands for any operating point the solver cannot start from.
    from types import SimpleNamespace

    from kneetribo.stages.tribo import TriboContactStage

    def fail_at_start(self, *args, **kwargs):
        stopped = SimpleNamespace(
            completed=False,
            status="stalled",
            time_s=np.zeros(1),
            message="no initial state at t = 0 s (residual 1e3)",
        )
        return SimpleNamespace(solution=stopped)

    monkeypatch.setattr(TriboContactStage, "run", fail_at_start)
    csv = tmp_path / "sq.csv"
    _squeeze_csv(csv, [0.0, 0.5, 1.0])
    out = tmp_path / "s.nc"
    result = CliRunner().invoke(
        cli, ["ehl", "transient", str(csv), *SQUEEZE, "--nodes", "51", "--out", str(out)]
    )
    assert result.exit_code == 1
    assert "Traceback" not in result.output and "internal error" not in result.output
    lines = result.output.strip().splitlines()
    assert len(lines) == 1 and "no time step computed, nothing written" in lines[0]
    assert not out.exists()


def test_an_absurd_load_is_refused_at_the_input(tmp_path):
    csv = tmp_path / "sq.csv"
    _squeeze_csv(csv, [0.0, 0.5, 1.0], 1e30)
    result = CliRunner().invoke(cli, ["ehl", "transient", str(csv), *SQUEEZE, "--nodes", "51"])
    assert result.exit_code == 2
    assert "column load_N: 1e+30 is beyond any knee" in result.output
    assert len(result.output.strip().splitlines()) == 1


@pytest.mark.parametrize("flag", ["--initial-separation", "--domain-half-width"])
def test_start_and_domain_options_must_be_positive(tmp_path, flag):
    csv = tmp_path / "sq.csv"
    _squeeze_csv(csv, [0.0, 1.0])
    result = CliRunner().invoke(cli, ["ehl", "transient", str(csv), *SQUEEZE, flag, "0"])
    assert result.exit_code == 2 and flag in result.output


def test_steady_layer_elasticity_raises_the_pressure():
    # the 6 mm insert on a rigid tray is stiffer than the half-space: +8 % (measured, rough)
    base = CliRunner().invoke(cli, [*STEADY, "--json"])
    layer = CliRunner().invoke(
        cli, [*STEADY, "--elasticity", "layer", "--layer-thickness", "0.006", "--json"]
    )
    assert base.exit_code == 0 and layer.exit_code == 0, layer.output
    p_half = json.loads(base.output)["max_total_pressure_Pa"]
    p_layer = json.loads(layer.output)["max_total_pressure_Pa"]
    assert 1.03 < p_layer / p_half < 1.2


@pytest.mark.parametrize(
    "extra",
    [
        ["--elasticity", "layer"],
        ["--layer-thickness", "0.006"],
        ["--elasticity", "layer", "--layer-thickness", "0"],
    ],
)
def test_layer_options_must_be_consistent(extra):
    result = CliRunner().invoke(cli, [*STEADY, *extra])
    assert result.exit_code == 2 and "Traceback" not in result.output


def test_a_vanishing_load_runs_at_the_floor_and_counts_as_lift_off(tmp_path):
    """One load row of 1e-300 N gave an asperity 'share' of the load of 42; now the sample
    runs at the chain's load floor, is reported as lift-off, and the share stays <= 1."""
    import xarray as xr

    csv = tmp_path / "lift.csv"
    rows = ["0,1000,0.05,0.02", "0.25,1e-300,0.05,0.02", "0.5,1000,0.05,0.02",
            "0.75,1200,0.05,0.02", "1.0,1000,0.05,0.02"]  # fmt: skip
    csv.write_text("time_s,load_N,u_fem_m_per_s,u_tib_m_per_s\n" + "\n".join(rows) + "\n")
    out = tmp_path / "lift.nc"
    result = CliRunner().invoke(
        cli, ["ehl", "transient", str(csv), "--nodes", "101", "--no-progress", "--out", str(out)]
    )
    assert result.exit_code == 0, result.output
    assert "20.0 % of the samples are below the 20 N load floor (lift-off)" in result.output
    ds = xr.load_dataset(out)
    assert ds.attrs["lift_off_fraction"] == pytest.approx(0.2)
    assert float(ds["contact_load_N"].min()) >= 20.0 - 1e-9
    assert float(ds["asperity_load_share"].max()) <= 1.0


def test_steady_and_transient_take_the_cavitation_model(tmp_path):
    runs = {}
    for cav in ("penalty", "jfo"):
        result = CliRunner().invoke(
            cli, [*STEADY, "--roughness", "0", "--json", "--cavitation", cav]
        )
        assert result.exit_code == 0, result.output
        runs[cav] = json.loads(result.output)
    # upstream of the cavitated outlet both models solve the same equations
    for key in ("central_film_thickness_m", "max_fluid_pressure_Pa"):
        assert runs["jfo"][key] == pytest.approx(runs["penalty"][key], rel=1e-3)
    time = np.linspace(0.0, 0.02, 5)
    csv = tmp_path / "in.csv"
    write_compartment_cycle(
        csv, CompartmentCycle(time, np.full(5, 1500.0), np.full(5, 0.06), np.full(5, 0.02))
    )
    out = tmp_path / "jfo.nc"
    args = ["ehl", "transient", str(csv), "--min-steps", "20", "--out", str(out)]
    result = CliRunner().invoke(cli, [*args, "--no-progress", "--cavitation", "jfo"])
    assert result.exit_code == 0, result.output
    with xr.open_dataset(out) as ds:
        assert ds.attrs["solver_cavitation"] == "jfo"
        assert float(ds["load_balance_residual"].max()) < 1e-8
        # the film content is written: full film (1) upstream, cavitated (< 1) at the outlet
        theta = ds["film_content"]
        assert theta.dims == ("time", "x") and theta.attrs["units"] == "1"
        assert float(theta.isel(x=0).min()) == pytest.approx(1.0)
        assert float(theta.isel(time=-1).min()) < 0.99
    bad = CliRunner().invoke(cli, [*STEADY, "--cavitation", "elrod"])
    assert bad.exit_code == 2


def test_steady_and_transient_take_the_grid_kind(tmp_path):
    # steady: graded by default (STEADY_DEFAULT_SETTINGS), the others on request. At 201
    # nodes on the domain fitted to M (~26 here) against graded 801 nodes, measured central
    # film: graded -0.17 %, core -3.5 %, uniform -8.7 % (docs/solver.md)
    films = {}
    for grid, nodes in ((None, 201), ("graded", 801), ("uniform", 201), ("core", 201)):
        extra = ["--nodes", str(nodes)] + ([] if grid is None else ["--grid", grid])
        result = CliRunner().invoke(cli, [*STEADY, "--roughness", "0", "--json", *extra])
        assert result.exit_code == 0, result.output
        films[grid] = json.loads(result.output)["central_film_thickness_m"]
    error = {g: abs(films[g] / films["graded"] - 1) for g in (None, "uniform", "core")}
    assert error[None] < 5e-3 < error["core"] < error["uniform"] < 0.15, error
    time = np.linspace(0.0, 0.02, 5)
    csv = tmp_path / "in.csv"
    write_compartment_cycle(
        csv, CompartmentCycle(time, np.full(5, 1500.0), np.full(5, 0.06), np.full(5, 0.02))
    )
    # a constant load: the default ("auto") is the graded grid at its Hertz edges
    for grid, expected in ((None, "graded"), ("core", "core"), ("uniform", "uniform")):
        out = tmp_path / f"{expected}.nc"
        args = ["ehl", "transient", str(csv), "--min-steps", "20", "--out", str(out)]
        extra = [] if grid is None else ["--grid", grid]
        result = CliRunner().invoke(cli, [*args, "--no-progress", *extra])
        assert result.exit_code == 0, result.output
        assert f"on the {expected} grid of 201 nodes" in result.output  # said, as used
        with xr.open_dataset(out) as ds:
            assert ds.attrs["solver_grid"] == expected
            spacing = np.diff(ds["x"].values)
            assert (np.ptp(spacing) > 1e-3 * spacing.max()) == (expected != "uniform")
    bad = CliRunner().invoke(cli, [*STEADY, "--grid", "fine"])
    assert bad.exit_code == 2
