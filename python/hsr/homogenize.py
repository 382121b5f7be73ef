"""Homogenization (paper Section III-A): a point cloud or a depth image -> a laser scan.

Per point, after the extrinsic ``p' = R p + t`` (sensor frame -> robot base frame, x forward,
y left, z up): points with a non-finite coordinate are dropped; ``min_height <= z' <=
max_height`` and ``range_min <= hypot(x', y') <= range_max`` are kept; the point falls in the
beam whose interval ``[a_i - inc/2, a_i + inc/2)`` holds ``atan2(y', x')`` (modulo 2*pi). Each
beam reads its smallest range, ``+inf`` when empty (REP-117). Output: ``(n_beams,) float32``.

Options beside the paper's reading (all off by default; docs/method.md): ``aperture`` (ray-like
beams), ``min_depth`` (the too-close state, ``-inf``) and ``mark_unseen`` (``NaN`` for beams the
sensor cannot see).
"""

from __future__ import annotations

import math

import numpy as np

from hsr import _core
from hsr._checks import as_float as _as_float
from hsr._checks import as_int as _as_int
from hsr._checks import nonnegative as _nonnegative
from hsr.scan_spec import ScanSpec

__all__ = ["Homogenizer", "homogenize", "depth_to_points"]


def _as_extrinsic(extrinsic: object) -> np.ndarray:
    if extrinsic is None:
        return np.eye(4)
    try:
        m = np.asarray(extrinsic, dtype=np.float64)
    except (TypeError, ValueError) as e:
        raise TypeError(f"extrinsic must be a 4x4 array of numbers: {e}") from None
    if m.shape != (4, 4):
        raise ValueError(f"extrinsic must have shape (4, 4), got {m.shape}")
    return m


class Homogenizer:
    """Reusable homogenizer: validates and precomputes once, then converts frame after frame.

    Args:
        spec: the beams to produce.
        extrinsic: 4x4 rigid pose of the sensor in the robot base frame; None = identity.
        min_height, max_height: the band of robot-frame z kept, metres (inclusive).
        n_threads: worker threads for large clouds, 0 to 256; 0 = one per core. Results are
            identical to one thread. Workers come from a persistent pool.
        aperture: ray-like beams, radians > 0: a beam keeps only the returns within
            +-aperture of its centre angle and reads +inf where none falls there. None (the
            default, the paper's) or anything >= angle_increment / 2 is the whole bin.
        min_depth: the too-close state, metres >= 0. None (the default): off, a depth pixel
            of -inf is no return. Set: a return nearer than min_depth (a depth pixel's depth;
            a cloud point's sensor-frame z, so the cloud must be in the optical frame) and a
            depth pixel of -inf (placed at min_depth on its ray) are "too close"; a beam with
            no valid return but a too-close point in its height band reads -inf (REP-117).
        mark_unseen: beams mostly outside the sensor's view read NaN ("not a measurement")
            instead of +inf or a return: more than half of the beam's aperture (its bin by
            default) lies outside the azimuth span of the depth image's border rays, or of
            the cloud's finite points. Off by default (the paper's reading).

    The C++ work releases the GIL; an instance may be shared between threads.
    """

    def __init__(
        self,
        spec: ScanSpec,
        extrinsic: np.ndarray | None = None,
        min_height: float = -math.inf,
        max_height: float = math.inf,
        n_threads: int = 1,
        *,
        aperture: float | None = None,
        min_depth: float | None = None,
        mark_unseen: bool = False,
    ) -> None:
        if not isinstance(spec, ScanSpec):
            raise TypeError(f"spec must be a hsr.ScanSpec, got {type(spec).__name__}")
        ap = math.inf if aperture is None else _as_float(aperture, "aperture")
        if not ap > 0:
            raise ValueError(f"aperture must be > 0 radians (None: the whole bin), got {ap}")
        md = None if min_depth is None else _nonnegative(min_depth, "min_depth")
        if not isinstance(mark_unseen, (bool, np.bool_)):
            raise TypeError(f"mark_unseen must be a bool, got {type(mark_unseen).__name__}")
        self._impl = _core.Homogenizer(
            spec,
            _as_extrinsic(extrinsic),
            _as_float(min_height, "min_height"),
            _as_float(max_height, "max_height"),
            _as_int(n_threads, "n_threads", 0, 256),
            ap,
            md,
            bool(mark_unseen),
        )

    @property
    def spec(self) -> ScanSpec:
        return self._impl.spec

    @property
    def extrinsic(self) -> np.ndarray:
        """A copy of the 4x4 sensor pose (float64)."""
        return np.array(self._impl.extrinsic)

    @property
    def min_height(self) -> float:
        return self._impl.min_height

    @property
    def max_height(self) -> float:
        return self._impl.max_height

    @property
    def n_threads(self) -> int:
        return self._impl.n_threads

    @property
    def aperture(self) -> float | None:
        """Half-width of a ray-like beam (radians), None for the whole bin."""
        a = self._impl.aperture
        return None if math.isinf(a) else a

    @property
    def min_depth(self) -> float | None:
        return self._impl.min_depth

    @property
    def mark_unseen(self) -> bool:
        return self._impl.mark_unseen

    def beam_index(self, angle: float) -> int:
        """The beam a direction (radians) falls in, -1 outside every beam or its aperture."""
        return self._impl.beam_index(_as_float(angle, "angle"))

    def __call__(self, points: np.ndarray) -> np.ndarray:
        """Bin a (P, 3) or organized (H, W, 3) float32/float64 cloud in the sensor frame."""
        return self._impl.homogenize(points)

    homogenize = __call__

    def from_depth(
        self,
        depth: np.ndarray,
        fx: float,
        fy: float,
        cx: float,
        cy: float,
        depth_scale: float = 1.0,
        footprint: bool = True,
    ) -> np.ndarray:
        """Back-project and bin a depth image without building the cloud.

        ``depth`` is (H, W) float32/float64/uint16 with metres = value * depth_scale (uint16
        millimetres: depth_scale=0.001); values <= 0 or non-finite are no return. The camera
        is a pinhole in its optical frame (z forward, x right, y down), pixel (row v, column
        u) centred at (u, v): x = (u - cx)/fx * d, y = (v - cy)/fy * d, z = d, then the
        extrinsic. With ``footprint`` each pixel also covers its horizontal extent u +- 1/2 at
        its depth, so beams narrower than the pixel spacing are not left empty (beams reached
        only by a pixel's edge take that edge's range; an edge beyond range_max reaches
        nothing; a too-close pixel's edges mark the beams they reach too close, -inf); see
        docs/method.md. Per-column tables are computed on the first call for an
        image size and intrinsics and reused while they stay the same. ``fx``, ``fy`` and
        ``depth_scale`` must be finite, > 0 and normal float32 values, ``cx`` and ``cy`` finite
        within float32 range (the kernels hold them as float32); else a ValueError names them.
        """
        return self._impl.from_depth(
            depth,
            _as_float(fx, "fx"),
            _as_float(fy, "fy"),
            _as_float(cx, "cx"),
            _as_float(cy, "cy"),
            _as_float(depth_scale, "depth_scale"),
            bool(footprint),
        )

    def __repr__(self) -> str:
        return (
            f"Homogenizer({self.spec!r}, min_height={self.min_height}, "
            f"max_height={self.max_height}, n_threads={self.n_threads}, "
            f"aperture={self.aperture}, min_depth={self.min_depth}, "
            f"mark_unseen={self.mark_unseen})"
        )


