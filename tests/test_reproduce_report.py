"""The reproduction report (hsr.reproduce.report): Table 3 picks the right cells next to the
paper's published values, the CSV/markdown files read back to the same numbers, every figure
is a real PNG and is written only when its data exist, partial runs work, and no temporary
file is left behind. Synthetic results with known medians; the whole file runs in seconds."""

from __future__ import annotations

import copy
import csv
import importlib.util
import math
from pathlib import Path

import numpy as np
import pytest

try:
    from hsr.reproduce import report
except ImportError:  # package not (re)installed yet: load the pure-Python module by path
    _spec = importlib.util.spec_from_file_location(
        "hsr_reproduce_report", Path(__file__).resolve().parents[1] / "python" / "hsr" / "reproduce" / "report.py"
    )
    report = importlib.util.module_from_spec(_spec)
    _spec.loader.exec_module(report)

plt = pytest.importorskip("matplotlib.pyplot")

ALL = ["laser", "camera90", "camera120", "camera150", "camera180", "camera360"]
# Table 3 of the paper, percent, as published (independent of report.PAPER_TABLE3).
PUBLISHED = {
    "camera90": (68, 68, 68, 69, 72),
    "camera120": (74, 72, 74, 75, 76),
    "camera150": (82, 75, 78, 83, 77),
    "camera180": (84, 78, 78, 84, 78),
    "camera360": (94, 94, 79, 93, 79),
    "laser": (93, None, None, None, None),
}
COLUMNS = [
    "own_5min_median",
    "load360_5min_median",
    "load90_5min_median",
    "load360_60min_median",
    "load90_60min_median",
]
FIGURES = {
    "fig9_training.png",
    "fig9_goals.png",
    "fig10_own.png",
    "fig11a_load90_5min.png",
    "fig11b_load90_60min.png",
    "fig11c_load360_5min.png",
    "fig11d_load360_60min.png",
    "transfer_heatmap.png",
    "estimation_mae.png",
}
OFFSETS = np.array([-0.05, -0.02, 0.0, 0.01, 0.04])  # median 0 -> np.median(repeats) = m


def evaluation(median: float) -> dict:
    """One evaluation cell whose repeats have exactly ``median`` as their median; two seeds
    of these repeats, IQM = the median + 0.002 and a CI 0.05 either side (as collected)."""
    runs = [(median + OFFSETS).tolist(), (median + OFFSETS[::-1]).tolist()]
    return {
        "repeats": runs[0] + runs[1],
        "runs": runs,
        "per_seed": [median, median],
        "median": median,
        "iqm": median + 0.002,
        "ci": [median - 0.048, median + 0.052],
    }


def make_results(sensors: list[str]) -> dict:
    """Results with distinct medians ending in .3 percent (no rounding ties): transfer
    0.50 + 0.01 (6 i + j) + 0.003, finetune 0.60 + 0.01 j + 0.003 (camera90) / + 0.02 j."""
    transfer = {
        p: {s: evaluation(0.503 + 0.01 * (6 * i + j)) for j, s in enumerate(sensors)} for i, p in enumerate(sensors)
    }
    finetune = {
        p: {s: evaluation(0.603 + (0.01 if p == "camera90" else 0.02) * j) for j, s in enumerate(sensors)}
        for p in ("camera90", "camera360")
        if p in sensors
    }
    rng = np.random.default_rng(0)
    training = {
        s: {
            "goal_success": rng.integers(0, 20, 16).tolist(),
            "goal_collision": rng.integers(0, 5, 16).tolist(),
            "steps": 100_000,
            "wall_s": 3600.0,
            "curve": {
                "steps": [12_500.0 * (k + 0.5) for k in range(8)],
                "per_seed": [[0.1 * k for k in range(8)], [None] + [0.1 * k + 0.05 for k in range(1, 8)]],
                "mean": [0.0] + [0.1 * k + 0.025 for k in range(1, 8)],
                "ci": [None] + [[0.1 * k, 0.1 * k + 0.05] for k in range(1, 8)],
            },
        }
        for s in sensors
    }
    estimation = [
        {
            "layout": layout,
            "estimator": est,
            "sensor": f"camera{fov}",
            "fov": fov,
            "source": source,
            "mae": 0.01 * (k + 1) + fov / 10_000,
            "count": 10 * (k + 1),
        }
        for layout in ("paper", "aligned")
        for est in ("paper", "reproject")
        for fov in (90, 120, 150, 180)
        for k, source in enumerate(["measured", "geometric", "back value", "interpolated", "prior", "all unknown"])
    ]
    estimation[0]["mae"] = float("nan")
    return {
        "sensors": sensors,
        "transfer": transfer,
        "finetune": finetune,
        "training": training,
        "estimation": estimation,
    }


