"""A study on a real Dask cluster (a scheduler and two workers on 127.0.0.1) that loses a
worker mid-run: the study completes, every task result is there, and no finished task is
computed again.

The scheduler and the workers are separate processes started with Dask's own command line, as
a user starts them on a cluster (docs/results.md, "On a cluster"); the test stops what
it started.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytest.importorskip("distributed")
xr = pytest.importorskip("xarray")

pytestmark = pytest.mark.slow

_BIN = Path(sys.executable).parent
_N_CYCLES = 6
_N_TASKS = 2 * _N_CYCLES  # one tribo task per cycle and compartment
_TIMEOUT_S = 600


def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def _start(args: list[str], log: Path) -> subprocess.Popen:
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "DASK_DISTRIBUTED__WORKER__DAEMON": "False"}
    handle = log.open("w")
    # own session: a worker's nanny and worker processes die together with killpg
    return subprocess.Popen(
        args, env=env, stdout=handle, stderr=subprocess.STDOUT, start_new_session=True
    )


def _stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        try:
            os.killpg(proc.pid, signal.SIGTERM)
            proc.wait(timeout=20)
        except (ProcessLookupError, subprocess.TimeoutExpired):
            try:
                os.killpg(proc.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            proc.wait()


def test_study_survives_the_loss_of_a_worker(tmp_path, byo):
    from distributed import Client

    peaks = [2200 - 50 * k for k in range(_N_CYCLES)]
    study = byo.write_study(tmp_path, {"A": (70.0, byo.write_cycles(tmp_path, peaks))})
    out = tmp_path / "out"
    address = f"tcp://127.0.0.1:{_free_port()}"
    started: list[subprocess.Popen] = []
    try:
        started.append(
            _start(
                [
                    str(_BIN / "dask"),
                    "scheduler",
                    "--host",
                    "127.0.0.1",
                    "--port",
                    address.rsplit(":", 1)[1],
                    "--no-dashboard",
                ],
                tmp_path / "scheduler.log",
            )
        )
        workers = [
            _start(
                [
                    str(_BIN / "dask"),
                    "worker",
                    address,
                    "--nthreads",
                    "1",
                    "--nworkers",
                    "1",
                    "--no-dashboard",
                    "--name",
                    f"w{k}",
                ],
                tmp_path / f"worker{k}.log",
            )
            for k in (1, 2)
        ]
        started += workers
        with Client(address, timeout="60s") as client:
            client.wait_for_workers(2, timeout=120)

        run = _start(
            [
                str(_BIN / "kneetribo"),
                "run",
                str(study),
                "--out",
                str(out),
                "--scheduler",
                address,
                "--no-progress",
            ],
            tmp_path / "run.log",
        )
        started.append(run)
        first_seen: dict[str, int] = {}
        killed = False
        done_at_kill = _N_TASKS
        deadline = time.monotonic() + _TIMEOUT_S
        while run.poll() is None and time.monotonic() < deadline:
            for f in (out / "tasks").glob("tribo--*.nc"):
                first_seen.setdefault(f.name, f.stat().st_mtime_ns)
            if not killed and len(first_seen) >= 2:
                os.killpg(workers[0].pid, signal.SIGKILL)  # nanny and worker, no goodbye
                workers[0].wait()
                killed = True
                done_at_kill = len(first_seen)
            time.sleep(0.05)
        log = (tmp_path / "run.log").read_text()
        assert run.poll() == 0, f"kneetribo run did not finish cleanly:\n{log[-3000:]}"
        assert killed and done_at_kill < _N_TASKS, "the worker was not lost mid-run"
        # the scheduler saw the worker go
        assert "Remove worker" in (tmp_path / "scheduler.log").read_text()

        results = sorted((out / "tasks").glob("tribo--*.nc"))
        assert len(results) == _N_TASKS
        # a finished task is never computed again: its file is the one first seen
        for f in results:
            if f.name in first_seen:
                assert f.stat().st_mtime_ns == first_seen[f.name], f"{f.name} was rewritten"
        assert not list((out / "tasks").glob("*.failed.json"))
        ds = xr.open_dataset(out / "study.nc")
        assert int(ds["tribo_completed"].sum()) == _N_TASKS
        ds.close()
    finally:
        for proc in reversed(started):
            _stop(proc)
