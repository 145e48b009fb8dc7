"""One content-addressed cache for everything kneetribo computes and keeps on disk.

Three kinds of result are cached: the stage-1 pipeline steps (:mod:`kneetribo.msk.cache`,
one folder per step), a study's tasks (:mod:`kneetribo.study.runner`: a JSON record per
stage-1 task, a NetCDF file per tribo task) and the cases of a sensitivity sweep
(:mod:`kneetribo.study.sensitivity`, one JSON file per case). All use this module:

- A :class:`CacheKey` is made from a description of the inputs and settings (``parts``:
  nested dicts/lists of plain values, dataclasses, NumPy arrays; a :class:`pathlib.Path`
  stands for the *contents* of its file, by SHA-256) and from the **code version** of the
  modules that compute the result: the package version and a SHA-256 of those modules'
  source files (a package name stands for every ``.py`` file under it). Each caller names
  its modules (:data:`MSK_MODULES`, :data:`TRIBO_MODULES`, …), so that editing the solver
  changes the keys of tribo results but not those of the OpenSim steps.
- ``key.slot`` (a hash of the inputs and settings only) is where an entry lives;
  ``key.digest`` (inputs, settings *and* code version) is stored in the entry, with the code
  version itself (:meth:`CacheKey.record`), and compared on lookup (:meth:`CacheKey.state`):
  ``"hit"`` if it matches, ``"missing"`` if there is no entry, ``"stale"`` if the entry was
  written by another code version, or before entries carried a key. A stale entry is never
  reused: the caller recomputes it and the new entry replaces it (so old entries do not pile
  up), and counts it to report "recomputed N stale" (``StudyRun.stale``).
- Every entry is written atomically (temporary file or folder, then a rename), so an
  interrupted run never leaves half an entry that a rerun would take for a hit.

Nothing here imports OpenSim or Dask. The source digests are read from the files on disk
once per process, at first use (:func:`source_digest` is memoised), so an edit made while a
process runs is seen by the next one — as is the edited code itself.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import importlib.util
import json
import math
import os
import shutil
import tempfile
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from kneetribo import __version__
from kneetribo.io.atomic import atomic_write_text

#: Code of stage 1 (OpenSim steps and a study's stage-1 tasks): the msk package, the
#: readers and writers of its files, the knee equilibrium solver and the signed-axis
#: parser they call.
MSK_MODULES = (
    "kneetribo.msk",
    "kneetribo.io.trc",
    "kneetribo.io.sto",
    "kneetribo.io.external_loads",
    "kneetribo.io.c3d",
    "kneetribo.io.c3d_plates",
    "kneetribo.solvers.equilibrium",
    "kneetribo.solvers.muscle_knee",
    "kneetribo.solvers.recruitment",
    "kneetribo.physics.implant_frames",
    "kneetribo.physics.elastic_foundation",
    "kneetribo.physics.foundation_layer",
    "kneetribo.physics.ligament",
)

#: Code of stages 2 and 3 (a study's tribo tasks, the sensitivity cases): the chain, its
#: stages, the physics and the solvers, the loads-CSV reader and the result writer.
TRIBO_MODULES = (
    "kneetribo.chain",
    "kneetribo.stages",
    "kneetribo.physics",
    "kneetribo.solvers",
    "kneetribo.parameters",
    "kneetribo.wear_parameters",
    "kneetribo.examples",
    "kneetribo.io.contact_inputs",
    "kneetribo.io.results",
)

HIT, MISSING, STALE = "hit", "missing", "stale"

#: Length of ``CacheKey.slot`` (hex digits; 64 bits).
SLOT_DIGITS = 16


class CacheError(RuntimeError):
    """A cache entry cannot be written or checked (e.g. a worker runs other code)."""


# ------------------------------------------------------------------------------------------
# digests


def file_digest(path: str | os.PathLike) -> str:
    """SHA-256 of a file's contents (hex).

    Remembered per (path, size, modification time) within a process: planning a study
    hashes the same trial files for every task of the trial.
    """
    stat = os.stat(path)
    return _file_digest(os.path.abspath(path), stat.st_size, stat.st_mtime_ns)


@functools.lru_cache(maxsize=1024)
def _file_digest(path: str, size: int, mtime_ns: int) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for chunk in iter(lambda: handle.read(1 << 20), b""):
            digest.update(chunk)
    return digest.hexdigest()


def module_files(module: str) -> list[Path]:
    """The source files of a module, or of every module of a package (sorted)."""
    spec = importlib.util.find_spec(module)
    if spec is None or spec.origin is None:
        raise CacheError(f"cannot find the source of module {module!r}")
    if spec.submodule_search_locations:
        return sorted(
            p for folder in spec.submodule_search_locations for p in Path(folder).rglob("*.py")
        )
    return [Path(spec.origin)]


@functools.cache
def source_digest(module: str) -> str:
    """SHA-256 over a module's (or package's) source files: names and contents.

    Memoised per process (``source_digest.cache_clear()`` forgets).
    """
    files = module_files(module)
    root = files[0].parent if len(files) == 1 else Path(os.path.commonpath(files))
    digest = hashlib.sha256()
    for path in files:
        digest.update(path.relative_to(root).as_posix().encode() + b"\0")
        digest.update(file_digest(path).encode() + b"\n")
    return digest.hexdigest()


def code_version(modules: Iterable[str]) -> dict:
    """The code version of a result computed by ``modules``.

    Returns ``{"kneetribo_version": …, "modules": [...], "source_sha256": …}``; the digest
    covers each module's name and :func:`source_digest`.
    """
    names = sorted(set(modules))
    digest = hashlib.sha256()
    for name in names:
        digest.update(f"{name}={source_digest(name)}\n".encode())
    return {"kneetribo_version": __version__, "modules": names, "source_sha256": digest.hexdigest()}


def canonical(value):
    """A JSON-ready, stable form of ``value`` (the normal form that keys hash).

    Paths become their file's SHA-256, NumPy arrays their dtype, shape and the SHA-256 of
    their bytes, dataclasses a dict of their fields (with the class name), dicts are sorted
    and floats written with ``repr`` (exact). Anything else that JSON cannot hold is an
    error rather than a silent ``str()``.
    """
    if isinstance(value, Path):
        return {"file_sha256": file_digest(value)}
    if isinstance(value, np.ndarray):
        data = np.ascontiguousarray(value)
        if data.dtype == object:
            return {"object_array": [canonical(v) for v in data.ravel().tolist()]}
        return {
            "array_sha256": hashlib.sha256(data.tobytes()).hexdigest(),
            "dtype": data.dtype.str,
            "shape": list(data.shape),
        }
    if isinstance(value, np.generic):
        return canonical(value.item())
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        fields = {f.name: canonical(getattr(value, f.name)) for f in dataclasses.fields(value)}
        return {"dataclass": type(value).__name__, "fields": fields}
    if isinstance(value, dict):
        return {str(k): canonical(v) for k, v in sorted(value.items(), key=lambda kv: str(kv[0]))}
    if isinstance(value, list | tuple):
        return [canonical(v) for v in value]
    if isinstance(value, float):
        return repr(value) if math.isfinite(value) else str(value)
    if value is None or isinstance(value, bool | int | str):
        return value
    raise TypeError(f"cannot put a {type(value).__name__} into a cache key: {value!r}")


def digest(value) -> str:
    """SHA-256 (hex) of :func:`canonical` ``(value)`` as sorted JSON."""
    text = json.dumps(canonical(value), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


# ------------------------------------------------------------------------------------------
# keys


@dataclass(frozen=True)
class CacheKey:
    """Where an entry lives and what it must have been computed from.

    Attributes
    ----------
    slot : str
        Hash of the inputs and settings (:data:`SLOT_DIGITS` hex digits): the entry's name.
    digest : str
        SHA-256 of the inputs, the settings and the code version: the entry's identity.
    code : dict
        :func:`code_version` of the modules that compute the entry.
    """

    slot: str
    digest: str
    code: dict

    @classmethod
    def of(cls, parts, modules: Iterable[str]) -> CacheKey:
        """The key of a result computed by ``modules`` from ``parts`` (inputs, settings)."""
        inputs = digest(parts)
        code = code_version(modules)
        full = hashlib.sha256(f"{inputs}\n{json.dumps(code, sort_keys=True)}".encode())
        return cls(slot=inputs[:SLOT_DIGITS], digest=full.hexdigest(), code=code)

    def record(self) -> dict:
        """What an entry stores about its key (JSON): digest, slot and code version."""
        return {"digest": self.digest, "slot": self.slot, "code": self.code}

    @classmethod
    def from_record(cls, record: dict) -> CacheKey:
        return cls(slot=record["slot"], digest=record["digest"], code=dict(record["code"]))

    def state(self, stored: dict | None) -> str:
        """``"hit"``, ``"missing"`` (``stored`` is None) or ``"stale"``, for a stored record.

        A hit needs both the digest and the recorded code version to match.
        """
        if stored is None:
            return MISSING
        if (
            isinstance(stored, dict)
            and stored.get("digest") == self.digest
            and stored.get("code") == self.code
        ):
            return HIT
        return STALE

    def check_code(self, modules: Iterable[str] | None = None) -> None:
        """Raise :class:`CacheError` if this process's code is not the key's code version.

        Called where an entry is computed (e.g. on a Dask worker), so that an entry is never
        stored under a code version other than the one that computed it.
        """
        here = code_version(modules if modules is not None else self.code["modules"])
        if here != self.code:
            raise CacheError(
                f"this process runs other code ({here['kneetribo_version']}, sources "
                f"{here['source_sha256'][:12]}) than the key was made for "
                f"({self.code['kneetribo_version']}, {self.code['source_sha256'][:12]}): "
                "every worker must import the same kneetribo as the client"
            )


# ------------------------------------------------------------------------------------------
# JSON entries (a dict, with its key record under "cache")


def read_json(path: str | os.PathLike) -> dict | None:
    """A JSON file's dict, or None if it does not exist or cannot be read."""
    try:
        value = json.loads(Path(path).read_text())
    except (OSError, ValueError):
        return None
    return value if isinstance(value, dict) else None