@pytest.fixture(scope="module")
def full() -> dict:
    return make_results(ALL)


def assert_png(path: Path) -> None:
    data = path.read_bytes()
    assert data.startswith(b"\x89PNG\r\n\x1a\n"), path
    assert len(data) > 5_000, path


def no_temp_files(folder: Path) -> bool:
    return not [p for p in folder.iterdir() if ".tmp" in p.name or p.name.startswith(".")]


def test_table3_rows_pick_the_right_cells(full):
    rows = report.table3_rows(full)
    assert [r["sensor"] for r in rows] == ALL
    by = {r["sensor"]: r for r in rows}
    t, f = full["transfer"], full["finetune"]
    for s in ALL:
        assert by[s]["own_5min_median"] == t[s][s]["median"]
        assert by[s]["load360_5min_median"] == t["camera360"][s]["median"]
        assert by[s]["load90_5min_median"] == t["camera90"][s]["median"]
        assert by[s]["load360_60min_median"] == f["camera360"][s]["median"]
        assert by[s]["load90_60min_median"] == f["camera90"][s]["median"]
        for column, percent in zip(COLUMNS, PUBLISHED[s]):
            paper = by[s][f"paper_{column}"]
            assert paper is None if percent is None else paper == pytest.approx(percent / 100)
    assert by["camera150"]["load90_5min_median"] != by["camera150"]["load360_5min_median"]


def test_table3_rows_missing_parts_are_none(full):
    results = copy.deepcopy(full)
    del results["finetune"], results["transfer"]["camera360"]
    del results["transfer"]["camera90"]["camera150"]["median"]  # falls back to the repeats
    row = {r["sensor"]: r for r in report.table3_rows(results)}["camera150"]
    assert row["load360_5min_median"] is None
    assert row["load360_60min_median"] is None and row["load90_60min_median"] is None
    assert row["load90_5min_median"] == pytest.approx(0.503 + 0.01 * (6 * 1 + 3))
    assert report.table3_rows({}) == []


def test_table3_csv_and_markdown(full, tmp_path):
    written = report.write_table3(full, tmp_path)
    assert {p.name for p in written} == {"table3.csv", "table3.md"}
    with open(tmp_path / "table3.csv", newline="") as fh:
        reader = csv.DictReader(fh)
        stats = [f"{c.removesuffix('_median')}_{k}" for c in COLUMNS for k in ("iqm", "ci_low", "ci_high")]
        assert reader.fieldnames == ["sensor", *COLUMNS, *(f"paper_{c}" for c in COLUMNS), *stats]
        rows = list(reader)
    # The IQM and CI columns are the cells' own, e.g. camera90's policy on camera150.
    cell = full["transfer"]["camera90"]["camera150"]
    got150 = next(r for r in rows if r["sensor"] == "camera150")
    assert float(got150["load90_5min_iqm"]) == pytest.approx(cell["iqm"], abs=5e-5)
    assert float(got150["load90_5min_ci_low"]) == pytest.approx(cell["ci"][0], abs=5e-5)
    assert float(got150["load90_5min_ci_high"]) == pytest.approx(cell["ci"][1], abs=5e-5)
    expected = report.table3_rows(full)
    assert [r["sensor"] for r in rows] == ALL
    for got, want in zip(rows, expected):
        for key, value in want.items():
            if key == "sensor" or key not in got:
                continue
            if value is None:
                assert got[key] == ""
            else:
                assert float(got[key]) == pytest.approx(value, abs=5e-5)
                assert len(got[key].split(".")[1]) == 4
    md = (tmp_path / "table3.md").read_text()
    m = full["transfer"]["camera90"]["camera150"]["median"]  # 0.593 -> "59"
    camera150 = next(line for line in md.splitlines() if line.startswith("| camera150 "))
    cells = [c.strip() for c in camera150.strip("|").split("|")]
    assert cells[3] == f"{round(m * 100)} / 78" == "59 / 78"
    laser = [
        c.strip() for c in next(line for line in md.splitlines() if line.startswith("| laser ")).strip("|").split("|")
    ]
    own = round(full["transfer"]["laser"]["laser"]["median"] * 100)
    on_laser = round(full["transfer"]["camera360"]["laser"]["median"] * 100)
    assert laser[1] == f"{own} / 93" and laser[2] == f"{on_laser} / –"
    assert "own" in md.split("## Interquartile")[0].split("| laser ")[-1]  # the legend under the table
    # The IQM table: camera90's policy on camera150, its IQM and CI in whole percent.
    iqm_part = md.split("## Interquartile mean")[1].split("## Ours minus")[0]
    row150 = next(x for x in iqm_part.splitlines() if x.startswith("| camera150 "))
    want = f"{cell['iqm'] * 100:.0f} [{cell['ci'][0] * 100:.0f}, {cell['ci'][1] * 100:.0f}]"
    assert [c.strip() for c in row150.strip("|").split("|")][3] == want
    # Ours minus the paper: IQM - 78 % and the CI shifted, * when it excludes 0.
    diff_part = md.split("## Ours minus")[1]
    row150 = next(x for x in diff_part.splitlines() if x.startswith("| camera150 "))
    lo, hi = (cell["ci"][0] - 0.78) * 100, (cell["ci"][1] - 0.78) * 100
    assert hi < 0  # 64.5 - 78
    want = f"{(cell['iqm'] - 0.78) * 100:+.0f} [{lo:+.0f}, {hi:+.0f}] *"
    assert [c.strip() for c in row150.strip("|").split("|")][3] == want
    assert no_temp_files(tmp_path)


