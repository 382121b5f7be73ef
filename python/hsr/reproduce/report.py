"""Report of a reproduction run: the paper's Table 3 (CSV + markdown) and PNG figures.

Input is the results dict a reproduction run writes::

    {"sensors": [...],                                    # a subset of SENSORS, in order
     "transfer": {policy: {eval_sensor: cell}},           # 5 min, greedy
     "finetune": {"camera90" | "camera360": {eval_sensor: cell}},   # 60 min, online
     "precision": {policy: {eval_sensor: {"seeds", "goals", "collisions", "success", "ci",
                                          "median", "pooled": {...}}}},  # one 60 min greedy run
     "comparisons": [{"a": {policy, sensor, test}, "b": {...}, "diff", "mean_diff", "ci", "n",
                      "seed_level": {...}, "holm": {...}}],
     "families": [{"key", "name", "what", "size", "established", "above", "below", "members"}],
     "training": {sensor: {"goal_success": [16 ints], "goal_collision": [16 ints],
                           "steps": int, "wall_s": float,
                           "curve": {"steps", "per_seed", "mean", "ci"}}},
     "estimation": [{"layout", "estimator", "sensor", "fov", "source", "mae", "count"}, ...]}

    cell = {"repeats": [all runs], "median": the median over seeds of the per-seed medians,
            "runs": [[repeats of seed k]], "per_seed": [medians], "iqm": float,
            "ci": [lo, hi] (repeat level), "seed_level": {"ci", "method", ...} (hsr.stats)}

Success values are fractions in [0, 1]. Any part may be missing or partial (``--quick`` runs):
every function skips what is absent, a figure without data is not written, and each writer
returns the paths it wrote. Files are written atomically (a temporary file in the same folder,
then ``os.replace``), so an interrupted run never leaves a half-written table or figure.

Only the standard library, numpy and matplotlib (Agg backend, imported lazily) are used, so
the report can be rebuilt from a saved results file without the compiled core; the
statistics are computed when the results are collected (:mod:`hsr.stats`).
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import re
from collections.abc import Iterable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

from hsr.names import ESTIMATORS, LAYOUTS, SENSORS, SOURCES

__all__ = [
    "SENSORS",
    "PAPER_TABLE3",
    "TABLE3_COLUMNS",
    "table3_rows",
    "write_table3",
    "fig9_training",
    "fig9_goals",
    "write_precision_table",
    "write_comparisons",
    "write_versus",
    "write_families",
    "write_rliable",
    "fig10_own",
    "fig11",
    "fig_transfer_heatmap",
    "fig_estimation",
    "write_estimation_table",
    "write_figures",
]

#: Table 3 of the paper, medians in percent; None = not reported ("-").
PAPER_TABLE3 = {
    # sensor: (own_5min, load360_5min, load90_5min, load360_60min, load90_60min)
    "camera90": (68, 68, 68, 69, 72),
    "camera120": (74, 72, 74, 75, 76),
    "camera150": (82, 75, 78, 83, 77),
    "camera180": (84, 78, 78, 84, 78),
    "camera360": (94, 94, 79, 93, 79),
    "laser": (93, None, None, None, None),
}
#: Line colours of the estimation figure: hsr.viz's source-code colours, "all unknown" black.
SOURCE_COLORS = {**{s.name: s.hex for s in SOURCES}, "all unknown": "black"}
TABLE3_COLUMNS = (
    "own_5min_median",
    "load360_5min_median",
    "load90_5min_median",
    "load360_60min_median",
    "load90_60min_median",
)
#: What each Table 3 column holds, in TABLE3_COLUMNS order: (policy, results block); policy
#: None = the sensor's own; "transfer" = 5 min greedy, "finetune" = 60 min fine-tuned.
TABLE3_CELLS = (
    (None, "transfer"),
    ("camera360", "transfer"),
    ("camera90", "transfer"),
    ("camera360", "finetune"),
    ("camera90", "finetune"),
)

#: Column headers of the markdown Table 3, in TABLE3_COLUMNS order.
_TABLE3_HEADERS = (
    "own policy, 5 min",
    "360° policy, 5 min",
    "90° policy, 5 min",
    "360° policy, 60 min",
    "90° policy, 60 min",
)
#: Fig. 11 panels: letter -> (policy, kind, file name).
_FIG11_PANELS = {
    "a": ("camera90", "5min", "fig11a_load90_5min.png"),
    "b": ("camera90", "60min", "fig11b_load90_60min.png"),
    "c": ("camera360", "5min", "fig11c_load360_5min.png"),
    "d": ("camera360", "60min", "fig11d_load360_60min.png"),
}
#: (policy, kind) -> the Table 3 column that panel shows.
_FIG11_COLUMN = {
    ("camera360", "5min"): "load360_5min_median",
    ("camera90", "5min"): "load90_5min_median",
    ("camera360", "60min"): "load360_60min_median",
    ("camera90", "60min"): "load90_60min_median",
}
_LAYOUTS = LAYOUTS
_ESTIMATORS = ESTIMATORS
_SOURCES = (*(s.name for s in SOURCES), "all unknown")
_DPI = 110
_MISSING = "–"


# --------------------------------------------------------------------------- data access


def _section(results: Mapping[str, Any], key: str) -> Mapping[str, Any]:
    """``results[key]`` when it is a mapping, else an empty one (absent or malformed part)."""
    value = results.get(key)
    return value if isinstance(value, Mapping) else {}


def _cell(block: Mapping[str, Any], policy: str, sensor: str) -> Mapping[str, Any]:
    """The evaluation of ``policy`` on ``sensor`` in a transfer/finetune block, or {}."""
    row = block.get(policy)
    cell = row.get(sensor) if isinstance(row, Mapping) else None
    return cell if isinstance(cell, Mapping) else {}


def _repeats(cell: Mapping[str, Any]) -> np.ndarray:
    """The finite success fractions of an evaluation's repeats (possibly empty)."""
    values = np.asarray(cell.get("repeats") or [], dtype=float).ravel()
    return values[np.isfinite(values)]


def _median(cell: Mapping[str, Any]) -> float | None:
    """An evaluation's median success: its ``median``, else the repeats' median, else None."""
    value = cell.get("median")
    if value is not None and math.isfinite(float(value)):
        return float(value)
    repeats = _repeats(cell)
    return float(np.median(repeats)) if repeats.size else None


def _sensor_order(results: Mapping[str, Any]) -> list[str]:
    """The run's sensors; when absent, every sensor named anywhere in the results."""
    sensors = results.get("sensors")
    if isinstance(sensors, Sequence) and not isinstance(sensors, str):
        return [str(s) for s in sensors]
    names: set[str] = set()
    for key in ("transfer", "finetune"):
        for row in _section(results, key).values():
            if isinstance(row, Mapping):
                names.update(row)
    names.update(_section(results, "transfer"))
    names.update(_section(results, "training"))
    return _ordered(results, names, sensors=[])


