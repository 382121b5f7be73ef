"""``hsr scan``: a robot log in, the planner's 24-slot scan out, like depthimage_to_laserscan
and pointcloud_to_laserscan but with hsr's homogenization, slot layout and estimator.

:func:`convert` reads depth images (with CameraInfo) or point clouds of one camera, or of
two cameras paired by the ApproximateTime synchronizer into the 360 rig; turns odometry into
the motion between used frames; runs :class:`hsr.Pipeline`; writes one LaserScan (and its
source codes) per used frame with :class:`~hsr.io.write.ScanWriter`; when the log has a
laser, reports the fidelity of the 24 outputs against it; and, asked to, records the run
(:mod:`hsr.io.record`). See docs/io.md.
"""

from __future__ import annotations

import contextlib
import math
import os
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from hsr._checks import as_float, choice, positive
from hsr._io import check_apart
from hsr.estimator import Source
from hsr.io.bag import Bag, BagError
from hsr.io.decode import pose_matrix
from hsr.io.frames import (
    OdometryTrack,
    cloud_frames,
    depth_frames,
    frame_pose,
    laser_scans,
    static_transforms,
)
from hsr.io.write import ScanWriter, output_format
from hsr.layout import DEFAULT_PLANNER, make_layout
from hsr.names import DEFAULT_APERTURE, DEFAULT_ESTIMATOR, DEFAULT_LAYOUT, DEFAULT_MARK_UNSEEN, ESTIMATORS, LAYOUTS
from hsr.pipeline import Pipeline

__all__ = ["ScanConfig", "ScanReport", "convert", "camera_fov_deg", "slot_laser_ranges", "fidelity"]


@dataclass(frozen=True)
class ScanConfig:
    """What :func:`convert` reads and how. Metres, radians, seconds; FOV in degrees.

    Give ``depth_topics`` or ``cloud_topics``: one topic for one camera, two for the 360 rig
    (front first; the cameras must jointly cover the full circle).
    """

    depth_topics: tuple[str, ...] = ()  #: sensor_msgs/Image, 16UC1 (mm) or 32FC1 (m)
    info_topics: tuple[str, ...] | None = None  #: CameraInfo per depth topic; None: siblings
    cloud_topics: tuple[str, ...] = ()  #: sensor_msgs/PointCloud2
    odom_topic: str | None = None  #: nav_msgs/Odometry; None: the robot is taken as still
    laser_topic: str | None = None  #: sensor_msgs/LaserScan for the fidelity report
    #: per camera: (x, y, z, roll, pitch, yaw) of the message's frame in the base frame;
    #: None: looked up in ``tf_topic``
    camera_poses: tuple[tuple[float, ...], ...] | None = None
    base_frame: str = "base_link"  #: the robot base (x forward, y left, z up); the scan's frame
    tf_topic: str = "/tf_static"
    fov_deg: float | None = None  #: one camera: None = from CameraInfo (required for clouds)
    #: layout, estimator, aperture, mark_unseen: the camera setup (hsr.names.Setup), by default
    #: hsr.names.DEFAULT; ``**hsr.names.SETUPS["paper"]._asdict()`` is the paper's reading
    layout: str = DEFAULT_LAYOUT  #: one of hsr.names.LAYOUTS
    estimator: str = DEFAULT_ESTIMATOR  #: one of hsr.names.ESTIMATORS
    #: ray-like beams, radians: the nearest return within +-aperture of each beam's centre
    #: (hsr.Homogenizer); None = the whole bin (the paper's). Default 1 degree.
    aperture: float | None = DEFAULT_APERTURE
    #: a beam mostly outside the camera's view is unknown, not measured (False: the paper's)
    mark_unseen: bool = DEFAULT_MARK_UNSEEN
    min_height: float = 0.05  #: the band of base-frame z kept (the simulator's defaults)
    max_height: float = 0.25
    range_min: float = DEFAULT_PLANNER.range_min  #: the planner's range band (0.12, 3.5 m)
    range_max: float = DEFAULT_PLANNER.range_max
    max_interval: float = 0.1  #: rig: widest pair of frames the synchronizer forms, seconds
    queue_size: int = 10  #: rig: the synchronizer's per-camera queue
    laser_max_gap: float = 0.05  #: fidelity: a scan is compared with a laser scan this close in time
    scan_topic: str = "/hsr/scan"
    source_topic: str = "/hsr/scan_source"

    def __post_init__(self) -> None:
        for name in ("depth_topics", "cloud_topics"):
            v = getattr(self, name)
            object.__setattr__(self, name, (v,) if isinstance(v, str) else tuple(v))
        if self.info_topics is not None:
            v = self.info_topics
            object.__setattr__(self, "info_topics", (v,) if isinstance(v, str) else tuple(v))
        if bool(self.depth_topics) == bool(self.cloud_topics):
            raise ValueError("give depth topics or cloud topics (one of the two)")
        n = self.n_cameras
        if n not in (1, 2):
            raise ValueError(f"one camera or two (the 360 rig), got {n} topics")
        if self.info_topics is not None and len(self.info_topics) != len(self.depth_topics):
            raise ValueError(
                f"give one info topic per depth topic ({len(self.depth_topics)}), got {len(self.info_topics)}"
            )
        if self.camera_poses is not None:
            poses = tuple(tuple(as_float(v, "camera pose") for v in p) for p in self.camera_poses)
            if len(poses) != n or any(len(p) != 6 or not all(map(math.isfinite, p)) for p in poses):
                raise ValueError(
                    f"camera_poses must hold {n} pose(s) of 6 finite numbers (x y z roll pitch yaw), one per camera"
                )
            object.__setattr__(self, "camera_poses", poses)
        choice(self.layout, "layout", LAYOUTS)
        choice(self.estimator, "estimator", ESTIMATORS)
        if self.aperture is not None:
            positive(self.aperture, "aperture")
        if not isinstance(self.mark_unseen, bool):
            raise TypeError(f"mark_unseen must be a bool, got {type(self.mark_unseen).__name__}")
        if self.fov_deg is not None:
            fov = positive(self.fov_deg, "fov_deg")
            if n == 2 and fov != 360:
                raise ValueError(f"fov_deg: two cameras form the 360 rig, got {fov}")
            if n == 1 and not fov <= 180:
                raise ValueError(f"fov_deg: one camera sees at most 180 degrees, got {fov}")
        for name in ("min_height", "max_height"):
            as_float(getattr(self, name), name)
        if not self.min_height < self.max_height:
            raise ValueError(f"min_height ({self.min_height}) must be < max_height ({self.max_height})")
        for name in ("range_min", "range_max", "max_interval", "laser_max_gap"):
            positive(getattr(self, name), name)
        if self.n_cameras == 1 and self.cloud_topics and self.fov_deg is None:
            raise ValueError("fov_deg: a point cloud has no CameraInfo; give the camera's FOV")

    @property
    def n_cameras(self) -> int:
        return len(self.depth_topics) + len(self.cloud_topics)

    @property
    def topics(self) -> tuple[str, ...]:
        return self.depth_topics or self.cloud_topics


