#!/usr/bin/env python3
"""Benchmark hsr.homogenize against a vectorized numpy implementation of the same semantics.

A realistic organized cloud: a depth camera (default 640x480, 90 degree horizontal FOV) in
its optical frame looking at a room (back wall, side walls, floor, boxes; ~5% invalid
pixels), mounted at (0.05, 0, 0.2) in the robot frame looking along +x, height filter
[0.02, 0.5] m, spec = ScanSpec.from_fov(90) with range_max 3.5.

Timed, interleaved round-robin in one process (medians over --repeats, time.perf_counter),
for each --threads value:
  hsr organized   Homogenizer(...)(cloud) on the (H, W, 3) cloud
  hsr flat        the same cloud as (P, 3)
  from_depth fp   Homogenizer.from_depth on the depth image, footprint=True
  from_depth      Homogenizer.from_depth, footprint=False
  numpy           a vectorized numpy implementation (below) on the (P, 3) cloud
  copy            cloud.copy(), a memory-bandwidth yardstick

Usage: python tools/bench_homogenize.py [--repeats 30] [--width 640 --height 480]
                                       [--threads 1,2] [--json out.json]
"""

import argparse
import json
import math
import os
import platform
import statistics
import sys
import time

# OpenBLAS threads spin after each numpy call and would steal the core that hsr's second
# thread runs on; one BLAS thread keeps the interleaved comparison fair to both sides.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np

from hsr._machine import cpu_model

import hsr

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
    d = np.full((height, width), 4.0)       # back wall 4 m ahead
    with np.errstate(divide="ignore", invalid="ignore"):
        d = np.minimum(d, np.where(dx > 1e-9, 1.2 / dx, np.inf))    # right wall at x = 1.2
        d = np.minimum(d, np.where(dx < -1e-9, -1.5 / dx, np.inf))  # left wall at x = -1.5
        d = np.minimum(d, np.where(dy > 1e-9, 0.2 / dy, np.inf))    # floor 0.2 m below
    boxes = [(-0.6, -0.1, 1.0, -0.25), (0.3, 0.9, 1.8, -0.45), (-1.2, -0.7, 2.5, -0.1)]
    for x0, x1, z, top in boxes:  # front face of a box: x in [x0, x1], from y=top down
        hit = (dx * z >= x0) & (dx * z <= x1) & (dy * z >= top)
        d = np.where(hit, np.minimum(d, z), d)
    d *= 1.0 + rng.normal(0.0, 0.005, d.shape)
    d[rng.random(d.shape) < invalid] = np.nan
    return d.astype(np.float32), (fx, fy, cx, cy)


def backproject(depth, fx, fy, cx, cy):
    h, w = depth.shape
    v, u = np.mgrid[0:h, 0:w].astype(np.float32)
    d = depth.astype(np.float32)
    return np.stack([(u - cx) / fx * d, (v - cy) / fy * d, d], axis=-1)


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


