"""Robot logs for the hsr.io tests, written with ``rosbags`` directly from the simulator.

:func:`simulate` drives a robot along a fixed arc path in the stage world and records, per
camera frame, the noise-free depth images of hsr.sim's cameras, the true laser (360 rays of
the exact numpy geometry, ``World.ray_distances``) and the true poses; :func:`write_log`
writes them as a log of any format: depth (16UC1 or 32FC1) with CameraInfo, or PointCloud2,
plus Odometry at 4x the frame rate, the LaserScan and /tf_static (base_link -> <cam>_link ->
<cam>_optical_frame). Of hsr.io only :mod:`hsr.io.messages` is used, for the depth image,
CameraInfo and transform messages (their ROS layouts are checked against hand-written values
in tests/test_io.py); the rest is written with rosbags here.
"""

from __future__ import annotations

import math
import shutil
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from hsr.io.messages import camera_info_message, image_message, tf_message

T0 = 100.0  #: first frame stamp, seconds
DT = 0.2  #: frame period
ODOM_PER_FRAME = 4
V = 0.15
OMEGAS = (0.0, 0.75, 0.75, 0.0, -0.75, -1.5, 0.0, 0.75, 0.0, 0.0, -0.75, 0.0, 1.5, 0.0)
START = (0.3, -0.2, 0.4)
# The optical frame (z forward, x right, y down) in the camera's body frame (x forward).
OPTICAL = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])


def arc(pose, w, dt):
    x, y, th = pose
    if abs(w) < 1e-12:
        return (x + V * dt * math.cos(th), y + V * dt * math.sin(th), th)
    r = V / w
    return (x + r * (math.sin(th + w * dt) - math.sin(th)), y - r * (math.cos(th + w * dt) - math.cos(th)), th + w * dt)


def pose_at(t: float):
    """The robot's true world pose at time t >= T0 (the path of OMEGAS, one per frame)."""
    pose, k = START, 0
    while k < len(OMEGAS) and t > T0 + (k + 1) * DT - 1e-12:
        pose = arc(pose, OMEGAS[k], DT)
        k += 1
    return arc(pose, OMEGAS[min(k, len(OMEGAS) - 1)], t - (T0 + k * DT))


@dataclass
class Camera:
    name: str  #: topics /<name>/depth/image_raw, frames <name>_link, <name>_optical_frame
    fov_deg: float
    yaw: float = 0.0  #: mount, robot frame
    x: float = 0.05
    z: float = 0.15
    delay: float = 0.0  #: its frames are taken delay seconds after the frame clock
    frames: list = field(default_factory=list)  #: (t, [(depth (H, W) float64 NaN=none, sub)])
    sim: object = None

    @property
    def body(self) -> np.ndarray:
        """4x4 pose of <name>_link in base_link."""
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        m = np.eye(4)
        m[:3, :3] = [[c, -s, 0], [s, c, 0], [0, 0, 1]]
        m[:3, 3] = (self.x, 0.0, self.z)
        return m


def simulate(cameras: list[Camera], n_frames: int = 12) -> dict:
    """Depth of each camera at its frame times, the true laser and poses at the frame clock."""
    import pybullet as p
    from hsr.sim import DepthCamera, DepthCameraConfig, World

    world = World.stage()
    cid = p.connect(p.DIRECT)
    try:
        world.build(cid)
        for cam in cameras:
            cfg = DepthCameraConfig(
                fov_deg=cam.fov_deg, x=cam.x, z=cam.z, yaw=cam.yaw, noise_sigma=0.0, depth_resolution=0.0
            )
            cam.sim = DepthCamera(cid, cfg)
            cam.frames = []
            for k in range(n_frames):
                t = T0 + k * DT + cam.delay
                cam.frames.append((t, list(zip(cam.sim.true_depth(pose_at(t)), cam.sim.sub_cameras))))
    finally:
        p.disconnect(cid)
    laser_angles = np.arange(360) * (2 * math.pi / 360)
    times = [T0 + k * DT for k in range(n_frames)]
    lasers = [world.ray_distances(*pose_at(t)[:2], pose_at(t)[2] + laser_angles, 3.5) for t in times]
    return {"world": world, "times": times, "laser_angles": laser_angles, "lasers": lasers}


# ------------------------------------------------------------------ writing


