"""Study runs: dataset contents, skipping finished tasks, failures isolated, kill + resume."""

from __future__ import annotations

import json

import numpy as np
import pytest
import xarray as xr

from kneetribo.io.cycle_files import read_loads_csv
from kneetribo.study.config import load_study
from kneetribo.study.runner import run_study

from .byo import write_cycles, write_study


def _run(path, out, **kw):
    return run_study(
        load_study(path), out, scheduler="synchronous", progress=False, log=lambda m: None, **kw
    )


def test_dataset_holds_every_task_on_the_cycle_axis(tmp_path):
    a = write_cycles(tmp_path, [2200.0, 2000.0])
    path = write_study(tmp_path, {"A": (70.0, a), "B": (90.0, a[:1])})
    run = _run(path, tmp_path / "out")
    assert run.failures == [] and run.executed["tribo"] == 6
    ds = xr.open_dataset(run.dataset_path)
    sizes = {"subject": 2, "cycle": 2, "compartment": 2, "percent": 101, "insert_ap": 801}
    assert dict(ds.sizes) == sizes
    assert ds["cycle_valid"].values.tolist() == [[1, 1], [1, 0]]
    assert np.all(np.isnan(ds["max_total_pressure_Pa"].sel(subject="B", cycle=2)))
    assert ds["tribo_completed"].sel(subject="B").values.tolist() == [[1, 1], [-2, -2]]
    # inputs come through unchanged: the CSV's loads at the cycle points
    csv = read_loads_csv(tmp_path / "cycle2.csv")
    np.testing.assert_allclose(
        ds["contact_load_N"].sel(subject="A", cycle=2, compartment="lateral"),
        csv.lateral.load_N,
        rtol=1e-9,
    )
    total = csv.medial.load_N + csv.lateral.load_N
    np.testing.assert_allclose(
        ds["knee_force_total_bw"].sel(subject="A", cycle=2), total / (70.0 * 9.80665), rtol=1e-9
    )
    # eq. 10 normalised by the study's largest value, which is B's (same cycle, same load)
    norm = ds["solid_friction_normalised"]
    assert float(norm.max()) == pytest.approx(1.0)
    assert float(norm.sel(subject="A", cycle=1, compartment="medial")) == pytest.approx(1.0)
    # lateral carries 70 % of the load: less asperity contact, less solid friction
    assert float(norm.sel(subject="A", cycle=1, compartment="lateral")) < 0.9
    assert ds["tribo_completed"].sel(subject="A").values.min() == 1
    assert ds.attrs["study_file_sha256"] and "cycle1.csv" in ds.attrs["input_sha256_json"]
    settings = json.loads(ds.attrs["settings_json"])
    assert settings["solver"]["nodes"] == 101
    assert set(run.figures) and run.report_path.is_file()


def test_rerun_skips_finished_tasks_and_keeps_their_files(tmp_path):
    path = write_study(tmp_path, {"A": (70.0, write_cycles(tmp_path, [2200.0]))})
    out = tmp_path / "out"
    first = _run(path, out)
    files = sorted((out / "tasks").glob("tribo--*.nc"))
    stamps = [f.stat().st_mtime_ns for f in files]
    second = _run(path, out)
    assert first.executed["tribo"] == 2
    assert second.executed["tribo"] == 0 and second.skipped["tribo"] == 2
    assert [f.stat().st_mtime_ns for f in files] == stamps
    # a changed setting is a different task
    text = path.read_text().replace("min_steps = 150", "min_steps = 160")
    path.write_text(text)
    third = _run(path, out)
    assert third.executed["tribo"] == 2


