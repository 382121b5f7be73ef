"""``NavEnv``: the paper's navigation task as a Gymnasium environment, on any sensor.

A TurtleBot3-like robot drives at 0.15 m/s in a walled arena and picks one of five angular
velocities every 0.2 s; it must reach goals (16 fixed positions, one at a time) without
colliding. The policy sees 24 ranges (from the laser, or from a camera through ``hsr.Pipeline``:
homogenize -> sort -> estimate -> interpolate), the heading to the goal and the distance to it.
Collision, goals and reward come from the ground truth (``World.clearance``), the same for every
sensor. See docs/sim.md for every definition.
"""

from __future__ import annotations

import dataclasses
import math
import weakref
from dataclasses import dataclass
from functools import partial
from numbers import Integral, Real

import gymnasium as gym
import numpy as np
import pybullet as p
from gymnasium import spaces

from hsr._checks import as_int as _as_int
from hsr._checks import choice as _check_choice
from hsr._checks import finite as _check_real
from hsr._checks import optional_instance as _check_type
from hsr._checks import positive as _check_positive
from hsr.layout import DEFAULT_PLANNER, make_layout
from hsr.names import (
    DEFAULT_APERTURE,
    DEFAULT_ESTIMATOR,
    DEFAULT_LAYOUT,
    DEFAULT_MARK_UNSEEN,
    ESTIMATORS,
    LAYOUTS,
    PRIOR,
    SENSORS,
)
from hsr.observation import OBSERVATION_LAYOUT, build_observation, goal_geometry
from hsr.pipeline import Pipeline
from hsr.sim.robot import Odometry, RobotConfig, compose_motion, integrate, wrap_angle
from hsr.sim.sensors import (
    BACKENDS,
    CAMERA_MODELS,
    CameraModel,
    CameraRig360,
    DepthCamera,
    DepthCameraConfig,
    Laser,
    LaserConfig,
    Rig360Config,
)
from hsr.sim.world import World
from hsr.trace import StepTrace

__all__ = ["NavEnv", "NavEnvConfig", "RewardConfig", "SENSORS", "N_BEAMS", "make_vec"]

#: The planner's input: 24 ranges (the laser's beams at k * 15 degrees).
N_BEAMS = DEFAULT_PLANNER.n_total
#: The cameras' depth path homogenizes each pixel at its centre (``Homogenizer.from_depth``
#: without the pixel footprint), as the paper's point clouds are: see docs/sim.md.
_FOOTPRINT = False
_STREAMS = ("goal", "laser", "camera", "odometry", "stamp")


@dataclass(frozen=True)
class RewardConfig:
    """The ROBOTIS turtlebot3_dqn stage reward (see docs/sim.md), the same for every sensor.

    Each step that neither collides nor reaches the goal earns
    ``heading_scale * yaw_reward * distance_base ** (distance / goal_start_distance)``, where
    ``yaw_reward = 1 - 2 |wrap(heading - w * heading_per_angular_velocity)| / pi`` is in
    [-1, 1]: each action "aims" at a heading proportional to its angular velocity w (ROBOTIS:
    22.5 degrees per 0.75 rad/s, i.e. pi/6 s), and is rewarded by how close the goal's heading
    (after the step) is to that aim. ``goal_start_distance`` is the distance to the goal when it
    was set, so with ROBOTIS's ``distance_base`` of 2 the factor runs from 2 (at the start) to
    1 (at the goal): the heading is worth more far from the goal. ``distance_base`` 1 drops the
    factor; below 1 it grows towards the goal instead (not in ROBOTIS; a training knob).
    A reached goal gives ``+goal_bonus`` and a collision ``-collision_penalty`` instead.
    """

    heading_scale: float = 5.0  #: ROBOTIS: yaw_reward * 5
    goal_bonus: float = 200.0  #: ROBOTIS: +200 on the step that reaches the goal
    collision_penalty: float = 200.0  #: ROBOTIS: -200 on the step that collides
    heading_per_angular_velocity: float = math.pi / 6  #: seconds: action w "aims" at w * this
    #: ROBOTIS: 2 ** (distance / goal_start_distance); the factor at the start of a goal (> 0)
    distance_base: float = 2.0

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if isinstance(v, bool) or not isinstance(v, (Real, np.floating, np.integer)):
                raise TypeError(f"reward.{f.name} must be a real number, got {type(v).__name__}")
            if not math.isfinite(float(v)):
                raise ValueError(f"reward.{f.name} must be finite, got {v}")
            object.__setattr__(self, f.name, float(v))
        if self.distance_base <= 0:
            raise ValueError(f"reward.distance_base must be > 0, got {self.distance_base}")

    @classmethod
    def from_dict(cls, d: dict) -> RewardConfig:
        """ROBOTIS's reward with the fields of ``d`` over it; ValueError naming unknown fields."""
        names = [f.name for f in dataclasses.fields(cls)]
        unknown = set(d) - set(names)
        if unknown:
            raise ValueError(f"unknown RewardConfig fields {sorted(unknown)} (RewardConfig fields: {', '.join(names)})")
        return cls(**d)

    def yaw_reward(self, heading: float, angular_velocity: float) -> float:
        """1 when the action turns exactly towards the goal, -1 when exactly away."""
        err = wrap_angle(heading - angular_velocity * self.heading_per_angular_velocity)
        return 1.0 - 2.0 * abs(err) / math.pi