def mismatches(a, b, rtol=1e-5):
    """Beams that differ beyond float tolerance (or in their inf pattern)."""
    ia, ib = np.isinf(a), np.isinf(b)
    bad = ia != ib
    both = ~ia & ~ib
    bad[both] = np.abs(a[both] - b[both]) > rtol * np.abs(b[both])
    return int(bad.sum())


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=30)
    ap.add_argument("--width", type=int, default=640)
    ap.add_argument("--height", type=int, default=480)
    ap.add_argument("--threads", default="1,2", help="comma-separated n_threads values")
    ap.add_argument("--json", default=None, help="write the results to this path")
    args = ap.parse_args(argv)
    threads = [int(x) for x in args.threads.split(",") if x.strip()]

    rng = np.random.default_rng(0)
    depth, (fx, fy, cx, cy) = scene(args.width, args.height, rng)
    cloud = backproject(depth, fx, fy, cx, cy)          # (H, W, 3) float32, NaN invalid
    flat = np.ascontiguousarray(cloud.reshape(-1, 3))  # (P, 3)
    n_points = flat.shape[0]

    spec = hsr.ScanSpec.from_fov(90, range_max=3.5)
    npimpl = NumpyHomogenizer(spec.angle_min, spec.angle_increment, spec.n_beams,
                              spec.full_circle, spec.range_min, spec.range_max, T_CAM,
                              MIN_H, MAX_H)
    hs = {n: hsr.Homogenizer(spec, extrinsic=T_CAM, min_height=MIN_H, max_height=MAX_H,
                             n_threads=n) for n in threads}

    cases = {}  # name -> (callable, threads or None)
    for n, h in hs.items():
        cases[f"hsr organized t={n}"] = (lambda h=h: h(cloud), n)
        cases[f"hsr flat t={n}"] = (lambda h=h: h(flat), n)
        cases[f"from_depth fp t={n}"] = (
            lambda h=h: h.from_depth(depth, fx, fy, cx, cy, footprint=True), n)
        cases[f"from_depth t={n}"] = (
            lambda h=h: h.from_depth(depth, fx, fy, cx, cy, footprint=False), n)
    cases["numpy"] = (lambda: npimpl(flat), None)
    cases["copy"] = (lambda: cloud.copy(), None)

    # correctness check (not a failure: report mismatching beams)
    ref = npimpl(flat)
    checks = {}
    for n, h in hs.items():
        checks[f"hsr organized t={n}"] = mismatches(h(cloud), ref)
        checks[f"hsr flat t={n}"] = mismatches(h(flat), ref)
        checks[f"from_depth t={n}"] = mismatches(
            h.from_depth(depth, fx, fy, cx, cy, footprint=False), ref)
        fp = h.from_depth(depth, fx, fy, cx, cy, footprint=True)
        fin = np.isfinite(ref)
        checks[f"from_depth fp t={n} (> no-fp)"] = int(
            (~np.isfinite(fp[fin]) | (fp[fin] > ref[fin] * (1 + 1e-5))).sum())

    # warm up, then round-robin timing
    for fn, _ in cases.values():
        fn()
    times = {name: [] for name in cases}
    for _ in range(args.repeats):
        for name, (fn, _) in cases.items():
            t0 = time.perf_counter()
            fn()
            times[name].append(time.perf_counter() - t0)
    med = {name: statistics.median(ts) for name, ts in times.items()}

    print(f"machine: {platform.node()}  nproc={os.cpu_count()}  cpu={cpu_model()}")
    print(f"python {platform.python_version()}  numpy {np.__version__}  "
          f"hsr {getattr(hsr, '__version__', '?')}")
    print(f"cloud: {args.width}x{args.height} = {n_points} points, "
          f"{int(np.isnan(flat[:, 0]).sum())} NaN; spec from_fov(90): {spec.n_beams} beams; "
          f"height [{MIN_H}, {MAX_H}]; repeats={args.repeats} (median)")
    print()
    hdr = f"{'case':<24}{'ms':>10}{'Mpts/s':>10}{'vs numpy':>11}{'vs copy':>10}"
    print(hdr)
    print("-" * len(hdr))
    for name in cases:
        t = med[name]
        print(f"{name:<24}{t * 1e3:>10.3f}{n_points / t / 1e6:>10.1f}"
              f"{med['numpy'] / t:>10.1f}x{t / med['copy']:>9.2f}x")
    print()
    print("speedup = numpy time / case time; 'vs copy' = case time / cloud.copy() time")
    print(f"numpy reference scan: {int(np.isfinite(ref).sum())}/{spec.n_beams} beams finite: "
          + " ".join(f"{x:.3f}" for x in ref))
    print("output check against the numpy implementation (mismatching beams, tol 1e-5):")
    for name, m in checks.items():
        print(f"  {name:<32}{m}")

    if args.json:
        result = {
            "machine": {"node": platform.node(), "nproc": os.cpu_count(), "cpu": cpu_model()},
            "width": args.width, "height": args.height, "points": n_points,
            "repeats": args.repeats, "threads": threads, "n_beams": spec.n_beams,
            "median_s": med, "mpts_per_s": {k: n_points / v / 1e6 for k, v in med.items()},
            "speedup_vs_numpy": {k: med["numpy"] / v for k, v in med.items()},
            "ratio_vs_copy": {k: v / med["copy"] for k, v in med.items()},
            "mismatching_beams": checks,
        }
        with open(args.json, "w") as f:
            json.dump(result, f, indent=2)
        print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
