"""Simulated range sensors in a pybullet client: an LDS-01-like laser and depth cameras.

- :class:`Laser`: 360 horizontal rays at 1 degree (``p.rayTestBatch``), LDS-01 range band,
  Gaussian noise and range quantization; no return reads ``range_max`` (never NaN).
- :class:`DepthCamera`: a front-mounted depth camera of 90-180 degrees; one pinhole up to
  ``max_pinhole_fov_deg`` (120), wider FOVs composed of pinhole sub-cameras yawed side by side
  around one optical centre, each with its own extrinsic (see docs/sim.md). Backends:
  ``"raycast"`` (``rayTestBatch`` through the pixel centres) and ``"render"``
  (``p.getCameraImage`` with ``ER_TINY_RENDERER``, z-buffer -> metric depth). Both give
  depth images of the same pinhole model (optical frame: z forward, x right, y down), which
  the pipeline homogenizes directly (``hsr.Pipeline.step_depth``; clouds are only built for
  a trace, with ``hsr.depth_to_points``).
- :class:`CameraModel`: what kind of depth sensor a camera is (resolution, depth band, noise
  sigma(z) = sigma0 + k z^2, holes at depth edges and on far surfaces, frame drops, the
  too-close state): ``CameraModel.ideal()`` (today's camera, the paper's and the shipped
  policies') and ``CameraModel.realsense()`` (an Intel RealSense D435, see docs/sim.md).
- :class:`CameraRig360`: two 180-degree cameras, front and back, each with its own frame rate,
  phase and stamp jitter (:class:`FrameTiming`), for pairing by ``hsr.ApproximateTimeSync``.

Poses are world ``(x, y, yaw)``; mounts are in the robot base frame (x forward, y left, z up).
Metres, radians (FOVs in degrees). Noise is drawn from the ``numpy.random.Generator`` passed
to each call.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np
import pybullet as p

from hsr._checks import as_int as _int
from hsr._checks import finite as _real
from hsr._checks import nonnegative as _nonneg
from hsr._checks import positive as _pos
from hsr.layout import DEFAULT_PLANNER

__all__ = [
    "LaserConfig",
    "Laser",
    "DepthCameraConfig",
    "SubCamera",
    "DepthCamera",
    "FrameTiming",
    "Rig360Config",
    "CameraRig360",
    "BACKENDS",
    "CameraModel",
    "CAMERA_MODELS",
]

BACKENDS = ("raycast", "render")

# Rotation from a camera's optical frame (z forward, x right, y down) to the robot base frame
# (x forward, y left, z up) for a camera looking along the base's +x.
_OPTICAL_TO_BASE = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])


def _hit_fractions(client: int, ray_from: np.ndarray, ray_to: np.ndarray, threads: int) -> np.ndarray:
    """One ``rayTestBatch``; the hit fraction of each ray, 1.0 where it hit nothing."""
    n = len(ray_from)
    if n > _MAX_RAY_BATCH:  # pybullet refuses larger batches (a RealSense-sized image)
        return np.concatenate(
            [
                _hit_fractions(client, ray_from[i : i + _MAX_RAY_BATCH], ray_to[i : i + _MAX_RAY_BATCH], threads)
                for i in range(0, n, _MAX_RAY_BATCH)
            ]
        )
    hits = p.rayTestBatch(ray_from, ray_to, numThreads=threads, physicsClientId=client)
    # Each hit is (objectUniqueId, linkIndex, hit_fraction, position, normal); no hit is
    # (-1, -1, 1.0, ...). fromiter over the tuples is the cheapest way to the fractions.
    return np.fromiter((h[2] for h in hits), dtype=np.float64, count=n)


#: rays per rayTestBatch call: pybullet refuses more than 16384, and returns nothing at 16384
_MAX_RAY_BATCH = 8192

#: column_rays: a column's top and bottom depths closer than this (metres) settle its rows. The
#: rows' true depths lie between the two, so this bounds the error; it is above Bullet's single
#: precision error on one face (~1e-6 m at 3.5 m), and 100 x below the 1 mm depth resolution.
_COLUMN_TOL = 1e-5


# ====================================================================== laser


@dataclass(frozen=True)
class LaserConfig:
    """An LDS-01-like 2-D laser (TurtleBot3). Metres, radians."""

    n_rays: int = 360  #: rays over the full circle, ray i at i * 360/n_rays degrees from the front
    height: float = 0.172  #: height of the scan plane above the floor
    x: float = 0.0  #: mount, forward of the robot centre (ranges are from the laser)
    range_min: float = DEFAULT_PLANNER.range_min  #: closer hits read range_min (0.12 m)
    range_max: float = DEFAULT_PLANNER.range_max  #: no return within this reads range_max (3.5 m)
    noise_sigma: float = 0.01  #: Gaussian range noise (standard deviation)
    resolution: float = 0.015  #: readings are rounded to a multiple of this; 0 = no rounding

    def __post_init__(self) -> None:
        object.__setattr__(self, "n_rays", _int(self.n_rays, "n_rays", 1))
        object.__setattr__(self, "height", _real(self.height, "height"))
        object.__setattr__(self, "x", _real(self.x, "x"))
        object.__setattr__(self, "range_min", _nonneg(self.range_min, "range_min"))
        object.__setattr__(self, "range_max", _pos(self.range_max, "range_max"))
        if self.range_min >= self.range_max:
            raise ValueError(f"range_min ({self.range_min}) must be < range_max ({self.range_max})")
        object.__setattr__(self, "noise_sigma", _nonneg(self.noise_sigma, "noise_sigma"))
        object.__setattr__(self, "resolution", _nonneg(self.resolution, "resolution"))


class Laser:
    """Casts the laser's rays in pybullet client ``client``.

    Args:
        client: pybullet physics client id.
        config: the laser.
        n_beams: cast only every ``n_rays // n_beams``-th ray (the planner's 24-beam scan takes
            the rays at k * 15 degrees; casting only those gives exactly the same readings,
            the noise being independent per ray). None = all rays.
        ray_threads: ``numThreads`` of ``rayTestBatch`` (-1 single-threaded, 0 all cores).
    """

    def __init__(
        self, client: int, config: LaserConfig | None = None, n_beams: int | None = None, ray_threads: int = -1
    ) -> None:
        self.config = cfg = config or LaserConfig()
        if not isinstance(cfg, LaserConfig):
            raise TypeError(f"config must be a LaserConfig, got {type(cfg).__name__}")
        if n_beams is None:
            step = 1
        else:
            n_beams = _int(n_beams, "n_beams", 1)
            if cfg.n_rays % n_beams:
                raise ValueError(f"n_beams ({n_beams}) must divide LaserConfig.n_rays ({cfg.n_rays})")
            step = cfg.n_rays // n_beams
        self.client = client
        self.ray_threads = _int(ray_threads, "ray_threads", -1)
        self.ray_indices = np.arange(0, cfg.n_rays, step)
        #: (n,) ray angles in the robot frame, radians counter-clockwise from the front
        self.angles = self.ray_indices * (2.0 * math.pi / cfg.n_rays)
        n = len(self.angles)
        self._from = np.empty((n, 3))
        self._to = np.empty((n, 3))
        self._from[:, 2] = self._to[:, 2] = cfg.height

    @property
    def n(self) -> int:
        """Rays cast per scan."""
        return len(self.angles)

    def cast(self, pose) -> np.ndarray:
        """Noise-free ranges from the laser at world ``pose``: (n,) float64, +inf = no return
        within range_max (hits closer than range_min are kept as they are)."""
        x, y, yaw = pose
        cfg = self.config
        ox, oy = x + cfg.x * math.cos(yaw), y + cfg.x * math.sin(yaw)
        a = self.angles + yaw
        self._from[:, 0] = ox
        self._from[:, 1] = oy
        self._to[:, 0] = ox + cfg.range_max * np.cos(a)
        self._to[:, 1] = oy + cfg.range_max * np.sin(a)
        f = _hit_fractions(self.client, self._from, self._to, self.ray_threads)
        r = f * cfg.range_max
        r[f >= 1.0] = np.inf
        return r

    def measure(self, exact: np.ndarray, rng: np.random.Generator | None) -> np.ndarray:
        """What the LDS-01 reports for noise-free ranges ``exact``: Gaussian noise, rounding to
        ``resolution``, clamped into [range_min, range_max]; no return reads range_max.
        Returns (n,) float32. ``rng`` may be None only when noise_sigma is 0."""
        cfg = self.config
        r = np.asarray(exact, dtype=np.float64).copy()
        miss = ~np.isfinite(r)
        if cfg.noise_sigma > 0:
            if rng is None:
                raise ValueError("rng must be a numpy Generator when the laser has noise")
            r += cfg.noise_sigma * rng.standard_normal(r.shape)
        if cfg.resolution > 0:
            r = np.round(r / cfg.resolution) * cfg.resolution
        np.maximum(r, cfg.range_min, out=r)  # ufuncs: np.clip's wrapper costs more than the work
        np.minimum(r, cfg.range_max, out=r)
        r[miss] = cfg.range_max
        return r.astype(np.float32)

    def exact_ranges(self, exact: np.ndarray) -> np.ndarray:
        """Noise-free readings as the policy would see them: clamped into [range_min,
        range_max], no return = range_max. (n,) float32."""
        cfg = self.config
        r = np.minimum(np.maximum(exact, cfg.range_min), cfg.range_max)
        r[~np.isfinite(exact)] = cfg.range_max
        return r.astype(np.float32)

    def scan(self, pose, rng: np.random.Generator | None) -> tuple[np.ndarray, np.ndarray]:
        """``(exact, measured)``: :meth:`cast` then :meth:`measure`."""
        exact = self.cast(pose)
        return exact, self.measure(exact, rng)


# ====================================================================== cameras


@dataclass(frozen=True)
class DepthCameraConfig:
    """A depth camera. Metres, radians; FOVs in degrees.

    The default resolution is small for speed: ``columns_per_90deg`` = 64 columns per 90
    degrees of horizontal FOV (about 1.4 degrees a column, ten columns per 15-degree beam) and
    4 rows of square pixels (a 7-degree strip around the horizon at 90 degrees), enough for
    obstacles that stand on the floor and rise above the camera.
    """

    fov_deg: float = 90.0  #: horizontal field of view, (0, 180]
    columns_per_90deg: int = 64  #: horizontal resolution
    rows: int = 4  #: image height in pixels
    vertical_fov_deg: float | None = None  #: None: square pixels (fy = fx)
    x: float = 0.05  #: optical centre in the robot base frame
    y: float = 0.0
    z: float = 0.15
    yaw: float = 0.0  #: viewing direction, radians counter-clockwise from the robot's front
    depth_min: float = 0.05  #: z-depth band: nearer or farther pixels are no return
    depth_max: float = DEFAULT_PLANNER.range_max  #: >= range_max covers every horizontal range up to it
    noise_sigma: float = 0.01  #: Gaussian depth noise along the pixel's ray (std, metres)
    depth_resolution: float = 0.001  #: depth is rounded to this (uint16 millimetres); 0 = none
    max_pinhole_fov_deg: float = 120.0  #: wider FOVs are split into equal pinhole sub-cameras
    #: range-dependent noise: the depth's standard deviation is noise_sigma + noise_k * z^2
    #: (stereo: the disparity error is constant, so the depth error grows with z^2), 1/m
    noise_k: float = 0.0
    #: probability that a pixel at a depth edge (a jump of more than edge_jump to a horizontal
    #: neighbour) is a hole (stereo occlusion shadows and edge invalidation)
    edge_hole_rate: float = 0.0
    edge_jump: float = 0.1  #: metres
    #: probability that a pixel farther than far_hole_depth is a hole (low texture, fill rate)
    far_hole_rate: float = 0.0
    far_hole_depth: float = 2.5  #: metres
    frame_drop_rate: float = 0.0  #: probability that a frame is not delivered
    #: nearer than depth_min: False (the ideal camera) no return (NaN); True the too-close
    #: state, -inf pixels, which hsr's homogenizer (min_depth) turns into a -inf beam
    too_close: bool = False
    #: raycast backend: cast only each column's top and bottom pixel and give the rows between
    #: the same depth where those two agree (exact in hsr's 2.5-D worlds, see
    #: :meth:`DepthCamera.true_depth`); False: one ray per pixel (the ideal camera keeps it, so
    #: its frames stay bit for bit what the shipped policies were trained on)
    column_rays: bool = False

    def __post_init__(self) -> None:
        fov = _real(self.fov_deg, "fov_deg")
        if not 0 < fov <= 180:
            raise ValueError(f"fov_deg must be in (0, 180] (360 is CameraRig360), got {fov}")
        object.__setattr__(self, "fov_deg", fov)
        object.__setattr__(self, "columns_per_90deg", _int(self.columns_per_90deg, "columns_per_90deg", 1))
        object.__setattr__(self, "rows", _int(self.rows, "rows", 1))
        if self.vertical_fov_deg is not None:
            v = _real(self.vertical_fov_deg, "vertical_fov_deg")
            if not 0 < v < 180:
                raise ValueError(f"vertical_fov_deg must be in (0, 180), got {v}")
            object.__setattr__(self, "vertical_fov_deg", v)
        for name in ("x", "y", "z", "yaw"):
            object.__setattr__(self, name, _real(getattr(self, name), name))
        object.__setattr__(self, "depth_min", _pos(self.depth_min, "depth_min"))
        object.__setattr__(self, "depth_max", _pos(self.depth_max, "depth_max"))
        if self.depth_min >= self.depth_max:
            raise ValueError(f"depth_min ({self.depth_min}) must be < depth_max ({self.depth_max})")
        object.__setattr__(self, "noise_sigma", _nonneg(self.noise_sigma, "noise_sigma"))
        object.__setattr__(self, "depth_resolution", _nonneg(self.depth_resolution, "depth_resolution"))
        m = _real(self.max_pinhole_fov_deg, "max_pinhole_fov_deg")
        if not 0 < m < 180:
            raise ValueError(f"max_pinhole_fov_deg must be in (0, 180), got {m}")
        object.__setattr__(self, "max_pinhole_fov_deg", m)
        for name in ("noise_k", "edge_jump", "far_hole_depth"):
            object.__setattr__(self, name, _nonneg(getattr(self, name), name))
        for name in ("edge_hole_rate", "far_hole_rate", "frame_drop_rate"):
            r = _real(getattr(self, name), name)
            if not 0.0 <= r <= 1.0:
                raise ValueError(f"{name} must be a probability in [0, 1], got {r}")
            object.__setattr__(self, name, r)
        if self.frame_drop_rate >= 1.0:
            raise ValueError("frame_drop_rate must be < 1 (a camera that delivers no frame)")
        for name in ("too_close", "column_rays"):
            if not isinstance(getattr(self, name), bool):
                raise TypeError(f"{name} must be a bool, got {type(getattr(self, name)).__name__}")

    @property
    def realistic(self) -> bool:
        """Whether any imperfection beyond the constant noise is on (they draw extra noise)."""
        return bool(self.noise_k or self.edge_hole_rate or self.far_hole_rate or self.frame_drop_rate)


#: DepthCameraConfig fields that describe the sensor (not its mount or FOV): a CameraModel.
_MODEL_FIELDS = (
    "columns_per_90deg",
    "rows",
    "vertical_fov_deg",
    "depth_min",
    "depth_max",
    "noise_sigma",
    "noise_k",
    "depth_resolution",
    "edge_hole_rate",
    "edge_jump",
    "far_hole_rate",
    "far_hole_depth",
    "frame_drop_rate",
    "too_close",
    "column_rays",
)


@dataclass(frozen=True)
class CameraModel:
    """A kind of depth sensor: :class:`DepthCameraConfig`'s sensor fields (same names, same
    meaning and units, validated there), applied to a camera's mount and FOV by :meth:`apply`.

    ``name``: ``"ideal"`` leaves a config as it is (today's camera: 64 columns per 90 degrees,
    4 rows, 1 cm constant noise, no holes, no drops, nothing nearer than 5 cm is no return);
    ``"realsense"`` is :meth:`realsense`. Fields left None are not changed by :meth:`apply`.
    """

    name: str = "ideal"
    columns_per_90deg: int | None = None
    rows: int | None = None
    vertical_fov_deg: float | None = None
    depth_min: float | None = None
    depth_max: float | None = None
    noise_sigma: float | None = None
    noise_k: float | None = None
    depth_resolution: float | None = None
    edge_hole_rate: float | None = None
    edge_jump: float | None = None
    far_hole_rate: float | None = None
    far_hole_depth: float | None = None
    frame_drop_rate: float | None = None
    too_close: bool | None = None
    column_rays: bool | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise TypeError(f"name must be a non-empty str, got {self.name!r}")
        self.apply(DepthCameraConfig())  # validates the fields with DepthCameraConfig's checks

    @classmethod
    def ideal(cls) -> CameraModel:
        """Today's simulated camera (the training camera of the paper's and the shipped policies)."""
        return cls("ideal")

    @classmethod
    def realsense(cls) -> CameraModel:
        """An Intel RealSense D435 at its 848 x 480 depth mode (the paper's R200 has no public
        figures this complete; the D435 is its successor). Sources, Intel RealSense D400 Series
        Product Family Datasheet (rev. 13, 2023) and Intel's "Tuning depth cameras for best
        performance" (Grunnet-Jepsen et al.):

        - 848 columns over the D435's 87-degree horizontal depth FOV: 877 per 90 degrees
          (datasheet, depth FOV and resolution). 16 rows of square pixels (a 2.1-degree strip
          around the horizon) instead of 480: the planner keeps only a 0.05-0.25 m height
          band, and rendering all 480 rows would cost 30 x more for rows the homogenizer drops.
        - depth_min 0.28 m: the D435's Min-Z at 848 x 480 (datasheet, "Minimum Z").
        - noise_k 0.0036 /m: the whitepaper's RMS error = z^2 * subpixel / (f * baseline) with
          subpixel 0.08, baseline 50 mm (datasheet) and f = 424 / tan(43.5 deg) = 447 px:
          0.08 / (447 * 0.05) = 0.0036, so 1.4 cm at 2 m (the datasheet's bound: < 2 % at 2 m).
          noise_sigma 0: no constant term.
        - depth_resolution 1 mm: the 16UC1 millimetre stream (depth unit 0.001 m, datasheet).
        - depth_max 3.5 m: the planner's range_max (the camera sees farther; farther returns
          would be clamped to range_max anyway).
        - holes, drops (hsr's choices, not datasheet figures; stated in docs/sim.md):
          edge_hole_rate 0.5 at jumps > 0.1 m (stereo occlusion shadows on one side of every
          edge), far_hole_rate 0.2 beyond 2.5 m (fill rate falls with range on low texture),
          frame_drop_rate 0.02 (a USB camera at 15-30 Hz loses a frame now and then).
        - too_close True: nearer than Min-Z the camera reports nothing; hsr marks it -inf.
        - column_rays True: 2 rays a column instead of 16 (the same depths to 1e-5 m in hsr's
          2.5-D worlds, tested): a frame costs about a sixth of the per-pixel cast (docs/sim.md).
        """
        return cls(
            "realsense",
            columns_per_90deg=877,
            rows=16,
            vertical_fov_deg=None,
            depth_min=0.28,
            depth_max=DEFAULT_PLANNER.range_max,
            noise_sigma=0.0,
            noise_k=0.0036,
            depth_resolution=0.001,
            edge_hole_rate=0.5,
            edge_jump=0.1,
            far_hole_rate=0.2,
            far_hole_depth=2.5,
            frame_drop_rate=0.02,
            too_close=True,
            column_rays=True,
        )

    @classmethod
    def named(cls, name: str) -> CameraModel:
        """:data:`CAMERA_MODELS`' model ``name``."""
        if name not in CAMERA_MODELS:
            raise ValueError(f"camera model must be one of {', '.join(CAMERA_MODELS)}, got {name!r}")
        return getattr(cls, name)()

    def apply(self, config: DepthCameraConfig) -> DepthCameraConfig:
        """``config`` with this model's sensor fields (its mount and FOV kept)."""
        if not isinstance(config, DepthCameraConfig):
            raise TypeError(f"config must be a DepthCameraConfig, got {type(config).__name__}")
        if self.name == "ideal" and all(getattr(self, n) is None for n in _MODEL_FIELDS):
            return config
        changes = {n: getattr(self, n) for n in _MODEL_FIELDS if getattr(self, n) is not None}
        if self.name != "ideal":
            changes["vertical_fov_deg"] = self.vertical_fov_deg
        return dataclasses.replace(config, **changes)


#: The camera models by name (``NavEnvConfig.camera_model``, ``hsr eval --camera-model``).
CAMERA_MODELS = ("ideal", "realsense")


@dataclass(frozen=True, eq=False)
class SubCamera:
    """One pinhole: pixel (row v, column u) sees the optical-frame ray
    ``((u - cx)/fx, (v - cy)/fy, 1)``; ``extrinsic`` is its optical frame in the robot base."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    yaw: float  #: viewing direction in the robot frame, radians
    extrinsic: np.ndarray = field(repr=False)  #: 4x4 optical frame -> robot base frame

    @property
    def intrinsics(self) -> tuple[float, float, float, float]:
        return (self.fx, self.fy, self.cx, self.cy)

    @property
    def fov_deg(self) -> float:
        return math.degrees(2.0 * math.atan(self.width / (2.0 * self.fx)))


def _sub_cameras(cfg: DepthCameraConfig) -> tuple[SubCamera, ...]:
    n = max(1, math.ceil(cfg.fov_deg / cfg.max_pinhole_fov_deg - 1e-9))
    sub_fov = math.radians(cfg.fov_deg / n)
    width = max(1, round(cfg.columns_per_90deg * (cfg.fov_deg / n) / 90.0))
    height = cfg.rows
    # The frustum's edges run along the outer pixel edges: the sub-cameras tile the FOV
    # exactly, and pixel centres sit half a pixel inside.
    fx = width / (2.0 * math.tan(sub_fov / 2.0))
    if cfg.vertical_fov_deg is None:
        fy = fx
    else:
        fy = height / (2.0 * math.tan(math.radians(cfg.vertical_fov_deg) / 2.0))
    cx, cy = (width - 1) / 2.0, (height - 1) / 2.0
    subs = []
    for i in range(n):
        # Right to left (increasing angle), like a scan.
        yaw = cfg.yaw + (i - (n - 1) / 2.0) * sub_fov
        c, s = math.cos(yaw), math.sin(yaw)
        e = np.eye(4)
        e[:3, :3] = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]) @ _OPTICAL_TO_BASE
        e[:3, 3] = (cfg.x, cfg.y, cfg.z)
        e.flags.writeable = False
        subs.append(SubCamera(width, height, fx, fy, cx, cy, yaw, e))
    return tuple(subs)


def _tiny_projection(sc: SubCamera, near: float, far: float) -> list[float]:
    """OpenGL projection (column-major) for rendering ``sc`` with a one-pixel margin.

    ER_TINY_RENDERER samples pixel u of a W-wide image at NDC x = 2u/W - 1 and image row v
    (top first) at NDC y = 1 - 2v/H: half a pixel off the pixel centres of the pinhole model,
    and the samples of one image edge fall exactly on the frustum boundary, where they are
    clipped. So the camera is rendered (W+2) x (H+2) with its principal point moved one pixel,
    through an off-centre frustum placing sample (u+1, v+1) on the ray of pinhole pixel
    (u, v); the margin is cropped. Checked against a wall plane to 0.1 mm in the tests.
    """
    w, h = sc.width + 2, sc.height + 2
    cx, cy = sc.cx + 1.0, sc.cy + 1.0
    p00, p11 = 2.0 * sc.fx / w, 2.0 * sc.fy / h
    # ndc_x = p00 * a - p02 with a = (u - cx)/fx; ndc_y = p11 * b_up + p12, b_up = -(v - cy)/fy.
    p02 = 1.0 - 2.0 * cx / w
    p12 = 1.0 - 2.0 * cy / h
    a, b = -(far + near) / (far - near), -2.0 * far * near / (far - near)
    return [p00, 0.0, 0.0, 0.0, 0.0, p11, 0.0, 0.0, p02, p12, a, -1.0, 0.0, 0.0, b, 0.0]


class DepthCamera:
    """A depth camera in pybullet client ``client``: depth images, one per sub-camera.

    Args:
        client: pybullet physics client id.
        config: the camera.
        backend: ``"raycast"`` (rays through the pixel centres, one ``rayTestBatch`` for all
            sub-cameras) or ``"render"`` (``getCameraImage``, ``ER_TINY_RENDERER``; the world
            must have been built with visual shapes).
        ray_threads: ``numThreads`` of ``rayTestBatch``.
    """

    def __init__(
        self, client: int, config: DepthCameraConfig | None = None, backend: str = "raycast", ray_threads: int = -1
    ) -> None:
        self.config = cfg = config or DepthCameraConfig()
        if not isinstance(cfg, DepthCameraConfig):
            raise TypeError(f"config must be a DepthCameraConfig, got {type(cfg).__name__}")
        if backend not in BACKENDS:
            raise ValueError(f"backend must be 'raycast' or 'render', got {backend!r}")
        self.client = client
        self.backend = backend
        self.ray_threads = _int(ray_threads, "ray_threads", -1)
        self.sub_cameras = _sub_cameras(cfg)
        self._sizes = [sc.width * sc.height for sc in self.sub_cameras]
        n = sum(self._sizes)
        # Ray directions in the robot frame, scaled so that their optical z is depth_max: the
        # hit fraction times depth_max is then the pixel's z-depth, exactly what a z-buffer holds.
        dirs, origins = [], []
        for sc in self.sub_cameras:
            u, v = np.meshgrid(np.arange(sc.width), np.arange(sc.height))
            d_opt = np.stack([(u - sc.cx) / sc.fx, (v - sc.cy) / sc.fy, np.ones_like(u, float)], -1)
            dirs.append(d_opt.reshape(-1, 3) @ sc.extrinsic[:3, :3].T)
            origins.append(np.broadcast_to(sc.extrinsic[:3, 3], (sc.width * sc.height, 3)))
        self._dirs = np.concatenate(dirs) * cfg.depth_max
        self._origins = np.concatenate(origins)
        self._from = np.empty((n, 3))
        self._to = np.empty((n, 3))
        self._from[:, 2] = self._origins[:, 2]
        self._to[:, 2] = self._origins[:, 2] + self._dirs[:, 2]
        # With the too-close state the renderer must see nearer than depth_min (its near plane
        # clips): 1 cm, nearer than any robot's camera gets to a surface.
        self._near = min(cfg.depth_min, 0.01) if cfg.too_close else cfg.depth_min
        self._projections = [_tiny_projection(sc, self._near, cfg.depth_max) for sc in self.sub_cameras]
        # column_rays: the flat pixel indices of each column (rows top to bottom), all
        # sub-cameras' columns in a row; None casts every pixel.
        self._columns = None
        if cfg.column_rays and cfg.rows > 2:
            cols, k = [], 0
            for sc, size in zip(self.sub_cameras, self._sizes):
                cols.append(k + np.arange(size).reshape(sc.height, sc.width).T)
                k += size
            self._columns = np.concatenate(cols)
            self._ends = np.concatenate([self._columns[:, 0], self._columns[:, -1]])

    @property
    def extrinsics(self) -> tuple[np.ndarray, ...]:
        """One 4x4 optical-frame pose in the robot base frame per sub-camera."""
        return tuple(sc.extrinsic for sc in self.sub_cameras)

    @property
    def n_pixels(self) -> int:
        return sum(self._sizes)

    def true_depth(self, pose) -> tuple[np.ndarray, ...]:
        """Noise-free z-depth images (H, W) float64 per sub-camera at world ``pose``; NaN where
        nothing lies within depth_max.

        With ``column_rays`` (raycast backend) only each column's top and bottom pixel is cast.
        Why the rows between need no ray: a column's rays lie in one vertical plane (the
        sub-cameras only yaw), and all of them end at the same optical z, so z-depth is
        horizontal distance / the same constant for every row. hsr's worlds are vertical
        prisms on a floor (``World.build``): a prism blocks a ray wherever the ray passes over
        its footprint at a height in [0, top]. A row between the two is never blocked before
        the bottom ray's hit (if a prism blocked it there, the bottom ray, passing the same
        point lower but still above the floor, would have been blocked too), and is blocked
        no later than the top ray's hit (it passes that point lower, so within the prism's
        [0, top], or it met the floor before). So its depth lies between the two: where they
        agree to ``_COLUMN_TOL`` (a wall or obstacle face across the whole strip) every row
        takes the bottom's depth; where neither hits anything within depth_max no row does;
        the other columns (the floor, the top of a low obstacle, an edge between the two rows)
        are cast ray by ray. Bodies that are not such prisms (an overhang between the two
        rows) would be missed: simulate them with ``column_rays=False``.
        """
        if self.backend == "render":
            return self._render(pose)
        x, y, yaw = pose
        c, s = math.cos(yaw), math.sin(yaw)
        o, d = self._origins, self._dirs
        fx = x + c * o[:, 0] - s * o[:, 1]
        fy = y + s * o[:, 0] + c * o[:, 1]
        self._from[:, 0] = fx
        self._from[:, 1] = fy
        self._to[:, 0] = fx + c * d[:, 0] - s * d[:, 1]
        self._to[:, 1] = fy + s * d[:, 0] + c * d[:, 1]
        if self._columns is None:
            f = _hit_fractions(self.client, self._from, self._to, self.ray_threads)
        else:
            f = self._column_fractions()
        depth = f * self.config.depth_max
        depth[f >= 1.0] = np.nan
        out, k = [], 0
        for sc, size in zip(self.sub_cameras, self._sizes):
            out.append(depth[k : k + size].reshape(sc.height, sc.width))
            k += size
        return tuple(out)

    def _column_fractions(self) -> np.ndarray:
        """Every pixel's hit fraction from each column's two end rays, cast ray by ray only in
        the columns where those do not settle it (see :meth:`true_depth`)."""
        cols, ends = self._columns, self._ends
        fe = _hit_fractions(self.client, self._from[ends], self._to[ends], self.ray_threads)
        top, bottom = fe[: len(cols)], fe[len(cols) :]
        both_miss = (bottom >= 1.0) & (top >= 1.0)
        agree = (bottom < 1.0) & (top < 1.0) & (np.abs(top - bottom) * self.config.depth_max <= _COLUMN_TOL)
        settled = both_miss | agree
        f = np.empty(len(self._from))
        f[cols[settled]] = bottom[settled, None]
        rest = cols[~settled].ravel()
        if rest.size:
            f[rest] = _hit_fractions(self.client, self._from[rest], self._to[rest], self.ray_threads)
        return f

    def _render(self, pose) -> tuple[np.ndarray, ...]:
        x, y, yaw = pose
        c, s = math.cos(yaw), math.sin(yaw)
        near, far = self._near, self.config.depth_max
        out = []
        for sc, proj in zip(self.sub_cameras, self._projections):
            e = sc.extrinsic
            eye = (x + c * e[0, 3] - s * e[1, 3], y + s * e[0, 3] + c * e[1, 3], e[2, 3])
            fwd, up = e[:3, 2], -e[:3, 1]  # optical z, and up = -optical y, in the robot frame
            f_w = (c * fwd[0] - s * fwd[1], s * fwd[0] + c * fwd[1], fwd[2])
            u_w = (c * up[0] - s * up[1], s * up[0] + c * up[1], up[2])
            view = p.computeViewMatrix(
                eye, (eye[0] + f_w[0], eye[1] + f_w[1], eye[2] + f_w[2]), u_w, physicsClientId=self.client
            )
            img = p.getCameraImage(
                sc.width + 2,
                sc.height + 2,
                view,
                proj,
                renderer=p.ER_TINY_RENDERER,
                flags=p.ER_NO_SEGMENTATION_MASK,
                physicsClientId=self.client,
            )
            zbuf = np.asarray(img[3], dtype=np.float64).reshape(sc.height + 2, sc.width + 2)[1:-1, 1:-1]
            with np.errstate(divide="ignore"):
                depth = far * near / (far - (far - near) * zbuf)
            depth[zbuf >= 1.0] = np.nan  # the far plane's background: no return
            out.append(depth)
        return tuple(out)

    def capture(self, pose, rng: np.random.Generator | None) -> tuple[np.ndarray, ...] | None:
        """Depth images (H, W) float32 in metres per sub-camera at world ``pose``: Gaussian noise
        along the ray (sigma = noise_sigma + noise_k z^2), rounding to depth_resolution, holes
        (NaN) at depth edges and far surfaces, then the [depth_min, depth_max] band: farther is
        NaN (no return), nearer NaN or, with ``too_close``, -inf. None: the frame was dropped
        (frame_drop_rate). ``rng`` may be None only when the camera draws no noise."""
        cfg = self.config
        images = self.true_depth(pose)
        if (cfg.noise_sigma > 0 or cfg.realistic) and rng is None:
            raise ValueError("rng must be a numpy Generator when the camera has noise")
        # The draws of one frame come in a fixed order (drop, noise, holes), so a seeded
        # episode is reproducible; the ideal camera draws exactly what it always did.
        if cfg.frame_drop_rate > 0 and rng.random() < cfg.frame_drop_rate:
            return None
        noise = None
        if cfg.noise_sigma > 0 or cfg.noise_k > 0:
            noise = rng.standard_normal(self.n_pixels)
        holes = None
        if cfg.edge_hole_rate > 0 or cfg.far_hole_rate > 0:
            holes = rng.random(self.n_pixels)
        out, k = [], 0
        for img, size in zip(images, self._sizes):
            d = img
            if noise is not None:
                sigma = cfg.noise_sigma if cfg.noise_k == 0 else cfg.noise_sigma + cfg.noise_k * img * img
                d = img + noise[k : k + size].reshape(img.shape) * sigma
            if cfg.depth_resolution > 0:
                d = np.round(d / cfg.depth_resolution) * cfg.depth_resolution
            if holes is not None:
                d = np.where(_hole_mask(img, holes[k : k + size].reshape(img.shape), cfg), np.nan, d)
            k += size
            with np.errstate(invalid="ignore"):
                near = img < cfg.depth_min  # the true depth decides: noise does not move Min-Z
                d[~((d >= cfg.depth_min) & (d <= cfg.depth_max))] = np.nan
                if cfg.too_close:
                    d[near] = -np.inf
            out.append(d.astype(np.float32))
        return tuple(out)


def _hole_mask(true: np.ndarray, u: np.ndarray, cfg: DepthCameraConfig) -> np.ndarray:
    """Pixels that are holes: ``u`` uniform [0, 1) per pixel; at a depth edge (a jump of more
    than edge_jump to the left or right neighbour, or a return beside no return) with
    probability edge_hole_rate, farther than far_hole_depth with probability far_hole_rate."""
    z = np.where(np.isfinite(true), true, 1e9)  # no return is far: an edge against the sky
    jump = np.zeros(true.shape, dtype=bool)
    if true.shape[1] > 1:
        dz = np.abs(np.diff(z, axis=1)) > cfg.edge_jump
        jump[:, 1:] |= dz
        jump[:, :-1] |= dz
    with np.errstate(invalid="ignore"):
        far = true > cfg.far_hole_depth
    return (jump & (u < cfg.edge_hole_rate)) | (far & (u < cfg.far_hole_rate))


# ====================================================================== the 360-degree rig


@dataclass(frozen=True)
class FrameTiming:
    """When a camera takes its frames and how its stamps err. Seconds, hertz.

    Frames are taken at ``phase_s + k / rate_hz``; a frame's stamp is its capture time plus
    Gaussian jitter of standard deviation ``jitter_s``, truncated at 3 sigma (so stamps keep a
    provable minimum spacing for the synchronizer)."""

    rate_hz: float = 15.0
    phase_s: float = 0.0
    jitter_s: float = 0.002

    def __post_init__(self) -> None:
        object.__setattr__(self, "rate_hz", _pos(self.rate_hz, "rate_hz"))
        object.__setattr__(self, "phase_s", _real(self.phase_s, "phase_s"))
        object.__setattr__(self, "jitter_s", _nonneg(self.jitter_s, "jitter_s"))

    def latest_frame(self, t: float) -> int:
        """Index k of the last frame taken at or before time t (1 ns tolerance, so a frame
        due exactly at a control step's end is not lost to rounding)."""
        return math.floor((t - self.phase_s) * self.rate_hz + 1e-9)

    def frame_time(self, k: int) -> float:
        return self.phase_s + k / self.rate_hz


@dataclass(frozen=True)
class Rig360Config:
    """Two 180-degree cameras back to back (the paper's "360" sensor) and their timing.

    Defaults: both 15 Hz; the back camera's frames come 50 ms after the front's in each
    1/15 s period, so at a control step the newest back frame is 17 ms older than the front
    one; 2 ms stamp jitter; sets spanning more than 0.1 s are not formed.
    """

    front: DepthCameraConfig = DepthCameraConfig(fov_deg=180.0, x=0.05, yaw=0.0)
    back: DepthCameraConfig = DepthCameraConfig(fov_deg=180.0, x=-0.05, yaw=math.pi)
    front_timing: FrameTiming = FrameTiming(15.0, 0.0, 0.002)
    back_timing: FrameTiming = FrameTiming(15.0, 0.05, 0.002)
    queue_size: int = 10  #: the synchronizer's per-camera queue
    max_interval: float = 0.1  #: widest set (seconds) the synchronizer forms

    def __post_init__(self) -> None:
        for name in ("front", "back"):
            if not isinstance(getattr(self, name), DepthCameraConfig):
                raise TypeError(f"{name} must be a DepthCameraConfig")
        for name in ("front_timing", "back_timing"):
            if not isinstance(getattr(self, name), FrameTiming):
                raise TypeError(f"{name} must be a FrameTiming")
        object.__setattr__(self, "queue_size", _int(self.queue_size, "queue_size", 1))
        object.__setattr__(self, "max_interval", _pos(self.max_interval, "max_interval"))


class CameraRig360:
    """The two cameras of :class:`Rig360Config` and their frame clocks.

    Each control step, :meth:`poll` takes each camera's newest frame due since its previous one
    (a driver whose consumer keeps the newest frame; frames in between are not simulated) at
    the robot's pose at the frame's capture time, and returns them in stamp order for the
    synchronizer.

    Args:
        client, backend, ray_threads: as for :class:`DepthCamera`.
        config: the rig.
        dt: the control period, seconds: published frames of a camera are then at least
            ``max(1, floor(dt * rate)) / rate`` apart, which :meth:`inter_message_lower_bound`
            gives the synchronizer so it publishes a set as soon as both frames are in.
    """

    def __init__(
        self,
        client: int,
        config: Rig360Config | None = None,
        backend: str = "raycast",
        ray_threads: int = -1,
        dt: float = 0.2,
    ) -> None:
        self.config = cfg = config or Rig360Config()
        if not isinstance(cfg, Rig360Config):
            raise TypeError(f"config must be a Rig360Config, got {type(cfg).__name__}")
        self.dt = _pos(dt, "dt")
        self.cameras = (
            DepthCamera(client, cfg.front, backend, ray_threads),
            DepthCamera(client, cfg.back, backend, ray_threads),
        )
        self.timings = (cfg.front_timing, cfg.back_timing)
        self._last = [None, None]

    def reset(self) -> None:
        """Forget which frames were taken (a new episode)."""
        self._last = [None, None]

    def inter_message_lower_bound(self) -> list[float]:
        """Per camera: the smallest gap between two published stamps, seconds."""
        out = []
        for t in self.timings:
            gap = max(1, math.floor(self.dt * t.rate_hz + 1e-9)) / t.rate_hz
            out.append(max(0.0, gap - 6.0 * t.jitter_s))
        return out

    def poll(
        self, t_now: float, pose_at, noise_rng: np.random.Generator | None, stamp_rng: np.random.Generator | None
    ) -> list[tuple[int, float, float, tuple]]:
        """The frames due by ``t_now``: ``(camera, stamp, capture_time, depth images)`` sorted by
        stamp. ``pose_at(t)`` gives the robot's world pose at time t <= t_now."""
        frames = []
        for i, (cam, timing) in enumerate(zip(self.cameras, self.timings)):
            k = timing.latest_frame(t_now)
            if self._last[i] is not None and k <= self._last[i]:
                continue
            self._last[i] = k
            t_c = timing.frame_time(k)
            jitter = 0.0
            if timing.jitter_s > 0:
                if stamp_rng is None:
                    raise ValueError("stamp_rng must be a numpy Generator when stamps jitter")
                jitter = timing.jitter_s * float(np.clip(stamp_rng.standard_normal(), -3.0, 3.0))
            images = cam.capture(pose_at(t_c), noise_rng)
            if images is not None:  # a dropped frame never reaches the synchronizer
                frames.append((i, t_c + jitter, t_c, images))
        frames.sort(key=lambda f: f[1])
        return frames
