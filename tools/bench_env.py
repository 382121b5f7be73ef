"""Steps per second of hsr.sim.NavEnv for every sensor, random actions, one run.

    python tools/bench_env.py                    # 3000 steps per sensor, both camera backends
    python tools/bench_env.py --steps 5000 --backends raycast
    python tools/bench_env.py --profile camera360   # cProfile of one sensor, top functions

Each row: a fresh NavEnv (stage world, default configs, seed 0), one warm-up episode step,
then ``--steps`` steps with uniformly random actions (seeded), resetting whenever an
episode ends (resets are included in the time: they are part of training). The ratio is
against the laser's steps/s in the same run. Targets (issue 4, on the project's 2-core VM,
default backend "raycast"): laser >= 1500, camera90 >= 300, camera360 >= 150 steps/s.
Run it after ``make install`` (``make bench-env`` does both): it benchmarks the installed hsr.
"""

from __future__ import annotations

import argparse
import cProfile
import io
import os
import platform
import pstats
import sys
import time

import numpy as np

TARGETS = {"laser": 1500.0, "camera90": 300.0, "camera360": 150.0}


def _import_sim():
    import hsr.sim

    return hsr.sim


def bench(sim, sensor: str, backend: str, steps: int, seed: int = 0) -> tuple[float, int]:
    """(steps/s, episodes started) over ``steps`` random steps."""
    env = sim.NavEnv(sensor, render_backend=backend, seed=seed)
    rng = np.random.default_rng(seed)
    actions = rng.integers(env.action_space.n, size=steps)
    env.reset()
    env.step(0)  # warm-up: first-call costs (caches, allocator) out of the timing
    env.reset()
    episodes = 1
    t0 = time.perf_counter()
    for a in actions:
        _, _, terminated, truncated, _ = env.step(int(a))
        if terminated or truncated:
            env.reset()
            episodes += 1
    elapsed = time.perf_counter() - t0
    env.close()
    return steps / elapsed, episodes


def profile(sim, sensor: str, backend: str, steps: int) -> None:
    env = sim.NavEnv(sensor, render_backend=backend, seed=0)
    rng = np.random.default_rng(0)
    env.reset()

    def run() -> None:
        for a in rng.integers(env.action_space.n, size=steps):
            _, _, te, tr, _ = env.step(int(a))
            if te or tr:
                env.reset()

    prof = cProfile.Profile()
    prof.runcall(run)
    out = io.StringIO()
    pstats.Stats(prof, stream=out).sort_stats("tottime").print_stats(20)
    print(out.getvalue())
    env.close()


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--steps", type=int, default=3000, help="steps per sensor (default 3000)")
    ap.add_argument("--backends", default="raycast,render",
                    help="camera backends to run, comma-separated (default raycast,render)")
    ap.add_argument("--sensors", default=None, help="comma-separated subset of the sensors")
    ap.add_argument("--profile", metavar="SENSOR", help="cProfile one sensor instead")
    args = ap.parse_args()
    if args.steps < 1:
        ap.error("--steps must be >= 1")
    sim = _import_sim()
    backends = [b.strip() for b in args.backends.split(",") if b.strip()]
    for b in backends:
        if b not in ("raycast", "render"):
            ap.error(f"unknown backend {b!r}")
    if args.profile:
        if args.profile not in sim.SENSORS:
            ap.error(f"--profile must be one of {sim.SENSORS}")
        profile(sim, args.profile, backends[0], args.steps)
        return 0
    sensors = sim.SENSORS if args.sensors is None else tuple(s.strip() for s in args.sensors.split(","))
    for s in sensors:
        if s not in sim.SENSORS:
            ap.error(f"unknown sensor {s!r}")

    import pybullet

    print(f"hsr.sim.NavEnv, stage world, {args.steps} random steps per row; "
          f"{os.cpu_count()} CPUs, {platform.processor() or platform.machine()}, "
          f"Python {platform.python_version()}, numpy {np.__version__}, "
          f"pybullet API {pybullet.getAPIVersion()}")
    columns = [f"{'sensor':<10}", f"{'backend':<8}", f"{'steps/s':>8}", f"{'us/step':>8}",
               f"{'x laser':>7}", f"{'episodes':>8}", f"{'target':>7}"]
    header = "| " + " | ".join(columns) + " |"
    print(header)
    print("|" + "|".join("-" * (len(c)) for c in header.split("|")[1:-1]) + "|")
    laser_rate = None
    failed = []
    for backend in backends:
        for sensor in sensors:
            if sensor == "laser" and backend != backends[0]:
                continue  # the laser has no camera backend
            rate, episodes = bench(sim, sensor, backend, args.steps)
            if sensor == "laser":
                laser_rate = rate
            ratio = f"{rate / laser_rate:7.3f}" if laser_rate else f"{'-':>7}"
            target = TARGETS.get(sensor) if backend == "raycast" else None
            mark = f"{target:>7.0f}" if target else f"{'-':>7}"
            if target and rate < target:
                failed.append(sensor)
            b = "-" if sensor == "laser" else backend
            cells = [f"{sensor:<10}", f"{b:<8}", f"{rate:8.0f}", f"{1e6 / rate:8.1f}", ratio,
                     f"{episodes:8d}", mark]
            print("| " + " | ".join(cells) + " |", flush=True)
    if failed:
        print(f"below target: {', '.join(failed)}")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
