"""One process, one build: from_depth's first call (the tables are built) and the median of 20
later calls on a 640x480 uint16 wall 2 m ahead, the bench's camera (0.05 m ahead, 0.2 m up,
looking forward; height 0.02-0.5 m), footprint off and on, for coarse and fine specs.

    PYTHONPATH=<build> python fine_spec_timing.py
"""

import math
import statistics
import time

import hsr
import numpy as np

R_CAM = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
T = np.eye(4)
T[:3, :3], T[:3, 3] = R_CAM, [0.05, 0.0, 0.2]
MM = np.full((480, 640), 2000, np.uint16)
SPECS = [
    ("from_fov(90)", hsr.ScanSpec.from_fov(90), {}),
    ("laser(360)", hsr.ScanSpec.laser(360), {}),
    ("laser(360), aperture 0.003", hsr.ScanSpec.laser(360), {"aperture": 0.003}),
    ("1 deg over +-57 deg, aperture 0.005", hsr.ScanSpec(-1.0, 1.0, math.radians(1)), {"aperture": 0.005}),
]

for name, spec, kw in SPECS:
    cells = []
    for fp in (False, True):
        h = hsr.Homogenizer(spec, extrinsic=T, min_height=0.02, max_height=0.5, **kw)
        t0 = time.perf_counter()
        h.from_depth(MM, 320.0, 320.0, 319.5, 239.5, 0.001, footprint=fp)
        first = time.perf_counter() - t0
        later = []
        for _ in range(20):
            t0 = time.perf_counter()
            h.from_depth(MM, 320.0, 320.0, 319.5, 239.5, 0.001, footprint=fp)
            later.append(time.perf_counter() - t0)
        cells.append(f"footprint={fp}: first {first * 1e3:.2f} ms, then {statistics.median(later) * 1e3:.3f} ms")
    print(f"{name:<38}" + "; ".join(cells))
