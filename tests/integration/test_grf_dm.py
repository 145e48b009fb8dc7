"""GRF predicted from kinematics on DM og1 against its force plates (OpenSim 4.6)."""

from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np
import pytest
from click.testing import CliRunner

from kneetribo.cli.main import cli
from kneetribo.errors import InputError

pytest.importorskip("opensim")

MASS = 70.0
BW = MASS * 9.80665


@pytest.fixture(scope="module")
def predicted(og1, tmp_path_factory):
    from kneetribo.msk.pipeline import TrialInputs, run_grf_prediction

    out = tmp_path_factory.mktemp("grf_og1")
    result = run_grf_prediction(
        TrialInputs(og1["trc"], MASS), cache_dir=out / "cache", progress=lambda _: None
    )
    return result, out


def _lowpass(t, x):
    from scipy.signal import butter, filtfilt

    b, a = butter(2, 6.0 / (0.5 / np.median(np.diff(t))))
    return filtfilt(b, a, x, axis=0)


@pytest.mark.slow
def test_dm_og1_predicted_grf_matches_the_plates(og1, predicted):
    from kneetribo.io.external_loads import read_external_loads
    from kneetribo.io.sto import read_sto

    result, _ = predicted
    # Without plates the cycles come from the heel marker: og1's right heel strikes.
    assert [round(a, 1) for a, _ in result.cycles_s] == [1.2, 2.4]
    spec = read_external_loads(result.external_loads_file)
    pred = read_sto(spec.datafile)
    spec.check_against(pred)
    assert {f.applied_to_body for f in spec.forces} == {"calcn_r", "calcn_l"}
    meas = read_sto(og1["grf"])
    t = pred.time_s
    # FP1 carries the right foot 2.4–3.1 s; FP3 the left 2.97–3.75 s (both whole stances).
    checks = {"r": ("1", (2.38, 3.15)), "l": ("3", (2.95, 3.62))}
    for foot, (plate, (a, b)) in checks.items():
        m = np.column_stack([meas.column(f"ground_force_{plate}_v{x}") for x in "xyz"])
        m = _lowpass(meas.time_s, m)
        m = np.column_stack([np.interp(t, meas.time_s, c) for c in m.T])
        p = _lowpass(t, np.column_stack([pred.column(f"ground_force_{foot}_v{x}") for x in "xyz"]))
        w = (t >= a) & (t <= b)
        r_vertical = np.corrcoef(p[w, 1], m[w, 1])[0, 1]
        rmse_vertical = np.sqrt(np.mean((p[w, 1] - m[w, 1]) ** 2)) / BW
        r_ap = np.corrcoef(p[w, 0], m[w, 0])[0, 1]
        # Measured on this trial: vertical r 0.99 / 0.98 (right / left), RMSE 4.6 / 4.3 % BW,
        # AP r 0.96 / 0.99, vertical peak error 2 / 5 % BW, CoP error 24 / 20 mm. The
        # thresholds leave a margin of about a third of the gap to perfect and stay inside
        # the targets (vertical r ≥ 0.95, RMSE ≤ 10 % BW; AP r ≥ 0.85).
        assert r_vertical > 0.97, (foot, r_vertical)
        assert rmse_vertical < 0.07, (foot, rmse_vertical)
        assert r_ap > 0.93, (foot, r_ap)
        assert abs(p[w, 1].max() - m[w, 1].max()) < 0.10 * BW
        # Centre of pressure along the walk under the loaded foot.
        cop_p = pred.column(f"ground_force_{foot}_px")
        cop_m = np.interp(t, meas.time_s, meas.column(f"ground_force_{plate}_px"))
        loaded = w & (m[:, 1] > 0.2 * BW)
        assert np.mean(np.abs(cop_p[loaded] - cop_m[loaded])) < 0.04


@pytest.mark.slow
def test_bad_inputs_give_input_errors(og1, predicted, tmp_path):
    from kneetribo.msk.grf.contact_points import model_contact_points
    from kneetribo.msk.grf.predict import predict_external_loads
    from kneetribo.msk.grf.settings import GrfSettings
    from kneetribo.msk.pipeline import TrialInputs, inputs_from_options

    result, out = predicted
    with pytest.raises(InputError, match="mass"):
        TrialInputs(og1["trc"], 0.0)
    with pytest.raises(InputError, match="mass"):
        inputs_from_options(trial_trc=og1["trc"], mass_kg=-5.0, predict_grf=True)
    with pytest.raises(InputError, match="no ground reactions given"):
        inputs_from_options(trial_trc=og1["trc"], mass_kg=MASS)
    model = next((out / "cache").glob("scale-*/subject.osim"))
    motion = next((out / "cache").glob("ik-*/ik.mot"))
    # A floor one metre below the feet: no contact point ever comes near it.
    with pytest.raises(InputError, match="no ground contact"):
        predict_external_loads(
            tmp_path,
            model=model,
            motion=motion,
            mass_kg=MASS,
            settings=GrfSettings(floor_height_m=-1.0),
        )
    # A model without the left foot's markers: the error names the model file.
    tree = ET.parse(model)
    for markerset in tree.getroot().iter("MarkerSet"):
        objects = markerset.find("objects")
        for marker in list(objects):
            if marker.get("name", "").startswith("L_") and any(
                k in marker.get("name") for k in ("Heel", "Toe")
            ):
                objects.remove(marker)
    stripped = tmp_path / "no_left_foot_markers.osim"
    tree.write(stripped)
    with pytest.raises(InputError, match=r"no_left_foot_markers\.osim.*left foot"):
        model_contact_points(stripped)
    runner = CliRunner()
    bad = runner.invoke(
        cli, ["grf", "predict", str(og1["trc"]), "--mass", "0", "--out", str(tmp_path / "g.sto")]
    )
    assert bad.exit_code == 2
    assert "mass" in bad.output and len(bad.output.strip().splitlines()) == 1


@pytest.mark.slow
def test_cli_grf_predict_writes_external_loads(og1, predicted, tmp_path, monkeypatch):
    import os

    from kneetribo.io.external_loads import read_external_loads
    from kneetribo.io.sto import read_sto

    _, out = predicted
    target = tmp_path / "new" / "og1_grf.sto"  # a folder nothing has made yet
    # from another working directory, every path relative, as a user types them
    monkeypatch.chdir(tmp_path)
    runner = CliRunner()
    ok = runner.invoke(
        cli,
        [
            "grf",
            "predict",
            os.path.relpath(og1["trc"]),
            "--mass",
            "70",
            "--out",
            "new/og1_grf.sto",
            "--cache",
            os.path.relpath(out / "cache"),
        ],
    )
    assert ok.exit_code == 0, ok.output
    spec = read_external_loads(target.parent / "og1_grf_external_loads.xml")
    table = read_sto(spec.datafile)
    spec.check_against(table)
    # Mid-stance of the right foot (single support, 2.7 s): about one body weight on it.
    fy = np.interp(2.7, table.time_s, table.column("ground_force_r_vy"))
    assert 0.7 * BW < fy < 1.1 * BW
