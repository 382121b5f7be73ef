"""Camera step and capture time per camera model, camera90, raycast backend, in one process.

    nice python tools/bench_camera_model.py [--steps 150] [--rounds 2]
    nice python tools/bench_camera_model.py --profile realsense-per-pixel   # where the time goes

Per camera and round: a fresh NavEnv("camera90", ...), ``--steps`` random steps (seeded;
resets included), then 50 captures at the final pose. Prints ms per step, ms per capture,
pixels, and the ratio to the ideal camera's step time in the same round. The cameras:
``ideal`` (the training camera), ``realsense-per-pixel`` (CameraModel.realsense() with one ray
per pixel, ``column_rays=False``: the realsense camera before column rays) and ``realsense``
(two rays a column, the default).
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import numpy as np


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=150)
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--profile", metavar="CAMERA", default=None, help="cProfile --steps steps of one camera instead")
    a = ap.parse_args()
    from hsr.sim import NavEnv
    from hsr.sim.sensors import CameraModel, DepthCameraConfig

    per_pixel = dataclasses.replace(CameraModel.realsense().apply(DepthCameraConfig()), column_rays=False)
    cameras = {
        "ideal": dict(camera_model="ideal"),
        "realsense-per-pixel": dict(camera_model="ideal", camera=per_pixel),  # "ideal" applies nothing
        "realsense": dict(camera_model="realsense"),
    }
    if a.profile is not None:
        if a.profile not in cameras:
            ap.error(f"--profile must be one of {', '.join(cameras)}, got {a.profile!r}")
        import cProfile
        import pstats

        env = NavEnv("camera90", max_steps=500, **cameras[a.profile])
        env.reset(seed=0)
        rng = np.random.default_rng(0)

        def run():
            for _ in range(a.steps):
                _, _, term, trunc, _ = env.step(int(rng.integers(env.action_space.n)))
                if term or trunc:
                    env.reset()

        prof = cProfile.Profile()
        prof.runcall(run)
        env.close()
        pstats.Stats(prof).sort_stats("tottime").print_stats(8)
        return
    for rnd in range(a.rounds):
        base = None
        for name, kwargs in cameras.items():
            env = NavEnv("camera90", max_steps=500, **kwargs)
            try:
                env.reset(seed=0)
                rng = np.random.default_rng(0)
                t = time.perf_counter()
                for _ in range(a.steps):
                    _, _, term, trunc, _ = env.step(int(rng.integers(env.action_space.n)))
                    if term or trunc:
                        env.reset()
                step = (time.perf_counter() - t) / a.steps
                noise = np.random.default_rng(1)
                t = time.perf_counter()
                for _ in range(50):
                    env.camera.capture(env.pose, noise)
                cap = (time.perf_counter() - t) / 50
                base = base or step
                print(
                    f"round {rnd} {name:19s} step {step * 1e3:7.2f} ms  capture {cap * 1e3:7.2f} ms  "
                    f"pixels {env.camera.n_pixels:6d}  step ratio to ideal {step / base:6.1f}"
                )
            finally:
                env.close()


if __name__ == "__main__":
    main()
