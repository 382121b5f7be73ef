"""Steps per second of hsr.sim.NavEnv for every sensor, random actions, one run.

    python tools/bench_env.py                    # 3000 steps per sensor, both camera backends
    python tools/bench_env.py --steps 5000 --backends raycast
    python tools/bench_env.py --profile camera360   # cProfile of one sensor, top functions
    python tools/bench_env.py --record           # steps/s with and without a full Rerun recording
    python tools/bench_env.py --record --record-every 10 --sensors laser,camera90
    python tools/bench_env.py --depth-path       # the cameras' sensing: cloud path vs depth path

Each row: a fresh NavEnv (stage world, default configs, seed 0), one warm-up episode step,
then ``--steps`` steps with uniformly random actions (seeded), resetting whenever an
episode ends (resets are included in the time: they are part of training). The ratio is
against the laser's steps/s in the same run. Targets (on the project's 2-core VM,
default backend "raycast"): laser >= 1500, camera90 >= 300, camera360 >= 150 steps/s.
Run it after ``make install`` (``make bench-env`` does both): it benchmarks the installed hsr.

``--record``: for each sensor, the same run without recording and with every stage recorded
(``hsr.viz.Recorder``, all entity families, every step, into a temporary .rrd), alternated
``--repeats`` times, medians reported. The recorded time includes ``Recorder.close()`` (the
last batch and the file's footer). ``wall`` is the slowdown in steps/s; ``cpu`` counts the
process's CPU time, Rerun's encoder and file-writer threads included (on a machine with
idle cores those run beside the loop). Target: <= 25 % slowdown at full logging.

``--depth-path``: for each camera sensor, the pipeline's work per control step on the same
depth images (captured once along a random drive), both ways in one process, alternated
``--repeats`` times, best runs compared: the cloud path (``hsr.depth_to_points`` per image,
then ``Pipeline.step``) and the depth path the simulator takes (``Pipeline.step_depth``: the
C++ ``from_depth``, no cloud built).

Prints one markdown table (the exit status is 1 when a row misses its target); writes nothing.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))  # tools/_bench.py, under runpy too
import _bench  # noqa: E402

TARGETS = {"laser": 1500.0, "camera90": 300.0, "camera360": 150.0}


def _import_sim():
    import hsr.sim

    return hsr.sim


def bench(sim, sensor: str, backend: str, steps: int, seed: int = 0) -> tuple[float, int]:
    """(steps/s, episodes started) over ``steps`` random steps."""
    rate, _, episodes, _ = _run(sim, sensor, backend, steps, seed)
    return rate, episodes


def _run(
    sim, sensor: str, backend: str, steps: int, seed: int = 0, record: dict | None = None, rrd: str | None = None
) -> tuple[float, float, int, float]:
    """(steps/s wall, steps/s of process CPU, episodes, main-thread CPU s) over ``steps``
    random steps; with ``record`` (Recorder keyword arguments) they are recorded into ``rrd``."""
    env = sim.NavEnv(sensor, render_backend=backend, seed=seed)
    recorder = None
    if record is not None:
        from hsr.viz import Recorder

        recorder = Recorder(rrd, **record)
        env = recorder.wrap(env)
    rng = np.random.default_rng(seed)
    actions = rng.integers(env.action_space.n, size=steps)
    env.reset()
    env.step(0)  # warm-up: first-call costs (caches, allocator) out of the timing
    env.reset()
    t0 = time.perf_counter()
    c0 = time.process_time()
    m0 = time.thread_time()
    episodes = 1 + _bench.drive(env, actions)
    if recorder is not None:
        recorder.close()
    elapsed = time.perf_counter() - t0
    cpu = time.process_time() - c0
    main = time.thread_time() - m0
    env.close()
    return steps / elapsed, steps / cpu, episodes, main


def _print_header(columns: list[str]) -> None:
    """A markdown table's header and rule, the columns as wide as their (padded) names."""
    header = "| " + " | ".join(columns) + " |"
    print(header)
    print("|" + "|".join("-" * len(c) for c in header.split("|")[1:-1]) + "|")


def _print_row(cells: list[str]) -> None:
    print("| " + " | ".join(cells) + " |", flush=True)


