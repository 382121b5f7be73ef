"""A first demo: a synthetic depth camera looks at a room; hsr turns its cloud into a scan.

Run with ``python -m hsr.demo`` (``make demo``). Later stages (sorting, estimation, the
simulator and the policy) extend this into the full demo.
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

import hsr


def camera_extrinsic(height: float = 0.2, forward: float = 0.05) -> np.ndarray:
    """Pose of a forward-looking camera's optical frame (z fwd, x right, y down) in the base."""
    e = np.eye(4)
    e[:3, :3] = [[0, 0, 1], [-1, 0, 0], [0, -1, 0]]
    e[:3, 3] = [forward, 0.0, height]
    return e


def render_room_depth(width: int, height: int, fov_deg: float, ext: np.ndarray) -> tuple:
    """Ray-cast a 4 x 3 m box room with one round pillar; returns (depth, fx, fy, cx, cy)."""
    fx = (width / 2) / math.tan(math.radians(fov_deg) / 2)
    cx, cy = (width - 1) / 2, (height - 1) / 2
    u, v = np.meshgrid(np.arange(width), np.arange(height))
    rays_cam = np.stack([(u - cx) / fx, (v - cy) / fx, np.ones_like(u, dtype=float)], -1)
    rays = rays_cam @ ext[:3, :3].T  # base-frame direction per unit optical depth
    o = ext[:3, 3]
    t = np.full(u.shape, np.inf)
    for axis, lo, hi in ((0, -1.0, 3.0), (1, -1.5, 1.5), (2, 0.0, 2.5)):  # walls, floor, ceiling
        for plane in (lo, hi):
            with np.errstate(divide="ignore", invalid="ignore"):
                s = (plane - o[axis]) / rays[..., axis]
            t = np.where((s > 0) & (s < t), s, t)
    # A pillar of radius 0.25 m at (1.5, 0.4).
    px, py, pr = 1.5, 0.4, 0.25
    dx, dy = rays[..., 0], rays[..., 1]
    ox, oy = o[0] - px, o[1] - py
    a, b, c = dx * dx + dy * dy, 2 * (ox * dx + oy * dy), ox * ox + oy * oy - pr * pr
    disc = b * b - 4 * a * c
    with np.errstate(invalid="ignore"):
        s = (-b - np.sqrt(disc)) / (2 * a)
    t = np.where((disc > 0) & (s > 0) & (s < t), s, t)
    return t.astype(np.float32), fx, fx, cx, cy  # t is the optical depth: rays have z_cam = 1


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--fov", type=float, default=90.0, help="camera horizontal FOV, degrees")
    parser.add_argument("--width", type=int, default=640)
    parser.add_argument("--height", type=int, default=480)
    args = parser.parse_args(argv)

    spec = hsr.ScanSpec.from_fov(args.fov)
    ext = camera_extrinsic()
    depth, fx, fy, cx, cy = render_room_depth(args.width, args.height, args.fov, ext)
    cloud = hsr.depth_to_points(depth, fx, fy, cx, cy)
    h = hsr.Homogenizer(spec, ext, min_height=0.05, max_height=0.5)

    t0 = time.perf_counter()
    scan = h(cloud)
    t1 = time.perf_counter()
    scan_depth = h.from_depth(depth, fx, fy, cx, cy)
    t2 = time.perf_counter()

    print(f"hsr {hsr.__version__}: {args.fov:g} deg camera, {args.width}x{args.height} depth image")
    print(f"spec: {spec!r}  n_beams={spec.n_beams}")
    print(f"homogenize(cloud): {(t1 - t0) * 1e3:.2f} ms   from_depth: {(t2 - t1) * 1e3:.2f} ms")
    print(f"{'beam':>4} {'angle/deg':>9} {'cloud/m':>8} {'from_depth/m':>12}")
    for i, (a, r, rd) in enumerate(zip(spec.angles(), scan, scan_depth)):
        print(f"{i:>4} {math.degrees(a):>9.2f} {r:>8.3f} {rd:>12.3f}")
    print("inf: nothing seen in that beam (REP-117). from_depth counts each pixel's footprint")
    print("(u +- 1/2), so a beam whose edge the pillar's silhouette just touches reads the pillar.")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
