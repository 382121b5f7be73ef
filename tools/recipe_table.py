"""The recipe comparison table of docs/results/recipes/README.md (docs/rl.md links it), from the
committed `hsr reproduce` outputs: docs/results/recipes/TAG (evaluation seed 0, the reported
one), docs/results/recipes/validation/TAG (evaluation seed 1) and
docs/results/recipes/validation2/TAG (evaluation seed 2). Recipes are chosen on the
validation seeds, 1 and 2 pooled: each training seed's 5 repeats on seed 1 and 5 on seed 2
form one stratum of 10 runs. The recipe's settings come from each folder's results.json (its
protocol); every IQM, interval and paired difference is computed here from the runs in the
results.json files, with hsr.stats (the functions versus.md uses).

    python tools/recipe_table.py
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from hsr import stats
from hsr.reproduce import Protocol
from hsr.rl.agent import updates_due

ROOT = Path(__file__).resolve().parent.parent / "docs" / "results" / "recipes"
#: the validation folders, by evaluation seed (the reported seed 0's folders are ROOT/TAG)
VALIDATION = {1: ROOT / "validation", 2: ROOT / "validation2"}
#: the recipe every row is paired against
BASELINE = "reproduce-v1-laser"
#: the folders, in the table's order (TAG of ROOT/TAG and of each validation folder)
TAGS = (
    "reproduce-v1-laser",
    "reproduce-v1-144k-laser",
    "reproduce-v1-rs001-laser",
    "reproduce-v1-lr5-laser",
    "reproduce-v1-lr2-laser",
    "reproduce-v1-h512-laser",
    "reproduce-v1-db1-laser",
    "reproduce-v1-eps01-laser",
    "reproduce-v1-n3-laser",
    "reproduce-v1-polyak-laser",
    "reproduce-v1-sel10k-laser",
    "fast-laser",
    "fast-t2000-laser",
    "fast-sel10k-laser",
    "lean-laser",
    "fast32-laser",
    "fast16-200k-laser",
    "fast16-laser",
)


def _pct(x: float) -> str:
    return f"{100 * x:.1f}"


def _signed(d: dict) -> str:
    lo, hi = d["ci"]
    return f"{100 * d['diff']:+.1f} [{100 * lo:+.0f}, {100 * hi:+.0f}]".replace("-", "−")


def laser_cell(folder: Path) -> dict | None:
    """The laser's own-policy cell of one output folder with its protocol, or None where it
    was not run."""
    path = folder / "results.json"
    if not path.exists():
        return None
    res = json.loads(path.read_text())
    return {"protocol": res["protocol"], **res["transfer"]["laser"]["laser"]}


def pooled(cells: list[dict]) -> list[list[float]]:
    """The runs of several evaluation seeds' cells, joined per training seed (the strata)."""
    seeds = cells[0]["seeds"]
    if any(c["seeds"] != seeds for c in cells):
        raise ValueError(f"cannot pool cells of different training seeds: {[c['seeds'] for c in cells]}")
    return [sum((c["runs"][k] for c in cells), []) for k in range(len(seeds))]


def describe(protocol: dict) -> tuple[str, int, int]:
    """(name, replayed transitions per environment step, gradient updates in training)."""
    pr = Protocol(recipe=protocol["recipe"], ddqn=protocol.get("ddqn") or {}, train_steps=protocol["train_steps"])
    cfg = pr.config(0)
    name = f"`{protocol['recipe']}`"
    extra = [f"{k} {v}" for k, v in (protocol.get("ddqn") or {}).items()]
    extra += [f"reward {k} {v:g}" for k, v in (protocol.get("reward") or {}).items()]
    if protocol.get("select_every"):
        extra.append(f"best greedy policy of every {protocol['select_every']:,} steps")
    if protocol["train_steps"] != 100_000:
        extra.append(f"{protocol['train_steps']:,} steps")
    if extra:
        name += ", " + ", ".join(extra)
    updates = updates_due(protocol["train_steps"], cfg["learning_starts"], cfg["replay_ratio"])
    return name, round(cfg["replay_ratio"] * cfg["batch_size"]), updates


def reported(tag: str, base: dict | None) -> list[str]:
    """The evaluation seed 0 columns: per-seed medians, median, IQM [CI], paired difference."""
    c = laser_cell(ROOT / tag)
    if c is None:
        return ["not run", "–", "–", "–"]
    versus = "–" if tag == BASELINE or base is None else _signed(stats.paired_difference(c["runs"], base["runs"]))
    iqm = f"{_pct(c['iqm'])} [{_pct(c['ci'][0])}, {_pct(c['ci'][1])}]"
    return [" / ".join(_pct(x) for x in c["per_seed"]), _pct(c["median"]), iqm, versus]


def validation(tag: str, base: dict[int, dict]) -> list[str]:
    """The validation columns: the median on each validation seed, and over the seeds that
    were run (all of them for the choice), the pooled IQM [CI] and paired difference."""
    cells = {s: laser_cell(folder / tag) for s, folder in VALIDATION.items()}
    run = [s for s, c in cells.items() if c is not None]
    if not run:
        return ["not run", "–", "–"]
    medians = " / ".join(_pct(cells[s]["median"]) if cells[s] else "–" for s in VALIDATION)
    runs = pooled([cells[s] for s in run])
    summary = stats.summary(runs)
    iqm = f"{_pct(summary['iqm'])} [{_pct(summary['ci'][0])}, {_pct(summary['ci'][1])}]"
    if len(run) < len(VALIDATION):
        iqm += f" (seed {', '.join(map(str, run))} only)"
    versus = "–"
    if tag != BASELINE and all(s in base for s in run):
        versus = _signed(stats.paired_difference(runs, pooled([base[s] for s in run])))
    return [medians, iqm, versus]


def main(argv: list[str] | None = None) -> int:
    argparse.ArgumentParser(description="the recipe table of docs/results/recipes/README.md").parse_args(argv)
    base0 = laser_cell(ROOT / BASELINE)
    base = {s: c for s, folder in VALIDATION.items() if (c := laser_cell(folder / BASELINE)) is not None}
    seeds = " / ".join(map(str, VALIDATION))
    print(
        "| recipe | replayed per env step | gradient updates | eval seed 0: per-seed medians (%) "
        "| median | IQM [95 % CI] | minus `reproduce-v1`, paired "
        f"| validation, eval seeds {seeds}: median | pooled IQM [95 % CI] | pooled minus `reproduce-v1`, paired |"
    )
    print("|---|---:|---:|---|---:|---|---|---|---|---|")
    for tag in TAGS:
        found = [c for c in [laser_cell(ROOT / tag)] + [laser_cell(f / tag) for f in VALIDATION.values()] if c]
        if not found:
            continue
        name, replayed, updates = describe(found[0]["protocol"])
        cols = reported(tag, base0) + validation(tag, base)
        print(f"| {name} | {replayed} | {updates:,} | " + " | ".join(cols) + " |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