def _record_row(sim, sensor: str, backend: str, steps: int, repeats: int, every: int, rrd: str) -> tuple[list, float]:
    """One sensor's --record row (its cells) and its slowdown, from alternated runs without and
    with recording; on a shared machine other processes only ever slow a run down, so each
    configuration's best run (the highest steps/s) is compared, the medians beside them."""
    import statistics

    off, on = [], []
    size = 0
    for _ in range(repeats):
        off.append(_run(sim, sensor, backend, steps))
        on.append(_run(sim, sensor, backend, steps, record={"every": every}, rrd=rrd))
        size = os.path.getsize(rrd)
    a = max(r[0] for r in off)
    b = max(r[0] for r in on)
    med = 1.0 - statistics.median(r[0] for r in on) / statistics.median(r[0] for r in off)
    # CPU per step: the main thread (the loop) and the rest of the process (Rerun's
    # encoder and file writer), recorded minus unrecorded, best runs.
    main_off = min(r[3] for r in off) / steps
    main_on = min(r[3] for r in on) / steps
    proc_off = min(1.0 / r[1] for r in off)
    proc_on = min(1.0 / r[1] for r in on)
    slow = 1.0 - b / a
    cells = [
        f"{sensor:<10}",
        f"{a:9.0f}",
        f"{b:9.0f}",
        f"{slow:8.1%}",
        f"{med:7.1%}",
        f"{1e6 / b - 1e6 / a:8.1f}",
        f"{1e6 * (main_on - main_off):6.1f}",
        f"{1e6 * ((proc_on - main_on) - (proc_off - main_off)):7.1f}",
        f"{size / 1e6 / steps * 1000:8.2f}",
        f"{'25%':>6}",
    ]
    return cells, slow


def bench_record(sim, sensors, backend: str, steps: int, repeats: int, every: int) -> int:
    """The --record table: steps/s without and with recording, alternated runs; exit status 1
    when a sensor slows down by more than the 25 % target."""
    import tempfile

    print(
        f"Rerun recording cost: {steps} random steps per run, {repeats} alternated runs each; "
        f"recorder: all stages, every={every}; backend {backend}"
    )
    _print_header(
        [
            f"{'sensor':<10}",
            f"{'off st/s':>9}",
            f"{'rec st/s':>9}",
            f"{'slowdown':>8}",
            f"{'median':>7}",
            f"{'+us/step':>8}",
            f"{'main':>6}",
            f"{'threads':>7}",
            f"{'MB/1k st':>8}",
            f"{'target':>6}",
        ]
    )
    worst = 0.0
    with tempfile.TemporaryDirectory() as tmp:
        for sensor in sensors:
            cells, slow = _record_row(sim, sensor, backend, steps, repeats, every, os.path.join(tmp, f"{sensor}.rrd"))
            worst = max(worst, slow)
            _print_row(cells)
    print(
        "slowdown: best recorded run against best unrecorded run (median: medians); +us/step: "
        "added wall time per step; main / threads: added CPU us per step in the loop's thread "
        "and in Rerun's threads; MB/1k st: file size per 1000 steps"
    )
    return 0 if worst <= 0.25 else 1


def _depth_frames(env, steps: int) -> list[tuple]:
    """The depth images of every camera at each of ``steps`` random steps (seed 0)."""
    cams = [env.camera] if env.camera is not None else list(env.rig.cameras)
    rng = np.random.default_rng(0)
    env.reset()
    frames = []
    for a in rng.integers(env.action_space.n, size=steps):
        *_, te, tr, _ = env.step(int(a))
        frames.append(tuple(d for c in cams for d in c.capture(env.pose, rng)))
        if te or tr:
            env.reset()
    return frames


def bench_depth_path(sim, sensors, backend: str, steps: int, repeats: int) -> int:
    """The --depth-path table: us per sensing step, cloud path against depth path."""
    from hsr import depth_to_points

    print(
        f"Cameras' sensing per control step, {steps} depth image sets per run, best of "
        f"{repeats} alternated runs; backend {backend}"
    )
    _print_header([f"{'sensor':<10}", f"{'cloud us':>9}", f"{'depth us':>9}", f"{'speed-up':>8}"])
    for sensor in sensors:
        if sensor == "laser":
            continue
        env = sim.NavEnv(sensor, render_backend=backend, seed=0)
        frames = _depth_frames(env, steps)
        k = [sc.intrinsics for sc in env.sub_cameras]
        pipe = env.pipeline

        def clouds() -> None:
            for depths in frames:
                pipe.step([depth_to_points(d, *ki) for d, ki in zip(depths, k)], 0.0, 0.0, 0.0)

        def depth() -> None:
            for depths in frames:
                pipe.step_depth(depths, k, 0.0, 0.0, 0.0, footprint=False)

        times = _bench.alternated({"cloud": clouds, "depth": depth}, repeats, setup=lambda _: pipe.reset())
        env.close()
        a, b = min(times["cloud"]) / steps * 1e6, min(times["depth"]) / steps * 1e6
        _print_row([f"{sensor:<10}", f"{a:9.1f}", f"{b:9.1f}", f"{a / b:7.2f}x"])
    return 0


