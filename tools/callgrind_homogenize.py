"""Helpers for tools/callgrind_homogenize.cpp (see there).

python tools/callgrind_homogenize.py [room|random ...]
    writes the bench's scenes (seed 0; default both) as /tmp/hsr_prof/<scene>_cloud.f32 and
    /tmp/hsr_prof/<scene>_u16.bin
python tools/callgrind_homogenize.py --lines ANNOTATED CALLS FIRST-LAST:name ...
    sums the Ir and Bcm (--branch-sim=yes) columns of cpp/src/homogenize.cpp's source lines
    FIRST..LAST in ANNOTATED (the output of `callgrind_annotate --auto=yes --show=Ir,Bcm
    --threshold=100`, with -g in the driver's build) and divides by CALLS; line numbers are
    those of the source the driver was built from
"""

import os
import re
import sys


def write_scenes(names):
    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    import bench_homogenize as b
    import numpy as np

    os.makedirs("/tmp/hsr_prof", exist_ok=True)
    for name in names or ["room", "random"]:
        make = {"room": b.scene, "random": b.random_scene}[name]
        depth, (fx, fy, cx, cy) = make(640, 480, np.random.default_rng(0))
        mm = b.to_mm(depth)
        metres = mm.astype(np.float32) / np.float32(1000.0)
        metres[mm == 0] = np.nan
        cloud = b.backproject(metres, fx, fy, cx, cy)
        np.ascontiguousarray(cloud.reshape(-1, 3)).tofile(f"/tmp/hsr_prof/{name}_cloud.f32")
        mm.tofile(f"/tmp/hsr_prof/{name}_u16.bin")


def line_costs(path):
    """{source line: (Ir, Bcm)} of homogenize.cpp in a callgrind_annotate --auto=yes output."""
    lines = open(path).read().split("\n")
    title = re.compile(r"^-- Auto-annotated source: (\S*/)?cpp/src/homogenize\.cpp$")
    start = next(i for i, s in enumerate(lines) if title.match(s))
    count = r"([0-9,]+|\.)(?: \([ 0-9.]+%\))?"
    row = re.compile(rf"^ *{count} +{count} +(.*)$")
    costs, src = {}, 1
    for s in lines[start + 4 :]:  # after the title, a rule, the column names and a blank line
        if s.startswith("-" * 80):  # the end of this file's section
            break
        m = re.match(r"^-- line (\d+) -+$", s)
        if m:
            src = int(m.group(1))
            continue
        m = row.match(s)
        if m and m.group(3).startswith("=>"):  # a call's inclusive cost, not a source line
            continue
        if m:
            costs[src] = tuple(0 if g == "." else int(g.replace(",", "")) for g in m.group(1, 2))
        src += 1
    return costs


def main(argv):
    if argv[:1] != ["--lines"]:
        write_scenes(argv)
        return 0
    path, calls = argv[1], int(argv[2])
    costs = line_costs(path)
    for spec in argv[3:]:
        span, name = spec.split(":", 1)
        a, b = map(int, span.split("-"))
        ir = sum(v[0] for k, v in costs.items() if a <= k <= b)
        bcm = sum(v[1] for k, v in costs.items() if a <= k <= b)
        print(f"{name:<44} lines {a}-{b}: {ir / calls / 1e3:8.1f} k Ir/call {bcm / calls / 1e3:7.2f} k Bcm/call")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
