"""The tasks of a study and the functions that execute them (on a Dask worker or inline).

Two kinds of task:

- :class:`MskTask` — one trial's stage 1 (OpenSim) in a child process, writing ``kneetribo
  msk``'s per-cycle files under ``<out>/msk/<subject>/<trial>/`` and a completion record;
- :class:`TriboTask` — one (subject, cycle, compartment): stage 2 from the cycle's knee
  reaction (or the cycle's bring-your-own-loads CSV) and stage 3, writing one NetCDF file of
  the compartment's results on the gait-cycle axis.

Every result file is an entry of :mod:`kneetribo.cache`: written atomically (temporary file
+ rename) by the task itself as it finishes, named by a hash of its inputs (file contents)
and settings, and carrying its key with the code version that computed it (the package
version and a hash of the sources of :data:`MSK_TASK_MODULES` or :data:`TRIBO_TASK_MODULES`).
A rerun skips a task whose entry matches (:func:`msk_record_state`,
:func:`tribo_result_state`), recomputes one written by other code, and makes a new entry
for a changed input or setting. Each task has a wall-time limit (:data:`MSK_TIMEOUT_S`,
:data:`TRIBO_TIMEOUT_S`); a task over it fails with :class:`TaskTimeout`. The functions
take and return plain picklable objects, so they run unchanged on a remote Dask worker that
sees the same file system.

BLAS threads: the study runs one single-threaded task per worker process. The stage-1 child
gets ``OPENBLAS_NUM_THREADS=1`` in its environment (it must be set before NumPy loads; the
Dask ``LocalCluster`` of :mod:`kneetribo.study.runner` sets it for its workers the same way).
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from kneetribo import __version__
from kneetribo.cache import (
    HIT,
    MISSING,
    MSK_MODULES,
    TRIBO_MODULES,
    CacheKey,
    lookup_json,
    write_json,
)
from kneetribo.io.atomic import atomic_write_text

#: Points of the gait-cycle axis of the study results (0, 1, …, 100 %).
PERCENT = np.linspace(0.0, 100.0, 101)

#: Code of a stage-1 task (its key's code version): stage 1 and this module.
MSK_TASK_MODULES = MSK_MODULES + ("kneetribo.study.tasks",)
#: Code of a tribo task: stages 2 and 3 and this module.
TRIBO_TASK_MODULES = TRIBO_MODULES + ("kneetribo.study.tasks",)

#: Wall-time limit of a stage-1 task's child process [s]. A one-cycle task of the example
#: study takes about a minute (README benchmark: 10 tasks, 596 s summed), a whole trial
#: without ``max_cycles`` a few times that; an hour means the child hangs. On timeout the
#: child and its process group are killed and the task fails (``run_study(msk_timeout_s=…)``).
MSK_TIMEOUT_S = 3600.0
#: Wall-time limit of a tribo task [s]; a task takes about a second at the study defaults
#: (README benchmark). Checked after every accepted time step of the solver.
TRIBO_TIMEOUT_S = 900.0


class _KeyedTask:
    """A task whose ``cache`` field is its :meth:`kneetribo.cache.CacheKey.record`."""

    @property
    def key(self) -> CacheKey:
        return CacheKey.from_record(self.cache)


@dataclass(frozen=True)
class MskTask(_KeyedTask):
    """Stage 1 of one trial.

    Attributes
    ----------
    task_id : str
        Unique and stable: subject, trial and a hash of the inputs and settings.
    subject, trial : str
    record_path : str
        Completion record (JSON) written when the task finished.
    out_dir : str
        Output folder of :func:`kneetribo.msk.pipeline.run_msk`.
    options : dict
        Keywords of :func:`kneetribo.msk.inputs.inputs_from_options` (paths as str, ``mass_kg``, …).
    settings : dict
        :class:`~kneetribo.msk.pipeline.MskSettings` fields.
    cache : dict
        The task's :meth:`kneetribo.cache.CacheKey.record` (stored in the record).
    timeout_s : float
        Wall-time limit of the child process [s].
    """

    task_id: str
    subject: str
    trial: str
    record_path: str
    out_dir: str
    options: dict
    settings: dict
    cache: dict
    timeout_s: float = MSK_TIMEOUT_S

    def describe(self) -> dict:
        return {"kind": "msk", "subject": self.subject, "trial": self.trial, **self.options}


@dataclass(frozen=True)
class TriboTask(_KeyedTask):
    """Stages 2 and 3 of one compartment of one gait cycle.

    Attributes
    ----------
    source_kind : {"knee_reaction", "compartment_loads"}
    source_path : str
        The cycle's stage-1 NetCDF file or bring-your-own-loads CSV.
    chain : kneetribo.chain.KneeTriboChain
        Picklable frozen dataclass with every parameter of stages 2 and 3.
    result_path : str
    cache : dict
        The task's :meth:`kneetribo.cache.CacheKey.record` (stored in the result file).
    timeout_s : float
        Wall-time limit [s].
    """

    task_id: str
    subject: str
    cycle: int
    compartment: str
    source_kind: str
    source_path: str
    body_mass_kg: float
    chain: Any
    result_path: str
    cache: dict
    timeout_s: float = TRIBO_TIMEOUT_S

    def describe(self) -> dict:
        return {
            "kind": "tribo",
            "subject": self.subject,
            "cycle": self.cycle,
            "compartment": self.compartment,
            "source": self.source_path,
        }


class TaskError(RuntimeError):
    """A task's child process failed; the message is its last error line."""