@dataclass
class ScanReport:
    """What :func:`convert` did."""

    output: str
    format: str
    frames: int  #: camera frames read
    scans: int  #: scans written (one per used frame, or per synchronized pair)
    fov_deg: float
    extrinsics: list  #: per camera, the 4x4 pose used
    #: per group ("measured", "estimated"): n, mae, median of |output - laser| in metres;
    #: None without a laser topic
    fidelity: dict | None = None
    compared: int = 0  #: scans that had a laser scan within laser_max_gap
    notes: list = field(default_factory=list)

    def to_dict(self) -> dict:
        return asdict(self)


def camera_fov_deg(intrinsics: Sequence[float], width: int) -> float:
    """A pinhole's horizontal FOV from its outer pixel edges: columns -1/2 .. width - 1/2."""
    fx, _, cx, _ = intrinsics
    return math.degrees(math.atan((cx + 0.5) / fx) + math.atan((width - 0.5 - cx) / fx))


def slot_laser_ranges(
    angles: np.ndarray, ranges: np.ndarray, slot_angles: np.ndarray, range_min: float, range_max: float
) -> np.ndarray:
    """The laser at each slot angle: the beam nearest in angle, read as the planner reads a
    laser: clamped into [range_min, range_max], so +inf (no return) reads range_max and -inf
    (too close, REP-117) range_min; NaN reads range_max."""
    d = np.angle(np.exp(1j * (np.asarray(slot_angles)[:, None] - np.asarray(angles)[None, :])))
    r = np.asarray(ranges, dtype=np.float64)[np.argmin(np.abs(d), axis=1)]
    return np.clip(np.where(np.isnan(r), range_max, r), range_min, range_max)


