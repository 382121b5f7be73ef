"""hsr.sim: the paper's simulation in pybullet (headless) with a Gymnasium environment.

- :mod:`hsr.sim.world`: the arena as data (:class:`World`, :class:`Cylinder`, :class:`Box`),
  exact 2-D clearance and ray casting in numpy, building into a pybullet client.
- :mod:`hsr.sim.robot`: TurtleBot3-burger-like unicycle, exact arcs, odometry with noise.
- :mod:`hsr.sim.sensors`: LDS-01-like :class:`Laser`, :class:`DepthCamera` (raycast or
  render backend), :class:`CameraRig360`.
- :mod:`hsr.sim.env`: :class:`NavEnv`, registered with Gymnasium as ``"hsr/Nav-v0"``;
  :func:`make_vec` for vectorized environments.

``import hsr`` registers ``"hsr/Nav-v0"`` (an entry-point string: pybullet is loaded only when
an environment is made). See docs/sim.md.
"""

from hsr.names import ENV_ID
from hsr.sim.env import N_BEAMS, SENSORS, NavEnv, NavEnvConfig, RewardConfig, make_vec
from hsr.sim.robot import ACTIONS, Odometry, OdometryNoise, RobotConfig
from hsr.sim.sensors import (
    CameraRig360,
    DepthCamera,
    DepthCameraConfig,
    FrameTiming,
    Laser,
    LaserConfig,
    Rig360Config,
    SubCamera,
)
from hsr.sim.world import Box, Cylinder, World

__all__ = [
    "ENV_ID",
    "NavEnv",
    "NavEnvConfig",
    "RewardConfig",
    "SENSORS",
    "N_BEAMS",
    "make_vec",
    "World",
    "Cylinder",
    "Box",
    "RobotConfig",
    "Odometry",
    "OdometryNoise",
    "ACTIONS",
    "Laser",
    "LaserConfig",
    "DepthCamera",
    "DepthCameraConfig",
    "SubCamera",
    "FrameTiming",
    "Rig360Config",
    "CameraRig360",
]