def _ordered(results: Mapping[str, Any], names: Iterable[str], sensors: Sequence[str] | None = None) -> list[str]:
    """``names`` in the run's sensor order, then the order of SENSORS, then alphabetical."""
    run = list(_sensor_order(results) if sensors is None else sensors)

    def key(name: str) -> tuple[int, int, str]:
        if name in run:
            return (0, run.index(name), name)
        if name in SENSORS:
            return (1, SENSORS.index(name), name)
        return (2, 0, name)

    return sorted(set(names), key=key)


def _fov(entry: Mapping[str, Any]) -> float | None:
    """An estimation entry's field of view in degrees (from ``fov``, else the sensor name)."""
    if entry.get("fov") is not None:
        return float(entry["fov"])
    match = re.fullmatch(r"camera(\d+)", str(entry.get("sensor", "")))
    return float(match.group(1)) if match else None


def _estimation(results: Mapping[str, Any]) -> list[Mapping[str, Any]]:
    """The estimation entries that are mappings (the list may be absent)."""
    entries = results.get("estimation")
    if not isinstance(entries, Sequence) or isinstance(entries, str):
        return []
    return [e for e in entries if isinstance(e, Mapping)]


def _combos(entries: Sequence[Mapping[str, Any]]) -> list[tuple[str, str]]:
    """The (layout, estimator) pairs present, paper before aligned, paper before reproject."""

    def rank(value: str, known: Sequence[str]) -> tuple[int, str]:
        return (known.index(value), value) if value in known else (len(known), value)

    pairs = {(str(e.get("layout")), str(e.get("estimator"))) for e in entries}
    return sorted(pairs, key=lambda p: (rank(p[0], _LAYOUTS), rank(p[1], _ESTIMATORS)))


def _source_order(sources: Iterable[str]) -> list[str]:
    """Source codes in the estimator's order (measured ... all unknown), unknown ones last."""
    return sorted(set(sources), key=lambda s: (_SOURCES.index(s) if s in _SOURCES else len(_SOURCES), s))


# --------------------------------------------------------------------------- atomic writes


def _temp_path(path: Path) -> Path:
    """A temporary sibling of ``path`` with the same suffix (so savefig picks the format)."""
    return path.with_name(f".{path.stem}.{os.getpid()}.tmp{path.suffix}")


def _write_text(path: Path, text: str) -> Path:
    """Write ``text`` to ``path`` atomically."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = _temp_path(path)
    try:
        with open(tmp, "w", encoding="utf-8", newline="") as f:
            f.write(text)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    return path


def _pyplot() -> Any:
    """matplotlib.pyplot on the Agg backend (no windows), imported only when drawing."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    return plt


@contextmanager
def _figure(
    path: Path | str, nrows: int, ncols: int, figsize: tuple[float, float], **subplots: Any
) -> Iterator[tuple[Any, np.ndarray]]:
    """A figure with an (nrows, ncols) grid of axes; saved atomically to ``path`` when the
    block completes, closed in every case."""
    plt = _pyplot()
    fig, axes = plt.subplots(nrows, ncols, figsize=figsize, squeeze=False, **subplots)
    try:
        yield fig, axes
        fig.tight_layout()
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = _temp_path(path)
        try:
            fig.savefig(tmp, dpi=_DPI, bbox_inches="tight")
            os.replace(tmp, path)
        finally:
            tmp.unlink(missing_ok=True)
    finally:
        plt.close(fig)


def _csv_text(header: Sequence[str], rows: Iterable[Sequence[str]]) -> str:
    """A CSV document (excel dialect, \\n line ends) as a string."""
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(header)
    writer.writerows(rows)
    return buf.getvalue()


def _md_table(header: Sequence[str], rows: Iterable[Sequence[str]]) -> list[str]:
    """A markdown table's lines."""
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return lines


# --------------------------------------------------------------------------- Table 3


def _cells(results: Mapping[str, Any], sensor: str) -> list[Mapping[str, Any]]:
    """The five Table 3 cells of ``sensor``, in TABLE3_COLUMNS order ({} when absent)."""
    return [_cell(_section(results, block), policy or sensor, sensor) for policy, block in TABLE3_CELLS]


def _ci(cell: Mapping[str, Any]) -> tuple[float, float] | None:
    ci = cell.get("ci")
    if isinstance(ci, Sequence) and len(ci) == 2 and all(isinstance(v, (int, float)) for v in ci):
        return float(ci[0]), float(ci[1])
    return None


def _seed_level(entry: Mapping[str, Any]) -> Mapping[str, Any]:
    """An entry's seed-level interval (:func:`hsr.stats.seed_level_ci`), or {}."""
    sl = entry.get("seed_level")
    return sl if isinstance(sl, Mapping) and _ci(sl) is not None else {}


def _seed_ci(entry: Mapping[str, Any]) -> tuple[float, float] | None:
    return _ci(_seed_level(entry))


#: The mark of a seed-level interval that is the t interval (wider than the two-stage bootstrap).
T_MARK = "ᵗ"
#: The mark of a comparison established after Holm's correction in its family.
HOLM_MARK = "✓"


def _seed_interval(entry: Mapping[str, Any], shift: float = 0.0, signed: bool = False) -> str:
    """An entry's seed-level interval in whole percent, marked ᵗ when it is the t interval."""
    sl = _seed_level(entry)
    if not sl:
        return _MISSING
    return _interval(_ci(sl), shift, signed) + (T_MARK if sl.get("method") == "t" else "")


def _with_seed_interval(text: str, sl: Mapping[str, Any], shift: float = 0.0, signed: bool = False) -> str:
    """``text`` and the seed-level interval ``sl`` after it, or ``text`` alone (one seed)."""
    if _ci(sl) is None:
        return text
    return f"{text} {_seed_interval({'seed_level': sl}, shift, signed)}"


def _p(value: Any) -> str:
    if not isinstance(value, (int, float)):
        return _MISSING
    return "<0.001" if value < 0.001 else f"{value:.3f}"


def _holm(entry: Mapping[str, Any]) -> Mapping[str, Any]:
    h = entry.get("holm")
    return h if isinstance(h, Mapping) else {}


def _established(entry: Mapping[str, Any]) -> str:
    h = _holm(entry)
    if "established" not in h:
        return _MISSING
    return "yes" if h["established"] else "no"


def _iqm(cell: Mapping[str, Any]) -> float | None:
    v = cell.get("iqm")
    return float(v) if isinstance(v, (int, float)) and math.isfinite(float(v)) else None


