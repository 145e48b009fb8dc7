"""Run a study as tasks: plan, execute on Dask (or inline), skip what is done, collect.

:func:`run_study` plans one :class:`~kneetribo.study.tasks.MskTask` per gait trial (per cycle
when ``max_cycles`` is given) and one :class:`~kneetribo.study.tasks.TriboTask` per (subject,
cycle, compartment), submits them to a scheduler — a Dask ``LocalCluster`` (``"local"``, the
default), an existing cluster (``"tcp://HOST:PORT"``) or inline in this process
(``"synchronous"``) — and, as each stage-1 task finishes, submits the tribo tasks of its
cycles. Each task's result is an entry of :mod:`kneetribo.cache`: a task whose entry exists
*and* was computed by the same code version (package version and sources of the modules the
task runs) is not submitted again, so a rerun after a crash or a kill loses nothing, while an
entry of other code is recomputed (and counted, ``StudyRun.stale``). A failed task — an
error, or over its wall-time limit — is recorded with its inputs
(``<out>/tasks/<id>.failed.json``) and reported; the others go on. At the end the results
are collected into one dataset, figures and a report (:mod:`kneetribo.study.results`).

A remote cluster must see the same file system (inputs and ``--out``) as this process, and
run the same kneetribo (a worker checks the code version of each task it runs).
"""

from __future__ import annotations

import json
import sys
import time
import traceback
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path

from kneetribo.cache import HIT, STALE, CacheKey
from kneetribo.cycles import COMPARTMENTS
from kneetribo.io.atomic import atomic_write_text
from kneetribo.study.config import Study
from kneetribo.study.executors import make_executor
from kneetribo.study.folder import remove_leftover_temporaries, results_folder_lock
from kneetribo.study.progress import StudyProgress, expected_tribo_tasks
from kneetribo.study.tasks import (
    MSK_TASK_MODULES,
    MSK_TIMEOUT_S,
    TRIBO_TASK_MODULES,
    TRIBO_TIMEOUT_S,
    MskTask,
    TriboTask,
    execute_msk_task,
    execute_tribo_task,
    msk_record_state,
    tribo_result_state,
)

#: ``run_msk`` options that are files (hashed by content in the task key).
_MSK_FILE_OPTIONS = (
    ("grf", "grf_file"),
    ("external_loads", "external_loads_file"),
    ("static", "static_trc"),
    ("subject_model", "subject_model"),
    ("model", "own_model"),
)


def _zero() -> dict:
    return {"msk": 0, "tribo": 0}


@dataclass
class StudyRun:
    """What a run of a study did.

    Attributes
    ----------
    out_dir : Path
    dataset_path : Path or None
        ``study.nc`` (None if no task succeeded).
    figures : dict of str to Path
    report_path : Path or None
    executed, skipped : dict of str to int
        Tasks run now and tasks found finished, per kind (``"msk"``, ``"tribo"``).
    stale : dict of str to int
        Of the tasks submitted now, those whose entry had been written by other code.
    failures : list of dict
        Each failed task's description, error and traceback.
    wall_time_s : dict
        Wall time per phase [s].
    task_seconds : dict
        Wall time of the tasks run now, summed per kind [s].
    """

    out_dir: Path
    dataset_path: Path | None = None
    figures: dict = field(default_factory=dict)
    report_path: Path | None = None
    executed: dict = field(default_factory=_zero)
    skipped: dict = field(default_factory=_zero)
    stale: dict = field(default_factory=_zero)
    failures: list = field(default_factory=list)
    wall_time_s: dict = field(default_factory=dict)
    task_seconds: dict = field(default_factory=lambda: {"msk": 0.0, "tribo": 0.0})


# ------------------------------------------------------------------------------------------
# planning


