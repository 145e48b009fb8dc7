"""On-disk cache of pipeline steps, keyed by a hash of the step's inputs.

Each step writes its outputs into a folder ``<root>/<step>-<hash>``; the hash covers the
*contents* of its input files and its settings, so renaming or touching a file does not
invalidate it, while any change of content or setting does. A step is written into a
temporary folder first and renamed into place when it finished, so an interrupted run
never leaves a half-written entry that a rerun would take for a hit.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

#: Bump when the meaning of a cached output changes, to invalidate all old entries.
CACHE_VERSION = "3"


def file_digest(path: str | os.PathLike) -> str:
    """SHA-256 of a file's contents (hex)."""
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for chunk in iter(lambda: handle.read(1 << 20), b""):
            digest.update(chunk)
    return digest.hexdigest()


def key_of(parts: dict) -> str:
    """Stable hash of a JSON-serialisable description of a step's inputs.

    Paths (values that are :class:`pathlib.Path`) are replaced by the digest of their
    contents.
    """

    def normalise(value):
        if isinstance(value, Path):
            return {"file_sha256": file_digest(value)}
        if isinstance(value, dict):
            return {str(k): normalise(v) for k, v in sorted(value.items())}
        if isinstance(value, list | tuple):
            return [normalise(v) for v in value]
        if isinstance(value, float):
            return repr(value)
        return value

    text = json.dumps({"v": CACHE_VERSION, **normalise(parts)}, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


@dataclass(frozen=True)
class StepResult:
    """Outcome of one cached step.

    Attributes
    ----------
    folder : Path
        The folder that holds the step's outputs.
    hit : bool
        Whether the outputs came from the cache.
    seconds : float
        Wall time of the step when it ran (read back from the cache on a hit) [s].
    info : dict
        Small JSON summary the step returned (e.g. failed frames, errors).
    """

    folder: Path
    hit: bool
    seconds: float
    info: dict


class StepCache:
    """A cache folder; :meth:`run` executes a step unless its outputs already exist."""

    def __init__(self, root: str | os.PathLike):
        self.root = Path(root)

    def run(self, step: str, parts: dict, work: Callable[[Path], dict | None]) -> StepResult:
        """Run ``work(folder)`` for a step unless an entry with the same key exists.

        Parameters
        ----------
        step : str
            Step name (folder prefix).
        parts : dict
            Everything the outputs depend on (file paths are hashed by content).
        work : callable
            Writes the outputs into the folder it is given; returns a JSON-serialisable
            summary (or None).
        """
        key = key_of(parts)
        final = self.root / f"{step}-{key}"
        marker = final / "step.json"
        if marker.is_file():
            record = json.loads(marker.read_text())
            return StepResult(final, True, float(record["seconds"]), record.get("info", {}))
        self.root.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=f".{step}-{key}.", dir=self.root))
        start = time.perf_counter()
        try:
            info = work(tmp) or {}
            seconds = time.perf_counter() - start
            (tmp / "step.json").write_text(
                json.dumps({"step": step, "key": key, "seconds": seconds, "info": info}, indent=1)
            )
            if final.exists():
                shutil.rmtree(final)
            os.replace(tmp, final)
        except BaseException:
            # Keep the failed folder next to the cache for inspection (its OpenSim log);
            # its dot-name is never taken for a hit.
            failed = self.root / f".failed-{step}-{key}"
            if failed.exists():
                shutil.rmtree(failed)
            os.replace(tmp, failed)
            raise
        return StepResult(final, False, seconds, info)
