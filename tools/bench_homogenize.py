#!/usr/bin/env python3
"""Benchmark hsr.homogenize against the classic per-point loop, numpy and a plain copy.

Two clouds of 640x480 (default) points from a depth camera (90 degree horizontal FOV) in its
optical frame, mounted at (0.05, 0, 0.2) in the robot frame looking along +x, height filter
[0.02, 0.5] m, spec = ScanSpec.from_fov(90) with range_max 3.5:
  room    a structured room (back wall, side walls, floor, boxes; ~5% invalid pixels)
  random  independent uniform depths in [0.2, 4] m per pixel (~5% invalid)

Timed, interleaved round-robin in one process (medians and minima over --repeats,
time.perf_counter), per scene and for each --threads value:
  hsr organized   Homogenizer(...)(cloud) on the (H, W, 3) cloud
  hsr flat        the same cloud as (P, 3)
  depth u16       Homogenizer.from_depth on the uint16 millimetre image, footprint=False
  depth u16 fp    the same, footprint=True (the default)
  depth f32       from_depth on the float32 metre image, footprint=False
  classic loop    pointcloud_to_laserscan's per-point loop (transform, NaN check, height
                  filter, hypot, atan2, bin, min) compiled in the same extension
                  (hsr._core._bench.classic_loop), on the (P, 3) cloud, one thread
  numpy           a vectorized numpy implementation (below) on the (P, 3) cloud
  copy cloud / copy u16 / copy f32   a copy of the input: the memory-bandwidth yardstick
Ratios: "vs classic" = classic loop time / case time; "vs copy" = case time / the time to
copy that case's input (the cloud, or the depth image). The pool's wake-up cost against
starting threads per call is printed at the end. Prints the machine, then per scene a table
(median and minimum ms, Mpts/s, the two ratios) and each case's beams that mismatch the numpy
implementation; ``--json PATH`` also writes every figure there (atomically).

Usage: python tools/bench_homogenize.py [--repeats 50] [--width 640 --height 480]
                                       [--threads 1,2] [--scenes room,random] [--json out.json]
"""

import argparse
import math
import os
import platform
import statistics
import sys
from pathlib import Path
from typing import NamedTuple

# OpenBLAS threads spin after each numpy call and would steal the core that hsr's second
# thread runs on; one BLAS thread keeps the interleaved comparison fair to both sides.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import hsr  # noqa: E402
import numpy as np  # noqa: E402
from hsr._machine import cpu_model  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))  # tools/_bench.py, under runpy too
import _bench  # noqa: E402

TWO_PI = 2.0 * math.pi
R_CAM = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
T_CAM = np.eye(4)
T_CAM[:3, :3] = R_CAM
T_CAM[:3, 3] = [0.05, 0.0, 0.2]
MIN_H, MAX_H = 0.02, 0.5


def scene(width, height, rng, invalid=0.05):
    """Depth image (metres) of a room seen by the forward camera, plus its intrinsics."""
    fx = (width / 2) / math.tan(math.radians(45.0))
    fy = fx
    cx, cy = (width - 1) / 2, (height - 1) / 2
    v, u = np.mgrid[0:height, 0:width].astype(np.float64)
    dx, dy = (u - cx) / fx, (v - cy) / fy  # ray (dx, dy, 1) in the optical frame
    d = np.full((height, width), 4.0)  # back wall 4 m ahead
    with np.errstate(divide="ignore", invalid="ignore"):
        d = np.minimum(d, np.where(dx > 1e-9, 1.2 / dx, np.inf))  # right wall at x = 1.2
        d = np.minimum(d, np.where(dx < -1e-9, -1.5 / dx, np.inf))  # left wall at x = -1.5
        d = np.minimum(d, np.where(dy > 1e-9, 0.2 / dy, np.inf))  # floor 0.2 m below
    boxes = [(-0.6, -0.1, 1.0, -0.25), (0.3, 0.9, 1.8, -0.45), (-1.2, -0.7, 2.5, -0.1)]
    for x0, x1, z, top in boxes:  # front face of a box: x in [x0, x1], from y=top down
        hit = (dx * z >= x0) & (dx * z <= x1) & (dy * z >= top)
        d = np.where(hit, np.minimum(d, z), d)
    d *= 1.0 + rng.normal(0.0, 0.005, d.shape)
    d[rng.random(d.shape) < invalid] = np.nan
    return d.astype(np.float32), (fx, fy, cx, cy)


