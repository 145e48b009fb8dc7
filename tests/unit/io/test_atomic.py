"""Atomic writes leave either the whole new file or the old one, never half a file."""

from __future__ import annotations

import pytest

from kneetribo.io.atomic import atomic_write, atomic_write_text


def test_failed_write_leaves_nothing_and_keeps_the_old_file(tmp_path):
    target = tmp_path / "out.csv"
    target.write_text("old")

    def broken(tmp):
        tmp.write_text("half")
        raise RuntimeError("disk full")

    with pytest.raises(RuntimeError):
        atomic_write(target, broken)
    assert target.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["out.csv"]


def test_creates_missing_folders(tmp_path):
    target = tmp_path / "a" / "b" / "out.txt"
    atomic_write_text(target, "done")
    assert target.read_text() == "done"
