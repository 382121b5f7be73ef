"""The reproduction report (hsr.reproduce.report): Table 3 picks the right cells next to the
paper's published values, the CSV/markdown files read back to the same numbers, every figure
decodes to a non-blank image, draws the input's numbers (its artists' data against the
results and the published Table 3; the heatmap's PNG pixels against viridis of the medians,
cell by cell) and is written only when its data exist, partial runs work, and no temporary
file is left behind. Synthetic results with known medians; the whole file runs in seconds."""

from __future__ import annotations

import copy
import csv
import importlib.util
import math
import re
from collections.abc import Iterator
from contextlib import contextmanager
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
import matplotlib  # noqa: E402
import matplotlib.figure  # noqa: E402
from matplotlib.collections import LineCollection, PathCollection  # noqa: E402
from PIL import Image  # noqa: E402  (matplotlib depends on Pillow)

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
    of these repeats, IQM = the median + 0.002, a repeat-level CI 0.05 either side and a
    seed-level one 0.1 either side (the t interval), as collected."""
    runs = [(median + OFFSETS).tolist(), (median + OFFSETS[::-1]).tolist()]
    return {
        "repeats": runs[0] + runs[1],
        "runs": runs,
        "per_seed": [median, median],
        "median": median,
        "iqm": median + 0.002,
        "ci": [median - 0.048, median + 0.052],
        "seed_level": {"ci": [median - 0.098, median + 0.102], "method": "t"},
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


def png_pixels(path: Path) -> np.ndarray:
    """The PNG decoded to (height, width, RGB) uint8 by Pillow (not by the writer)."""
    data = path.read_bytes()
    assert data.startswith(b"\x89PNG\r\n\x1a\n"), path
    with Image.open(path) as image:
        assert image.format == "PNG", path
        return np.asarray(image.convert("RGB"))


def assert_png(path: Path) -> np.ndarray:
    """A decodable PNG of a drawn figure, not a blank canvas: hundreds of pixels wide and
    high, many colours, and most of it the white background with something drawn on it."""
    rgb = png_pixels(path)
    h, w, _ = rgb.shape
    assert h >= 200 and w >= 200, (path, rgb.shape)
    packed = rgb.reshape(-1, 3).astype(np.uint32) @ np.array([1 << 16, 1 << 8, 1], np.uint32)
    colours = np.unique(packed)
    assert len(colours) >= 50, (path, len(colours))  # text, lines and markers anti-aliased
    drawn = np.mean(np.any(rgb < 250, axis=-1))
    assert 0.01 < drawn < 0.95, (path, drawn)
    assert rgb.std() > 10, path
    return rgb


@contextmanager
def spying() -> Iterator[dict]:
    """The matplotlib Figures the report saves, by the file name they are saved under (the
    report writes ``.<stem>.<pid>.tmp.png`` and renames it): their artists hold what was
    plotted. The figures stay inspectable after the report closes them."""
    figures = {}
    save = matplotlib.figure.Figure.savefig

    def spy(self, fname, *args, **kwargs):
        figures[re.sub(r"^\.(.+)\.\d+\.tmp(\.png)$", r"\1\2", Path(fname).name)] = self
        return save(self, fname, *args, **kwargs)

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(matplotlib.figure.Figure, "savefig", spy)
        yield figures


@pytest.fixture(scope="module")
def rendered(full, tmp_path_factory) -> tuple[Path, list[Path], dict]:
    """Every figure of the full results, drawn once: (folder, paths written, Figures)."""
    out = tmp_path_factory.mktemp("figures")
    with spying() as figures:
        written = report.write_figures(full, out)
    return out, written, figures


@pytest.fixture(scope="module")
def drawn(rendered) -> dict:
    return rendered[2]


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
        stats = [
            f"{c.removesuffix('_median')}_{k}"
            for c in COLUMNS
            for k in ("iqm", "ci_low", "ci_high", "seed_ci_low", "seed_ci_high")
        ]
        assert reader.fieldnames == ["sensor", *COLUMNS, *(f"paper_{c}" for c in COLUMNS), *stats]
        rows = list(reader)
    # The IQM and CI columns are the cells' own, e.g. camera90's policy on camera150.
    cell = full["transfer"]["camera90"]["camera150"]
    got150 = next(r for r in rows if r["sensor"] == "camera150")
    assert float(got150["load90_5min_iqm"]) == pytest.approx(cell["iqm"], abs=5e-5)
    assert float(got150["load90_5min_ci_low"]) == pytest.approx(cell["ci"][0], abs=5e-5)
    assert float(got150["load90_5min_ci_high"]) == pytest.approx(cell["ci"][1], abs=5e-5)
    assert float(got150["load90_5min_seed_ci_low"]) == pytest.approx(cell["seed_level"]["ci"][0], abs=5e-5)
    assert float(got150["load90_5min_seed_ci_high"]) == pytest.approx(cell["seed_level"]["ci"][1], abs=5e-5)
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
    # The IQM tables: camera90's policy on camera150, its IQM and both CIs in whole percent,
    # the seed-level one marked as the t interval.
    seed_part = md.split("## Interquartile mean and its seed-level")[1].split("## Interquartile mean and its repeat")[0]
    row150 = next(x for x in seed_part.splitlines() if x.startswith("| camera150 "))
    sl = cell["seed_level"]["ci"]
    want = f"{cell['iqm'] * 100:.0f} [{sl[0] * 100:.0f}, {sl[1] * 100:.0f}]ᵗ"
    assert [c.strip() for c in row150.strip("|").split("|")][3] == want == "60 [50, 70]ᵗ"
    iqm_part = md.split("## Interquartile mean and its repeat-level")[1].split("## Ours minus")[0]
    row150 = next(x for x in iqm_part.splitlines() if x.startswith("| camera150 "))
    want = f"{cell['iqm'] * 100:.0f} [{cell['ci'][0] * 100:.0f}, {cell['ci'][1] * 100:.0f}]"
    assert [c.strip() for c in row150.strip("|").split("|")][3] == want
    # Ours minus the paper: IQM - 78 % and the seed-level CI shifted; no family in these
    # results, so nothing is marked established.
    diff_part = md.split("## Ours minus")[1]
    row150 = next(x for x in diff_part.splitlines() if x.startswith("| camera150 "))
    lo, hi = (sl[0] - 0.78) * 100, (sl[1] - 0.78) * 100
    want = f"{(cell['iqm'] - 0.78) * 100:+.0f} [{lo:+.0f}, {hi:+.0f}]ᵗ"
    assert [c.strip() for c in row150.strip("|").split("|")][3] == want == "-19 [-29, -9]ᵗ"
    assert "✓" not in diff_part.split("\n\n")[1]
    assert no_temp_files(tmp_path)
    # A family that establishes camera90's policy on camera150 marks that cell, and only it.
    marked = copy.deepcopy(full)
    marked["families"] = [
        {
            "key": "paper",
            "name": "ours vs the paper",
            "size": 24,
            "alpha": 0.05,
            "established": 1,
            "above": 0,
            "below": 1,
            "members": [{"cell": ["transfer", "camera90", "camera150"], "established": True, "p": 0.001}],
        }
    ]
    report.write_table3(marked, tmp_path)
    diff_part = (tmp_path / "table3.md").read_text().split("## Ours minus")[1]
    table = diff_part.split("\n\n")[1]
    assert table.count("✓") == 1
    row150 = next(x for x in table.splitlines() if x.startswith("| camera150 "))
    assert [c.strip() for c in row150.strip("|").split("|")][3] == "-19 [-29, -9]ᵗ ✓"
    assert "24 comparisons" in diff_part and "1 established (0 above 0, 1 below)" in diff_part


def test_all_figures_are_pngs(rendered):
    folder, written, drawn = rendered
    assert {p.name for p in written} == FIGURES
    assert {p.name for p in folder.iterdir()} == FIGURES
    assert set(drawn) == FIGURES  # every file is the figure saved under its name
    for path in written:
        assert_png(path)
    assert plt.get_fignums() == []


def seed_panel(ax, cells: dict, column: int) -> None:
    """A Fig. 10/11 panel draws, at x = 1..n for ``cells`` (sensor -> cell, in order): each
    seed's median as dots within 0.15 of x, the IQM at x + 0.28 with the seed-level CI as its
    error bar, all in percent, and the published Table 3 ``column`` as crosses at the sensors' x."""
    sensors = list(cells)
    assert [t.get_text() for t in ax.get_xticklabels()] == sensors
    points = [c for c in ax.collections if isinstance(c, PathCollection)]
    dots = [c for c in points if c.get_label() != "paper median"]
    assert len(dots) == len(sensors)
    for x, (dot, cell) in enumerate(zip(dots, cells.values()), start=1):
        xy = np.asarray(dot.get_offsets())
        np.testing.assert_allclose(xy[:, 1], 100 * np.asarray(cell["per_seed"]))
        assert np.all(np.abs(xy[:, 0] - x) <= 0.15 + 1e-12), xy
    bars = ax.containers
    assert len(bars) == len(sensors)
    for x, (bar, cell) in enumerate(zip(bars, cells.values()), start=1):
        np.testing.assert_allclose(bar.lines[0].get_xydata(), [[x + 0.28, 100 * cell["iqm"]]])
        caps = sorted(float(line.get_ydata()[0]) for line in bar.lines[1])
        np.testing.assert_allclose(caps, 100 * np.asarray(cell["seed_level"]["ci"]))
    assert any("seed-level 95 % CI" in t.get_text() for t in ax.get_legend().get_texts())
    (crosses,) = [c for c in points if c.get_label() == "paper median"]
    want = [(x, PUBLISHED[s][column]) for x, s in enumerate(sensors, start=1) if PUBLISHED[s][column] is not None]
    np.testing.assert_allclose(np.asarray(crosses.get_offsets()), want)