def fidelity(errors: dict[str, list]) -> dict:
    """Per group: count, mean and median absolute error (metres; None when empty)."""
    out = {}
    for group, e in errors.items():
        a = np.abs(np.asarray(e, dtype=np.float64))
        out[group] = {
            "n": int(a.size),
            "mae": float(a.mean()) if a.size else None,
            "median": float(np.median(a)) if a.size else None,
        }
    return out


def _extrinsics(bag: Bag, cfg: ScanConfig, first_frames: list[str]) -> list[np.ndarray]:
    if cfg.camera_poses is not None:
        return [pose_matrix(*p) for p in cfg.camera_poses]
    tree = static_transforms(bag, cfg.tf_topic)
    out = []
    for topic, frame in zip(cfg.topics, first_frames):
        m = frame_pose(tree, frame, cfg.base_frame) if tree else None
        if m is None:
            where = (
                f"{cfg.tf_topic} does not link it to {cfg.base_frame!r}" if tree else f"the log has no {cfg.tf_topic}"
            )
            raise BagError(
                f"{topic}: camera frame {frame!r}: {where}; pass --camera-pose "
                '"x y z roll pitch yaw" (the frame\'s pose in the base frame)'
            )
        out.append(m)
    return out


def _frames(bag: Bag, cfg: ScanConfig):
    if cfg.depth_topics:
        return depth_frames(bag, cfg.depth_topics, cfg.info_topics)
    return cloud_frames(bag, cfg.cloud_topics)


