"""Writes the bench's room scene for tools/callgrind_homogenize.cpp (see there)."""

import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import bench_homogenize as b
import numpy as np

depth, (fx, fy, cx, cy) = b.scene(640, 480, np.random.default_rng(0))
mm = b.to_mm(depth)
metres = mm.astype(np.float32) / np.float32(1000.0)
metres[mm == 0] = np.nan
cloud = b.backproject(metres, fx, fy, cx, cy)
os.makedirs("/tmp/hsr_prof", exist_ok=True)
np.ascontiguousarray(cloud.reshape(-1, 3)).tofile("/tmp/hsr_prof/room_cloud.f32")
mm.tofile("/tmp/hsr_prof/room_u16.bin")