def test_fig10_and_fig11_draw_the_cells_and_the_published_values(full, drawn):
    t, f = full["transfer"], full["finetune"]
    (ax,) = drawn["fig10_own.png"].axes
    seed_panel(ax, {s: t[s][s] for s in ALL}, 0)
    (laser,) = [line for line in ax.lines if line.get_label() == "laser reference"]
    np.testing.assert_allclose(laser.get_ydata(), 100 * t["laser"]["laser"]["iqm"])
    panels = {
        "fig11a_load90_5min.png": (t["camera90"], 2),
        "fig11b_load90_60min.png": (f["camera90"], 4),
        "fig11c_load360_5min.png": (t["camera360"], 1),
        "fig11d_load360_60min.png": (f["camera360"], 3),
    }
    for name, (row, column) in panels.items():
        (ax,) = drawn[name].axes
        seed_panel(ax, {s: row[s] for s in ALL}, column)
        # A gray segment per sensor, x +- 0.35, at the IQM of the sensor's own policy.
        own = [c for c in ax.collections if isinstance(c, LineCollection) and c.get_linewidth()[0] == 3]
        segments = np.array([seg for c in own for seg in c.get_segments()])
        want = [[[x - 0.35, 100 * t[s][s]["iqm"]], [x + 0.35, 100 * t[s][s]["iqm"]]] for x, s in enumerate(ALL, 1)]
        np.testing.assert_allclose(segments, want, err_msg=name)


