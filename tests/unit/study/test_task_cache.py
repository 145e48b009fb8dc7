"""A study's task cache: code versions, stale entries, and wall-time limits of every stage.

No OpenSim: a stage-1 task is run by a tiny fake child process that writes the task's
completion record (no cycles), next to a bring-your-own-loads trial for the tribo tasks.
"""

from __future__ import annotations

import json
import os
import sys
import time
from pathlib import Path

import pytest
import xarray as xr

from kneetribo import cache
from kneetribo.study import tasks
from kneetribo.study.config import load_study
from kneetribo.study.runner import run_study

from .byo import IMPLANT, SOLVER, write_cycles
from .code_edit import edit_module

#: A stage-1 child that writes the task's record (no cycles) without running OpenSim.
FAKE_MSK_CHILD = """
import json, sys
from kneetribo.study.tasks import MskTask, write_msk_record
task = MskTask(**json.load(open(sys.argv[1])))
write_msk_record(task, cycle_files=[], wall_time_s=0.0)
"""

#: A stage-1 child that hangs, with a grandchild in its process group.
HANGING_CHILD = """
import subprocess, sys, time
grandchild = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(120)"])
open(sys.argv[1], "w").write(str(grandchild.pid))
time.sleep(120)
"""


@pytest.fixture(autouse=True)
def _fresh_digests():
    cache.source_digest.cache_clear()
    yield
    cache.source_digest.cache_clear()


def _study(tmp_path: Path) -> Path:
    """One subject: a marker trial (stage 1, faked) and one loads CSV (two tribo tasks)."""
    (tmp_path / "walk.trc").write_text("not read by the fake child\n")
    names = write_cycles(tmp_path, [2200.0])
    text = (
        'name = "mixed"\n'
        + IMPLANT
        + SOLVER
        + '\n[[subjects]]\nname = "A"\nmass_kg = 70.0\n'
        + '[[subjects.trials]]\nmarkers = "walk.trc"\n'
        + f'[[subjects.trials]]\ncompartment_loads = ["{names[0]}"]\n'
    )
    path = tmp_path / "study.toml"
    path.write_text(text)
    return path


def _fake_child(monkeypatch, script: str, *extra: str) -> None:
    monkeypatch.setattr(
        tasks, "_child_argv", lambda spec: [sys.executable, "-c", script, *(extra or [str(spec)])]
    )


def _run(path, out, messages=None, **kw):
    log = messages.append if messages is not None else (lambda m: None)
    return run_study(
        load_study(path), out, scheduler="synchronous", progress=False, log=log, collect=False, **kw
    )


def _counts(run) -> tuple:
    return run.executed, run.skipped, run.stale


def test_edited_solver_recomputes_tribo_tasks_only_and_edited_msk_stage1_only(
    tmp_path, monkeypatch
):
    _fake_child(monkeypatch, FAKE_MSK_CHILD)
    path, out = _study(tmp_path), tmp_path / "out"
    zero = {"msk": 0, "tribo": 0}
    assert _counts(_run(path, out)) == ({"msk": 1, "tribo": 2}, zero, zero)
    files = sorted((out / "tasks").glob("tribo--*.nc"))
    assert _counts(_run(path, out)) == (zero, {"msk": 1, "tribo": 2}, zero)

    edit_module(monkeypatch, tmp_path, "kneetribo.solvers")
    messages: list[str] = []
    run = _run(path, out, messages)
    assert _counts(run) == ({"msk": 0, "tribo": 2}, {"msk": 1, "tribo": 0}, {"msk": 0, "tribo": 2})
    assert "recomputed 0 + 2 stale (written by another code version)" in messages[-1]
    # same inputs, same place: the stale files were replaced, none left beside them
    assert sorted((out / "tasks").glob("tribo--*.nc")) == files
    with xr.open_dataset(files[0]) as ds:
        code = json.loads(ds.attrs["cache_json"])["code"]
    assert code["source_sha256"] == cache.code_version(tasks.TRIBO_TASK_MODULES)["source_sha256"]
    assert _counts(_run(path, out)) == (zero, {"msk": 1, "tribo": 2}, zero)

    edit_module(monkeypatch, tmp_path, "kneetribo.msk")
    run = _run(path, out)
    assert _counts(run) == ({"msk": 1, "tribo": 0}, {"msk": 0, "tribo": 2}, {"msk": 1, "tribo": 0})


def test_entries_of_another_code_version_are_recomputed_never_reused(tmp_path, monkeypatch):
    _fake_child(monkeypatch, FAKE_MSK_CHILD)
    path, out = _study(tmp_path), tmp_path / "out"
    _run(path, out)
    medial, lateral = sorted((out / "tasks").glob("tribo--*.nc"))
    # one written by another package version, one from before results carried a key
    with xr.open_dataset(medial) as ds:
        ds = ds.load()
    record = json.loads(ds.attrs["cache_json"])
    record["code"]["kneetribo_version"] = "0.0.1"
    record["digest"] = "0" * 64
    ds.attrs["cache_json"] = json.dumps(record)
    ds.to_netcdf(medial)
    with xr.open_dataset(lateral) as ds:
        ds = ds.load()
    del ds.attrs["cache_json"]
    ds.to_netcdf(lateral)
    (record_path,) = (out / "tasks").glob("msk--*.json")
    msk = json.loads(record_path.read_text())
    msk["cache"]["code"]["kneetribo_version"] = "0.0.1"
    msk["cache"]["digest"] = "1" * 64
    record_path.write_text(json.dumps(msk))
    run = _run(path, out)
    assert run.stale == {"msk": 1, "tribo": 2} and run.executed == {"msk": 1, "tribo": 2}
    for f in (medial, lateral):
        with xr.open_dataset(f) as ds:
            assert json.loads(ds.attrs["cache_json"])["code"]["kneetribo_version"] != "0.0.1"


