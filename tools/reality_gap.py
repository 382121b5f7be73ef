"""The reality gap: the shipped policies on the camera90 sensor with the training camera
(``ideal``) and the realistic one (``realsense``, with and without the too-close state).

    nice -n 10 python tools/reality_gap.py --out docs/results/reality_gap   # 5 x 5 min each
    nice -n 10 python tools/reality_gap.py --world dense --out docs/results/reality_gap/dense
    python tools/reality_gap.py --minutes 0.5 --repeats 2 --out /tmp/rg        # a quick look

Every cell is ``hsr.rl.evaluate`` (batched greedy repeats) on the same evaluation seed, so
repeat r of every cell drives the same goal sequence: cells are paired repeat by repeat.
Statistics from hsr.stats (one stratum: the shipped policy is one training seed): IQM of the
repeats' success with its 95 % bootstrap CI, and the paired difference (realistic minus
ideal) with its CI; collisions per repeat likewise. Writes ``reality_gap.json`` and
``reality_gap.md`` atomically into OUT.

The too-close state's own effect: per cell, the steps whose scan had a slot in the too-close
state (read as range_min, measured: no measured range can be that short, the camera seeing
nothing nearer than its Min-Z), and the collisions within ``NEAR_STEPS`` steps after such a
step (collisions the state saw coming). Without the state such a slot reads range_max, so
those counts are 0 there by construction; the paired collision difference is the measure.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))  # tools/_bench.py, under runpy too
import _bench  # noqa: E402

CELLS = (("ideal", True), ("realsense", True), ("realsense", False))
POLICIES = ("laser", "camera90")
#: a collision this many steps (1 s at dt = 0.2 s) or fewer after a too-close slot counts as
#: one the state saw coming
NEAR_STEPS = 5


def _counting_env(counts: dict, **kwargs):
    """A NavEnv that adds to ``counts`` its steps, its steps with a too-close slot, and its
    collisions within NEAR_STEPS steps after one (see the module docstring)."""
    from hsr.estimator import Source
    from hsr.sim import NavEnv

    class CountingNavEnv(NavEnv):
        def reset(self, *args, **kw):
            self._since = NEAR_STEPS + 1  # steps since the last too-close slot
            return super().reset(*args, **kw)

        def step(self, action):
            out = super().step(action)
            info = out[4]
            close = (info["ranges"] <= self.range_min + 1e-6) & (info["source"] == Source.MEASURED)
            self._since = 0 if close.any() else self._since + 1
            counts["steps"] += 1
            counts["too_close_steps"] += int(close.any())
            if info["collision"]:
                counts["collisions"] += 1
                counts["collisions_after_too_close"] += int(self._since <= NEAR_STEPS)
            return out

    return CountingNavEnv(**kwargs)


def _cell_name(model: str, too_close: bool) -> str:
    return model if too_close or model == "ideal" else f"{model}-no-too-close"


def parse_args(argv=None) -> argparse.Namespace:
    from hsr.names import DEFAULT_SETUP, SETUPS

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, required=True, help="the folder reality_gap.json and .md are written to")
    ap.add_argument("--minutes", type=float, default=5.0)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--sensor", default="camera90")
    ap.add_argument("--world", default="stage", help="a built-in world (stage, dense, empty) or a world file")
    ap.add_argument(
        "--preset",
        choices=SETUPS,
        default=DEFAULT_SETUP,
        help="the camera setup (hsr.names.SETUPS); docs/results/reality_gap says which its results ran",
    )
    return ap.parse_args(argv)


def run_cells(a, setup: dict, world) -> tuple[dict, dict]:
    """Every (policy, cell)'s evaluation: ({key: its repeats}, {key: its too-close counts}),
    a line per cell on stderr."""
    from hsr.rl import evaluate

    runs: dict = {}
    near: dict = {}
    for policy in POLICIES:
        for model, too_close in CELLS:
            t0 = time.perf_counter()
            counts = dict.fromkeys(("steps", "too_close_steps", "collisions", "collisions_after_too_close"), 0)
            rep = evaluate(
                policy,
                lambda: _counting_env(
                    counts, sensor=a.sensor, world=world, camera_model=model, too_close=too_close, **setup
                ),
                minutes=a.minutes,
                repeats=a.repeats,
                seed=a.seed,
            )
            cell = _cell_name(model, too_close)
            runs[(policy, cell)] = rep["repeats"]
            near[(policy, cell)] = counts
            print(
                f"{policy:9s} {cell:24s} success {[round(r['success'], 3) for r in rep['repeats']]} "
                f"collisions {[r['collisions'] for r in rep['repeats']]} {counts} ({time.perf_counter() - t0:.0f} s)",
                file=sys.stderr,
            )
    return runs, near


def _success(reps) -> list[list[float]]:
    """One stratum: the repeats' success rates."""
    return [[r["success"] for r in reps]]