class _Log:
    def __init__(self, path: Path, fmt: str):
        from rosbags.typesys import Stores, get_types_from_msg, get_typestore

        self.fmt, self.path = fmt, Path(path)
        self.ros1 = fmt == "ros1"
        if self.ros1:
            from rosbags.rosbag1 import Writer

            self.ts = get_typestore(Stores.ROS1_NOETIC)
            self.ts.register(
                get_types_from_msg("geometry_msgs/TransformStamped[] transforms", "tf2_msgs/msg/TFMessage")
            )
            self.w = Writer(self.path)
        else:
            from rosbags.rosbag2 import StoragePlugin, Writer

            self.ts = get_typestore(Stores.LATEST)
            folder = self.path.with_name(self.path.name + ".d") if fmt == "mcap" else self.path
            plugin = StoragePlugin.SQLITE3 if fmt == "ros2-sqlite3" else StoragePlugin.MCAP
            self.w = Writer(folder, version=9, storage_plugin=plugin)
            self.folder = folder
        self.w.open()
        self.conns = {}
        self.T = self.ts.types

    def header(self, t: float, frame: str):
        sec = int(math.floor(t))
        stamp = self.T["builtin_interfaces/msg/Time"](sec=sec, nanosec=int(round((t - sec) * 1e9)))
        if self.ros1:
            return self.T["std_msgs/msg/Header"](seq=0, stamp=stamp, frame_id=frame)
        return self.T["std_msgs/msg/Header"](stamp=stamp, frame_id=frame)

    def write(self, topic: str, msgtype: str, t: float, msg) -> None:
        """One message; a topic gets one connection per message type (a log may hold more)."""
        if (topic, msgtype) not in self.conns:
            self.conns[topic, msgtype] = self.w.add_connection(topic, msgtype, typestore=self.ts)
        ser = self.ts.serialize_ros1 if self.ros1 else self.ts.serialize_cdr
        self.w.write(self.conns[topic, msgtype], int(round(t * 1e9)), ser(msg, msgtype))

    def close(self) -> Path:
        self.w.close()
        if self.fmt == "mcap":
            f = next(self.folder.glob("*.mcap"))
            f.rename(self.path)
            shutil.rmtree(self.folder)
        return self.path

    # messages

    def image(self, t, frame, depth_m, encoding):
        return image_message(self.T, self.header(t, frame), depth_m, encoding)

    def info(self, t, frame, sub):
        return camera_info_message(self.T, self.header(t, frame), sub, self.ros1)

    def cloud(self, t, frame, pts):
        """PointCloud2 with x, y, z float32 at 0, 4, 8, padding, an rgb uint32 at 16."""
        T = self.T
        n = pts.shape[0]
        rec = np.zeros(
            n,
            dtype=np.dtype(
                {
                    "names": ["x", "y", "z", "rgb"],
                    "formats": ["<f4"] * 3 + ["<u4"],
                    "offsets": [0, 4, 8, 16],
                    "itemsize": 20,
                }
            ),
        )
        rec["x"], rec["y"], rec["z"], rec["rgb"] = pts[:, 0], pts[:, 1], pts[:, 2], 0xFF00FF
        PF = T["sensor_msgs/msg/PointField"]
        fields = [
            PF(name=nm, offset=o, datatype=dt, count=1)
            for nm, o, dt in (("x", 0, 7), ("y", 4, 7), ("z", 8, 7), ("rgb", 16, 6))
        ]
        return T["sensor_msgs/msg/PointCloud2"](
            header=self.header(t, frame),
            height=1,
            width=n,
            fields=fields,
            is_bigendian=False,
            point_step=20,
            row_step=20 * n,
            data=np.frombuffer(rec.tobytes(), np.uint8),
            is_dense=False,
        )

    def odom(self, t, pose, child: str = "base_link"):
        T = self.T
        x, y, th = pose
        P = T["geometry_msgs/msg/Pose"](
            position=T["geometry_msgs/msg/Point"](x=x, y=y, z=0.0),
            orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=math.sin(th / 2), w=math.cos(th / 2)),
        )
        Tw = T["geometry_msgs/msg/Twist"](
            linear=T["geometry_msgs/msg/Vector3"](x=V, y=0.0, z=0.0),
            angular=T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0),
        )
        return T["nav_msgs/msg/Odometry"](
            header=self.header(t, "odom"),
            child_frame_id=child,
            pose=T["geometry_msgs/msg/PoseWithCovariance"](pose=P, covariance=np.zeros(36)),
            twist=T["geometry_msgs/msg/TwistWithCovariance"](twist=Tw, covariance=np.zeros(36)),
        )

    def laser(self, t, ranges, angle_min=0.0, angle_increment=2 * math.pi / 360):
        return self.T["sensor_msgs/msg/LaserScan"](
            header=self.header(t, "base_link"),
            angle_min=angle_min,
            angle_max=angle_min + angle_increment * (len(ranges) - 1),
            angle_increment=angle_increment,
            time_increment=0.0,
            scan_time=DT,
            range_min=0.12,
            range_max=3.5,
            ranges=np.asarray(ranges, np.float32),
            intensities=np.zeros(0, np.float32),
        )

    def tf(self, t, pairs):
        return tf_message(self.T, pairs, lambda parent: self.header(t, parent))


