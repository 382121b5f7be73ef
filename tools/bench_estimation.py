#!/usr/bin/env python3
"""Benchmark the estimation stage: accuracy of the unknown slots, and per-step cost.

Accuracy. A robot drives a fixed pseudo-random, collision-free trajectory (--steps of the
planner's five actions: v = 0.15 m/s, w in {0, +-0.75, +-1.5} rad/s, dt = 0.2 s, turning away
from walls) in the room of the tests (tests/room.py: 3.2 m x 2.6 m, a notch, two boxes). At
each step the camera's beams read the true ranges plus laser-like Gaussian noise (sigma
--noise, 0.01 m as the paper's LDS-01; beyond range_max: +inf, REP-117); they are sorted
into the 24 slots and fed to the estimator with the exact odometry (--odometry-noise s: each
of dx, dy, dtheta times 1 + N(0, s) instead, so that drift accumulates). The estimator's output at
the UNKNOWN slots is compared with the true range at each slot's angle, clamped to range_max
(what the planner's laser would report). Reported for each camera FOV (90, 120, 150, 180),
both layouts (paper, aligned) and:

  reproject   hsr.Estimator(method="reproject")
  paper       hsr.Estimator(method="paper")  (Alg. 1-3 + interpolation)
  map         hsr.Estimator(method="map"), fed the sorted slots only
  map+beams   hsr.Estimator(method="map"), also handed a dense scan of the same camera
              (Estimator.observe: one beam per degree over the FOV, same noise) each step
  interp      memoryless baseline: circular interpolation of the known slots only
              (hsr._core.interpolate_circular)

MAE, median and p90 of |error| over all unknown slots of all steps, then MAE and share per
source code (1 geometric, 2 back value, 3 interpolated, 4 prior, 5 mapped); then, per FOV
and layout, how many times smaller each method's MAE is than interp's.

Cost. Median wall time per call from Python (time.perf_counter_ns around each call, calls
interleaved round-robin, >= --timing-steps calls each after a warm-up) of Estimator.step
(reproject, paper, map; 90-degree paper layout, inputs replayed from the trajectory so the
memories are at their steady size), Estimator.observe of the 91-beam dense scan followed by
Estimator.step (map), and Pipeline.step on a (160*120, 3) float32 cloud of the same room (a
160x120 pinhole depth camera, 90 degrees), with layout.sort alone as the trivial baseline
call into the core.

Usage: python tools/bench_estimation.py [--steps 600] [--timing-steps 2000] [--noise 0.01]
                                       [--odometry-noise 0]
                                       [--seed 0] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import statistics
import sys
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import hsr
import numpy as np
from hsr import _core
from hsr._machine import cpu_model

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "tests"))
import room as rm  # noqa: E402

F32 = np.float32
RMIN, RMAX = 0.12, 3.5
FOVS = (90, 120, 150, 180)
START = (0.75, 0.62, 0.37)
SOURCES = {1: "geom", 2: "back", 3: "interp", 4: "prior", 5: "mapped"}
METHODS = ("reproject", "paper", "map", "map+beams", "interp")


def make_layout(kind: str, fov: float) -> hsr.Layout:
    return (hsr.PaperLayout if kind == "paper" else hsr.AlignedLayout)(fov)


def dense_angles(fov: float) -> np.ndarray:
    """One beam per degree over a camera's field of view (robot frame, radians)."""
    return np.radians(np.arange(-fov / 2, fov / 2 + 1e-9, 1.0))


def noisy_ranges(room, pose, angles, noise, rng):
    """The true ranges plus Gaussian noise; beyond range_max: +inf (no return)."""
    r = room.ranges(pose, angles) + rng.normal(0.0, noise, len(angles))
    return np.where(r > RMAX, np.inf, r).astype(F32)


def measurements(room, layout, poses, noise, rng, dense_rng):
    """Per step: y (sorted noisy beams), the dense scan (dense_angles, its noise drawn from
    dense_rng) and the true ranges at the slots."""
    ys, denses, truths = [], [], []
    angles = layout.scan_spec.angles()
    dense = dense_angles(layout.fov_deg)
    for pose in poses:
        ys.append(layout.sort(noisy_ranges(room, pose, angles, noise, rng)))
        denses.append(noisy_ranges(room, pose, dense, noise, dense_rng))
        truths.append(np.minimum(room.ranges(pose, layout.slot_angles), RMAX))
    return ys, denses, truths


