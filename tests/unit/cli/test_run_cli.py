"""`kneetribo run`, `calibrate`, `sensitivity` from the command line."""

from __future__ import annotations

import pytest
from click.testing import CliRunner

from kneetribo.cli.main import cli


def test_run_check_lists_the_example_studys_stage1_tasks(shared_data):
    result = CliRunner().invoke(cli, ["run", "--check"])
    assert result.exit_code == 0, result.output
    assert "3 subject(s), 5 stage-1 task(s)" in result.output
    assert result.output.count("msk--DM--tmf_slow1--c") == 3


def test_bad_study_file_is_a_one_line_error_naming_the_key(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text('name = "x"\n[implant]\nfemoral_stl = "a.stl"\n[lubricant]\nviscosity = 1\n')
    result = CliRunner().invoke(cli, ["run", str(path)])
    assert result.exit_code == 2
    assert "lubricant.viscosity: unknown key; did you mean 'viscosity_Pa_s'" in result.output
    assert "Traceback" not in result.output


def test_calibrate_with_a_missing_loads_file_fails_cleanly(tmp_path):
    result = CliRunner().invoke(cli, ["calibrate", "--loads", str(tmp_path / "none.csv")])
    assert result.exit_code == 2
    assert "none.csv: cannot read the file" in result.output


def test_run_takes_study_as_option_and_flags_override_it(tmp_path, shared_data):
    from kneetribo.study.config import example_study_path

    study = str(example_study_path())
    result = CliRunner().invoke(cli, ["run", "--study", study, "--nodes", "3", "--check"])
    assert result.exit_code == 2
    assert "option --nodes (solver.nodes): Input should be greater than or equal to 51" in (
        result.output
    )
    both = CliRunner().invoke(cli, ["run", study, "--study", study, "--check"])
    assert both.exit_code == 2 and "not both" in both.output
    ok = CliRunner().invoke(cli, ["run", "--study", study, "--viscosity", "0.2", "--check"])
    assert ok.exit_code == 0, ok.output


def test_commands_that_run_the_chain_take_study():
    for command in (
        ["ehl", "steady"],
        ["ehl", "transient"],
        ["implant", "velocities"],
        ["calibrate"],
        ["sensitivity"],
        ["run"],
        ["msk"],
    ):
        text = CliRunner().invoke(cli, [*command, "--help"]).output
        assert "--study FILE" in text, command


def _example_text() -> str:
    from kneetribo.study.config import example_study_path

    return example_study_path().read_text()


_DM_MARKERS = 'markers = "data:grand-challenge-dm/motion/DM_ngait_tmf_slow1_new.trc"'


@pytest.mark.parametrize(
    ("old", "new", "expected"),
    [
        (  # a missing implant STL
            'femoral_stl = "data:grand-challenge-dm/implant/femoral_component_contact.stl"',
            'femoral_stl = "no_such.stl"',
            "implant.femoral_stl = 'no_such.stl': no such file",
        ),
        (  # an unknown asperity set
            'asperity_set = "calibrated-marian2023"',
            'asperity_set = "no-such-set"',
            "roughness.asperity_set: unknown asperity set 'no-such-set'",
        ),
        (  # a file that exists but is no marker file
            _DM_MARKERS,
            'markers = "/etc/passwd"',
            "subjects[DM].trials[1].markers: /etc/passwd:1: expected 'PathFileType'",
        ),
        (  # data: must stay inside the data folder
            _DM_MARKERS,
            'markers = "data:../../../etc/passwd"',
            "a data: path names a file inside the example data folder",
        ),
        (  # a relative path leaving the study's folder
            _DM_MARKERS,
            'markers = "../../../etc/passwd"',
            "a relative path must stay inside the study's folder",
        ),
        (  # a folder for a file
            _DM_MARKERS,
            'markers = "."',
            "is a folder, expected a file",
        ),
        (  # a boolean is not a number
            "viscosity_Pa_s = 0.1 ",
            "viscosity_Pa_s = true ",
            "lubricant.viscosity_Pa_s",
        ),
    ],
)
def test_check_reads_every_input_and_refuses_in_one_line(shared_data, tmp_path, old, new, expected):
    text = _example_text()
    assert old in text
    study = tmp_path / "study.toml"
    study.write_text(text.replace(old, new, 1))
    result = CliRunner().invoke(cli, ["run", str(study), "--check"])
    assert result.exit_code == 2, result.output
    lines = result.output.strip().splitlines()
    assert all(line.startswith("kneetribo: error:") for line in lines), result.output
    assert any(expected in line for line in lines), result.output
    assert "Traceback" not in result.output


def test_check_refuses_a_missing_loads_csv(shared_data, tmp_path):
    study = tmp_path / "study.toml"
    text = _example_text()
    start = text.index("[[subjects]]")
    study.write_text(
        text[:start]
        + '[[subjects]]\nname = "A"\nmass_kg = 70.0\n[[subjects.trials]]\n'
        + 'compartment_loads = ["cycle1.csv"]\n'
    )
    result = CliRunner().invoke(cli, ["run", str(study), "--check"])
    assert result.exit_code == 2, result.output
    assert "compartment_loads[1] = 'cycle1.csv': no such file" in result.output


def test_check_plans_no_more_tasks_than_the_trial_has_cycles(shared_data, tmp_path):
    """max_cycles beyond the data plans one task per cycle found (and hashes each file once)."""
    text = _example_text()
    assert "max_cycles = 3" in text
    counts = {}
    for requested in (8, 1_000_000):
        study = tmp_path / f"study{requested}.toml"
        study.write_text(text.replace("max_cycles = 3", f"max_cycles = {requested}", 1))
        result = CliRunner().invoke(cli, ["run", str(study), "--check"])
        assert result.exit_code == 0, result.output
        counts[requested] = sum("msk--DM--" in line for line in result.output.splitlines())
    assert counts[8] == 8
    # the treadmill trial holds 10 complete right cycles (stage 1's own detection)
    assert counts[1_000_000] == 10


def _msk_args(data, out) -> list[str]:
    """`kneetribo msk` on DM og1 with its plates (the run itself is replaced in these tests)."""
    motion = data / "grand-challenge-dm" / "motion"
    return ["msk", str(motion / "DM_ngait_og1_new.trc"), "--mass", "70", "--out", str(out),
            "--external-loads", str(motion / "DM_ngait_og1_external_loads.xml")]  # fmt: skip


def _record_msk_settings(monkeypatch) -> list:
    """Replace stage 1 by a recorder of the settings it is given."""
    import kneetribo.msk.pipeline as pipeline

    seen = []

    def fake_run_msk(inputs, ground, *, out_dir, settings, cache_dir):
        seen.append(settings)
        raise SystemExit(0)

    monkeypatch.setattr(pipeline, "run_msk", fake_run_msk)
    return seen


def test_msk_takes_its_settings_from_the_study_and_flags_override(
    shared_data, tmp_path, monkeypatch
):
    seen = _record_msk_settings(monkeypatch)
    study = tmp_path / "study.toml"
    text = _example_text()
    old = 'recruitment = "volume-weighted-2"'
    assert old in text
    study.write_text(
        text.replace(old, old + "\nactivation_exponent = 3.0\ngrf_lowpass_hz = 10.0", 1))
    base = _msk_args(shared_data, tmp_path)
    CliRunner().invoke(cli, [*base, "--study", str(study)])
    CliRunner().invoke(cli, [*base, "--study", str(study), "--activation-exponent", "2"])
    CliRunner().invoke(cli, base)
    assert [(s.activation_exponent, s.grf_lowpass_hz) for s in seen] == [
        (3.0, 10.0),
        (2.0, 10.0),
        (5.0, 6.0),
    ]


def test_knee_model_comes_from_the_study_and_the_flag_overrides_it(
    shared_data, tmp_path, monkeypatch
):
    seen = _record_msk_settings(monkeypatch)
    study = tmp_path / "study.toml"
    text = _example_text()
    old = 'recruitment = "volume-weighted-2"'
    assert old in text
    study.write_text(text.replace(old, old + '\nknee_model = "free-body"', 1))
    base = _msk_args(shared_data, tmp_path)
    CliRunner().invoke(cli, [*base, "--study", str(study)])
    CliRunner().invoke(cli, [*base, "--study", str(study), "--knee", "force-dependent"])
    CliRunner().invoke(cli, base)
    CliRunner().invoke(cli, [*base, "--knee", "free-body", "--knee-muscle-coupling"])
    assert [s.knee_model for s in seen] == ["free-body", "force-dependent", "force-dependent",
                                            "free-body"]
    assert [s.knee_muscle_coupling for s in seen] == [False, False, False, True]
    bad = CliRunner().invoke(cli, [*base, "--knee", "rigid"])
    assert bad.exit_code == 2 and "rigid" in bad.output
