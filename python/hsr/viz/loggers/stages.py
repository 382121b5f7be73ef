"""``stages/*``: the planner's ranges by source, the laser, the estimates, the per-slot error
against the truth, the pipeline's X and Y and the ``map`` estimator's occupied cells (from the
step traces)."""

from __future__ import annotations

import numpy as np
import rerun as rr

from hsr.names import SOURCE_NAMES, SOURCES
from hsr.viz._arrow import bar_chart_column
from hsr.viz._columns import Batch, palette, stack, top_down, top_down_xy
from hsr.viz._envview import EnvView
from hsr.viz._sink import Sink

UNKNOWN_COLOR = (150, 150, 150, 255)  #: Fig. 2: the unknown slots Z, one colour
LASER_COLOR = (230, 230, 230, 255)
NO_RETURN_ALPHA = 70  #: beams with no return (+inf) are drawn to range_max, faded
RING_COLOR = (80, 80, 80, 255)
RING_RADII = (1.0, 2.0, 3.0)  #: m, range rings of the 2-D views, and one at range_max
_MEASURED = SOURCE_NAMES.index("measured")
#: the slots stages/estimates rings: filled from memory (reprojection, Algorithm 3, the map)
_ESTIMATED = tuple(SOURCE_NAMES.index(n) for n in ("geometric", "back value", "mapped"))
#: stages/map: an occupied cell's colour, from occupancy probability 0.5 (dim) to 1 (the
#: "mapped" source colour)
MAP_DIM_COLOR = (60, 70, 80)
MAP_COLOR = SOURCES[SOURCE_NAMES.index("mapped")].color


