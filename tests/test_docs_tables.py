"""The tables the docs quote are the ones the tools print from the committed results ("every
number has its source"): tools/recipe_table.py's in docs/results/recipes/README.md,
tools/estimator_table.py's in docs/results/discussion.md. A result folder changed without
regenerating the docs (or the other way round) fails here."""

from __future__ import annotations

import contextlib
import io
import runpy
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))
from references import iqm_by_hand  # noqa: E402


def printed_tables(tool: str) -> list[str]:
    """The markdown tables (runs of lines starting with "|") that ``tools/TOOL`` prints."""
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        module = runpy.run_path(str(ROOT / "tools" / tool))
        assert module["main"]([]) == 0
    tables, block = [], []
    for line in out.getvalue().splitlines() + [""]:
        if line.startswith("|"):
            block.append(line)
        elif block:
            tables.append("\n".join(block))
            block = []
    return tables


@pytest.mark.parametrize(
    "tool,doc,count",
    [
        ("recipe_table.py", "docs/results/recipes/README.md", 2),
        ("estimator_table.py", "docs/results/discussion.md", 2),
    ],
)
def test_docs_quote_the_tables_the_tools_print(tool, doc, count):
    tables = printed_tables(tool)
    assert len(tables) == count and all(t.count("\n") >= 3 for t in tables)
    text = (ROOT / doc).read_text()
    for t in tables:
        assert t in text, f"{doc} does not hold this table of tools/{tool} (regenerate it):\n{t}"


@pytest.mark.parametrize("folder", ["docs/results", "docs/results/aligned", "docs/results/ablation"])
def test_result_readmes_hold_their_discussion(folder):
    """hsr reproduce appends a folder's hand-written discussion.md to the README it writes: an
    edit of discussion.md without regenerating the README leaves the README stale."""
    discussion = (ROOT / folder / "discussion.md").read_text().strip()
    assert discussion in (ROOT / folder / "README.md").read_text(), f"regenerate {folder}/README.md"


def paper_cells(folder: str) -> tuple[int, int]:
    """tools/results_stats.py's (cells at or above the paper, cells with a paper value) for a
    result folder's results.json."""
    import json

    tool = runpy.run_path(str(ROOT / "tools" / "results_stats.py"))
    met, below = tool["paper_cells"](json.loads((ROOT / folder / "results.json").read_text()))
    return met, met + len(below)


@pytest.mark.parametrize("folder", ["docs/results", "docs/results/selection", "docs/results/reproject"])
def test_results_stats_counts_the_cells_at_the_paper_as_table3_csv_holds_them(folder):
    """tools/results_stats.py's count of distinct Table 3 cells at or above the paper (quoted in
    docs/results/discussion.md) against the same count made here from the folder's table3.csv,
    in the whole percents Table 3 prints. Two columns show the same cell: a sensor's own policy
    is its 90-degree policy on camera90 and its 360-degree policy on camera360 (5 minutes)."""
    import csv

    at = n = 0
    with open(ROOT / folder / "table3.csv", newline="") as f:
        for row in csv.DictReader(f):
            for key, paper in row.items():
                if not key.startswith("paper_") or not paper:
                    continue
                column = key.removeprefix("paper_")
                duplicate = {"camera90": "load90_5min_median", "camera360": "load360_5min_median"}
                if duplicate.get(row["sensor"]) == column:
                    continue  # the own policy's cell, counted under own_5min_median
                n += 1
                at += round(100 * float(row[column])) >= round(100 * float(paper))
    assert n == 24, f"{folder}/table3.csv: {n} distinct cells with a paper value, not 24"
    assert paper_cells(folder) == (at, n)


def test_discussion_quotes_the_counts_results_stats_prints():
    """docs/results/discussion.md quotes tools/results_stats.py's counts of cells at the paper."""
    counts = {folder: "{} of {}".format(*paper_cells(folder)) for folder in ("docs/results", "docs/results/selection")}
    text = " ".join((ROOT / "docs/results/discussion.md").read_text().split())
    quoted = f"**{counts['docs/results/selection']}** with selection, {counts['docs/results']} here"
    assert quoted in text, f"docs/results/discussion.md should say: {quoted}"


def test_results_stats_pair_prints_a_minus_b_of_the_named_cells(tmp_path, capsys):
    """``tools/results_stats.py --pair A B`` (the discussions' † figures): IQM(A) - IQM(B) of
    the cells it names, against the interquartile mean written out (20 runs: the mean of the
    middle 10 sorted), and a clear error for a cell the file does not hold."""
    import json

    import numpy as np

    rng = np.random.default_rng(3)
    runs = {name: rng.uniform(0.4, 1.0, (5, 4)).round(4).tolist() for name in ("own", "loaded", "tuned")}
    results = {
        "protocol": {},
        "transfer": {"camera90": {"camera90": {"runs": runs["own"]}}, "laser": {"camera90": {"runs": runs["loaded"]}}},
        "finetune": {"laser": {"camera90": {"runs": runs["tuned"]}}},
    }
    path = tmp_path / "results.json"
    path.write_text(json.dumps(results))
    tool = runpy.run_path(str(ROOT / "tools" / "results_stats.py"))

    for a, b in (("finetune:laser", "transfer:camera90"), ("transfer:camera90", "transfer:laser")):
        assert tool["main"](["--pair", f"{path}:{a}:camera90", f"{path}:{b}:camera90"]) == 0
        line = capsys.readouterr().out
        diff = float(line.split("minus")[1].split()[1])
        lo, hi = (float(v) for v in line.split("[")[1].split("]")[0].split(","))
        key = {"finetune:laser": "tuned", "transfer:camera90": "own", "transfer:laser": "loaded"}
        expected = 100 * (iqm_by_hand(runs[key[a]]) - iqm_by_hand(runs[key[b]]))
        assert diff == pytest.approx(expected, abs=0.051)  # printed to 0.1 point
        assert lo <= diff <= hi
    with pytest.raises(SystemExit) as e:
        tool["main"](["--pair", f"{path}:transfer:camera90:camera180", f"{path}:transfer:camera90:camera90"])
    assert e.value.code == 2
    assert "no transfer cell for the camera90 policy on camera180" in capsys.readouterr().err


def readme_results_rows() -> list[str]:
    """README.md's results table, row by row, from docs/results/table3.csv (the source it quotes):
    the own policy's median (ours / the paper's), its IQM with the seed-level 95 % interval, and
    the camera90 policy loaded (ours / the paper's), in percent."""
    import csv

    def pct(x: str) -> str:
        return f"{100 * float(x):.0f}" if x else "–"

    rows = []
    for r in csv.DictReader((ROOT / "docs/results/table3.csv").open()):
        iqm = f"{100 * float(r['own_5min_iqm']):.1f} [{100 * float(r['own_5min_seed_ci_low']):.1f}, {100 * float(r['own_5min_seed_ci_high']):.1f}]"
        own = f"{pct(r['own_5min_median'])} / {pct(r['paper_own_5min_median'])}"
        load = (
            "(own)"
            if r["sensor"] == "camera90"
            else f"{pct(r['load90_5min_median'])} / {pct(r['paper_load90_5min_median'])}"
        )
        rows.append(f"| {r['sensor']} | {own} | {iqm} | {load} |")
    return rows


def test_readme_quotes_table3_and_stays_short():
    text = (ROOT / "README.md").read_text()
    rows = readme_results_rows()
    assert len(rows) == 6
    for row in rows:
        assert row in text, f"README.md's results table is stale against docs/results/table3.csv: {row}"
    assert len(text.splitlines()) <= 150, "README.md is for a newcomer: at most 150 lines"
