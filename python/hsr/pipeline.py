"""Pipeline: one sensor's whole chain, cloud(s) + motion -> the planner's ranges.

homogenize (one Homogenizer per camera, each with its own extrinsic) -> merge (the smallest
range per beam, for a rig of several cameras) -> ``layout.sort`` -> ``estimator.step``. With
the ``map`` estimator each frame is also homogenized into a dense scan for the map
(``map_beam_spacing``), handed to ``estimator.observe`` before the step.
A rig's cameras are paired first by :class:`~hsr.sync.ApproximateTimeSync` (``push`` /
``push_depth``). Every step method takes an optional :class:`~hsr.trace.StepTrace` that it
fills with what the step produced (X, Y, the clouds, the synchronized sets); see docs/design.md.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from hsr._checks import finite, positive
from hsr.estimator import Estimator
from hsr.homogenize import Homogenizer, depth_to_points
from hsr.layout import Layout, make_layout
from hsr.names import DEFAULT_APERTURE, DEFAULT_ESTIMATOR, DEFAULT_LAYOUT, DEFAULT_MARK_UNSEEN
from hsr.scan_spec import ScanSpec
from hsr.trace import StepTrace

__all__ = ["Pipeline", "MAP_BEAM_SPACING"]

#: The default beam spacing of the map's dense scan: one beam per degree, radians.
MAP_BEAM_SPACING = math.radians(1.0)
#: The finest spacing accepted (3600 beams round the circle), radians.
_MIN_MAP_BEAM_SPACING = math.radians(0.1)


def _band(kw: dict) -> dict:
    """The range band among a factory's keyword arguments, for the layout it builds."""
    return {k: kw[k] for k in ("range_min", "range_max") if kw.get(k) is not None}


def _merge(scans: list[np.ndarray]) -> np.ndarray:
    """The cameras' scans into one: the nearest range per beam. A beam one camera cannot see
    (NaN, ``mark_unseen``) takes the others' reading (``fmin`` skips NaN); NaN only when no
    camera sees it."""
    return scans[0] if len(scans) == 1 else np.fmin.reduce(scans)