def _trial_options(study: Study, subject, where: str, trial) -> dict:
    """``run_msk`` keyword arguments of a marker trial (paths resolved, as str)."""
    options = {"trial_trc": str(study.resolve(trial.markers, where + ".markers"))}
    for key, arg in _MSK_FILE_OPTIONS:
        value = getattr(trial, key)
        if value:
            options[arg] = str(study.resolve(value, f"{where}.{key}"))
    options["mass_kg"] = subject.mass_kg
    if subject.height_m is not None:
        options["height_m"] = subject.height_m
    if trial.predict_grf:
        options["predict_grf"] = True
    return options


def _msk_key(options: dict, settings: dict) -> CacheKey:
    files = {k: Path(v) for k, v in options.items() if k.endswith(("_trc", "_file", "_model"))}
    parts = {
        "files": files,
        "options": {k: v for k, v in options.items() if not isinstance(v, str)},
        "settings": settings,
    }
    return CacheKey.of(parts, MSK_TASK_MODULES)


def plan_msk_tasks(
    study: Study, out_dir: Path, *, timeout_s: float = MSK_TIMEOUT_S
) -> list[MskTask]:
    """One stage-1 task per marker trial of the study, or per cycle with ``max_cycles``."""
    tasks = []
    for subject in study.config.subjects:
        for k, trial in enumerate(subject.trials, start=1):
            if trial.kind != "markers":
                continue
            name = trial.name or Path(trial.markers).stem
            options = _trial_options(study, subject, f"subjects[{subject.name}].trials[{k}]", trial)
            base = asdict(study.msk_settings(subject.side))
            base["max_cycles"] = subject.max_cycles
            # A trial of several cycles is split into one task per cycle (each with its own
            # IK window and SO), so that its cycles run in parallel; without a cycle count
            # the trial is one task for all its cycles.
            # bounded by the data: never more tasks than the trial has cycles
            indices = (
                range(1, min(subject.max_cycles, _cycles_in_trial(options, base)) + 1)
                if subject.max_cycles
                else [None]
            )
            for index in indices:
                settings = {**base, "cycle_index": index}
                key = _msk_key(options, settings)
                part = f"c{index:02d}" if index else "all"
                task_id = f"msk--{subject.name}--{name}--{part}--{key.slot}"
                tasks.append(
                    MskTask(
                        task_id=task_id,
                        subject=subject.name,
                        trial=name,
                        record_path=str(out_dir / "tasks" / f"{task_id}.json"),
                        out_dir=str(out_dir / "msk" / subject.name / name / part),
                        options=options,
                        settings=settings,
                        cache=key.record(),
                        timeout_s=timeout_s,
                    )
                )
    return tasks


def _cycles_in_trial(options: dict, settings: dict) -> int:
    """How many gait cycles stage 1 will find in a marker trial (the same detection)."""
    from kneetribo.msk.ground_reactions import read_plates
    from kneetribo.msk.pipeline import MskSettings, inputs_from_options
    from kneetribo.msk.trial import read_trial

    # the subject-model route reads the same trial (its model is no input to the detection)
    trial, ground = inputs_from_options(
        **{k: v for k, v in options.items() if k != "own_model"})
    known = {f.name for f in fields(MskSettings)}
    msk_settings = MskSettings(**{k: v for k, v in settings.items() if k in known})
    plates = read_plates(ground) if hasattr(ground, "external_loads_file") else None
    return len(read_trial(trial.markers_trc, plates, msk_settings).cycles)