def optical_pose(cam: Camera, sub) -> np.ndarray:
    """4x4 pose of the sub-camera's optical frame in the camera's body frame."""
    return np.linalg.inv(cam.body) @ sub.extrinsic


def write_log(
    path,
    fmt: str,
    cameras: list[Camera],
    sim: dict,
    kind: str = "depth",
    encoding: str = "16UC1",
    tf: bool = True,
    laser: bool = True,
    odom: bool = True,
    tweak=None,
) -> Path:
    """Write the simulated run as a log. ``kind`` "depth": one pinhole per camera (its single
    sub-camera) as Image + CameraInfo in <name>_optical_frame; "cloud": the camera's
    sub-camera clouds, concatenated, in <name>_link. ``tweak(topic, index, msg)`` may return
    a changed message (bad-input tests)."""
    log = _Log(Path(path), fmt)
    counts = {}
    if tweak is not None:
        write = log.write

        def tweaked(topic, msgtype, t, msg):
            i = counts[topic] = counts.get(topic, -1) + 1
            write(topic, msgtype, t, tweak(topic, i, msg))

        log.write = tweaked
    if tf:
        pairs = []
        for cam in cameras:
            pairs.append(("base_link", f"{cam.name}_link", cam.body))
            if kind == "depth":
                pairs.append(
                    (f"{cam.name}_link", f"{cam.name}_optical_frame", optical_pose(cam, cam.sim.sub_cameras[0]))
                )
        log.write("/tf_static", "tf2_msgs/msg/TFMessage", T0 - 1.0, log.tf(T0 - 1.0, pairs))
    if odom:
        n = len(sim["times"])
        for i in range(ODOM_PER_FRAME * (n + 1) + 1):
            t = T0 - DT + i * DT / ODOM_PER_FRAME
            log.write("/odom", "nav_msgs/msg/Odometry", t, log.odom(t, pose_at(max(t, T0))))
    events = []
    for cam in cameras:
        for t, subs in cam.frames:
            events.append((t, cam, subs))
    if laser:
        for t, r in zip(sim["times"], sim["lasers"]):
            events.append((t, None, r))
    events.sort(key=lambda e: (e[0], e[1] is not None))
    for t, cam, data in events:
        if cam is None:
            log.write("/scan", "sensor_msgs/msg/LaserScan", t, log.laser(t, data))
        elif kind == "depth":
            assert len(data) == 1, "depth logs need single-pinhole cameras"
            depth, sub = data[0]
            frame = f"{cam.name}_optical_frame"
            log.write(f"/{cam.name}/depth/camera_info", "sensor_msgs/msg/CameraInfo", t, log.info(t, frame, sub))
            log.write(f"/{cam.name}/depth/image_raw", "sensor_msgs/msg/Image", t, log.image(t, frame, depth, encoding))
        else:
            pts = []
            for depth, sub in data:
                u, v = np.meshgrid(np.arange(sub.width), np.arange(sub.height))
                ok = np.isfinite(depth)
                xyz = np.stack([(u - sub.cx) / sub.fx * depth, (v - sub.cy) / sub.fy * depth, depth], -1)[ok]
                m = optical_pose(cam, sub)
                pts.append(xyz @ m[:3, :3].T + m[:3, 3])
            log.write(
                f"/{cam.name}/points",
                "sensor_msgs/msg/PointCloud2",
                t,
                log.cloud(t, f"{cam.name}_link", np.concatenate(pts)),
            )
    return log.close()


def read_scans(path) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """ranges, sources and frame ids of the /hsr/scan messages of ``hsr scan``'s output, read
    with rosbags."""
    from rosbags.highlevel import AnyReader

    ranges, sources, frames = [], [], []
    with AnyReader([Path(path)]) as r:
        for c, _, raw in r.messages([c for c in r.connections if c.topic == "/hsr/scan"]):
            m = r.deserialize(raw, c.msgtype)
            ranges.append(np.array(m.ranges, np.float64))
            sources.append(np.array(m.intensities).astype(int))
            frames.append(m.header.frame_id)
    return np.array(ranges), np.array(sources), frames


# ------------------------------------------------------------------ small synthetic logs

DEPTH_TOPIC = "/camera/depth/image_raw"
INFO_TOPIC = "/camera/depth/camera_info"


