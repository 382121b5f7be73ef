"""Pipeline: one sensor's whole chain, cloud(s) + motion -> the planner's ranges.

homogenize (one Homogenizer per camera, each with its own extrinsic) -> merge (the smallest
range per beam, for a rig of several cameras) -> ``layout.sort`` -> ``estimator.step``.
A rig's cameras are paired first by :class:`~hsr.sync.ApproximateTimeSync` (``push``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from hsr.estimator import Estimator
from hsr.homogenize import Homogenizer
from hsr.layout import Layout, make_layout

__all__ = ["Pipeline"]


def _band(kw: dict) -> dict:
    """The range band among a factory's keyword arguments, for the layout it builds."""
    return {k: kw[k] for k in ("range_min", "range_max") if kw.get(k) is not None}


class Pipeline:
    """Owns a sensor's homogenizer(s), layout, synchronizer (rigs) and estimator.

    Args:
        layout: where the beams go (``PaperLayout`` / ``AlignedLayout``).
        extrinsics: one 4x4 camera pose in the robot base frame per camera (None = identity).
        estimator: ``"reproject"`` or ``"paper"``.
        min_height, max_height: the band of robot-frame z kept by homogenization, metres.
        range_min, range_max: the planner's range band, metres; None (default): the
            layout's (``layout.range_min``, ``layout.range_max``), which must agree if given.
        queue_size, max_interval, inter_message_lower_bound: the synchronizer's, for rigs of
            several cameras (see :class:`~hsr.sync.ApproximateTimeSync`).
        n_threads: homogenization threads per camera.
        estimator_options: passed to :class:`~hsr.estimator.Estimator` (e.g. ``max_age``).
    """

    def __init__(
        self,
        layout: Layout,
        extrinsics: Sequence[np.ndarray | None] = (None,),
        estimator: str = "reproject",
        min_height: float = -math.inf,
        max_height: float = math.inf,
        range_min: float | None = None,
        range_max: float | None = None,
        queue_size: int = 10,
        max_interval: float = math.inf,
        inter_message_lower_bound: float | Sequence[float] | None = None,
        n_threads: int = 1,
        **estimator_options: float,
    ) -> None:
        if not isinstance(layout, Layout):
            raise TypeError(f"layout must be a hsr Layout, got {type(layout).__name__}")
        if isinstance(extrinsics, np.ndarray) and extrinsics.ndim == 2:
            extrinsics = (extrinsics,)
        extrinsics = tuple(extrinsics)
        if not extrinsics:
            raise ValueError("extrinsics must name at least one camera")
        self.layout = layout
        self.homogenizers = tuple(
            Homogenizer(layout.scan_spec, e, min_height, max_height, n_threads) for e in extrinsics
        )
        self.estimator = Estimator(layout, estimator, range_min, range_max, **estimator_options)
        self.sync = None
        if len(extrinsics) > 1:
            from hsr.sync import ApproximateTimeSync

            self.sync = ApproximateTimeSync(
                len(extrinsics), queue_size, max_interval,
                inter_message_lower_bound=inter_message_lower_bound,
            )

    @classmethod
    def camera(
        cls, fov_deg: float, extrinsic: np.ndarray | None = None, layout: str = "paper", **kw
    ) -> Pipeline:
        """One camera of ``fov_deg`` degrees; ``layout`` is ``"paper"`` or ``"aligned"``; the
        layout is built with ``range_min``/``range_max`` when given."""
        return cls(make_layout(layout, fov_deg, **_band(kw)), (extrinsic,), **kw)

    @classmethod
    def rig360(
        cls, front: np.ndarray, back: np.ndarray, layout: str = "paper", **kw
    ) -> Pipeline:
        """Two 180-degree cameras (front, back), merged into one full circle."""
        return cls(make_layout(layout, 360.0, **_band(kw)), (front, back), **kw)

    @property
    def n_cameras(self) -> int:
        return len(self.homogenizers)

    def scan(self, clouds: np.ndarray | Sequence[np.ndarray]) -> np.ndarray:
        """Homogenize and merge: (n_beams,) float32 in ``layout.scan_spec``, +inf = no return."""
        if isinstance(clouds, np.ndarray):
            clouds = (clouds,)
        clouds = tuple(clouds)
        if len(clouds) != self.n_cameras:
            raise ValueError(f"clouds must hold {self.n_cameras} cloud(s), got {len(clouds)}")
        scans = [h(c) for h, c in zip(self.homogenizers, clouds)]
        return scans[0] if len(scans) == 1 else np.minimum.reduce(scans)

    def scan_depth(
        self,
        depths: np.ndarray | Sequence[np.ndarray],
        intrinsics: Sequence[float] | Sequence[Sequence[float]],
        depth_scale: float = 1.0,
        footprint: bool = True,
    ) -> np.ndarray:
        """``scan`` from depth images: one (H, W) image and one (fx, fy, cx, cy) per camera."""
        if isinstance(depths, np.ndarray):
            depths = (depths,)
        depths = tuple(depths)
        if len(intrinsics) == 4 and all(np.isscalar(v) for v in intrinsics):
            intrinsics = (intrinsics,) * len(depths)
        if len(depths) != self.n_cameras or len(intrinsics) != self.n_cameras:
            raise ValueError(f"depths and intrinsics must hold {self.n_cameras} entries each")
        scans = [
            h.from_depth(d, *k, depth_scale=depth_scale, footprint=footprint)
            for h, d, k in zip(self.homogenizers, depths, intrinsics)
        ]
        return scans[0] if len(scans) == 1 else np.minimum.reduce(scans)

    def step_depth(
        self,
        depths: np.ndarray | Sequence[np.ndarray],
        intrinsics: Sequence[float] | Sequence[Sequence[float]],
        dx: float,
        dy: float,
        dtheta: float,
        depth_scale: float = 1.0,
        footprint: bool = True,
    ) -> tuple[np.ndarray, np.ndarray]:
        """``step`` from depth images (see :meth:`Homogenizer.from_depth`)."""
        x = self.scan_depth(depths, intrinsics, depth_scale, footprint)
        return self.estimator.step(self.layout.sort(x), dx, dy, dtheta)

    def __call__(
        self, clouds: np.ndarray | Sequence[np.ndarray], dx: float, dy: float, dtheta: float
    ) -> tuple[np.ndarray, np.ndarray]:
        """Cloud(s) in the camera frame(s) + motion since the last step -> (ranges, source)."""
        return self.estimator.step(self.layout.sort(self.scan(clouds)), dx, dy, dtheta)

    step = __call__

    def push(self, camera: int, stamp: float, cloud: np.ndarray) -> list[tuple[float, tuple]]:
        """Rigs: queue one camera's cloud; returns the synchronized sets it completed, oldest
        first, each as (mean stamp, clouds in camera order), ready for ``step``."""
        if self.sync is None:
            raise ValueError("push is for rigs of several cameras; call step(cloud, ...) instead")
        out = []
        for s in self.sync.push(camera, stamp, cloud):
            stamps = [m[0] for m in s]
            out.append((float(np.mean(stamps)), tuple(m[1] for m in s)))
        return out

    def reset(self) -> None:
        """Forget the estimator's memory and the synchronizer's queues (a new episode)."""
        self.estimator.reset()
        if self.sync is not None:
            self.sync.reset()