def test_a_failing_task_is_reported_with_its_inputs_and_the_others_finish(tmp_path):
    good = write_cycles(tmp_path, [2200.0])
    bad = tmp_path / "broken.csv"
    lines = (tmp_path / good[0]).read_text().splitlines()
    lines[5] = lines[5].replace(",", ",oops", 1)
    bad.write_text("\n".join(lines) + "\n")
    path = write_study(tmp_path, {"A": (70.0, good), "B": (70.0, ["broken.csv"])})
    run = _run(path, tmp_path / "out")
    assert run.executed["tribo"] == 2
    assert len(run.failures) == 2
    failure = run.failures[0]
    assert failure["inputs"]["subject"] == "B"
    assert failure["inputs"]["source"].endswith("broken.csv")
    assert "broken.csv, row 6, column medial_load_N" in failure["error"]
    recorded = json.loads((tmp_path / "out" / "failures.json").read_text())
    assert len(recorded) == 2
    ds = xr.open_dataset(run.dataset_path)
    assert ds["tribo_completed"].sel(subject="B").values.tolist() == [[-1, -1]]
    assert ds["tribo_completed"].sel(subject="A").values.tolist() == [[1, 1]]


def test_paper_comparison_tables_read_the_dataset(tmp_path):
    from kneetribo.study.compare import comparison_tables

    path = write_study(tmp_path, {"A": (70.0, write_cycles(tmp_path, [2200.0]))})
    run = _run(path, tmp_path / "out")
    text = comparison_tables(xr.open_dataset(run.dataset_path))
    ds = xr.open_dataset(run.dataset_path)
    p = ds["max_total_pressure_Pa"].sel(subject="A", cycle=1, compartment="medial") / 1e6
    assert f"| A | medial | 1 | {float(p.min()):.1f}–{float(p.max()):.1f} |" in text
    # the synthetic cycle's load peaks sit at 15 % and 50 %: so do the pressure peaks
    assert "| A | medial | 15, 4" in text or "| A | medial | 15, 5" in text


def test_the_wear_section_puts_wear_rates_and_maps_in_the_dataset(tmp_path):
    # stage 4 in the tribo task: wear rate = (k/mu) × solid friction energy per Mc; no IE
    # rotation in given loads, so no cross shear (NaN with the reason, never 0)
    a = write_cycles(tmp_path, [2200.0])
    k_mm3 = 1e-6
    extra = f"\n[wear]\nwear_factor_mm3_per_N_m = {k_mm3}\n"
    run = _run(write_study(tmp_path, {"A": (70.0, a)}, extra=extra), tmp_path / "out")
    assert run.failures == []
    ds = xr.open_dataset(run.dataset_path)
    rate = ds["wear_volume_rate_mm3_per_Mc"]
    assert rate.attrs["units"] == "mm3" and rate.dims == ("subject", "cycle", "compartment")
    energy = ds["solid_friction_energy_J"].values
    expected = k_mm3 * 1e-9 / 0.1 * energy * 1e6 * 1e9  # μ = 0.1 (the paper's default)
    np.testing.assert_allclose(rate.values, expected, rtol=1e-9)
    depth = ds["wear_depth_rate_m_per_Mc"].sel(subject="A", cycle=1)
    assert depth.dims == ("compartment", "insert_ap") and float(depth.max()) > 0
    # the map holds the volume: l ∫ h dX = V
    length = {"medial": 0.0283, "lateral": 0.0273}
    for c in ("medial", "lateral"):
        mapped = length[c] * np.trapezoid(depth.sel(compartment=c), ds["insert_ap_m"]) * 1e9
        assert mapped == pytest.approx(float(rate.sel(subject="A", cycle=1, compartment=c)),
                                       rel=5e-3)  # fmt: skip
    assert np.isnan(ds["cross_shear_ratio"]).all()
    assert "no cross shear" in ds.attrs["cross_shear_note_json"]
    assert "fig_wear_rate" in run.figures and "fig_wear_map" in run.figures


def test_without_a_wear_section_the_wear_variables_are_nan_and_say_why(tmp_path):
    run = _run(write_study(tmp_path, {"A": (70.0, write_cycles(tmp_path, [2200.0]))}),
               tmp_path / "out")  # fmt: skip
    ds = xr.open_dataset(run.dataset_path)
    assert np.isnan(ds["wear_volume_rate_mm3_per_Mc"]).all()
    assert "no [wear] section" in ds.attrs["wear_note"]
