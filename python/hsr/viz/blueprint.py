"""The default Rerun blueprint of an hsr recording: readable at 1600x1000 without touching anything.

Top row: the 3D **world** seen from above and behind the start (the arena, the goals, the
robot as a light cylinder with an orange heading arrow, its cyan trail, the sensors and the
camera frusta with their clouds), the **scan** (the final 24 ranges coloured by source, the
true laser as grey dots, the estimates ringed), the homogenized beams **X** over the sorted
slots **Y** (Fig. 2 colours), and a grid of the cameras' **depth images**. Bottom: a grid of
small plots, one per quantity scale (action, reward, episode return, estimation error, goals,
collisions, success, the rig's new pairs, stamp offset and dropped messages, epsilon and loss
in training), the **Q-values** and **per-slot error** bar charts and the **evaluation report**.
No tabs: every view is drawn at once (the screenshot tool checks each one). The side panels
start collapsed. Views are only added for what the recording holds (no X/Y for the laser, no
sync outside the 360 rig, ...).

Presentation that the loggers' static styling gets wrong for a person is set here as view
overrides (robot colour, heading and trail size, no per-arrow labels, series colours, the
return drawn as points): docs/viewer_todo.md lists what the loggers should log instead.
"""

from __future__ import annotations

import rerun as rr
import rerun.blueprint as rrb

__all__ = ["default_blueprint", "ROBOT_COLOR", "HEADING_COLOR", "TRAIL_COLOR", "SERIES_COLORS",
           "ACTION_NAMES"]

ROBOT_COLOR = (235, 235, 240)  #: the body, light on the dark floor
HEADING_COLOR = (255, 140, 0)
TRAIL_COLOR = (0, 200, 255)
#: Tableau-10 colours for the series of a plot that has several (sync/dropped: one per camera).
SERIES_COLORS = ((31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40), (148, 103, 189),
                 (140, 86, 75), (227, 119, 194), (127, 127, 127))
#: The planner's five actions (hsr.sim.robot.ACTIONS: +1.5, +0.75, 0, -0.75, -1.5 rad/s).
ACTION_NAMES = ("hard left", "left", "straight", "right", "hard right")
_ACTION_AXIS = "0 left … 4 right"


def _plot(name: str, path: str, *, color=None, points: bool = False, y_range=None, legend: bool = False,
          names=None, colors=None) -> rrb.TimeSeriesView:
    """One time series view of one entity (one quantity scale)."""
    if points:
        style = rr.SeriesPoints.from_fields(colors=[color] if color else None, marker_sizes=4.0)
    else:
        style = rr.SeriesLines.from_fields(colors=colors or ([color] if color else None), widths=1.5,
                                           names=names)
    return rrb.TimeSeriesView(
        name=name, origin=path, contents="$origin",
        overrides={path: style.visualizer()},
        axis_y=rrb.ScalarAxis(range=y_range, zoom_lock=False) if y_range else None,
        plot_legend=rrb.PlotLegend(corner="LeftTop", visible=legend))


