"""``hsr scan`` on a simulated log: fidelity of the planner's scan against the true laser.

    .venv/bin/python tools/scan_example.py [--frames 12] [--preset v1] [--layout L] [--estimator E]

Writes, with tests/io_logs.py (rosbags, straight from the simulator), a ROS 2 log of the stage
world: one noise-free 90-degree depth camera (64 x 4, 16UC1), CameraInfo, /tf_static, odometry
and the exact 360-ray laser; converts it with hsr.io.convert and prints the report (the
figures docs/io.md quotes): per run, its scans and the MAE and median of each group of
slots. The two-camera run uses two 120-degree cameras, front and back. Writes only into a
temporary folder.
"""

from __future__ import annotations

import argparse
import math
import sys
import tempfile
from pathlib import Path

from hsr.names import DEFAULT_SETUP, ESTIMATORS, LAYOUTS, SETUPS


def parse_args(argv=None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=12)
    ap.add_argument("--preset", choices=SETUPS, default=DEFAULT_SETUP, help="the camera setup (hsr.names.SETUPS)")
    ap.add_argument("--layout", choices=LAYOUTS, default=None, help="over the preset's")
    ap.add_argument("--estimator", choices=ESTIMATORS, default=None, help="over the preset's")
    return ap.parse_args(argv)


def main(argv=None) -> None:
    a = parse_args(argv)
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
    import io_logs as L
    from hsr.io import ScanConfig, convert

    setup = SETUPS[a.preset]._replace(**{k: v for k, v in (("layout", a.layout), ("estimator", a.estimator)) if v})
    runs = {
        "one 90-degree camera": ([L.Camera("camera", 90.0)], ("/camera/depth/image_raw",)),
        "two 120-degree cameras": (
            [L.Camera("front", 120.0), L.Camera("back", 120.0, math.pi, -0.05, delay=0.03)],
            ("/front/depth/image_raw", "/back/depth/image_raw"),
        ),
    }
    with tempfile.TemporaryDirectory() as d:
        for i, (what, (cams, topics)) in enumerate(runs.items()):
            sim = L.simulate(cams, n_frames=a.frames)
            src = L.write_log(Path(d) / f"in{i}", "ros2-sqlite3", cams, sim)
            r = convert(
                src,
                Path(d) / f"out{i}",
                ScanConfig(depth_topics=topics, odom_topic="/odom", laser_topic="/scan", **setup._asdict()),
            )
            print(f"{what} ({a.preset}: {setup}): {r.scans} scans")
            for g, f in r.fidelity.items():
                if f["n"]:
                    print(f"  {g:9s} n={f['n']:4d}  MAE {f['mae']:.3f} m  median {f['median']:.3f} m")


if __name__ == "__main__":
    main()
