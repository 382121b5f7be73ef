"""Read-only folders for tests run as root, whom mode bits do not stop: creating an entry (a
file, a folder) anywhere below a folder fails with EACCES, as it does for any other user in a
folder without write permission. Reading and the rest of the file system are left alone.
tests/test_robustness.py installs it in-process; tests/test_cli_hostile.py in a CLI child."""

from __future__ import annotations

import errno
import os


def deny_creating_below(folder, setattr=setattr) -> None:
    """Replace ``os.open`` and ``os.mkdir`` by versions that refuse to create below ``folder``;
    ``setattr``: how to install them (``monkeypatch.setattr`` undoes it after the test)."""
    below = os.path.abspath(folder) + os.sep

    def denied(path) -> bool:
        return isinstance(path, (str, bytes, os.PathLike)) and os.path.abspath(os.fsdecode(path)).startswith(below)

    def refuse(path):
        raise PermissionError(errno.EACCES, os.strerror(errno.EACCES), os.fsdecode(path))

    real_open, real_mkdir = os.open, os.mkdir

    def fake_open(path, flags, *args, **kwargs):
        if flags & (os.O_CREAT | os.O_WRONLY | os.O_RDWR) and denied(path):
            refuse(path)
        return real_open(path, flags, *args, **kwargs)

    def fake_mkdir(path, *args, **kwargs):
        if denied(path):
            refuse(path)
        return real_mkdir(path, *args, **kwargs)

    setattr(os, "open", fake_open)
    setattr(os, "mkdir", fake_mkdir)