class StagesLogger:
    pending = 0  #: rows buffered here (none: it sends from the recorder's batches)

    def __init__(self, sink: Sink) -> None:
        self.sink = sink

    def attach(self, view: EnvView, seen: dict) -> None:
        sink = self.sink
        if not view.has_pipeline and seen["pipeline"]:  # a camera came before this laser
            for path in ("stages/X", "stages/Y", "stages/estimates", "stages/laser"):
                sink.log(path, rr.Clear(recursive=False))
        sink.log("stages", rr.AnnotationContext([(s.code, s.name, s.color) for s in SOURCES]), static=True)
        for ring in range_rings(view.range_max):  # static: a later environment's rings win
            sink.log("stages/rings", ring, static=True)
        sink.later("stages/laser", rr.Points2D.from_fields(radii=0.05, colors=LASER_COLOR, draw_order=30.0))
        # show_labels=False: the class (source) label stays on hover; 24 labels are a pile of text.
        sink.later("stages/ranges", rr.Arrows2D.from_fields(show_labels=False))
        sink.later("stages/estimates", rr.Points2D.from_fields(radii=0.09, draw_order=20.0, show_labels=False))
        sink.later(
            "stages/mae",
            rr.SeriesLines(names=["measured slots", "estimated slots"], colors=[SOURCES[0].color, SOURCES[3].color]),
        )
        if view.map_cell_size is not None:  # squares of a cell's width, beneath the ranges
            sink.later("stages/map", rr.Points2D.from_fields(radii=view.map_cell_size / 2, draw_order=5.0))
        elif seen.get("map"):  # a map estimator came before this one
            sink.log("stages/map", rr.Clear(recursive=False))
        if view.has_pipeline:
            self.beam_colors = palette(len(view.beam_angles))
            n_slots = len(view.slot_angles)
            self.beam_of_slot = np.full(n_slots, -1, np.int64)  # colour lookup: Y's slot -> X's beam
            self.beam_of_slot[view.slot_of_beam] = np.arange(len(view.slot_of_beam))

    def flush(self, b: Batch, view: EnvView) -> None:
        c, n, send, sa = b.columns, b.n, self.sink.send, view.slot_angles
        ranges = c["ranges"].astype(np.float64)
        source = c["source"].astype(np.uint16)
        k = ranges.shape[1]
        send(
            "stages/ranges",
            b.times,
            rr.Arrows2D.columns(vectors=top_down(ranges, sa).reshape(-1, 2), class_ids=source.reshape(-1)).partition(
                np.full(n, k)
            ),
        )
        if view.has_pipeline:  # cameras (for the laser, stages/ranges is the laser)
            laser = c["laser"].astype(np.float64)
            send(
                "stages/laser",
                b.times,
                rr.Points2D.columns(positions=top_down(laser, view.laser_angles).reshape(-1, 2)).partition(
                    np.full(n, laser.shape[1])
                ),
            )
            est = np.isin(source, _ESTIMATED)
            send(
                "stages/estimates",
                b.times,
                rr.Points2D.columns(
                    positions=top_down(ranges, sa)[est].reshape(-1, 2), class_ids=source[est]
                ).partition(est.sum(axis=1)),
            )
        truth = c["exact"].astype(np.float64) if view.truth_is_laser and "exact" in c else view.true_ranges(c["pose"])
        err = ranges - truth
        send("stages/error", b.times, [bar_chart_column(err.astype(np.float32))])
        measured = source == _MEASURED
        with np.errstate(invalid="ignore"):
            abs_err = np.abs(err)
            mae_m = np.where(measured.any(1), (abs_err * measured).sum(1) / measured.sum(1), np.nan)
            mae_e = np.where((~measured).any(1), (abs_err * ~measured).sum(1) / (~measured).sum(1), np.nan)
        send(
            "stages/mae", b.times, rr.Scalars.columns(scalars=np.c_[mae_m, mae_e].reshape(-1)).partition(np.full(n, 2))
        )
        if view.has_pipeline:
            self._xy(b, view)
        if view.map_cell_size is not None:
            self._map(b)

    def _map(self, b: Batch) -> None:
        """The map's occupied cells (the trace's ``map_occupied``), top-down in the robot frame,
        coloured by occupancy probability, at the steps that stepped."""
        rows = [i for i, t in enumerate(b.traces) if t is not None and t.map_occupied is not None]
        if not rows:
            return
        cells = [b.traces[i].map_occupied for i in rows]
        xyp = np.concatenate(cells)
        t = np.clip((xyp[:, 2] - 0.5) / 0.5, 0.0, 1.0)[:, None]
        rgb = np.asarray(MAP_DIM_COLOR) * (1 - t) + np.asarray(MAP_COLOR) * t
        colors = np.c_[np.round(rgb), np.full(len(xyp), 255)].astype(np.uint8)
        self.sink.send(
            "stages/map",
            self.sink.times(b.steps[rows], b.episodes[rows]),
            rr.Points2D.columns(positions=top_down_xy(xyp[:, :2]), colors=colors).partition([len(c) for c in cells]),
        )

    def _xy(self, b: Batch, view: EnvView) -> None:
        """X (homogenized beams, one colour each) and Y (the pipeline's layout.sort of X: the
        beams' colours in their slots, the unknown slots grey), at the steps that stepped."""
        rows = [i for i, t in enumerate(b.traces) if t is not None and t.x is not None]
        if not rows:
            return
        rmax, m = view.range_max, len(rows)
        tx = self.sink.times(b.steps[rows], b.episodes[rows])
        X = stack([b.traces[i].x for i in rows]).astype(np.float64)
        Y = stack([b.traces[i].y for i in rows]).astype(np.float64)
        nb, k = X.shape[1], Y.shape[1]
        miss = ~np.isfinite(X)
        colors = np.broadcast_to(self.beam_colors, (m, nb, 4)).copy()
        colors[miss, 3] = NO_RETURN_ALPHA
        self.sink.send(
            "stages/X",
            tx,
            rr.Arrows2D.columns(
                vectors=top_down(np.where(miss, rmax, X), view.beam_angles).reshape(-1, 2), colors=colors.reshape(-1, 4)
            ).partition(np.full(m, nb)),
        )
        unknown, no_ret = np.isnan(Y), np.isposinf(Y)
        ycol = np.empty((m, k, 4), np.uint8)
        known = self.beam_of_slot >= 0
        ycol[:, known] = self.beam_colors[self.beam_of_slot[known]]
        ycol[unknown] = UNKNOWN_COLOR
        ycol[no_ret, 3] = NO_RETURN_ALPHA
        self.sink.send(
            "stages/Y",
            tx,
            rr.Arrows2D.columns(
                vectors=top_down(np.where(unknown | no_ret, rmax, Y), view.slot_angles).reshape(-1, 2),
                colors=ycol.reshape(-1, 4),
            ).partition(np.full(m, k)),
        )


def range_rings(range_max: float) -> tuple[rr.LineStrips2D, rr.Points2D]:
    """Closed circles at :data:`RING_RADII` below ``range_max`` and at ``range_max``, and their
    labels in metres as points on each circle, behind and to the right (a strip's label sits at
    its centroid: the centre, for every circle). A circle is the same in the scans' (u, v) =
    (-y, -x) frame."""
    radii = np.array([r for r in RING_RADII if r < range_max] + [range_max])
    t = np.linspace(0.0, 2 * np.pi, 73)
    circle = np.c_[np.sin(t), np.cos(t)]
    lines = rr.LineStrips2D([r * circle for r in radii], colors=RING_COLOR, radii=0.006, draw_order=0.0)
    marks = rr.Points2D(
        np.c_[radii, radii] * np.sqrt(0.5),
        radii=0.01,
        colors=RING_COLOR,
        labels=[f"{r:g} m" for r in radii],
        show_labels=True,
        draw_order=0.0,
    )
    return lines, marks
