"""The local Dask cluster's workers: one BLAS thread, no glibc trim setting, no profiler."""

from __future__ import annotations

import pytest

pytest.importorskip("distributed")


def test_local_workers_run_without_the_profiler_and_with_one_blas_thread():
    from kneetribo.study.executors import make_executor

    def _worker_settings() -> dict:  # nested: pickled by value (the tests are no package)
        import os

        import dask
        from distributed import get_worker

        worker = get_worker()
        return {
            "profiled": "profile" in worker.periodic_callbacks,
            "profile_config": dask.config.get("distributed.worker.profile.enabled"),
            "openblas_threads": os.environ.get("OPENBLAS_NUM_THREADS"),
            "malloc_trim": os.environ.get("MALLOC_TRIM_THRESHOLD_"),
        }

    executor = make_executor("local", 1)
    try:
        settings = executor.client.submit(_worker_settings, pure=False).result(timeout=120)
    finally:
        executor.close()
    assert settings == {
        "profiled": False,
        "profile_config": False,
        "openblas_threads": "1",
        "malloc_trim": None,
    }
