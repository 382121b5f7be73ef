"""Atomic file writes: a reader sees the old file or the new one, never half of either."""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable
from pathlib import Path


def _umask() -> int:
    """The process's umask. Linux reports it in /proc (no race with other threads); elsewhere
    os.umask can only be read by setting it, so it is set straight back."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def atomic_write(path: str | os.PathLike, write: Callable[[str], None]) -> Path:
    """Call ``write(tmp_path)``, fsync, then rename over ``path`` (same directory).

    The file gets the mode an ordinary ``open(path, "w")`` would give it (0666 less the
    umask): mkstemp creates its temporary file 0600, which would otherwise survive the rename.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    try:
        write(tmp)
        os.chmod(tmp, 0o666 & ~_umask())
        with open(tmp, "rb") as f:
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


def _reason(e: OSError) -> str:
    return e.strerror or type(e).__name__


def check_output_file(path: str | os.PathLike, what: str) -> Path:
    """Fail now, before any work, if ``atomic_write(path, ...)`` would fail later: ValueError
    ``"<what> <path>: <reason>"`` when ``path`` is a directory or its folder cannot be created
    or written to (checked by creating and removing a probe file, which also catches
    read-only file systems, where permission bits say nothing). Creates the missing folders."""
    path = Path(path)
    if path.is_dir():
        raise ValueError(f"{what} {path}: is a directory, not a file")
    _probe(path.parent, path.name, what, path)
    return path


def check_output_dir(path: str | os.PathLike, what: str) -> Path:
    """:func:`check_output_file` for a folder that files will be written into (creates it)."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise ValueError(f"{what} {path}: exists and is not a directory")
    _probe(path, "probe", what, path)
    return path


def _probe(folder: Path, name: str, what: str, shown: Path) -> None:
    try:
        folder.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{name}.", suffix=".probe", dir=folder)
        os.close(fd)
        os.unlink(tmp)
    except FileExistsError:
        raise ValueError(f"{what} {shown}: a parent folder is a file") from None
    except OSError as e:
        raise ValueError(f"{what} {shown}: {_reason(e)}") from None