class TaskTimeout(TaskError):
    """A task ran over its wall-time limit (its child process, if any, was killed)."""


# ------------------------------------------------------------------------------------------
# stage 1


def msk_record_state(task: MskTask) -> tuple[str, dict | None]:
    """``(state, record)`` of a stage-1 task's completion record (``"hit"``: reuse it)."""
    return lookup_json(task.record_path, task.key)


def execute_msk_task(task: MskTask) -> dict:
    """Run one trial's stage 1 in a child process and return its completion record.

    OpenSim's tools hold Python's GIL for minutes; inside a Dask worker that would stop the
    worker's heartbeats, the scheduler would declare it dead and start the task again
    elsewhere. A child process keeps the worker responsive (its thread only waits), and
    confines OpenSim's console output and any crash of its C++ code to the task. The child
    runs in its own process group, killed as a whole after ``task.timeout_s``.
    """
    state, record = msk_record_state(task)
    if state == HIT:  # run again by Dask after a lost worker: the record is the result
        return record
    folder = Path(task.out_dir)
    folder.mkdir(parents=True, exist_ok=True)
    spec = folder / "task.json"
    atomic_write_text(spec, json.dumps(asdict(task), indent=1))
    run_child(
        _child_argv(spec),
        timeout_s=task.timeout_s,
        console=folder / "console.log",
        env={**os.environ, "OPENBLAS_NUM_THREADS": os.environ.get("OPENBLAS_NUM_THREADS", "1")},
    )
    state, record = msk_record_state(task)
    if record is None:
        raise TaskError(f"the stage-1 child finished without a valid record ({state})")
    return record


def _child_argv(spec: Path) -> list[str]:
    """The command of a stage-1 child process."""
    return [sys.executable, "-m", "kneetribo.study.tasks", "msk", str(spec)]


def run_child(argv: list[str], *, timeout_s: float, console: Path, env: dict | None = None):
    """Run a child process (stdout appended to ``console``); raise if it fails or hangs.

    Raises
    ------
    TaskTimeout
        It ran over ``timeout_s``: its whole process group was killed.
    TaskError
        It exited non-zero; the message is its ``kneetribo-task-error:`` line (or the end
        of its stderr) and its exit code.
    """
    with open(console, "ab") as log:
        child = subprocess.Popen(
            argv,
            stdout=log,
            stderr=subprocess.PIPE,
            env=env,
            start_new_session=True,
            preexec_fn=_die_with_parent,
        )
        try:
            _, stderr = child.communicate(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            _kill_group(child)
            raise TaskTimeout(
                f"timed out after {timeout_s:g} s: the child process (pid {child.pid}) and its "
                f"process group were killed (log {console})"
            ) from None
        except BaseException:  # e.g. the worker is shut down: leave no orphan behind
            _kill_group(child)
            raise
    if child.returncode != 0:
        lines = [x for x in stderr.decode(errors="replace").splitlines() if x.strip()]
        error = next((x for x in reversed(lines) if x.startswith("kneetribo-task-error:")), None)
        message = error.split(":", 1)[1].strip() if error else "\n".join(lines[-15:])
        raise TaskError(f"{message} (exit code {child.returncode}; log {console})")


def _die_with_parent() -> None:
    """In the child, before exec: get SIGKILL when the process that started it dies.

    The child runs in its own session (so that a timeout kills its whole group), which also
    shields it from a kill of the study's process group; Linux's parent-death signal
    (``prctl(PR_SET_PDEATHSIG)``) makes it die with its worker instead of living on under
    PID 1 and racing a rerun. Elsewhere nothing is done (the lock on the results folder
    still keeps two runs apart).
    """
    if not sys.platform.startswith("linux"):
        return
    import ctypes

    libc = ctypes.CDLL(None, use_errno=True)
    libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)


