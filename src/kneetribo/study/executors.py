"""Where a study's tasks run: inline in this process, or on a Dask cluster (local or remote).

An executor takes ``submit(fn, task, priority)`` and yields ``(task, future)`` pairs as tasks
finish (:meth:`completed`), keeping its own task of each future (no private Dask attributes).
"""

from __future__ import annotations

from collections.abc import Callable
from concurrent.futures import Future

from kneetribo.errors import InputError


class _InlineExecutor:
    """Runs each task in this process, one after the other (``--scheduler synchronous``).

    :meth:`completed` runs the tasks submitted (also those submitted meanwhile) and yields
    ``(task, future)`` as each finishes; so does the Dask executor.
    """

    workers = 1

    def __init__(self):
        self._queue: list[tuple[Callable, object]] = []

    def submit(self, fn, task, priority: int = 0) -> None:
        self._queue.append((fn, task))

    def completed(self):
        while self._queue:
            fn, task = self._queue.pop(0)
            future: Future = Future()
            try:
                future.set_result(fn(task))
            except Exception as exc:  # recorded, reported, and the study goes on
                future.set_exception(exc)
            yield task, future

    def close(self) -> None:
        pass


class _DaskExecutor:
    """Tasks on a Dask cluster (a new LocalCluster, or an existing one by address)."""

    def __init__(self, scheduler: str, n_workers: int | None):
        try:
            from distributed import Client, LocalCluster, as_completed
        except ImportError as exc:
            raise InputError(
                "distributed studies need Dask: pip install 'kneetribo[study]'"
            ) from exc
        self._as_completed = as_completed
        self._cluster = None
        if scheduler == "local":
            import os

            n = n_workers or max(1, min(os.cpu_count() or 1, 8))
            import dask

            # Dask's nannies set MALLOC_TRIM_THRESHOLD_=65536 for their workers, which also
            # switches off glibc's adaptive mmap threshold: every array above 128 kB (the
            # solver's Jacobians) is then mapped and unmapped anew, and a tribo task took
            # 1.24 s instead of 1.06 s (measured). Keep only the one-thread BLAS settings.
            environ = {
                k: v
                for k, v in dask.config.get("distributed.nanny.pre-spawn-environ", {}).items()
                if k != "MALLOC_TRIM_THRESHOLD_"
            }
            # set before a worker imports NumPy (the only time OpenBLAS reads it)
            environ.update(OMP_NUM_THREADS=1, MKL_NUM_THREADS=1, OPENBLAS_NUM_THREADS=1)
            # One thread per worker process: the solvers are single-threaded NumPy and
            # OpenSim is not thread-safe; processes give real parallelism.
            # Dask's statistical profiler samples each worker's stack every 10 ms; nobody reads
            # it here (no dashboard) and it cost 2-6 % of the workers' CPU: 48 tribo tasks on
            # 2 workers 47.9 / 48.9 s with it, 47.1 / 46.0 s without (alternating runs).
            with dask.config.set(
                {
                    "distributed.nanny.pre-spawn-environ": environ,
                    "distributed.worker.profile.enabled": False,
                }
            ):
                self._cluster = LocalCluster(
                    n_workers=n,
                    threads_per_worker=1,
                    processes=True,
                    dashboard_address=None,
                    silence_logs=40,
                )
            self.client = Client(self._cluster)
        else:
            try:
                self.client = Client(scheduler, timeout="20s")
            except OSError as exc:
                raise InputError(f"cannot reach the Dask scheduler {scheduler}: {exc}") from None
        self.workers = max(1, len(self.client.scheduler_info().get("workers", {})))
        self._pending = self._as_completed([])
        self._tasks: dict[str, object] = {}  # Dask key (the task id) → task

    def submit(self, fn, task, priority: int = 0):
        future = self.client.submit(fn, task, key=task.task_id, pure=False, priority=priority)
        self._tasks[future.key] = task
        self._pending.add(future)
        return future

    def completed(self):
        for future in self._pending:
            yield self._tasks.pop(future.key), future

    def close(self):
        self.client.close()
        if self._cluster is not None:
            self._cluster.close()


def make_executor(scheduler: str = "local", n_workers: int | None = None):
    """``"local"`` (Dask LocalCluster), ``"synchronous"`` (inline) or ``"tcp://HOST:PORT"``."""
    if scheduler == "synchronous":
        return _InlineExecutor()
    if scheduler == "local" or "://" in scheduler:
        return _DaskExecutor(scheduler, n_workers)
    raise InputError(
        f"unknown scheduler {scheduler!r}: use 'local', 'synchronous' or 'tcp://HOST:PORT'"
    )


# ------------------------------------------------------------------------------------------
# the run
