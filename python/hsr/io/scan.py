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

from hsr._checks import as_float, choice, nonnegative, positive
from hsr._io import check_apart
from hsr.estimator import Source
from hsr.homogenize import Homogenizer
from hsr.io.bag import Bag, BagError
from hsr.io.decode import pose_matrix, stamp_seconds
from hsr.io.frames import (
    OdometryTrack,
    cloud_frames,
    default_info_topic,
    depth_frames,
    frame_pose,
    laser_scans,
    static_transforms,
)
from hsr.io.write import SOURCE_TYPE, ScanWriter, output_format
from hsr.layout import DEFAULT_PLANNER, make_layout
from hsr.names import DEFAULT_APERTURE, DEFAULT_ESTIMATOR, DEFAULT_LAYOUT, DEFAULT_MARK_UNSEEN, ESTIMATORS, LAYOUTS
from hsr.pipeline import Pipeline
from hsr.scan_spec import ScanSpec

__all__ = [
    "ScanConfig",
    "ScanReport",
    "convert",
    "camera_fov_deg",
    "slot_laser_ranges",
    "fidelity",
    "too_close_depth",
    "GoalTrack",
    "Agreement",
]


@dataclass(frozen=True)
class ScanConfig:
    """What :func:`convert` reads and how. Metres, radians, seconds; FOV in degrees.

    Give ``depth_topics`` or ``cloud_topics``: one topic for one camera; several for the
    cameras of one sensor, whose frames the ApproximateTime synchronizer puts together: by
    default the 360 rig (two cameras, front first, jointly covering the full circle), or the
    pinholes of a wider camera side by side (``fov_deg`` their joint view, e.g. 180 for two
    90-degree depth cameras, the simulator's camera180).

    With ``policy`` and a goal (``goal`` or ``goal_topic``, in the odometry frame, so
    ``odom_topic`` is needed), each scan also gets the planner's command
    (:meth:`hsr.Planner.step`), and with ``laser_topic`` the policy's action on the laser's
    own scan at the same stamp: the action agreement (docs/io.md).
    """

    depth_topics: tuple[str, ...] = ()  #: sensor_msgs/Image, 16UC1 (mm) or 32FC1 (m)
    info_topics: tuple[str, ...] | None = None  #: CameraInfo per depth topic; None: siblings
    cloud_topics: tuple[str, ...] = ()  #: sensor_msgs/PointCloud2
    odom_topic: str | None = None  #: nav_msgs/Odometry; None: the robot is taken as still
    laser_topic: str | None = None  #: sensor_msgs/LaserScan for the fidelity report
    #: per camera: (x, y, z, roll, pitch, yaw) of the message's frame in the base frame;
    #: None: looked up in ``tf_topic``
    camera_poses: tuple[tuple[float, ...], ...] | None = None
    #: the robot base (x forward, y left, z up), the scan's frame; None: the odometry's
    #: child frame (its messages' child_frame_id), else "base_link"
    base_frame: str | None = None
    tf_topic: str = "/tf_static"
    #: one camera: None = from CameraInfo (required for clouds); several: their joint view,
    #: None = 360 (the rig)
    fov_deg: float | None = None
    #: layout, estimator, aperture, mark_unseen: the camera setup (hsr.names.Setup), by default
    #: hsr.names.DEFAULT; ``**hsr.names.SETUPS["paper"]._asdict()`` is the paper's reading
    layout: str = DEFAULT_LAYOUT  #: one of hsr.names.LAYOUTS
    estimator: str = DEFAULT_ESTIMATOR  #: one of hsr.names.ESTIMATORS
    #: ray-like beams, radians: the nearest return within +-aperture of each beam's centre
    #: (hsr.Homogenizer); None = the whole bin (the paper's). Default 1 degree.
    aperture: float | None = DEFAULT_APERTURE
    #: a beam mostly outside the camera's view is unknown, not measured (False: the paper's)
    mark_unseen: bool = DEFAULT_MARK_UNSEEN
    #: the too-close state, on as in the simulator (NavEnvConfig.too_close): a beam whose only
    #: returns are too close reads range_min, measured. Depth: a -inf pixel (REP-117) and a
    #: return nearer than the too-close depth (below) are too close; clouds: a return nearer
    #: than range_min to the base, in the height band. False: they are no return (free space).
    too_close: bool = True
    #: the camera's minimum depth (Min-Z), metres: returns nearer are too close and a -inf
    #: pixel is placed this deep on its ray. None: the simulator camera's
    #: (hsr.sim.DepthCameraConfig.depth_min, 0.05 m). The too-close depth used is the larger
    #: of this and :func:`too_close_depth` (per camera): a return nearer than range_min to
    #: the base never reads free space.
    min_depth: float | None = None
    min_height: float = 0.05  #: the band of base-frame z kept (the simulator's defaults)
    max_height: float = 0.25
    range_min: float = DEFAULT_PLANNER.range_min  #: the planner's range band (0.12, 3.5 m)
    range_max: float = DEFAULT_PLANNER.range_max
    #: depth: each pixel also covers its horizontal extent u +- 1/2 (hsr.Homogenizer.from_depth);
    #: False: each pixel at its centre, as the simulator's cameras are homogenized
    footprint: bool = True
    max_interval: float = 0.1  #: several cameras: widest set of frames the synchronizer forms, seconds
    queue_size: int = 10  #: several cameras: the synchronizer's per-camera queue
    laser_max_gap: float = 0.05  #: fidelity: a scan is compared with a laser scan this close in time
    scan_topic: str = "/hsr/scan"
    source_topic: str = "/hsr/scan_source"
    #: the planner: a shipped policy's name, a policy file or an exported .onnx (hsr.Planner.load);
    #: None: no actions
    policy: str | os.PathLike | None = None
    #: the goal (x, y) in the odometry frame, metres; or ``goal_topic``
    goal: tuple[float, float] | None = None
    #: geometry_msgs/PoseStamped in the odometry frame: each scan takes the newest goal
    #: stamped at or before it
    goal_topic: str | None = None
    #: refuse a policy that reads its slots at other angles than the scan's layout puts them
    #: (``Planner.check_slots``); False runs it anyway (the paper's reading of a laser policy
    #: through a camera, Table 1) and notes it
    check_slots: bool = True
    cmd_topic: str = "/hsr/cmd_vel"  #: the planner's command per scan (geometry_msgs/TwistStamped)
    #: [camera action, laser action] at each scan whose two actions differ (std_msgs/UInt8MultiArray)
    disagreement_topic: str = "/hsr/disagreement"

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
        twice = next((t for i, t in enumerate(self.topics) if t in self.topics[:i]), None)
        if twice is not None:
            kind = "depth" if self.depth_topics else "cloud"
            raise ValueError(f"{kind} topic {twice} given twice: each camera needs its own topic")
        if self.base_frame is not None and (not isinstance(self.base_frame, str) or not self.base_frame.strip("/")):
            raise ValueError(f"base_frame must be a frame name, got {self.base_frame!r}")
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
        for name in ("mark_unseen", "too_close", "footprint", "check_slots"):
            if not isinstance(getattr(self, name), bool):
                raise TypeError(f"{name} must be a bool, got {type(getattr(self, name)).__name__}")
        if self.min_depth is not None:
            nonnegative(self.min_depth, "min_depth")
        if self.fov_deg is not None:
            fov = positive(self.fov_deg, "fov_deg")
            if n > 1 and not fov <= 360:
                raise ValueError(f"fov_deg: the cameras' joint view is at most 360 degrees, got {fov}")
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
        if self.goal is not None:
            try:
                goal = tuple(as_float(v, "goal") for v in self.goal)
            except TypeError:
                raise TypeError(f"goal must be two numbers (x, y), got {self.goal!r}") from None
            if len(goal) != 2 or not all(map(math.isfinite, goal)):
                raise ValueError(f"goal must be two finite numbers (x, y) in the odometry frame, got {self.goal!r}")
            object.__setattr__(self, "goal", goal)
            if self.goal_topic is not None:
                raise ValueError("give goal or goal_topic, not both")
        has_goal = self.goal is not None or self.goal_topic is not None
        if self.policy is not None and not has_goal:
            raise ValueError("policy: the planner needs a goal (goal or goal_topic, in the odometry frame)")
        if has_goal and self.policy is None:
            raise ValueError("goal: a goal is for the planner; give the policy too")
        if has_goal and self.odom_topic is None:
            raise ValueError(
                "goal: the goal is in the odometry frame, so the planner needs odometry (odom_topic, --odom-topic)"
            )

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
    extrinsics: list  #: per camera, the 4x4 pose of its first message's frame
    base_frame: str = "base_link"  #: the scan's frame (ScanConfig.base_frame, resolved)
    #: the too-close depth of the first frames' homogenization, metres; None: the state is off
    min_depth: float | None = None
    #: per group ("measured", "estimated"): n, mae, median of |output - laser| in metres;
    #: None without a laser topic
    fidelity: dict | None = None
    compared: int = 0  #: scans that had a laser scan within laser_max_gap
    notes: list = field(default_factory=list)
    #: the planner's actions (with ``policy``; :class:`Agreement`'s ``to_dict``): None without a policy
    agreement: dict | None = None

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