def test_fig9_draws_the_training_counts_and_curves(full, drawn):
    goals = drawn["fig9_goals.png"].axes
    assert [ax.get_title().split(" ")[0] for ax in goals] == ALL
    for ax, s in zip(goals, ALL):
        bars = [(p.get_x() + p.get_width() / 2, p.get_height()) for p in ax.patches]
        want = [(k - 0.2, n) for k, n in enumerate(full["training"][s]["goal_success"])]
        want += [(k + 0.2, n) for k, n in enumerate(full["training"][s]["goal_collision"])]
        np.testing.assert_allclose(bars, want, err_msg=s)
    (ax,) = drawn["fig9_training.png"].axes
    curve = full["training"]["laser"]["curve"]
    means = {line.get_label(): line for line in ax.lines if not line.get_label().startswith("_")}
    assert set(means) == {f"{s} (2 seeds)" for s in ALL}
    mean = means["laser (2 seeds)"]
    np.testing.assert_allclose(mean.get_xdata(), curve["steps"])
    np.testing.assert_allclose(mean.get_ydata(), 100 * np.asarray(curve["mean"]))
    # each seed's thin line, None as a gap (NaN)
    seeds = [line for line in ax.lines if line.get_label().startswith("_")][:2]
    want = [[np.nan if v is None else 100 * v for v in run] for run in curve["per_seed"]]
    np.testing.assert_allclose([line.get_ydata() for line in seeds], want)


