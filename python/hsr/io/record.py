"""``hsr scan --rrd``: a log's conversion as a Rerun recording (hsr.viz), one row per scan.

:class:`ScanRecording` takes, for every scan :func:`hsr.io.scan.convert` writes, the camera
frames it was made from, the 24 ranges and their source codes, and the log's laser scan
matched to it (when there is one), and streams them with hsr.viz's :class:`~hsr.viz.Recorder`
(its stream, file sink and timelines) under the entity paths of a simulator recording
(docs/recording.md), so the same views read both:

- ``world/robot/sensors/cam{k}`` Transform3D: camera k's message frame in the base frame, at
  the first scan and at each scan whose frame's pose differs from the last; ``.../image`` Pinhole (depth input: the first frame's K and size, static);
  ``.../image/depth`` DepthImage, metres, 0 = no return (depth input) or ``.../cloud``
  Points3D in the message frame, no-return points dropped (cloud input): one row per scan.
- ``stages/ranges`` Arrows2D: the 24 ranges at the slot angles, class = source code
  (``stages`` holds the AnnotationContext, ``stages/rings`` the range rings: static);
  ``stages/laser`` Points2D: the matched laser scan, every beam, read as the planner reads a
  laser (no return at range_max, too close at range_min): rows only for matched scans.
- With a policy (``hsr scan --policy``): ``rl/action`` Scalars, the planner's action on the
  scan (rows where it acted); ``rl/action_laser`` Scalars, its action on the matched laser
  scan; ``rl/disagreement`` TextLog at each scan whose two actions differ.

Timelines: ``step`` = the scan's index (the first is 1), ``sim_time`` = its stamp minus the
first scan's, ``episode`` = 0. The file appears complete or not at all: it is written beside
``path`` under a temporary name and renamed when the conversion succeeded.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import numpy as np
import rerun as rr

from hsr._io import _umask, hidden_prefix
from hsr.names import SOURCES

#: scans buffered before they are sent as columns (depth images are most of the memory)
BATCH = 256


def _camera(k: int) -> str:
    return f"world/robot/sensors/cam{k}"


class ScanRecording:
    """A context manager: ``add`` one scan at a time; leaving without an exception renames
    the finished recording onto ``path``, an exception removes it.

    Args:
        path: the ``.rrd`` file.
        extrinsics: per camera, the 4x4 pose of its first message's frame in the base frame.
        slot_angles: the layout's 24 slot angles, radians.
        range_min, range_max: the planner's range band, metres.
        first_frames: per camera, its first frame (a depth frame gives the Pinhole).
    """

    def __init__(self, path, extrinsics, slot_angles, range_min: float, range_max: float, first_frames) -> None:
        from hsr.viz import Recorder

        self.path = Path(path)
        self.slot_angles = np.asarray(slot_angles, np.float64)
        self.range_min, self.range_max = float(range_min), float(range_max)
        self.n_cameras = len(extrinsics)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        fd, self._tmp = tempfile.mkstemp(prefix=hidden_prefix(self.path.name), suffix=".tmp", dir=self.path.parent)
        os.close(fd)
        try:
            self.recorder = Recorder(self._tmp, stages=(), blueprint=False, application_id="hsr scan")
            self._static(extrinsics, first_frames)
        except BaseException:
            os.unlink(self._tmp)
            raise
        self.scans = 0
        self._t0 = None
        self._rows: list = []
        self._first_extrinsics = [np.asarray(e, np.float64) for e in extrinsics]
        self._sent_extrinsics: list = [None] * self.n_cameras  #: per camera, the last pose sent

    def _static(self, extrinsics, first_frames) -> None:
        from hsr.viz.loggers.sensors import CLOUD_COLOR
        from hsr.viz.loggers.stages import LASER_COLOR, range_rings

        sink = self.recorder.sink
        sink.log("stages", rr.AnnotationContext([(s.code, s.name, s.color) for s in SOURCES]), static=True)
        for ring in range_rings(self.range_max):
            sink.log("stages/rings", ring, static=True)
        sink.later("stages/ranges", rr.Arrows2D.from_fields(show_labels=False))
        sink.later("stages/laser", rr.Points2D.from_fields(radii=0.05, colors=LASER_COLOR, draw_order=30.0))
        for k, f in enumerate(first_frames):
            if hasattr(f, "intrinsics"):  # a depth frame
                fx, fy, cx, cy = f.intrinsics
                h, w = f.depth.shape
                sink.log(
                    f"{_camera(k)}/image",
                    rr.Pinhole(
                        image_from_camera=[[fx, 0, cx + 0.5], [0, fy, cy + 0.5], [0, 0, 1]],
                        resolution=[w, h],
                        camera_xyz=rr.ViewCoordinates.RDF,
                        image_plane_distance=0.25,
                    ),
                    static=True,
                )
                sink.later(
                    f"{_camera(k)}/image/depth",
                    rr.DepthImage.from_fields(meter=1.0, colormap="turbo", depth_range=(0.0, self.range_max)),
                )
            else:
                sink.later(f"{_camera(k)}/cloud", rr.Points3D.from_fields(radii=0.008, colors=CLOUD_COLOR))

    @property
    def counts(self) -> dict[str, int]:
        """Rows sent per entity path."""
        return self.recorder.counts

    def add(self, stamp: float, frames, ranges, source, laser=None, extrinsics=None, actions=None) -> None:
        """One scan: its frames (one per camera, in camera order), ranges and source codes
        (24 each), the matched :class:`~hsr.io.frames.LaserFrame` or None, per camera
        the 4x4 pose of its frame's message frame (None: the first frames'), and the
        planner's (camera action, laser action or None) or None (no action)."""
        frames = sorted(frames, key=lambda f: f.camera)
        if self._t0 is None:
            self._t0 = stamp
        self.scans += 1
        extr = self._first_extrinsics if extrinsics is None else [np.asarray(e, np.float64) for e in extrinsics]
        self._rows.append(
            (
                self.scans,
                stamp - self._t0,
                frames,
                np.asarray(ranges, np.float64),
                np.asarray(source),
                laser,
                extr,
                actions,
            )
        )
        if len(self._rows) >= BATCH:
            self._flush()

    def _times(self, rows):
        from hsr.viz._sink import Times

        return Times(
            len(rows),
            [
                rr.TimeColumn("step", sequence=np.array([r[0] for r in rows], np.int64)),
                rr.TimeColumn("sim_time", duration=np.array([r[1] for r in rows], np.float64)),
                rr.TimeColumn("episode", sequence=np.zeros(len(rows), np.int64)),
            ],
        )

    def _flush(self) -> None:
        from hsr.viz._columns import top_down

        rows, self._rows = self._rows, []
        if not rows:
            return
        send, n = self.recorder.sink.send, len(self.slot_angles)
        ranges = np.stack([r[3] for r in rows])
        source = np.stack([r[4] for r in rows]).astype(np.uint16)
        send(
            "stages/ranges",
            self._times(rows),
            rr.Arrows2D.columns(
                vectors=top_down(ranges, self.slot_angles).reshape(-1, 2), class_ids=source.reshape(-1)
            ).partition(np.full(len(rows), n)),
        )
        with_laser = [r for r in rows if r[5] is not None]
        if with_laser:
            pts = []
            for r in with_laser:
                lz = np.asarray(r[5].ranges, np.float64)
                lz = np.clip(np.where(np.isnan(lz), self.range_max, lz), self.range_min, self.range_max)
                pts.append(top_down(lz[None], np.asarray(r[5].angles, np.float64))[0])
            send(
                "stages/laser",
                self._times(with_laser),
                rr.Points2D.columns(positions=np.concatenate(pts)).partition([len(p) for p in pts]),
            )
        self._actions(rows)
        for k in range(self.n_cameras):
            self._transforms(rows, k)
            if hasattr(rows[0][2][k], "depth"):
                self._depths(rows, k)
            else:
                self._clouds(rows, k)

    def _actions(self, rows) -> None:
        """The planner's actions: on the scan, on the laser, and where the two differ."""
        send = self.recorder.sink.send
        acted = [r for r in rows if r[7] is not None]
        if acted:
            send("rl/action", self._times(acted), rr.Scalars.columns(scalars=[float(r[7][0]) for r in acted]))
        laser = [r for r in acted if r[7][1] is not None]
        if laser:
            send("rl/action_laser", self._times(laser), rr.Scalars.columns(scalars=[float(r[7][1]) for r in laser]))
        differ = [r for r in laser if r[7][0] != r[7][1]]
        if differ:
            send(
                "rl/disagreement",
                self._times(differ),
                rr.TextLog.columns(
                    text=[f"camera: action {r[7][0]}, laser: action {r[7][1]}" for r in differ],
                    level=["WARN"] * len(differ),
                ),
            )

    def _transforms(self, rows, k: int) -> None:
        """Camera k's pose at the rows where it differs from the last one sent."""
        changed = []
        for r in rows:
            e = r[6][k]
            if self._sent_extrinsics[k] is None or not np.array_equal(e, self._sent_extrinsics[k]):
                changed.append(r)
                self._sent_extrinsics[k] = e
        if changed:
            e = np.stack([r[6][k] for r in changed])
            self.recorder.sink.send(
                _camera(k),
                self._times(changed),
                rr.Transform3D.columns(translation=e[:, :3, 3], mat3x3=e[:, :3, :3]),
            )

    def _depths(self, rows, k: int) -> None:
        # Runs of one image size (a CameraInfo may change the size mid-log): one call each.
        start = 0
        for i in range(1, len(rows) + 1):
            if i == len(rows) or rows[i][2][k].depth.shape != rows[start][2][k].depth.shape:
                run = rows[start:i]
                buf = np.stack([r[2][k].depth.astype(np.float32) * np.float32(r[2][k].depth_scale) for r in run])
                buf[~np.isfinite(buf) | (buf < 0)] = 0.0  # Rerun: 0 = no depth (NaN, +-inf, uint16 0)
                h, w = buf.shape[1:]
                fmt = rr.components.ImageFormat(width=w, height=h, color_model="L", channel_datatype="F32")
                self.recorder.sink.send(
                    f"{_camera(k)}/image/depth",
                    self._times(run),
                    rr.DepthImage.columns(buffer=buf.view(np.uint8).reshape(len(run), -1), format=[fmt] * len(run)),
                )
                start = i

    def _clouds(self, rows, k: int) -> None:
        pts = [np.asarray(r[2][k].points, np.float32).reshape(-1, 3) for r in rows]
        pts = [p[np.isfinite(p).all(axis=1)] for p in pts]
        self.recorder.sink.send(
            f"{_camera(k)}/cloud",
            self._times(rows),
            rr.Points3D.columns(positions=np.concatenate(pts)).partition([len(p) for p in pts]),
        )

    def __enter__(self) -> ScanRecording:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        try:
            if exc_type is None:
                self._flush()
            self.recorder.close()
            if exc_type is None:
                os.chmod(self._tmp, 0o666 & ~_umask())
                os.replace(self._tmp, self.path)
        finally:
            if os.path.exists(self._tmp):
                os.unlink(self._tmp)