def lookup_json(path: str | os.PathLike, key: CacheKey) -> tuple[str, dict | None]:
    """``(state, value)`` of a JSON entry; ``value`` only on a hit.

    A file that cannot be read, or has no key record (written before entries had one), is
    ``"stale"``.
    """
    if not Path(path).is_file():
        return MISSING, None
    value = read_json(path)
    state = key.state(value.get("cache", {}) if value is not None else {})
    return state, (value if state == HIT else None)


def write_json(path: str | os.PathLike, key: CacheKey, value: dict) -> dict:
    """Store ``value`` (a JSON-ready dict) with its key record, atomically; returns it."""
    stored = {**value, "cache": key.record()}
    atomic_write_text(Path(path), json.dumps(stored, indent=1))
    return stored


# ------------------------------------------------------------------------------------------
# folder entries (many output files; a marker file names the key)


@dataclass(frozen=True)
class FolderEntry:
    """A folder entry: its path, how it was found, and its marker's contents."""

    folder: Path
    state: str
    marker: dict

    @property
    def hit(self) -> bool:
        return self.state == HIT


def folder_entry(
    root: str | os.PathLike,
    name: str,
    key: CacheKey,
    work: Callable[[Path], dict | None],
    *,
    marker: str = "entry.json",
    describe: dict | None = None,
) -> FolderEntry:
    """The folder ``<root>/<name>-<slot>``, made by ``work(folder)`` unless it is a hit.

    ``work`` writes into a temporary folder and returns a small JSON summary (``info``);
    the marker file (``seconds``, ``info``, ``cache`` = the key record, and ``describe``)
    is written last and the folder renamed into place. A stale folder is replaced; an entry
    that another process finished meanwhile is kept (and this one dropped). If ``work``
    fails, its folder is kept as ``<root>/.failed-<name>-<slot>`` for inspection (a
    dot-name is never taken for an entry) and the error propagates.
    """
    root = Path(root)
    final = root / f"{name}-{key.slot}"
    stored = read_json(final / marker)
    state = key.state(stored.get("cache", {}) if stored is not None else None)
    if state == HIT:
        return FolderEntry(final, HIT, stored)
    root.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{name}-{key.slot}.", dir=root))
    start = time.perf_counter()
    try:
        info = work(tmp) or {}
        record = {
            **(describe or {}),
            "seconds": time.perf_counter() - start,
            "info": info,
            "cache": key.record(),
        }
        (tmp / marker).write_text(json.dumps(record, indent=1))
        # another process (a study's parallel task) may have made the same entry meanwhile:
        # keep the one in place, which that process may be reading
        now = read_json(final / marker)
        if now is not None and key.state(now.get("cache", {})) == HIT:
            shutil.rmtree(tmp, ignore_errors=True)
            return FolderEntry(final, state, now)
        _replace_folder(tmp, final)
    except BaseException:
        _replace_folder(tmp, root / f".failed-{name}-{key.slot}")
        raise
    return FolderEntry(final, state, record)


def _replace_folder(src: Path, dst: Path) -> None:
    if dst.exists():
        shutil.rmtree(dst)
    os.replace(src, dst)