#: the near homogenizer's lower range bound (metres): a return at the base's origin is no return
_NEAREST = 1e-6


def too_close_depth(extrinsic: np.ndarray, range_min: float, min_height: float, max_height: float) -> float:
    """The greatest depth (sensor-frame z, metres) at which a return of the height band can
    lie nearer than ``range_min`` (planar range) to the base origin, for a camera whose
    optical frame has the 4x4 pose ``extrinsic`` in the base frame; 0 when none can.

    A point p of the base frame has depth a . (p - t) (a: the optical axis, t: the camera's
    position, both in the base frame). Over |p_xy| <= range_min and min_height <= p_z <=
    max_height that is greatest at range_min |a_xy| + max(a_z min_height, a_z max_height) -
    a . t: a forward camera 5 cm ahead of the base gives 0.12 - 0.05 = 0.07 m."""
    e = np.asarray(extrinsic, np.float64)
    a, t = e[:3, 2], e[:3, 3]
    d = range_min * math.hypot(a[0], a[1]) + max(a[2] * min_height, a[2] * max_height) - float(a @ t)
    return max(d, 0.0)


POSE_STAMPED = "geometry_msgs/msg/PoseStamped"
TWIST_STAMPED = "geometry_msgs/msg/TwistStamped"


class GoalTrack:
    """The goals of a geometry_msgs/PoseStamped topic: :meth:`at` a time, the newest goal
    stamped at or before it (None before the first)."""

    def __init__(self, stamps, xy, frames=()) -> None:
        self.t = np.asarray(stamps, np.float64)
        self.xy = np.asarray(xy, np.float64).reshape(-1, 2)
        self.frames = tuple(frames)  #: the messages' frame ids, in stamp order
        order = np.argsort(self.t, kind="stable")
        self.t, self.xy = self.t[order], self.xy[order]

    @classmethod
    def from_bag(cls, bag: Bag, topic: str) -> GoalTrack:
        bag.check_topic(topic, (POSE_STAMPED,), "goal topic")
        t, xy, frames = [], [], []
        for m in bag.messages((topic,)):
            p = m.msg.pose.position
            x, y = float(p.x), float(p.y)
            if not (math.isfinite(x) and math.isfinite(y)):
                raise BagError(f"goal topic {topic}: a goal position is not finite ({x}, {y})")
            t.append(stamp_seconds(m.msg.header))
            xy.append((x, y))
            frames.append(str(m.msg.header.frame_id).lstrip("/"))
        return cls(t, xy, frames)

    def at(self, t: float) -> tuple[float, float] | None:
        i = int(np.searchsorted(self.t, t, side="right")) - 1
        return None if i < 0 else (float(self.xy[i, 0]), float(self.xy[i, 1]))


