"""Learning quality of training recipes: train, then the paper's evaluation, per seed.

    nice -n 19 python tools/compare_recipes.py --recipes fast --seeds 0,1,2 \\
        --out docs/training/recipe_comparison.json

For each recipe (``hsr.rl.config.RECIPES``) and training seed, one after the other: train a
policy on ``--sensor`` (stage world, paper layout, reproject estimator: ``hsr reproduce``'s
defaults) for ``--steps`` environment steps, then evaluate it greedily, 5 repeats x 5
simulated minutes, evaluation seed 0 (``hsr reproduce``'s Tests 1/2 protocol). Writes, after
every run (so a stopped comparison keeps what it finished), each run's per-repeat successes,
median success, training wall and CPU seconds, and the machine's load average.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import tempfile
import time
from pathlib import Path


def main(argv=None) -> int:
    import torch
    from hsr._io import atomic_write
    from hsr.rl import DDQNConfig, evaluate, train
    from hsr.rl.config import RECIPES
    from hsr.sim import NavEnv

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--recipes", default="reproduce-v1,fast")
    ap.add_argument("--seeds", default="0,1,2")
    ap.add_argument("--sensor", default="laser")
    ap.add_argument("--steps", type=int, default=100_000)
    ap.add_argument("--out", type=Path, required=True, help="JSON result file (updated after each run)")
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    results = json.loads(args.out.read_text()) if args.out.exists() else {"runs": []}
    done = {(r["recipe"], r["seed"]) for r in results["runs"]}

    def make():
        return NavEnv(sensor=args.sensor, layout="paper", estimator="reproject")

    for name in args.recipes.split(","):
        for seed in (int(s) for s in args.seeds.split(",")):
            if (name, seed) in done:
                continue
            config = DDQNConfig.from_dict({**DDQNConfig().to_dict(), **RECIPES[name], "seed": seed})
            with tempfile.TemporaryDirectory() as out:
                t, c = time.perf_counter(), time.process_time()
                train(make, args.steps, out, config, checkpoint_every=10**9, progress=False)
                wall, cpu = time.perf_counter() - t, time.process_time() - c
                report = evaluate(Path(out) / "policy.pt", make, minutes=5.0, repeats=5, seed=0)
            run = {
                "recipe": name,
                "seed": seed,
                "sensor": args.sensor,
                "steps": args.steps,
                "config": config.to_dict(),
                "train_wall_s": round(wall, 1),
                "train_cpu_s": round(cpu, 1),
                "load_average": round(os.getloadavg()[0], 1),
                "repeats": [r["success"] for r in report["repeats"]],
                "median_success": report["median_success"],
            }
            results["runs"].append(run)
            by = {}
            for r in results["runs"]:
                by.setdefault(r["recipe"], []).append(r["median_success"])
            results["summary"] = {
                k: {"seeds": len(v), "per_seed_median": v, "median_over_seeds": statistics.median(v)}
                for k, v in by.items()
            }
            atomic_write(args.out, lambda tmp: Path(tmp).write_text(json.dumps(results, indent=2)))
            print(
                f"{name} seed {seed}: median success {run['median_success']:.1%} "
                f"(train {wall:.0f} s wall, {cpu:.0f} s CPU)",
                flush=True,
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