def tribo_tasks_for(
    study: Study,
    out_dir: Path,
    subject_name: str,
    sources: list[tuple[str, str]],
    chain,
    *,
    timeout_s: float = TRIBO_TIMEOUT_S,
) -> list[TriboTask]:
    """Tribo tasks of a subject's cycles ``sources`` = [(kind, path), …], numbered from 1."""
    subject = next(s for s in study.config.subjects if s.name == subject_name)
    tasks = []
    for cycle, (kind, path) in enumerate(sources, start=1):
        for compartment in COMPARTMENTS:
            parts = {
                "source": Path(path),
                "kind": kind,
                "compartment": compartment,
                "mass": subject.mass_kg,
                "chain": chain,
            }
            key = CacheKey.of(parts, TRIBO_TASK_MODULES)
            task_id = f"tribo--{subject_name}--c{cycle:02d}--{compartment}--{key.slot}"
            tasks.append(
                TriboTask(
                    task_id=task_id,
                    subject=subject_name,
                    cycle=cycle,
                    compartment=compartment,
                    source_kind=kind,
                    source_path=str(path),
                    body_mass_kg=subject.mass_kg,
                    chain=chain,
                    result_path=str(out_dir / "tasks" / f"{task_id}.nc"),
                    cache=key.record(),
                    timeout_s=timeout_s,
                )
            )
    return tasks


def plan_sources(study: Study, msk_tasks: list[MskTask]) -> dict[str, list]:
    """Per subject, its cycle sources in order: ``("msk", MskTask)`` or ``(kind, path)``.

    A subject's cycles are numbered in the order of its trials (and, within a trial split
    into per-cycle tasks, of its cycles).
    """
    sources: dict[str, list] = {}
    for subject in study.config.subjects:
        items: list = []
        for k, trial in enumerate(subject.trials, start=1):
            if trial.kind == "markers":
                trc = str(study.resolve(trial.markers, f"subjects[{subject.name}].trials[{k}]"))
                items += [
                    ("msk", t)
                    for t in msk_tasks
                    if t.subject == subject.name and t.options["trial_trc"] == trc
                ]
            else:
                kind = trial.kind
                for path in getattr(trial, kind):
                    items.append((kind, str(study.resolve(path, f"{subject.name}.{kind}"))))
        sources[subject.name] = items
    return sources


# ------------------------------------------------------------------------------------------
# executors


def _stderr(message: str) -> None:
    print(f"[kneetribo run] {message}", file=sys.stderr, flush=True)