def _base(column: str) -> str:
    """``own_5min_median`` -> ``own_5min``: the stem of a Table 3 column's other statistics."""
    return column.removesuffix("_median")


def table3_rows(results: Mapping[str, Any]) -> list[dict[str, Any]]:
    """One row of Table 3 per sensor of the run: our medians (fractions, None when not
    evaluated) next to the paper's (``paper_<column>``, fractions, None when not reported),
    and per column, e.g. ``own_5min_iqm`` / ``own_5min_ci`` (the IQM over all seed x repeat
    runs and its 95 % repeat-level CI, None when absent), ``own_5min_seed_ci`` /
    ``own_5min_seed_method`` (its seed-level CI and which interval that is) and
    ``own_5min_seeds`` (the per-seed medians).

    own = the sensor's own policy; load360/load90 = the camera360/camera90 policy evaluated on
    the sensor, 5 min greedy (``transfer``) or 60 min with online fine-tuning (``finetune``).
    The median is the median over training seeds of the paper's metric (the median over
    repeats); with one seed it is the paper's metric.
    """
    rows = []
    for sensor in _sensor_order(results):
        cells = _cells(results, sensor)
        paper = PAPER_TABLE3.get(sensor, (None,) * len(TABLE3_COLUMNS))
        row: dict[str, Any] = {"sensor": sensor}
        row.update(zip(TABLE3_COLUMNS, map(_median, cells)))
        row.update((f"paper_{c}", None if p is None else p / 100) for c, p in zip(TABLE3_COLUMNS, paper))
        for c, cell in zip(TABLE3_COLUMNS, cells):
            base = _base(c)
            row[f"{base}_iqm"] = _iqm(cell)
            row[f"{base}_ci"] = _ci(cell)
            row[f"{base}_seed_ci"] = _seed_ci(cell)
            row[f"{base}_seed_method"] = _seed_level(cell).get("method")
            seeds = cell.get("per_seed")
            row[f"{base}_seeds"] = [float(v) for v in seeds] if isinstance(seeds, Sequence) else None
        rows.append(row)
    return rows


def _percent(value: float | None) -> str:
    """A fraction as a whole percent, or the missing mark."""
    return _MISSING if value is None else f"{value * 100:.0f}"


def _interval(ci: tuple[float, float] | None, shift: float = 0.0, signed: bool = False) -> str:
    """``[lo, hi]`` in whole percent (minus ``shift``), or the missing mark."""
    if ci is None:
        return _MISSING
    fmt = "{:+.0f}" if signed else "{:.0f}"
    return "[" + fmt.format(100 * (ci[0] - shift)) + ", " + fmt.format(100 * (ci[1] - shift)) + "]"


def excludes_zero(ci: tuple[float, float] | Sequence[float] | None) -> bool:
    """True when an interval of a difference lies wholly on one side of 0."""
    return ci is not None and (ci[0] > 0 or ci[1] < 0)


def _family(results: Mapping[str, Any], key: str) -> Mapping[str, Any]:
    """The family ``key`` of ``results["families"]`` (hsr.reproduce.study.families), or {}."""
    for f in results.get("families") or []:
        if isinstance(f, Mapping) and f.get("key") == key:
            return f
    return {}


def _paper_member(results: Mapping[str, Any], block: str, policy: str, sensor: str) -> Mapping[str, Any]:
    for m in _family(results, "paper").get("members") or []:
        if list(m.get("cell") or []) == [block, policy, sensor]:
            return m
    return {}


def _family_line(f: Mapping[str, Any]) -> str:
    """One sentence naming a family, its size and how many Holm establishes."""
    if not f:
        return ""
    if not any(isinstance(m.get("p"), (int, float)) for m in f.get("members") or []):
        return f"Family *{f['name']}*: {f['size']} comparisons, none with a seed-level test (one training seed)."
    return (
        f"Family *{f['name']}*: {f['size']} comparisons; after Holm's correction at "
        f"{100 * f['alpha']:.0f} %, {f['established']} established ({f['above']} above 0, {f['below']} below)."
    )


