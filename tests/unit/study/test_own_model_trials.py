"""A study trial with ``model``: stage 1 runs on that subject model itself (dispatch and
record; the route itself is tested in tests/integration/test_subject_model_dm.py)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from kneetribo.errors import InputError
from kneetribo.study import tasks
from kneetribo.study.config import load_study
from kneetribo.study.runner import plan_msk_tasks

from .byo import IMPLANT, SOLVER


def _study(tmp_path: Path, trial_extra: str) -> Path:
    for name in ("walk.trc", "grf.sto", "loads.xml", "own.osim"):
        (tmp_path / name).write_text("not read: stage 1 is faked\n")
    text = (
        'name = "own"\n' + IMPLANT + SOLVER
        + '\n[msk]\nrecruitment = "paper"\n'
        + '\n[[subjects]]\nname = "A"\nmass_kg = 70.0\n'
        + '[[subjects.trials]]\nmarkers = "walk.trc"\n' + trial_extra
    )
    path = tmp_path / "study.toml"
    path.write_text(text)
    return path


def test_a_trial_with_a_model_runs_the_subject_model_route(tmp_path, monkeypatch):
    from kneetribo.msk import subject_pipeline

    study = load_study(_study(tmp_path, 'grf = "grf.sto"\nexternal_loads = "loads.xml"\n'
                                        'model = "own.osim"\n'))
    (task,) = plan_msk_tasks(study, tmp_path / "out")
    assert Path(task.options["own_model"]) == tmp_path / "own.osim"
    assert task.settings["recruitment"] == "paper"
    calls = {}

    def fake(trial, ground, *, model, out_dir, settings, models_cache_dir, progress):
        calls.update(model=model, settings=settings, models=Path(models_cache_dir))
        cycle = Path(out_dir) / "walk_right_cycle1.nc"
        return subject_pipeline.SubjectModelResult(
            subject="walk", side="right", mass_kg=70.0, recruitment=settings.recruitment,
            cycles_s=[[0.0, 1.0]], cycle_files=[str(cycle)],
            peaks=[{"first": {"bw": 2.4}, "second": {"bw": 2.1}}],
            frames=[{"converged": 90}], step_seconds={"ik": 1.0})

    monkeypatch.setattr(subject_pipeline, "run_subject_model_msk", fake)
    record = tasks._run_msk_here(task)
    assert Path(calls["model"]) == tmp_path / "own.osim"
    assert calls["settings"].recruitment == "paper"
    # the model step is shared by every task of the study: beside the tasks' folders
    assert calls["models"] == Path(task.out_dir).parent / "models"
    assert record["knee_model"] == "subject-model" and record["recruitment"] == "paper"
    assert record["peak_force_bw_first_half"] == [2.4]
    stored = json.loads(Path(task.record_path).read_text())
    assert stored["frames_converged"] == [90]


def test_a_model_without_measured_plates_is_refused(tmp_path):
    with pytest.raises(InputError, match="'model'.*needs measured plates"):
        load_study(_study(tmp_path, 'model = "own.osim"\n'))
