"""Writing the planner's scan to a log, complete or not at all.

:class:`ScanWriter` writes ``sensor_msgs/LaserScan`` on ``scan_topic`` and the per-slot
source codes (:class:`hsr.Source`) as ``std_msgs/UInt8MultiArray`` on ``source_topic``, in
any of :data:`~hsr.io.bag.FORMATS`. The log is built in a temporary sibling of the output
and renamed onto it only by :meth:`ScanWriter.commit`; an error, or leaving the ``with``
block by an exception, removes the temporary and leaves nothing at the output path.

The writer holds the output's lock (:func:`hsr._io.output_lock`) from start to commit, so a
second writer of the same output fails at once; the commit refuses to replace an output
that appeared meanwhile unless ``overwrite``, and even then replaces only a log (a ROS 2 bag
folder, or a file with a file). A write that fails (a full disk, a file system gone) is an
OSError naming the output path, whatever the storage library raised.
"""

from __future__ import annotations

import contextlib
import errno
import math
import os
import shutil
from pathlib import Path

import numpy as np

from hsr._io import exchange, output_lock, rename_noreplace, temporary
from hsr.io.bag import FORMATS, require_rosbags
from hsr.layout import DEFAULT_PLANNER

__all__ = ["LogWriter", "ScanWriter", "check_replaceable", "output_format"]

#: The planner's scan is a 24-slot laser: slot k read as the beam at k * 360/24 degrees.
SCAN_TYPE, SOURCE_TYPE = "sensor_msgs/msg/LaserScan", "std_msgs/msg/UInt8MultiArray"
TF_TYPE = "tf2_msgs/msg/TFMessage"


def output_format(output: str | os.PathLike, input_format: str) -> str:
    """The format to write ``output`` in: named by its suffix (``.bag`` ROS 1, ``.mcap``
    plain MCAP; either in any case, ``.BAG``), else the input's (a ROS 2 folder keeps the
    input's storage; a suffixless output of a ``.bag`` or ``.mcap`` input is a ROS 2 folder
    of the matching storage)."""
    suffix = Path(output).suffix.lower()
    if suffix == ".bag":
        return "ros1"
    if suffix == ".mcap":
        return "mcap"
    if input_format in ("ros2-sqlite3", "ros2-mcap"):
        return input_format
    return "ros2-mcap" if input_format == "mcap" else "ros2-sqlite3"


def check_replaceable(path: str | os.PathLike, overwrite: bool, fmt: str | None = None, what: str = "--out") -> None:
    """Whether the log ``path`` may be written: FileExistsError when it exists and not
    ``overwrite``; ValueError naming ``what`` when it exists and is not a log to replace: a
    folder that is not a ROS 2 bag (no metadata.yaml: a folder of the user's, never deleted),
    or a file where ``fmt`` (when known) writes a ROS 2 bag folder."""
    p = Path(path)
    if not os.path.lexists(p):
        return
    if not overwrite:
        raise FileExistsError(f"{p} exists; choose another {what} or pass --overwrite")
    if p.is_dir() and not p.is_symlink():
        if not (p / "metadata.yaml").is_file():
            raise ValueError(
                f"{what} {p}: is a folder that is not a ROS 2 bag (no metadata.yaml); "
                f"--overwrite replaces only a log: choose another {what}"
            )
    elif fmt is not None and fmt.startswith("ros2"):
        raise ValueError(
            f"{what} {p}: is a file, and this output is a ROS 2 bag folder; --overwrite replaces "
            f"only a log of the same kind: choose another {what}"
        )


def _storage_error(path: Path, e: BaseException) -> OSError:
    """What a failed write raised (an OSError, sqlite3's 'database or disk is full', rosbags'
    WriterError), as an OSError naming the output."""
    if isinstance(e, OSError) and e.errno is not None:
        return OSError(e.errno, e.strerror or str(e), str(path))
    text = str(e).splitlines()[0] if str(e) else type(e).__name__
    code = errno.ENOSPC if "full" in text.lower() or "no space" in text.lower() else errno.EIO
    reason = os.strerror(code)
    return OSError(code, reason if text.lower() == reason.lower() else f"{reason} ({text})", str(path))


