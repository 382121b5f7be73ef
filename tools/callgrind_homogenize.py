"""The Python side of tools/callgrind_homogenize.cpp (see there): its input scenes, and the
per-call cost of source lines in its callgrind annotation.

python tools/callgrind_homogenize.py [room|random ...]
    writes the bench's scenes (tools/bench_homogenize.py, 640x480, seed 0; default both) as
    /tmp/hsr_prof/<scene>_cloud.f32 and /tmp/hsr_prof/<scene>_u16.bin
python tools/callgrind_homogenize.py [--source FILE] --lines ANNOTATED CALLS FIRST-LAST:name ...
    sums the Ir and Bcm (--branch-sim=yes) columns of source lines FIRST..LAST of FILE (a path
    under the repository, default cpp/src/depth_sweep.cpp, the column sweep) in ANNOTATED (the
    output of `callgrind_annotate --auto=yes --show=Ir,Bcm --threshold=100`, with -g in the
    driver's build) and divides by CALLS; line numbers are those of the source the driver was
    built from. Prints one line per span.
"""

import argparse
import os
import re
import sys

OUT = "/tmp/hsr_prof"
SOURCE = "cpp/src/depth_sweep.cpp"
SCENES = ("room", "random")


def parse_args(argv=None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("scenes", nargs="*", metavar="SCENE", help=f"scenes to write ({', '.join(SCENES)}; default both)")
    ap.add_argument("--source", default=SOURCE, help=f"the source file of --lines (default {SOURCE})")
    ap.add_argument(
        "--lines",
        nargs="+",
        metavar="ARG",
        help="ANNOTATED CALLS FIRST-LAST:name ...: the per-call cost of those source lines, instead",
    )
    a = ap.parse_args(argv)
    if a.lines is not None:
        if a.scenes:
            ap.error("--lines takes no scenes")
        if len(a.lines) < 2:
            ap.error("--lines: ANNOTATED CALLS FIRST-LAST:name ...")
        try:
            a.calls = int(a.lines[1])
        except ValueError:
            ap.error(f"--lines: CALLS must be a whole number, got {a.lines[1]!r}")
        a.spans = [parse_span(ap, s) for s in a.lines[2:]]
    for name in a.scenes:
        if name not in SCENES:
            ap.error(f"unknown scene {name!r} (scenes: {', '.join(SCENES)})")
    return a


def parse_span(ap: argparse.ArgumentParser, spec: str) -> tuple[int, int, str]:
    """FIRST-LAST:name as (first, last, name)."""
    span, _, name = spec.partition(":")
    try:
        first, last = map(int, span.split("-"))
    except ValueError:
        ap.error(f"--lines: {spec!r} is not FIRST-LAST:name")
    return first, last, name


def write_scenes(names) -> None:
    """The bench's scenes as the driver reads them: the (P, 3) float32 cloud and the uint16
    image, raw."""
    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    import bench_homogenize as b

    os.makedirs(OUT, exist_ok=True)
    for name in names or SCENES:
        x = b.scene_inputs(name, 640, 480)
        x.flat.tofile(f"{OUT}/{name}_cloud.f32")
        x.mm.tofile(f"{OUT}/{name}_u16.bin")


def line_costs(path, source=SOURCE):
    """{source line: (Ir, Bcm)} of ``source`` in a callgrind_annotate --auto=yes output."""
    lines = open(path).read().split("\n")
    title = re.compile(rf"^-- (Auto|User)-annotated source: (\S*/)?{re.escape(source)}$")
    start = next((i for i, s in enumerate(lines) if title.match(s)), None)
    if start is None:
        raise SystemExit(f"{path}: no annotation of {source}")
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


def print_spans(path: str, calls: int, spans, source: str = SOURCE) -> None:
    costs = line_costs(path, source)
    for a, b, name in spans:
        ir = sum(v[0] for k, v in costs.items() if a <= k <= b)
        bcm = sum(v[1] for k, v in costs.items() if a <= k <= b)
        print(f"{name:<44} lines {a}-{b}: {ir / calls / 1e3:8.1f} k Ir/call {bcm / calls / 1e3:7.2f} k Bcm/call")


def main(argv=None) -> int:
    a = parse_args(argv)
    if a.lines is None:
        write_scenes(a.scenes)
    else:
        print_spans(a.lines[0], a.calls, a.spans, a.source)
    return 0


if __name__ == "__main__":
    sys.exit(main())
