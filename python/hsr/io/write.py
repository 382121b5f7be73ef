"""Writing the planner's scan to a log, complete or not at all.

:class:`ScanWriter` writes ``sensor_msgs/LaserScan`` on ``scan_topic`` and the per-slot
source codes (:class:`hsr.Source`) as ``std_msgs/UInt8MultiArray`` on ``source_topic``, in
any of :data:`~hsr.io.bag.FORMATS`. The log is built in a temporary sibling of the output
and renamed onto it only by :meth:`ScanWriter.commit`; an error, or leaving the ``with``
block by an exception, removes the temporary and leaves nothing at the output path.
"""

from __future__ import annotations

import contextlib
import math
import os
import shutil
import tempfile
from pathlib import Path

import numpy as np

from hsr.io.bag import FORMATS, require_rosbags
from hsr.layout import DEFAULT_PLANNER

__all__ = ["ScanWriter", "output_format"]

#: The planner's scan is a 24-slot laser: slot k read as the beam at k * 360/24 degrees.
SCAN_TYPE, SOURCE_TYPE = "sensor_msgs/msg/LaserScan", "std_msgs/msg/UInt8MultiArray"


def output_format(output: str | os.PathLike, input_format: str) -> str:
    """The format to write ``output`` in: named by its suffix (``.bag`` ROS 1, ``.mcap``
    plain MCAP), else the input's (a ROS 2 folder keeps the input's storage; a suffixless
    output of a ``.bag`` or ``.mcap`` input is a ROS 2 folder of the matching storage)."""
    suffix = Path(output).suffix
    if suffix == ".bag":
        return "ros1"
    if suffix == ".mcap":
        return "mcap"
    if input_format in ("ros2-sqlite3", "ros2-mcap"):
        return input_format
    return "ros2-mcap" if input_format == "mcap" else "ros2-sqlite3"


class ScanWriter:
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
        require_rosbags()
        from rosbags.typesys import Stores, get_typestore

        if fmt not in FORMATS:
            raise ValueError(f"fmt must be one of {FORMATS}, got {fmt!r}")
        self.path = Path(path)
        if self.path.exists() and not overwrite:
            raise FileExistsError(f"{self.path} exists; choose another output or pass overwrite")
        self.fmt = fmt
        self.frame_id = frame_id
        self.range_min, self.range_max = float(range_min), float(range_max)
        self.count = 0
        self._ros1 = fmt == "ros1"
        self._ts = get_typestore(Stores.ROS1_NOETIC if self._ros1 else Stores.LATEST)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._tmpdir = Path(tempfile.mkdtemp(prefix=f".{self.path.name}.", suffix=".tmp", dir=self.path.parent))
        if self._ros1:
            from rosbags.rosbag1 import Writer

            self._target = self._tmpdir / "out.bag"
            self._writer = Writer(self._target)
        else:
            from rosbags.rosbag2 import StoragePlugin, Writer

            storage = StoragePlugin.SQLITE3 if fmt == "ros2-sqlite3" else StoragePlugin.MCAP
            self._target = self._tmpdir / "out"
            self._writer = Writer(self._target, version=9, storage_plugin=storage)
        try:
            self._writer.open()
            self._scan_conn = self._writer.add_connection(scan_topic, SCAN_TYPE, typestore=self._ts)
            self._source_conn = self._writer.add_connection(source_topic, SOURCE_TYPE, typestore=self._ts)
        except BaseException:
            self.abort()
            raise
        self._open = True

    def __enter__(self) -> ScanWriter:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is not None or getattr(self, "_open", False):
            # Leaving without commit() (or by an exception) leaves nothing behind.
            self.abort()

    def write(self, stamp_ns: int, log_time_ns: int, ranges: np.ndarray, source: np.ndarray) -> None:
        """One scan: ``ranges`` (n_total,) float32 in slot order, ``source`` uint8 codes;
        header stamp ``stamp_ns``, log time ``log_time_ns`` (nanoseconds)."""
        T = self._ts.types
        stamp = T["builtin_interfaces/msg/Time"](
            sec=int(stamp_ns // 1_000_000_000), nanosec=int(stamp_ns % 1_000_000_000)
        )
        header = (
            T["std_msgs/msg/Header"](seq=self.count, stamp=stamp, frame_id=self.frame_id)
            if self._ros1
            else T["std_msgs/msg/Header"](stamp=stamp, frame_id=self.frame_id)
        )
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
        dim = T["std_msgs/msg/MultiArrayDimension"](label="slot", size=codes.size, stride=codes.size)
        src = T[SOURCE_TYPE](layout=T["std_msgs/msg/MultiArrayLayout"](dim=[dim], data_offset=0), data=codes)
        ser = self._ts.serialize_ros1 if self._ros1 else self._ts.serialize_cdr
        self._writer.write(self._scan_conn, int(log_time_ns), ser(scan, SCAN_TYPE))
        self._writer.write(self._source_conn, int(log_time_ns), ser(src, SOURCE_TYPE))
        self.count += 1

    def commit(self) -> Path:
        """Close the log and move it onto the output path (replacing it when overwrite was
        asked). Returns the path."""
        self._writer.close()
        self._open = False
        src = self._target
        if self.fmt == "mcap":  # a plain file: the storage file of the ROS 2 folder
            src = next(self._target.glob("*.mcap"))
        try:
            if self.path.is_dir() and not self.path.is_symlink():
                # A folder cannot be replaced in one rename: move the old one aside first.
                os.replace(self.path, self._tmpdir / "old")
            os.replace(src, self.path)
        finally:
            shutil.rmtree(self._tmpdir, ignore_errors=True)
        return self.path

    def abort(self) -> None:
        """Drop everything written; nothing appears at the output path."""
        self._open = False
        with contextlib.suppress(Exception):
            (getattr(self._writer, "abort", None) or self._writer.close)()
        shutil.rmtree(self._tmpdir, ignore_errors=True)
