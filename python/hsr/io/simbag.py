"""``hsr sim-bag``: a simulated run written as a robot log, for ``hsr scan`` to read.

:func:`write_sim_bag` drives the simulator (:class:`hsr.sim.NavEnv`) in a world with a camera
(the realistic camera model by default, docs/sim.md) and odometry noise, for a number of
control steps, with a policy or the reactive heuristic (:mod:`hsr.rl.heuristic`), and writes
what a robot would have logged, in any of :data:`~hsr.io.bag.FORMATS` (by the output's suffix,
as ``hsr scan`` decides; :class:`~hsr.io.write.LogWriter`: complete or not at all):

- per pinhole j of the camera (a 90 or 120 degree camera has one, wider ones two side by side,
  the 360 rig four): ``/camera{j}/depth/image_raw`` (sensor_msgs/Image, 16UC1 millimetres or
  32FC1 metres) and ``/camera{j}/depth/camera_info`` (sensor_msgs/CameraInfo), in the frame
  ``camera{j}_optical_frame``, stamped when the frame was taken;
- ``/tf_static``: ``base_link -> camera{j}_link -> camera{j}_optical_frame`` and
  ``base_link -> base_scan``;
- ``/odom`` (nav_msgs/Odometry, ``odom -> base_link``): the odometry with its noise, each
  step's measured motion composed from the start, at every control step;
- ``/scan`` (sensor_msgs/LaserScan, ``base_scan``): the laser's full 360 beams, with their
  noise, at every control step;
- ``/goal`` (geometry_msgs/PoseStamped, ``odom``): the robot's goal in the odometry frame at
  every control step (the world goal carried into the odometry frame by the drift so far, as
  a localizer would give it: distance and heading from the odometry pose are the simulator's);
- ``/ground_truth`` (nav_msgs/Odometry, ``world -> base_link``): the true pose.

The returned :class:`SimBag` holds the simulator's own scans of the frames (the reference of
the round trip, tests/test_simbag.py) and :meth:`SimBag.scan_config`, the
:class:`~hsr.io.scan.ScanConfig` under which ``hsr scan`` runs the simulator's chain. See
docs/io.md.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import shlex
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hsr._checks import as_int, choice
from hsr.io.bag import FORMATS
from hsr.io.messages import IMAGE, INFO, TF, camera_info_message, image_message, tf_message
from hsr.io.write import LogWriter, output_format
from hsr.names import CAMERAS, DEFAULT, Setup

__all__ = ["SimBag", "write_sim_bag", "add_parser", "ENCODINGS", "DEFAULT_ODOM_NOISE", "T0_NS"]

#: depth encodings a sim bag writes (REP 118: 16UC1 millimetres, 0 = no return; 32FC1 metres)
ENCODINGS = ("16UC1", "32FC1")
#: the odometry's noise per 0.2 s step, (dx m, dy m, dtheta rad) standard deviations
DEFAULT_ODOM_NOISE = (0.002, 0.001, 0.01)
#: the stamp of the run's first control step (the reset), nanoseconds
T0_NS = 100 * 1_000_000_000
#: frames of a 360 rig whose stamp may still be named by a later synchronized set are held
#: this many control steps before they are written (a set spans at most max_interval)
_HOLD_STEPS = 3

ODOM_TOPIC, LASER_TOPIC, GOAL_TOPIC, TRUTH_TOPIC = "/odom", "/scan", "/goal", "/ground_truth"
BASE_FRAME, ODOM_FRAME, WORLD_FRAME, LASER_FRAME = "base_link", "odom", "world", "base_scan"

ODOM, LASER, POSE = "nav_msgs/msg/Odometry", "sensor_msgs/msg/LaserScan", "geometry_msgs/msg/PoseStamped"
# A camera body's optical frame (z forward, x right, y down) in its link (x forward, z up).
_OPTICAL = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])


def depth_topic(j: int) -> str:
    return f"/camera{j}/depth/image_raw"


def info_topic(j: int) -> str:
    return f"/camera{j}/depth/camera_info"


@dataclass
class SimBag:
    """What :func:`write_sim_bag` wrote, and the simulator's own scans of it."""

    path: str
    format: str
    sensor: str
    world: str
    camera_model: str
    encoding: str
    seed: int
    policy: str  #: the driver: a policy's path, or "heuristic"
    setup: Setup  #: the simulator's camera setup (its own scans')
    too_close: bool  #: the simulator's too-close state (NavEnvConfig.too_close)
    camera_min_depth: float  #: the camera's Min-Z, metres (its too-close depth)
    odom_noise: tuple[float, float, float]
    steps: int  #: control steps run (the reset not counted)
    ended: str  #: "steps" (all run) or "collision"
    goals_reached: int
    images: int  #: depth images written (over all the camera's topics)
    depth_topics: tuple[str, ...]
    info_topics: tuple[str, ...]
    fov_deg: float  #: the camera's view (360 for the rig)
    #: per simulator scan (a step whose camera frame, or rig set, was stepped): its stamp in ns
    #: as hsr scan stamps it, the 24 ranges and source codes, and the control step
    stamps_ns: np.ndarray = field(repr=False, default=None)
    ranges: np.ndarray = field(repr=False, default=None)
    source: np.ndarray = field(repr=False, default=None)
    scan_steps: np.ndarray = field(repr=False, default=None)
    #: the action taken at each control step (steps,)
    actions: np.ndarray = field(repr=False, default=None)
    #: rig: the synchronized sets completed at a step that the simulator did not step (it steps
    #: the newest of a step's sets; hsr scan steps every set)
    sets_skipped: int = 0

    def scan_config(self, **overrides):
        """The :class:`~hsr.io.scan.ScanConfig` that runs the simulator's chain on this log:
        its topics, the simulator's setup, pixels at their centres (``footprint=False``), and
        its too-close state (the camera's Min-Z as ``min_depth``, or ``too_close=False``)."""
        from hsr.io.scan import ScanConfig

        kw = dict(
            depth_topics=self.depth_topics,
            info_topics=self.info_topics,
            odom_topic=ODOM_TOPIC,
            laser_topic=LASER_TOPIC,
            fov_deg=None if len(self.depth_topics) == 1 else self.fov_deg,
            **self.setup._asdict(),
            footprint=False,
            too_close=self.too_close,
            min_depth=self.camera_min_depth if self.too_close else None,
        )
        kw.update(overrides)
        return ScanConfig(**kw)

    def scan_command(self, out: str = "scan.bag") -> str:
        """The ``hsr scan`` command line of :meth:`scan_config`."""
        c = self.scan_config()
        argv = ["hsr", "scan", self.path, "--out", out]
        for t in c.depth_topics:
            argv += ["--depth-topic", t]
        argv += ["--odom-topic", ODOM_TOPIC, "--laser-topic", LASER_TOPIC]
        if c.fov_deg is not None and c.fov_deg != 360:
            argv += ["--fov", f"{c.fov_deg:g}"]
        argv += ["--layout", c.layout, "--estimator", c.estimator]
        argv += ["--aperture", "bin" if c.aperture is None else f"{math.degrees(c.aperture):g}"]
        argv += ["--mark-unseen" if c.mark_unseen else "--no-mark-unseen", "--no-footprint"]
        argv += ["--min-depth", f"{c.min_depth:g}"] if c.too_close else ["--no-too-close"]
        return shlex.join(argv)

    def to_dict(self) -> dict:
        """JSON-ready: the run's figures and the hsr scan command (the arrays left out)."""
        d = {
            f.name: getattr(self, f.name)
            for f in dataclasses.fields(self)
            if f.name not in ("stamps_ns", "ranges", "source", "scan_steps", "actions")
        }
        d["setup"] = self.setup._asdict()
        d["odom_noise"] = list(self.odom_noise)
        d["depth_topics"], d["info_topics"] = list(self.depth_topics), list(self.info_topics)
        d["scans"] = 0 if self.stamps_ns is None else int(len(self.stamps_ns))
        d["scan_command"] = self.scan_command()
        return d


