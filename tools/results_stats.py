"""The statistics of hsr.stats on a results.json of ``hsr reproduce``, any schema it reads.

    python tools/results_stats.py docs/results/results.json [docs/results/aligned/results.json]
    python tools/results_stats.py --pair FILE:BLOCK:POLICY:SENSOR FILE:BLOCK:POLICY:SENSOR
    python tools/results_stats.py --render docs/results docs/results/reproject ...

Prints how many of Table 3's distinct cells with a paper value are at or above it (our median
over seeds against the paper's, both in whole percent as Table 3 prints them; a cell two
columns show, a sensor's own policy and its 90-degree or 360-degree policy, counts once), and
which are below; per sensor, the own policy's median, IQM, repeat-level and seed-level 95 %
CIs beside the paper's Table 3; every family of comparisons (hsr.reproduce.study.families) with
its size and Holm's decisions; and with a second file, that run minus the first on the same
policy and sensor (e.g. the aligned layout against the paper layout), at both levels. A
results file written before the 5-seed protocol has one seed: its cells hold only
``repeats``, and no seed-level interval exists.

``--pair A B``: the difference of any two cells, A minus B, each named
``FILE:BLOCK:POLICY:SENSOR`` (BLOCK ``transfer``: the 5-minute greedy runs, ``finetune``: the
60-minute ones; an own policy is ``transfer:S:S``), e.g. camera120's own policy minus
camera90's: ``--pair docs/results/results.json:transfer:camera120:camera120
docs/results/results.json:transfer:camera90:camera90``. The two cells must pair up (the same
seeds and repeats: the same evaluation seed, stream and protocol); ``--unpaired`` compares
cells of different streams (a fine-tuning against a 5-minute run on stream version 2).

``--render DIR ...``: rewrite every output of each finished run in DIR (``hsr reproduce``'s or
its ablation's) from its results.json alone, with the statistics of the current schema
(hsr.reproduce.study.rerender): no job runs and no cache is read.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from hsr import stats
from hsr.reproduce import study
from hsr.reproduce.report import PAPER_TABLE3, TABLE3_CELLS, TABLE3_COLUMNS, table3_rows


def _runs(cell: dict) -> list[list[float]]:
    return cell.get("runs") or [cell["repeats"]]


def _ci(ci, signed: bool = True) -> str:
    fmt = "{:+.1f}" if signed else "{:.1f}"
    return "[–]" if ci is None else "[" + fmt.format(100 * ci[0]) + ", " + fmt.format(100 * ci[1]) + "]"


def _seed(sl: dict | None, signed: bool = True) -> str:
    if not sl:
        return "seed-level [–]"
    return f"seed-level {_ci(sl['ci'], signed)} ({sl['method']})"


def _pair(a: dict, b: dict, label: str, paired: bool = True) -> None:
    ra, rb = _runs(a), _runs(b)
    d = stats.paired_difference(ra, rb, paired=paired)
    sl = stats.paired_seed_level(ra, rb, paired_repeats=paired) if len(ra) > 1 else None
    p = f"  p {sl['p']:.4f}" if sl else ""
    print(
        f"  {label:32s} {100 * d['diff']:+6.1f}  repeat-level {_ci(d['ci'])}  {_seed(sl)}{p}"
        f"  mean difference {100 * d['mean_diff']:+.1f}"
    )


def cell(spec: str) -> dict:
    """The cell ``FILE:BLOCK:POLICY:SENSOR`` names (ValueError naming what is missing)."""
    parts = spec.rsplit(":", 3)
    if len(parts) != 4 or not all(parts):
        raise ValueError(f"a cell is FILE:BLOCK:POLICY:SENSOR, got {spec!r}")
    path, block, policy, sensor = parts
    r = study.read_results(path)
    if block not in ("transfer", "finetune") or block not in r:
        raise ValueError(f"{spec!r}: BLOCK must be transfer or finetune, and in {path}")
    if policy not in r[block] or sensor not in r[block][policy]:
        raise ValueError(f"{spec!r}: {path} has no {block} cell for the {policy} policy on {sensor}")
    return r[block][policy][sensor]


def paper_cells(results: dict) -> tuple[int, list[str]]:
    """(how many distinct Table 3 cells with a paper value our median meets or passes, the
    cells below it as "sensor column"), comparing whole percents as Table 3 prints them. A cell
    that two columns show (a sensor's own policy and its 90- or 360-degree policy) counts once,
    named by its first column."""
    met, below, seen = 0, [], set()
    for row in table3_rows(results):
        for c, (policy, block) in zip(TABLE3_COLUMNS, TABLE3_CELLS):
            ours, paper = row[c], row["paper_" + c]
            key = (block, policy or row["sensor"], row["sensor"])
            if paper is None or ours is None or key in seen:
                continue
            seen.add(key)
            if round(100 * ours) >= round(100 * paper):
                met += 1
            else:
                below.append(f"{row['sensor']} {c.removesuffix('_median')}")
    return met, below


def _families(r: dict) -> None:
    for f in study.families(r):
        print(
            f"family {f['name']}: {f['size']} comparisons; Holm at {100 * f['alpha']:.0f} %: "
            f"{f['established']} established ({f['above']} above 0, {f['below']} below)"
        )
        for m in f["members"]:
            if m["established"]:
                print(
                    f"  {m['label']:60s} {100 * m['estimate']:+6.1f} {_seed(m['seed_level'])}  Holm p {m['p_holm']:.4f}"
                )


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("results", nargs="?")
    ap.add_argument("other", nargs="?", help="a second results.json: its cells minus the first's")
    ap.add_argument("--pair", nargs=2, metavar="FILE:BLOCK:POLICY:SENSOR", help="only A minus B")
    ap.add_argument("--unpaired", action="store_true", help="--pair: the repeats are not paired")
    ap.add_argument("--render", nargs="+", metavar="DIR", help="rewrite these runs' outputs from results.json")
    args = ap.parse_args(argv)
    if args.render:
        if args.results or args.pair:
            ap.error("--render takes only folders")
        from hsr.reproduce.ablation import rerender_ablation

        for folder in args.render:
            try:
                is_ablation = study.read_results(Path(folder) / "results.json", "ablation")
            except ValueError:
                is_ablation = None
            try:
                (rerender_ablation if is_ablation else study.rerender)(folder)
            except ValueError as e:
                ap.error(f"--render: {e}")
            print(f"rendered {folder}")
        return 0
    if args.pair:
        if args.results:
            ap.error("--pair takes its cells' files in its own arguments, not a results file")
        try:
            a, b = (cell(spec) for spec in args.pair)
            _pair(a, b, f"{args.pair[0]} minus {args.pair[1]}", paired=not args.unpaired)
        except ValueError as e:
            ap.error(f"--pair: {e}")
        return 0
    if not args.results:
        ap.error("a results.json, or --pair, or --render")
    try:
        r = study.upgrade(study.read_results(args.results))
    except ValueError as e:
        ap.error(str(e))
    t = r["transfer"]
    met, below = paper_cells(r)
    print(
        f"Table 3 distinct cells at or above the paper: {met} of {met + len(below)}; below: {', '.join(below) or 'none'}"
    )
    print("own policy, 5 min: median, IQM, repeat-level and seed-level 95 % CIs, paper; IQM minus paper")
    for s in r["sensors"]:
        su = stats.summary(_runs(t[s][s]))
        paper = PAPER_TABLE3.get(s, (None,))[0]
        sl = su["seed_level"]
        line = (
            f"  {s:10s} median {100 * su['median']:5.1f}  IQM {100 * su['iqm']:5.1f} "
            f"repeat-level {_ci(su['ci'], signed=False)} {_seed(sl, signed=False)}"
        )
        if paper is not None:
            line += f"  paper {paper}  {100 * su['iqm'] - paper:+.1f}"
        print(line)
    _families(r)
    if args.other:
        try:
            o = study.upgrade(study.read_results(args.other))["transfer"]
        except ValueError as e:
            ap.error(str(e))
        print(f"{args.other} minus {args.results}, same policy sensor and sensor, 5 min")
        for ps in t:
            for s in r["sensors"]:
                if ps in o and s in o[ps]:
                    _pair(o[ps][s], t[ps][s], f"{ps} on {s}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
