"""Bit-identity of Homogenizer.from_depth between two builds of the extension, on random setups.

    PYTHONPATH=<old build> python identity_check.py record OUT.npz [--trials N] [--seed S]
    PYTHONPATH=<new build> python identity_check.py compare OUT.npz

`record` draws N setups from the seed and stores every output; `compare` redraws the same
setups (the draw depends on the seed only) and counts the beams whose bits differ (NaN payloads
included: the outputs are compared as uint32). A setup: a spec (from_fov, laser, fine 1-degree,
a partial circle across +-pi, apertures), a camera (level, yawed, offset in any direction; or
pitched and rolled), options (aperture, min_depth, mark_unseen), an image type (uint16
millimetres, float32, float64), an image (a room with boxes, independent random depths, with
zeros, too-close, -inf, NaN and the type's extremes), a size (4x3 to 640x480), the footprint on
and off, one and two threads. Exits 1 if any beam differs.
"""

import argparse
import math
import sys

import hsr
import numpy as np

R_CAM = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])


def rot(yaw, pitch=0.0, roll=0.0):
    cy, sy, cp, sp, cr, sr = (f(a) for a in (yaw, pitch, roll) for f in (math.cos, math.sin))
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1.0]])
    ry = np.array([[cp, 0, sp], [0, 1.0, 0], [-sp, 0, cp]])
    rx = np.array([[1.0, 0, 0], [0, cr, -sr], [0, sr, cr]])
    return rz @ ry @ rx


def draw_spec(rng):
    k = rng.integers(0, 5)
    if k == 0:
        return hsr.ScanSpec.from_fov(float(rng.choice([60, 90, 120, 150, 180, 360])))
    if k == 1:
        return hsr.ScanSpec.laser(int(rng.choice([24, 36, 360])))
    if k == 2:  # 1-degree beams over +-60 degrees: narrower than a coarse camera's columns
        return hsr.ScanSpec(-math.radians(60), math.radians(60), math.radians(1), 0.12, 3.5)
    if k == 3:  # a partial circle across +-pi
        return hsr.ScanSpec(2.5, 2.5 + math.radians(150), math.radians(10), 0.1, 5.0)
    amin = rng.uniform(-math.pi, math.pi)
    return hsr.ScanSpec(amin, amin + rng.uniform(0.5, 6.0), rng.uniform(0.02, 0.4), 0.12, 3.5)


def draw_camera(rng):
    yaw = rng.uniform(-math.pi, math.pi) if rng.random() < 0.4 else rng.uniform(-0.3, 0.3)
    if rng.random() < 0.7:  # level: the column sweep
        R = rot(yaw) @ R_CAM
    else:
        R = rot(yaw, rng.uniform(-0.3, 0.3), rng.uniform(-0.3, 0.3)) @ R_CAM
    t = rng.choice([0.0, 0.05, -0.05, 0.2, -0.3], 3) if rng.random() < 0.8 else rng.uniform(-0.4, 0.4, 3)
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, t
    T[2, 3] = abs(T[2, 3])
    return T


def draw_image(rng, H, W, fx, cx, cy, dtype):
    v, u = np.mgrid[0:H, 0:W].astype(np.float64)
    dx, dy = (u - cx) / fx, (v - cy) / fx
    if rng.random() < 0.6:  # a room: a wall, the floor, boxes
        d = np.full((H, W), rng.uniform(1.0, 6.0))
        with np.errstate(divide="ignore"):
            d = np.minimum(d, np.where(dy > 1e-6, 0.2 / dy, np.inf))
        for _ in range(int(rng.integers(0, 5))):
            z = rng.uniform(0.05, 4.0)
            x0, x1 = np.sort(rng.uniform(-2, 2, 2))
            hit = (dx * z >= x0) & (dx * z <= x1) & (dy * z >= rng.uniform(-0.5, 0.2))
            d = np.where(hit, np.minimum(d, z), d)
        d *= 1 + rng.normal(0, 0.005, d.shape)
    else:
        d = rng.uniform(0.01, 5.0, (H, W))
    specials = [0.0, np.nan, np.inf, -np.inf, -1.0, 1e-4, 0.01, 0.1, 7.0, 1e30]
    m = rng.random(d.shape) < rng.choice([0.0, 0.05, 0.3])
    d[m] = rng.choice(np.array(specials), m.sum())
    if rng.random() < 0.2:  # whole columns too close or missing
        d[:, rng.integers(0, W, max(1, W // 5))] = rng.choice([-np.inf, 0.05, 0.0])
    if dtype == "u16":
        with np.errstate(invalid="ignore"):
            mm = np.where(np.isfinite(d) & (d > 0), np.round(d * 1000), 0)
        return np.clip(mm, 0, 65535).astype(np.uint16), 0.001
    return d.astype(np.float32 if dtype == "f32" else np.float64), 1.0


def trials(seed, n):
    """(trial index, output) of every call of the n setups drawn from seed."""
    rng = np.random.default_rng(seed)
    sizes = [(3, 4), (4, 8), (6, 24), (48, 64), (120, 160), (480, 640)]
    for i in range(n):
        spec = draw_spec(rng)
        T = draw_camera(rng)
        H, W = sizes[int(rng.integers(0, len(sizes)))]
        hfov = rng.uniform(40, 150)
        fx = (W / 2) / math.tan(math.radians(hfov) / 2)
        cx, cy = (W - 1) / 2 + rng.choice([0.0, 0.5, 3.0]), (H - 1) / 2
        kw = {}
        if rng.random() < 0.4:
            kw["aperture"] = float(rng.uniform(0.05, 0.6) * spec.angle_increment)
        if rng.random() < 0.4:
            kw["min_depth"] = float(rng.choice([0.0, 0.1, 0.3, 0.6]))
        if rng.random() < 0.3:
            kw["mark_unseen"] = True
        zlo, zhi = (0.02, 0.5) if rng.random() < 0.7 else (-np.inf, np.inf)
        dtype = ["u16", "f32", "f64"][int(rng.integers(0, 3))]
        img, scale = draw_image(rng, H, W, fx, cx, cy, dtype)
        for threads in (1, 2):
            h = hsr.Homogenizer(spec, extrinsic=T, min_height=zlo, max_height=zhi, n_threads=threads, **kw)
            for fp in (True, False):
                yield i, h.from_depth(img, fx, fx, cx, cy, depth_scale=scale, footprint=fp)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("mode", choices=["record", "compare"])
    ap.add_argument("path")
    ap.add_argument("--trials", type=int, default=2000)
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args(argv)
    if a.mode == "record":
        outs = [o for _, o in trials(a.seed, a.trials)]
        np.savez_compressed(
            a.path, seed=a.seed, trials=a.trials, sizes=[len(o) for o in outs], beams=np.concatenate(outs)
        )
        print(f"recorded {len(outs)} calls, {sum(len(o) for o in outs)} beams")
        return 0
    z = np.load(a.path)
    seed, n = int(z["seed"]), int(z["trials"])
    old = np.split(z["beams"], np.cumsum(z["sizes"])[:-1])
    calls = beams = bad_beams = 0
    bad = set()
    for (i, new), ref in zip(trials(seed, n), old, strict=True):
        diff = int((new.view(np.uint32) != ref.view(np.uint32)).sum())
        calls, beams, bad_beams = calls + 1, beams + len(new), bad_beams + diff
        if diff:
            bad.add(i)
    print(f"{n} setups, {calls} calls, {beams} beams: {bad_beams} beams differ, in setups {sorted(bad)[:20]}")
    return 1 if bad_beams else 0


if __name__ == "__main__":
    sys.exit(main())
