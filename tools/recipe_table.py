"""The recipe comparison table of docs/results/recipes/README.md (docs/rl.md links it), from the
committed `hsr reproduce` outputs: docs/results/recipes/TAG (evaluation seed 0, the reported
one) and docs/results/recipes/validation/TAG (evaluation seed 1, on which the recipe was
chosen). The recipe's settings come from each folder's results.json (its protocol), the
paired differences from its versus.md.

    python tools/recipe_table.py
"""

from __future__ import annotations

import json
import re
from pathlib import Path

from hsr.reproduce import Protocol
from hsr.rl.agent import updates_due

ROOT = Path(__file__).resolve().parent.parent / "docs" / "results" / "recipes"
#: the folders, in the table's order (TAG of ROOT/TAG and ROOT/validation/TAG)
TAGS = (
    "reproduce-v1-laser",
    "reproduce-v1-144k-laser",
    "reproduce-v1-rs001-laser",
    "reproduce-v1-lr5-laser",
    "reproduce-v1-lr2-laser",
    "reproduce-v1-h512-laser",
    "reproduce-v1-db1-laser",
    "fast-laser",
    "fast-t2000-laser",
    "lean-laser",
    "fast32-laser",
    "fast16-200k-laser",
    "fast16-laser",
)
_VERSUS = re.compile(r"\| laser \| laser \| 5 min \| ([-+\d.]+) \| \[([-+\d]+), ([-+\d]+)\]")


def _pct(x: float) -> str:
    return f"{100 * x:.1f}"


def cell(folder: Path) -> dict | None:
    """The laser's own-policy cell of one output folder, or None where it was not run."""
    path = folder / "results.json"
    if not path.exists():
        return None
    res = json.loads(path.read_text())
    t = res["transfer"]["laser"]["laser"]
    versus = "–"
    if (folder / "versus.md").exists():
        m = _VERSUS.search((folder / "versus.md").read_text())
        if m:
            versus = f"{float(m.group(1)):+.1f} [{m.group(2)}, {m.group(3)}]".replace("-", "−")
    return {
        "protocol": res["protocol"],
        "per_seed": " / ".join(_pct(x) for x in t["per_seed"]),
        "median": _pct(t["median"]),
        "iqm": f"{_pct(t['iqm'])} [{_pct(t['ci'][0])}, {_pct(t['ci'][1])}]",
        "versus": versus,
    }


def describe(protocol: dict) -> tuple[str, int, int]:
    """(name, replayed transitions per environment step, gradient updates in training)."""
    pr = Protocol(recipe=protocol["recipe"], ddqn=protocol.get("ddqn") or {}, train_steps=protocol["train_steps"])
    cfg = pr.config(0)
    name = f"`{protocol['recipe']}`"
    extra = [f"{k} {v}" for k, v in (protocol.get("ddqn") or {}).items()]
    extra += [f"reward {k} {v:g}" for k, v in (protocol.get("reward") or {}).items()]
    if protocol["train_steps"] != 100_000:
        extra.append(f"{protocol['train_steps']:,} steps")
    if extra:
        name += ", " + ", ".join(extra)
    updates = updates_due(protocol["train_steps"], cfg["learning_starts"], cfg["replay_ratio"])
    return name, round(cfg["replay_ratio"] * cfg["batch_size"]), updates


def main() -> int:
    print(
        "| recipe | replayed per env step | gradient updates | eval seed 0: per-seed medians (%) "
        "| median | IQM [95 % CI] | minus `reproduce-v1`, paired | eval seed 1 (validation): median "
        "| IQM [95 % CI] | minus `reproduce-v1`, paired |"
    )
    print("|---|---:|---:|---|---:|---|---|---:|---|---|")
    for tag in TAGS:
        test, val = cell(ROOT / tag), cell(ROOT / "validation" / tag)
        if test is None and val is None:
            continue
        name, replayed, updates = describe((test or val)["protocol"])
        t = [test[k] for k in ("per_seed", "median", "iqm", "versus")] if test else ["not run", "–", "–", "–"]
        v = [val[k] for k in ("median", "iqm", "versus")] if val else ["not run", "–", "–"]
        print(f"| {name} | {replayed} | {updates:,} | " + " | ".join(t + v) + " |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
