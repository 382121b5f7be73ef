"""Depth images, CameraInfo and static transforms as ROS messages, for writing logs.

Each function takes the message classes of a log's type store (``types``, by ROS 2 name:
:attr:`hsr.io.write.LogWriter.types`, or a ``rosbags`` type store's ``types``) and the
message's header, so that any writer builds the same messages: ``hsr sim-bag``
(:mod:`hsr.io.simbag`) and the test logs (tests/io_logs.py). :mod:`hsr.io.decode` reads them.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["image_message", "camera_info_message", "tf_message", "quaternion"]

IMAGE, INFO, TF = "sensor_msgs/msg/Image", "sensor_msgs/msg/CameraInfo", "tf2_msgs/msg/TFMessage"


def image_message(types: dict, header, depth, encoding: str):
    """A sensor_msgs/Image of ``depth`` (H, W) metres. 16UC1: millimetres, 0 for no return and
    for too close (-inf: the format has no too-close value); 32FC1: metres as given (NaN no
    return, -inf too close)."""
    if encoding == "16UC1":
        with np.errstate(invalid="ignore"):
            ok = np.isfinite(depth) & (depth > 0)
        d = np.where(ok, np.round(np.where(ok, depth, 0.0) * 1000.0), 0).astype("<u2")
    else:
        d = np.asarray(depth, dtype="<f4")
    h, w = d.shape
    return types[IMAGE](
        header=header,
        height=h,
        width=w,
        encoding=encoding,
        is_bigendian=0,
        step=w * d.itemsize,
        data=np.frombuffer(d.tobytes(), np.uint8),
    )


def camera_info_message(types: dict, header, sub, ros1: bool):
    """A sensor_msgs/CameraInfo of the pinhole ``sub`` (``width``, ``height``, ``fx``, ``fy``,
    ``cx``, ``cy`` in pixels): K and P row-major, no distortion (plumb_bob, D zero), R the
    identity. ``ros1``: the field names D, K, R, P (ROS 2: d, k, r, p)."""
    k = np.array([sub.fx, 0, sub.cx, 0, sub.fy, sub.cy, 0, 0, 1], float)
    p = np.array([sub.fx, 0, sub.cx, 0, 0, sub.fy, sub.cy, 0, 0, 0, 1, 0], float)
    roi = types["sensor_msgs/msg/RegionOfInterest"](x_offset=0, y_offset=0, height=0, width=0, do_rectify=False)
    names = ("D", "K", "R", "P") if ros1 else ("d", "k", "r", "p")
    return types[INFO](
        header=header,
        height=sub.height,
        width=sub.width,
        distortion_model="plumb_bob",
        binning_x=0,
        binning_y=0,
        roi=roi,
        **dict(zip(names, (np.zeros(5), k, np.eye(3).ravel(), p))),
    )


def quaternion(r: np.ndarray) -> tuple[float, float, float, float]:
    """A rotation matrix as a unit quaternion (x, y, z, w) (Shepperd's method: the largest of
    the four squares first, so no division by a small number)."""
    t = np.trace(r)
    if t > 0:
        s = 2.0 * math.sqrt(t + 1.0)
        return ((r[2, 1] - r[1, 2]) / s, (r[0, 2] - r[2, 0]) / s, (r[1, 0] - r[0, 1]) / s, 0.25 * s)
    i = int(np.argmax(np.diag(r)))
    j, k = (i + 1) % 3, (i + 2) % 3
    s = 2.0 * math.sqrt(1.0 + r[i, i] - r[j, j] - r[k, k])
    q = [0.0, 0.0, 0.0, 0.0]
    q[i] = 0.25 * s
    q[j] = (r[j, i] + r[i, j]) / s
    q[k] = (r[k, i] + r[i, k]) / s
    q[3] = (r[k, j] - r[j, k]) / s
    return tuple(q)


def tf_message(types: dict, pairs, header):
    """A tf2_msgs/TFMessage of ``pairs`` [(parent, child, 4x4 pose of child in parent)];
    ``header(parent)`` gives each transform's header."""
    out = []
    for parent, child, m in pairs:
        q = quaternion(m[:3, :3])
        tr = types["geometry_msgs/msg/Transform"](
            translation=types["geometry_msgs/msg/Vector3"](x=float(m[0, 3]), y=float(m[1, 3]), z=float(m[2, 3])),
            rotation=types["geometry_msgs/msg/Quaternion"](x=q[0], y=q[1], z=q[2], w=q[3]),
        )
        out.append(
            types["geometry_msgs/msg/TransformStamped"](header=header(parent), child_frame_id=child, transform=tr)
        )
    return types[TF](transforms=out)
