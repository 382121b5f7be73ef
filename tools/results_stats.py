"""The statistics of hsr.stats on a results.json of ``hsr reproduce``, old or new schema.

    python tools/results_stats.py docs/results/results.json [docs/results/aligned/results.json]
    python tools/results_stats.py --pair FILE:BLOCK:POLICY:SENSOR FILE:BLOCK:POLICY:SENSOR

Prints how many of Table 3's cells with a paper value are at or above it (our median over
seeds against the paper's, both in whole percent as Table 3 prints them), and which are below;
per sensor, the own policy's median, IQM and 95 % CI beside the paper's Table 3; the
paired difference (IQM(A) - IQM(B), its CI) of every loaded policy against each sensor's own
policy, greedy and fine-tuned; and with a second file, that run minus the first on the same
policy and sensor (e.g. the aligned layout against the paper layout). A results file written
before the 5-seed protocol has one seed: its cells hold only ``repeats``.

``--pair A B``: the paired difference of any two cells, A minus B, each named
``FILE:BLOCK:POLICY:SENSOR`` (BLOCK ``transfer``: the 5-minute greedy runs, ``finetune``: the
60-minute ones; an own policy is ``transfer:S:S``), e.g. camera120's own policy minus
camera90's: ``--pair docs/results/results.json:transfer:camera120:camera120
docs/results/results.json:transfer:camera90:camera90``. The two cells must pair up (the same
seeds and repeats: the same evaluation seed and protocol).
"""

from __future__ import annotations

import argparse
import json

from hsr import stats
from hsr.reproduce.report import PAPER_TABLE3, TABLE3_COLUMNS, table3_rows


def _runs(cell: dict) -> list[list[float]]:
    return cell.get("runs") or [cell["repeats"]]


def _ci(ci, signed: bool = True) -> str:
    fmt = "{:+.1f}" if signed else "{:.1f}"
    return "[–]" if ci is None else "[" + fmt.format(100 * ci[0]) + ", " + fmt.format(100 * ci[1]) + "]"


def _pair(a: dict, b: dict, label: str) -> None:
    d = stats.paired_difference(_runs(a), _runs(b))
    flag = "  (CI excludes 0)" if d["ci"] and (d["ci"][0] > 0 or d["ci"][1] < 0) else ""
    print(f"  {label:32s} {100 * d['diff']:+6.1f} {_ci(d['ci'])}  mean of pairs {100 * d['mean_diff']:+.1f}{flag}")


def cell(spec: str) -> dict:
    """The cell ``FILE:BLOCK:POLICY:SENSOR`` names (ValueError naming what is missing)."""
    parts = spec.rsplit(":", 3)
    if len(parts) != 4 or not all(parts):
        raise ValueError(f"a cell is FILE:BLOCK:POLICY:SENSOR, got {spec!r}")
    path, block, policy, sensor = parts
    with open(path) as f:
        r = json.load(f)
    if block not in ("transfer", "finetune") or block not in r:
        raise ValueError(f"{spec!r}: BLOCK must be transfer or finetune, and in {path}")
    if policy not in r[block] or sensor not in r[block][policy]:
        raise ValueError(f"{spec!r}: {path} has no {block} cell for the {policy} policy on {sensor}")
    return r[block][policy][sensor]


def paper_cells(results: dict) -> tuple[int, list[str]]:
    """(how many Table 3 cells with a paper value our median meets or passes, the cells below
    it as "sensor column"), comparing whole percents as Table 3 prints them."""
    met, below = 0, []
    for row in table3_rows(results):
        for c in TABLE3_COLUMNS:
            ours, paper = row[c], row["paper_" + c]
            if paper is None or ours is None:
                continue
            if round(100 * ours) >= round(100 * paper):
                met += 1
            else:
                below.append(f"{row['sensor']} {c.removesuffix('_median')}")
    return met, below


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("results", nargs="?")
    ap.add_argument("other", nargs="?", help="a second results.json: its cells minus the first's")
    ap.add_argument("--pair", nargs=2, metavar="FILE:BLOCK:POLICY:SENSOR", help="only A minus B, paired")
    args = ap.parse_args(argv)
    if args.pair:
        if args.results:
            ap.error("--pair takes its cells' files in its own arguments, not a results file")
        try:
            a, b = (cell(spec) for spec in args.pair)
            _pair(a, b, f"{args.pair[0]} minus {args.pair[1]}")
        except (OSError, ValueError) as e:
            ap.error(f"--pair: {e}")
        return 0
    if not args.results:
        ap.error("a results.json, or --pair")
    with open(args.results) as f:
        r = json.load(f)
    t, ft = r["transfer"], r.get("finetune", {})
    met, below = paper_cells(r)
    print(f"Table 3 cells at or above the paper: {met} of {met + len(below)}; below: {', '.join(below) or 'none'}")
    print("own policy, 5 min: median, IQM [95 % CI], paper; IQM minus paper [CI shifted]")
    for s in r["sensors"]:
        su = stats.summary(_runs(t[s][s]))
        paper = PAPER_TABLE3.get(s, (None,))[0]
        line = f"  {s:10s} median {100 * su['median']:5.1f}  IQM {100 * su['iqm']:5.1f} {_ci(su['ci'], signed=False)}"
        if paper is not None and su["ci"]:
            line += (
                f"  paper {paper}  {100 * su['iqm'] - paper:+.1f} "
                f"[{100 * su['ci'][0] - paper:+.1f}, {100 * su['ci'][1] - paper:+.1f}]"
            )
        print(line)
    print("loaded policy minus the sensor's own policy (points), paired on the evaluation seeds")
    for block, kind in ((t, "5 min"), (ft, "60 min fine-tuned")):
        for ps in block:
            for s in r["sensors"]:
                if s != ps and s in block[ps]:
                    _pair(block[ps][s], t[s][s], f"{ps} on {s}, {kind}")
    if args.other:
        with open(args.other) as f:
            o = json.load(f)["transfer"]
        print(f"{args.other} minus {args.results}, same policy sensor and sensor, 5 min")
        for ps in t:
            for s in r["sensors"]:
                if ps in o and s in o[ps]:
                    _pair(o[ps][s], t[ps][s], f"{ps} on {s}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
