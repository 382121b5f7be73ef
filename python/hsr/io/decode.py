"""ROS messages -> numpy, one function per message type, every field checked.

The functions take deserialized ``rosbags`` message objects (attribute access, ROS 1 or
ROS 2 field names) and a ``topic`` used in the errors (:class:`~hsr.io.bag.BagError`).
"""

from __future__ import annotations

import math

import numpy as np

from hsr.io.bag import BagError

__all__ = [
    "stamp_seconds",
    "stamp_ns",
    "depth_image",
    "DEPTH_ENCODINGS",
    "camera_intrinsics",
    "pointcloud2_xyz",
    "odometry_pose",
    "laser_ranges",
    "transform_matrix",
    "pose_matrix",
]

#: Depth encodings hsr reads: name -> (numpy dtype, metres per unit). 16UC1 (and mono16, which
#: some drivers use for the same data) is millimetres with 0 = no return (REP-118); 32FC1 is
#: metres with NaN or 0 = no return and +-inf as the driver wrote it (passed through as is).
DEPTH_ENCODINGS = {"16UC1": ("u2", 0.001), "mono16": ("u2", 0.001), "32FC1": ("f4", 1.0)}

# sensor_msgs/PointField datatypes -> numpy kinds.
_POINTFIELD_TYPES = {1: "i1", 2: "u1", 3: "i2", 4: "u2", 5: "i4", 6: "u4", 7: "f4", 8: "f8"}


def stamp_seconds(header) -> float:
    """A header's stamp in seconds."""
    return header.stamp.sec + header.stamp.nanosec * 1e-9


def stamp_ns(header) -> int:
    """A header's stamp in integer nanoseconds (exact)."""
    return int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)


def depth_image(msg, topic: str) -> tuple[np.ndarray, float]:
    """A sensor_msgs/Image of a depth encoding -> ``(depth (H, W), metres per unit)``.

    ``depth`` is uint16 (16UC1, mono16) or float32 (32FC1) in native byte order; the row
    stride ``step`` and ``is_bigendian`` are honoured. Values are kept as encoded.
    """
    enc = str(msg.encoding)
    if enc not in DEPTH_ENCODINGS:
        raise BagError(f"{topic}: unknown depth encoding {enc!r} (hsr reads {', '.join(DEPTH_ENCODINGS)})")
    kind, scale = DEPTH_ENCODINGS[enc]
    h, w, step = int(msg.height), int(msg.width), int(msg.step)
    if h <= 0 or w <= 0:
        raise BagError(f"{topic}: image size must be positive, got height={h} width={w}")
    dt = np.dtype(kind).newbyteorder(">" if msg.is_bigendian else "<")
    if step < w * dt.itemsize:
        raise BagError(f"{topic}: step {step} is shorter than width * {dt.itemsize} bytes")
    data = np.asarray(msg.data, dtype=np.uint8)
    if data.size < step * (h - 1) + w * dt.itemsize:
        raise BagError(f"{topic}: data holds {data.size} bytes, {h} rows of step {step} need more")
    rows = np.lib.stride_tricks.as_strided(data, (h, w * dt.itemsize), (step, 1))
    depth = np.ascontiguousarray(rows).view(dt).reshape(h, w)
    return depth.astype(dt.newbyteorder("="), copy=False), scale


def camera_intrinsics(msg, topic: str) -> tuple[tuple[float, float, float, float], tuple[int, int]]:
    """A sensor_msgs/CameraInfo -> ``((fx, fy, cx, cy), (height, width))`` from K."""
    k = np.asarray(msg.k if hasattr(msg, "k") else msg.K, dtype=np.float64)
    if k.shape != (9,):
        raise BagError(f"{topic}: K must hold 9 numbers, got {k.size}")
    fx, fy, cx, cy = float(k[0]), float(k[4]), float(k[2]), float(k[5])
    if not (math.isfinite(fx) and math.isfinite(fy) and fx > 0 and fy > 0):
        raise BagError(
            f"{topic}: K has focal length fx={fx}, fy={fy}; both must be > 0 (an uncalibrated camera publishes zeros)"
        )
    if not (math.isfinite(cx) and math.isfinite(cy)):
        raise BagError(f"{topic}: K has a non-finite principal point ({cx}, {cy})")
    return (fx, fy, cx, cy), (int(msg.height), int(msg.width))