def _collisions(reps) -> list[list[float]]:
    """One stratum: the repeats' collisions."""
    return [[float(r["collisions"]) for r in reps]]


def _gap(a, b) -> dict:
    """Repeats ``a`` minus repeats ``b``, paired: success and collisions."""
    from hsr import stats

    return {
        "success": stats.paired_difference(_success(a), _success(b)),
        "collisions": stats.paired_difference(_collisions(a), _collisions(b)),
    }


def summarize(a, setup: dict, world, runs: dict, near: dict, command: str) -> dict:
    """The JSON result: the run's parameters, every cell's statistics, the paired gaps."""
    from hsr import stats

    result = {
        "world": world.name,
        "near_steps": NEAR_STEPS,
        "sensor": a.sensor,
        "setup": {"preset": a.preset, **setup},
        "minutes": a.minutes,
        "repeats": a.repeats,
        "seed": a.seed,
        "command": command,
        "cells": {},
        "gaps": {},
    }
    for (policy, cell), reps in runs.items():
        result["cells"][f"{policy}/{cell}"] = {
            "success": stats.summary(_success(reps)),
            "collisions": stats.summary(_collisions(reps)),
            "goals": [r["goals"] for r in reps],
            "collisions_per_repeat": [r["collisions"] for r in reps],
            "too_close": near[(policy, cell)],
        }
    for policy in POLICIES:
        base = runs[(policy, "ideal")]
        for other in ("realsense", "realsense-no-too-close"):
            result["gaps"][f"{policy}/{other}-minus-ideal"] = _gap(runs[(policy, other)], base)
        result["gaps"][f"{policy}/too-close-minus-without"] = _gap(
            runs[(policy, "realsense")], runs[(policy, "realsense-no-too-close")]
        )
    return result


def _ci(c) -> str:
    return "n/a" if c is None else f"[{c[0]:.3f}, {c[1]:.3f}]"


def _split(key: str) -> list[str]:
    """A cell's or gap's key, "policy/what", as its first two columns."""
    return key.split("/")


def markdown(result: dict) -> list[str]:
    """reality_gap.md's lines: the cells, the paired differences, the too-close counts."""
    from hsr.reproduce.report import _md_table

    r = result
    cells = [
        [*_split(key), f"{c['success']['iqm']:.3f}", _ci(c["success"]["ci"]), f"{c['collisions']['iqm']:.1f}"]
        + [_ci(c["collisions"]["ci"])]
        for key, c in r["cells"].items()
    ]
    gaps = [
        [*_split(key), f"{g['success']['diff']:+.3f}", _ci(g["success"]["ci"]), f"{g['collisions']['diff']:+.1f}"]
        + [_ci(g["collisions"]["ci"])]
        for key, g in r["gaps"].items()
    ]
    too_close = []
    for key, c in r["cells"].items():
        t = c["too_close"]
        share = t["too_close_steps"] / max(t["steps"], 1)
        too_close.append(
            [*_split(key), str(t["steps"]), f"{t['too_close_steps']} ({share:.1%})"]
            + [str(t["collisions"]), str(t["collisions_after_too_close"])]
        )
    return [
        f"# Reality gap on {r['sensor']}, {r['world']} world ({r['repeats']} x {r['minutes']:g} min, "
        f"evaluation seed {r['seed']})",
        "",
        f"Generated by `{r['command']}`.",
        "",
        *_md_table(["policy", "camera", "success IQM", "95 % CI", "collisions IQM", "95 % CI"], cells),
        "",
        "Paired differences (IQM of A minus IQM of B, same evaluation seeds):",
        "",
        *_md_table(["policy", "A minus B", "success diff", "95 % CI", "collisions diff", "95 % CI"], gaps),
        "",
        f"The too-close state (all repeats of a cell together; a collision counts as seen coming when a "
        f"slot was too close at most {NEAR_STEPS} steps before it):",
        "",
        *_md_table(
            ["policy", "camera", "steps", "steps with a too-close slot", "collisions", "of which seen coming"],
            too_close,
        ),
    ]


def main(argv=None) -> int:
    a = parse_args(argv)
    from hsr._io import atomic_write
    from hsr.names import SETUPS
    from hsr.sim import World

    setup = SETUPS[a.preset]._asdict()
    world = World.load(a.world)
    runs, near = run_cells(a, setup, world)
    command = "python tools/reality_gap.py " + " ".join(argv if argv is not None else sys.argv[1:])
    result = summarize(a, setup, world, runs, near, command)
    lines = markdown(result)
    a.out.mkdir(parents=True, exist_ok=True)
    _bench.write_json(a.out / "reality_gap.json", result)
    atomic_write(a.out / "reality_gap.md", lambda t: Path(t).write_text("\n".join(lines) + "\n"))
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
