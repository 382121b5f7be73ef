"""Camera step and capture time per camera model, camera90, raycast backend, in one process.

    nice python tools/bench_camera_model.py [--steps 150] [--rounds 2]
    nice python tools/bench_camera_model.py --profile realsense-per-pixel   # where the time goes

Per camera and round: a fresh NavEnv("camera90", ...), ``--steps`` random steps (seeded;
resets included), then 50 captures at the final pose. Prints a line per camera and round: ms
per step, ms per capture, pixels, and the ratio to the ideal camera's step time in the same
round; writes nothing. The cameras: ``ideal`` (the training camera), ``realsense-per-pixel``
(CameraModel.realsense() with one ray per pixel, ``column_rays=False``) and ``realsense``
(two rays a column, the default). ``--profile CAMERA``: cProfile's top functions instead.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))  # tools/_bench.py, under runpy too
import _bench  # noqa: E402

#: the cameras, in print order (the first is the ratio's base)
CAMERAS = ("ideal", "realsense-per-pixel", "realsense")
#: captures timed per camera and round
CAPTURES = 50


def parse_args(argv=None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=150)
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--profile", metavar="CAMERA", default=None, help="cProfile --steps steps of one camera instead")
    a = ap.parse_args(argv)
    if a.profile is not None and a.profile not in CAMERAS:
        ap.error(f"--profile must be one of {', '.join(CAMERAS)}, got {a.profile!r}")
    return a


def camera_kwargs() -> dict:
    """{camera name: its NavEnv keyword arguments}."""
    import dataclasses

    from hsr.sim.sensors import CameraModel, DepthCameraConfig

    per_pixel = dataclasses.replace(CameraModel.realsense().apply(DepthCameraConfig()), column_rays=False)
    return {
        "ideal": dict(camera_model="ideal"),
        "realsense-per-pixel": dict(camera_model="ideal", camera=per_pixel),  # "ideal" applies nothing
        "realsense": dict(camera_model="realsense"),
    }


def _random_steps(env, steps: int) -> None:
    """``steps`` random steps (seed 0), resetting at each episode's end."""
    rng = np.random.default_rng(0)
    _bench.drive(env, (rng.integers(env.action_space.n) for _ in range(steps)))


def profile(kwargs: dict, steps: int) -> None:
    from hsr.sim import NavEnv

    env = NavEnv("camera90", max_steps=500, **kwargs)
    env.reset(seed=0)
    print(_bench.profile_text(lambda: _random_steps(env, steps), 8), end="")
    env.close()


def step_and_capture(kwargs: dict, steps: int) -> tuple[float, float, int]:
    """(seconds per step, seconds per capture, pixels) of one camera."""
    from hsr.sim import NavEnv

    env = NavEnv("camera90", max_steps=500, **kwargs)
    try:
        env.reset(seed=0)
        t = time.perf_counter()
        _random_steps(env, steps)
        step = (time.perf_counter() - t) / steps
        noise = np.random.default_rng(1)
        t = time.perf_counter()
        for _ in range(CAPTURES):
            env.camera.capture(env.pose, noise)
        return step, (time.perf_counter() - t) / CAPTURES, env.camera.n_pixels
    finally:
        env.close()


def main(argv=None) -> None:
    a = parse_args(argv)
    cameras = camera_kwargs()
    if a.profile is not None:
        profile(cameras[a.profile], a.steps)
        return
    for rnd in range(a.rounds):
        base = None
        for name, kwargs in cameras.items():
            step, cap, pixels = step_and_capture(kwargs, a.steps)
            base = base or step
            print(
                f"round {rnd} {name:19s} step {step * 1e3:7.2f} ms  capture {cap * 1e3:7.2f} ms  "
                f"pixels {pixels:6d}  step ratio to ideal {step / base:6.1f}"
            )


if __name__ == "__main__":
    main()