def pointcloud2_xyz(msg, topic: str) -> np.ndarray:
    """A sensor_msgs/PointCloud2 -> its x, y, z as float32: (H, W, 3) when organized (height
    > 1), else (N, 3). Any field layout: the offsets, datatypes, ``point_step``, ``row_step``
    and ``is_bigendian`` of the message are honoured; other fields are ignored."""
    fields = {str(f.name): f for f in msg.fields}
    missing = [n for n in ("x", "y", "z") if n not in fields]
    if missing:
        raise BagError(
            f"{topic}: PointCloud2 has no field {', '.join(missing)} (fields: {', '.join(fields) or 'none'})"
        )
    h, w = int(msg.height), int(msg.width)
    ps, rs = int(msg.point_step), int(msg.row_step)
    order = ">" if msg.is_bigendian else "<"
    names, formats, offsets = [], [], []
    for n in ("x", "y", "z"):
        f = fields[n]
        if int(f.datatype) not in _POINTFIELD_TYPES:
            raise BagError(f"{topic}: field {n} has unknown datatype {int(f.datatype)}")
        kind = np.dtype(_POINTFIELD_TYPES[int(f.datatype)]).newbyteorder(order)
        if int(f.offset) + kind.itemsize > ps:
            raise BagError(f"{topic}: field {n} (offset {int(f.offset)}) does not fit point_step {ps}")
        names.append(n)
        formats.append(kind)
        offsets.append(int(f.offset))
    if ps <= 0:
        raise BagError(f"{topic}: point_step must be > 0, got {ps}")
    if rs < w * ps:
        raise BagError(f"{topic}: row_step {rs} is shorter than width * point_step = {w * ps}")
    data = np.asarray(msg.data, dtype=np.uint8)
    if h * w == 0:
        return np.empty((0, 3), np.float32)
    if data.size < rs * (h - 1) + w * ps:
        raise BagError(f"{topic}: data holds {data.size} bytes, {h} rows of row_step {rs} need more")
    dt = np.dtype({"names": names, "formats": formats, "offsets": offsets, "itemsize": ps})
    rows = np.lib.stride_tricks.as_strided(data, (h, w * ps), (rs, 1))
    pts = np.ascontiguousarray(rows).view(dt).reshape(h, w)
    xyz = np.stack([pts[n].astype(np.float32) for n in names], axis=-1)
    return xyz if h > 1 else xyz.reshape(-1, 3)


def _quaternion_matrix(q, what: str) -> np.ndarray:
    x, y, z, w = (float(q.x), float(q.y), float(q.z), float(q.w))
    n = math.sqrt(x * x + y * y + z * z + w * w)
    if not math.isfinite(n) or n < 1e-9:
        raise BagError(f"{what}: orientation quaternion ({x}, {y}, {z}, {w}) is not a rotation")
    x, y, z, w = x / n, y / n, z / n, w / n
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def odometry_pose(msg, topic: str) -> tuple[float, float, float]:
    """A nav_msgs/Odometry -> its planar pose ``(x, y, yaw)`` in the odometry frame."""
    p, q = msg.pose.pose.position, msg.pose.pose.orientation
    r = _quaternion_matrix(q, topic)
    x, y = float(p.x), float(p.y)
    if not (math.isfinite(x) and math.isfinite(y)):
        raise BagError(f"{topic}: odometry position is not finite")
    return x, y, math.atan2(r[1, 0], r[0, 0])


def laser_ranges(msg, topic: str) -> tuple[np.ndarray, np.ndarray]:
    """A sensor_msgs/LaserScan -> ``(angles, ranges)`` float64, angles in radians from
    angle_min by angle_increment; ranges as published (readings outside [range_min,
    range_max] included)."""
    r = np.asarray(msg.ranges, dtype=np.float64)
    inc, a0 = float(msg.angle_increment), float(msg.angle_min)
    if r.size == 0 or not math.isfinite(inc) or inc == 0:
        raise BagError(f"{topic}: LaserScan needs ranges and a finite, non-zero angle_increment (got {inc})")
    angles = a0 + inc * np.arange(r.size)
    if not np.all(np.isfinite(angles)):
        raise BagError(f"{topic}: LaserScan beam angles are not finite (angle_min={a0}, angle_increment={inc})")
    return angles, r


def transform_matrix(t, what: str) -> np.ndarray:
    """A geometry_msgs/Transform -> 4x4 float64."""
    m = np.eye(4)
    m[:3, :3] = _quaternion_matrix(t.rotation, what)
    m[:3, 3] = (float(t.translation.x), float(t.translation.y), float(t.translation.z))
    if not np.all(np.isfinite(m)):
        raise BagError(f"{what}: translation is not finite")
    return m


def pose_matrix(x: float, y: float, z: float, roll: float, pitch: float, yaw: float) -> np.ndarray:
    """4x4 pose from a position and fixed-axis roll, pitch, yaw (radians): R = Rz Ry Rx, the
    convention of ROS's static_transform_publisher and URDF ``rpy``."""
    cr, sr, cp, sp, cy, sy = (
        math.cos(roll),
        math.sin(roll),
        math.cos(pitch),
        math.sin(pitch),
        math.cos(yaw),
        math.sin(yaw),
    )
    m = np.eye(4)
    m[:3, :3] = [
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ]
    m[:3, 3] = (x, y, z)
    return m