def backproject(depth, fx, fy, cx, cy):
    """(H, W, 3) float32 points in the optical frame of a depth image (metres, NaN invalid)."""
    h, w = depth.shape
    v, u = np.mgrid[0:h, 0:w].astype(np.float32)
    d = depth.astype(np.float32)
    return np.stack([(u - cx) / fx * d, (v - cy) / fy * d, d], axis=-1)


def random_scene(width, height, rng, invalid=0.05):
    """Independent uniform depths: no two neighbours share anything."""
    fx = (width / 2) / math.tan(math.radians(45.0))
    d = rng.uniform(0.2, 4.0, (height, width))
    d[rng.random(d.shape) < invalid] = np.nan
    return d.astype(np.float32), (fx, fx, (width - 1) / 2, (height - 1) / 2)


class NumpyHomogenizer:
    """Vectorized numpy version of the hsr.homogenize contract (float64 math)."""

    def __init__(self, amin, inc, n, full, rmin, rmax, T, zmin, zmax):
        self.amin, self.inc, self.n, self.full = amin, inc, n, full
        self.rmin, self.rmax, self.zmin, self.zmax = rmin, rmax, zmin, zmax
        self.R = np.ascontiguousarray(T[:3, :3])
        self.t = T[:3, 3].copy()

    def __call__(self, points):
        p = points.reshape(-1, 3).astype(np.float64)
        q = p @ self.R.T + self.t
        with np.errstate(invalid="ignore"):
            ok = np.isfinite(q).all(axis=1)
            z = q[:, 2]
            ok &= (z >= self.zmin) & (z <= self.zmax)
            r = np.hypot(q[:, 0], q[:, 1])
            ok &= (r >= self.rmin) & (r <= self.rmax)
        q, r = q[ok], r[ok]
        t = np.mod(np.arctan2(q[:, 1], q[:, 0]) - (self.amin - self.inc / 2), TWO_PI)
        t[t >= TWO_PI] -= TWO_PI
        k = np.floor(t / self.inc).astype(np.int64)
        if self.full:
            k = np.minimum(k, self.n - 1)
        sel = k < self.n
        out = np.full(self.n, np.inf)
        np.minimum.at(out, k[sel], r[sel])
        return out.astype(np.float32)


#: the scenes by name: (width, height, rng) -> (depth image in metres, (fx, fy, cx, cy))
SCENES = {"room": scene, "random": random_scene}


def mismatches(a, b, rtol=1e-5):
    """Beams that differ beyond float tolerance (or in their inf pattern)."""
    ia, ib = np.isinf(a), np.isinf(b)
    bad = ia != ib
    both = ~ia & ~ib
    bad[both] = np.abs(a[both] - b[both]) > rtol * np.abs(b[both])
    return int(bad.sum())


def to_mm(depth):
    """A metre depth image as uint16 millimetres, 0 where invalid (as a depth camera sends it)."""
    with np.errstate(invalid="ignore"):
        mm = np.where(np.isfinite(depth) & (depth > 0), np.round(depth * 1000.0), 0)
    return np.clip(mm, 0, 65535).astype(np.uint16)


def parse_args(argv=None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=50)
    ap.add_argument("--width", type=int, default=640)
    ap.add_argument("--height", type=int, default=480)
    ap.add_argument("--threads", default="1,2", help="comma-separated n_threads values")
    ap.add_argument("--scenes", default="room,random", help="comma-separated: room, random")
    ap.add_argument("--no-numpy", action="store_true", help="skip the (slow) numpy baseline")
    ap.add_argument("--json", default=None, help="write the results to this path")
    args = ap.parse_args(argv)
    args.threads = [int(x) for x in args.threads.split(",") if x.strip()]
    args.scenes = [x.strip() for x in args.scenes.split(",") if x.strip()]
    for name in args.scenes:
        if name not in SCENES:
            ap.error(f"--scenes: unknown scene {name!r}")
    return args


def machine() -> dict:
    return {"node": platform.node(), "nproc": os.cpu_count(), "cpu": cpu_model(), "loadavg": os.getloadavg()[0]}