class _Messages:
    """The sim bag's messages, built in the log's type store."""

    def __init__(self, writer: LogWriter) -> None:
        self.w, self.T = writer, writer.types

    def _vec(self, x=0.0, y=0.0, z=0.0):
        return self.T["geometry_msgs/msg/Vector3"](x=float(x), y=float(y), z=float(z))

    def _pose(self, x, y, yaw):
        T = self.T
        return T["geometry_msgs/msg/Pose"](
            position=T["geometry_msgs/msg/Point"](x=float(x), y=float(y), z=0.0),
            orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2)),
        )

    def tf(self, stamp_ns, pairs):
        return tf_message(self.T, pairs, lambda parent: self.w.header(stamp_ns, parent, "/tf_static"))

    def odometry(self, stamp_ns, topic, frame, pose, v, w):
        T = self.T
        return T[ODOM](
            header=self.w.header(stamp_ns, frame, topic),
            child_frame_id=BASE_FRAME,
            pose=T["geometry_msgs/msg/PoseWithCovariance"](pose=self._pose(*pose), covariance=np.zeros(36)),
            twist=T["geometry_msgs/msg/TwistWithCovariance"](
                twist=T["geometry_msgs/msg/Twist"](linear=self._vec(x=v), angular=self._vec(z=w)),
                covariance=np.zeros(36),
            ),
        )

    def goal(self, stamp_ns, xy):
        return self.T[POSE](header=self.w.header(stamp_ns, ODOM_FRAME, GOAL_TOPIC), pose=self._pose(xy[0], xy[1], 0.0))

    def laser(self, stamp_ns, ranges, range_min, range_max, period):
        r = np.asarray(ranges, np.float32)
        inc = 2.0 * math.pi / r.size
        return self.T[LASER](
            header=self.w.header(stamp_ns, LASER_FRAME, LASER_TOPIC),
            angle_min=0.0,
            angle_max=inc * (r.size - 1),
            angle_increment=inc,
            time_increment=0.0,
            scan_time=float(period),
            range_min=float(range_min),
            range_max=float(range_max),
            ranges=r,
            intensities=np.zeros(0, np.float32),
        )

    def image(self, stamp_ns, j, depth, encoding):
        header = self.w.header(stamp_ns, f"camera{j}_optical_frame", depth_topic(j))
        return image_message(self.T, header, depth, encoding)

    def info(self, stamp_ns, j, sub):
        header = self.w.header(stamp_ns, f"camera{j}_optical_frame", info_topic(j))
        return camera_info_message(self.T, header, sub, self.w.ros1)


