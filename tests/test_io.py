"""Atomic writes: whole files or none, with the usual permissions."""

from __future__ import annotations

import os
import stat

import pytest

from softtwin.io import atomic_write, write_json_atomic


def test_atomic_write_replaces_and_keeps_usual_permissions(tmp_path):
    path = tmp_path / "a.json"
    path.write_text("old")
    write_json_atomic(path, {"x": 1})
    assert path.read_text().strip().endswith("}")
    umask = os.umask(0)
    os.umask(umask)
    assert stat.S_IMODE(path.stat().st_mode) == 0o666 & ~umask
    assert [p.name for p in tmp_path.iterdir()] == ["a.json"]


def test_failed_write_leaves_the_old_file(tmp_path):
    path = tmp_path / "b.txt"
    path.write_text("old")

    def boom(fh):
        fh.write("partial")
        raise RuntimeError("disk full")

    with pytest.raises(RuntimeError):
        atomic_write(path, boom, mode="w")
    assert path.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["b.txt"]


def test_json_refuses_nan_before_writing(tmp_path):
    path = tmp_path / "c.json"
    path.write_text("old")
    with pytest.raises(ValueError):
        write_json_atomic(path, {"x": float("nan")})
    assert path.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["c.json"]


def test_bytes_and_a_missing_folder(tmp_path):
    assert atomic_write(tmp_path / "d.bin", lambda fh: fh.write(b"\x00\x01")).read_bytes() == (
        b"\x00\x01"
    )
    with pytest.raises(FileNotFoundError):
        atomic_write(tmp_path / "missing" / "e.bin", lambda fh: fh.write(b""))
    assert [p.name for p in tmp_path.iterdir()] == ["d.bin"]
