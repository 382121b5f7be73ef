"""A hand-written reactive controller under the paper's protocol: a yardstick for the DDQN.

    python tools/heuristic_baseline.py [--sensor laser] [--preset recommended] [--repeats 5] [--minutes 5]

The controller is hsr.rl.heuristic.reactive_action: turn toward the goal, turn hard away
from anything closer than 0.45 m in front. It uses only the policy's observation. Prints
one line: goals, collisions and the success rate goals / (goals + collisions) over all
repeats; writes nothing.
``--preset``: the cameras' setup (hsr.names.SETUPS, as ``hsr eval --preset``; the laser
ignores it).
"""

from __future__ import annotations

import argparse

from hsr.names import DEFAULT_SETUP, SETUPS


def parse_args(argv=None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sensor", default="laser")
    ap.add_argument("--preset", choices=SETUPS, default=DEFAULT_SETUP, help="the cameras' setup (hsr.names.SETUPS)")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--minutes", type=float, default=5.0)
    return ap.parse_args(argv)


def run(sensor: str, preset: str, repeats: int, minutes: float) -> tuple[int, int]:
    """(goals, collisions) of the controller over ``repeats`` repeats of ``minutes`` simulated
    minutes each (repeat r from reset seed r)."""
    from hsr.rl.heuristic import reactive_action as act
    from hsr.sim import NavEnv

    env = NavEnv(sensor=sensor, **SETUPS[preset]._asdict())
    steps = int(round(minutes * 60 / 0.2))
    goals = collisions = 0
    for rep in range(repeats):
        obs, info = env.reset(seed=rep)
        for _ in range(steps):
            obs, _, terminated, truncated, info = env.step(act(obs))
            goals += info["goal_reached"]
            collisions += info["collision"]
            if terminated or truncated:
                obs, info = env.reset()
    return goals, collisions


def main(argv=None) -> int:
    args = parse_args(argv)
    goals, collisions = run(args.sensor, args.preset, args.repeats, args.minutes)
    n = goals + collisions
    print(f"{args.sensor} ({args.preset}): goals {goals}, collisions {collisions}, success {goals / n if n else 0:.1%}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
