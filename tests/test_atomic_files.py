"""Atomic writes: a failed write keeps the old file and leaves no temporary behind."""

from __future__ import annotations

import pytest

from rapac_rl.atomic_files import atomic_write


def test_a_failed_write_keeps_the_old_file(tmp_path):
    target = tmp_path / "results.json"
    target.write_text("old")
    with pytest.raises(RuntimeError, match="crash"):
        with atomic_write(target) as tmp:
            tmp.write_text("half-writ")
            raise RuntimeError("crash")
    assert target.read_text() == "old"
    assert list(tmp_path.iterdir()) == [target]


def test_the_temporary_file_keeps_the_suffix_and_the_result_is_readable(tmp_path):
    target = tmp_path / "sub" / "plot.png"
    with atomic_write(target) as tmp:
        assert tmp.parent == target.parent and tmp.suffix == ".png"
        tmp.write_bytes(b"png")
    assert target.read_bytes() == b"png" and target.stat().st_mode & 0o777 == 0o644
    assert list(target.parent.iterdir()) == [target]