def _disconnect(client: int) -> None:
    try:
        if p.isConnected(physicsClientId=client):
            p.disconnect(physicsClientId=client)
    except Exception:  # interpreter shutdown: pybullet may be half torn down
        pass


@dataclass(frozen=True)
class NavEnvConfig:
    """Everything a :class:`NavEnv` is built from. Metres, seconds, radians.

    ``NavEnv(config)``, or ``NavEnv("camera90", max_steps=100, ...)`` with these fields as
    keywords (also through ``gymnasium.make("hsr/Nav-v0", ...)``). Validated when built.
    """

    #: ``"laser"``, ``"camera90"`` ... ``"camera180"`` or ``"camera360"`` (two 180-degree
    #: cameras, front and back): :data:`hsr.names.SENSORS`
    sensor: str = "laser"
    #: cameras: ``"paper"`` (Table 1) or ``"aligned"`` (slots at the laser's angles). This and
    #: the next three fields are a camera setup (:class:`hsr.names.Setup`); their defaults are
    #: ``hsr.names.DEFAULT`` (the ablation's recommendation), and
    #: ``NavEnv(sensor, **hsr.names.SETUPS["paper"]._asdict())`` is the paper's reading.
    layout: str = DEFAULT_LAYOUT
    #: cameras: :data:`hsr.names.ESTIMATORS` (``"paper"``: Algorithms 1-3)
    estimator: str = DEFAULT_ESTIMATOR
    #: the arena; None = ``World.stage()``
    world: World | None = None
    #: steps after which an episode is truncated (the paper's 500)
    max_steps: int = 500
    #: cameras: ``"raycast"`` or ``"render"`` (``getCameraImage``)
    render_backend: str = "raycast"
    #: odometry noise fed to the estimator: a number (the same sigma for dx, dy in metres and
    #: dtheta in radians, per step), a ``(dx, dy, dtheta)`` triple or an
    #: :class:`~hsr.sim.robot.OdometryNoise`. Poses, goals and collisions stay true.
    odom_noise: object = 0.0
    #: collision when the ground-truth clearance (robot centre to the nearest surface) is below
    collision_distance: float = 0.15
    #: a goal is reached when the robot's centre is closer than this
    goal_radius: float = 0.2
    reward: RewardConfig = RewardConfig()  #: None = the default
    robot: RobotConfig = RobotConfig()  #: None = the default
    #: the laser, also the planner's range band; None = the default
    laser: LaserConfig = LaserConfig()
    #: the single cameras (its ``fov_deg`` is set from ``sensor``); None = the default
    camera: DepthCameraConfig = DepthCameraConfig()
    rig: Rig360Config = Rig360Config()  #: None = the default
    #: cameras: :data:`hsr.sim.sensors.CAMERA_MODELS` name applied to ``camera`` and the rig's
    #: cameras (:class:`~hsr.sim.sensors.CameraModel`): ``"ideal"`` (the configs as given, the
    #: training camera) or ``"realsense"`` (D435: resolution, z^2 noise, holes, drops, Min-Z)
    camera_model: str = "ideal"
    #: cameras: the too-close state (min depth -> -inf beam -> range_min) when the camera model
    #: has it; False reads too-close pixels as no return (the ablation: +inf, range_max)
    too_close: bool = True
    #: the robot-frame height band kept by homogenization (drops the floor; keeps what the
    #: 0.19 m robot can hit)
    min_height: float = 0.05
    max_height: float = 0.25
    #: passed to ``hsr.Estimator`` (e.g. ``{"max_age": 50}``)
    estimator_options: dict | None = None
    #: cameras: ray-like beams, radians: a beam keeps the returns within +-aperture of its
    #: centre angle (``hsr.Homogenizer``); None = the whole bin (the paper's). Default 1 degree.
    aperture: float | None = DEFAULT_APERTURE
    #: cameras: beams mostly outside the view are unknown (NaN, handed to the estimator)
    #: instead of a "measured" range_max; False = the paper's
    mark_unseen: bool = DEFAULT_MARK_UNSEEN
    #: ``numThreads`` of ``p.rayTestBatch`` (-1: single-threaded)
    ray_threads: int = -1
    #: also put the 360-ray laser scan in ``info["laser_scan_360"]`` (the 24 beams are then its
    #: rays at k * 15 degrees; all 360 draw noise, so the laser's noise sequence differs)
    full_laser_scan: bool = False
    #: put a :class:`hsr.trace.StepTrace` in ``info["trace"]`` (what the sensors, the
    #: synchronizer and the pipeline produced); off: no cost. ``NavEnv.trace`` switches it.
    trace: bool = False

    def __post_init__(self) -> None:
        _check_choice(self.sensor, "sensor", SENSORS)
        _check_choice(self.layout, "layout", LAYOUTS)
        _check_choice(self.estimator, "estimator", ESTIMATORS)
        _check_choice(self.render_backend, "render_backend", BACKENDS)
        _check_choice(self.camera_model, "camera_model", CAMERA_MODELS)
        _check_type(self.world, "world", World)
        object.__setattr__(self, "max_steps", _as_int(self.max_steps, "max_steps", 1))
        for name in ("collision_distance", "goal_radius"):
            object.__setattr__(self, name, _check_positive(getattr(self, name), name))
        for name, cls in (
            ("reward", RewardConfig),
            ("robot", RobotConfig),
            ("laser", LaserConfig),
            ("camera", DepthCameraConfig),
            ("rig", Rig360Config),
        ):
            if getattr(self, name) is None:  # None: the default (as the keyword API always took)
                object.__setattr__(self, name, cls())
            if not isinstance(getattr(self, name), cls):
                raise TypeError(f"{name} must be a {cls.__name__}, got {type(getattr(self, name)).__name__}")
        if self.laser.n_rays % N_BEAMS:
            raise ValueError(f"laser.n_rays must be a multiple of {N_BEAMS}, got {self.laser.n_rays}")
        for name in ("min_height", "max_height"):
            object.__setattr__(self, name, _check_real(getattr(self, name), name))
        if not self.min_height < self.max_height:
            raise ValueError(f"min_height ({self.min_height}) must be < max_height ({self.max_height})")
        if self.estimator_options is not None and not isinstance(self.estimator_options, dict):
            raise TypeError(f"estimator_options must be a dict or None, got {type(self.estimator_options).__name__}")
        if self.aperture is not None:
            object.__setattr__(self, "aperture", _check_positive(self.aperture, "aperture"))
        if not isinstance(self.mark_unseen, (bool, np.bool_)):
            raise TypeError(f"mark_unseen must be a bool, got {type(self.mark_unseen).__name__}")
        object.__setattr__(self, "mark_unseen", bool(self.mark_unseen))
        object.__setattr__(self, "ray_threads", _as_int(self.ray_threads, "ray_threads"))
        object.__setattr__(self, "full_laser_scan", bool(self.full_laser_scan))
        object.__setattr__(self, "trace", bool(self.trace))
        if not isinstance(self.too_close, bool):
            raise TypeError(f"too_close must be a bool, got {type(self.too_close).__name__}")


