"""The default Rerun blueprint of an hsr recording: the viewer opens on a useful layout.

Left: the 3D world (arena, goals, robot, its trajectory, the sensors, the camera frusta with
their depth images and clouds) over the time series (rl, estimation error, sync, eval).
Right: the scans, top-down in the robot frame with forward up (the final 24 beams coloured
by source code with the true laser as grey dots and the geometric estimates ringed; the
homogenized beams X and the sorted slots Y coloured as in the paper's Fig. 2), over the bar
charts (Q-values, per-slot error) and the depth images. Views are only added for what the
recording holds (no X/Y for the laser, no sync outside the 360 rig, ...).
"""

from __future__ import annotations

import rerun.blueprint as rrb

__all__ = ["default_blueprint"]


def default_blueprint(recorder=None) -> rrb.Blueprint:
    """The blueprint for ``recorder`` (a :class:`hsr.viz.Recorder`; None: every view)."""
    stages = set(getattr(recorder, "stages", ())) or {"world", "sensors", "stages", "sync", "rl", "eval"}
    seen = getattr(recorder, "seen", None) or {}
    attached = seen.get("envs", 0) > 0
    has_pipeline = seen.get("pipeline", False) or not attached
    has_rig = seen.get("rig", False) or not attached
    n_cams = seen.get("cameras", 0)
    max_steps = seen.get("max_steps", 0) or 500
    rmax = (seen.get("range_max", 0.0) or 3.5) + 0.3

    left = []
    if stages & {"world", "sensors"}:
        # The trajectory is one segment per step: show the last episode's worth of them.
        trail = rrb.VisibleTimeRanges(rrb.VisibleTimeRange(
            "step", start=rrb.TimeRangeBoundary.cursor_relative(seq=-max_steps),
            end=rrb.TimeRangeBoundary.cursor_relative(seq=0)))
        left.append(rrb.Spatial3DView(name="world", origin="world",
                                      overrides={"world/trajectory": trail}))
    series = []
    if "rl" in stages:
        series.append(rrb.TimeSeriesView(name="rl", origin="rl"))
    if "stages" in stages:
        series.append(rrb.TimeSeriesView(name="estimation error (m)", origin="stages",
                                         contents="$origin/mae"))
    if "sync" in stages and has_rig:
        series.append(rrb.TimeSeriesView(name="sync", origin="sync"))
    if "eval" in stages:
        series.append(rrb.TimeSeriesView(name="eval", origin="eval"))
    if series:
        left.append(rrb.Tabs(*series))

    right = []
    bounds = rrb.VisualBounds2D(x_range=[-rmax, rmax], y_range=[-rmax, rmax])
    if "stages" in stages:
        right.append(rrb.Spatial2DView(
            name="scan: ranges by source, laser (grey), estimates", origin="stages",
            contents=["$origin/ranges", "$origin/laser", "$origin/estimates"], visual_bounds=bounds))
        if has_pipeline:
            right.append(rrb.Horizontal(
                rrb.Spatial2DView(name="X: homogenized beams", origin="stages", contents="$origin/X",
                                  visual_bounds=bounds),
                rrb.Spatial2DView(name="Y: sorted slots (grey: unknown)", origin="stages",
                                  contents="$origin/Y", visual_bounds=bounds),
            ))
    charts = []
    if "rl" in stages:
        charts.append(rrb.BarChartView(name="Q-values", origin="rl/q"))
    if "stages" in stages:
        charts.append(rrb.BarChartView(name="per-slot error (m)", origin="stages/error"))
    if "sensors" in stages:
        for k in range(n_cams):
            charts.append(rrb.Spatial2DView(name=f"depth cam{k}",
                                            origin=f"world/robot/sensors/cam{k}/image"))
    if charts:
        right.append(rrb.Tabs(*charts))

    columns = [c for c in (rrb.Vertical(*left) if left else None,
                           rrb.Vertical(*right) if right else None) if c is not None]
    if not columns:
        columns = [rrb.Spatial3DView(name="all", origin="/")]
    root = rrb.Horizontal(*columns, column_shares=[3, 2][: len(columns)])
    return rrb.Blueprint(root, rrb.TimePanel(timeline="step"), collapse_panels=False)