def test_an_unreadable_result_file_is_recomputed(tmp_path, monkeypatch):
    # a task file cut short (a full disk, a copy interrupted): not NetCDF any more, so stale
    _fake_child(monkeypatch, FAKE_MSK_CHILD)
    path, out = _study(tmp_path), tmp_path / "out"
    _run(path, out)
    medial, _ = sorted((out / "tasks").glob("tribo--*.nc"))
    medial.write_bytes(medial.read_bytes()[:100])
    run = _run(path, out)
    assert run.stale["tribo"] == 1 and run.executed["tribo"] == 1 and run.skipped["tribo"] == 1
    with xr.open_dataset(medial) as ds:
        assert "cache_json" in ds.attrs


def test_a_finished_task_run_again_returns_its_file(tmp_path, monkeypatch):
    # Dask re-runs a finished task when the worker holding its result is lost: the file is
    # returned with the wall time it recorded, neither recomputed nor rewritten
    from kneetribo.study.runner import _StudyRunner

    _fake_child(monkeypatch, FAKE_MSK_CHILD)
    path, out = _study(tmp_path), tmp_path / "out"
    runner = _StudyRunner(
        load_study(path), out, "synchronous", None, lambda m: None, False,
        (tasks.MSK_TIMEOUT_S, tasks.TRIBO_TIMEOUT_S),
    )  # fmt: skip
    runner.execute()
    task = runner.tribo_tasks[0]
    written = Path(task.result_path).stat().st_mtime_ns
    with xr.open_dataset(task.result_path) as ds:
        recorded = float(ds.attrs["wall_time_s"])
    again = tasks.execute_tribo_task(task)
    assert again["reused"] and again["wall_time_s"] == 0.0
    assert again["stored_wall_time_s"] == recorded > 0.0
    assert Path(task.result_path).stat().st_mtime_ns == written


def test_a_hanging_stage1_child_is_killed_and_recorded_as_failed(tmp_path, monkeypatch):
    pid_file = tmp_path / "grandchild.pid"
    _fake_child(monkeypatch, HANGING_CHILD, str(pid_file))
    path, out = _study(tmp_path), tmp_path / "out"
    start = time.monotonic()
    run = _run(path, out, msk_timeout_s=2.0)
    assert time.monotonic() - start < 60
    assert run.executed == {"msk": 0, "tribo": 2}  # the others go on
    (failure,) = run.failures
    assert failure["inputs"]["kind"] == "msk"
    assert failure["error"].startswith("TaskTimeout: timed out after 2 s")
    assert "process group were killed" in failure["error"]
    recorded = json.loads(next((out / "tasks").glob("msk--*.failed.json")).read_text())
    assert recorded["error"] == failure["error"]
    grandchild = int(pid_file.read_text())
    deadline = time.monotonic() + 10
    while _alive(grandchild) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not _alive(grandchild), "the grandchild survived: the group was not killed"


def _alive(pid: int) -> bool:
    """Running (a zombie, killed but not yet reaped by its new parent, is not)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    stat = Path(f"/proc/{pid}/stat")
    return not (stat.is_file() and stat.read_text().rsplit(")", 1)[1].split()[0] == "Z")


def test_run_child_reports_the_error_line_of_a_failing_child(tmp_path):
    script = (
        "import sys; print('kneetribo-task-error: InputError: bad trial', file=sys.stderr); "
        "sys.exit(3)"
    )
    with pytest.raises(tasks.TaskError, match=r"InputError: bad trial \(exit code 3"):
        tasks.run_child([sys.executable, "-c", script], timeout_s=60, console=tmp_path / "log")
    tasks.run_child([sys.executable, "-c", "print('fine')"], timeout_s=60, console=tmp_path / "ok")
    assert (tmp_path / "ok").read_text() == "fine\n"


def test_tribo_tasks_over_their_wall_time_fail_and_a_rerun_recomputes_them(tmp_path, monkeypatch):
    _fake_child(monkeypatch, FAKE_MSK_CHILD)
    path, out = _study(tmp_path), tmp_path / "out"
    run = _run(path, out, tribo_timeout_s=1e-6)
    assert run.executed == {"msk": 1, "tribo": 0} and len(run.failures) == 2
    assert all("TaskTimeout: timed out" in f["error"] for f in run.failures)
    assert not list((out / "tasks").glob("tribo--*.nc"))
    assert len(list((out / "tasks").glob("tribo--*.failed.json"))) == 2
    rerun = _run(path, out)
    assert rerun.executed == {"msk": 0, "tribo": 2} and rerun.failures == []
    assert not list((out / "tasks").glob("*.failed.json"))


def test_a_worker_running_other_code_refuses_the_task(tmp_path, monkeypatch):
    from kneetribo.study.runner import plan_msk_tasks

    _fake_child(monkeypatch, FAKE_MSK_CHILD)
    study = load_study(_study(tmp_path))
    (task,) = plan_msk_tasks(study, tmp_path / "out")
    edit_module(monkeypatch, tmp_path, "kneetribo.msk")
    with pytest.raises(cache.CacheError, match="other code"):
        tasks._run_msk_here(task)
