"""``sync/*`` (the 360 rig): whether a step got a new pair, the pair's back - front stamp
offset, and the synchronizer's drop counters (from the step traces)."""

from __future__ import annotations

import numpy as np
import rerun as rr

from hsr.viz._columns import Batch
from hsr.viz._envview import EnvView
from hsr.viz._sink import Sink
from hsr.viz.blueprint import SERIES_COLORS


class SyncLogger:
    pending = 0  #: rows buffered here (none: it sends from the recorder's batches)

    def __init__(self, sink: Sink) -> None:
        self.sink = sink

    def attach(self, view: EnvView, seen: dict) -> None:
        if not view.is_rig:
            if seen["rig"]:  # a rig came before this environment
                self.sink.log("sync", rr.Clear(recursive=True))
            return
        n = len(view.sub_cameras)
        self.sink.later(
            "sync/offset", rr.SeriesLines(names="back - front stamp (s)", colors=SERIES_COLORS[4], widths=1.5)
        )
        # One colour per camera (SERIES_COLORS has 8; more cameras cycle).
        self.sink.later(
            "sync/dropped",
            rr.SeriesLines(
                names=[f"cam{k}" for k in range(n)],
                colors=[SERIES_COLORS[k % len(SERIES_COLORS)] for k in range(n)],
                widths=1.5,
            ),
        )
        self.sink.later("sync/synced", rr.SeriesPoints(names="new pair", colors=SERIES_COLORS[2], marker_sizes=4.0))

    def flush(self, b: Batch, view: EnvView) -> None:
        if not view.is_rig:
            return
        synced = b.columns["synced"]
        self.sink.send("sync/synced", b.times, rr.Scalars.columns(scalars=synced.astype(np.float64)))
        back = np.asarray(view.sub_camera_owner) == 1
        rows, offsets = [], []
        for i, (t, ok) in enumerate(zip(b.traces, synced)):
            if ok and t is not None and t.sets:
                stamps = np.asarray(t.sets[-1])  # the set the pipeline stepped on
                rows.append(i)
                offsets.append(float(stamps[back].mean() - stamps[~back].mean()))
        if rows:
            self.sink.send(
                "sync/offset", self.sink.times(b.steps[rows], b.episodes[rows]), rr.Scalars.columns(scalars=offsets)
            )
        drops = [t.dropped for t in b.traces if t is not None and t.dropped is not None]
        if len(drops) == b.n:
            d = np.asarray(drops, np.float64)
            self.sink.send(
                "sync/dropped", b.times, rr.Scalars.columns(scalars=d.reshape(-1)).partition(np.full(b.n, d.shape[1]))
            )
