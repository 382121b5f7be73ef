"""Memory per NavEnv create/close, against a bare pybullet connect/disconnect (the baseline)
and World.build on its own, in one process. A leak shows as RSS growing with the cycles.

    .venv/bin/python tools/leak_navenv.py [--cycles 200] [--sensors laser camera90 camera360]

Prints one line per kind of cycle: the RSS growth per cycle after a warm-up, in KB (Linux: RSS
from /proc/self/statm); writes nothing.
"""

from __future__ import annotations

import argparse
import os

#: cycles run before the measured ones (first-call allocations out of the figure)
WARMUP = 20


def rss_kb() -> float:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 1024


def per_cycle(fn, cycles: int, warmup: int = WARMUP) -> float:
    """RSS growth per call of ``fn``, KB, over ``cycles`` calls after ``warmup`` calls."""
    for _ in range(warmup):
        fn()
    before = rss_kb()
    for _ in range(cycles):
        fn()
    return (rss_kb() - before) / cycles


def bare() -> None:
    import pybullet as p

    p.disconnect(p.connect(p.DIRECT))


def build() -> None:
    import pybullet as p
    from hsr.sim import World

    c = p.connect(p.DIRECT)
    World.stage().build(c)
    p.disconnect(c)


def parse_args(argv=None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cycles", type=int, default=200)
    ap.add_argument("--sensors", nargs="+", default=["laser", "camera90", "camera360"])
    return ap.parse_args(argv)


def main(argv=None) -> None:
    a = parse_args(argv)
    from hsr.sim import NavEnv

    print(f"{'cycle':<34} {'KB per cycle':>12}  ({a.cycles} cycles after {WARMUP} of warm-up)")
    print(f"{'pybullet connect/disconnect':<34} {per_cycle(bare, a.cycles):>12.1f}  (baseline)")
    print(f"{'connect + World.build + disconnect':<34} {per_cycle(build, a.cycles):>12.1f}")
    for s in a.sensors:
        print(f"{'NavEnv(' + s + ') + close':<34} {per_cycle(lambda s=s: NavEnv(sensor=s).close(), a.cycles):>12.1f}")


if __name__ == "__main__":
    main()