class _StudyRunner:
    """The state of one run: what is planned, finished, failed and submitted.

    :meth:`execute` submits the stage-1 tasks left, then releases each subject's tribo tasks as
    its earlier sources finish (so stage 3 of the first cycles runs while stage 1 of later
    ones is still going), and records each outcome in ``self.run``.
    """

    def __init__(self, study: Study, out_dir: Path, scheduler, n_workers, log, progress, limits):
        """``limits``: wall-time limits [s] of a stage-1 and of a tribo task."""
        self.study, self.out_dir, self.log = study, out_dir, log
        self.run = StudyRun(out_dir=out_dir)
        self._scheduler, self._n_workers = scheduler, n_workers
        self._executor = None
        self.msk_tasks = plan_msk_tasks(study, out_dir, timeout_s=limits[0])
        per_cycle: dict[str, int] = {}
        for task in self.msk_tasks:
            if task.settings.get("cycle_index") is not None:
                per_cycle[task.subject] = per_cycle.get(task.subject, 0) + 1
        self._progress = StudyProgress(progress, expected_tribo_tasks(study, per_cycle)[0])
        self._tribo_timeout_s = limits[1]
        # implant geometry once per side (measuring STLs takes a second)
        self._chains: dict = {}
        for subject in study.config.subjects:
            if subject.side not in self._chains:
                self._chains[subject.side] = study.chain(subject.side)
        self._sources = plan_sources(study, self.msk_tasks)
        self.records: dict[str, dict] = {}  # finished stage-1 task id → its record
        self._failed_msk: set[str] = set()
        self._submitted_tribo: set[str] = set()
        self.tribo_tasks: list[TriboTask] = []  # every tribo task planned so far

    # ---------------------------------------------------------------- executor

    def _submit(self, fn, task, priority: int) -> None:
        # Started on first use: a rerun with every task finished starts no cluster.
        if self._executor is None:
            self._executor = make_executor(self._scheduler, self._n_workers)
            self.log(f"scheduler {self._scheduler}: {self._executor.workers} worker(s)")
        _clear_failure(self.out_dir, task.task_id)
        self._executor.submit(fn, task, priority=priority)


    def _msk_done(self) -> int:
        return self._progress.done["msk"] + 1  # this one is counted after the release

    def _completed(self):
        return self._executor.completed() if self._executor is not None else ()

    def close(self) -> None:
        if self._executor is not None:
            self._executor.close()

    # ---------------------------------------------------------------- stage 1

    def _msk_todo(self) -> list[MskTask]:
        todo = []
        for task in self.msk_tasks:
            state, record = msk_record_state(task)
            if state == HIT:
                self.records[task.task_id] = record
                self.run.skipped["msk"] += 1
                continue
            self.run.stale["msk"] += state == STALE
            todo.append(task)
        return todo

    def _submit_msk(self) -> None:
        todo = self._msk_todo()
        self.log(
            f"{len(self.msk_tasks)} stage-1 task(s), {self.run.skipped['msk']} already "
            f"finished; results in {self.out_dir}"
        )
        self._progress.planned("msk", len(todo))
        if not todo:
            self._progress.stage1_planning_done()
        for task in todo:
            # after the tribo tasks released meanwhile (priority 20): a tribo task is short
            # and its results are what the user waits for
            self._submit(execute_msk_task, task, priority=10)

    # ---------------------------------------------------------------- stages 2 and 3

    def _released_cycles(self, name: str) -> list[tuple[str, str]]:
        """A subject's cycle sources up to the first stage-1 task not finished yet."""
        flat: list[tuple[str, str]] = []
        for kind, item in self._sources[name]:
            if kind != "msk":
                flat.append((kind, item))
            elif item.task_id in self._failed_msk:
                continue
            elif item.task_id not in self.records:
                break
            else:
                flat += [("knee_reaction", f) for f in self.records[item.task_id]["cycle_files"]]
        max_cycles = self._subject(name).max_cycles
        return flat[:max_cycles] if max_cycles is not None else flat

    def _subject(self, name: str):
        return next(s for s in self.study.config.subjects if s.name == name)

    def _release_tribo(self, name: str) -> None:
        """Submit the tribo tasks of a subject's released cycles not seen yet."""
        chain = self._chains[self._subject(name).side]
        planned = tribo_tasks_for(
            self.study,
            self.out_dir,
            name,
            self._released_cycles(name),
            chain,
            timeout_s=self._tribo_timeout_s,
        )
        todo = []
        skipped_before = sum(task.task_id in self._submitted_tribo for task in planned)
        for task in planned:
            if task.task_id in self._submitted_tribo:
                continue
            self._submitted_tribo.add(task.task_id)
            self.tribo_tasks.append(task)
            state = tribo_result_state(task)
            if state == HIT:
                self.run.skipped["tribo"] += 1
            else:
                self.run.stale["tribo"] += state == STALE
                todo.append(task)
        self._progress.planned("tribo", len(todo), len(planned) - len(todo) - skipped_before)
        for task in todo:
            self._submit(execute_tribo_task, task, priority=20)

    # ---------------------------------------------------------------- outcomes

    def _finished(self, task, future) -> None:
        error = future.exception()
        kind = "msk" if isinstance(task, MskTask) else "tribo"
        if error is not None:
            self.run.failures.append(_record_failure(self.out_dir, task, error, future))
            self.log(f"task failed: {task.task_id}: {type(error).__name__}: {error}")
            if kind == "msk":
                self._failed_msk.add(task.task_id)
        else:
            value = future.result()
            self.run.executed[kind] += 1
            self.run.task_seconds[kind] += float(value.get("wall_time_s", 0.0))
            if kind == "msk":
                self.records[task.task_id] = value
        if kind == "msk":
            self._release_tribo(task.subject)
            if self._msk_done() == self._progress.todo["msk"]:
                self._progress.stage1_planning_done()
        self._progress.finished(kind)

    def execute(self) -> StudyRun:
        """Submit what is left, wait for every task, record the outcomes."""
        try:
            self._submit_msk()
            for subject in self.study.config.subjects:
                self._release_tribo(subject.name)
            for task, future in self._completed():
                self._finished(task, future)
        finally:
            self._progress.close()
            self.close()
        return self.run

    def summary(self) -> str:
        run = self.run
        text = (
            f"tasks: ran {run.executed['msk']} stage-1 and {run.executed['tribo']} tribo, "
            f"skipped {run.skipped['msk']} + {run.skipped['tribo']} already finished, "
            f"{len(run.failures)} failed"
        )
        if run.stale["msk"] or run.stale["tribo"]:
            text += (
                f"; recomputed {run.stale['msk']} + {run.stale['tribo']} stale "
                "(written by another code version)"
            )
        return text


