"""Training throughput: environment steps per second with Double-DQN learning.

    python tools/bench_train.py                 # laser and camera90, 3000 learning steps each
    python tools/bench_train.py --sensors laser --steps 5000 --set train_every=4

For each sensor, in one process: (a) the environment alone with random actions, (b) hsr's
training loop (epsilon-greedy acting, replay, one gradient step per ``train_every`` steps)
from step ``learning_starts`` on, timed over the learning phase only. Prints steps/s and the
ratio (b)/(a): how much of the time learning takes.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import tempfile
import time

import numpy as np


def env_only(make_env, steps: int) -> float:
    env = make_env()
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    t = time.perf_counter()
    for _ in range(steps):
        _, _, term, trunc, _ = env.step(int(rng.integers(env.action_space.n)))
        if term or trunc:
            env.reset()
    dt = time.perf_counter() - t
    env.close()
    return steps / dt


def with_learning(make_env, steps: int, config) -> float:
    from hsr.rl import train

    marks = {}

    def on_step(s):
        if s["step"] == config.learning_starts:
            marks["t0"] = time.perf_counter()
        marks["t1"] = time.perf_counter()

    with tempfile.TemporaryDirectory() as out:
        train(make_env, config.learning_starts + steps, out, config, checkpoint_every=10**9,
              progress=False, on_step=on_step)
    return steps / (marks["t1"] - marks["t0"])


def main(argv=None) -> int:
    from hsr.rl import DDQNConfig
    from hsr.sim import NavEnv

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sensors", default="laser,camera90")
    ap.add_argument("--steps", type=int, default=3000, help="learning steps timed per sensor")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="DDQNConfig override")
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)
    overrides = {k: json.loads(v) for k, _, v in (s.partition("=") for s in args.set)}
    config = DDQNConfig.from_dict({**DDQNConfig().to_dict(), "learning_starts": 500, **overrides})
    print(f"{os.cpu_count()} CPUs, {platform.processor() or platform.machine()}, torch threads "
          f"{config.torch_threads}, hidden {config.hidden}, batch {config.batch_size}, "
          f"train_every {config.train_every}")
    print(f"{'sensor':<10}{'env steps/s':>14}{'train steps/s':>16}{'ratio':>8}")
    results = {}
    for sensor in args.sensors.split(","):
        make = lambda sensor=sensor: NavEnv(sensor=sensor)  # noqa: E731
        a = env_only(make, args.steps)
        b = with_learning(make, args.steps, config)
        results[sensor] = {"env_steps_per_s": a, "train_steps_per_s": b}
        print(f"{sensor:<10}{a:>14.0f}{b:>16.0f}{b / a:>8.3f}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(results, f, indent=2)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