def convert(
    input: str | os.PathLike,
    output: str | os.PathLike,
    config: ScanConfig,
    progress: bool = False,
    overwrite: bool = False,
    rrd: str | os.PathLike | None = None,
) -> ScanReport:
    """Convert the log ``input`` into the planner's scans in ``output`` (see the module
    docstring); ``rrd``: also record the run to this Rerun file (:mod:`hsr.io.record`).
    Raises :class:`~hsr.io.bag.BagError` (a ValueError naming the topic or field) for bad
    input, FileExistsError when ``output`` exists and not ``overwrite``; ``output`` (and
    ``rrd``) are then untouched."""
    if not isinstance(config, ScanConfig):
        raise TypeError(f"config must be a ScanConfig, got {type(config).__name__}")
    cfg = config
    out_path = Path(output)
    if out_path.exists() and not overwrite:
        raise FileExistsError(f"{out_path} exists; choose another --out or pass --overwrite")
    check_apart({"the input": input}, {"--out": out_path, **({} if rrd is None else {"--rrd": rrd})})
    if rrd is not None and Path(rrd).is_dir():
        raise ValueError(f"rrd {rrd}: is a directory, not a file")
    with Bag(input) as bag:
        odom = OdometryTrack.from_bag(bag, cfg.odom_topic) if cfg.odom_topic else None
        lasers = list(laser_scans(bag, cfg.laser_topic)) if cfg.laser_topic else []
        # The first frame of each camera gives its frame id and (depth) its size and K.
        first = {}
        for f in _frames(bag, cfg):
            first.setdefault(f.camera, f)
            if len(first) == cfg.n_cameras:
                break
        missing = [t for c, t in enumerate(cfg.topics) if c not in first]
        if missing:
            raise BagError(f"{missing[0]}: no messages")
        first = [first[c] for c in range(cfg.n_cameras)]
        extrinsics = _extrinsics(bag, cfg, [f.frame_id for f in first])
        band = dict(range_min=cfg.range_min, range_max=cfg.range_max)
        popts = dict(
            estimator=cfg.estimator,
            min_height=cfg.min_height,
            max_height=cfg.max_height,
            aperture=cfg.aperture,
            mark_unseen=cfg.mark_unseen,
            **band,
        )
        if cfg.n_cameras == 2:
            fov = 360.0
            pipe = Pipeline(
                make_layout(cfg.layout, fov, **band),
                extrinsics,
                queue_size=cfg.queue_size,
                max_interval=cfg.max_interval,
                **popts,
            )
        else:
            fov = cfg.fov_deg or camera_fov_deg(first[0].intrinsics, first[0].depth.shape[1])
            if not 0 < fov <= 180:
                raise BagError(
                    f"{cfg.topics[0]}: CameraInfo gives a FOV of {fov:.1f} degrees, outside (0, 180]; give --fov"
                )
            pipe = Pipeline(make_layout(cfg.layout, fov, **band), extrinsics, **popts)
        layout = pipe.layout
        fmt = output_format(out_path, bag.format)
        total = sum(bag.count(t) for t in cfg.topics)
        report = ScanReport(str(out_path), fmt, 0, 0, fov, [e.tolist() for e in extrinsics])
        errors = {"measured": [], "estimated": []}
        laser_t = np.array([s.stamp for s in lasers])
        prev_stamp = None

        from tqdm import tqdm

        recording = contextlib.nullcontext()
        if rrd is not None:
            from hsr.io.record import ScanRecording

            recording = ScanRecording(rrd, extrinsics, layout.slot_angles, cfg.range_min, cfg.range_max, first)
        with (
            recording as rec,
            ScanWriter(
                out_path,
                fmt,
                cfg.base_frame,
                cfg.range_min,
                cfg.range_max,
                cfg.scan_topic,
                cfg.source_topic,
                overwrite=overwrite,
            ) as writer,
            tqdm(total=total, unit="frame", desc="hsr scan", disable=not progress) as bar,
        ):
            last = -math.inf

            def sets_of(frame):
                """The frame sets ready for a step (a rig publishes a pair once it is sure)."""
                if pipe.sync is None:
                    return [(frame,)]
                # The rig's synchronizer itself: its sets carry the whole frames (stamps, K).
                return [tuple(f for _, f in s) for s in pipe.sync.push(frame.camera, frame.stamp, frame)]

            def flush():
                """End of log: a far later sentinel on every camera releases the pairs still
                held (max_interval keeps the sentinels out of them); their own set is dropped."""
                if pipe.sync is None:
                    return []
                out = []
                for c in range(cfg.n_cameras):
                    out += [tuple(f for _, f in s) for s in pipe.sync.push(c, last + 1e3, None)]
                return [s for s in out if all(f is not None for f in s)]

            def step(frames):
                nonlocal prev_stamp
                stamp_ns = int(round(np.mean([f.stamp_ns for f in frames])))
                stamp = stamp_ns * 1e-9
                log_ns = max(f.log_time_ns for f in frames)
                if cfg.depth_topics:
                    scales = {f.depth_scale for f in frames}
                    if len(scales) == 1:
                        depths, scale = [f.depth for f in frames], scales.pop()
                    else:  # cameras of different encodings: both in metres
                        depths = [f.depth.astype(np.float32) * np.float32(f.depth_scale) for f in frames]
                        scale = 1.0
                    x = pipe.scan_depth(depths, [f.intrinsics for f in frames], depth_scale=scale)
                else:
                    x = pipe.scan([f.points for f in frames])
                motion = (0.0, 0.0, 0.0)
                if odom is not None and prev_stamp is not None:
                    motion = odom.motion(prev_stamp, stamp)
                prev_stamp = stamp
                ranges, source = pipe.estimator.step(layout.sort(x), *motion)
                writer.write(stamp_ns, log_ns, ranges, source)
                report.scans += 1
                matched = None
                if laser_t.size:
                    j = int(np.argmin(np.abs(laser_t - stamp)))
                    if abs(laser_t[j] - stamp) <= cfg.laser_max_gap:
                        matched = lasers[j]
                        ref = slot_laser_ranges(
                            lasers[j].angles, lasers[j].ranges, layout.slot_angles, cfg.range_min, cfg.range_max
                        )
                        e = np.asarray(ranges, np.float64) - ref
                        meas = np.asarray(source) == Source.MEASURED
                        errors["measured"] += e[meas].tolist()
                        errors["estimated"] += e[~meas].tolist()
                        report.compared += 1
                if rec is not None:
                    rec.add(stamp, frames, ranges, source, matched)

            for frame in _frames(bag, cfg):
                report.frames += 1
                bar.update()
                last = max(last, frame.stamp)
                for frames in sets_of(frame):
                    step(frames)
            for frames in flush():
                step(frames)
            if report.scans == 0:
                raise BagError(
                    f"{', '.join(cfg.topics)}: no frame could be used (two cameras: no pair within --max-interval)"
                )
            writer.commit()
        if odom is None:
            report.notes.append("no odometry topic: the robot was taken as still between frames")
        if cfg.laser_topic:
            report.fidelity = fidelity(errors)
            if report.compared == 0:
                report.notes.append(f"{cfg.laser_topic}: no laser scan within {cfg.laser_max_gap} s of a frame")
    return report
