#!/usr/bin/env python3
"""Which beam aperture makes a camera beam read like the laser's ray?

Closed-form rooms (vertical walls and boxes, so a ray's range depends only on its azimuth):
random rectangular rooms of 2.5-6 m with 2-6 boxes, the robot at a random pose at least
0.4 m from everything. The depth image is ray cast in closed form through every pixel centre
of a level camera mounted like the simulator's (``hsr.sim.DepthCameraConfig``: (0.05, 0,
0.15) m in the robot frame, 90 degrees, square pixels), including the floor; no return
beyond 3.5 m. The truth is the laser's ray: the exact range from the robot's origin along
each beam's centre angle, clamped to range_max (no return reads range_max).

Each beam of ``ScanSpec.from_fov(90)`` is homogenized with ``from_depth`` (height band
[0.05, 0.5] m, mark_unseen so that beams mostly outside the view are left out, as NaN) for
each aperture, with and without the footprint; a beam's reading is clamped into [range_min,
range_max] with +inf (no return in the aperture) reading range_max, as the planner reads it.
Printed per resolution, aperture and footprint: MAE, median and 90th percentile of
|reading - truth| over the seen beams, and the share of seen beams with no return in the
aperture (+inf; the truth may be range_max too). ``--json PATH`` also writes every row there
(atomically).

Usage: python tools/aperture_fidelity.py [--rooms 200] [--seed 0] [--noise 0.0]
                                         [--resolutions 64x4,640x480] [--json out.json]
"""

import argparse
import math
import sys
from pathlib import Path

import hsr
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))  # tools/_bench.py, under runpy too
import _bench  # noqa: E402

R_CAM = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
CAM_T = np.array([0.05, 0.0, 0.15])
MIN_H, MAX_H = 0.05, 0.5
DEPTH_MAX = 3.5
APERTURES_DEG = [None, 4.0, 2.0, 1.0, 0.5, 0.25]


def random_room(rng):
    """Wall and box segments (K, 2, 2) in the robot frame, the robot at the origin facing +x."""
    w, d = rng.uniform(2.5, 6.0, 2)
    corners = np.array([[0, 0], [w, 0], [w, d], [0, d]])
    segs = [np.stack([corners[i], corners[(i + 1) % 4]]) for i in range(4)]
    boxes = []
    for _ in range(rng.integers(2, 7)):
        sx, sy = rng.uniform(0.2, 0.8, 2)
        x0, y0 = rng.uniform(0, w - sx), rng.uniform(0, d - sy)
        boxes.append((x0, y0, x0 + sx, y0 + sy))
        b = np.array([[x0, y0], [x0 + sx, y0], [x0 + sx, y0 + sy], [x0, y0 + sy]])
        segs += [np.stack([b[i], b[(i + 1) % 4]]) for i in range(4)]
    while True:  # a robot pose clear of walls and boxes
        p = rng.uniform([0.4, 0.4], [w - 0.4, d - 0.4])
        if all(not (x0 - 0.4 < p[0] < x1 + 0.4 and y0 - 0.4 < p[1] < y1 + 0.4) for x0, y0, x1, y1 in boxes):
            break
    yaw = rng.uniform(-math.pi, math.pi)
    c, s = math.cos(-yaw), math.sin(-yaw)
    rot = np.array([[c, -s], [s, c]])
    return (np.array(segs) - p) @ rot.T


def cast(origin, dirs, segs):
    """Ray parameter t >= 0 of the first hit of origin + t * dir (dirs (N, 2)); inf on none."""
    a, b = segs[:, 0], segs[:, 1]
    e = b - a  # (K, 2)
    oa = a - origin  # (K, 2)
    den = dirs[:, None, 0] * e[None, :, 1] - dirs[:, None, 1] * e[None, :, 0]  # (N, K)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (oa[None, :, 0] * e[None, :, 1] - oa[None, :, 1] * e[None, :, 0]) / den
        u = (oa[None, :, 0] * dirs[:, None, 1] - oa[None, :, 1] * dirs[:, None, 0]) / den
    ok = (t > 1e-9) & (u >= 0) & (u <= 1) & np.isfinite(t)
    return np.where(ok, t, np.inf).min(axis=1)


def depth_image(segs, width, height, rng, noise):
    """The level camera's depth image of a room (metres, 0 for no return) and its intrinsics."""
    fx = (width / 2) / math.tan(math.radians(45.0))
    cx, cy = (width - 1) / 2, (height - 1) / 2
    v, u = np.mgrid[0:height, 0:width].astype(np.float64)
    ray = np.stack([(u - cx) / fx, (v - cy) / fx, np.ones_like(u)], axis=-1) @ R_CAM.T
    cols = ray[0, :, :2]  # a level camera: a column's azimuth is the same in every row
    d_wall = cast(CAM_T[:2], cols, segs)[None, :].repeat(height, axis=0)
    with np.errstate(divide="ignore"):
        d_floor = np.where(ray[..., 2] < 0, -CAM_T[2] / ray[..., 2], np.inf)
    d = np.minimum(d_wall, d_floor)
    if noise > 0:
        d = d + rng.normal(0, noise, d.shape)
    d[~(d <= DEPTH_MAX)] = 0.0  # no return
    return d.astype(np.float32), (fx, fx, cx, cy)


