"""``eval/*``: the running goals, collisions, success rate and repeat of an evaluation, and
its final report as a markdown table."""

from __future__ import annotations

import numpy as np
import rerun as rr

from hsr.viz._sink import Sink
from hsr.viz.blueprint import SERIES_COLORS

SERIES = ("goals", "collisions", "success", "repeat")
#: ``eval/repeat`` has no view (it is in the report); kept for scripts
COLORS = (SERIES_COLORS[2], SERIES_COLORS[3], SERIES_COLORS[0], SERIES_COLORS[7])


class EvalLogger:
    def __init__(self, sink: Sink) -> None:
        self.sink = sink
        self.rows: list[tuple] = []  # (step, episode, repeat, goals, collisions)
        for name, color in zip(SERIES, COLORS):
            sink.later(f"eval/{name}", rr.SeriesLines(names=name, colors=color, widths=1.5))

    @property
    def pending(self) -> int:
        """Rows buffered (the recorder flushes at its batch size)."""
        return len(self.rows)

    def attach(self, view, seen: dict) -> None:
        pass

    def flush(self, b, view) -> None:
        pass

    def add(self, step: int, episode: int, d: dict) -> None:
        self.rows.append((step, episode, int(d.get("repeat", 0)), int(d.get("goals", 0)), int(d.get("collisions", 0))))

    def flush_rows(self) -> None:
        rows, self.rows = self.rows, []
        if not rows:
            return
        t = self.sink.times([r[0] for r in rows], [r[1] for r in rows])
        rep, goals, coll = (np.array([r[i] for r in rows], np.float64) for i in (2, 3, 4))
        with np.errstate(invalid="ignore", divide="ignore"):
            success = np.where(goals + coll > 0, goals / (goals + coll), 0.0)
        for name, v in zip(SERIES, (goals, coll, success, rep)):
            self.sink.send(f"eval/{name}", t, rr.Scalars.columns(scalars=v))

    def report(self, report: dict, step: int, episode: int) -> None:
        """The report of :func:`hsr.rl.evaluate` at ``eval/report``."""
        minutes = report.get("minutes", "?")
        minutes = f"{minutes:g}" if isinstance(minutes, (int, float)) else str(minutes)
        # ###: an H1 fills the small text view
        lines = [
            f"### Evaluation: {report.get('policy', '?')}",
            "",
            f"{minutes} simulated minutes per repeat{', fine-tuning' if report.get('finetune') else ''}",
            "",
            "| repeat | goals | collisions | success |",
            "|---:|---:|---:|---:|",
        ]
        for r in report.get("repeats", []):
            lines.append(f"| {r['repeat']} | {r['goals']} | {r['collisions']} | {r['success']:.1%} |")
        if "median_success" in report:
            lines += ["", f"**median success: {report['median_success']:.1%}**"]
        self.sink.send(
            "eval/report",
            self.sink.times([step], [episode]),
            rr.TextDocument.columns(text=["\n".join(lines)], media_type=["text/markdown"]),
        )