def print_machine() -> None:
    m = machine()
    print(f"machine: {m['node']}  nproc={m['nproc']}  cpu={m['cpu']}  load average {m['loadavg']:.1f}")
    print(f"python {platform.python_version()}  numpy {np.__version__}  hsr {getattr(hsr, '__version__', '?')}")


class Inputs(NamedTuple):
    """One scene as every case reads it."""

    mm: np.ndarray  #: (H, W) uint16 depth, millimetres, 0 invalid
    metres: np.ndarray  #: the same image in float32 metres, NaN invalid
    cloud: np.ndarray  #: (H, W, 3) float32 back-projection of ``metres``, NaN invalid
    flat: np.ndarray  #: the cloud as a contiguous (P, 3)
    K: tuple  #: (fx, fy, cx, cy)


def scene_inputs(name: str, width: int, height: int) -> Inputs:
    """Scene ``name`` (seed 0): the millimetre image and what is made of it."""
    depth, K = SCENES[name](width, height, np.random.default_rng(0))
    mm = to_mm(depth)
    metres = mm.astype(np.float32) / np.float32(1000.0)  # the u16 image, in metres
    metres[mm == 0] = np.nan
    cloud = backproject(metres, *K)  # (H, W, 3) float32, NaN invalid
    return Inputs(mm, metres, cloud, np.ascontiguousarray(cloud.reshape(-1, 3)), K)


def numpy_reference(spec) -> NumpyHomogenizer:
    return NumpyHomogenizer(
        spec.angle_min,
        spec.angle_increment,
        spec.n_beams,
        spec.full_circle,
        spec.range_min,
        spec.range_max,
        T_CAM,
        MIN_H,
        MAX_H,
    )


def timed_cases(hs: dict, x: Inputs, npimpl, with_numpy: bool) -> dict:
    """{case name: (a call of it, the name of the copy it is compared with)}, in print order."""
    classic, h1 = hsr._core._bench.classic_loop, next(iter(hs.values()))
    fx, fy, cx, cy = x.K
    cases = {"classic loop": (lambda: classic(h1._impl, x.flat), "copy cloud")}
    for n, h in hs.items():
        cases[f"hsr organized t={n}"] = (lambda h=h: h(x.cloud), "copy cloud")
        cases[f"hsr flat t={n}"] = (lambda h=h: h(x.flat), "copy cloud")
        cases[f"depth u16 t={n}"] = (
            lambda h=h: h.from_depth(x.mm, fx, fy, cx, cy, 0.001, footprint=False),
            "copy u16",
        )
        cases[f"depth u16 fp t={n}"] = (
            lambda h=h: h.from_depth(x.mm, fx, fy, cx, cy, 0.001, footprint=True),
            "copy u16",
        )
        cases[f"depth f32 t={n}"] = (lambda h=h: h.from_depth(x.metres, fx, fy, cx, cy, footprint=False), "copy f32")
    if with_numpy:
        cases["numpy"] = (lambda: npimpl(x.flat), "copy cloud")
    cases["copy cloud"] = (lambda: x.cloud.copy(), "copy cloud")
    cases["copy u16"] = (lambda: x.mm.copy(), "copy u16")
    cases["copy f32"] = (lambda: x.metres.copy(), "copy f32")
    return cases


def correctness(hs: dict, x: Inputs, ref: np.ndarray) -> tuple[dict, float]:
    """Mismatching beams of each case against the numpy implementation's ``ref`` (reported,
    not a failure; with the footprint: beams reading farther than without it), and the largest
    difference between hsr and the classic loop on finite beams, metres."""
    classic, h1 = hsr._core._bench.classic_loop, next(iter(hs.values()))
    fx, fy, cx, cy = x.K
    checks = {"classic loop": mismatches(classic(h1._impl, x.flat), ref)}
    for n, h in hs.items():
        checks[f"hsr organized t={n}"] = mismatches(h(x.cloud), ref)
        checks[f"hsr flat t={n}"] = mismatches(h(x.flat), ref)
        checks[f"depth u16 t={n}"] = mismatches(h.from_depth(x.mm, fx, fy, cx, cy, 0.001, footprint=False), ref)
        checks[f"depth f32 t={n}"] = mismatches(h.from_depth(x.metres, fx, fy, cx, cy, footprint=False), ref)
        fp = h.from_depth(x.mm, fx, fy, cx, cy, 0.001, footprint=True)
        fin = np.isfinite(ref)
        checks[f"depth u16 fp t={n} (> no-fp)"] = int((~np.isfinite(fp[fin]) | (fp[fin] > ref[fin] * (1 + 1e-5))).sum())
    both = np.isfinite(ref)
    max_diff = float(np.max(np.abs(h1(x.flat)[both] - classic(h1._impl, x.flat)[both]), initial=0.0))
    return checks, max_diff


