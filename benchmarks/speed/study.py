"""Benchmark of the example study: wall time per stage on 1 and 2 workers, and peak memory.

Run from the project root (after ``pip install -e ".[all]"``, ``KNEETRIBO_DATA`` set)::

    python benchmarks/speed/study.py                 # both parts
    python benchmarks/speed/study.py --part tribo    # the 48-run tribo part only
    python benchmarks/speed/study.py --json

Part ``tribo``: 48 tribo-contact tasks (3 subjects × 8 cycles × 2 compartments, the
paper's study size), built from the example study's stage-1 cycle files — DM's 8 treadmill
cycles, and subject01's and knee-healthy's single cycles each repeated 8 times — run
through :func:`kneetribo.study.runner.run_study` on a Dask LocalCluster with 1 and then 2
workers, each from an empty results folder (target ≤ 30 s on 2 workers).

Part ``study``: the whole example study (``kneetribo run`` with no argument) from an empty
results folder on 1 and 2 workers: stage-1 and tribo task time, collection (dataset, figures,
report), total wall time (target ≤ 10 min), and the peak resident memory of the process tree
(this process + Dask workers), sampled every 0.2 s with psutil.

Ratios (1 worker / 2 workers) are measured in the same process, one run after the other.
Stage-1 outputs of the ``tribo`` part are made once in ``benchmarks/.cache`` (not timed).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import tempfile
import threading
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/: the harness
import harness  # noqa: E402

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")


class PeakMemory:
    """Peak summed RSS of this process and its children while the block runs [bytes]."""

    def __init__(self, interval_s: float = 0.2):
        self.interval_s = interval_s
        self.peak_bytes = 0
        self._stop = threading.Event()

    def _sample(self):
        import psutil

        me = psutil.Process()
        while not self._stop.is_set():
            total = 0
            for proc in [me, *me.children(recursive=True)]:
                try:
                    total += proc.memory_info().rss
                except psutil.Error:
                    pass
            self.peak_bytes = max(self.peak_bytes, total)
            self._stop.wait(self.interval_s)

    def __enter__(self):
        self._thread = threading.Thread(target=self._sample, daemon=True)
        self._thread.start()
        return self

    def __exit__(self, *exc):
        self._stop.set()
        self._thread.join()


def _quiet(message: str) -> None:
    print(f"  {message}", file=sys.stderr)


def _run(study, out, workers):
    from kneetribo.study.runner import run_study

    with PeakMemory() as memory:
        start = time.perf_counter()
        run = run_study(
            study, out, scheduler="local", n_workers=workers, progress=False, log=_quiet
        )
        wall = time.perf_counter() - start
    if run.failures:
        raise SystemExit(f"{len(run.failures)} task(s) failed: {run.failures[0]['error']}")
    return {
        "workers": workers,
        "wall_s": wall,
        "tasks_s": run.wall_time_s.get("tasks"),
        "collect_s": run.wall_time_s.get("collect"),
        "msk_task_s_sum": run.task_seconds["msk"],
        "tribo_task_s_sum": run.task_seconds["tribo"],
        "executed": dict(run.executed),
        "peak_rss_MiB": memory.peak_bytes / 2**20,
    }


def tribo_part(cache: Path) -> dict:
    """48 tribo tasks from the example's stage-1 cycle files, on 1 and 2 workers."""
    from kneetribo.study.config import example_study_path, load_study
    from kneetribo.study.runner import run_study

    example = load_study(example_study_path())
    stage1 = cache / "example-stage1"
    print("stage 1 of the example study (cached after the first time) …", file=sys.stderr)
    run_study(
        example, stage1, scheduler="local", n_workers=2, progress=False, log=_quiet, collect=False
    )
    records = [json.loads(p.read_text()) for p in sorted((stage1 / "tasks").glob("msk--*.json"))]
    files = {}
    for record in records:
        files.setdefault(record["subject"], []).extend(record["cycle_files"])
    text = example.text.split("[[subjects]]")[0]
    for subject in ("DM", "subject01", "knee-healthy"):
        cycles = (files[subject] * 8)[:8]
        listed = ", ".join(json.dumps(c) for c in cycles)
        mass = next(s.mass_kg for s in example.config.subjects if s.name == subject)
        text += (
            f'\n[[subjects]]\nname = "{subject}"\nmass_kg = {mass}\n'
            f"[[subjects.trials]]\nknee_reaction = [{listed}]\n"
        )
    folder = Path(tempfile.mkdtemp(prefix="kneetribo-bench-"))
    path = folder / "tribo48.toml"
    path.write_text(text.replace('name = "example"', 'name = "tribo48"', 1))
    study = load_study(path)
    results = []
    for workers in (1, 2):
        out = folder / f"out{workers}"
        print(f"48 tribo tasks on {workers} worker(s) …", file=sys.stderr)
        results.append(_run(study, out, workers))
        assert results[-1]["executed"]["tribo"] == 48
    shutil.rmtree(folder, ignore_errors=True)
    return {"runs": results, "speedup_2_over_1": results[0]["tasks_s"] / results[1]["tasks_s"]}


def study_part(cache: Path) -> dict:
    """The whole example study from scratch on 1 and 2 workers.

    The 2-worker results are kept in ``benchmarks/.cache/example-study`` (the dataset,
    figures and report that docs/validation.md quotes).
    """
    from kneetribo.study.config import example_study_path, load_study

    study = load_study(example_study_path())
    results = []
    for workers in (2, 1):
        out = cache / ("example-study" if workers == 2 else "example-study-1worker")
        shutil.rmtree(out, ignore_errors=True)
        print(f"whole example study on {workers} worker(s) → {out} …", file=sys.stderr)
        results.append(_run(study, out, workers))
    shutil.rmtree(cache / "example-study-1worker", ignore_errors=True)
    two, one = results
    return {"runs": [one, two], "speedup_2_over_1": one["wall_s"] / two["wall_s"]}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--part", choices=["tribo", "study", "all"], default="all")
    harness.add_json_flag(parser)
    args = parser.parse_args()
    cache = harness.CACHE  # benchmarks/.cache, shared with ehl_step_cost.py
    cache.mkdir(exist_ok=True)
    out = {"cpu_count": os.cpu_count()}
    if args.part in ("tribo", "all"):
        out["tribo48"] = tribo_part(cache)
    if args.part in ("study", "all"):
        out["example_study"] = study_part(cache)
    if args.json:
        harness.print_json(out, indent=1)
        return
    harness.print_header()
    for name, part in out.items():
        if name == "cpu_count":
            continue
        print(f"{name}: speed-up 2 workers / 1 worker = {part['speedup_2_over_1']:.2f}×")
        for r in part["runs"]:
            print(
                f"  {r['workers']} worker(s): wall {r['wall_s']:.1f} s (tasks {r['tasks_s']:.1f} s,"
                f" collect {r['collect_s']:.1f} s); task time summed: stage 1 "
                f"{r['msk_task_s_sum']:.1f} s, tribo {r['tribo_task_s_sum']:.1f} s; "
                f"peak RSS {r['peak_rss_MiB']:.0f} MiB"
            )


if __name__ == "__main__":
    main()