class LogWriter:
    """Writes messages to the log ``path`` in ``fmt``, complete or not at all (see the module
    docstring): one connection per (topic, type), made at its first message.

    Args:
        path: the output; must not exist unless ``overwrite``.
        fmt: one of :data:`~hsr.io.bag.FORMATS`.
        overwrite: replace an existing log (never a folder that is not one).
        what: the output's flag in messages (``--out``).
    """

    def __init__(self, path: str | os.PathLike, fmt: str, overwrite: bool = False, what: str = "--out") -> None:
        require_rosbags()
        from rosbags.typesys import Stores, get_types_from_msg, get_typestore

        if fmt not in FORMATS:
            raise ValueError(f"fmt must be one of {FORMATS}, got {fmt!r}")
        self.path = Path(path)
        self.what = what
        check_replaceable(self.path, overwrite, fmt, what)
        self.fmt = fmt
        self.overwrite = overwrite
        self._ros1 = fmt == "ros1"
        self._ts = get_typestore(Stores.ROS1_NOETIC if self._ros1 else Stores.LATEST)
        if self._ros1 and TF_TYPE not in self._ts.types:  # ROS 1's store lacks tf2_msgs
            self._ts.register(get_types_from_msg("geometry_msgs/TransformStamped[] transforms", TF_TYPE))
        self._conns: dict[tuple[str, str], object] = {}
        self._seq: dict[str, int] = {}
        self._lock = contextlib.ExitStack()
        self._tmpdir = self._writer = None
        self._open = False
        try:
            # The lock (which creates the missing folders above the output) first: a stale
            # temporary beside the output can then only be a killed run's, and is removed.
            self._lock.enter_context(output_lock(self.path, what))
            self._tmpdir = temporary(self.path, folder=True)
            with self._storage():
                if self._ros1:
                    from rosbags.rosbag1 import Writer

                    self._target = self._tmpdir / "out.bag"
                    self._writer = Writer(self._target)
                else:
                    from rosbags.rosbag2 import StoragePlugin, Writer

                    storage = StoragePlugin.SQLITE3 if fmt == "ros2-sqlite3" else StoragePlugin.MCAP
                    self._target = self._tmpdir / "out"
                    self._writer = Writer(self._target, version=9, storage_plugin=storage)
                self._writer.open()
                self._open = True
        except BaseException:
            self.abort()
            raise

    @property
    def types(self) -> dict:
        """The message classes of this log's type store, by ROS 2 name (``pkg/msg/Name``)."""
        return self._ts.types

    @property
    def ros1(self) -> bool:
        """Whether the log is ROS 1 (field names such as CameraInfo's ``K`` differ)."""
        return self._ros1

    def header(self, stamp_ns: int, frame_id: str, topic: str | None = None):
        """A std_msgs/Header stamped ``stamp_ns`` (integer nanoseconds) in ``frame_id``; ROS 1's
        ``seq`` counts the messages of ``topic``."""
        T = self._ts.types
        stamp = T["builtin_interfaces/msg/Time"](
            sec=int(stamp_ns // 1_000_000_000), nanosec=int(stamp_ns % 1_000_000_000)
        )
        if not self._ros1:
            return T["std_msgs/msg/Header"](stamp=stamp, frame_id=frame_id)
        seq = self._seq.get(topic, 0)
        self._seq[topic] = seq + 1
        return T["std_msgs/msg/Header"](seq=seq, stamp=stamp, frame_id=frame_id)

    def write_message(self, topic: str, msgtype: str, log_time_ns: int, msg) -> None:
        """One message of ``msgtype`` (ROS 2 name) on ``topic`` at ``log_time_ns``."""
        with self._storage():
            conn = self._conns.get((topic, msgtype))
            if conn is None:
                conn = self._conns[topic, msgtype] = self._writer.add_connection(topic, msgtype, typestore=self._ts)
            ser = self._ts.serialize_ros1 if self._ros1 else self._ts.serialize_cdr
            self._writer.write(conn, int(log_time_ns), ser(msg, msgtype))

    def uint8_array(self, values, label: str):
        """A std_msgs/UInt8MultiArray of ``values``, one dimension labelled ``label``."""
        T = self._ts.types
        codes = np.asarray(values, dtype=np.uint8)
        dim = T["std_msgs/msg/MultiArrayDimension"](label=label, size=codes.size, stride=codes.size)
        return T[SOURCE_TYPE](layout=T["std_msgs/msg/MultiArrayLayout"](dim=[dim], data_offset=0), data=codes)

    @contextlib.contextmanager
    def _storage(self):
        """Errors of the storage (rosbags, sqlite3, the file system) as an OSError naming the
        output path, not the hidden temporary."""
        try:
            yield
        except FileExistsError:
            raise  # the output itself: a message of ours
        except OSError as e:
            raise _storage_error(self.path, e) from e
        except Exception as e:
            import sqlite3

            from rosbags.rosbag1 import WriterError as Ros1Error
            from rosbags.rosbag2 import WriterError as Ros2Error

            if isinstance(e, (sqlite3.Error, Ros1Error, Ros2Error)):
                raise _storage_error(self.path, e) from e
            raise

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        # Leaving without commit() (or by an exception) leaves nothing behind; after commit()
        # this has nothing left to do.
        self.abort()

    def commit(self) -> Path:
        """Close the log and move it onto the output path: FileExistsError when something
        appeared there meanwhile and not ``overwrite`` (that thing is kept). Returns the path."""
        try:
            with self._storage():
                self._writer.close()
            self._open = False
            src = self._target
            if self.fmt == "mcap":  # a plain file: the storage file of the ROS 2 folder
                src = next(self._target.glob("*.mcap"))
            with self._storage():
                if self.overwrite and os.path.lexists(self.path):
                    self._replace(src)
                else:
                    try:
                        rename_noreplace(src, self.path)
                    except FileExistsError:
                        if not self.overwrite:
                            raise FileExistsError(
                                f"{self.path} appeared while this log was written; it is kept: choose "
                                f"another {self.what} or pass --overwrite"
                            ) from None
                        self._replace(src)
        finally:
            self.abort()
        return self.path

    def _replace(self, src: Path) -> None:
        """Put ``src`` in place of the existing output (a log: :func:`check_replaceable`)."""
        check_replaceable(self.path, self.overwrite, self.fmt, self.what)
        old_is_dir = self.path.is_dir() and not self.path.is_symlink()
        if not old_is_dir and not src.is_dir():
            os.replace(src, self.path)
        elif not exchange(src, self.path):
            # A folder cannot be replaced in one rename: move the old one aside first.
            os.replace(self.path, self._tmpdir / "old")
            os.replace(src, self.path)

    def abort(self) -> None:
        """Drop everything written; nothing appears at the output path."""
        if self._open:
            self._open = False
            with contextlib.suppress(Exception):
                (getattr(self._writer, "abort", None) or self._writer.close)()
        if self._tmpdir is not None:
            shutil.rmtree(self._tmpdir, ignore_errors=True)
            self._tmpdir = None
        self._lock.close()


class ScanWriter(LogWriter):
    """Writes the planner's scans to ``path`` in ``fmt`` (see the module docstring).

    Args:
        path: the output; must not exist unless ``overwrite``.
        fmt: one of :data:`~hsr.io.bag.FORMATS`.
        frame_id: the scan's frame (the robot base).
        range_min, range_max: written into each LaserScan, metres.
        scan_topic, source_topic: the two output topics.
    """

    def __init__(
        self,
        path: str | os.PathLike,
        fmt: str,
        frame_id: str = "base_link",
        range_min: float = DEFAULT_PLANNER.range_min,
        range_max: float = DEFAULT_PLANNER.range_max,
        scan_topic: str = "/hsr/scan",
        source_topic: str = "/hsr/scan_source",
        overwrite: bool = False,
    ) -> None:
        super().__init__(path, fmt, overwrite)
        self.frame_id = frame_id
        self.range_min, self.range_max = float(range_min), float(range_max)
        self.scan_topic, self.source_topic = scan_topic, source_topic
        self.count = 0

    def write(self, stamp_ns: int, log_time_ns: int, ranges: np.ndarray, source: np.ndarray) -> None:
        """One scan: ``ranges`` (n_total,) float32 in slot order, ``source`` uint8 codes;
        header stamp ``stamp_ns``, log time ``log_time_ns`` (nanoseconds)."""
        T = self._ts.types
        header = self.header(stamp_ns, self.frame_id, self.scan_topic)
        r = np.asarray(ranges, dtype=np.float32)
        codes = np.asarray(source, dtype=np.uint8)
        inc = 2.0 * math.pi / r.size
        scan = T[SCAN_TYPE](
            header=header,
            angle_min=0.0,
            angle_max=inc * (r.size - 1),
            angle_increment=inc,
            time_increment=0.0,
            scan_time=0.0,
            range_min=self.range_min,
            range_max=self.range_max,
            ranges=r,
            intensities=codes.astype(np.float32),
        )
        self.write_message(self.scan_topic, SCAN_TYPE, log_time_ns, scan)
        self.write_message(self.source_topic, SOURCE_TYPE, log_time_ns, self.uint8_array(codes, "slot"))
        self.count += 1
