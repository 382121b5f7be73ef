"""Writing outputs safely.

- :func:`atomic_write`: a reader sees the old file or the new one, never half of either.
- :func:`check_output_file`, :func:`check_output_dir`: fail before any work when an output
  could not be written; they create nothing.
- :func:`check_apart`: no output may be an input, hold one or lie inside one, nor be another
  output.
- :func:`output_lock`: one writer per output at a time, between processes; a lock left by a
  killed process is taken over.
- :func:`rename_noreplace`: the commit of a new output, a rename that refuses to replace, so
  of two racing writers exactly one wins.

Hidden files that stand for an output in its folder (temporaries, its lock) are named by
:func:`hidden_prefix`, short enough for any valid output name.
"""

from __future__ import annotations

import contextlib
import ctypes
import errno
import hashlib
import os
import re
import shutil
import tempfile
import threading
import time
from collections.abc import Callable, Iterator, Mapping
from pathlib import Path

#: the longest file name (bytes) of the file systems hsr writes to (Linux's NAME_MAX)
NAME_MAX = 255
#: output names up to this many bytes keep their name in their hidden files (``.NAME.``); the
#: rest leaves room for the random part and suffix of a temporary within NAME_MAX
_KEEP_NAME = NAME_MAX - 40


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


def hidden_prefix(name: str) -> str:
    """The prefix of the hidden files standing for the output ``name`` in its folder:
    ``.NAME.``, or for a name too long to take a suffix within :data:`NAME_MAX`, its first 32
    characters and a digest of the whole (``.HEAD~0123456789abcdef.``)."""
    raw = os.fsencode(name)
    if len(raw) <= _KEEP_NAME:
        return f".{name}."
    return f".{name[:32]}~{hashlib.sha256(raw).hexdigest()[:16]}."


def is_temporary_of(name: str, output: str) -> bool:
    """The file name ``name`` is a temporary of the output named ``output`` (:func:`hidden_prefix`,
    mkstemp's 8 random characters, ``.tmp``): not another output's whose name starts the same."""
    return re.fullmatch(re.escape(hidden_prefix(output)) + r"[A-Za-z0-9_]{8}\.tmp", name) is not None


def temporary(path: str | os.PathLike, folder: bool = False) -> Path:
    """A new hidden temporary file (or folder) beside ``path``, named after it, for a write
    that is renamed onto ``path`` when complete. The folder above must exist."""
    path = Path(path)
    make = tempfile.mkdtemp if folder else tempfile.mkstemp
    made = make(prefix=hidden_prefix(path.name), suffix=".tmp", dir=path.parent)
    if folder:
        return Path(made)
    os.close(made[0])
    return Path(made[1])


def remove_stale_temporaries(path: str | os.PathLike) -> list[Path]:
    """Remove the temporaries of ``path`` (:func:`temporary`) that a killed run left behind;
    returns them. Call it only while holding ``path``'s :func:`output_lock`: no other writer
    of ``path`` can then be using one."""
    path = Path(path)
    gone = []
    try:
        names = os.listdir(path.parent)
    except OSError:
        return gone
    for name in names:
        if is_temporary_of(name, path.name):
            tmp = path.parent / name
            if tmp.is_dir() and not tmp.is_symlink():
                shutil.rmtree(tmp, ignore_errors=True)
            else:
                with contextlib.suppress(OSError):
                    tmp.unlink()
            gone.append(tmp)
    return gone


def atomic_write(path: str | os.PathLike, write: Callable[[str], None]) -> Path:
    """Call ``write(tmp_path)``, fsync, then rename over ``path`` (same directory).

    The file gets the mode an ordinary ``open(path, "w")`` would give it (0666 less the
    umask): mkstemp creates its temporary file 0600, which would otherwise survive the rename.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = str(temporary(path))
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
    ``"<what> <path>: <reason>"`` when ``path`` is a directory or :func:`check_output_path`
    fails."""
    path = Path(path)
    if path.is_dir():
        raise ValueError(f"{what} {path}: is a directory, not a file")
    return check_output_path(path, what)


def check_output_path(path: str | os.PathLike, what: str) -> Path:
    """ValueError ``"<what> <path>: <reason>"`` when ``path``'s folder cannot be created or
    written to (checked by creating and removing a probe file in the nearest folder that
    exists, which also catches read-only file systems, where permission bits say nothing).
    Creates nothing: the missing folders are made by the write."""
    path = Path(path)
    _probe(path.parent, what, path)
    return path