def test_all_figures_are_pngs(full, tmp_path):
    written = report.write_figures(full, tmp_path)
    assert {p.name for p in written} == FIGURES
    assert {p.name for p in tmp_path.iterdir()} == FIGURES
    for path in written:
        assert_png(path)
    assert plt.get_fignums() == []


def test_without_finetune_no_60min_panels(full, tmp_path):
    results = {k: v for k, v in full.items() if k != "finetune"}
    names = {p.name for p in report.write_figures(results, tmp_path)}
    assert names == FIGURES - {"fig11b_load90_60min.png", "fig11d_load360_60min.png"}
    assert {p.name for p in tmp_path.iterdir()} == names


def test_quick_run_with_two_sensors(tmp_path):
    results = make_results(["laser", "camera90"])
    del results["estimation"]
    names = {p.name for p in report.write_figures(results, tmp_path)}
    assert names == {
        "fig9_training.png",
        "fig9_goals.png",
        "fig10_own.png",
        "fig11a_load90_5min.png",
        "fig11b_load90_60min.png",
        "transfer_heatmap.png",
    }
    rows = report.table3_rows(results)
    assert [r["sensor"] for r in rows] == ["laser", "camera90"]
    assert rows[1]["load360_5min_median"] is None
    assert rows[1]["load90_60min_median"] == results["finetune"]["camera90"]["camera90"]["median"]
    assert len(report.write_table3(results, tmp_path)) == 2
    md = (tmp_path / "table3.md").read_text().splitlines()
    laser = [c.strip() for c in next(x for x in md if x.startswith("| laser ")).split("|")[2:-1]]
    camera90 = [c.strip() for c in next(x for x in md if x.startswith("| camera90 ")).split("|")[2:-1]]
    assert laser[1] == "–" and camera90[1] == "– / 68"  # no camera360 policy in this run
    assert report.write_estimation_table(results, tmp_path) == []
    assert not (tmp_path / "estimation.csv").exists()
    assert no_temp_files(tmp_path)


def test_empty_results_write_nothing(tmp_path):
    assert report.write_figures({}, tmp_path) == []
    assert report.write_table3({}, tmp_path) == []
    assert report.write_estimation_table({"estimation": []}, tmp_path) == []
    assert list(tmp_path.iterdir()) == []


