"""Table 3 with the other estimator, beside the headline's: the tables of docs/results'
discussion ("The paper's estimator against `reproject`"), printed from the committed
`hsr reproduce` outputs.

    python tools/estimator_table.py [--base docs/results] [--other docs/results/reproject]

--other must have been written with ``--versus`` pointing at --base (its results.json then
holds the paired differences, repeat r of training seed k of each run on the same goal
sequence). Prints two markdown tables in Table 3's shape: --other's median over seeds /
IQM [95 % CI], and the paired IQM difference --other minus --base with its 95 % CI
(* = the interval excludes 0). Cells whose jobs both runs share (the laser's own policy; the
rig's, whose estimator never runs) are marked "shared". Writes nothing (docs/results/
discussion.md holds the tables as printed, tests/test_docs_tables.py checks it).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from hsr.reproduce import report

ROOT = Path(__file__).resolve().parent.parent / "docs" / "results"
#: a results block -> the test name of versus cells
_TEST = {"transfer": "5min", "finetune": "60min"}


def load(folder: Path) -> dict:
    path = folder / "results.json"
    if not path.is_file():
        raise SystemExit(f"{path}: no results.json (run hsr reproduce --out {folder} first)")
    return json.loads(path.read_text())


def tables(base: dict, other: dict) -> tuple[list[str], list[str]]:
    """(--other's Table 3, its paired difference to --base), as markdown lines."""
    versus = other.get("versus") or {}
    if not versus.get("cells"):
        raise SystemExit("--other has no paired differences: write it with --versus pointing at --base")
    paired = {(c["policy"], c["sensor"], c["test"]): c for c in versus["cells"]}
    base_rows = {r["sensor"]: r for r in report.table3_rows(base)}
    stats, diffs = [], []
    for row in report.table3_rows(other):
        sensor, s_cells, d_cells = row["sensor"], [], []
        for column, (policy, block) in zip(report.TABLE3_COLUMNS, report.TABLE3_CELLS):
            stem = report._base(column)
            median, iqm, ci = row[column], row[f"{stem}_iqm"], row[f"{stem}_ci"]
            if median is None or iqm is None:
                s_cells.append("–")
                d_cells.append("–")
                continue
            s_cells.append(f"{report._percent(median)} / {report._percent(iqm)} {report._interval(ci)}")
            c = paired.get((policy or sensor, sensor, _TEST[block]))
            same = base_rows.get(sensor, {}).get(f"{stem}_seeds") == row[f"{stem}_seeds"]
            if same and (c is None or c["diff"] == 0):  # versus.md leaves the laser's own cell out
                d_cells.append("shared")
            elif c is None or c.get("ci") is None:
                d_cells.append("–")
            else:
                mark = " *" if report.excludes_zero(c["ci"]) else ""
                d_cells.append(f"{100 * c['diff']:+.1f} {report._interval(tuple(c['ci']), signed=True)}{mark}")
        stats.append([sensor, *s_cells])
        diffs.append([sensor, *d_cells])
    header = ["sensor", *report._TABLE3_HEADERS]
    return report._md_table(header, stats), report._md_table(header, diffs)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--base", type=Path, default=ROOT, help="the headline's output folder")
    ap.add_argument("--other", type=Path, default=ROOT / "reproject", help="the other estimator's folder")
    args = ap.parse_args(argv)
    base, other = load(args.base), load(args.other)
    stats, diffs = tables(base, other)
    est = other["protocol"]["estimator"]
    print(f"Estimator `{est}`: median over seeds / IQM [95 % CI] (%)\n")
    print("\n".join(stats))
    print(f"\n`{est}` minus `{base['protocol']['estimator']}`, paired IQM difference [95 % CI] (points)\n")
    print("\n".join(diffs))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
