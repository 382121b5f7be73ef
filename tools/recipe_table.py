"""The recipe comparison table of docs/results/recipes/README.md (docs/rl.md links it), from the
committed `hsr reproduce` outputs: docs/results/recipes/TAG (evaluation seed 0, the reported
one), docs/results/recipes/validation/TAG (evaluation seed 1) and
docs/results/recipes/validation2/TAG (evaluation seed 2). Recipes are chosen on the
validation seeds, 1 and 2 pooled: each training seed's 5 repeats on seed 1 and 5 on seed 2
form one stratum of 10 runs. The recipe's settings come from each folder's results.json (its
protocol); every IQM, interval and paired difference is computed here from the runs in the
results.json files, with hsr.stats (the functions versus.md uses).

A second table puts the chosen setting on every sensor: docs/results/recipes/SENSOR_TAG-SENSOR
(evaluation seed 0) against the same sensor's own-policy cell of docs/results (Table 3, trained
without it) and the paper's Table 3.

    python tools/recipe_table.py [--baseline TAG]

Prints the two markdown tables (docs/results/recipes/README.md holds them as printed,
tests/test_docs_tables.py checks it); writes nothing.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from hsr import stats
from hsr.names import SENSORS
from hsr.reproduce import Protocol
from hsr.reproduce.report import PAPER_TABLE3

RESULTS = Path(__file__).resolve().parent.parent / "docs" / "results"
ROOT = RESULTS / "recipes"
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
    "reproduce-v1-h128-sel10k-laser",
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
#: the setting the second table puts on every sensor: folders ROOT/f"{SENSOR_TAG}-{sensor}"
SENSOR_TAG = "reproduce-v1-sel10k"


def _pct(x: float) -> str:
    return f"{100 * x:.1f}"


def _with_ci(x: float, ci) -> str:
    """A rate and its 95 % CI, in percent."""
    return f"{_pct(x)} [{_pct(ci[0])}, {_pct(ci[1])}]"


def _iqm_ci(c: dict) -> str:
    return _with_ci(c["iqm"], c["ci"])


def _per_seed(c: dict) -> str:
    return " / ".join(_pct(x) for x in c["per_seed"])


def _signed(d: dict, digits: int = 0) -> str:
    """A paired difference in points: ``diff [lo, hi]``, the bounds to ``digits`` decimals."""
    lo, hi = d["ci"]
    return f"{100 * d['diff']:+.1f} [{100 * lo:+.{digits}f}, {100 * hi:+.{digits}f}]".replace("-", "−")


def own_cell(folder: Path, sensor: str) -> dict | None:
    """``sensor``'s own-policy cell of one output folder, with its protocol and its 60-minute
    precision cell (None where there is none), or None where it was not run."""
    path = folder / "results.json"
    if not path.exists():
        return None
    res = json.loads(path.read_text())
    cell = res["transfer"].get(sensor, {}).get(sensor)
    if cell is None:
        return None
    precision = res.get("precision", {}).get(sensor, {}).get(sensor)
    return {"protocol": res["protocol"], "precision": precision, **cell}


def laser_cell(folder: Path) -> dict | None:
    """The laser's own-policy cell of one output folder, or None where it was not run."""
    return own_cell(folder, "laser")


def pooled(cells: list[dict]) -> list[list[float]]:
    """The runs of several evaluation seeds' cells, joined per training seed (the strata)."""
    seeds = cells[0]["seeds"]
    if any(c["seeds"] != seeds for c in cells):
        raise ValueError(f"cannot pool cells of different training seeds: {[c['seeds'] for c in cells]}")
    return [sum((c["runs"][k] for c in cells), []) for k in range(len(seeds))]


def describe(protocol: dict) -> tuple[str, int, int]:
    """(name, replayed transitions per environment step, gradient updates in training)."""
    from hsr.rl.agent import updates_due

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


def reported(tag: str, base: dict | None, baseline: str) -> list[str]:
    """The evaluation seed 0 columns: per-seed medians, median, IQM [CI], paired difference."""
    c = laser_cell(ROOT / tag)
    if c is None:
        return ["not run", "–", "–", "–"]
    versus = "–" if tag == baseline or base is None else _signed(stats.paired_difference(c["runs"], base["runs"]))
    return [_per_seed(c), _pct(c["median"]), _iqm_ci(c), versus]


