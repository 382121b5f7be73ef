"""A hand-written reactive controller under the paper's protocol: a yardstick for the DDQN.

    python tools/heuristic_baseline.py [--sensor laser] [--repeats 5] [--minutes 5]

Turn toward the goal (the action whose turn over one 0.2 s step best matches twice the
heading error); if the front sector (-45..45 degrees) reads under 0.45 m, turn hard to the
side with more room. It uses only the policy's observation. Prints goals, collisions and the
success rate goals / (goals + collisions) over all repeats.
"""

from __future__ import annotations

import argparse

import numpy as np

from hsr.sim import NavEnv

W = np.array([1.5, 0.75, 0.0, -0.75, -1.5])  # the five actions' angular velocities, rad/s


def act(obs: np.ndarray) -> int:
    r = obs[:24] * 3.5
    heading = obs[24] * np.pi
    front = np.r_[r[21:], r[:4]]
    if front.min() < 0.45:
        return 0 if r[1:6].min() > r[19:24].min() else 4
    return int(np.argmin(np.abs(W * 0.2 * 2 - heading)))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sensor", default="laser")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--minutes", type=float, default=5.0)
    args = ap.parse_args(argv)
    env = NavEnv(sensor=args.sensor)
    steps = int(round(args.minutes * 60 / 0.2))
    goals = collisions = 0
    for rep in range(args.repeats):
        obs, info = env.reset(seed=rep)
        for _ in range(steps):
            obs, _, terminated, truncated, info = env.step(act(obs))
            goals += info["goal_reached"]
            collisions += info["collision"]
            if terminated or truncated:
                obs, info = env.reset()
    n = goals + collisions
    print(f"{args.sensor}: goals {goals}, collisions {collisions}, success {goals / n if n else 0:.1%}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