def run_study(
    study: Study,
    out_dir: str | Path,
    *,
    scheduler: str = "local",
    n_workers: int | None = None,
    progress: bool = True,
    log: Callable[[str], None] = _stderr,
    collect: bool = True,
    msk_timeout_s: float = MSK_TIMEOUT_S,
    tribo_timeout_s: float = TRIBO_TIMEOUT_S,
) -> StudyRun:
    """Run (or resume) a study and collect its results.

    Parameters
    ----------
    study : Study
    out_dir : path-like
        Results folder: ``study.nc``, ``figures/``, ``report.html``, ``tasks/`` (one file per
        finished task), ``msk/`` (stage-1 outputs and caches), ``failures.json``.
    scheduler : str
        ``"local"``, ``"synchronous"`` or the address of a Dask scheduler.
    n_workers : int, optional
        Workers of the local cluster (default: the number of cores, at most 8).
    progress : bool
        Show a progress bar across tasks (tqdm, on stderr).
    collect : bool
        Collect the dataset, figures and report at the end.
    msk_timeout_s, tribo_timeout_s : float
        Wall-time limit of each stage-1 task (its OpenSim child process is killed) and of
        each tribo task [s]; a task over it is recorded as failed.
    """
    out_dir = Path(out_dir).resolve()
    (out_dir / "tasks").mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    with results_folder_lock(out_dir):
        removed = remove_leftover_temporaries(out_dir)
        if removed:
            log(
                f"[kneetribo run] removed {removed} unfinished temporary entr(y/ies) of an "
                "interrupted run"
            )
        runner = _StudyRunner(
            study,
            out_dir,
            scheduler,
            n_workers,
            log,
            progress,
            (msk_timeout_s, tribo_timeout_s),
        )
        run = runner.execute()
    run.wall_time_s["tasks"] = time.perf_counter() - start
    log(runner.summary())
    atomic_write_text(out_dir / "failures.json", json.dumps(run.failures, indent=1))
    if collect:
        from kneetribo.study.results import collect_study

        t = time.perf_counter()
        collect_study(study, out_dir, runner.tribo_tasks, run, log=log)
        run.wall_time_s["collect"] = time.perf_counter() - t
    run.wall_time_s["total"] = time.perf_counter() - start
    return run


def _failure_path(out_dir: Path, task_id: str) -> Path:
    return out_dir / "tasks" / f"{task_id}.failed.json"


def _clear_failure(out_dir: Path, task_id: str) -> None:
    _failure_path(out_dir, task_id).unlink(missing_ok=True)


def _record_failure(out_dir: Path, task, error: BaseException, future) -> dict:
    tb = getattr(future, "traceback", None)
    try:
        text = "".join(traceback.format_tb(tb() if callable(tb) else error.__traceback__))
    except Exception:  # a remote traceback may not format; the message is what matters
        text = ""
    record = {
        "task_id": task.task_id,
        "inputs": task.describe(),
        "error": f"{type(error).__name__}: {error}",
        "traceback": text,
    }
    atomic_write_text(_failure_path(out_dir, task.task_id), json.dumps(record, indent=1))
    return record