class Pipeline:
    """Owns a sensor's homogenizer(s), layout, synchronizer (rigs) and estimator.

    Args:
        layout: where the beams go (``PaperLayout`` / ``AlignedLayout``).
        extrinsics: one 4x4 camera pose in the robot base frame per camera (None = identity).
        estimator: one of :data:`hsr.names.ESTIMATORS` (``"paper"``: Algorithms 1-3).
        min_height, max_height: the band of robot-frame z kept by homogenization, metres.
        range_min, range_max: the planner's range band, metres; None (default): the
            layout's (``layout.range_min``, ``layout.range_max``), which must agree if given.
        queue_size, max_interval, inter_message_lower_bound: the synchronizer's, for rigs of
            several cameras (see :class:`~hsr.sync.ApproximateTimeSync`).
        n_threads: homogenization threads per camera.
        aperture, mark_unseen: every camera's :class:`~hsr.homogenize.Homogenizer` options
            (ray-like beams, radians; beams mostly outside the view read NaN = unknown, handed
            to the estimator). Defaults: ``hsr.names.DEFAULT``'s (1 degree, marked); None and
            False are the paper's reading (whole bin, nothing marked).
        min_depth: the homogenizers' too-close state (see :class:`~hsr.homogenize.Homogenizer`);
            None (default): off.
        map_beam_spacing: ``estimator="map"`` only (ignored by the others, which then compute
            exactly what they compute without it): each frame is also homogenized into a scan
            of the full circle with one beam per ``map_beam_spacing`` radians (1 degree by
            default; rounded down to divide the circle; whole bins; beams outside a camera's
            view unknown, and so are the no-return beams between a view's edge and its first
            return), which the map learns from (``Estimator.observe``) instead of the step's
            few measured slots. (The layout's beams X would teach it nothing more: they are
            the measured slots, one beam per slot at its angle.) None: the map learns from the
            measured slots alone. Depth images use the pixel footprint there only when the
            camera's columns are farther apart than the beams (it is costly at fine beams);
            the cloud path has none: give clouds at least one point per beam across the view,
            or an empty beam in it reads "free to range_max".
        estimator_options: passed to :class:`~hsr.estimator.Estimator` (e.g. ``max_age``).
    """

    def __init__(
        self,
        layout: Layout,
        extrinsics: Sequence[np.ndarray | None] = (None,),
        estimator: str = DEFAULT_ESTIMATOR,
        min_height: float = -math.inf,
        max_height: float = math.inf,
        range_min: float | None = None,
        range_max: float | None = None,
        queue_size: int = 10,
        max_interval: float = math.inf,
        inter_message_lower_bound: float | Sequence[float] | None = None,
        n_threads: int = 1,
        aperture: float | None = DEFAULT_APERTURE,
        mark_unseen: bool = DEFAULT_MARK_UNSEEN,
        min_depth: float | None = None,
        map_beam_spacing: float | None = MAP_BEAM_SPACING,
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
            Homogenizer(
                layout.scan_spec,
                e,
                min_height,
                max_height,
                n_threads,
                aperture=aperture,
                mark_unseen=mark_unseen,
                min_depth=min_depth,
            )
            for e in extrinsics
        )
        self.estimator = Estimator(layout, estimator, range_min, range_max, **estimator_options)
        #: map: the dense scan's homogenizers (one per camera) and its beam angles; None: none
        self.map_homogenizers: tuple[Homogenizer, ...] | None = None
        self.map_beam_angles: np.ndarray | None = None
        if map_beam_spacing is not None:
            spacing = positive(map_beam_spacing, "map_beam_spacing")
            if spacing < _MIN_MAP_BEAM_SPACING:
                raise ValueError(
                    f"map_beam_spacing must be >= {_MIN_MAP_BEAM_SPACING:.6g} rad (0.1 degree), got {spacing}"
                )
            if self.estimator.method == "map":
                n = math.ceil(2 * math.pi / spacing - 1e-9)
                inc = 2 * math.pi / n
                s = layout.scan_spec
                spec = ScanSpec(-math.pi, math.pi - inc, inc, s.range_min, s.range_max)
                # Whole bins, and beams outside the view unknown: a beam the camera cannot
                # see must not read "free to range_max" in the map.
                self.map_homogenizers = tuple(
                    Homogenizer(spec, e, min_height, max_height, n_threads, min_depth=min_depth, mark_unseen=True)
                    for e in extrinsics
                )
                self.map_beam_angles = np.asarray(spec.angles())
                self._map_spacing = inc
                self._map_coarse = [(None, True)] * len(extrinsics)
        self.sync = None
        if len(extrinsics) > 1:
            from hsr.sync import ApproximateTimeSync

            self.sync = ApproximateTimeSync(
                len(extrinsics),
                queue_size,
                max_interval,
                inter_message_lower_bound=inter_message_lower_bound,
            )

    @classmethod
    def camera(
        cls, fov_deg: float, extrinsic: np.ndarray | None = None, layout: str = DEFAULT_LAYOUT, **kw
    ) -> Pipeline:
        """One camera of ``fov_deg`` degrees; ``layout`` is ``"paper"`` or ``"aligned"``; the
        layout is built with ``range_min``/``range_max`` when given. The defaults are
        ``hsr.names.DEFAULT``; ``Pipeline.camera(90, **hsr.names.SETUPS["paper"]._asdict())``
        is the paper's reading."""
        return cls(make_layout(layout, fov_deg, **_band(kw)), (extrinsic,), **kw)

    @classmethod
    def rig360(cls, front: np.ndarray, back: np.ndarray, layout: str = DEFAULT_LAYOUT, **kw) -> Pipeline:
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
        return _merge([h(c) for h, c in zip(self.homogenizers, clouds)])

    def scan_depth(
        self,
        depths: np.ndarray | Sequence[np.ndarray],
        intrinsics: Sequence[float] | Sequence[Sequence[float]],
        depth_scale: float = 1.0,
        footprint: bool = True,
    ) -> np.ndarray:
        """``scan`` from depth images: one (H, W) image and one (fx, fy, cx, cy) per camera."""
        depths, intrinsics = self._depth_inputs(depths, intrinsics)
        scans = [
            h.from_depth(d, *k, depth_scale=depth_scale, footprint=footprint)
            for h, d, k in zip(self.homogenizers, depths, intrinsics)
        ]
        return _merge(scans)

    def step_depth(
        self,
        depths: np.ndarray | Sequence[np.ndarray],
        intrinsics: Sequence[float] | Sequence[Sequence[float]],
        dx: float,
        dy: float,
        dtheta: float,
        depth_scale: float = 1.0,
        footprint: bool = True,
        trace: StepTrace | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """``step`` from depth images (see :meth:`Homogenizer.from_depth`). With ``trace``, it
        also gets the clouds of the images (built only then: the planner does not need them)."""
        x = self.scan_depth(depths, intrinsics, depth_scale, footprint)
        if trace is not None or self.map_homogenizers is not None:
            depths, intrinsics = self._depth_inputs(depths, intrinsics)
        if trace is not None:
            trace.clouds = tuple(depth_to_points(d, *k, depth_scale=depth_scale) for d, k in zip(depths, intrinsics))
        if self.map_homogenizers is not None:
            self._observe(dx, dy, dtheta, self._map_depth_scans(depths, intrinsics, depth_scale, footprint))
        return self._estimate(x, dx, dy, dtheta, trace)

    def _map_depth_scans(self, depths, intrinsics, depth_scale, footprint) -> list[np.ndarray]:
        """map: each image's dense scan. The pixel footprint costs much at fine beams (most
        pixels lie near a beam's edge), so it is used only for a camera whose pixel columns are
        farther apart than the beams (where some beams would get no pixel centre)."""
        scans = []
        for i, (h, d, k) in enumerate(zip(self.map_homogenizers, depths, intrinsics)):
            key = (np.shape(d), tuple(map(float, k)))
            if self._map_coarse[i][0] != key:  # one image size and intrinsics per camera kept
                coarse = _widest_column_gap(h.extrinsic, key[0], key[1]) >= _COARSE * self._map_spacing
                self._map_coarse[i] = (key, coarse)
            fp = footprint and self._map_coarse[i][1]
            scans.append(h.from_depth(d, *k, depth_scale=depth_scale, footprint=fp))
        return scans

    def __call__(
        self,
        clouds: np.ndarray | Sequence[np.ndarray],
        dx: float,
        dy: float,
        dtheta: float,
        trace: StepTrace | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Cloud(s) in the camera frame(s) + motion since the last step -> (ranges, source)."""
        x = self.scan(clouds)
        clouds = (clouds,) if isinstance(clouds, np.ndarray) else tuple(clouds)
        if trace is not None:
            trace.clouds = clouds
        if self.map_homogenizers is not None:
            self._observe(dx, dy, dtheta, [h(c) for h, c in zip(self.map_homogenizers, clouds)])
        return self._estimate(x, dx, dy, dtheta, trace)

    step = __call__

    def _observe(self, dx, dy, dtheta, scans: list[np.ndarray]) -> None:
        """map: the cameras' dense scans, their views' edges trimmed, merged, to the map for the
        coming step. The motion is checked first (as the step checks it): a step refused after
        its beams were observed would leave them to the next frame's step."""
        for v, name in ((dx, "dx"), (dy, "dy"), (dtheta, "dtheta")):
            finite(v, name)
        self.estimator.observe(self.map_beam_angles, _merge([_trim_view_edges(x) for x in scans]))

    def _estimate(self, x, dx, dy, dtheta, trace: StepTrace | None):
        """sort -> estimate: the part of a step both input kinds share."""
        y = self.layout.sort(x)
        if trace is not None:
            trace.x, trace.y, trace.stepped = x, y, True
        out = self.estimator.step(y, dx, dy, dtheta)
        if trace is not None:
            trace.confidence = self.estimator.confidence
            if self.estimator.method == "map":
                trace.map_occupied = _occupied_cells(self.estimator)
        return out

    def _depth_inputs(self, depths, intrinsics) -> tuple[tuple, tuple]:
        if isinstance(depths, np.ndarray):
            depths = (depths,)
        depths = tuple(depths)
        if len(intrinsics) == 4 and all(np.isscalar(v) for v in intrinsics):
            intrinsics = (intrinsics,) * len(depths)
        if len(depths) != self.n_cameras or len(intrinsics) != self.n_cameras:
            raise ValueError(f"depths and intrinsics must hold {self.n_cameras} entries each")
        return depths, tuple(intrinsics)

    def push(
        self, camera: int, stamp: float, cloud: np.ndarray, trace: StepTrace | None = None
    ) -> list[tuple[float, tuple]]:
        """Rigs: queue one camera's cloud ((P, 3) or (H, W, 3) float32/float64); returns the
        synchronized sets it completed, oldest first, each as (mean stamp, clouds in camera
        order), ready for ``step``. The cloud is checked here, not when a set is stepped."""
        cloud = _checked(
            cloud, "cloud", lambda a: a.ndim in (2, 3) and a.shape[-1] == 3, "(P, 3) or (H, W, 3)", _CLOUD_DTYPES
        )
        return self._push(camera, stamp, cloud, trace)

    def push_depth(
        self, camera: int, stamp: float, depth: np.ndarray, trace: StepTrace | None = None
    ) -> list[tuple[float, tuple]]:
        """``push`` for a depth image ((H, W) float32/float64/uint16, see
        :meth:`Homogenizer.from_depth`); the sets hold depth images, ready for ``step_depth``."""
        depth = _checked(depth, "depth", lambda a: a.ndim == 2, "(H, W)", _DEPTH_DTYPES)
        return self._push(camera, stamp, depth, trace)

    def _push(self, camera, stamp, payload, trace: StepTrace | None) -> list[tuple[float, tuple]]:
        if self.sync is None:
            raise ValueError("push is for rigs of several cameras; call step(cloud, ...) instead")
        out = []
        for s in self.sync.push(camera, stamp, payload):
            stamps = tuple(m[0] for m in s)
            if trace is not None:
                trace.sets.append(stamps)
            out.append((float(np.mean(stamps)), tuple(m[1] for m in s)))
        if trace is not None:
            trace.dropped = self.sync.dropped
        return out

    def reset(self) -> None:
        """Forget the estimator's memory and the synchronizer's queues (a new episode)."""
        self.estimator.reset()
        if self.sync is not None:
            self.sync.reset()


def _trim_view_edges(x: np.ndarray) -> np.ndarray:
    """One camera's dense scan with the no-return beams (+inf) between each edge of its view
    (a NaN beam) and the view's first return made unknown (NaN). Binned from the robot's
    centre, the returns near a view's edge land inward of the camera's own directions (the
    camera sits off the centre), so the outermost beams can get no pixel though something is
    there; read as "free to range_max", they would erase the walls they cross."""
    known = ~np.isnan(x)
    if known.all() or not known.any():
        return x
    n = len(x)
    shift = int(np.flatnonzero(~known)[0])  # start the circle at an unknown beam
    r, kn = np.roll(x, -shift), np.roll(known, -shift)
    ret = kn & ~np.isposinf(r)
    i = np.arange(n)
    start = np.maximum.accumulate(np.where(kn & ~np.roll(kn, 1), i, -1))  # this run's first beam
    end = np.minimum.accumulate(np.where(kn & ~np.roll(kn, -1), i, n)[::-1])[::-1]  # and its last
    before = np.maximum.accumulate(np.where(ret, i, -1)) >= start  # a return at or before, in the run
    after = np.minimum.accumulate(np.where(ret, i, n)[::-1])[::-1] <= end  # a return at or after
    r = np.where(np.isposinf(r) & ~(before & after), np.float32(np.nan), r).astype(x.dtype)
    return np.roll(r, shift)


#: A camera's columns count as coarser than the map's beams from this fraction of the beam
#: spacing on (a margin for the azimuths' rounding and the view's edges).
_COARSE = 0.9


def _widest_column_gap(extrinsic: np.ndarray, shape: tuple, k: tuple) -> float:
    """The largest robot-frame azimuth, radians, between the centre rays of neighbouring pixel
    columns of a pinhole (fx, fy, cx, cy) at ``extrinsic``, over its top, middle and bottom
    rows (a ray along the robot's z axis has no azimuth: it counts as a gap of pi)."""
    height, width = shape
    fx, fy, cx, cy = k
    u = (np.arange(width) - cx) / fx
    gap = 0.0
    for v in {0, (height - 1) // 2, height - 1}:
        d = np.stack([u, np.full(width, (v - cy) / fy), np.ones(width)], -1) @ extrinsic[:3, :3].T
        if np.any(np.hypot(d[:, 0], d[:, 1]) < 1e-12 * np.linalg.norm(d, axis=1)):
            return math.pi
        az = np.arctan2(d[:, 1], d[:, 0])
        if width > 1:
            gap = max(gap, float(np.abs(np.remainder(np.diff(az) + math.pi, 2 * math.pi) - math.pi).max()))
    return gap


def _occupied_cells(estimator: Estimator) -> np.ndarray:
    """map: the known cells a cast ray stops at (log-odds >= ``map_occupied``: occupancy
    probability at least that of the threshold, as the core computes it, in float32)."""
    cells = estimator.known_cells
    occ = np.float32(estimator.config.map_occupied)
    p_occ = np.float32(1) / (np.float32(1) + np.exp(-occ))
    return cells[cells[:, 2].astype(np.float32) >= p_occ]


#: What the homogenizer bins (Homogenizer.__call__, from_depth).
_CLOUD_DTYPES = (np.dtype(np.float32), np.dtype(np.float64))
_DEPTH_DTYPES = _CLOUD_DTYPES + (np.dtype(np.uint16),)


def _checked(a: object, name: str, shape_ok, shape: str, dtypes: tuple) -> np.ndarray:
    """``a`` if it is an ndarray of one of ``dtypes`` and an accepted shape, else a named
    TypeError / ValueError (a bad payload is refused when pushed, not when its set is stepped)."""
    if not isinstance(a, np.ndarray):
        raise TypeError(f"{name} must be a numpy array, got {type(a).__name__}")
    if a.dtype not in dtypes:
        raise TypeError(f"{name} must be {' or '.join(map(str, dtypes))}, got {a.dtype}")
    if not shape_ok(a):
        raise ValueError(f"{name} must have shape {shape}, got {a.shape}")
    return a