def baseline(layout, y):
    """Memoryless: the known slots (+inf -> range_max, clamped), circularly interpolated."""
    v = np.full(layout.n_total, np.nan, F32)
    k = layout.known_slots
    yk = y[k]
    ok = ~np.isnan(yk) & (yk != -np.inf)
    v[k[ok]] = np.clip(np.where(np.isinf(yk[ok]), RMAX, yk[ok]), RMIN, RMAX)
    out, src = _core.interpolate_circular(layout.slot_angles, v, F32(RMAX))
    return np.clip(out, RMIN, RMAX), src


def odometry(motions, noise, rng):
    """The motions as odometry reports them: each component times (1 + N(0, noise))."""
    if noise == 0:
        return motions
    return [tuple(c * (1.0 + rng.normal(0.0, noise)) for c in m) for m in motions]


def accuracy(room, traj, noise, seed, odometry_noise=0.0):
    poses = [p0 for _, p0, _ in traj]
    motions = [(0.0, 0.0, 0.0)] + [rm.relative_motion(a, b) for a, b in zip(poses[:-1], poses[1:])]
    motions = odometry(motions, odometry_noise, np.random.default_rng(seed + 2000))
    rows = []
    for fov in FOVS:
        for kind in ("paper", "aligned"):
            L = make_layout(kind, fov)
            ys, denses, truths = measurements(
                room, L, poses, noise, np.random.default_rng(seed + fov), np.random.default_rng(seed + fov + 1000)
            )
            angles = dense_angles(L.fov_deg)
            unknown = L.unknown_slots
            for method in METHODS:
                est = None if method == "interp" else hsr.Estimator(L, method.split("+")[0])
                errs, srcs = [], []
                for y, dense, truth, m in zip(ys, denses, truths, motions):
                    if method == "map+beams":
                        est.observe(angles, dense)
                    out, src = baseline(L, y) if est is None else est.step(y, *m)
                    errs.append(np.abs(out[unknown].astype(np.float64) - truth[unknown]))
                    srcs.append(src[unknown])
                e = np.concatenate(errs)
                s = np.concatenate(srcs)
                row = {
                    "fov": fov,
                    "layout": kind,
                    "method": method,
                    "n_unknown": int(len(unknown)),
                    "mae": float(e.mean()),
                    "median": float(np.median(e)),
                    "p90": float(np.percentile(e, 90)),
                    "by_source": {},
                }
                for code, name in SOURCES.items():
                    sel = s == code
                    if sel.any():
                        row["by_source"][name] = {"share": float(sel.mean()), "mae": float(e[sel].mean())}
                rows.append(row)
    return rows


def print_accuracy(rows, n_steps):
    print(f"\nAccuracy at the unknown slots over {n_steps} steps (|estimate - true range at the slot angle|, m;")
    print("true range clamped to range_max; per source: MAE [share of the unknown slots])\n")
    head = f"{'fov':>4} {'layout':<8} {'method':<10} {'MAE':>7} {'median':>7} {'p90':>7}   " + "  ".join(
        f"{n:>15}" for n in SOURCES.values()
    )
    print(head)
    print("-" * len(head))
    last = None
    for r in rows:
        if last is not None and (r["fov"], r["layout"]) != last:
            print()
        last = (r["fov"], r["layout"])
        cells = []
        for name in SOURCES.values():
            b = r["by_source"].get(name)
            cells.append(f"{b['mae']:6.3f} [{100 * b['share']:4.1f}%]" if b else f"{'-':>15}")
        print(
            f"{r['fov']:>4} {r['layout']:<8} {r['method']:<10} {r['mae']:7.3f} {r['median']:7.3f} "
            f"{r['p90']:7.3f}   " + "  ".join(f"{c:>15}" for c in cells)
        )


def ratios(rows):
    """Per (fov, layout): interp's MAE over each method's (how many times smaller it is)."""
    base = {(r["fov"], r["layout"]): r["mae"] for r in rows if r["method"] == "interp"}
    out = {}
    for r in rows:
        if r["method"] != "interp":
            out.setdefault((r["fov"], r["layout"]), {})[r["method"]] = base[r["fov"], r["layout"]] / r["mae"]
    return out