class Agreement:
    """The planner's action on each scan (:meth:`hsr.Planner.step`, the goal from the
    config or a :class:`GoalTrack`, the pose from the odometry at the scan's stamp) and on the
    matched laser scan, read at the policy's slot angles (:func:`slot_laser_ranges`); the
    agreement of the two. A scan at the goal (the planner's stop, for both) is not compared.

    The policy is checked against the scan on construction: its slot count, and unless
    ``config.check_slots`` is False its slot angles (ValueError naming ``policy``)."""

    def __init__(self, planner, slot_angles, config: ScanConfig, odom: OdometryTrack, goals: GoalTrack | None) -> None:
        self.planner, self.cfg, self.odom, self.goals = planner, config, odom, goals
        self.notes: list[str] = []
        slot_angles = np.asarray(slot_angles, np.float64)
        if planner.n_slots != len(slot_angles):
            raise ValueError(f"policy {planner.source} reads {planner.n_slots} slots, the scan has {len(slot_angles)}")
        try:
            planner.check_slots(slot_angles)
        except ValueError as e:
            if config.check_slots:
                raise ValueError(f"policy: {e} (the slot check is off with --no-slot-check)") from None
            self.notes.append(f"policy: {str(e).removeprefix('slots: ')}; its actions read them as trained")
        want = planner.contract.slot_angles
        #: where the laser is read for the policy: where it reads its slots (trained on them)
        self.laser_angles = slot_angles if want is None else np.asarray(want, np.float64)
        n = planner.contract.n_actions
        self.confusion = np.zeros((n, n), np.int64)  #: [camera action, laser action] counts
        self.actions = 0  #: scans the planner acted on
        self.stops: dict[str, int] = {}
        self.no_goal = 0  #: scans before the first goal message
        self.disagreements: list[dict] = []
        #: per scan acted on: its stamp (s), the action on it, the laser's (None: no laser scan)
        self.per_scan: dict[str, list] = {"stamp": [], "camera": [], "laser": []}

    def add(self, writer, stamp_ns: int, log_ns: int, frame_id: str, ranges, laser) -> tuple[int, int | None] | None:
        """The scan's command (written on ``cmd_topic``) and, with a matched ``laser``
        (:class:`~hsr.io.frames.LaserFrame` or None), the laser's action (a disagreement
        written on ``disagreement_topic``). Returns (camera action, laser action or None), or
        None when the planner does not act (no goal yet, or a stop)."""
        stamp = stamp_ns * 1e-9
        goal = self.cfg.goal if self.goals is None else self.goals.at(stamp)
        if goal is None:
            self.no_goal += 1
            return None
        pose = self.odom.pose_at(stamp)
        cmd = self.planner.step(ranges, pose, goal)
        T = writer.types
        twist = T["geometry_msgs/msg/Twist"](
            linear=T["geometry_msgs/msg/Vector3"](x=cmd.linear, y=0.0, z=0.0),
            angular=T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=cmd.angular),
        )
        header = writer.header(stamp_ns, frame_id, self.cfg.cmd_topic)
        writer.write_message(self.cfg.cmd_topic, TWIST_STAMPED, log_ns, T[TWIST_STAMPED](header=header, twist=twist))
        if cmd.stop is not None:
            self.stops[cmd.stop] = self.stops.get(cmd.stop, 0) + 1
            return None
        self.actions += 1
        self.per_scan["stamp"].append(stamp)
        self.per_scan["camera"].append(cmd.index)
        self.per_scan["laser"].append(None)
        if laser is None:
            return cmd.index, None
        c = self.cfg
        ref = slot_laser_ranges(laser.angles, laser.ranges, self.laser_angles, c.range_min, c.range_max)
        other = self.planner.step(ref, pose, goal).index
        self.per_scan["laser"][-1] = other
        self.confusion[cmd.index, other] += 1
        if other != cmd.index:
            self.disagreements.append({"stamp": stamp, "camera": cmd.index, "laser": other})
            writer.write_message(
                c.disagreement_topic, SOURCE_TYPE, log_ns, writer.uint8_array([cmd.index, other], "camera,laser")
            )
        return cmd.index, other

    def to_dict(self) -> dict:
        """``policy``, ``actions`` (scans acted on), ``stops`` (by reason), ``no_goal``,
        ``compared`` (of those, with a laser scan), ``agreement`` and ``within_one`` (fractions
        of the compared; None when none was), ``confusion`` (rows: the camera's action, columns:
        the laser's), ``disagreements`` (stamp, camera, laser), ``per_scan`` (lists ``stamp``,
        ``camera``, ``laser``: every scan acted on)."""
        m = self.confusion
        n = int(m.sum())
        i, j = np.indices(m.shape)
        return {
            "policy": self.planner.source,
            "actions": self.actions,
            "stops": dict(self.stops),
            "no_goal": self.no_goal,
            "compared": n,
            "agreement": float(np.trace(m) / n) if n else None,
            "within_one": float(m[np.abs(i - j) <= 1].sum() / n) if n else None,
            "confusion": m.tolist(),
            "disagreements": list(self.disagreements),
            "per_scan": {k: list(v) for k, v in self.per_scan.items()},
        }


