"""Table 3 with the other estimator, beside the headline's: the tables of docs/results'
discussion ("The paper's estimator against `reproject`"), printed from the committed
`hsr reproduce` outputs.

    python tools/estimator_table.py [--base docs/results] [--other docs/results/reproject]

--other must have been written with ``--versus`` pointing at --base (its results.json then
holds the paired differences, repeat r of training seed k of each run on the same goal
sequence). Prints two markdown tables in Table 3's shape: --other's median over seeds /
IQM [95 % CI], and the paired IQM difference --other minus --base with its 95 % CI
(* = the interval excludes 0). Cells whose jobs both runs share (the laser's own policy; the
rig's, whose estimator never runs) are marked "shared".
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from hsr.reproduce.report import _TABLE3_HEADERS, TABLE3_COLUMNS, _base, excludes_zero, table3_rows

ROOT = Path(__file__).resolve().parent.parent / "docs" / "results"

#: Table 3 column stem -> (policy, test) of its cells; None = the sensor's own policy
_COLUMN_CELL = {
    "own_5min": (None, "5min"),
    "load360_5min": ("camera360", "5min"),
    "load90_5min": ("camera90", "5min"),
    "load360_60min": ("camera360", "60min"),
    "load90_60min": ("camera90", "60min"),
}


def _pct(x: float) -> str:
    return f"{100 * x:.0f}"


def _signed(x: float) -> str:
    return f"{100 * x:+.1f}".replace("-", "−")


def load(folder: Path) -> dict:
    path = folder / "results.json"
    if not path.is_file():
        raise SystemExit(f"{path}: no results.json (run hsr reproduce --out {folder} first)")
    return json.loads(path.read_text())


def tables(base: dict, other: dict) -> list[str]:
    versus = other.get("versus") or {}
    if not versus.get("cells"):
        raise SystemExit("--other has no paired differences: write it with --versus pointing at --base")
    paired = {(c["policy"], c["sensor"], c["test"]): c for c in versus["cells"]}
    header = "| sensor | " + " | ".join(_TABLE3_HEADERS) + " |"
    rule = "|---" * (len(_TABLE3_HEADERS) + 1) + "|"
    stats, diffs = [header, rule], [header, rule]
    base_rows = {r["sensor"]: r for r in table3_rows(base)}
    for row in table3_rows(other):
        sensor, s_cells, d_cells = row["sensor"], [], []
        for column in TABLE3_COLUMNS:
            stem = _base(column)
            median, iqm, ci = row[column], row[f"{stem}_iqm"], row[f"{stem}_ci"]
            if median is None or iqm is None:
                s_cells.append("–")
                d_cells.append("–")
                continue
            s_cells.append(f"{_pct(median)} / {_pct(iqm)} [{_pct(ci[0])}, {_pct(ci[1])}]")
            policy, test = _COLUMN_CELL[stem]
            c = paired.get((policy or sensor, sensor, test))
            b = base_rows.get(sensor, {})
            same = b.get(f"{stem}_seeds") == row[f"{stem}_seeds"]
            if same and (c is None or c["diff"] == 0):  # versus.md leaves the laser's own cell out
                d_cells.append("shared")
            elif c is None or c.get("ci") is None:
                d_cells.append("–")
            else:
                lo, hi = c["ci"]
                mark = " *" if excludes_zero((lo, hi)) else ""
                whole = [f"{100 * v:+.0f}".replace("-", "−") for v in (lo, hi)]  # as versus.md
                d_cells.append(f"{_signed(c['diff'])} [{whole[0]}, {whole[1]}]{mark}")
        stats.append(f"| {sensor} | " + " | ".join(s_cells) + " |")
        diffs.append(f"| {sensor} | " + " | ".join(d_cells) + " |")
    return stats, diffs


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--base", type=Path, default=ROOT, help="the headline's output folder")
    ap.add_argument("--other", type=Path, default=ROOT / "reproject", help="the other estimator's folder")
    args = ap.parse_args(argv)
    stats, diffs = tables(load(args.base), load(args.other))
    est = load(args.other)["protocol"]["estimator"]
    print(f"Estimator `{est}`: median over seeds / IQM [95 % CI] (%)\n")
    print("\n".join(stats))
    print(f"\n`{est}` minus `{load(args.base)['protocol']['estimator']}`, paired IQM difference [95 % CI] (points)\n")
    print("\n".join(diffs))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
