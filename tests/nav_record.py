"""Observations recorded from a short NavEnv run of a shipped policy, with the environment's
own greedy action for each: the reference hsr.Planner and the exported files are tested on.

One recording per (policy, sensor, steps, seed), made once per test session. The run follows
the policy's greedy action, or with probability ``epsilon`` a random one, so it also visits the
states near walls that a greedy run avoids; episodes restart on a collision or truncation.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import numpy as np


class Recording(NamedTuple):
    obs: np.ndarray  #: (n, 26) float32, what the environment gave the policy
    ranges: np.ndarray  #: (n, 24) float32, info["ranges"] of that step
    heading: np.ndarray  #: (n,) radians, info["heading"]
    distance: np.ndarray  #: (n,) metres, info["goal_distance"]
    pose: np.ndarray  #: (n, 3) the true pose (x, y, yaw)
    goal: np.ndarray  #: (n, 2) the goal (x, y), world frame
    greedy: np.ndarray  #: (n,) the evaluation's greedy action (DDQNAgent.act, epsilon 0)
    q: np.ndarray  #: (n, 5) float32, DDQNAgent.q_values of each observation, one at a time
    diagonal: float  #: the arena's diagonal, metres


@functools.cache
def record(policy: str, sensor: str, steps: int, seed: int = 0, epsilon: float = 0.3) -> Recording:
    from hsr.rl.policy import load_policy
    from hsr.sim import NavEnv

    env = NavEnv(sensor)
    agent, _ = load_policy(policy, env.observation_space.shape[0], env.action_space.n, env.observation_layout)
    rng = np.random.default_rng(seed)
    rows = {k: [] for k in Recording._fields if k != "diagonal"}
    obs, info = env.reset(seed=seed)
    try:
        for _ in range(steps):
            greedy = agent.act(obs, 0.0, None)
            for key, value in (
                ("obs", obs),
                ("ranges", info["ranges"]),
                ("heading", info["heading"]),
                ("distance", info["goal_distance"]),
                ("pose", info["pose"]),
                ("goal", info["goal"]),
                ("greedy", greedy),
                ("q", agent.q_values(obs)),
            ):
                rows[key].append(value)
            action = greedy if rng.random() >= epsilon else int(rng.integers(env.action_space.n))
            obs, _, terminated, truncated, info = env.step(action)
            if terminated or truncated:
                obs, info = env.reset()
        diagonal = env.world.diagonal
    finally:
        env.close()
    arrays = {k: np.array(v) for k, v in rows.items()}
    for a in arrays.values():
        a.flags.writeable = False  # shared by the tests of a session
    return Recording(**arrays, diagonal=diagonal)
