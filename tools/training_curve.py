"""The training curve of a run: success rate, goals and collisions per block of steps.

    python tools/training_curve.py runs/laser/metrics.csv [--block 25000] [--markdown]

Reads ``metrics.csv`` written by ``hsr train``; prints, for each block of environment
steps, the goals, the collisions, the success rate goals/(goals+collisions) and the epsilon
at the block's end (``--markdown``: as a markdown table), plus per-goal totals (the paper's
Fig. 9) with ``--per-goal``. Writes nothing.
"""

from __future__ import annotations

import argparse
import csv


def blocks(rows: list[dict], block: int) -> list[dict]:
    """The metrics rows (one per episode) summed per ``block`` environment steps, each with its
    success rate."""
    out, cur, start = [], None, 0
    for r in rows:
        step = int(r["step"])
        if cur is None or step > start + block:
            if cur is not None:
                out.append(cur)
            start = (step - 1) // block * block
            cur = {"from": start, "to": start + block, "goals": 0, "collisions": 0, "episodes": 0}
        cur["goals"] += int(r["goals"])
        cur["collisions"] += int(r["collisions"])
        cur["episodes"] += 1
        cur["epsilon"] = float(r["epsilon"])
        cur["wall_s"] = float(r["wall_s"])
    if cur is not None:
        out.append(cur)
    for b in out:
        n = b["goals"] + b["collisions"]
        b["success"] = b["goals"] / n if n else 0.0
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("metrics")
    ap.add_argument("--block", type=int, default=25_000, help="steps per row")
    ap.add_argument("--markdown", action="store_true")
    ap.add_argument("--per-goal", action="store_true")
    args = ap.parse_args(argv)
    with open(args.metrics, newline="") as f:
        rows = list(csv.DictReader(f))
    if args.markdown:
        print("| steps | episodes | goals | collisions | success | epsilon | wall time |")
        print("|---|---|---|---|---|---|---|")
    for b in blocks(rows, args.block):
        cells = (
            f"{b['from'] // 1000}k-{b['to'] // 1000}k",
            b["episodes"],
            b["goals"],
            b["collisions"],
            f"{b['success']:.1%}",
            f"{b['epsilon']:.2f}",
            f"{b['wall_s'] / 60:.1f} min",
        )
        print("| " + " | ".join(map(str, cells)) + " |" if args.markdown else "  ".join(f"{c:>10}" for c in cells))
    if args.per_goal and rows:
        n_goals = sum(1 for k in rows[0] if k.endswith("_success"))
        print("goal  successes  collisions")
        for k in range(n_goals):
            s = sum(int(r[f"goal{k}_success"]) for r in rows)
            c = sum(int(r[f"goal{k}_collision"]) for r in rows)
            print(f"{k:>4}  {s:>9}  {c:>10}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