#: linux/prctl.h
_PR_SET_PDEATHSIG = 1


def _kill_group(child: subprocess.Popen) -> None:
    try:
        os.killpg(child.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass
    try:
        child.communicate(timeout=10)
    except subprocess.TimeoutExpired:  # a pipe held open by an escaped grandchild
        child.kill()
        child.wait()


def _run_msk_here(task: MskTask) -> dict:
    """Stage 1 of one task in this process; writes the completion record."""
    from kneetribo.msk.pipeline import MskSettings, inputs_from_options, run_msk

    task.key.check_code()
    settings = MskSettings(**task.settings)
    start = time.perf_counter()
    Path(task.out_dir).mkdir(parents=True, exist_ok=True)
    # (stdout, where OpenSim prints, is the task's console.log: see execute_msk_task)
    options = dict(task.options)
    own_model = options.pop("own_model", None)
    trial, ground = inputs_from_options(**options)
    if own_model is not None:
        from kneetribo.msk.subject_pipeline import run_subject_model_msk

        # the model copies and their passive sweep are the same for every trial: one entry
        # beside the tasks' folders
        own = run_subject_model_msk(trial, ground, model=own_model, out_dir=task.out_dir,
                                    settings=settings,
                                    models_cache_dir=Path(task.out_dir).parent / "models",
                                    progress=lambda message: None)
        return write_msk_record(
            task, cycle_files=own.cycle_files, wall_time_s=time.perf_counter() - start,
            step_seconds=own.step_seconds, so_failed_frames=0,
            peak_force_bw_first_half=[p["first"]["bw"] if p["first"] else None
                                      for p in own.peaks],
            peak_force_bw_second_half=[p["second"]["bw"] if p["second"] else None
                                       for p in own.peaks],
            knee_model="subject-model", recruitment=own.recruitment,
            frames_converged=[f["converged"] for f in own.frames])
    result = run_msk(
        trial, ground, out_dir=task.out_dir, settings=settings, progress=lambda message: None
    )
    return write_msk_record(
        task,
        cycle_files=[str(p) for p in result.cycle_files()],
        wall_time_s=time.perf_counter() - start,
        step_seconds=result.step_seconds,
        so_failed_frames=len(result.so_failed_times_s),
        peak_force_bw_first_half=result.peak_force_bw_first_half,
        peak_force_bw_second_half=result.peak_force_bw_second_half,
    )


def write_msk_record(task: MskTask, *, cycle_files: list[str], wall_time_s: float, **summary):
    """Write a stage-1 task's completion record (a cache entry); returns it."""
    record = {
        "task_id": task.task_id,
        "subject": task.subject,
        "trial": task.trial,
        "cycle_files": list(cycle_files),
        "wall_time_s": wall_time_s,
        **summary,
        "kneetribo_version": __version__,
    }
    return write_json(task.record_path, task.key, record)


# ------------------------------------------------------------------------------------------
# stages 2 and 3


def tribo_result_state(task: TriboTask) -> str:
    """``"hit"`` (its result file matches), ``"missing"`` or ``"stale"``."""
    return _stored_result(task)[0]


def _stored_result(task: TriboTask) -> tuple[str, dict]:
    """:func:`tribo_result_state` and the result file's attributes (``{}`` if unreadable)."""
    from kneetribo.io.results import read_netcdf_attributes

    path = Path(task.result_path)
    if not path.is_file():
        return MISSING, {}
    try:
        attributes = read_netcdf_attributes(path)
        stored = json.loads(attributes["cache_json"])
    except (OSError, ValueError, KeyError):  # unreadable, or written before keys: stale
        attributes, stored = {}, {}
    return task.key.state(stored), attributes


def deadline_check(timeout_s: float, start: float):
    """A solver progress callback that raises :class:`TaskTimeout` ``timeout_s`` after
    ``start`` (a :func:`time.perf_counter` value)."""

    def check(fraction: float) -> None:
        elapsed = time.perf_counter() - start
        if elapsed > timeout_s:
            raise TaskTimeout(
                f"timed out: {elapsed:.0f} s > {timeout_s:g} s ({fraction:.0%} of the cycle solved)"
            )

    return check


def execute_tribo_task(task: TriboTask) -> dict:
    """Run stages 2 and 3 of one compartment and write its result file.

    Returns ``{"result_path": …, "wall_time_s": …}``.

    Raises
    ------
    TaskTimeout
        Over ``task.timeout_s`` (checked after each accepted time step).
    kneetribo.cache.CacheError
        This process runs other code than the task's key was made for.
    """
    import xarray as xr

    from kneetribo.chain import cycle_percent_summary
    from kneetribo.io.cycle_files import read_loads_csv, read_stage1_cycle
    from kneetribo.io.results import run_attributes, write_netcdf_atomic

    task.key.check_code()
    state, stored = _stored_result(task)
    if state == HIT:
        # Dask runs a finished task again when the worker holding its result is lost: the
        # result file is the result, so it is returned, not recomputed (or rewritten)
        return {"result_path": task.result_path, "wall_time_s": 0.0, "reused": True,
                "stored_wall_time_s": float(stored.get("wall_time_s", 0.0))}  # fmt: skip
    start = time.perf_counter()
    chain = task.chain
    if task.source_kind == "knee_reaction":
        inputs = chain.compartment_inputs(read_stage1_cycle(task.source_path))
    else:
        inputs = read_loads_csv(
            task.source_path, body_mass_kg=task.body_mass_kg, minimum_load_N=chain.minimum_load_N
        )
    result = chain.run_compartment(
        inputs, task.compartment, progress=deadline_check(task.timeout_s, start)
    )
    cycle = inputs.compartment(task.compartment)
    summary = cycle_percent_summary(result, cycle, PERCENT)
    t0, t1 = float(inputs.time_s[0]), float(inputs.time_s[-1])
    t = t0 + (t1 - t0) * PERCENT / 100.0
    summary["knee_force_total_N"] = np.interp(t, inputs.time_s, inputs.knee_force_total_N)
    sol = result.solution
    variables = {name: ("percent", values) for name, values in summary.items()}
    coords = {"percent": ("percent", PERCENT, {"units": "%"})}
    wear_attrs = {}
    if chain.wear is not None:  # stage 4: needs p_a(x, t), which only this task holds
        wear = chain.run_wear(inputs, task.compartment, result)
        coords["insert_ap_m"] = ("insert_ap", wear.insert_ap_m, {"units": "m"})
        variables["wear_depth_per_cycle_m"] = ("insert_ap", wear.wear_depth_per_cycle_m)
        wear_attrs = {
            "wear_volume_per_cycle_m3": wear.wear_volume_per_cycle_m3,
            "wear_volume_rate_mm3_per_Mc": wear.wear_volume_rate_mm3_per_Mc,
            "wear_map_volume_fraction": wear.map_volume_fraction,
            "wear_factor_m3_per_N_m": wear.wear_factor_m3_per_N_m,
            "cross_shear_ratio": wear.cross_shear_ratio,
            "cross_shear_note": wear.cross_shear_note,
        }
    dataset = xr.Dataset(
        variables,
        coords=coords,
        attrs={
            "task_id": task.task_id,
            "subject": task.subject,
            "cycle": task.cycle,
            "compartment": task.compartment,
            "source": task.source_path,
            "cycle_duration_s": t1 - t0,
            **run_attributes(result),
            "lift_off_fraction": inputs.lift_off_fraction.get(task.compartment, 0.0),
            "knee_split": inputs.knee_split,
            "time_steps": len(sol.time_s),
            # the grid the run used: "auto" resolved, the nodes after a refinement on a stall
            "solver_grid": sol.settings.grid,
            "solver_nodes": sol.settings.nodes,
            "solver_kernels": sol.settings.kernels,  # "auto" resolved: numba or numpy
            "wall_time_s": time.perf_counter() - start,
            "chain": json.dumps(_chain_description(chain), sort_keys=True, default=str),
            "cache_json": json.dumps(task.cache, sort_keys=True),
            **wear_attrs,
        },
    )
    write_netcdf_atomic(dataset, Path(task.result_path))
    return {"result_path": task.result_path, "wall_time_s": dataset.attrs["wall_time_s"]}


def _chain_description(chain) -> dict:
    """JSON-ready description of a chain (provenance), asperity set included."""
    return asdict(chain)


def _main(argv: list[str]) -> int:
    """``python -m kneetribo.study.tasks msk TASK.json`` (the child of :func:`execute_msk_task`)."""
    kind, path = argv
    if kind != "msk":
        raise SystemExit(f"unknown task kind {kind!r}")
    task = MskTask(**json.loads(Path(path).read_text()))
    try:
        _run_msk_here(task)
    except Exception as exc:  # reported to the parent on one marked line
        import traceback

        traceback.print_exc()
        message = f"{type(exc).__name__}: {exc}".replace("\n", " | ")
        print(f"kneetribo-task-error: {message}", file=sys.stderr, flush=True)
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(_main(sys.argv[1:]))
