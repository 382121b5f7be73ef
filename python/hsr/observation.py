"""The planner's observation, defined once: what :class:`hsr.sim.NavEnv` hands a policy and
what :class:`hsr.Planner` builds for it on a robot (docs/planner.md).

26 float32 values: the 24 ranges over ``range_max``, clipped to [0, 1] (+inf, no return, reads
1); the heading to the goal over pi, clipped to [-1, 1] (positive: the goal is to the left);
the distance to the goal over the policy's goal-distance scale, clipped to [0, 1].

Light on purpose (numpy and the C++ core): a robot's planner imports it without the simulator
or torch.
"""

from __future__ import annotations

import math

import numpy as np

from hsr import _core

__all__ = ["OBSERVATION_LAYOUT", "TRAINED_GOAL_DISTANCE_SCALE", "build_observation", "goal_geometry"]

#: The observation's name; policy files record it and refuse another one. "diagonal" is the
#: goal-distance scale (the arena's diagonal in the simulator; a policy's recorded constant).
OBSERVATION_LAYOUT = "hsr-nav-v1: 24 ranges/range_max, heading/pi, distance/diagonal"
#: Metres: the goal-distance scale of every policy whose meta does not record one, the value
#: they were trained with: the diagonal of the built-in arenas' 5 x 5 m interior
#: (``World.stage().diagonal``; tested against it).
TRAINED_GOAL_DISTANCE_SCALE = 2.0 * math.sqrt(2.0) * 2.5


def build_observation(ranges, heading, distance, range_max: float, goal_distance_scale: float) -> np.ndarray:
    """The observation of one step (``ranges`` (n,), ``heading`` and ``distance`` numbers:
    shape (n + 2,)) or of a batch (``ranges`` (N, n), ``heading`` and ``distance`` (N,):
    shape (N, n + 2)), float32. Radians and metres; no checks (callers check their inputs:
    NaN stays NaN)."""
    r = np.asarray(ranges, dtype=np.float32)
    n = r.shape[-1]
    obs = np.empty(r.shape[:-1] + (n + 2,), dtype=np.float32)
    obs[..., :n] = np.minimum(np.maximum(r / np.float32(range_max), 0.0), 1.0)
    if r.ndim == 1:  # one step (the environment's): plain floats, no array overhead
        obs[n] = min(max(heading / math.pi, -1.0), 1.0)
        obs[n + 1] = min(distance / goal_distance_scale, 1.0)
    else:
        obs[:, n] = np.minimum(np.maximum(np.asarray(heading, dtype=np.float64) / math.pi, -1.0), 1.0)
        obs[:, n + 1] = np.minimum(np.asarray(distance, dtype=np.float64) / goal_distance_scale, 1.0)
    return obs


def goal_geometry(pose, goal) -> tuple[float, float]:
    """(distance, heading) to ``goal`` (x, y) from ``pose`` (x, y, yaw), in one frame:
    metres, and radians in (-pi, pi] from the robot's heading, positive to the left. (The
    core's ``wrap_angle``: bit for bit ``hsr.sim.robot.wrap_angle``, tested, without importing
    the simulator.)"""
    x, y, yaw = pose
    gx, gy = goal
    return math.hypot(gx - x, gy - y), _core.wrap_angle(math.atan2(gy - y, gx - x) - yaw)