def write_table3(results: Mapping[str, Any], out_dir: Path | str) -> list[Path]:
    """Write ``table3.csv`` (fractions, 4 decimals, empty = missing: medians, the paper's,
    then per column the IQM, its repeat-level and its seed-level CI bounds) and ``table3.md``
    (the paper's Table 3 with "ours / paper" median cells; the IQM with its seed-level and its
    repeat-level 95 % CI; ours minus the paper at the seed level, with Holm's decisions over
    the family of distinct cells); nothing when the run has no sensors."""
    rows = table3_rows(results)
    if not rows:
        return []
    out_dir = Path(out_dir)
    stat_cols = [
        f"{_base(c)}_{k}" for c in TABLE3_COLUMNS for k in ("iqm", "ci_low", "ci_high", "seed_ci_low", "seed_ci_high")
    ]
    header = ["sensor", *TABLE3_COLUMNS, *(f"paper_{c}" for c in TABLE3_COLUMNS), *stat_cols]

    def value(row, key):
        for end, i in (("_ci_low", 0), ("_ci_high", 1)):
            if key.endswith(end):
                ci = row[key.removesuffix(end) + "_ci"]
                return None if ci is None else ci[i]
        return row[key]

    csv_rows = [
        [row["sensor"], *("" if value(row, k) is None else f"{value(row, k):.4f}" for k in header[1:])] for row in rows
    ]
    md_rows, seed_rows, iqm_rows, diff_rows = [], [], [], []
    for row in rows:
        cells, seeds, iqms, diffs = [], [], [], []
        for column, (policy, block) in zip(TABLE3_COLUMNS, TABLE3_CELLS):
            ours, paper = row[column], row[f"paper_{column}"]
            cells.append(_MISSING if ours is None and paper is None else f"{_percent(ours)} / {_percent(paper)}")
            base = _base(column)
            iqm, ci = row[f"{base}_iqm"], row[f"{base}_ci"]
            iqms.append(_MISSING if iqm is None else f"{_percent(iqm)} {_interval(ci)}".strip())
            sl = {"ci": row[f"{base}_seed_ci"], "method": row[f"{base}_seed_method"]}
            seeds.append(_MISSING if iqm is None else _with_seed_interval(_percent(iqm), sl))
            if iqm is None or paper is None:
                diffs.append(_MISSING)
                continue
            m = _paper_member(results, block, policy or row["sensor"], row["sensor"])
            mark = f" {HOLM_MARK}" if m.get("established") else ""
            text = _with_seed_interval(f"{100 * (iqm - paper):+.0f}", sl, paper, signed=True) + mark
            diffs.append(text)
        md_rows.append([row["sensor"], *cells])
        seed_rows.append([row["sensor"], *seeds])
        iqm_rows.append([row["sensor"], *iqms])
        diff_rows.append([row["sensor"], *diffs])
    n_seeds = max(
        (len(row[f"{_base(c)}_seeds"]) for row in rows for c in TABLE3_COLUMNS if row[f"{_base(c)}_seeds"]), default=1
    )
    paper_family = _family(results, "paper")
    lines = [
        "# Table 3: median success rate (%), ours / paper",
        "",
        *_md_table(["sensor", *_TABLE3_HEADERS], md_rows),
        "",
        "Cells: our median / the paper's median, in percent; – = not evaluated or not "
        "reported. own policy: the policy trained on that sensor; 360° / 90° policy: the "
        "camera360 / camera90 policy loaded on that sensor; 5 min: greedy evaluation; "
        "60 min: with online fine-tuning. Ours: the paper's metric (the median over the "
        f"repeats) per training seed, then the median over the {n_seeds} seed(s).",
        "",
        "## Interquartile mean and its seed-level 95 % confidence interval (%)",
        "",
        *_md_table(["sensor", *_TABLE3_HEADERS], seed_rows),
        "",
        "IQM: the mean of the middle half of all seed × repeat runs of the cell; [lo, hi]: the "
        "seed-level 95 % interval, what another set of trainings would give: the wider of a "
        "two-stage bootstrap (training seeds resampled, then repeats within each) and a t "
        f"interval over the per-seed IQMs ({T_MARK} = the t interval; docs/reproduce.md). Every "
        "claim about a policy rests on it; with one seed there is none (the IQM alone).",
        "",
        "## Interquartile mean and its repeat-level 95 % confidence interval (%)",
        "",
        *_md_table(["sensor", *_TABLE3_HEADERS], iqm_rows),
        "",
        "[lo, hi]: the repeat-level 95 % percentile bootstrap interval, repeats resampled "
        "within each training seed (docs/reproduce.md). It measures how precisely *these* "
        "trainings' success is known from this many repeats, not the spread between seeds "
        "(per-seed medians: results.json, and the points of Figs. 10-11).",
        "",
        "## Ours minus the paper (points)",
        "",
        *_md_table(["sensor", *_TABLE3_HEADERS], diff_rows),
        "",
        "Our IQM minus the paper's median, with our seed-level interval shifted by the paper's "
        "value (the paper publishes one number per cell and no spread, so this is not a paired "
        f"comparison); {HOLM_MARK} = established after Holm's correction over the family of "
        "distinct cells (a cell two columns show, a sensor's own policy and its 90° or 360° "
        "policy, counts once)."
        + (" " + _family_line(paper_family) + " p-values: `families.md`." if paper_family else ""),
        "",
    ]
    return [
        _write_text(out_dir / "table3.csv", _csv_text(header, csv_rows)),
        _write_text(out_dir / "table3.md", "\n".join(lines)),
    ]


def write_precision_table(results: Mapping[str, Any], out_dir: Path | str) -> list[Path]:
    """``precision.md``: the 60-minute greedy runs, per (policy, sensor): goals and collisions
    pooled over seeds, success with its 95 % Wilson interval, each seed's success and the
    seed-level interval of their mean."""
    block = _section(results, "precision")
    rows = []
    for policy in _ordered(results, block):
        for sensor in _ordered(results, block.get(policy) or {}):
            cell = _cell(block, policy, sensor)
            pooled = cell.get("pooled") if isinstance(cell.get("pooled"), Mapping) else {}
            if not pooled:
                continue
            seeds = " ".join(_percent(v) for v in cell.get("success") or [])
            sl = _seed_level(cell)
            rows.append(
                [
                    policy,
                    sensor,
                    str(pooled.get("goals")),
                    str(pooled.get("collisions")),
                    _percent(pooled.get("success")),
                    _interval(_ci(pooled)),
                    seeds,
                    _MISSING if not sl else f"{_percent(sl.get('estimate'))} {_seed_interval(cell)}",
                ]
            )
    if not rows:
        return []
    minutes = _section(results, "protocol").get("precision_minutes", 60)
    header = [
        "policy",
        "sensor",
        "goals",
        "collisions",
        "success %",
        "95 % Wilson CI",
        "per seed %",
        "mean over seeds, seed-level 95 % CI",
    ]
    lines = [
        f"# Precision evaluation: one {minutes:g}-minute greedy run per policy (training seed) and sensor",
        "",
        *_md_table(header, rows),
        "",
        "Success = goals / (goals + collisions), pooled over the training seeds' runs; the "
        "Wilson interval treats every goal attempt as a Bernoulli trial, so it measures "
        "evaluation noise only: the per-seed values show the spread between trainings, and the "
        f"last column is the mean of the per-seed successes with its seed-level interval ({T_MARK} = "
        "the t interval over the seeds; docs/reproduce.md).",
        "",
    ]
    return [_write_text(Path(out_dir) / "precision.md", "\n".join(lines))]


def write_versus(results: Mapping[str, Any], out_dir: Path | str) -> list[Path]:
    """``versus.md``: this run minus another variant's (``results["versus"]``), per cell, with
    the repeat-level and seed-level intervals and Holm's decisions over the family."""
    v = results.get("versus")
    if not isinstance(v, Mapping) or not v.get("cells"):
        return []

    def show(x: Any) -> str:
        return x if isinstance(x, str) else json.dumps(x)

    differs = ", ".join(f"{k} `{show(a)}` against `{show(b)}`" for k, (a, b) in (v.get("differs") or {}).items())
    rows = []
    for c in v["cells"]:
        ci = c.get("ci")
        rows.append(
            [
                str(c["policy"]),
                str(c["sensor"]),
                "5 min" if c["test"] == "5min" else "60 min fine-tuned",
                f"{100 * c['diff']:+.1f}",
                _interval(tuple(ci) if ci else None, signed=True),
                _seed_interval(c, signed=True),
                _p(_holm(c).get("p")),
                _p(_holm(c).get("p_holm")),
                _established(c),
            ]
        )
    header = [
        "policy",
        "sensor",
        "test",
        "IQM difference",
        "repeat-level 95 % CI",
        "seed-level 95 % CI",
        "p",
        "Holm p",
        "established",
    ]
    lines = [
        f"# This run minus [{v['other']}]({v['other']}/README.md) (points)",
        "",
        f"The runs differ in: {differs or 'nothing recorded in the protocol'}. Paired on the "
        "evaluation seeds: repeat r of training seed k of each run meets the same goal sequence.",
        "",
        *_md_table(header, rows),
        "",
        _CLAIMS_NOTE,
        _family_line(_family(results, "versus")),
        "",
    ]
    return [_write_text(Path(out_dir) / "versus.md", "\n".join(lines))]


