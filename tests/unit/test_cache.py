"""The content-addressed cache: keys of inputs, settings and code; stale entries; atomicity."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from kneetribo import cache
from kneetribo.cache import HIT, MISSING, STALE, CacheKey


def _code_edit():
    """The edit helper of the study tests (tests/unit is not a package: load it by path)."""
    import importlib.util

    path = Path(__file__).parent / "study" / "code_edit.py"
    spec = importlib.util.spec_from_file_location("kneetribo_test_code_edit", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


edit_module = _code_edit().edit_module


@pytest.fixture(autouse=True)
def _fresh_digests():
    cache.source_digest.cache_clear()
    yield
    cache.source_digest.cache_clear()


# ------------------------------------------------------------------ keys


@dataclass(frozen=True)
class _Settings:
    a: float
    b: tuple


def test_canonical_form_hashes_file_contents_arrays_and_dataclasses(tmp_path):
    f, g = tmp_path / "f.txt", tmp_path / "g.txt"
    f.write_text("same")
    g.write_text("same")
    # a path stands for its contents: another name with the same bytes is the same input
    assert cache.digest({"x": f}) == cache.digest({"x": g})
    g.write_text("other")
    assert cache.digest({"x": f}) != cache.digest({"x": g})
    a = np.linspace(0, 1, 5)
    assert cache.digest(a) == cache.digest(a.copy())
    assert cache.digest(a) != cache.digest(a + 1e-15)  # exact, not a printed summary
    assert cache.digest(a) != cache.digest(a.astype(np.float32))
    assert cache.digest(_Settings(0.1, (1, 2))) == cache.digest(_Settings(0.1, [1, 2]))
    assert cache.digest(_Settings(0.1, (1,))) != cache.digest(_Settings(0.1 + 2e-17, (1,)))
    assert cache.digest({"b": 1, "a": 2}) == cache.digest({"a": 2, "b": 1})
    assert cache.digest(np.float64(0.5)) == cache.digest(0.5)
    with pytest.raises(TypeError, match="cache key"):
        cache.digest({"f": object()})


def test_code_version_follows_the_named_modules_only(monkeypatch, tmp_path):
    tribo = CacheKey.of({"x": 1}, cache.TRIBO_MODULES)
    msk = CacheKey.of({"x": 1}, cache.MSK_MODULES)
    assert tribo.slot == msk.slot and tribo.digest != msk.digest
    edit_module(monkeypatch, tmp_path, "kneetribo.solvers")
    tribo2 = CacheKey.of({"x": 1}, cache.TRIBO_MODULES)
    msk2 = CacheKey.of({"x": 1}, cache.MSK_MODULES)
    # the edited solver changes the tribo code version, not stage 1's
    assert tribo2.slot == tribo.slot and tribo2.digest != tribo.digest
    assert tribo2.code["source_sha256"] != tribo.code["source_sha256"]
    assert msk2 == msk
    assert tribo.state(tribo2.record()) == STALE and tribo2.state(tribo2.record()) == HIT
    assert tribo.state(None) == MISSING and tribo.state({}) == STALE
    with pytest.raises(cache.CacheError, match="other code"):
        tribo.check_code()
    tribo2.check_code()


def test_package_digest_covers_every_source_file():
    files = cache.module_files("kneetribo.solvers")
    assert {p.name for p in files} >= {"__init__.py", "steady.py", "transient.py"}
    assert cache.module_files("kneetribo.chain")[0].name == "chain.py"
    assert cache.code_version(["kneetribo.chain"])["kneetribo_version"]


# ------------------------------------------------------------------ entries


def test_json_entry_of_another_code_version_is_stale_not_reused(monkeypatch, tmp_path):
    path = tmp_path / "entry.json"
    key = CacheKey.of({"x": 1}, ["kneetribo.solvers"])
    assert cache.lookup_json(path, key) == (MISSING, None)
    cache.write_json(path, key, {"value": 3})
    assert cache.lookup_json(path, key) == (HIT, {"value": 3, "cache": key.record()})
    edit_module(monkeypatch, tmp_path, "kneetribo.solvers")
    new = CacheKey.of({"x": 1}, ["kneetribo.solvers"])
    assert cache.lookup_json(path, new) == (STALE, None)
    # the code version recorded in the entry counts, not only the digest
    forged = {**new.record(), "code": {**new.code, "kneetribo_version": "0.0.0"}}
    assert new.state(forged) == STALE
    # an entry from before entries had keys, or a broken one, is stale as well
    path.write_text(json.dumps({"value": 3}))
    assert cache.lookup_json(path, new)[0] == STALE
    path.write_text("{half")
    assert cache.lookup_json(path, new)[0] == STALE


def test_folder_entry_is_atomic_replaced_when_stale_and_kept_on_failure(monkeypatch, tmp_path):
    calls = []

    def work(folder: Path):
        calls.append(folder)
        (folder / "out.txt").write_text(str(len(calls)))
        return {"n": len(calls)}

    key = CacheKey.of({"x": 1}, ["kneetribo.msk"])
    first = cache.folder_entry(tmp_path, "step", key, work)
    assert first.state == MISSING and (first.folder / "out.txt").read_text() == "1"
    again = cache.folder_entry(tmp_path, "step", key, work)
    assert again.hit and again.marker["info"] == {"n": 1} and len(calls) == 1
    edit_module(monkeypatch, tmp_path, "kneetribo.msk")
    new = CacheKey.of({"x": 1}, ["kneetribo.msk"])
    stale = cache.folder_entry(tmp_path, "step", new, work)
    assert stale.state == STALE and stale.folder == first.folder
    assert (stale.folder / "out.txt").read_text() == "2"

    def broken(folder: Path):
        (folder / "log.txt").write_text("what went wrong")
        raise RuntimeError("boom")

    other = CacheKey.of({"x": 2}, ["kneetribo.msk"])
    with pytest.raises(RuntimeError, match="boom"):
        cache.folder_entry(tmp_path, "step", other, broken)
    assert not (tmp_path / f"step-{other.slot}").exists()
    assert (tmp_path / f".failed-step-{other.slot}" / "log.txt").is_file()
    assert sorted(p.name for p in tmp_path.iterdir() if p.name.startswith(".step")) == []


def test_folder_entry_keeps_an_entry_another_process_finished_meanwhile(tmp_path):
    """Two parallel tasks computing one step: the second to finish keeps the first's folder
    (which the first may be reading) and drops its own."""
    key = CacheKey.of({"x": 1}, ["kneetribo.msk"])

    def first(folder: Path):
        (folder / "out.txt").write_text("first")

    def racing(folder: Path):
        # the other process finishes the same entry while this one works
        cache.folder_entry(tmp_path, "step", key, first)
        (folder / "out.txt").write_text("second")
        return {"who": "second"}

    kept = cache.folder_entry(tmp_path, "step", key, racing)
    assert (kept.folder / "out.txt").read_text() == "first" and kept.marker["info"] == {}
    assert sorted(p.name for p in tmp_path.iterdir()) == [f"step-{key.slot}"]


def test_msk_step_cache_keeps_its_api_and_recomputes_steps_of_other_code(monkeypatch, tmp_path):
    from kneetribo.msk.cache import StepCache, StepResult, file_digest, key_of

    trc = tmp_path / "a.trc"
    trc.write_text("markers")
    assert file_digest(trc) == cache.file_digest(trc)
    assert len(key_of({"trc": trc})) == 16
    steps = StepCache(tmp_path / "cache")
    work = lambda folder: (folder / "x.mot").write_text("ik") and None  # noqa: E731
    first = steps.run("ik", {"trc": trc}, work)
    assert isinstance(first, StepResult) and not first.hit and not first.stale
    assert first.folder.name == f"ik-{key_of({'trc': trc})}"
    assert steps.run("ik", {"trc": trc}, work).hit
    # a change of the solver is not a change of stage 1
    edit_module(monkeypatch, tmp_path, "kneetribo.solvers")
    assert steps.run("ik", {"trc": trc}, work).hit
    edit_module(monkeypatch, tmp_path, "kneetribo.msk")
    rerun = steps.run("ik", {"trc": trc}, work)
    assert not rerun.hit and rerun.stale and rerun.folder == first.folder
    record = json.loads((rerun.folder / "step.json").read_text())
    assert record["step"] == "ik" and "kneetribo.msk" in record["cache"]["code"]["modules"]


def test_msk_step_cache_root_is_absolute(tmp_path, monkeypatch):
    """OpenSim's tools run in their setup file's folder: a relative cache root would make
    ScaleTool write its model to a path that does not exist from there."""
    from kneetribo.msk.cache import StepCache

    monkeypatch.chdir(tmp_path)
    cache = StepCache("cache")
    assert cache.root.is_absolute() and cache.root == tmp_path.resolve() / "cache"
