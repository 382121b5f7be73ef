"""``rl/*``: each step's action and reward, each episode's return, and the agent's Q-values,
epsilon and loss (from the trainer's or evaluator's callbacks)."""

from __future__ import annotations

import numpy as np
import rerun as rr

from hsr.viz._arrow import bar_chart_column
from hsr.viz._columns import Batch, stack
from hsr.viz._sink import Sink
from hsr.viz.blueprint import ACTION_NAMES, SERIES_COLORS

#: (name, colour) of the line series
SERIES = (
    ("action", SERIES_COLORS[0]),
    ("reward", SERIES_COLORS[2]),
    ("epsilon", SERIES_COLORS[4]),
    ("loss", SERIES_COLORS[3]),
)


class RLLogger:
    def __init__(self, sink: Sink) -> None:
        self.sink = sink
        self.agent_rows: list[tuple] = []  # (step, episode, q, epsilon, loss)
        self.returns: list[tuple] = []  # (step, episode, return, length)
        for name, color in SERIES:
            sink.later(f"rl/{name}", rr.SeriesLines(names=name, colors=color, widths=1.5))
        # One point per episode: a line of one or two points is invisible.
        sink.later("rl/return", rr.SeriesPoints(names="return", colors=SERIES_COLORS[1], marker_sizes=4.0))
        # Q - max Q: the greedy action at 0, named (a BarChart has no category labels).
        sink.later("rl/q_rel", rr.SeriesLines(names=list(ACTION_NAMES), colors=list(SERIES_COLORS[:5]), widths=1.5))

    @property
    def pending(self) -> int:
        """Rows buffered (the recorder flushes at its batch size)."""
        return len(self.agent_rows)

    def attach(self, view, seen: dict) -> None:
        pass

    def flush(self, b: Batch, view) -> None:
        self.sink.send("rl/action", b.times, rr.Scalars.columns(scalars=b.columns["action"]))
        self.sink.send("rl/reward", b.times, rr.Scalars.columns(scalars=b.columns["reward"]))

    def add_agent(self, step: int, episode: int, q, epsilon, loss) -> None:
        self.agent_rows.append(
            (
                step,
                episode,
                None if q is None else np.asarray(q, np.float32).reshape(-1),
                None if epsilon is None else float(epsilon),
                None if loss is None else float(loss),
            )
        )

    def shift(self, d_step: int, d_episode: int) -> None:
        self.returns = [(r[0] + d_step, r[1] + d_episode) + r[2:] for r in self.returns]

    def _q(self, sel: list, t) -> None:
        """``rl/q`` (raw, a bar chart per row) and ``rl/q_rel`` (``q - q.max()``, scalars)."""
        if len({len(r[2]) for r in sel}) == 1:
            q = stack([r[2] for r in sel])
            self.sink.send("rl/q", t, [bar_chart_column(q)])
        else:  # ragged (never for one agent): one row at a time
            for r in sel:
                self.sink.send("rl/q", self.sink.times([r[0]], [r[1]]), [bar_chart_column(r[2][None, :])])
        rel = [r[2] - r[2].max() for r in sel]
        self.sink.send("rl/q_rel", t, rr.Scalars.columns(scalars=np.concatenate(rel)).partition([len(v) for v in rel]))

    def flush_rows(self) -> None:
        """The agent's rows and the episode returns buffered since the last flush."""
        rows, self.agent_rows = self.agent_rows, []
        for path, idx in (("rl/q", 2), ("rl/epsilon", 3), ("rl/loss", 4)):
            sel = [r for r in rows if r[idx] is not None]
            if not sel:
                continue
            t = self.sink.times([r[0] for r in sel], [r[1] for r in sel])
            if path != "rl/q":
                self.sink.send(path, t, rr.Scalars.columns(scalars=np.array([r[idx] for r in sel])))
            else:
                self._q(sel, t)
        rets, self.returns = self.returns, []
        if rets:
            self.sink.send(
                "rl/return",
                self.sink.times([r[0] for r in rets], [r[1] for r in rets]),
                rr.Scalars.columns(scalars=np.array([r[2] for r in rets], np.float64)),
            )
