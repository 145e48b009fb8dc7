"""The study's progress bar: a total known from the start, per-stage counts, a ticking clock."""

from __future__ import annotations

import io
import time

from kneetribo.study import progress as progress_module
from kneetribo.study.config import example_study_path, load_study
from kneetribo.study.progress import StudyProgress, expected_tribo_tasks

from .byo import write_cycles, write_study


def test_expected_tribo_tasks_from_the_study_file(tmp_path, shared_data):
    path = write_study(tmp_path, {"A": (70.0, write_cycles(tmp_path, [2200, 2100, 2000]))})
    assert expected_tribo_tasks(load_study(path)) == (6, True)
    # the example: DM with max_cycles = 3; the other two subjects' cycles are found by stage 1
    total, exact = expected_tribo_tasks(load_study(example_study_path()))
    assert total >= 2 * 3 + 2 + 2 and not exact


def test_total_is_an_estimate_while_planning_then_exact():
    bar = StudyProgress(enabled=False, expected_tribo=20)
    bar.planned("msk", 2)
    assert bar.total() == 2 + 20  # before any cycle is known
    bar.finished("msk")
    bar.planned("tribo", 4, n_skipped=2)
    assert bar.total() == 2 + 18  # 2 of the 20 expected were already finished
    bar.finished("msk")
    bar.planned("tribo", 6)
    bar.stage1_planning_done()
    assert bar.total() == 2 + 10  # now exact: only what was planned
    assert bar.counts() == "stage 1 2/2, tribo 0/10"
    for _ in range(10):
        bar.finished("tribo")
    assert bar.counts() == "stage 1 2/2, tribo 10/10"
    bar.close()


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_elapsed_time_ticks_without_finished_tasks(monkeypatch):
    monkeypatch.setattr(progress_module, "TICK_S", 0.05)
    stream = _Terminal()
    monkeypatch.setattr(progress_module.sys, "stderr", stream)
    bar = StudyProgress(enabled=True, expected_tribo=4)
    bar.planned("msk", 1)
    time.sleep(1.3)  # nothing finishes; the clock must move
    bar.close()
    text = stream.getvalue()
    assert "[00:00]" in text and "[00:01]" in text
    assert "(planning the rest)" in text


def test_off_a_terminal_the_bar_draws_at_most_once_per_interval_and_at_the_end(monkeypatch):
    """A cluster job's log: not a line per second or per task, but one per interval."""
    monkeypatch.setattr(progress_module, "TICK_S", 0.01)
    monkeypatch.setattr(progress_module, "FILE_INTERVAL_S", 0.5)
    stream = io.StringIO()
    monkeypatch.setattr(progress_module.sys, "stderr", stream)
    bar = StudyProgress(enabled=True, expected_tribo=0)
    bar.planned("msk", 200)
    start = time.monotonic()
    for _ in range(130):  # a task every 10 ms for 1.3 s
        bar.finished("msk")
        time.sleep(0.01)
    elapsed = time.monotonic() - start
    bar.close()
    draws = [line for line in stream.getvalue().replace("\r", "\n").split("\n") if "tasks" in line]
    assert 2 <= len(draws) <= elapsed / 0.5 + 3, draws
    assert "130/200" in draws[-1]