def test_estimation_table_round_trip(full, tmp_path):
    written = report.write_estimation_table(full, tmp_path)
    assert {p.name for p in written} == {"estimation.csv", "estimation.md"}
    with open(tmp_path / "estimation.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == len(full["estimation"])
    for got, want in zip(rows, full["estimation"]):
        for key in ("layout", "estimator", "sensor", "source"):
            assert got[key] == want[key]
        assert int(got["fov"]) == want["fov"] and int(got["count"]) == want["count"]
        if math.isnan(want["mae"]):
            assert math.isnan(float(got["mae"]))
        else:
            assert float(got["mae"]) == pytest.approx(want["mae"], abs=1e-6)
    md = (tmp_path / "estimation.md").read_text()
    assert md.count("## layout") == 4
    # layout paper, estimator reproject, "geometric" (k = 1) at 120°: 0.02 + 0.012 = 0.032, 20 beams
    section = md.split("## layout `paper`, estimator `reproject`")[1].split("## layout")[0]
    geometric = next(line for line in section.splitlines() if line.startswith("| geometric "))
    assert [c.strip() for c in geometric.strip("|").split("|")][2] == "0.032 (20)"
    assert "– (10)" in md  # the NaN entry
    assert no_temp_files(tmp_path)


def test_estimation_figure_partial_and_nan(tmp_path):
    entries = [
        {
            "layout": "aligned",
            "estimator": "reproject",
            "sensor": f"camera{fov}",
            "fov": fov,
            "source": "all unknown",
            "mae": mae,
            "count": 5,
        }
        for fov, mae in ((90, 0.2), (120, float("nan")), (150, 0.1))
    ]
    assert len(report.fig_estimation({"estimation": entries}, tmp_path / "e.png")) == 1
    assert_png(tmp_path / "e.png")
    nan_only = [dict(e, mae=float("nan")) for e in entries]
    assert report.fig_estimation({"estimation": nan_only}, tmp_path / "n.png") == []
    assert not (tmp_path / "n.png").exists()


def test_fig11_rejects_unknown_panels(full, tmp_path):
    with pytest.raises(ValueError):
        report.fig11(full, tmp_path / "x.png", "camera120", "5min")
    with pytest.raises(ValueError):
        report.fig11(full, tmp_path / "x.png", "camera90", "10min")


def test_precision_and_comparison_tables(tmp_path):
    results = {
        "sensors": ["laser", "camera90"],
        "protocol": {"precision_minutes": 60.0},
        "precision": {
            "camera90": {
                "laser": {
                    "seeds": [0, 1],
                    "goals": [40, 50],
                    "collisions": [10, 0],
                    "success": [0.8, 1.0],
                    "ci": [[0.67, 0.89], [0.93, 1.0]],
                    "median": 0.9,
                    "pooled": {"goals": 90, "collisions": 10, "success": 0.9, "ci": [0.8256, 0.9448]},
                }
            }
        },
        "comparisons": [
            {
                "a": {"policy": "camera90", "sensor": "laser", "test": "5min"},
                "b": {"policy": "laser", "sensor": "laser", "test": "5min"},
                "diff": -0.1234,
                "mean_diff": -0.1,
                "ci": [-0.2, -0.03],
                "n": 10,
            },
            {
                "a": {"policy": "laser", "sensor": "camera90", "test": "60min"},
                "b": {"policy": "camera90", "sensor": "camera90", "test": "5min"},
                "diff": 0.02,
                "mean_diff": 0.01,
                "ci": [-0.05, 0.08],
                "n": 10,
            },
        ],
    }
    (p,) = report.write_precision_table(results, tmp_path)
    line = next(x for x in p.read_text().splitlines() if x.startswith("| camera90 "))
    assert [c.strip() for c in line.strip("|").split("|")] == [
        "camera90",
        "laser",
        "90",
        "10",
        "90",
        "[83, 94]",
        "80 100",
    ]
    (c,) = report.write_comparisons(results, tmp_path)
    lines = [x for x in c.read_text().splitlines() if x.startswith("| laser ") or x.startswith("| camera90 ")]
    first = [x.strip() for x in lines[0].strip("|").split("|")]
    assert first == [
        "laser",
        "camera90 policy, 5 min",
        "laser policy, 5 min",
        "-12.3",
        "-10.0",
        "[-20, -3]",
        "yes",
        "10",
    ]
    assert [x.strip() for x in lines[1].strip("|").split("|")][6] == "no"
    assert report.write_precision_table({}, tmp_path / "none") == []
    assert report.write_comparisons({}, tmp_path / "none") == []
    assert no_temp_files(tmp_path)