def print_ratios(q, goal=3.0):
    methods = [m for m in METHODS if m != "interp"]
    print(f"\nMAE of interp / MAE of the method at the unknown slots (goal for map: >= {goal:g})\n")
    print(f"{'fov':>4} {'layout':<8} " + " ".join(f"{m:>10}" for m in methods))
    for (fov, kind), r in q.items():
        print(f"{fov:>4} {kind:<8} " + " ".join(f"{r[m]:10.2f}" for m in methods))
    worst = min(r["map"] for r in q.values())
    print(f"\nmap: worst case {worst:.2f}x ({'meets' if worst >= goal else 'misses'} the goal of {goal:g}x)")


# ----------------------------------------------------------------------------------------
# timing
# ----------------------------------------------------------------------------------------

R_OPT = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])


def camera_extrinsic():
    T = np.eye(4)
    T[:3, :3] = R_OPT
    T[:3, 3] = (0.05, 0.0, 0.2)
    return T


def pinhole_cloud(room, pose, T, width=160, height=120, hfov_deg=90.0, rng=None):
    """(H*W, 3) float32 cloud of a pinhole camera ray cast against the walls and floor."""
    fx = (width / 2) / math.tan(math.radians(hfov_deg / 2))
    cx, cy = (width - 1) / 2, (height - 1) / 2
    v, u = np.mgrid[0:height, 0:width].astype(np.float64)
    d_opt = np.stack([(u - cx) / fx, (v - cy) / fx, np.ones_like(u)], -1)
    d_rob = d_opt @ T[:3, :3].T
    cam = rm.to_world(pose, T[None, :2, 3])[0]
    horiz = np.hypot(d_rob[..., 0], d_rob[..., 1])
    s_wall = room.cast(cam, pose[2] + np.arctan2(d_rob[..., 1], d_rob[..., 0])) / horiz
    with np.errstate(divide="ignore"):
        s_floor = np.where(d_rob[..., 2] < 0, -T[2, 3] / d_rob[..., 2], np.inf)
    cloud = d_opt * np.minimum(s_wall, s_floor)[..., None]
    if rng is not None:
        cloud *= 1.0 + rng.normal(0.0, 0.005, cloud.shape[:2])[..., None]
        cloud[rng.random(cloud.shape[:2]) < 0.03] = np.nan
    return cloud.reshape(-1, 3).astype(F32)