def check_output_dir(path: str | os.PathLike, what: str) -> Path:
    """:func:`check_output_file` for a folder that files will be written into."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise ValueError(f"{what} {path}: exists and is not a directory")
    _probe(path, what, path)
    return path


def _probe(folder: Path, what: str, shown: Path) -> None:
    """Create and remove a file in ``folder``, or in the nearest folder above it that exists
    (``folder``'s missing part can then be created there)."""
    existing = Path(os.path.abspath(folder))
    while not os.path.lexists(existing) and existing != existing.parent:
        existing = existing.parent
    if not existing.is_dir():
        raise ValueError(f"{what} {shown}: a parent folder is a file")
    try:
        fd, tmp = tempfile.mkstemp(prefix=".hsr.", suffix=".probe", dir=existing)
        os.close(fd)
        os.unlink(tmp)
    except OSError as e:
        raise ValueError(f"{what} {shown}: {_reason(e)}") from None


# ------------------------------------------------------------------ inputs and outputs apart


def _real(path: str | os.PathLike) -> str:
    return os.path.realpath(os.path.abspath(path))


def _same(a: str | os.PathLike, b: str | os.PathLike) -> bool:
    """One file by any path: the same resolved path, or (hard links) the same inode."""
    if _real(a) == _real(b):
        return True
    try:
        return os.path.samefile(a, b)
    except OSError:
        return False


def _inside(a: str | os.PathLike, b: str | os.PathLike) -> bool:
    """``a`` lies below the folder ``b`` (symlinks resolved)."""
    ra, rb = _real(a), _real(b)
    return ra != rb and ra.startswith(rb.rstrip(os.sep) + os.sep)


def check_apart(
    inputs: Mapping[str, str | os.PathLike],
    outputs: Mapping[str, str | os.PathLike],
    folders: tuple[str, ...] = (),
) -> None:
    """ValueError naming the flag when writing an output would destroy an input or another
    output. ``inputs`` and ``outputs``: {flag: path} (an input's key is how the message
    names it, e.g. ``"the input"`` or ``"--policy"``); ``folders``: the output flags that are
    folders written into (``hsr train --out``), every other output being replaced whole.

    Refused: an output that is an input (by any path: symlinks, hard links), that holds an
    input (a folder replaced whole, with the input inside it), or that lies inside an input
    folder (a ROS 2 bag); two outputs that are one path (unless both are folders written
    into), or one inside another replaced whole.
    """
    for flag, out in outputs.items():
        whole = flag not in folders
        for name, inp in inputs.items():
            if _same(out, inp):
                raise ValueError(f"{flag} {out}: is the same file as {name}; choose another {flag}")
            if whole and _inside(inp, out):
                raise ValueError(f"{flag} {out}: holds {name} {inp}, which writing {flag} would destroy")
            if _inside(out, inp):
                raise ValueError(f"{flag} {out}: lies inside {name} {inp}; choose another {flag}")
    flags = list(outputs)
    for i, a in enumerate(flags):
        for b in flags[i + 1 :]:
            if _same(outputs[a], outputs[b]) and not (a in folders and b in folders):
                raise ValueError(f"{b} {outputs[b]}: is the same path as {a}; choose another {b}")
            for x, y in ((a, b), (b, a)):
                if y not in folders and _inside(outputs[x], outputs[y]):
                    raise ValueError(f"{x} {outputs[x]}: lies inside {y} {outputs[y]}, which is replaced whole")


# ------------------------------------------------------------------ one writer per output


class OutputInUse(OSError):
    """Another process holds the output's lock. ``pid``: its process id (None if unread)."""

    def __init__(self, path: Path, what: str, pid: int | None) -> None:
        holder = f"process {pid}" if pid is not None else "another process"
        super().__init__(
            errno.EBUSY, f"in use by {holder} (another hsr writing it); wait for it or choose another {what}", str(path)
        )
        self.pid, self.what = pid, what

    def __str__(self) -> str:
        return f"{self.what} {self.filename}: {self.strerror}"


#: the output locks this process holds: lock path -> [fd, holders] (re-entrant in a process)
_held: dict[str, list] = {}
_held_guard = threading.Lock()


def lock_path(path: str | os.PathLike, folder: bool = False) -> Path:
    """Where :func:`output_lock` keeps ``path``'s lock: beside an output replaced whole
    (``.NAME.lock``), inside a folder written into (``.hsr.lock``)."""
    path = Path(path)
    return path / ".hsr.lock" if folder else path.parent / f"{hidden_prefix(path.name)}lock"


def _mkdirs(folder: Path) -> list[Path]:
    """``folder`` and the missing folders above it, created; returns those made, deepest first."""
    missing = []
    p = Path(os.path.abspath(folder))
    while not os.path.lexists(p) and p != p.parent:
        missing.append(p)
        p = p.parent
    for d in reversed(missing):
        with contextlib.suppress(FileExistsError):
            os.mkdir(d)
    return missing


def _read_pid(fd: int) -> int | None:
    """The holder's pid in its lock file; a holder that has just locked it writes it at once."""
    deadline = time.monotonic() + 1.0
    while True:
        text = os.pread(fd, 32, 0).decode(errors="replace").strip()
        if text.isdigit():
            return int(text)
        if time.monotonic() > deadline:
            return None
        time.sleep(0.01)


def _acquire(lock: Path, path: Path, what: str) -> int:
    import fcntl

    while True:
        fd = os.open(lock, os.O_RDWR | os.O_CREAT | getattr(os, "O_CLOEXEC", 0), 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            pid = _read_pid(fd)
            os.close(fd)
            raise OutputInUse(path, what, pid) from None
        except BaseException:
            os.close(fd)
            raise
        # Its holder may have removed the file between our open and flock (releasing it):
        # then we lock a file nobody else can find, so start over on the current one.
        try:
            current = os.stat(lock)
        except FileNotFoundError:
            current = None
        mine = os.fstat(fd)
        if current is None or (current.st_ino, current.st_dev) != (mine.st_ino, mine.st_dev):
            os.close(fd)
            continue
        # A file left by a killed process (no flock survives its holder) is simply taken over.
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        return fd


def _release(lock: Path, fd: int) -> None:
    try:
        # Removed while still locked, so nobody can lock this file after us and think it holds
        # the output (a waiter that opened it starts over: _acquire checks the inode).
        st, mine = os.stat(lock), os.fstat(fd)
        if (st.st_ino, st.st_dev) == (mine.st_ino, mine.st_dev):
            os.unlink(lock)
    except OSError:
        pass
    finally:
        os.close(fd)


@contextlib.contextmanager
def output_lock(path: str | os.PathLike, what: str = "output", folder: bool = False) -> Iterator[Path]:
    """Hold the lock of the output ``path`` for the ``with`` block: :class:`OutputInUse`
    (an OSError naming ``what``, ``path`` and the holder's pid) at once when another process
    holds it. ``folder``: ``path`` is a folder written into (the lock lies inside it) rather
    than an output replaced whole (the lock lies beside it; :func:`lock_path`).

    The lock is an exclusive ``flock`` on a file holding the pid: the kernel releases it when
    its process ends however it ends, so a lock file left by a killed process is taken over.
    Stale temporaries of ``path`` (a killed run's) are removed once the lock is held. The
    lock is re-entrant within a process. Folders created for the lock file are removed on
    release when they are still empty (a command that failed leaves no folders behind)."""
    path = Path(path)
    lock = lock_path(path, folder)
    key = _real(lock)
    with _held_guard:
        if key in _held:
            _held[key][1] += 1
            entry = None
        else:
            entry = key
    if entry is None:
        try:
            yield lock
        finally:
            with _held_guard:
                _held[key][1] -= 1
        return
    made = _mkdirs(lock.parent)
    try:
        fd = _acquire(lock, path, what)
    except BaseException:
        _remove_empty(made)
        raise
    with _held_guard:
        _held[key] = [fd, 1]
    try:
        if not folder:
            remove_stale_temporaries(path)
        yield lock
    finally:
        with _held_guard:
            del _held[key]
        _release(lock, fd)
        _remove_empty(made)


def _remove_empty(folders: list[Path]) -> None:
    for d in folders:  # deepest first
        try:
            os.rmdir(d)
        except OSError:
            return


# ------------------------------------------------------------------ renames


_RENAME_NOREPLACE, _RENAME_EXCHANGE, _AT_FDCWD = 1, 2, -100


def _renameat2(src: str | os.PathLike, dst: str | os.PathLike, flags: int) -> bool:
    """Linux's renameat2(2): True when done, False where the system or the file system lacks
    it; OSError (FileExistsError for RENAME_NOREPLACE onto an existing path) otherwise."""
    try:
        fn = ctypes.CDLL(None, use_errno=True).renameat2
    except (AttributeError, OSError):
        return False
    fn.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    if fn(_AT_FDCWD, os.fsencode(src), _AT_FDCWD, os.fsencode(dst), flags) == 0:
        return True
    err = ctypes.get_errno()
    if err in (errno.ENOSYS, errno.EINVAL, errno.ENOTSUP, errno.EOPNOTSUPP):
        return False
    raise OSError(err, os.strerror(err), os.fspath(dst))


def rename_noreplace(src: str | os.PathLike, dst: str | os.PathLike) -> None:
    """Rename ``src`` (a file or a folder) to ``dst`` unless ``dst`` exists: FileExistsError
    then, and ``src`` is left as it was. Atomic: of two processes renaming onto one ``dst``
    exactly one succeeds (renameat2's RENAME_NOREPLACE; where a file system lacks it, a hard
    link for a file, an exclusive mkdir for a folder)."""
    if _renameat2(src, dst, _RENAME_NOREPLACE):
        return
    if os.path.isdir(src) and not os.path.islink(src):
        os.mkdir(dst)  # FileExistsError: taken; else ours, and empty, so the rename replaces it
        try:
            os.rename(src, dst)
        except BaseException:
            with contextlib.suppress(OSError):
                os.rmdir(dst)
            raise
        return
    try:
        os.link(src, dst)
    except FileExistsError:
        raise
    except OSError:  # a file system without hard links: claim the name, then fill it
        os.close(os.open(dst, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o600))
        os.replace(src, dst)
        return
    os.unlink(src)


def exchange(a: str | os.PathLike, b: str | os.PathLike) -> bool:
    """Swap the two existing paths ``a`` and ``b`` in one step (renameat2's RENAME_EXCHANGE):
    True when done, False where unsupported (nothing changed)."""
    return _renameat2(a, b, _RENAME_EXCHANGE)
