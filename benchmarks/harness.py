"""The benchmarks' small shared harness: best-of-n timing, ``--json``, the machine header.

Every script under ``benchmarks/speed``, ``benchmarks/maps`` and ``benchmarks/validation``
imports it after putting this folder on ``sys.path``, so it runs from any working folder::

    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/: harness
    import harness

- :func:`best_of` ``(n, fn)``: ``n`` timed calls of ``fn``, the best wall time and all of them;
- :func:`add_json_flag` ``(parser)``: the ``--json`` option every script has;
- :func:`header` (a dict: platform, CPU count, Python, NumPy, git revision and whether the
  tree is modified, script, command, date) and :func:`header_line` (the same on one line):
  the record of where the numbers were taken; :func:`print_header` prints the line above a
  script's human-readable output, :func:`print_json` prints a script's results as one JSON
  object with the header under the key ``"machine"``.

This module imports neither NumPy nor the package (scripts pin BLAS threads before NumPy
loads); the NumPy version is read from the installed distribution if NumPy is not loaded.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, NamedTuple

#: ``benchmarks/``
BENCHMARKS = Path(__file__).resolve().parent
#: The repository root (``benchmarks/..``).
REPO = BENCHMARKS.parent
#: Files made once and reused by the benchmarks (git-ignored): ``benchmarks/.cache``.
CACHE = BENCHMARKS / ".cache"
#: The key of the header in every script's JSON output.
HEADER_KEY = "machine"


class Timing(NamedTuple):
    """The result of :func:`best_of`."""

    #: The smallest wall time of the ``n`` calls [s].
    best_s: float
    #: Every call's wall time, in call order [s].
    times_s: list[float]
    #: What the last call returned.
    result: Any


def best_of(n: int, fn: Callable[[], Any]) -> Timing:
    """Call ``fn()`` ``n`` times (no warm-up: callers do their own), timing each call.

    Returns ``(best_s, times_s, result)``: the best wall time, all wall times
    (``time.perf_counter``) and the last call's return value.
    """
    if n < 1:
        raise ValueError(f"best_of needs n >= 1, got {n}")
    times = []
    result = None
    for _ in range(n):
        start = time.perf_counter()
        result = fn()
        times.append(time.perf_counter() - start)
    return Timing(min(times), times, result)


def add_json_flag(
    parser: argparse.ArgumentParser,
    help: str = "print the results as one JSON object on stdout (with the machine header)",
) -> argparse.ArgumentParser:
    """Add the ``--json`` flag (``args.json``) to ``parser``; returns the parser."""
    parser.add_argument("--json", action="store_true", help=help)
    return parser


def git_revision() -> str:
    """``git rev-parse --short HEAD`` of the repository, or ``"unknown"``."""
    try:
        done = subprocess.run(
            ["git", "-C", str(REPO), "rev-parse", "--short", "HEAD"],
            capture_output=True,
            text=True,
            timeout=10,
        )
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    revision = done.stdout.strip()
    return revision if done.returncode == 0 and revision else "unknown"


def git_dirty() -> bool | None:
    """Whether tracked files differ from ``HEAD`` (``None``: not known)."""
    try:
        done = subprocess.run(
            ["git", "-C", str(REPO), "status", "--porcelain", "--untracked-files=no"],
            capture_output=True,
            text=True,
            timeout=10,
        )
    except (OSError, subprocess.SubprocessError):
        return None
    return bool(done.stdout.strip()) if done.returncode == 0 else None


def _numpy_version() -> str:
    numpy = sys.modules.get("numpy")
    if numpy is not None:
        return str(numpy.__version__)
    try:
        from importlib.metadata import version

        return version("numpy")
    except Exception:  # not installed
        return "unknown"


def _script() -> str:
    path = Path(sys.argv[0]).resolve()
    try:
        return str(path.relative_to(REPO))
    except ValueError:
        return str(path)


def header() -> dict:
    """Where and with what the numbers were taken: machine, Python, NumPy, git revision."""
    return {
        "platform": platform.platform(),
        "processor": platform.processor() or platform.machine(),
        "cpu_count": os.cpu_count(),
        "python": platform.python_version(),
        "numpy": _numpy_version(),
        "git_revision": git_revision(),
        "git_dirty": git_dirty(),
        "script": _script(),
        "argv": sys.argv[1:],
        "date": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
    }


def header_line(record: dict | None = None) -> str:
    """The header on one line (``# …``), for the human-readable output."""
    h = record or header()
    return (
        f"# {h['script']} at git {h['git_revision']}{' (modified)' if h['git_dirty'] else ''}, "
        f"{h['date']}: {h['platform']}, "
        f"{h['cpu_count']} CPUs, Python {h['python']}, NumPy {h['numpy']}"
    )


def print_header(file=None) -> None:
    """Print :func:`header_line` (to stdout unless ``file``)."""
    print(header_line(), file=file or sys.stdout, flush=True)


def with_header(result: dict) -> dict:
    """``result`` with the header added under ``"machine"`` (its own keys unchanged)."""
    if HEADER_KEY in result:
        raise KeyError(f"the results already have a key {HEADER_KEY!r}")
    return {**result, HEADER_KEY: header()}


def print_json(result: dict, indent: int | None = None, default=None) -> None:
    """Print ``result`` with the header (:func:`with_header`) as one JSON object on stdout."""
    print(json.dumps(with_header(result), indent=indent, default=default), flush=True)