def parse_args(argv=None) -> argparse.Namespace:
    """The command line, checked; ``resolutions`` becomes [(W, H), ...]."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--rooms", type=int, default=200)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--noise", type=float, default=0.0, help="depth noise std, metres")
    ap.add_argument("--resolutions", default="64x4,640x480", help="WxH, comma-separated")
    ap.add_argument("--json", default=None, help="write the results to this path")
    args = ap.parse_args(argv)
    if args.rooms < 1:
        ap.error("--rooms must be >= 1")
    if not (math.isfinite(args.noise) and args.noise >= 0):
        ap.error("--noise must be finite and >= 0")
    try:
        res = [tuple(int(x) for x in r.lower().split("x")) for r in args.resolutions.split(",")]
    except ValueError:
        ap.error("--resolutions: WxH, comma-separated, e.g. 64x4,640x480")
    if any(len(r) != 2 or min(r) < 1 for r in res):
        ap.error("--resolutions: WxH with W, H >= 1")
    args.resolutions = res
    return args


def homogenizers(spec) -> dict:
    """{(aperture in degrees, None for the whole bin; footprint): its Homogenizer}, in print
    order."""
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R_CAM, CAM_T
    return {
        (a, fp): hsr.Homogenizer(
            spec,
            extrinsic=T,
            min_height=MIN_H,
            max_height=MAX_H,
            aperture=None if a is None else math.radians(a),
            mark_unseen=True,
        )
        for a in APERTURES_DEG
        for fp in (True, False)
    }


def errors(spec, hs: dict, rooms, truths, width: int, height: int, rng, noise: float) -> tuple[dict, dict]:
    """Per configuration: the |reading - truth| arrays of the seen beams, room by room, and
    the count of seen beams with no return in the aperture."""
    errs = {c: [] for c in hs}
    empty = {c: 0 for c in hs}
    for segs, truth in zip(rooms, truths):
        depth, K = depth_image(segs, width, height, rng, noise)
        for c, h in hs.items():
            y = h.from_depth(depth, *K, footprint=c[1])
            seen = ~np.isnan(y)
            empty[c] += int(np.isposinf(y[seen]).sum())
            r = np.clip(np.where(np.isposinf(y), spec.range_max, y), spec.range_min, spec.range_max)
            errs[c].append(np.abs(r[seen] - truth[seen]))
    return errs, empty


def print_resolution(width: int, height: int, errs: dict, empty: dict) -> list[dict]:
    """One resolution's table, printed; returns its rows of the JSON result."""
    print()
    print(f"{width}x{height} ({width} columns per 90 degrees)")
    hdr = f"{'aperture':>12}{'footprint':>11}{'MAE m':>9}{'median m':>10}{'p90 m':>8}{'no ret':>8}"
    print(hdr)
    print("-" * len(hdr))
    rows = []
    for c in errs:
        e = np.concatenate(errs[c])
        name = "whole bin" if c[0] is None else f"{c[0]:g} deg"
        row = dict(
            aperture_deg=c[0],
            footprint=c[1],
            mae=float(e.mean()),
            median=float(np.median(e)),
            p90=float(np.percentile(e, 90)),
            empty_share=empty[c] / max(1, e.size),
            beams=int(e.size),
        )
        rows.append(row)
        print(
            f"{name:>12}{str(c[1]):>11}{row['mae']:>9.3f}{row['median']:>10.3f}"
            f"{row['p90']:>8.3f}{row['empty_share']:>8.1%}"
        )
    return rows


def main(argv=None):
    args = parse_args(argv)
    spec = hsr.ScanSpec.from_fov(90)
    centres = spec.angle_min + spec.angle_increment * np.arange(spec.n_beams)
    laser_dirs = np.stack([np.cos(centres), np.sin(centres)], axis=1)
    hs = homogenizers(spec)
    rng = np.random.default_rng(args.seed)
    rooms = [random_room(rng) for _ in range(args.rooms)]
    truths = [np.minimum(cast(np.zeros(2), laser_dirs, s), spec.range_max) for s in rooms]
    print(
        f"{args.rooms} closed-form rooms, seed {args.seed}, depth noise {args.noise} m; "
        f"spec from_fov(90): {spec.n_beams} beams, camera at {CAM_T.tolist()} m"
    )
    out = {}
    for w, hgt in args.resolutions:
        errs, empty = errors(spec, hs, rooms, truths, w, hgt, rng, args.noise)
        out[f"{w}x{hgt}"] = print_resolution(w, hgt, errs, empty)
    if args.json:
        _bench.write_json(args.json, {"rooms": args.rooms, "seed": args.seed, "noise": args.noise, "results": out})
        print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