#: What the columns of a table of comparisons mean (comparisons.md, versus.md).
_CLAIMS_NOTE = (
    "repeat-level CI: how precisely these trainings are measured (repeats resampled within each "
    "training seed); seed-level CI: what other trainings would give (training seed k of A with "
    f"seed k of B; {T_MARK} = the t interval over the per-seed differences, wider than the "
    "two-stage bootstrap); p: its two-sided p-value (the larger of the bootstrap's and the t "
    f"test's); Holm p and established: Holm's correction over the family at 5 %. A difference is "
    "claimed only when established."
)


def _describe(side: Mapping[str, Any]) -> str:
    test = "5 min" if side.get("test") == "5min" else "60 min fine-tuned"
    return f"{side.get('policy')} policy, {test}"


def write_comparisons(results: Mapping[str, Any], out_dir: Path | str) -> list[Path]:
    """``comparisons.md``: every comparison (A minus B, paired on the same evaluation seeds
    where both are on one stream): the IQM difference, the mean difference, the repeat-level
    and seed-level 95 % CIs and Holm's decisions over the family."""
    comps = [c for c in results.get("comparisons") or [] if isinstance(c, Mapping)]
    if not comps:
        return []
    rows = []
    for c in comps:
        a, b = c.get("a") or {}, c.get("b") or {}
        ci = c.get("ci")
        rows.append(
            [
                str(a.get("sensor")),
                _describe(a),
                _describe(b),
                f"{100 * c['diff']:+.1f}",
                f"{100 * c['mean_diff']:+.1f}",
                _interval(tuple(ci) if ci else None, signed=True),
                _seed_interval(c, signed=True),
                _p(_holm(c).get("p")),
                _p(_holm(c).get("p_holm")),
                _established(c),
                "yes" if c.get("paired", True) else "no",
            ]
        )
    header = [
        "sensor",
        "A",
        "B",
        "IQM(A) − IQM(B)",
        "mean difference",
        "repeat-level 95 % CI",
        "seed-level 95 % CI",
        "p",
        "Holm p",
        "established",
        "paired repeats",
    ]
    lines = [
        "# Comparisons: A minus B (points)",
        "",
        *_md_table(header, rows),
        "",
        "Paired repeats: repeat r of A and of B met the same goal sequence (evaluation stream, "
        "seed, r), so the difficulty of the sequence cancels, and the repeat-level interval "
        "resamples the pairs within each training seed; a fine-tuning on a stream of its own is "
        "compared unpaired with the 5-minute runs (each side's repeats resampled on their own). "
        "Mean difference: the mean of the paired differences, or the difference of the means. " + _CLAIMS_NOTE,
        _family_line(_family(results, "transfer")),
        "",
    ]
    return [_write_text(Path(out_dir) / "comparisons.md", "\n".join(lines))]


def write_families(results: Mapping[str, Any], out_dir: Path | str) -> list[Path]:
    """``families.md``: every family of comparisons (hsr.reproduce.study.families), its size and
    Holm's decisions, and each member's estimate, intervals and p-values."""
    fams = [f for f in results.get("families") or [] if isinstance(f, Mapping) and f.get("members")]
    if not fams:
        return []
    lines = [
        "# Families of comparisons, corrected by Holm's method",
        "",
        "Each family is one question asked of many cells; at 95 % per comparison, chance alone "
        "makes about 1 in 20 intervals exclude 0. Holm's step-down method keeps the probability "
        "of any false claim in a family at 5 %: the p-values (seed level: the larger of the "
        "two-stage bootstrap's and the t test's over the training seeds) are sorted, the i-th "
        "smallest of m is established while it is at most 0.05 / (m − i + 1). Estimates and "
        "intervals in points.",
        "",
        *_md_table(
            [
                "family",
                "what",
                "size",
                "seed-level CI excludes 0 (uncorrected)",
                "established (Holm)",
                "above 0",
                "below 0",
            ],
            [
                [
                    f["name"],
                    f.get("what", ""),
                    str(f["size"]),
                    str(f.get("uncorrected", _MISSING)),
                    str(f["established"]),
                    str(f["above"]),
                    str(f["below"]),
                ]
                for f in fams
            ],
        ),
        "",
    ]
    for f in fams:
        rows = []
        for m in f["members"]:
            ci = m.get("ci")
            sl = m.get("seed_level") or {}
            rows.append(
                [
                    str(m["label"]),
                    f"{100 * m['estimate']:+.1f}",
                    _interval(tuple(ci) if ci else None, signed=True),
                    _seed_interval(m, signed=True),
                    _p(sl.get("p_bootstrap")),
                    _p(sl.get("p_t")),
                    _p(m.get("p_holm")),
                    "yes" if m.get("established") else "no",
                ]
            )
        lines += [
            f"## {f['name']} ({f['size']})",
            "",
            *_md_table(
                [
                    "comparison",
                    "estimate",
                    "repeat-level 95 % CI",
                    "seed-level 95 % CI",
                    "p (bootstrap)",
                    "p (t)",
                    "Holm p",
                    "established",
                ],
                rows,
            ),
            "",
            _family_line(f),
            "",
        ]
    return [_write_text(Path(out_dir) / "families.md", "\n".join(lines))]


#: The name of the file of score matrices in rliable's layout (beside results.json).
RLIABLE_NAME = "rliable_scores.json"


def _matrix(cells: Mapping[str, Mapping[str, Any]]) -> tuple[list[str], list[list[float]]] | None:
    """(tasks, runs x tasks) of cells (task -> cell) whose runs have one shape, else None."""
    cols = {t: [v for r in c.get("runs") or [] for v in r] for t, c in cells.items() if c.get("runs")}
    shapes = {tuple(len(r) for r in c["runs"]) for t, c in cells.items() if c.get("runs")}
    if not cols or len(shapes) != 1:
        return None
    tasks = list(cols)
    return tasks, [list(row) for row in zip(*(cols[t] for t in tasks))]


