"""``world/robot/sensors/*``: the laser's points, each camera's mount, pinhole, depth images
and cloud (the step traces' images and clouds)."""

from __future__ import annotations

import numpy as np
import rerun as rr

from hsr.viz._columns import Batch, stack
from hsr.viz._envview import EnvView
from hsr.viz._sink import Sink

LASER_POINT_COLOR = (255, 60, 60)
CLOUD_COLOR = (80, 220, 120)


def _camera(k: int) -> str:
    return f"world/robot/sensors/cam{k}"


class SensorsLogger:
    pending = 0  #: rows buffered here (none: it sends from the recorder's batches)

    def __init__(self, sink: Sink) -> None:
        self.sink = sink

    def attach(self, view: EnvView, seen: dict) -> None:
        sink = self.sink
        sink.later("world/robot/sensors/laser", rr.Points3D.from_fields(radii=0.015, colors=LASER_POINT_COLOR))
        # A camera's mount, intrinsics and image format are logged once per attached
        # environment at its first step (not static): runs of different cameras can follow
        # one another in one recording (hsr demo).
        for k, sc in enumerate(view.sub_cameras):
            e = np.asarray(sc.extrinsic, np.float64)
            sink.log(_camera(k), rr.Transform3D(translation=e[:3, 3], mat3x3=e[:3, :3]))
            sink.log(
                f"{_camera(k)}/image",
                rr.Pinhole(
                    image_from_camera=[[sc.fx, 0, sc.cx + 0.5], [0, sc.fy, sc.cy + 0.5], [0, 0, 1]],
                    resolution=[sc.width, sc.height],
                    camera_xyz=rr.ViewCoordinates.RDF,
                    image_plane_distance=0.25,
                ),
            )
            sink.later(
                f"{_camera(k)}/image/depth",
                rr.DepthImage.from_fields(meter=1.0, colormap="turbo", depth_range=(0.0, view.range_max)),
            )
            sink.later(f"{_camera(k)}/cloud", rr.Points3D.from_fields(radii=0.008, colors=CLOUD_COLOR))
        # Sub-cameras of an earlier environment that this one lacks: cleared.
        for k in range(len(view.sub_cameras), seen["cameras"]):
            sink.log(_camera(k), rr.Clear(recursive=True))

    def flush(self, b: Batch, view: EnvView) -> None:
        c = b.columns
        if "laser360" in c:
            r, a = c["laser360"].astype(np.float64), view.laser_angles_360
        else:
            r, a = c["laser"].astype(np.float64), view.laser_angles
        k = r.shape[1]
        pts = np.empty((b.n, k, 3), np.float32)
        pts[..., 0] = r * np.cos(a)
        pts[..., 1] = r * np.sin(a)
        pts[..., 2] = view.laser_height
        self.sink.send(
            "world/robot/sensors/laser",
            b.times,
            rr.Points3D.columns(positions=pts.reshape(-1, 3)).partition(np.full(b.n, k)),
        )
        for k in range(len(view.sub_cameras)):
            self._depths(b, k)
            self._cloud(b, k)

    def _depths(self, b: Batch, k: int) -> None:
        """Every image camera ``k`` captured in the batch (a rig's camera: not every step)."""
        steps, episodes, images = [], [], []
        for s, e, t in zip(b.steps.tolist(), b.episodes.tolist(), b.traces):
            for cam, d in t.depths if t is not None else ():
                if cam == k:
                    steps.append(s), episodes.append(e), images.append(d)
        if not images:
            return
        buf = stack(images).astype(np.float32, copy=False)
        buf = np.where(np.isnan(buf), np.float32(0.0), buf)  # Rerun: 0 = no depth
        h, w = buf.shape[1:]
        # The format travels with each image: cameras of different resolutions can follow one
        # another in a recording.
        fmt = rr.components.ImageFormat(width=w, height=h, color_model="L", channel_datatype="F32")
        self.sink.send(
            f"{_camera(k)}/image/depth",
            self.sink.times(steps, episodes),
            rr.DepthImage.columns(buffer=buf.view(np.uint8).reshape(len(images), -1), format=[fmt] * len(images)),
        )

    def _cloud(self, b: Batch, k: int) -> None:
        """Camera ``k``'s cloud at every step the pipeline stepped on (its trace's clouds)."""
        rows = [i for i, t in enumerate(b.traces) if t is not None and t.clouds is not None]
        if not rows:
            return
        # Organized clouds of one sub-camera share a shape: one mask for the batch.
        cl = stack([b.traces[i].clouds[k] for i in rows]).astype(np.float32, copy=False)
        cl = cl.reshape(len(rows), -1, 3)
        # A no-return pixel is NaN in all three coordinates (depth_to_points): test z.
        # (np.compress: several times faster than boolean indexing here.)
        ok = ~np.isnan(cl[:, :, 2])
        pts = np.compress(ok.reshape(-1), cl.reshape(-1, 3), axis=0)
        t = self.sink.times(b.steps[rows], b.episodes[rows])
        self.sink.send(f"{_camera(k)}/cloud", t, rr.Points3D.columns(positions=pts).partition(ok.sum(axis=1)))
