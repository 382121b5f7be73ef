"""Footprints ending exactly on a bin edge (issue 17): how often the splat breaks the point rule.

Run: .venv/bin/python docs/results/homogenize/footprint_exact_edge_probe.py
At ad78659 (the splat taking the end's position from fc + dphi / inc): 234 of 2400 calls broke
it: P0 below 76 of 200 widths x 2 passes (beam 0 missed), L0 above 41 of 200 x 2 (the last beam
reached). After the fix (the end's position from spec.offset of its azimuth): 0 of 2400.
"""

import math

import hsr
import numpy as np

R_CAM = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
T = np.eye(4)
T[:3, :3] = R_CAM
specs = {
    "P0": hsr.ScanSpec(0.1, 0.9, 0.2),
    "F0": hsr.ScanSpec(math.pi / 24, math.pi / 24 + 23 * (math.pi / 12), math.pi / 12),
    "L0": hsr.ScanSpec(-0.875, -0.125, 0.25),
}
bad = 0
total = 0
for name, spec in specs.items():
    inc, n = spec.angle_increment, spec.n_beams
    for pp in (False, True):
        h = hsr.Homogenizer(spec, extrinsic=T, min_depth=0.0 if pp else None)
        for t1f in np.linspace(0.01, 0.95, 200):
            fx = 1.0 / math.tan(t1f * inc)
            for side in ("below", "above"):
                out = h.from_depth(np.full((1, 1), 2.0), fx, fx, -0.5 if side == "below" else 0.5, 0.0, footprint=True)
                total += 1
                # the end on the edge: below -> beam 0 must hold 2.0 (P0, F0); L0 above -> nothing; L0 below -> only last
                if name in ("P0", "F0") and side == "below" and out[0] != np.float32(2.0):
                    bad += 1
                    print(name, pp, side, t1f, out)
                if name == "L0" and side == "above" and np.isfinite(out).any():
                    bad += 1
                    print(name, pp, side, t1f, out)
                if name == "F0" and side == "above" and np.isfinite(out[n - 1]):
                    bad += 1
                    print(name, pp, side, t1f, out)
print(bad, "of", total)
