"""A hand-written reactive controller: a yardstick for the DDQN, and a policy-free driver.

Turn toward the goal (the action whose turn over one 0.2 s step best matches twice the
heading error); if the front sector (-45..45 degrees) reads under 0.45 m, turn hard to the
side with more room. It reads only a planner observation (24 ranges / range_max with slot 0
straight ahead, heading / pi, distance / diagonal). ``hsr reproduce`` drives the estimation
accuracy runs with it on the true laser scan, so every layout and estimator sees the same
trajectories.
"""

from __future__ import annotations

import numpy as np

from hsr.layout import DEFAULT_PLANNER
from hsr.sim.robot import ACTIONS

W = np.asarray(ACTIONS)  #: the five actions' angular velocities, rad/s


def reactive_action(obs: np.ndarray, range_max: float = DEFAULT_PLANNER.range_max, dt: float = 0.2) -> int:
    """The controller's action for one observation (see the module docstring)."""
    r = np.asarray(obs[:24], dtype=np.float64) * range_max
    heading = float(obs[24]) * np.pi
    front = np.r_[r[21:], r[:4]]
    if front.min() < 0.45:
        return 0 if r[1:6].min() > r[19:24].min() else 4
    return int(np.argmin(np.abs(W * dt * 2 - heading)))
