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
import json
import sys
import time
from pathlib import Path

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


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--minutes", type=float, default=5.0)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--sensor", default="camera90")
    ap.add_argument("--world", default="stage", help="a built-in world (stage, dense, empty) or a world file")
    from hsr.names import DEFAULT_SETUP, SETUPS

    ap.add_argument(
        "--preset",
        choices=SETUPS,
        default=DEFAULT_SETUP,
        help="the camera setup (hsr.names.SETUPS); docs/results/reality_gap says which its results ran",
    )
    a = ap.parse_args(argv)
    setup = SETUPS[a.preset]._asdict()

    from hsr import stats
    from hsr._io import atomic_write
    from hsr.rl import evaluate
    from hsr.sim import World

    world = World.load(a.world)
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

    result = {
        "world": world.name,
        "near_steps": NEAR_STEPS,
        "sensor": a.sensor,
        "setup": {"preset": a.preset, **setup},
        "minutes": a.minutes,
        "repeats": a.repeats,
        "seed": a.seed,
        "command": "python tools/reality_gap.py " + " ".join(argv if argv is not None else sys.argv[1:]),
        "cells": {},
        "gaps": {},
    }
    for (policy, cell), reps in runs.items():
        succ = [r["success"] for r in reps]
        coll = [float(r["collisions"]) for r in reps]
        result["cells"][f"{policy}/{cell}"] = {
            "success": stats.summary([succ]),
            "collisions": stats.summary([coll]),
            "goals": [r["goals"] for r in reps],
            "collisions_per_repeat": [r["collisions"] for r in reps],
            "too_close": near[(policy, cell)],
        }
    for policy in POLICIES:
        base = runs[(policy, "ideal")]
        for other in ("realsense", "realsense-no-too-close"):
            o = runs[(policy, other)]
            result["gaps"][f"{policy}/{other}-minus-ideal"] = {
                "success": stats.paired_difference([[r["success"] for r in o]], [[r["success"] for r in base]]),
                "collisions": stats.paired_difference(
                    [[float(r["collisions"]) for r in o]], [[float(r["collisions"]) for r in base]]
                ),
            }
        tc, ntc = runs[(policy, "realsense")], runs[(policy, "realsense-no-too-close")]
        result["gaps"][f"{policy}/too-close-minus-without"] = {
            "success": stats.paired_difference([[r["success"] for r in tc]], [[r["success"] for r in ntc]]),
            "collisions": stats.paired_difference(
                [[float(r["collisions"]) for r in tc]], [[float(r["collisions"]) for r in ntc]]
            ),
        }

    def ci(c):
        return "n/a" if c is None else f"[{c[0]:.3f}, {c[1]:.3f}]"

    lines = [
        f"# Reality gap on {a.sensor}, {world.name} world ({a.repeats} x {a.minutes:g} min, evaluation seed {a.seed})",
        "",
        f"Generated by `{result['command']}`.",
        "",
        "| policy | camera | success IQM | 95 % CI | collisions IQM | 95 % CI |",
        "|---|---|---|---|---|---|",
    ]
    for key, c in result["cells"].items():
        policy, cell = key.split("/")
        lines.append(
            f"| {policy} | {cell} | {c['success']['iqm']:.3f} | {ci(c['success']['ci'])} | "
            f"{c['collisions']['iqm']:.1f} | {ci(c['collisions']['ci'])} |"
        )
    lines += [
        "",
        "Paired differences (IQM of A minus IQM of B, same evaluation seeds):",
        "",
        "| policy | A minus B | success diff | 95 % CI | collisions diff | 95 % CI |",
        "|---|---|---|---|---|---|",
    ]
    for key, g in result["gaps"].items():
        policy, what = key.split("/")
        lines.append(
            f"| {policy} | {what} | {g['success']['diff']:+.3f} | {ci(g['success']['ci'])} | "
            f"{g['collisions']['diff']:+.1f} | {ci(g['collisions']['ci'])} |"
        )
    lines += [
        "",
        f"The too-close state (all repeats of a cell together; a collision counts as seen coming when a "
        f"slot was too close at most {NEAR_STEPS} steps before it):",
        "",
        "| policy | camera | steps | steps with a too-close slot | collisions | of which seen coming |",
        "|---|---|---|---|---|---|",
    ]
    for key, c in result["cells"].items():
        policy, cell = key.split("/")
        t = c["too_close"]
        lines.append(
            f"| {policy} | {cell} | {t['steps']} | {t['too_close_steps']} ({t['too_close_steps'] / max(t['steps'], 1):.1%}) "
            f"| {t['collisions']} | {t['collisions_after_too_close']} |"
        )
    a.out.mkdir(parents=True, exist_ok=True)
    atomic_write(a.out / "reality_gap.json", lambda t: Path(t).write_text(json.dumps(result, indent=2)))
    atomic_write(a.out / "reality_gap.md", lambda t: Path(t).write_text("\n".join(lines) + "\n"))
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