class _CameraPoses:
    """Each camera message frame's pose in the base frame, looked up once per (camera,
    frame id): from ``camera_poses`` (one pose per camera, so one frame id) or the static
    transforms (a frame id that changes mid-log gets its own frame's pose)."""

    def __init__(self, bag: Bag, cfg: ScanConfig, base: str) -> None:
        self.cfg, self.base = cfg, base
        self.tree = static_transforms(bag, cfg.tf_topic) if cfg.camera_poses is None else None
        self.poses: dict[tuple[int, str], np.ndarray] = {}

    def __call__(self, frame) -> np.ndarray:
        key = (frame.camera, frame.frame_id.lstrip("/"))
        if key not in self.poses:
            self.poses[key] = self._lookup(frame, key[1])
        return self.poses[key]

    def frame_ids(self, camera: int) -> list[str]:
        """The frame ids camera ``camera``'s messages named so far, in order of appearance."""
        return [f for c, f in self.poses if c == camera]

    def _lookup(self, frame, fid: str) -> np.ndarray:
        cfg, topic = self.cfg, self.cfg.topics[frame.camera]
        if cfg.camera_poses is not None:
            seen = self.frame_ids(frame.camera)
            if seen:
                raise BagError(
                    f"{topic}: the message frame changes from {seen[0]!r} to {fid!r} at stamp {frame.stamp:.9f} s, "
                    f"but --camera-pose gives one pose per camera (give each frame's pose in {cfg.tf_topic} instead)"
                )
            return pose_matrix(*cfg.camera_poses[frame.camera])
        tree = self.tree
        try:
            m = frame_pose(tree, fid, self.base) if tree else None
        except BagError as e:
            raise BagError(f"{cfg.tf_topic}: {e}") from None
        if m is not None:
            return m
        if tree:
            held = sorted({f for child, (parent, _) in tree.items() for f in (child, parent)})
            listed = ", ".join(held[:12]) + (f", ... ({len(held)} frames)" if len(held) > 12 else "")
            where = (
                f"{cfg.tf_topic} does not link it to the base frame {self.base!r} (it holds {listed}); "
                "pass --base-frame FRAME (the robot base among them), or"
            )
        else:
            where = f"the log has no {cfg.tf_topic}; pass"
        raise BagError(
            f"{topic}: camera frame {fid!r}: {where} --camera-pose "
            '"x y z roll pitch yaw" (the frame\'s pose in the base frame)'
        )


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
    planner = None
    if cfg.policy is not None:
        from hsr.planner import Planner

        planner = Planner.load(cfg.policy)
    with Bag(input) as bag:
        odom = OdometryTrack.from_bag(bag, cfg.odom_topic) if cfg.odom_topic else None
        lasers = list(laser_scans(bag, cfg.laser_topic)) if cfg.laser_topic else []
        goals = GoalTrack.from_bag(bag, cfg.goal_topic) if cfg.goal_topic else None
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
        base = (cfg.base_frame or (odom.child_frame if odom is not None else None) or "base_link").lstrip("/")
        poses = _CameraPoses(bag, cfg, base)
        extrinsics = [poses(f) for f in first]
        band = dict(range_min=cfg.range_min, range_max=cfg.range_max)
        popts = dict(
            estimator=cfg.estimator,
            min_height=cfg.min_height,
            max_height=cfg.max_height,
            aperture=cfg.aperture,
            mark_unseen=cfg.mark_unseen,
            **band,
        )

        camera_min_depth = cfg.min_depth
        if camera_min_depth is None and cfg.too_close:
            from hsr.sim.sensors import DepthCameraConfig

            camera_min_depth = DepthCameraConfig().depth_min

        def min_depth(extr) -> float | None:
            """The homogenizers' too-close depth: the larger of the cameras' (a rig's
            homogenizers share one)."""
            if not (cfg.too_close and cfg.depth_topics):
                return None
            geometric = max(too_close_depth(e, cfg.range_min, cfg.min_height, cfg.max_height) for e in extr)
            return float(max(camera_min_depth, geometric))

        if cfg.n_cameras > 1:
            fov = cfg.fov_deg or 360.0
            layout = make_layout(cfg.layout, fov, **band)
            pipe = Pipeline(
                layout,
                extrinsics,
                queue_size=cfg.queue_size,
                max_interval=cfg.max_interval,
                min_depth=min_depth(extrinsics),
                **popts,
            )
        else:
            if cfg.fov_deg is None:
                _, _, cx, _ = first[0].intrinsics
                w = first[0].depth.shape[1]
                if not -0.5 <= cx <= w - 0.5:
                    info = (cfg.info_topics or tuple(map(default_info_topic, cfg.depth_topics)))[0]
                    raise BagError(
                        f"{info}: the principal point cx={cx:g} lies outside the image (columns 0..{w - 1}): "
                        "the image's view is not centred on the camera axis; give --fov"
                    )
            fov = cfg.fov_deg or camera_fov_deg(first[0].intrinsics, first[0].depth.shape[1])
            if not 0 < fov <= 180:
                raise BagError(
                    f"{cfg.topics[0]}: CameraInfo gives a FOV of {fov:.1f} degrees, outside (0, 180]; give --fov"
                )
            layout = make_layout(cfg.layout, fov, **band)
            pipe = Pipeline(layout, extrinsics, min_depth=min_depth(extrinsics), **popts)

        # The homogenization of each set of message frames (one per camera): a frame id
        # that changes mid-log gets its own pose; the estimator (and synchronizer) stay pipe's.
        def near(extr) -> tuple[Homogenizer, ...] | None:
            """Clouds: per camera, a homogenizer of the returns the scan drops as nearer than
            range_min (the height band kept), for the too-close state."""
            if not (cfg.too_close and cfg.cloud_topics):
                return None
            s = layout.scan_spec
            spec = ScanSpec(s.angle_min, s.angle_max, s.angle_increment, _NEAREST, s.range_min)
            return tuple(Homogenizer(spec, e, cfg.min_height, cfg.max_height, aperture=cfg.aperture) for e in extr)

        homogenizers = {tuple(f.frame_id.lstrip("/") for f in first): (pipe, near(extrinsics))}

        def homogenizer(frames) -> tuple[Pipeline, tuple[Homogenizer, ...] | None]:
            key = tuple(f.frame_id.lstrip("/") for f in frames)
            if key not in homogenizers:
                extr = [poses(f) for f in frames]
                homogenizers[key] = (Pipeline(layout, extr, min_depth=min_depth(extr), **popts), near(extr))
            return homogenizers[key]

        agreement = None
        if planner is not None:
            agreement = Agreement(planner, layout.slot_angles, cfg, odom, goals)
        fmt = output_format(out_path, bag.format)
        total = sum(bag.count(t) for t in cfg.topics)
        report = ScanReport(
            str(out_path), fmt, 0, 0, fov, [e.tolist() for e in extrinsics], base, min_depth(extrinsics)
        )
        if agreement is not None:
            report.notes += agreement.notes
        measured = 0  # measured slots over all scans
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
                base,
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
                nonlocal prev_stamp, measured
                frames = tuple(sorted(frames, key=lambda f: f.camera))
                hom, near_hom = homogenizer(frames)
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
                    x = hom.scan_depth(
                        depths, [f.intrinsics for f in frames], depth_scale=scale, footprint=cfg.footprint
                    )
                else:
                    clouds = [f.points for f in frames]
                    x = hom.scan(clouds)
                    if near_hom is not None:
                        # a beam of no return but one nearer than range_min is too close
                        near_x = np.fmin.reduce([h(c) for h, c in zip(near_hom, clouds)])
                        x = np.where(np.isposinf(x) & np.isfinite(near_x), np.float32(-np.inf), x)
                motion = (0.0, 0.0, 0.0)
                if odom is not None and prev_stamp is not None:
                    motion = odom.motion(prev_stamp, stamp)
                prev_stamp = stamp
                ranges, source = pipe.estimator.step(layout.sort(x), *motion)
                writer.write(stamp_ns, log_ns, ranges, source)
                report.scans += 1
                measured += int(np.count_nonzero(np.asarray(source) == Source.MEASURED))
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
                actions = None
                if agreement is not None:
                    actions = agreement.add(writer, stamp_ns, log_ns, base, ranges, matched)
                if rec is not None:
                    rec.add(stamp, frames, ranges, source, matched, [poses(f) for f in frames], actions)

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
                    f"{', '.join(cfg.topics)}: no frame could be used (several cameras: no set within --max-interval)"
                )
            writer.commit()
        if odom is None:
            report.notes.append("no odometry topic: the robot was taken as still between frames")
        for c, topic in enumerate(cfg.topics):
            ids = poses.frame_ids(c)
            if len(ids) > 1:
                report.notes.append(
                    f"{topic}: the message frame changes mid-log ({', '.join(map(repr, ids))}): "
                    f"each frame's pose from {cfg.tf_topic}"
                )
        if measured == 0:
            report.notes.append(
                f"no slot of any scan was measured (all estimated or prior): the camera's view misses the "
                f"scan's beams or the {cfg.min_height:g}-{cfg.max_height:g} m height band (check the CameraInfo, "
                "the camera pose, --min-height/--max-height)"
            )
        if agreement is not None:
            report.agreement = agreement.to_dict()
        if cfg.laser_topic:
            report.fidelity = fidelity(errors)
            if report.compared == 0:
                report.notes.append(f"{cfg.laser_topic}: no laser scan within {cfg.laser_max_gap} s of a frame")
    return report