def score_matrices(results: Mapping[str, Any]) -> dict[str, dict]:
    """Every score matrix of a results dict in rliable's layout: name -> {"tasks": sensors,
    "runs": [[training seed, repeat], ...], "scores": runs x tasks}. ``transfer/P`` and
    ``finetune/P``: policy P on every sensor (5 minutes greedy, 60 minutes fine-tuned);
    ``own/5min``: each sensor's own policy; ``precision/P`` and ``precision/own``: the one
    60-minute greedy run per seed. An ablation's results: ``CELL/own`` and ``CELL/P``."""
    out: dict[str, dict] = {}

    def add(name: str, cells: Mapping[str, Mapping[str, Any]]) -> None:
        m = _matrix(cells)
        if m is None:
            return
        first = next(c for c in cells.values() if c.get("runs"))
        seeds = first.get("seeds") or list(range(len(first["runs"])))
        runs = [[int(seed), r] for seed, reps in zip(seeds, first["runs"]) for r in range(len(reps))]
        out[name] = {"tasks": m[0], "runs": runs, "scores": m[1]}

    for block in ("transfer", "finetune"):
        for policy, row in _section(results, block).items():
            if isinstance(row, Mapping):
                add(f"{block}/{policy}", {s: row[s] for s in _ordered(results, row)})
    transfer = _section(results, "transfer")
    add("own/5min", {s: _cell(transfer, s, s) for s in _sensor_order(results) if _cell(transfer, s, s)})

    def precision(cells: Mapping[str, Mapping[str, Any]]) -> dict:
        return {s: {"seeds": c.get("seeds"), "runs": [[v] for v in c.get("success") or []]} for s, c in cells.items()}

    prec = _section(results, "precision")
    for policy, row in prec.items():
        if isinstance(row, Mapping) and len(row) > 1:
            add(f"precision/{policy}", precision({s: row[s] for s in _ordered(results, row)}))
    add("precision/own", precision({s: _cell(prec, s, s) for s in _sensor_order(results) if _cell(prec, s, s)}))
    by_cell: dict[str, dict[str, dict]] = {}
    for e in results.get("learning") or []:
        if isinstance(e, Mapping) and e.get("own"):
            by_cell.setdefault(f"{e['cell']}/own", {})[e["sensor"]] = {"runs": e["own"]["runs"]}
            for policy, runs in (e.get("reuse_runs") or {}).items():
                by_cell.setdefault(f"{e['cell']}/{policy}", {})[e["sensor"]] = {"runs": runs}
    for name, cells in by_cell.items():
        add(name, cells)
    return out


def write_rliable(results: Mapping[str, Any], out_dir: Path | str) -> list[Path]:
    """``rliable_scores.json``: :func:`score_matrices`, loadable into rliable
    (docs/reproduce.md, "rliable"); nothing when the results hold no runs."""
    matrices = score_matrices(results)
    if not matrices:
        return []
    doc = {
        "format": "rliable score matrices: name -> scores[run][task] (success fractions)",
        "load": "{k: numpy.array(m['scores']) for k, m in json.load(f)['matrices'].items()}",
        "matrices": matrices,
    }
    return [_write_text(Path(out_dir) / RLIABLE_NAME, json.dumps(doc, indent=1) + "\n")]


# --------------------------------------------------------------------------- figures