def _seconds_ns(t: float) -> int:
    """A simulator time (seconds from the reset) as a log stamp, nanoseconds."""
    return T0_NS + int(round(t * 1e9))


def _driver(policy, env):
    """(name, act(obs, info) -> action index). A policy trained on the laser (and the
    heuristic) reads the laser's 24 beams, as in training; any other the sensor's scan (the
    environment's observation)."""
    from hsr.observation import build_observation

    def laser_obs(info):
        return build_observation(
            info["laser_scan"], info["heading"], info["goal_distance"], env.range_max, env.goal_distance_scale
        )

    if policy is None:
        from hsr.rl.heuristic import reactive_action

        return "heuristic", lambda obs, info: reactive_action(laser_obs(info), env.range_max, env.robot.dt)
    from hsr.planner import Planner

    planner = Planner.load(policy)
    on_laser = planner.contract.sensor == "laser"

    def act(obs, info):
        o = laser_obs(info) if on_laser else np.asarray(obs, np.float32)
        return int(np.argmax(planner.q_values(o[None])[0]))

    return planner.source, act


def write_sim_bag(
    path: str | os.PathLike,
    sensor: str = "camera90",
    world: str = "stage",
    steps: int = 300,
    seed: int = 0,
    policy: str | os.PathLike | None = None,
    camera_model: str = "realsense",
    encoding: str = "16UC1",
    odom_noise=DEFAULT_ODOM_NOISE,
    setup: Setup = DEFAULT,
    too_close: bool = True,
    fmt: str | None = None,
    overwrite: bool = False,
    progress: bool = False,
) -> SimBag:
    """Drive the simulator for ``steps`` control steps (0.2 s each; the run ends early at a
    collision) and write the log ``path`` (see the module docstring).

    Args:
        sensor: one of :data:`hsr.names.CAMERAS`.
        world: a built-in world's name or a world file.
        seed: the episode's seed (``NavEnv.reset(seed=...)``: goals, noise, stamps).
        policy: the driver: a shipped policy's name or a policy file (``hsr.Planner.load``);
            None: the reactive heuristic (:mod:`hsr.rl.heuristic`) on the laser.
        camera_model: :data:`hsr.sim.sensors.CAMERA_MODELS` (``realsense``: docs/sim.md).
        encoding: :data:`ENCODINGS`.
        odom_noise: the odometry's noise per step (NavEnvConfig.odom_noise).
        setup: the simulator's camera setup (its own scans, and a camera policy's input).
        too_close: the simulator's too-close state (NavEnvConfig.too_close).
        fmt: one of :data:`~hsr.io.bag.FORMATS`; None: by the suffix of ``path`` (``.bag`` ROS
            1, ``.mcap`` MCAP, else a ROS 2 sqlite3 bag folder), as ``hsr scan`` decides.
        overwrite: replace an existing log (never a folder that is not one).
    """
    from tqdm import tqdm

    from hsr.sim import NavEnv, NavEnvConfig, World
    from hsr.sim.robot import OdometryNoise, compose, relative_motion

    choice(sensor, "sensor", CAMERAS)
    choice(encoding, "encoding", ENCODINGS)
    steps = as_int(steps, "steps", 1)
    seed = as_int(seed, "seed", 0)
    if not isinstance(setup, Setup):
        raise TypeError(f"setup must be a hsr.names.Setup, got {type(setup).__name__}")
    fmt = output_format(path, "ros2-sqlite3") if fmt is None else choice(fmt, "fmt", FORMATS)
    noise = OdometryNoise.of(odom_noise)
    env = NavEnv(
        NavEnvConfig(
            sensor=sensor,
            world=World.load(world),
            max_steps=steps,
            camera_model=camera_model,
            too_close=bool(too_close),
            odom_noise=noise,
            full_laser_scan=True,
            trace=True,
            **setup._asdict(),
        )
    )
    try:
        driver, act = _driver(policy, env)
        subs, rig = env.sub_cameras, env.rig
        cam_cfg = (rig.cameras[0] if rig is not None else env.camera).config
        dt_ns = int(round(env.robot.dt * 1e9))
        with LogWriter(path, fmt, overwrite=overwrite) as writer:
            msg = _Messages(writer)
            writer.write_message("/tf_static", TF, T0_NS, msg.tf(T0_NS, _static_transforms(env)))
            # Messages wait here until no later one can be stamped before them (a rig frame's
            # stamp is known once the synchronizer's set names it), then go out in stamp order;
            # each item: (its stamp in ns, as a callable), order of arrival, topic, type, and
            # the builder of the message from its stamp.
            pending: list = []
            known: dict[tuple[int, int], float] = {}  # rig: (camera, frame index) -> stamp, s
            run = {"order": 0, "images": 0, "sets_skipped": 0}

            def add(when, topic, msgtype, build) -> None:
                pending.append((when, run["order"], topic, msgtype, build))
                run["order"] += 1

            def flush(before_ns: int | None) -> None:
                ready, wait = [], []
                for item in pending:
                    t = item[0]()
                    (ready if before_ns is None or t < before_ns else wait).append((t, item))
                pending[:] = [item for _, item in wait]
                for t, (_, _, topic, msgtype, build) in sorted(ready, key=lambda r: (r[0], r[1][1])):
                    writer.write_message(topic, msgtype, t, build(t))

            def frame(when, j, depth) -> None:
                add(when, info_topic(j), INFO, lambda s: msg.info(s, j, subs[j]))
                add(when, depth_topic(j), IMAGE, lambda s: msg.image(s, j, depth, encoding))
                run["images"] += 1

            sim = {"stamps": [], "ranges": [], "source": [], "steps": [], "actions": []}
            odom = (0.0, 0.0, 0.0)

            def record(info, velocities) -> None:
                """One control step's messages and the simulator's scan of it."""
                nonlocal odom
                k = int(info["steps"])
                t_ns = T0_NS + k * dt_ns
                if k:
                    odom = compose(odom, info["odometry"])
                true = tuple(float(x) for x in info["pose"])
                # the goal in the odometry frame: where the world goal lies from the true
                # pose, put at the same place from the odometry pose
                gx, gy, _ = relative_motion(true, (float(info["goal"][0]), float(info["goal"][1]), 0.0))
                goal = compose(odom, (gx, gy, 0.0))[:2]
                now = lambda: t_ns  # noqa: E731
                o, lz = odom, info["laser_scan_360"]
                add(now, ODOM_TOPIC, ODOM, lambda s: msg.odometry(s, ODOM_TOPIC, ODOM_FRAME, o, *velocities))
                add(now, TRUTH_TOPIC, ODOM, lambda s: msg.odometry(s, TRUTH_TOPIC, WORLD_FRAME, true, *velocities))
                add(now, GOAL_TOPIC, POSE, lambda s: msg.goal(s, goal))
                add(now, LASER_TOPIC, LASER, lambda s: msg.laser(s, lz, env.range_min, env.range_max, env.robot.dt))
                trace = info["trace"]
                if rig is None:
                    for j, depth in trace.depths:
                        frame(now, j, depth)
                    stamp = t_ns
                else:
                    for j, depth in trace.depths:
                        cam = env.sub_camera_owner[j]
                        timing = rig.timings[cam]
                        key = (cam, timing.latest_frame(k * env.robot.dt))
                        nominal = timing.frame_time(key[1])
                        frame(lambda key=key, t=nominal: _seconds_ns(known.get(key, t)), j, depth)
                    for s in trace.sets:
                        for j, st in enumerate(s):
                            timing = rig.timings[env.sub_camera_owner[j]]
                            known[(env.sub_camera_owner[j], int(round((st - timing.phase_s) * timing.rate_hz)))] = st
                    if trace.sets and info["synced"]:
                        run["sets_skipped"] += len(trace.sets) - 1
                        stamp = int(round(np.mean([_seconds_ns(st) for st in trace.sets[-1]])))
                if info["synced"]:
                    sim["stamps"].append(stamp)
                    sim["ranges"].append(np.asarray(info["ranges"], np.float32))
                    sim["source"].append(np.asarray(info["source"], np.uint8))
                    sim["steps"].append(k)
                flush(t_ns - _HOLD_STEPS * dt_ns)

            obs, info = env.reset(seed=seed)
            record(info, (0.0, 0.0))
            ended = "steps"
            with tqdm(total=steps, unit="step", desc="hsr sim-bag", disable=not progress) as bar:
                for _ in range(steps):
                    a = act(obs, info)
                    sim["actions"].append(a)
                    obs, _, terminated, truncated, info = env.step(a)
                    record(info, (env.robot.linear_velocity, env.robot.angular_velocities[a]))
                    bar.update()
                    if terminated:
                        ended = "collision"
                    if terminated or truncated:
                        break
            flush(None)
            writer.commit()
        return SimBag(
            path=str(path),
            format=fmt,
            sensor=sensor,
            world=str(world),
            camera_model=camera_model,
            encoding=encoding,
            seed=seed,
            policy=str(driver),
            setup=setup,
            too_close=bool(cam_cfg.too_close),
            camera_min_depth=float(cam_cfg.depth_min),
            odom_noise=(noise.dx, noise.dy, noise.dtheta),
            steps=len(sim["actions"]),
            ended=ended,
            goals_reached=int(info["goals_reached"]),
            images=run["images"],
            depth_topics=tuple(depth_topic(j) for j in range(len(subs))),
            info_topics=tuple(info_topic(j) for j in range(len(subs))),
            fov_deg=360.0 if rig is not None else float(sensor[len("camera") :]),
            stamps_ns=np.asarray(sim["stamps"], np.int64),
            ranges=np.asarray(sim["ranges"], np.float32).reshape(-1, len(env.slot_angles)),
            source=np.asarray(sim["source"], np.uint8).reshape(-1, len(env.slot_angles)),
            scan_steps=np.asarray(sim["steps"], np.int64),
            actions=np.asarray(sim["actions"], np.int64),
            sets_skipped=run["sets_skipped"],
        )
    finally:
        env.close()


