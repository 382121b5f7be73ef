"""Writes the bench's scenes for tools/callgrind_homogenize.cpp (see there).

Usage: python tools/callgrind_homogenize.py [room|random ...]   (default: both)
Writes /tmp/hsr_prof/<scene>_cloud.f32 and <scene>_u16.bin (the bench's images, seed 0).
"""

import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import bench_homogenize as b
import numpy as np

os.makedirs("/tmp/hsr_prof", exist_ok=True)
for name in sys.argv[1:] or ["room", "random"]:
    make = {"room": b.scene, "random": b.random_scene}[name]
    depth, (fx, fy, cx, cy) = make(640, 480, np.random.default_rng(0))
    mm = b.to_mm(depth)
    metres = mm.astype(np.float32) / np.float32(1000.0)
    metres[mm == 0] = np.nan
    cloud = b.backproject(metres, fx, fy, cx, cy)
    np.ascontiguousarray(cloud.reshape(-1, 3)).tofile(f"/tmp/hsr_prof/{name}_cloud.f32")
    mm.tofile(f"/tmp/hsr_prof/{name}_u16.bin")