def timing(room, traj, n_calls, seed):
    L = hsr.PaperLayout(90)
    rng = np.random.default_rng(seed)
    poses = [p0 for _, p0, _ in traj]
    motions = [(0.0, 0.0, 0.0)] + [rm.relative_motion(a, b) for a, b in zip(poses[:-1], poses[1:])]
    beams = []
    for pose in poses:
        r = room.ranges(pose, L.scan_spec.angles()) + rng.normal(0.0, 0.01, L.scan_spec.n_beams)
        beams.append(np.where(r > RMAX, np.inf, r).astype(F32))
    ys = [L.sort(b) for b in beams]
    dense = dense_angles(L.fov_deg)
    dense_rng = np.random.default_rng(seed + 1000)
    denses = [noisy_ranges(room, pose, dense, 0.01, dense_rng) for pose in poses]
    T = camera_extrinsic()
    clouds = [pinhole_cloud(room, poses[i], T, rng=rng) for i in range(0, len(poses), max(1, len(poses) // 16))]
    pipe = hsr.Pipeline.camera(90, T, min_height=0.02, max_height=0.5)
    est = {m: hsr.Estimator(L, m.split("+")[0]) for m in ("reproject", "paper", "map", "map+beams")}
    n = len(ys)

    def observe_step(i):
        est["map+beams"].observe(dense, denses[i % n])
        return est["map+beams"].step(ys[i % n], *motions[i % n])

    calls = {
        "layout.sort (baseline)": lambda i: L.sort(beams[i % n]),
        "Estimator.step reproject": lambda i: est["reproject"].step(ys[i % n], *motions[i % n]),
        "Estimator.step paper": lambda i: est["paper"].step(ys[i % n], *motions[i % n]),
        "Estimator.step map": lambda i: est["map"].step(ys[i % n], *motions[i % n]),
        f"observe({len(dense)})+step map": observe_step,
        "Pipeline.scan (160x120 cloud)": lambda i: pipe.scan(clouds[i % len(clouds)]),
        "Pipeline.step (160x120 cloud)": lambda i: pipe.step(clouds[i % len(clouds)], *motions[i % n]),
    }
    samples = {k: [] for k in calls}
    warm = min(200, n_calls // 5)
    names = list(calls)
    order_rng = np.random.default_rng(seed + 1)
    for i in range(warm + n_calls):
        # a fresh order every round: no call always runs right after the one that warmed
        # the caches for it (Pipeline.scan and Pipeline.step read the same cloud)
        for j in order_rng.permutation(len(names)):
            name, fn = names[j], calls[names[j]]
            t0 = time.perf_counter_ns()
            fn(i)
            dt = time.perf_counter_ns() - t0
            if i >= warm:
                samples[name].append(dt / 1000.0)
    base = statistics.median(samples["layout.sort (baseline)"])
    out = {}
    for name, s in samples.items():
        med = statistics.median(s)
        out[name] = {
            "median_us": med,
            "p90_us": float(np.percentile(s, 90)),
            "calls": len(s),
            "ratio_to_sort": med / base,
        }
    out["_memory_points_reproject"] = int(len(est["reproject"].memory))
    out["_cloud_points"] = int(clouds[0].shape[0])
    return out


def print_timing(t):
    print(f"\nPer-call cost from Python (median over {t['layout.sort (baseline)']['calls']} interleaved calls)\n")
    print(f"{'call':<32} {'median us':>10} {'p90 us':>9} {'x sort':>8}")
    print("-" * 62)
    for name, r in t.items():
        if name.startswith("_"):
            continue
        print(f"{name:<32} {r['median_us']:10.2f} {r['p90_us']:9.2f} {r['ratio_to_sort']:8.2f}")
    print(
        f"\n(reproject memory at the end: {t['_memory_points_reproject']} points; cloud: "
        f"{t['_cloud_points']} points, ~3% NaN)"
    )


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--steps", type=int, default=600, help="trajectory length (default 600)")
    ap.add_argument("--timing-steps", type=int, default=2000, help="timed calls per function (>= 1000)")
    ap.add_argument("--noise", type=float, default=0.01, help="sigma of the beams' noise, m")
    ap.add_argument(
        "--odometry-noise",
        type=float,
        default=0.0,
        help="relative sigma of the odometry the estimators get: each of dx, dy, dtheta times (1 + N(0, s))",
    )
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", help="write the results to this file")
    a = ap.parse_args(argv)
    if a.steps < 2:
        ap.error("--steps must be >= 2")
    n_timing = max(1000, a.timing_steps)

    room = rm.Room.default()
    traj = rm.drive(room, START, a.steps, np.random.default_rng(a.seed))
    ws = [w for w, _, _ in traj]
    print(f"hsr {hsr.__version__}  python {platform.python_version()}  numpy {np.__version__}")
    print(f"cpu: {cpu_model()}")
    print(
        f"trajectory: {a.steps} steps, seed {a.seed}, noise sigma {a.noise} m, odometry noise "
        f"{a.odometry_noise:g} (relative); actions "
        + ", ".join(f"w={w:+g}: {ws.count(w)}" for w in rm.OMEGAS)
        + f"; min clearance {min(room.clearance(p[0], p[1]) for _, _, p in traj):.3f} m"
    )
    rows = accuracy(room, traj, a.noise, a.seed, a.odometry_noise)
    print_accuracy(rows, a.steps)
    q = ratios(rows)
    print_ratios(q)
    t = timing(room, traj, n_timing, a.seed)
    print_timing(t)
    if a.json:
        with open(a.json, "w") as f:
            json.dump(
                {
                    "steps": a.steps,
                    "seed": a.seed,
                    "noise": a.noise,
                    "odometry_noise": a.odometry_noise,
                    "cpu": cpu_model(),
                    "accuracy": rows,
                    "ratio_to_interp": [{"fov": f, "layout": k, **r} for (f, k), r in q.items()],
                    "timing": t,
                },
                f,
                indent=2,
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