def validation(tag: str, base: dict[int, dict], baseline: str) -> list[str]:
    """The validation columns: the median on each validation seed, and over the seeds that
    were run (all of them for the choice), the pooled IQM [CI] and paired difference."""
    cells = {s: laser_cell(folder / tag) for s, folder in VALIDATION.items()}
    run = [s for s, c in cells.items() if c is not None]
    if not run:
        return ["not run", "–", "–"]
    medians = " / ".join(_pct(cells[s]["median"]) if cells[s] else "–" for s in VALIDATION)
    runs = pooled([cells[s] for s in run])
    summary = stats.summary(runs)
    iqm = _iqm_ci(summary)
    if len(run) < len(VALIDATION):
        iqm += f" (seed {', '.join(map(str, run))} only)"
    versus = "–"
    if tag != baseline and all(s in base for s in run):
        versus = _signed(stats.paired_difference(runs, pooled([base[s] for s in run])))
    return [medians, iqm, versus]


def _precision(c: dict) -> str:
    p = c["precision"]
    return "–" if p is None else _with_ci(p["pooled"]["success"], p["pooled"]["ci"])


def sensors_table() -> None:
    """SENSOR_TAG on every sensor against Table 3 (docs/results, the same recipe without it) and
    the paper; the rows whose folder is missing say so."""
    print(
        "| sensor | paper | without: median | IQM [95 % CI] | 60-min precision [95 % CI] "
        "| with: per-seed medians (%) | median | IQM [95 % CI] | 60-min precision [95 % CI] "
        "| with minus without, paired |"
    )
    print("|---|---:|---:|---|---|---|---:|---|---|---|")
    for sensor in SENSORS:
        base, c = own_cell(RESULTS, sensor), own_cell(ROOT / f"{SENSOR_TAG}-{sensor}", sensor)
        paper = PAPER_TABLE3.get(sensor, (None,))[0]
        cols = [sensor, "–" if paper is None else str(paper)]
        cols += [_pct(base["median"]), _iqm_ci(base), _precision(base)] if base else ["not run", "–", "–"]
        if c is None:
            cols += ["not run", "–", "–", "–", "–"]
        else:
            versus = "–" if base is None else _signed(stats.paired_difference(c["runs"], base["runs"]), 1)
            cols += [_per_seed(c), _pct(c["median"]), _iqm_ci(c), _precision(c), versus]
        print("| " + " | ".join(cols) + " |")


def recipes_table(baseline: str) -> None:
    """Every recipe folder that was run: its settings, evaluation seed 0's columns and the
    validation seeds' columns, each paired against ``baseline``."""
    base0 = laser_cell(ROOT / baseline)
    base = {s: c for s, folder in VALIDATION.items() if (c := laser_cell(folder / baseline)) is not None}
    seeds = " / ".join(map(str, VALIDATION))
    versus = "`reproduce-v1`" if baseline == BASELINE else baseline
    print(
        "| recipe | replayed per env step | gradient updates | eval seed 0: per-seed medians (%) "
        f"| median | IQM [95 % CI] | minus {versus}, paired "
        f"| validation, eval seeds {seeds}: median | pooled IQM [95 % CI] | pooled minus {versus}, paired |"
    )
    print("|---|---:|---:|---|---:|---|---|---|---|---|")
    for tag in TAGS:
        found = [c for c in [laser_cell(ROOT / tag)] + [laser_cell(f / tag) for f in VALIDATION.values()] if c]
        if not found:
            continue
        name, replayed, updates = describe(found[0]["protocol"])
        cols = reported(tag, base0, baseline) + validation(tag, base, baseline)
        print(f"| {name} | {replayed} | {updates:,} | " + " | ".join(cols) + " |")


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description="the recipe tables of docs/results/recipes/README.md")
    parser.add_argument(
        "--baseline",
        default=BASELINE,
        choices=TAGS,
        help=f"the folder every row of the first table is paired against (default {BASELINE})",
    )
    return parser.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    recipes_table(parse_args(argv).baseline)
    print()
    sensors_table()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