def _static_transforms(env) -> list:
    """/tf_static of the simulator's robot: each pinhole's link (its mount and heading) and
    optical frame, and the laser."""
    out = []
    optical = np.eye(4)
    optical[:3, :3] = _OPTICAL
    for j, sc in enumerate(env.sub_cameras):
        link = np.eye(4)
        link[:3, :3] = sc.extrinsic[:3, :3] @ _OPTICAL.T
        link[:3, 3] = sc.extrinsic[:3, 3]
        out += [(BASE_FRAME, f"camera{j}_link", link), (f"camera{j}_link", f"camera{j}_optical_frame", optical)]
    laser = np.eye(4)
    laser[:3, 3] = (env.laser.config.x, 0.0, env.laser.config.height)
    out.append((BASE_FRAME, LASER_FRAME, laser))
    return out


# --- the CLI subcommand: hsr sim-bag ---------------------------------------------------


def _odom_noise(text: str) -> tuple[float, float, float]:
    """--odom-noise "DX DY DTHETA" (or one number for all three): standard deviations >= 0."""
    try:
        v = tuple(float(x) for x in text.replace(",", " ").split())
    except ValueError:
        v = ()
    if len(v) == 1:
        v = v * 3
    if len(v) != 3 or not all(math.isfinite(x) and x >= 0 for x in v):
        raise argparse.ArgumentTypeError(f'must be "DX DY DTHETA" (m, m, rad per step, each >= 0), got {text!r}')
    return v