def test_estimation_figure_draws_the_mae_per_source(full, drawn):
    axes = drawn["estimation_mae.png"].axes
    combos = [(layout, est) for layout in ("paper", "aligned") for est in ("paper", "reproject")]
    assert [ax.get_title() for ax in axes] == [f"layout: {a}, estimator: {b}" for a, b in combos]
    sources = ["measured", "geometric", "back value", "interpolated", "prior", "all unknown"]
    for ax, (layout, est) in zip(axes, combos):
        lines = {line.get_label(): line.get_xydata() for line in ax.lines}
        assert list(lines) == sources
        for source in sources:
            want = [
                (e["fov"], e["mae"])
                for e in full["estimation"]
                if (e["layout"], e["estimator"], e["source"]) == (layout, est, source) and not math.isnan(e["mae"])
            ]
            np.testing.assert_allclose(lines[source], sorted(want), err_msg=(layout, est, source))
    assert len(next(iter({line.get_label(): line for line in axes[0].lines}.values())).get_xdata()) == 3  # NaN out


def test_heatmap_png_shows_each_median_in_its_cell(full, tmp_path):
    """The transfer heatmap as drawn (policy rows, evaluation columns, 0-100 % viridis) and as
    saved: in the decoded PNG each cell's exact viridis colour fills a block, and the blocks
    lie on a grid in the matrix's order."""
    with spying() as drawn:
        (path,) = report.fig_transfer_heatmap(full, tmp_path / "h.png")
    medians = 100 * (0.503 + 0.01 * (6 * np.arange(6)[:, None] + np.arange(6)[None, :]))
    ax = drawn["h.png"].axes[0]
    np.testing.assert_allclose(ax.images[0].get_array(), medians)
    assert [t.get_text() for t in ax.texts] == [f"{v:.0f}" for v in medians.ravel()]
    assert [t.get_text() for t in ax.get_yticklabels()] == ALL
    rgb = assert_png(path)
    viridis = matplotlib.colormaps["viridis"]
    centres = np.zeros((6, 6, 2))
    for (i, j), value in np.ndenumerate(medians):
        ys, xs = np.nonzero(np.all(rgb == np.asarray(viridis(value / 100, bytes=True)[:3]), axis=-1))
        assert xs.size > 2_000, (i, j, xs.size)  # a filled cell, not a sliver of the colour bar
        centres[i, j] = np.median(xs), np.median(ys)
    assert np.all(np.diff(centres[..., 0], axis=1) > 50) and np.all(np.diff(centres[..., 1], axis=0) > 50)
    assert np.ptp(centres[..., 0], axis=0).max() < 10 and np.ptp(centres[..., 1], axis=1).max() < 10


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
    with spying() as drawn:
        assert len(report.fig_estimation({"estimation": entries}, tmp_path / "e.png")) == 1
    assert_png(tmp_path / "e.png")
    (ax,) = [ax for ax in drawn["e.png"].axes if ax.get_visible()]
    (line,) = ax.lines
    assert line.get_label() == "all unknown"
    np.testing.assert_allclose(line.get_xydata(), [(90, 0.2), (150, 0.1)])  # the NaN at 120° left out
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
                    "seed_level": {"estimate": 0.9, "ci": [0.12, 1.68], "method": "t"},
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
                "seed_level": {"ci": [-0.31, 0.04], "method": "bootstrap"},
                "holm": {"p": 0.0004, "p_holm": 0.0012, "established": True},
            },
            {
                "a": {"policy": "laser", "sensor": "camera90", "test": "60min"},
                "b": {"policy": "camera90", "sensor": "camera90", "test": "5min"},
                "diff": 0.02,
                "mean_diff": 0.01,
                "ci": [-0.05, 0.08],
                "n": 10,
                "paired": False,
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
        "90 [12, 168]ᵗ",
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
        "[-31, +4]",
        "<0.001",
        "0.001",
        "yes",
        "yes",
    ]
    # Without a seed-level interval or a family: marked missing, not "no"; unpaired said so.
    assert [x.strip() for x in lines[1].strip("|").split("|")][6:] == ["–", "–", "–", "–", "no"]
    assert report.write_precision_table({}, tmp_path / "none") == []
    assert report.write_comparisons({}, tmp_path / "none") == []
    assert no_temp_files(tmp_path)
