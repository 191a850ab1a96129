"""Writing files safely: the one atomic write every output of the suite goes through.

A reader (a colleague's planner sharing the cache, a plot viewer, the next
process) never sees half a file: the bytes go to a temporary file beside the
target, which then replaces it in one rename. A symlink is written through to
its target (the link stays a link); anything that is not a regular file
(a directory, a device, a FIFO) is refused rather than replaced. The new file
gets the permissions of an ordinary ``open()`` (0666 less the umask), not the
temporary file's 0600, so a shared cache stays readable.
"""

from __future__ import annotations

import os
import stat
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import BinaryIO

from terrain_jump.errors import TerrainJumpError


class OutputPathError(TerrainJumpError, OSError):
    """An output path that cannot be written (a directory, a device, a missing folder)."""


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def writable_target(path: str | os.PathLike[str]) -> Path:
    """The regular file a write to ``path`` lands in (a symlink resolved); raises
    OutputPathError for an empty path, a directory, a special file or a missing folder."""
    text = os.fspath(path)
    if not text.strip():
        raise OutputPathError("the output path is empty")
    target = Path(text).expanduser()
    if target.is_symlink():
        target = target.resolve()
    if target.exists():
        mode = target.stat().st_mode
        if stat.S_ISDIR(mode):
            raise OutputPathError(f"{text}: is a directory, not a file")
        if not stat.S_ISREG(mode):
            raise OutputPathError(f"{text}: is not a regular file (a device, FIFO or socket)")
    parent = target.parent
    if not parent.is_dir():
        raise OutputPathError(f"{text}: the directory {parent} does not exist")
    return target


def atomic_write(
    path: str | os.PathLike[str], write: Callable[[BinaryIO], object], *, make_dirs: bool = False
) -> Path:
    """Write a file atomically: ``write(fh)`` fills a temporary file that then replaces
    ``path``. Returns the path written (the symlink's target when ``path`` is a link).

    ``make_dirs`` creates missing parent directories first. On any error nothing
    at ``path`` changes and the temporary file is removed.
    """
    if make_dirs:
        Path(os.fspath(path)).expanduser().parent.mkdir(parents=True, exist_ok=True)
    target = writable_target(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            write(fh)
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, target)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return target


def atomic_write_text(path: str | os.PathLike[str], text: str, *, make_dirs: bool = False) -> Path:
    """:func:`atomic_write` of UTF-8 text."""
    data = text.encode("utf-8")
    return atomic_write(path, lambda fh: fh.write(data), make_dirs=make_dirs)