def profile(sim, sensor: str, backend: str, steps: int) -> None:
    """cProfile of ``steps`` random steps of one sensor: the 20 functions with the most time."""
    env = sim.NavEnv(sensor, render_backend=backend, seed=0)
    rng = np.random.default_rng(0)
    env.reset()
    print(_bench.profile_text(lambda: _bench.drive(env, rng.integers(env.action_space.n, size=steps)), 20))
    env.close()


def bench_sensors(sim, sensors, backends, steps: int) -> int:
    """The default table: steps/s of every sensor on every backend; exit status 1 when one is
    below its target."""
    import pybullet

    print(
        f"hsr.sim.NavEnv, stage world, {steps} random steps per row; "
        f"{os.cpu_count()} CPUs, {platform.processor() or platform.machine()}, "
        f"Python {platform.python_version()}, numpy {np.__version__}, "
        f"pybullet API {pybullet.getAPIVersion()}"
    )
    _print_header(
        [
            f"{'sensor':<10}",
            f"{'backend':<8}",
            f"{'steps/s':>8}",
            f"{'us/step':>8}",
            f"{'x laser':>7}",
            f"{'episodes':>8}",
            f"{'target':>7}",
        ]
    )
    laser_rate = None
    failed = []
    for backend in backends:
        for sensor in sensors:
            if sensor == "laser" and backend != backends[0]:
                continue  # the laser has no camera backend
            rate, episodes = bench(sim, sensor, backend, steps)
            if sensor == "laser":
                laser_rate = rate
            ratio = f"{rate / laser_rate:7.3f}" if laser_rate else f"{'-':>7}"
            target = TARGETS.get(sensor) if backend == "raycast" else None
            mark = f"{target:>7.0f}" if target else f"{'-':>7}"
            if target and rate < target:
                failed.append(sensor)
            b = "-" if sensor == "laser" else backend
            _print_row(
                [f"{sensor:<10}", f"{b:<8}", f"{rate:8.0f}", f"{1e6 / rate:8.1f}", ratio, f"{episodes:8d}", mark]
            )
    if failed:
        print(f"below target: {', '.join(failed)}")
    return 1 if failed else 0


def parse_args(argv=None) -> argparse.Namespace:
    """The command line, checked; ``backends`` and ``sensors`` become tuples."""
    from hsr.names import SENSORS

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--steps", type=int, default=3000, help="steps per sensor (default 3000)")
    ap.add_argument(
        "--backends", default="raycast,render", help="camera backends to run, comma-separated (default raycast,render)"
    )
    ap.add_argument("--sensors", default=None, help="comma-separated subset of the sensors")
    ap.add_argument("--profile", metavar="SENSOR", help="cProfile one sensor instead")
    ap.add_argument(
        "--record", action="store_true", help="steps/s with and without a full Rerun recording (hsr.viz) instead"
    )
    ap.add_argument(
        "--record-every",
        type=int,
        default=1,
        metavar="K",
        help="with --record: record one step in K (default 1: every step)",
    )
    ap.add_argument(
        "--depth-path", action="store_true", help="the cameras' sensing: cloud path against depth path, instead"
    )
    ap.add_argument("--repeats", type=int, default=3, help="with --record / --depth-path: alternated runs (default 3)")
    args = ap.parse_args(argv)
    if args.steps < 1:
        ap.error("--steps must be >= 1")
    args.backends = tuple(b.strip() for b in args.backends.split(",") if b.strip())
    for b in args.backends:
        if b not in ("raycast", "render"):
            ap.error(f"unknown backend {b!r}")
    if args.profile:
        if args.profile not in SENSORS:
            ap.error(f"--profile must be one of {SENSORS}")
        return args
    args.sensors = SENSORS if args.sensors is None else tuple(s.strip() for s in args.sensors.split(","))
    for s in args.sensors:
        if s not in SENSORS:
            ap.error(f"unknown sensor {s!r}")
    if args.depth_path and args.repeats < 1:
        ap.error("--repeats must be >= 1")
    if args.record and not args.depth_path and (args.repeats < 1 or args.record_every < 1):
        ap.error("--repeats and --record-every must be >= 1")
    return args


def main(argv=None) -> int:
    args = parse_args(argv)
    sim = _import_sim()
    if args.profile:
        profile(sim, args.profile, args.backends[0], args.steps)
        return 0
    if args.depth_path:
        return bench_depth_path(sim, args.sensors, args.backends[0], args.steps, args.repeats)
    if args.record:
        return bench_record(sim, args.sensors, args.backends[0], args.steps, args.repeats, args.record_every)
    return bench_sensors(sim, args.sensors, args.backends, args.steps)


if __name__ == "__main__":
    sys.exit(main())
