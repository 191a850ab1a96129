"""terrain_jump.files: the one atomic write."""

from __future__ import annotations

import os
import stat
from pathlib import Path

import pytest

from terrain_jump.files import OutputPathError, atomic_write, atomic_write_text


def test_writes_and_replaces_a_file(tmp_path: Path) -> None:
    target = tmp_path / "plan.json"
    atomic_write_text(target, "one")
    atomic_write_text(target, "two")
    assert target.read_text() == "two"
    assert [p.name for p in tmp_path.iterdir()] == ["plan.json"]  # no temporary left


def test_a_failing_writer_leaves_the_old_file_and_no_temporary(tmp_path: Path) -> None:
    target = tmp_path / "plan.json"
    target.write_text("old")

    def broken(fh: object) -> None:
        fh.write(b"half")  # type: ignore[attr-defined]
        raise RuntimeError("disk on fire")

    with pytest.raises(RuntimeError, match="disk on fire"):
        atomic_write(target, broken)
    assert target.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["plan.json"]


def test_a_symlink_is_written_through_and_stays_a_link(tmp_path: Path) -> None:
    real = tmp_path / "real.json"
    real.write_text("old")
    link = tmp_path / "link.json"
    link.symlink_to(real)
    written = atomic_write_text(link, "new")
    assert link.is_symlink() and real.read_text() == "new" and written == real.resolve()


@pytest.mark.parametrize("umask, mode", [(0o022, 0o644), (0o002, 0o664), (0o077, 0o600)])
def test_the_new_file_respects_the_umask(tmp_path: Path, umask: int, mode: int) -> None:
    old = os.umask(umask)
    try:
        atomic_write_text(tmp_path / "f.txt", "x")
    finally:
        os.umask(old)
    assert stat.S_IMODE((tmp_path / "f.txt").stat().st_mode) == mode


def test_directories_special_files_and_empty_paths_are_refused(tmp_path: Path) -> None:
    with pytest.raises(OutputPathError, match="is a directory"):
        atomic_write_text(tmp_path, "x")
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    with pytest.raises(OutputPathError, match="not a regular file"):
        atomic_write_text(fifo, "x")
    assert stat.S_ISFIFO(fifo.stat().st_mode)  # still the FIFO it was
    with pytest.raises(OutputPathError, match="empty"):
        atomic_write_text("", "x")
    with pytest.raises(OutputPathError, match="does not exist"):
        atomic_write_text(tmp_path / "no" / "such" / "dir.json", "x")


def test_make_dirs_creates_the_folders(tmp_path: Path) -> None:
    target = tmp_path / "a" / "b" / "c.npz"
    atomic_write(target, lambda fh: fh.write(b"\x00\x01"), make_dirs=True)
    assert target.read_bytes() == b"\x00\x01"