class NavEnv(gym.Env):
    """Goal-reaching navigation with a laser or a depth camera (Gymnasium API).

    Args:
        sensor: a :class:`NavEnvConfig`, or its ``sensor`` (then ``options`` are its other
            fields as keywords, e.g. ``NavEnv("camera90", layout="aligned", max_steps=100)``).
        seed: used by the first ``reset()`` that is given no seed (Gymnasium seeds through
            ``reset(seed=...)``; this is a convenience for vectorized or registered envs).
        render_mode: only None (Rerun recording is the visualization path).

    Observation (float32, 26 values, all bounds finite): 24 ranges / range_max in [0, 1]
    (slot order of the sensor's layout, slot 0 first counter-clockwise of the front; the
    laser's beams at k * 15 degrees), heading to the goal / pi in [-1, 1] (positive: goal to
    the left), distance to the goal / arena diagonal clipped to [0, 1].
    """

    metadata = {"render_modes": [], "render_fps": 5}
    #: The observation's meaning; policy files record it and refuse another one.
    observation_layout = OBSERVATION_LAYOUT

    def __init__(
        self,
        sensor: str | NavEnvConfig = "laser",
        *,
        seed: int | None = None,
        render_mode: str | None = None,
        **options,
    ) -> None:
        super().__init__()
        if isinstance(sensor, NavEnvConfig):
            cfg = dataclasses.replace(sensor, **options) if options else sensor
        else:
            unknown = set(options) - {f.name for f in dataclasses.fields(NavEnvConfig)}
            if unknown:
                raise TypeError(f"NavEnv got unknown options {sorted(unknown)} (see NavEnvConfig)")
            cfg = NavEnvConfig(sensor=sensor, **options)
        self.config = cfg
        if seed is not None:
            _as_int(seed, "seed", 0)
        self._init_seed = None if seed is None else int(seed)
        if render_mode is not None:
            raise ValueError(f"render_mode must be None (no render modes), got {render_mode!r}")
        self.render_mode = None
        self.sensor = cfg.sensor
        self.world = cfg.world or World.stage()
        self.max_steps, self.robot = cfg.max_steps, cfg.robot
        self.collision_distance, self.goal_radius = cfg.collision_distance, cfg.goal_radius
        self.reward_config = cfg.reward
        self.odometry = Odometry(cfg.odom_noise)
        self.trace = cfg.trace  #: put a StepTrace in info["trace"] (switchable between steps)

        self.action_space = spaces.Discrete(self.robot.n_actions)
        low = np.zeros(N_BEAMS + 2, dtype=np.float32)
        low[N_BEAMS] = -1.0
        self.observation_space = spaces.Box(low, np.ones(N_BEAMS + 2, dtype=np.float32), dtype=np.float32)

        # One pybullet client per environment, released on close() or garbage collection.
        self._client = p.connect(p.DIRECT)
        if self._client < 0:
            raise RuntimeError("pybullet could not start a DIRECT client")
        self._finalizer = weakref.finalize(self, _disconnect, self._client)
        self.world.build(self._client, visual=self.sensor != "laser" and cfg.render_backend == "render")
        self._build_sensors(cfg)

        self._rng: dict[str, np.random.Generator] = {}
        self._rng_parent = None
        self._pose: tuple[float, float, float] | None = None
        self._done = False

    def _build_sensors(self, cfg: NavEnvConfig) -> None:
        """The laser (always: it is the reference), the camera or rig and its pipeline."""
        # The planner reads the laser's rays at k * 15 degrees: only those are cast, unless the
        # full scan is wanted in info (then the 24 beams are taken from it, the same rays).
        self.full_laser_scan = cfg.full_laser_scan
        self.laser = Laser(
            self._client, cfg.laser, n_beams=None if cfg.full_laser_scan else N_BEAMS, ray_threads=cfg.ray_threads
        )
        self._beam_step = cfg.laser.n_rays // N_BEAMS if cfg.full_laser_scan else 1
        self.range_min, self.range_max = cfg.laser.range_min, cfg.laser.range_max
        self.camera: DepthCamera | None = None
        self.rig: CameraRig360 | None = None
        self.pipeline: Pipeline | None = None
        #: every pinhole the pipeline homogenizes, in its camera order, and the physical camera
        #: of each (0; a rig: 0 front, 1 back)
        self.sub_cameras: tuple = ()
        self.sub_camera_owner: tuple[int, ...] = ()
        # The laser's band is the planner's: the layout carries it to the homogenizer and the
        # estimator (its PlannerSpec).
        band = dict(n_total=N_BEAMS, range_min=self.range_min, range_max=self.range_max)
        model = CameraModel.named(cfg.camera_model)
        cam_cfg = model.apply(cfg.camera)
        rig_cfg = dataclasses.replace(cfg.rig, front=model.apply(cfg.rig.front), back=model.apply(cfg.rig.back))
        if not cfg.too_close:
            cam_cfg = dataclasses.replace(cam_cfg, too_close=False)
            rig_cfg = dataclasses.replace(
                rig_cfg,
                front=dataclasses.replace(rig_cfg.front, too_close=False),
                back=dataclasses.replace(rig_cfg.back, too_close=False),
            )
        # A too-close camera marks its pixels -inf; the homogenizer then reads a beam of only
        # too-close pixels as -inf and the estimator as range_min (hsr.estimator).
        min_depth = cam_cfg.depth_min if self.sensor != "camera360" else rig_cfg.front.depth_min
        too_close = (rig_cfg.front if self.sensor == "camera360" else cam_cfg).too_close
        popts = dict(
            estimator=cfg.estimator,
            min_height=cfg.min_height,
            max_height=cfg.max_height,
            aperture=cfg.aperture,
            mark_unseen=cfg.mark_unseen,
            min_depth=min_depth if too_close else None,
            **(cfg.estimator_options or {}),
        )
        if self.sensor == "camera360":
            self.rig = CameraRig360(self._client, rig_cfg, cfg.render_backend, cfg.ray_threads, self.robot.dt)
            cams = self.rig.cameras
            # The rig's sub-cameras are the synchronizer's sources; those of one camera share
            # its stamp. The minimum stamp spacing lets a set be published as soon as both
            # cameras' frames are in, instead of one control step later.
            bounds = self.rig.inter_message_lower_bound()
            self.sub_cameras = sum((c.sub_cameras for c in cams), ())
            self.sub_camera_owner = tuple(i for i, c in enumerate(cams) for _ in c.sub_cameras)
            self.pipeline = Pipeline(
                make_layout(cfg.layout, 360.0, **band),
                sum((c.extrinsics for c in cams), ()),
                queue_size=cfg.rig.queue_size,
                max_interval=cfg.rig.max_interval,
                inter_message_lower_bound=[bounds[i] for i in self.sub_camera_owner],
                **popts,
            )
        elif self.sensor != "laser":
            fov = float(self.sensor[len("camera") :])
            self.camera = DepthCamera(
                self._client, dataclasses.replace(cam_cfg, fov_deg=fov), cfg.render_backend, cfg.ray_threads
            )
            self.sub_cameras = self.camera.sub_cameras
            self.sub_camera_owner = (0,) * len(self.sub_cameras)
            self.pipeline = Pipeline(make_layout(cfg.layout, fov, **band), self.camera.extrinsics, **popts)
        self._intrinsics = tuple(sc.intrinsics for sc in self.sub_cameras)
        # The first sub-camera index of each physical camera (the rig's front, then back).
        self._first_sub = tuple(self.sub_camera_owner.index(i) for i in sorted(set(self.sub_camera_owner)))
        if self.pipeline is not None:
            self.slot_angles = self.pipeline.layout.slot_angles
        else:
            self.slot_angles = self.laser.angles[:: self._beam_step].copy()
            self.slot_angles[self.slot_angles > math.pi] -= 2 * math.pi

    @property
    def layout_kind(self) -> str:
        return self.config.layout

    @property
    def estimator_kind(self) -> str:
        return self.config.estimator

    @property
    def render_backend(self) -> str:
        return self.config.render_backend

    # ------------------------------------------------------------------ Gymnasium API

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Start an episode at the world's start pose with a goal drawn at random.

        ``options``: ``{"goal_index": i}`` picks the first goal; ``{"start_pose": (x, y, yaw)}``
        starts elsewhere (inside the arena and collision-free, else a ValueError)."""
        if not self._finalizer.alive:
            raise RuntimeError("the environment is closed")
        if seed is not None:  # gymnasium's own check raises its own error class
            seed = _as_int(seed, "seed", 0)
        if seed is None and self._init_seed is not None and self._np_random is None:
            seed = self._init_seed
        super().reset(seed=seed)
        if seed is not None or self._rng_parent is not self.np_random:
            # Independent streams: the goal sequence of a seed is the same for every sensor,
            # and changing a sensor's noise does not change the goals.
            seeds = self.np_random.integers(0, 2**63 - 1, size=len(_STREAMS))
            self._rng = {name: np.random.default_rng(int(s)) for name, s in zip(_STREAMS, seeds)}
            self._rng_parent = self.np_random
        options = {} if options is None else options
        if not isinstance(options, dict):
            raise TypeError(f"options must be a dict or None, got {type(options).__name__}")
        unknown = set(options) - {"goal_index", "start_pose"}
        if unknown:
            raise ValueError(f"unknown reset options: {sorted(unknown)} (known: goal_index, start_pose)")
        n_goals = len(self.world.goals)
        if "start_pose" in options:
            try:
                start = tuple(float(v) for v in options["start_pose"])
            except (TypeError, ValueError):
                raise TypeError("options['start_pose'] must be a sequence of three numbers") from None
            if len(start) != 3 or not all(math.isfinite(v) for v in start):
                raise ValueError(f"options['start_pose'] must be a finite (x, y, yaw), got {options['start_pose']!r}")
            self.world.check_position(
                start[0], start[1], "options['start_pose']", self.collision_distance, "collision_distance"
            )
            start = (start[0], start[1], wrap_angle(start[2]))
        else:
            start = self.world.start
        goal_rng = self._rng["goal"]
        if "goal_index" in options:
            g = options["goal_index"]
            if isinstance(g, bool) or not isinstance(g, (Integral, np.integer)):
                raise TypeError(f"options['goal_index'] must be an int, got {type(g).__name__}")
            if not 0 <= g < n_goals:
                raise ValueError(f"options['goal_index'] must be in [0, {n_goals}), got {g}")
            goal = int(g)
        else:
            goal = int(goal_rng.integers(n_goals))

        self._pose = start
        self._steps = 0
        self._goals_reached = 0
        self._done = False
        self._set_goal(goal)
        self._pending_motion = (0.0, 0.0, 0.0)
        if self.pipeline is not None:
            self.pipeline.reset()
        if self.rig is not None:
            self.rig.reset()
        self._last_ranges = np.full(N_BEAMS, self.range_max, dtype=np.float32)
        self._last_source = np.full(N_BEAMS, PRIOR, dtype=np.uint8)
        zero = (0.0, 0.0, 0.0)
        sense = self._sense(start, start, 0.0, 0.0, zero)
        distance, heading = self._goal_geometry()
        obs = self._observation(sense["ranges"], heading, distance)
        clearance = self.world.clearance_at(start[0], start[1])
        info = self._info(sense, heading, distance, False, False, clearance, zero)
        return obs, info

    def step(self, action):
        if not self._finalizer.alive:
            raise RuntimeError("the environment is closed")
        if self._pose is None:
            raise RuntimeError("call reset() before step()")
        if self._done:
            raise RuntimeError("the episode has ended (collision or truncation); call reset()")
        if isinstance(action, np.ndarray) and action.shape == ():
            action = action.item()
        if isinstance(action, bool) or not isinstance(action, (Integral, np.integer)):
            raise TypeError(f"action must be an int, got {type(action).__name__}")
        if not 0 <= action < self.robot.n_actions:
            raise ValueError(f"action must be in [0, {self.robot.n_actions}), got {action}")
        v, w = self.robot.linear_velocity, self.robot.angular_velocities[int(action)]
        prev = self._pose
        self._pose, motion = integrate(prev, v, w, self.robot.dt)
        self._steps += 1
        odom = self.odometry.measure(motion, self._rng["odometry"])
        sense = self._sense(prev, self._pose, v, w, odom)

        x, y, _ = self._pose
        clearance = self.world.clearance_at(x, y)
        distance, heading = self._goal_geometry()
        collision = clearance < self.collision_distance
        goal_reached = (not collision) and distance < self.goal_radius
        rc = self.reward_config
        if collision:
            reward = -rc.collision_penalty
        elif goal_reached:
            reward = rc.goal_bonus
            self._goals_reached += 1
            self._set_goal(self._next_goal())
            distance, heading = self._goal_geometry()
        else:
            # ROBOTIS's 2 at the start of a goal, 1 at the goal (distance_base 2)
            progress = rc.distance_base ** (distance / self._goal_start_distance)
            reward = rc.heading_scale * rc.yaw_reward(heading, w) * progress
        terminated = bool(collision)
        truncated = (not terminated) and self._steps >= self.max_steps
        self._done = terminated or truncated
        obs = self._observation(sense["ranges"], heading, distance)
        info = self._info(sense, heading, distance, goal_reached, collision, clearance, odom)
        return obs, float(reward), terminated, truncated, info

    def close(self) -> None:
        """Disconnect the pybullet client (idempotent)."""
        self._finalizer()

    # ------------------------------------------------------------------ internals

    def _set_goal(self, index: int) -> None:
        self._goal_index = index
        gx, gy = self.world.goals[index]
        self._goal_start_distance = max(math.hypot(gx - self._pose[0], gy - self._pose[1]), 1e-6)

    def _next_goal(self) -> int:
        """A different goal, uniformly among the others."""
        k = int(self._rng["goal"].integers(len(self.world.goals) - 1))
        return k + (k >= self._goal_index)

    def _goal_geometry(self) -> tuple[float, float]:
        return goal_geometry(self._pose, self.world.goals[self._goal_index])

    def _sense(self, prev, pose, v, w, odom) -> dict:
        """All sensor readings at ``pose``, reached from ``prev`` by holding (v, w) for dt."""
        exact, laser = self.laser.scan(pose, self._rng["laser"])
        trace = StepTrace() if self.trace else None
        out = {"synced": True, "trace": trace}
        if self.full_laser_scan:
            out["laser_360"] = laser
            exact, laser = exact[:: self._beam_step], laser[:: self._beam_step].copy()
        out["laser"], out["laser_exact"] = laser, self.laser.exact_ranges(exact)
        if self.sensor == "laser":
            out["ranges"], out["source"] = laser, np.zeros(N_BEAMS, dtype=np.uint8)
        elif self.camera is not None:
            depths = self.camera.capture(pose, self._rng["camera"])
            if depths is None:
                # A dropped frame: the planner keeps the last scan, as for a rig without a
                # new pair; the motion waits for the next estimator step.
                self._pending_motion = compose_motion(self._pending_motion, odom)
                return {**out, "ranges": self._last_ranges.copy(), "source": self._last_source.copy(), "synced": False}
            if self._pending_motion != (0.0, 0.0, 0.0):  # motion during dropped frames
                odom = compose_motion(self._pending_motion, odom)
                self._pending_motion = (0.0, 0.0, 0.0)
            if trace is not None:
                trace.depths.extend(enumerate(depths))
            out["ranges"], out["source"] = self.pipeline.step_depth(
                depths, self._intrinsics, *odom, footprint=_FOOTPRINT, trace=trace
            )
            self._last_ranges, self._last_source = out["ranges"].copy(), out["source"].copy()
        else:
            out.update(self._sense_rig(prev, v, w, odom, trace))
        return out

    def _sense_rig(self, prev, v, w, odom, trace) -> dict:
        t_now = self._steps * self.robot.dt
        t_prev = t_now - self.robot.dt if self._steps else t_now

        def pose_at(t: float):
            # Before the episode (t <= 0) the robot stood at its start pose.
            if t <= t_prev:
                return prev
            return integrate(prev, v, w, t - t_prev)[0]

        sets = []
        frames = self.rig.poll(t_now, pose_at, self._rng["camera"], self._rng["stamp"])
        for cam_index, stamp, _, depths in frames:
            first = self._first_sub[cam_index]
            for j, depth in enumerate(depths, first):
                if trace is not None:
                    trace.depths.append((j, depth))
                sets.extend(self.pipeline.push_depth(j, stamp, depth, trace=trace))
        self._pending_motion = compose_motion(self._pending_motion, odom)
        if not sets:
            # No new synchronized pair: the planner keeps the last scan (what a ROS node
            # holding the latest message does); the motion is kept for the next estimator step.
            return {"ranges": self._last_ranges.copy(), "source": self._last_source.copy(), "synced": False}
        _, depths = sets[-1]
        ranges, source = self.pipeline.step_depth(
            depths, self._intrinsics, *self._pending_motion, footprint=_FOOTPRINT, trace=trace
        )
        self._pending_motion = (0.0, 0.0, 0.0)
        self._last_ranges, self._last_source = ranges, source
        return {"ranges": ranges.copy(), "source": source.copy(), "synced": True}

    def _observation(self, ranges, heading: float, distance: float) -> np.ndarray:
        return build_observation(ranges, heading, distance, self.range_max, self.goal_distance_scale)

    @property
    def goal_distance_scale(self) -> float:
        """The observation's goal-distance scale, metres: the arena's diagonal (the largest
        goal distance). A policy trained here reads distances in it (hsr.Planner)."""
        return self.world.diagonal

    def _info(self, sense, heading, distance, goal_reached, collision, clearance, odom) -> dict:
        info = {
            "laser_scan": sense["laser"].copy(),
            "laser_scan_exact": sense["laser_exact"].copy(),
            "ranges": np.asarray(sense["ranges"], dtype=np.float32).copy(),
            "source": np.asarray(sense["source"], dtype=np.uint8).copy(),
            "goal_reached": bool(goal_reached),
            "collision": bool(collision),
            "pose": np.array(self._pose, dtype=np.float64),
            "goal_index": int(self._goal_index),
            "goal": np.array(self.world.goals[self._goal_index], dtype=np.float64),
            "goal_distance": float(distance),
            "heading": float(heading),
            "clearance": float(clearance),
            "odometry": np.array(odom, dtype=np.float64),
            "steps": int(self._steps),
            "goals_reached": int(self._goals_reached),
            "synced": bool(sense["synced"]),
        }
        if sense["trace"] is not None:
            info["trace"] = sense["trace"]
        if "laser_360" in sense:
            info["laser_scan_360"] = sense["laser_360"].copy()
        return info

    def true_ranges(self, poses) -> np.ndarray:
        """The exact ranges the planner's slots should hold: for each true pose (x, y, yaw)
        of ``poses`` (shape (3,) or (n, 3)), the 2-D ray-cast distance at every slot angle
        (``slot_angles``, robot frame, from the robot's centre), clamped into
        [range_min, range_max], no return = range_max. Shape (24,) or (n, 24), float64.
        The reference the estimation accuracy and the recordings' per-slot error use."""
        q = np.asarray(poses, dtype=np.float64)
        if q.shape[-1:] != (3,) or q.ndim not in (1, 2):
            raise ValueError(f"poses must have shape (3,) or (n, 3), got {q.shape}")
        one = q.ndim == 1
        q = q.reshape(-1, 3)
        # One vectorized call: World.ray_distances broadcasts an (n, 1, 1) origin against
        # (n, k) angles (tested against one call a row).
        angles = q[:, 2:3] + np.asarray(self.slot_angles)[None, :]
        out = self.world.ray_distances(q[:, 0, None, None], q[:, 1, None, None], angles, self.range_max)
        out = np.clip(np.where(np.isfinite(out), out, self.range_max), self.range_min, self.range_max)
        return out[0] if one else out

    @property
    def client(self) -> int:
        """The pybullet physics client id of this environment."""
        return self._client

    @property
    def pose(self) -> tuple[float, float, float] | None:
        """The robot's true world pose (x, y, yaw), None before the first reset."""
        return self._pose


def make_vec(
    num_envs: int, vectorization_mode: str = "sync", vector_kwargs: dict | None = None, **env_kwargs
) -> gym.vector.VectorEnv:
    """``num_envs`` NavEnvs in a ``gymnasium.vector.SyncVectorEnv`` (``"sync"``) or
    ``AsyncVectorEnv`` (``"async"``, one process each). ``env_kwargs`` go to every NavEnv; a
    ``seed`` becomes ``seed + i`` for env i (``reset(seed=s)`` on the vector env seeds env i
    with ``s + i`` too). ``vector_kwargs`` go to the vector env's constructor."""
    if isinstance(num_envs, bool) or not isinstance(num_envs, (Integral, np.integer)):
        raise TypeError(f"num_envs must be an int, got {type(num_envs).__name__}")
    if num_envs < 1:
        raise ValueError(f"num_envs must be >= 1, got {num_envs}")
    mode = _check_choice(vectorization_mode, "vectorization_mode", ("sync", "async"))
    seed = env_kwargs.pop("seed", None)
    fns = [partial(NavEnv, **env_kwargs, seed=None if seed is None else seed + i) for i in range(num_envs)]
    cls = gym.vector.SyncVectorEnv if mode == "sync" else gym.vector.AsyncVectorEnv
    return cls(fns, **(vector_kwargs or {}))