@dataclass(frozen=True)
class Pinhole:
    """A depth camera of ``width`` x ``height`` square pixels over ``fov_deg`` (pixel
    edges), principal point at the image centre unless ``cx`` is given."""

    width: int = 64
    height: int = 4
    fov_deg: float = 90.0
    cx_override: float | None = None

    @property
    def fx(self) -> float:
        return self.width / 2 / math.tan(math.radians(self.fov_deg) / 2)

    @property
    def fy(self) -> float:
        return self.fx

    @property
    def cx(self) -> float:
        return (self.width - 1) / 2 if self.cx_override is None else self.cx_override

    @property
    def cy(self) -> float:
        return (self.height - 1) / 2


def mount(x: float, y: float, z: float, yaw: float) -> np.ndarray:
    """4x4 pose of a level camera body (x forward) at (x, y, z) turned by ``yaw``."""
    c, s = math.cos(yaw), math.sin(yaw)
    m = np.eye(4)
    m[:3, :3] = [[c, -s, 0], [s, c, 0], [0, 0, 1]]
    m[:3, 3] = (x, y, z)
    return m


def optical() -> np.ndarray:
    """4x4 pose of an optical frame (z forward, x right, y down) in its body frame."""
    m = np.eye(4)
    m[:3, :3] = OPTICAL
    return m


def write_frames(
    path,
    fmt: str,
    frames,
    cam: Pinhole = Pinhole(),
    tf=(),
    encoding: str = "16UC1",
    odom_child: str | None = None,
    extra=None,
) -> Path:
    """A log of depth frames: ``frames`` is [(t, frame_id, depth (H, W) metres, NaN = no
    return)], each with its CameraInfo (``cam``); ``tf`` [(parent, child, 4x4)] in one
    /tf_static message (a list of such lists: one message each); ``odom_child``: odometry
    of a robot standing still at the origin, at 20 Hz over the frames, naming this child
    frame; ``extra(log)`` writes more messages (``log.write(topic, msgtype, t, msg)``)."""
    log = _Log(Path(path), fmt)
    t0 = frames[0][0] if frames else T0
    groups = [tf] if tf and not isinstance(tf[0], list) else list(tf)
    for pairs in groups:
        log.write("/tf_static", "tf2_msgs/msg/TFMessage", t0 - 1.0, log.tf(t0 - 1.0, pairs))
    if odom_child is not None and frames:
        n = int(round((frames[-1][0] - t0) / 0.05)) + 2
        for i in range(n + 1):
            t = t0 - 0.05 + 0.05 * i
            log.write("/odom", "nav_msgs/msg/Odometry", t, log.odom(t, (0.0, 0.0, 0.0), child=odom_child))
    if extra is not None:
        extra(log)
    for t, frame, depth in frames:
        log.write(INFO_TOPIC, "sensor_msgs/msg/CameraInfo", t, log.info(t, frame, cam))
        log.write(DEPTH_TOPIC, "sensor_msgs/msg/Image", t, log.image(t, frame, np.asarray(depth, float), encoding))
    return log.close()


def camera_tf(*mounts):
    """/tf_static pairs: base_link -> <name>_link (the mount) -> <name>_opt, per (name, 4x4)."""
    out = []
    for name, m in mounts:
        out += [("base_link", f"{name}_link", m), (f"{name}_link", f"{name}_opt", optical())]
    return out


def wall_bracket(theta: float, d: float, body: np.ndarray, delta: float, fov_deg: float = 90.0):
    """Where a ray-like beam at ``theta`` (base frame) can read a flat wall perpendicular to
    the axis of a level camera, at depth ``d`` before it, the camera's body at ``body`` (4x4 in
    the base frame): the wall's range along a base ray of angle phi is (d + a . t) / cos(phi -
    yaw) (a: the axis, t: the camera's position), so between its range at the angle nearest the
    axis within ``delta`` (the beam's aperture plus a pixel's footprint) of theta, and its range
    at theta. None when the wall's point at theta lies outside the camera's view (less
    ``delta``): the beam may see no wall there."""
    yaw = math.atan2(body[1, 0], body[0, 0])
    k = d + body[0, 0] * body[0, 3] + body[1, 0] * body[1, 3]  # d + a . t
    off = abs(math.remainder(theta - yaw, 2 * math.pi))
    if off >= math.pi / 2:
        return None
    hi = k / math.cos(off)
    p = hi * np.array([math.cos(theta), math.sin(theta)]) - body[:2, 3]  # from the camera
    seen = abs(math.remainder(math.atan2(p[1], p[0]) - yaw, 2 * math.pi))
    if k <= 0 or seen > math.radians(fov_deg / 2) - delta:
        return None
    return k / math.cos(max(off - delta, 0.0)), hi
