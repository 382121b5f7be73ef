"""Iterators over a log's sensor data as numpy: depth frames with their intrinsics, point
clouds, odometry (and the per-frame motion the estimator needs), laser scans, and the camera
poses of ``/tf_static``. Everything is stamped with the message header's time, in seconds.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass

import numpy as np

from hsr.io.bag import Bag, BagError
from hsr.io.decode import (
    camera_intrinsics,
    depth_image,
    laser_ranges,
    odometry_pose,
    pointcloud2_xyz,
    stamp_ns,
    stamp_seconds,
    transform_matrix,
)

__all__ = [
    "DepthFrame",
    "CloudFrame",
    "LaserFrame",
    "OdometryTrack",
    "default_info_topic",
    "depth_frames",
    "cloud_frames",
    "laser_scans",
    "static_transforms",
    "frame_pose",
]

IMAGE, INFO, CLOUD = "sensor_msgs/msg/Image", "sensor_msgs/msg/CameraInfo", "sensor_msgs/msg/PointCloud2"
ODOM, LASER, TF = "nav_msgs/msg/Odometry", "sensor_msgs/msg/LaserScan", "tf2_msgs/msg/TFMessage"


@dataclass(frozen=True, eq=False)
class DepthFrame:
    """One depth image: ``depth`` (H, W) as encoded, metres = value * ``depth_scale``;
    ``intrinsics`` (fx, fy, cx, cy) from the CameraInfo in effect at ``stamp``."""

    camera: int  #: index of the depth topic
    stamp: float  #: header stamp, seconds
    stamp_ns: int  #: the same, exact nanoseconds
    log_time_ns: int
    frame_id: str
    depth: np.ndarray
    depth_scale: float
    intrinsics: tuple[float, float, float, float]


@dataclass(frozen=True, eq=False)
class CloudFrame:
    """One point cloud: ``points`` float32 (N, 3), or (H, W, 3) when organized, in ``frame_id``."""

    camera: int  #: index of the cloud topic
    stamp: float
    stamp_ns: int
    log_time_ns: int
    frame_id: str
    points: np.ndarray


@dataclass(frozen=True, eq=False)
class LaserFrame:
    """One laser scan: beam ``angles`` (radians) and ``ranges`` (metres) as published."""

    stamp: float
    angles: np.ndarray
    ranges: np.ndarray
    range_min: float
    range_max: float


def default_info_topic(depth_topic: str) -> str:
    """The CameraInfo topic next to an image topic (ROS convention: same namespace):
    ``/camera/depth/image_raw`` -> ``/camera/depth/camera_info``, ``image_raw`` ->
    ``camera_info``."""
    if "/" not in depth_topic:  # a relative name in the root namespace
        return "camera_info"
    ns = depth_topic.rsplit("/", 1)[0]
    return f"{ns}/camera_info"


def _as_topics(topics: str | Sequence[str], what: str) -> tuple[str, ...]:
    out = (topics,) if isinstance(topics, str) else tuple(topics)
    if not out or not all(isinstance(t, str) and t for t in out):
        raise ValueError(f"{what} must be one or more topic names, got {topics!r}")
    return out


def depth_frames(
    bag: Bag, topics: str | Sequence[str], info_topics: str | Sequence[str] | None = None
) -> Iterator[DepthFrame]:
    """The depth images of ``topics`` (one per camera) in log order, each with K from the
    newest CameraInfo of its ``info_topics`` stamped at or before it (the first one for images
    older than every CameraInfo). ``info_topics`` default to :func:`default_info_topic`."""
    topics = _as_topics(topics, "depth topics")
    infos = (
        tuple(default_info_topic(t) for t in topics) if info_topics is None else _as_topics(info_topics, "info topics")
    )
    if len(infos) != len(topics):
        raise ValueError(f"give one info topic per depth topic: {len(topics)} depth, {len(infos)} info")
    for t, i in zip(topics, infos):
        bag.check_topic(t, (IMAGE,), "depth topic")
        bag.check_topic(i, (INFO,), f"info topic (of {t})")
    # CameraInfo is small: read it all first, then look it up by stamp.
    tables: dict[str, tuple[list[float], list]] = {i: ([], []) for i in infos}
    for m in bag.messages(infos):
        k, size = camera_intrinsics(m.msg, m.topic)
        stamps, rows = tables[m.topic]
        s = stamp_seconds(m.msg.header)
        j = bisect.bisect_right(stamps, s)
        stamps.insert(j, s)
        rows.insert(j, (k, size))
    index = {t: c for c, t in enumerate(topics)}
    for m in bag.messages(topics):
        c = index[m.topic]
        depth, scale = depth_image(m.msg, m.topic)
        stamp = stamp_seconds(m.msg.header)
        stamps, rows = tables[infos[c]]
        k, size = rows[max(0, bisect.bisect_right(stamps, stamp) - 1)]
        if size != depth.shape:
            raise BagError(
                f"{m.topic}: image is {depth.shape[0]}x{depth.shape[1]} (HxW) but {infos[c]} says {size[0]}x{size[1]}"
            )
        yield DepthFrame(c, stamp, stamp_ns(m.msg.header), m.log_time_ns, str(m.msg.header.frame_id), depth, scale, k)


def cloud_frames(bag: Bag, topics: str | Sequence[str]) -> Iterator[CloudFrame]:
    """The PointCloud2 messages of ``topics`` (one per camera) in log order, as numpy."""
    topics = _as_topics(topics, "cloud topics")
    for t in topics:
        bag.check_topic(t, (CLOUD,), "cloud topic")
    index = {t: c for c, t in enumerate(topics)}
    for m in bag.messages(topics):
        yield CloudFrame(
            index[m.topic],
            stamp_seconds(m.msg.header),
            stamp_ns(m.msg.header),
            m.log_time_ns,
            str(m.msg.header.frame_id),
            pointcloud2_xyz(m.msg, m.topic),
        )


def laser_scans(bag: Bag, topic: str) -> Iterator[LaserFrame]:
    """The LaserScan messages of ``topic`` in log order."""
    bag.check_topic(topic, (LASER,), "laser topic")
    for m in bag.messages((topic,)):
        a, r = laser_ranges(m.msg, m.topic)
        yield LaserFrame(stamp_seconds(m.msg.header), a, r, float(m.msg.range_min), float(m.msg.range_max))


class OdometryTrack:
    """A robot's planar odometry poses over time, and the motion between two instants.

    Poses are linearly interpolated between messages (yaw unwrapped), and held at the first
    or last pose outside the log's odometry. Stamps must not decrease: a log whose odometry
    goes backwards in time is refused (:class:`BagError` naming the topic); of messages with
    the same stamp the first is kept.
    """

    def __init__(self, stamps, x, y, yaw, topic: str = "odometry", child_frame: str | None = None) -> None:
        #: the frame the poses are of (the messages' ``child_frame_id``), None when unnamed
        self.child_frame = child_frame
        self.t = np.asarray(stamps, dtype=np.float64)
        self.x = np.asarray(x, dtype=np.float64)
        self.y = np.asarray(y, dtype=np.float64)
        self.yaw = np.unwrap(np.asarray(yaw, dtype=np.float64))
        if self.t.size == 0:
            raise BagError(f"{topic}: no odometry")
        if not (self.t.shape == self.x.shape == self.y.shape == self.yaw.shape) or self.t.ndim != 1:
            raise ValueError("stamps, x, y and yaw must be 1-D and of one length")
        back = np.flatnonzero(np.diff(self.t) < 0)
        if back.size:
            i = int(back[0])
            raise BagError(
                f"{topic}: odometry goes backwards in time: message {i + 1} is stamped "
                f"{self.t[i + 1]:.9f} s, before message {i} at {self.t[i]:.9f} s"
            )
        # A repeated stamp (a republished message) keeps its first pose.
        keep = np.concatenate([[True], np.diff(self.t) > 0])
        self.t, self.x, self.y, self.yaw = self.t[keep], self.x[keep], self.y[keep], self.yaw[keep]

    @classmethod
    def from_bag(cls, bag: Bag, topic: str) -> OdometryTrack:
        """The track of ``topic``; its ``child_frame`` is the first message's (leading "/"
        dropped)."""
        bag.check_topic(topic, (ODOM,), "odometry topic")
        t, x, y, yaw, child = [], [], [], [], None
        for m in bag.messages((topic,)):
            px, py, pyaw = odometry_pose(m.msg, m.topic)
            t.append(stamp_seconds(m.msg.header))
            x.append(px)
            y.append(py)
            yaw.append(pyaw)
            if child is None:
                child = str(getattr(m.msg, "child_frame_id", "")).lstrip("/")
        return cls(t, x, y, yaw, topic, child or None)

    def pose_at(self, t: float) -> tuple[float, float, float]:
        """``(x, y, yaw)`` at time ``t`` (seconds)."""
        return (
            float(np.interp(t, self.t, self.x)),
            float(np.interp(t, self.t, self.y)),
            float(np.interp(t, self.t, self.yaw)),
        )

    def motion(self, t0: float, t1: float) -> tuple[float, float, float]:
        """``(dx, dy, dtheta)`` from ``t0`` to ``t1``, in the robot frame at ``t0``: what
        :meth:`hsr.Estimator.step` takes."""
        x0, y0, a0 = self.pose_at(t0)
        x1, y1, a1 = self.pose_at(t1)
        c, s = math.cos(a0), math.sin(a0)
        ex, ey = x1 - x0, y1 - y0
        return c * ex + s * ey, -s * ex + c * ey, a1 - a0


def static_transforms(bag: Bag, topic: str = "/tf_static") -> dict[str, tuple[str, np.ndarray]]:
    """``child frame -> (parent frame, 4x4 pose of the child in the parent)`` from ``topic``;
    empty when the log has no such topic. A child published again with the same parent and
    the same transform (a republished /tf_static) is one edge; a child given two parents, or
    two different transforms, is an ambiguous tree and refused (:class:`BagError` naming
    the frames)."""
    if topic not in bag.topics:
        return {}
    bag.check_topic(topic, (TF,), "tf topic")
    out = {}
    for m in bag.messages((topic,)):
        for tr in m.msg.transforms:
            child = str(tr.child_frame_id).lstrip("/")
            parent = str(tr.header.frame_id).lstrip("/")
            pose = transform_matrix(tr.transform, f"{topic} {child}")
            if child in out:
                seen_parent, seen = out[child]
                if seen_parent != parent:
                    raise BagError(
                        f"{topic}: frame {child!r} has two parents, {seen_parent!r} and {parent!r}: "
                        "the transforms do not form a tree"
                    )
                if not np.allclose(seen, pose, rtol=0, atol=1e-9):
                    raise BagError(
                        f"{topic}: frame {child!r} is given two different transforms from {parent!r}: "
                        "its pose is ambiguous"
                    )
                continue
            out[child] = (parent, pose)
    return out


def frame_pose(tree: dict[str, tuple[str, np.ndarray]], frame: str, base: str) -> np.ndarray | None:
    """The 4x4 pose of ``frame`` in ``base`` through the transforms of ``tree`` (from
    :func:`static_transforms`); None when they do not connect the two. A cycle on the way
    up from either frame (the transforms are no tree) is a :class:`BagError` naming its
    frames."""
    frame, base = frame.lstrip("/"), base.lstrip("/")

    def up(f: str) -> dict[str, np.ndarray]:
        """ancestor -> pose of ``f`` in it, ``f`` itself first."""
        poses, pose = {f: np.eye(4)}, np.eye(4)
        while f in tree:
            parent, m = tree[f]
            if parent in poses:
                path = list(poses)
                loop = path[path.index(parent) :] + [parent]
                raise BagError(
                    f"the static transforms form a cycle: {' -> '.join(reversed(loop))} "
                    "(parent -> child; a tree has one root)"
                )
            pose = m @ pose
            poses[parent] = pose
            f = parent
        return poses

    up_frame, up_base = up(frame), up(base)
    for ancestor, pose in up_frame.items():
        if ancestor in up_base:
            return np.linalg.inv(up_base[ancestor]) @ pose
    return None
