"""Progress of a study run: one bar across its tasks, counted per stage.

A study's tribo tasks are known only as its stage-1 tasks find the gait cycles, so the bar's
total starts as an estimate from the study file (the cycles it names, or ``max_cycles``) and
becomes exact when the last stage-1 task has finished; until then the counts say
"planning". On a terminal the bar ticks its elapsed time every second (a task takes
minutes); elsewhere (a cluster job's log) it draws at most once per 30 s. It shows no
remaining-time estimate: stage-1 and tribo tasks differ by two orders of magnitude in length,
so a rate-based estimate would be wrong most of the time.
"""

from __future__ import annotations

import sys
import threading
import time

#: Seconds between redraws of the elapsed time while no task finishes.
TICK_S = 1.0
#: Where the bar's output is no terminal (a cluster job's log), it draws at most once per this
#: interval [s], and once at the end.
FILE_INTERVAL_S = 30.0

_STAGES = ("msk", "tribo")
_LABELS = {"msk": "stage 1", "tribo": "tribo"}


def expected_tribo_tasks(
    study, per_cycle_tasks: dict[str, int] | None = None, n_compartments: int = 2
) -> tuple[int, bool]:
    """Tribo tasks the study implies, and whether the number is exact.

    Cycles come from ``compartment_loads`` / ``knee_reaction`` files (one each), or, for a
    subject's marker trials split per cycle (``max_cycles``), from its planned per-cycle
    stage-1 tasks (``per_cycle_tasks``: subject → count; ``max_cycles`` without it); a marker
    trial run whole counts one cycle and makes the estimate inexact (stage 1 finds them).
    """
    per_cycle_tasks = per_cycle_tasks or {}
    total, exact = 0, True
    for subject in study.config.subjects:
        cycles = 0
        for trial in subject.trials:
            if trial.kind == "markers":
                if subject.max_cycles is None:
                    exact = False
                    cycles += 1
                else:
                    cycles += per_cycle_tasks.get(subject.name, subject.max_cycles)
            else:
                cycles += len(getattr(trial, trial.kind))
        if subject.max_cycles is not None:
            cycles = min(cycles, subject.max_cycles)
        total += n_compartments * cycles
    return total, exact


class StudyProgress:
    """A tqdm bar over a study's tasks to do, with per-stage counts (disabled: silent).

    Parameters
    ----------
    enabled : bool
    expected_tribo : int
        Tribo tasks the study implies (:func:`expected_tribo_tasks`), finished ones included.
    """

    def __init__(self, enabled: bool, expected_tribo: int = 0):
        from tqdm import tqdm

        self.enabled = enabled
        self.todo = dict.fromkeys(_STAGES, 0)
        self.done = dict.fromkeys(_STAGES, 0)
        self.skipped_tribo = 0
        self.expected_tribo = expected_tribo
        self.planning = True
        self._lock = threading.Lock()
        stream = sys.stderr
        self.interactive = bool(getattr(stream, "isatty", lambda: False)())
        self._interval = TICK_S if self.interactive else FILE_INTERVAL_S
        self._last_draw = -float("inf")
        self._bar = tqdm(
            total=0,
            unit="task",
            desc="kneetribo run",
            file=stream,
            dynamic_ncols=True,
            mininterval=0.1 if self.interactive else float("inf"),
            disable=not enabled,
            bar_format="{desc}: {percentage:3.0f}%|{bar}| {n_fmt}/{total_fmt} tasks "
            "[{elapsed}] {postfix}",
        )
        self._stop = threading.Event()
        self._ticker = None
        if enabled:
            self._ticker = threading.Thread(target=self._tick, daemon=True, name="progress")
            self._ticker.start()
        self._redraw()

    def planned(self, stage: str, n_todo: int, n_skipped: int = 0) -> None:
        """``n_todo`` more tasks of ``stage`` to run (``n_skipped`` finished earlier)."""
        with self._lock:
            self.todo[stage] += n_todo
            if stage == "tribo":
                self.skipped_tribo += n_skipped
        self._redraw()

    def stage1_planning_done(self) -> None:
        """Every stage-1 task has finished: the tribo tasks are all known."""
        self.planning = False
        self._redraw()

    def finished(self, stage: str) -> None:
        with self._lock:
            self.done[stage] += 1
        self._redraw(advance=1)

    def total(self) -> int:
        """Tasks to do: exact ones, plus the tribo tasks still expected while planning."""
        tribo = self.todo["tribo"]
        if self.planning:
            tribo = max(tribo, self.expected_tribo - self.skipped_tribo)
        return self.todo["msk"] + tribo

    def counts(self) -> str:
        parts = [f"{_LABELS[s]} {self.done[s]}/{self.todo[s]}" for s in _STAGES]
        text = ", ".join(parts)
        return text + (" (planning the rest)" if self.planning else "")

    def _redraw(self, advance: int = 0) -> None:
        with self._lock:
            self._bar.total = max(self.total(), self._bar.n + advance)
            self._bar.set_postfix_str(self.counts(), refresh=False)
            if advance:
                self._bar.n += advance
            self._draw()

    def _draw(self) -> None:
        """Draw the bar (caller holds the lock); off a terminal at most once per interval."""
        now = time.monotonic()
        if self.interactive or now - self._last_draw >= self._interval:
            self._bar.refresh()
            self._last_draw = now

    def _tick(self) -> None:
        while not self._stop.wait(self._interval):
            with self._lock:
                self._draw()

    def close(self) -> None:
        self._stop.set()
        if self._ticker is not None:
            self._ticker.join(timeout=2 * TICK_S)
        self._bar.close()  # draws the final state, also off a terminal