def add_parser(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add ``hsr sim-bag`` to the CLI's subcommands."""
    from hsr.cli import WORLD_HELP, Output, add_setup_args, int_at_least, seed_type, world_arg
    from hsr.sim.sensors import CAMERA_MODELS

    b = sub.add_parser("sim-bag", help="a simulated run written as a robot log, for hsr scan (docs/io.md)")
    b.add_argument(
        "--out", type=Path, required=True, help="the log: .bag = ROS 1, .mcap = MCAP, else a ROS 2 bag folder"
    )
    b.add_argument("--sensor", choices=CAMERAS, default="camera90", help="the camera (default camera90)")
    b.add_argument("--world", type=world_arg, default="stage", metavar="NAME|PATH", help=WORLD_HELP)
    b.add_argument("--steps", type=int_at_least(1), default=300, help="control steps of 0.2 s (default 300)")
    b.add_argument("--seed", type=seed_type, default=0, help="the episode's seed: goals, noise, stamps (default 0)")
    b.add_argument(
        "--policy",
        default=None,
        help="the driver: a shipped policy or a policy file (a laser policy reads the laser); "
        "default: the reactive heuristic on the laser (hsr.rl.heuristic)",
    )
    b.add_argument(
        "--camera-model",
        choices=CAMERA_MODELS,
        default="realsense",
        help="realsense (default: D435 noise, holes, drops, Min-Z; docs/sim.md) or ideal (the training camera)",
    )
    b.add_argument("--encoding", choices=ENCODINGS, default="16UC1", help="depth images (default 16UC1 millimetres)")
    b.add_argument(
        "--odom-noise",
        type=_odom_noise,
        default=DEFAULT_ODOM_NOISE,
        metavar='"DX DY DTHETA"',
        help=f"the odometry's noise per step, m, m, rad (default {' '.join(map(str, DEFAULT_ODOM_NOISE))})",
    )
    add_setup_args(b)
    b.add_argument(
        "--no-too-close",
        action="store_true",
        help="the simulator's cameras read pixels nearer than Min-Z as no return (its own scans)",
    )
    b.add_argument("--overwrite", action="store_true", help="replace OUT if it is a log")
    b.add_argument("--json", type=Path, default=None, help="write the run's figures here")
    b.add_argument("--quiet", action="store_true", help="no progress bar")
    b.set_defaults(
        func=cmd_sim_bag,
        outputs={"out": Output("--out", "log", overwrite="overwrite"), "json": Output("--json")},
        inputs=_inputs,
    )
    return b


def _inputs(args: argparse.Namespace) -> dict:
    """--policy's and --world's files, which no output may replace."""
    from hsr.cli import _policy_and_world_inputs

    return _policy_and_world_inputs(args)


def cmd_sim_bag(args: argparse.Namespace) -> int:
    from hsr._io import atomic_write

    try:
        bag = write_sim_bag(
            args.out,
            sensor=args.sensor,
            world=args.world,
            steps=args.steps,
            seed=args.seed,
            policy=args.policy,
            camera_model=args.camera_model,
            encoding=args.encoding,
            odom_noise=args.odom_noise,
            setup=args.setup,
            too_close=not args.no_too_close,
            overwrite=args.overwrite,
            progress=not args.quiet,
        )
    except FileNotFoundError as e:  # an unknown policy: the message lists the shipped ones
        print(f"hsr sim-bag: --policy: {e}", file=sys.stderr)
        return 2
    except (ImportError, TypeError, ValueError, FileExistsError) as e:
        print(f"hsr sim-bag: {e}", file=sys.stderr)
        return 2
    end = "all steps run" if bag.ended == "steps" else f"ended by a collision at step {bag.steps}"
    print(
        f"{bag.steps} steps of {bag.sensor} ({bag.camera_model}, {bag.encoding}) in {bag.world}, driven by "
        f"{bag.policy}: {end}, {bag.goals_reached} goals; {bag.images} depth images on {len(bag.depth_topics)} "
        f"topic(s) -> {bag.path} ({bag.format})"
    )
    print(f"the simulator's chain in hsr scan: {bag.scan_command()}")
    if bag.encoding == "16UC1" and bag.too_close:
        print(
            "note: 16UC1 has no too-close value: too-close pixels are written 0 (no return), so hsr scan reads "
            "no return where the simulator reads too close (--encoding 32FC1 keeps it)"
        )
    if args.json:
        atomic_write(args.json, lambda tmp: Path(tmp).write_text(json.dumps(bag.to_dict(), indent=2)))
    return 0