def measure(cases: dict, repeats: int) -> tuple[dict, dict]:
    """(median, minimum) seconds per call of each case over ``repeats`` interleaved rounds,
    after one warm-up call of each (the depth tables are built there)."""
    for fn, _ in cases.values():
        fn()
    times = _bench.alternated({name: fn for name, (fn, _) in cases.items()}, repeats)
    return (
        {name: statistics.median(ts) for name, ts in times.items()},
        {name: min(ts) for name, ts in times.items()},
    )


def print_scene(name, args, spec, x: Inputs, cases, med, best, checks, max_diff) -> None:
    n_points = x.flat.shape[0]
    print()
    print(
        f"scene {name}: {args.width}x{args.height} = {n_points} points, "
        f"{int(np.isnan(x.flat[:, 0]).sum())} invalid; spec from_fov(90): {spec.n_beams} "
        f"beams; height [{MIN_H}, {MAX_H}]; repeats={args.repeats}"
    )
    hdr = f"{'case':<22}{'median ms':>10}{'min ms':>9}{'Mpts/s':>9}{'vs classic':>12}{'vs copy':>9}"
    print(hdr)
    print("-" * len(hdr))
    for case, (_, copy_name) in cases.items():
        t = med[case]
        print(
            f"{case:<22}{t * 1e3:>10.3f}{best[case] * 1e3:>9.3f}{n_points / t / 1e6:>9.1f}"
            f"{med['classic loop'] / t:>11.2f}x{t / med[copy_name]:>8.2f}x"
        )
    print(f"hsr vs classic loop, largest difference on finite beams: {max_diff:.2e} m")
    print("mismatching beams against the numpy implementation (tol 1e-5):")
    for case, m in checks.items():
        print(f"  {case:<32}{m}")


def bench_scene(name: str, args, spec, hs: dict) -> dict:
    """One scene's table, printed; returns its entry of the JSON result."""
    x = scene_inputs(name, args.width, args.height)
    npimpl = numpy_reference(spec)
    cases = timed_cases(hs, x, npimpl, not args.no_numpy)
    checks, max_diff = correctness(hs, x, npimpl(x.flat))
    med, best = measure(cases, args.repeats)
    print_scene(name, args, spec, x, cases, med, best, checks, max_diff)
    return {
        "points": x.flat.shape[0],
        "median_s": med,
        "min_s": best,
        "speedup_vs_classic": {k: med["classic loop"] / v for k, v in med.items()},
        "ratio_vs_copy": {k: med[k] / med[c] for k, (_, c) in cases.items()},
        "mismatching_beams": checks,
        "max_diff_vs_classic_m": max_diff,
    }


def main(argv=None):
    args = parse_args(argv)
    spec = hsr.ScanSpec.from_fov(90, range_max=3.5)
    hs = {
        n: hsr.Homogenizer(spec, extrinsic=T_CAM, min_height=MIN_H, max_height=MAX_H, n_threads=n) for n in args.threads
    }
    print_machine()
    results = {name: bench_scene(name, args, spec, hs) for name in args.scenes}
    pool_us, spawn_us = hsr._core._bench.pool_overhead(2, 2000)
    print()
    print(
        f"two tasks per call: persistent pool {pool_us:.1f} us, a thread started and joined per call {spawn_us:.1f} us"
    )
    if args.json:
        _bench.write_json(
            args.json,
            {
                "machine": machine(),
                "width": args.width,
                "height": args.height,
                "repeats": args.repeats,
                "threads": args.threads,
                "n_beams": spec.n_beams,
                "scenes": results,
                "pool_us": pool_us,
                "spawn_us": spawn_us,
            },
        )
        print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