def homogenize(
    points: np.ndarray,
    spec: ScanSpec,
    extrinsic: np.ndarray | None = None,
    min_height: float = -math.inf,
    max_height: float = math.inf,
) -> np.ndarray:
    """One-shot :class:`Homogenizer`: ``Homogenizer(spec, extrinsic, min_height, max_height)(points)``."""
    return Homogenizer(spec, extrinsic, min_height, max_height)(points)


def depth_to_points(
    depth: np.ndarray, fx: float, fy: float, cx: float, cy: float, depth_scale: float = 1.0
) -> np.ndarray:
    """Back-project a depth image to an organized (H, W, 3) float32 cloud in the optical frame.

    Same camera model (and checks of the intrinsics) as :meth:`Homogenizer.from_depth`;
    invalid pixels are NaN.
    """
    if not isinstance(depth, np.ndarray):
        raise TypeError(f"depth must be a numpy.ndarray, got {type(depth).__name__}")
    if depth.dtype not in (np.float32, np.float64, np.uint16):
        raise TypeError(f"depth must have dtype float32, float64 or uint16, got {depth.dtype}")
    if depth.ndim != 2:
        raise ValueError(f"depth must have shape (H, W), got {depth.shape}")
    fx, fy, cx, cy = (_as_float(v, n) for v, n in ((fx, "fx"), (fy, "fy"), (cx, "cx"), (cy, "cy")))
    scale = _as_float(depth_scale, "depth_scale")
    _core.check_intrinsics(fx, fy, cx, cy, scale)
    d = depth.astype(np.float32) * np.float32(scale)
    d[~(d > 0) | ~np.isfinite(d)] = np.nan
    h, w = d.shape
    u = (np.arange(w, dtype=np.float32) - np.float32(cx)) / np.float32(fx)
    v = (np.arange(h, dtype=np.float32) - np.float32(cy)) / np.float32(fy)
    out = np.empty((h, w, 3), dtype=np.float32)
    out[..., 0] = u[None, :] * d
    out[..., 1] = v[:, None] * d
    out[..., 2] = d
    return out