def default_blueprint(recorder=None, *, arena_half_size: float | None = None,
                      training: bool | None = None) -> rrb.Blueprint:
    """The blueprint for ``recorder`` (a :class:`hsr.viz.Recorder`; None: every view).

    It reads ``recorder.stages`` (the recorded entity families) and ``recorder.seen`` (what the
    attached environments had: ``envs``, ``pipeline``, ``rig``, ``cameras``, ``max_steps``,
    ``range_max``, and, where the recorder provides them, ``arena_half_size`` (m, default 2.5)
    and ``training`` (bool: show epsilon and loss)). The keyword arguments override those.
    """
    stages = set(getattr(recorder, "stages", ())) or {"world", "sensors", "stages", "sync", "rl", "eval"}
    seen = getattr(recorder, "seen", None) or {}
    attached = seen.get("envs", 0) > 0
    has_pipeline = seen.get("pipeline", False) or not attached
    has_rig = seen.get("rig", False) or not attached
    n_cams = int(seen.get("cameras", 0))
    max_steps = int(seen.get("max_steps", 0) or 500)
    range_max = float(seen.get("range_max", 0.0) or 3.5)
    half = float(arena_half_size if arena_half_size is not None else seen.get("arena_half_size", 2.5))
    if training is None:
        training = bool(seen.get("training", False))
    bound = range_max + 0.3
    bounds = rrb.VisualBounds2D(x_range=[-bound, bound], y_range=[-bound, bound])

    top = []
    if stages & {"world", "sensors"}:
        # The trajectory is one segment per step: show the last episode's worth of them.
        trail = rrb.VisibleTimeRanges(rrb.VisibleTimeRange(
            "step", start=rrb.TimeRangeBoundary.cursor_relative(seq=-max_steps),
            end=rrb.TimeRangeBoundary.cursor_relative(seq=0)))
        # A depth image under a camera whose Pinhole is not logged yet (a later run of the
        # demo) is an error in a 3D view; the images have their own 2D views below.
        contents = ["+ $origin/**"] + [f"- $origin/robot/sensors/cam{k}/image/depth" for k in range(n_cams)]
        top.append(rrb.Spatial3DView(
            name="world", origin="world", contents=contents,
            # From behind the start (-y) and above: the whole arena fills the view.
            eye_controls=rrb.EyeControls3D(kind="Orbital", position=(0.0, -1.5 * half, 2.5 * half),
                                           look_target=(0.0, -0.1 * half, 0.0), eye_up=(0.0, 0.0, 1.0)),
            line_grid=rrb.LineGrid3D(visible=False),
            overrides={
                "world/trajectory": [trail, rr.LineStrips3D.from_fields(
                    radii=0.025, colors=[TRAIL_COLOR]).visualizer()],
                "world/robot/body": rr.Cylinders3D.from_fields(colors=[ROBOT_COLOR]).visualizer(),
                "world/robot/heading": rr.Arrows3D.from_fields(
                    colors=[HEADING_COLOR], radii=0.05).visualizer(),
            }))
    if "stages" in stages:
        top.append(rrb.Spatial2DView(
            name="scan (m), forward up; grey: laser",
            origin="stages", contents=["$origin/rings", "$origin/ranges", "$origin/laser", "$origin/estimates"],
            visual_bounds=bounds,
            # The source of each arrow is its colour (class legend on hover), not 24 labels.
            overrides={"stages/ranges": rr.Arrows2D.from_fields(show_labels=False).visualizer(),
                       "stages/estimates": rr.Points2D.from_fields(show_labels=False).visualizer()}))
        side = []
        if has_pipeline:
            side += [rrb.Spatial2DView(name="X: beams", origin="stages", contents=["$origin/rings", "$origin/X"],
                                       visual_bounds=bounds),
                     rrb.Spatial2DView(name="Y: slots, grey unknown", origin="stages",
                                       contents=["$origin/rings", "$origin/Y"], visual_bounds=bounds)]
        if side:
            top.append(rrb.Vertical(*side))
    if "sensors" in stages and n_cams:
        # Depth images are wide strips (a few rows): one column of them, beside X and Y.
        depth = [rrb.Spatial2DView(name=f"depth cam{k}", origin=f"world/robot/sensors/cam{k}/image")
                 for k in range(n_cams)]
        top.append(depth[0] if n_cams == 1 else rrb.Vertical(*depth))

    plots = []
    if "rl" in stages:
        plots += [_plot("action (0…4)", "rl/action", color=SERIES_COLORS[0], y_range=[-0.3, 4.3]),
                  _plot("reward", "rl/reward", color=SERIES_COLORS[2]),
                  _plot("episode return", "rl/return", color=SERIES_COLORS[1], points=True)]
        if training:
            plots += [_plot("epsilon", "rl/epsilon", color=SERIES_COLORS[4], y_range=[0.0, 1.05]),
                      _plot("loss", "rl/loss", color=SERIES_COLORS[3])]
    if "stages" in stages:
        plots.append(_plot("mean |error| (m)", "stages/mae", legend=True))  # the logger's colours
    if "eval" in stages:
        plots += [_plot("goals", "eval/goals", color=SERIES_COLORS[2]),
                  _plot("collisions", "eval/collisions", color=SERIES_COLORS[3]),
                  _plot("success (repeat)", "eval/success", color=SERIES_COLORS[0], y_range=[0.0, 1.05])]
    if "sync" in stages and has_rig:
        plots += [_plot("sync: new pair", "sync/synced", color=SERIES_COLORS[2], points=True,
                        y_range=[-0.1, 1.1]),
                  _plot("sync: offset (s)", "sync/offset", color=SERIES_COLORS[4]),
                  _plot("sync: dropped", "sync/dropped", legend=True,
                        colors=list(SERIES_COLORS[:max(n_cams, 1)]))]
    if "rl" in stages:
        plots.append(rrb.BarChartView(name=f"Q: {_ACTION_AXIS}", origin="rl/q",
                                      plot_legend=rrb.PlotLegend(visible=False)))
    if "stages" in stages:
        plots.append(rrb.BarChartView(name="error per slot (m)", origin="stages/error",
                                      plot_legend=rrb.PlotLegend(visible=False)))
    if "eval" in stages:
        plots.append(rrb.TextDocumentView(name="evaluation report", origin="eval/report"))

    rows = []
    if top:
        shares = [{"3D": 5, "2D": 4}.get(getattr(v, "class_identifier", ""), 2.5) for v in top]
        rows.append(rrb.Horizontal(*top, column_shares=shares))
    if plots:
        rows.append(rrb.Grid(*plots, grid_columns=max(4, -(-len(plots) // 2))))
    if not rows:
        rows = [rrb.Spatial3DView(name="all", origin="/")]
    root = rrb.Vertical(*rows, row_shares=[3, 2][: len(rows)])
    return rrb.Blueprint(root, rrb.BlueprintPanel(state="collapsed"), rrb.SelectionPanel(state="collapsed"),
                         rrb.TimePanel(timeline="step", state="collapsed"))