def fig9_training(results: Mapping[str, Any], path: Path | str) -> list[Path]:
    """Fig. 9 as learning curves: success during training (goals / (goals + collisions) per
    bin of training steps), the mean over seeds with its 95 % bootstrap band, one line per
    sensor (the thin lines: each seed)."""
    training = _section(results, "training")
    curves = []
    for sensor in _ordered(results, training):
        entry = training[sensor]
        curve = entry.get("curve") if isinstance(entry, Mapping) else None
        if isinstance(curve, Mapping) and curve.get("steps") and curve.get("mean"):
            curves.append((sensor, curve))
    if not curves:
        return []
    plt = _pyplot()
    colors = plt.get_cmap("tab10")
    with _figure(path, 1, 1, (8.0, 4.8)) as (_, axes):
        ax = axes[0, 0]
        for i, (sensor, curve) in enumerate(curves):
            x = np.asarray(curve["steps"], float)
            color = colors(i % 10)
            mean = np.array([np.nan if v is None else 100 * v for v in curve["mean"]])
            for seed_curve in curve.get("per_seed") or []:
                y = np.array([np.nan if v is None else 100 * v for v in seed_curve])
                ax.plot(x, y, color=color, linewidth=0.6, alpha=0.35)
            ax.plot(x, mean, color=color, linewidth=2, label=f"{sensor} ({len(curve.get('per_seed') or [])} seeds)")
            band = curve.get("ci") or []
            lo = np.array([np.nan if b is None else 100 * b[0] for b in band])
            hi = np.array([np.nan if b is None else 100 * b[1] for b in band])
            if band and np.isfinite(lo).any():
                ax.fill_between(x, lo, hi, color=color, alpha=0.18, linewidth=0)
        ax.set_ylim(0, 105)
        ax.set_xlabel("training steps (0.2 s each)")
        ax.set_ylabel("success during training (%)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc="lower right")
        ax.set_title("Fig. 9: learning curves, mean over seeds and 95 % CI band (ε-greedy, learning)")
    return [Path(path)]


def fig9_goals(results: Mapping[str, Any], path: Path | str) -> list[Path]:
    """The paper's Fig. 9: per sensor, how often each goal (index 0..15) was reached or ended in a
    collision during training, as grouped bars; one subplot per sensor."""
    training = _section(results, "training")
    panels = []
    for sensor in _ordered(results, training):
        entry = training[sensor]
        if not isinstance(entry, Mapping):
            continue
        success = np.asarray(entry.get("goal_success") or [], dtype=float).ravel()
        collision = np.asarray(entry.get("goal_collision") or [], dtype=float).ravel()
        if success.size or collision.size:
            panels.append((sensor, entry, success, collision))
    if not panels:
        return []
    ncols = min(3, len(panels))
    nrows = math.ceil(len(panels) / ncols)
    with _figure(path, nrows, ncols, (4.6 * ncols, 3.4 * nrows)) as (fig, axes):
        for ax, (sensor, entry, success, collision) in zip(axes.flat, panels):
            x = np.arange(max(success.size, collision.size))
            ax.bar(x[: success.size] - 0.2, success, width=0.4, color="tab:green", label="goal reached")
            ax.bar(x[: collision.size] + 0.2, collision, width=0.4, color="tab:red", label="collision")
            title = sensor
            if entry.get("steps") is not None and entry.get("wall_s") is not None:
                title += f" ({int(entry['steps']):,} steps, {float(entry['wall_s']) / 60:.0f} min)"
            ax.set_title(title, fontsize=10)
            ax.set_xticks(x)
            ax.tick_params(axis="x", labelsize=7)
            ax.set_xlabel("goal index")
            ax.set_ylabel("episodes (count)")
            ax.grid(axis="y", alpha=0.3)
        for ax in axes.flat[len(panels) :]:
            ax.set_visible(False)
        handles, labels = axes.flat[0].get_legend_handles_labels()
        fig.legend(handles, labels, loc="upper center", bbox_to_anchor=(0.5, 0.0), ncols=2)
        fig.suptitle("Fig. 9: goals reached and collisions per goal during training")
    return [Path(path)]


def _seed_points(ax: Any, cells: Sequence[Mapping[str, Any]], labels: Sequence[str]) -> np.ndarray:
    """Per cell at x = 1..n: every training seed's median (the paper's metric) as a dot, the
    IQM over all runs as a bar with its 95 % CI as the error bar (the seed-level interval when
    the runs have more than one seed, else the repeat-level one); percent. Returns x."""
    x = np.arange(1, len(cells) + 1)
    seed_level = any(_seed_ci(c) is not None for c in cells)
    dots = "each seed (median of repeats)"
    iqm_label = f"ours: IQM, {'seed' if seed_level else 'repeat'}-level 95 % CI"
    for xi, cell in zip(x, cells):
        seeds = cell.get("per_seed")
        values = np.asarray(seeds if isinstance(seeds, Sequence) and seeds else _repeats(cell), float)
        offsets = np.linspace(-0.15, 0.15, values.size) if values.size > 1 else np.zeros(values.size)
        ax.scatter(xi + offsets, values * 100, s=22, color="tab:blue", alpha=0.75, zorder=3, label=dots)
        dots = "_nolegend_"
        iqm, ci = _iqm(cell), (_seed_ci(cell) if seed_level else _ci(cell))
        centre = iqm if iqm is not None else _median(cell)
        if centre is None:
            continue
        err = None if ci is None else [[100 * (centre - ci[0])], [100 * (ci[1] - centre)]]
        ax.errorbar(
            [xi + 0.28],
            [100 * centre],
            yerr=err,
            fmt="s",
            color="tab:orange",
            capsize=4,
            markersize=6,
            zorder=4,
            label=iqm_label,
        )
        iqm_label = "_nolegend_"
    ax.set_xticks(x, labels)
    ax.set_xlim(0.4, len(cells) + 0.6)
    ax.set_ylim(-3, 105)  # points at 0 % stay visible
    ax.set_ylabel("success rate (%)")
    ax.grid(axis="y", alpha=0.3)
    return x


def _paper_markers(ax: Any, x: np.ndarray, sensors: Sequence[str], column: str) -> None:
    """The paper's Table 3 values of ``column`` as black crosses at the sensors' x."""
    index = TABLE3_COLUMNS.index(column)
    points = [
        (xi, PAPER_TABLE3[s][index])
        for xi, s in zip(x, sensors)
        if s in PAPER_TABLE3 and PAPER_TABLE3[s][index] is not None
    ]
    if points:
        px, py = zip(*points)
        ax.scatter(px, py, marker="x", color="black", s=60, zorder=5, label="paper median")


def _legend(ax: Any) -> None:
    ax.legend(loc="lower left", fontsize=8)


def _repeats_by_sensor(
    results: Mapping[str, Any], block: Mapping[str, Any], policy: str | None
) -> tuple[list[str], list[np.ndarray]]:
    """Sensors with repeats and their repeats: of ``policy`` on each sensor, or of each
    sensor's own policy when ``policy`` is None."""
    names = block if policy is None else block.get(policy)
    if not isinstance(names, Mapping):
        return [], []
    sensors, data = [], []
    for sensor in _ordered(results, names):
        repeats = _repeats(_cell(block, sensor if policy is None else policy, sensor))
        if repeats.size:
            sensors.append(sensor)
            data.append(repeats)
    return sensors, data


def fig10_own(results: Mapping[str, Any], path: Path | str) -> list[Path]:
    """Fig. 10: success of each sensor's own policy: every seed's median and the IQM with its
    95 % CI (percent), the laser's own IQM as the reference line and the paper's medians as
    crosses."""
    transfer = _section(results, "transfer")
    sensors, _ = _repeats_by_sensor(results, transfer, None)
    if not sensors:
        return []
    with _figure(path, 1, 1, (1.3 * len(sensors) + 3.5, 4.5)) as (_, axes):
        ax = axes[0, 0]
        x = _seed_points(ax, [_cell(transfer, s, s) for s in sensors], sensors)
        laser_cell = _cell(transfer, "laser", "laser")
        laser = _iqm(laser_cell) if _iqm(laser_cell) is not None else _median(laser_cell)
        if laser is not None:
            ax.axhline(laser * 100, color="tab:gray", linestyle="--", label="laser reference")
        _paper_markers(ax, x, sensors, "own_5min_median")
        _legend(ax)
        ax.set_xlabel("sensor (policy trained and evaluated on it)")
        ax.set_title("Fig. 10: own-policy success, 5 min greedy evaluation")
    return [Path(path)]


def fig11(results: Mapping[str, Any], path: Path | str, policy: str, kind: str) -> list[Path]:
    """One panel of Fig. 11: the ``policy`` (camera90 / camera360) loaded on every sensor,
    5 min greedy (``kind="5min"``) or 60 min with online fine-tuning (``"60min"``).

    Every seed's median and the IQM with its 95 % CI, percent; a gray segment per sensor at
    the IQM of the sensor's own policy (what loading a foreign policy is compared with); the paper's value
    as a cross.
    """
    if (policy, kind) not in _FIG11_COLUMN:
        raise ValueError(f"fig11: policy must be camera90/camera360 and kind 5min/60min, got {policy!r}, {kind!r}")
    block = _section(results, "transfer" if kind == "5min" else "finetune")
    sensors, _ = _repeats_by_sensor(results, block, policy)
    if not sensors:
        return []
    transfer = _section(results, "transfer")
    letter = next(k for k, (p, q, _) in _FIG11_PANELS.items() if (p, q) == (policy, kind))
    mode = "5 min greedy" if kind == "5min" else "60 min with online fine-tuning"
    with _figure(path, 1, 1, (1.3 * len(sensors) + 3.5, 4.5)) as (_, axes):
        ax = axes[0, 0]
        x = _seed_points(ax, [_cell(block, policy, s) for s in sensors], sensors)
        label = "own-policy IQM"
        for xi, sensor in zip(x, sensors):
            own_cell = _cell(transfer, sensor, sensor)
            own = _iqm(own_cell) if _iqm(own_cell) is not None else _median(own_cell)
            if own is not None:
                ax.hlines(own * 100, xi - 0.35, xi + 0.35, colors="tab:gray", linewidth=3, zorder=4, label=label)
                label = "_nolegend_"
        _paper_markers(ax, x, sensors, _FIG11_COLUMN[(policy, kind)])
        _legend(ax)
        ax.set_xlabel(f"sensor the {policy} policy is loaded on")
        ax.set_title(f"Fig. 11{letter}: {policy} policy on every sensor, {mode}")
    return [Path(path)]


def fig_transfer_heatmap(results: Mapping[str, Any], path: Path | str) -> list[Path]:
    """The full 5 min transfer matrix: median success (%) of the policy trained on each row's
    sensor evaluated on each column's sensor; gray = not evaluated."""
    transfer = _section(results, "transfer")
    policies = [p for p in _ordered(results, transfer) if isinstance(transfer[p], Mapping)]
    evals = _ordered(results, {s for p in policies for s in transfer[p]})
    matrix = np.full((len(policies), len(evals)), np.nan)
    for i, policy in enumerate(policies):
        for j, sensor in enumerate(evals):
            value = _median(_cell(transfer, policy, sensor))
            if value is not None:
                matrix[i, j] = value * 100
    if not np.isfinite(matrix).any():
        return []
    with _figure(path, 1, 1, (1.1 * len(evals) + 3.0, 0.8 * len(policies) + 2.2)) as (fig, axes):
        ax = axes[0, 0]
        cmap = _pyplot().get_cmap("viridis").with_extremes(bad="lightgray")
        image = ax.imshow(np.ma.masked_invalid(matrix), cmap=cmap, vmin=0, vmax=100)
        for (i, j), value in np.ndenumerate(matrix):
            finite = math.isfinite(value)
            ax.text(
                j,
                i,
                f"{value:.0f}" if finite else _MISSING,
                ha="center",
                va="center",
                fontsize=9,
                color="black" if finite and value > 60 else "white",
            )
        ax.set_xticks(range(len(evals)), evals, rotation=30, ha="right")
        ax.set_yticks(range(len(policies)), policies)
        ax.set_xlabel("evaluated on")
        ax.set_ylabel("policy trained on")
        ax.set_title("Transfer matrix: median success (%), 5 min greedy")
        fig.colorbar(image, ax=ax, label="median success (%)")
    return [Path(path)]


def fig_estimation(
    results: Mapping[str, Any], path: Path | str, title: str = "Range estimation error per source of the estimate"
) -> list[Path]:
    """Estimation error: one subplot per (layout, estimator) present, MAE (m) against the
    camera FOV, one line per source code, "all unknown" in bold; NaN points skipped."""
    entries = [
        e
        for e in _estimation(results)
        if _fov(e) is not None and e.get("mae") is not None and math.isfinite(float(e["mae"]))
    ]
    combos = _combos(entries)
    if not combos:
        return []
    ncols = min(2, len(combos))
    nrows = math.ceil(len(combos) / ncols)
    # One scale and one colour per source code in every panel (the recordings' colours).
    with _figure(path, nrows, ncols, (5.5 * ncols, 3.8 * nrows), sharey=True) as (fig, axes):
        for ax, (layout, estimator) in zip(axes.flat, combos):
            group = [e for e in entries if (str(e.get("layout")), str(e.get("estimator"))) == (layout, estimator)]
            fovs = sorted({_fov(e) for e in group})
            for source in _source_order(str(e.get("source")) for e in group):
                fx, my = zip(*sorted((_fov(e), float(e["mae"])) for e in group if str(e.get("source")) == source))
                bold = source == "all unknown"
                ax.plot(
                    fx,
                    my,
                    marker="o",
                    label=source,
                    linewidth=2.8 if bold else 1.4,
                    color=SOURCE_COLORS.get(source),
                    zorder=3 if bold else 2,
                )
            ax.set_xticks(fovs, [f"{f:g}" for f in fovs])
            ax.set_xlabel("camera FOV (°)")
            ax.set_ylabel("MAE (m)")
            ax.set_title(f"layout: {layout}, estimator: {estimator}", fontsize=10)
            ax.grid(alpha=0.3)
            ax.legend(fontsize=7, title="source", title_fontsize=8)
        for ax in axes.flat[len(combos) :]:
            ax.set_visible(False)
        fig.suptitle(title)
    return [Path(path)]


# --------------------------------------------------------------------------- estimation table


def write_estimation_table(
    results: Mapping[str, Any], out_dir: Path | str, stem: str = "estimation", title: str = "Range estimation error"
) -> list[Path]:
    """Write ``<stem>.csv`` (one line per entry; mae in metres, ``nan`` when undefined)
    and ``<stem>.md`` (per (layout, estimator): rows = source, columns = FOV, cells =
    "MAE (count)"); nothing when the results have no estimation entries."""
    entries = _estimation(results)
    if not entries:
        return []
    out_dir = Path(out_dir)
    header = ["layout", "estimator", "sensor", "fov", "source", "mae", "count"]
    csv_rows = []
    for e in entries:
        fov, mae = _fov(e), e.get("mae")
        csv_rows.append(
            [
                str(e.get("layout")),
                str(e.get("estimator")),
                str(e.get("sensor", "")),
                "" if fov is None else f"{fov:g}",
                str(e.get("source")),
                "nan" if mae is None else f"{float(mae):.6f}",
                "" if e.get("count") is None else str(int(e["count"])),
            ]
        )
    lines = [f"# {title} (MAE in m, count of beams in parentheses)", ""]
    for layout, estimator in _combos(entries):
        group = [e for e in entries if (str(e.get("layout")), str(e.get("estimator"))) == (layout, estimator)]
        fovs = sorted({f for f in map(_fov, group) if f is not None})
        cells: dict[tuple[str, float], str] = {}
        for e in group:
            fov, mae = _fov(e), e.get("mae")
            if fov is None:
                continue
            value = _MISSING if mae is None or not math.isfinite(float(mae)) else f"{float(mae):.3f}"
            count = "" if e.get("count") is None else f" ({int(e['count'])})"
            cells[(str(e.get("source")), fov)] = value + count
        sources = _source_order(str(e.get("source")) for e in group)
        rows = [[source, *(cells.get((source, f), _MISSING) for f in fovs)] for source in sources]
        lines += [
            f"## layout `{layout}`, estimator `{estimator}`",
            "",
            *_md_table(["source", *(f"{f:g}°" for f in fovs)], rows),
            "",
        ]
    return [
        _write_text(out_dir / f"{stem}.csv", _csv_text(header, csv_rows)),
        _write_text(out_dir / f"{stem}.md", "\n".join(lines)),
    ]


# --------------------------------------------------------------------------- all figures


def write_figures(results: Mapping[str, Any], out_dir: Path | str) -> list[Path]:
    """Write every figure whose data exist (Fig. 9 as learning curves and per goal, 10,
    11 a-d, the transfer heatmap, the estimation MAE) into ``out_dir``; returns the paths
    written."""
    out_dir = Path(out_dir)
    written = fig9_training(results, out_dir / "fig9_training.png")
    written += fig9_goals(results, out_dir / "fig9_goals.png")
    written += fig10_own(results, out_dir / "fig10_own.png")
    for policy, kind, name in _FIG11_PANELS.values():
        written += fig11(results, out_dir / name, policy, kind)
    written += fig_transfer_heatmap(results, out_dir / "transfer_heatmap.png")
    written += fig_estimation(results, out_dir / "estimation_mae.png")
    return written
