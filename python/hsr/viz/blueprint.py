"""The default Rerun blueprint of an hsr recording: readable at 1600x1000 without touching anything.

Top row: the 3D **world** seen from above and behind the start (the arena, the goals, the
robot as a light cylinder with an orange heading arrow, its cyan trail, the sensors and the
camera frusta with their clouds), the **scan** (the final 24 ranges coloured by source, the
true laser as grey dots, the estimates ringed, the ``map`` estimator's occupied cells beneath),
the homogenized beams **X** over the sorted slots **Y** (Fig. 2 colours), and a grid of the cameras' **depth images**. Bottom: a grid of
small plots, one per quantity scale (action, reward, episode return, estimation error, goals,
collisions, success, the rig's new pairs, stamp offset and dropped messages, epsilon and loss
in training), the **Q-values** and **per-slot error** bar charts and the **evaluation report**.
No tabs: every view is drawn at once (the screenshot tool checks each one). The side panels
start collapsed. Views are only added for what the recording holds (no X/Y for the laser, no
sync outside the 360 rig, ...).

Colours, sizes and labels are the loggers' own static styling (:mod:`hsr.viz.loggers`, which
take the colours below); the blueprint only picks views, eyes, axes and legends.
"""

from __future__ import annotations

import rerun.blueprint as rrb

from hsr.layout import DEFAULT_PLANNER

__all__ = ["default_blueprint", "ROBOT_COLOR", "HEADING_COLOR", "TRAIL_COLOR", "SERIES_COLORS", "ACTION_NAMES"]

ROBOT_COLOR = (235, 235, 240)  #: the body, light on the dark floor
HEADING_COLOR = (255, 140, 0)
TRAIL_COLOR = (0, 200, 255)
#: Tableau-10 colours for the series of a plot that has several (sync/dropped: one per camera).
SERIES_COLORS = (
    (31, 119, 180),
    (255, 127, 14),
    (44, 160, 44),
    (214, 39, 40),
    (148, 103, 189),
    (140, 86, 75),
    (227, 119, 194),
    (127, 127, 127),
)
#: The planner's five actions (hsr.sim.robot.ACTIONS: +1.5, +0.75, 0, -0.75, -1.5 rad/s).
ACTION_NAMES = ("hard left", "left", "straight", "right", "hard right")
_ACTION_AXIS = "0 left … 4 right"


def _plot(name: str, path: str, *, y_range=None, legend: bool = False) -> rrb.TimeSeriesView:
    """One time series view of one entity (one quantity scale; its style is the logger's)."""
    return rrb.TimeSeriesView(
        name=name,
        origin=path,
        contents="$origin",
        axis_y=rrb.ScalarAxis(range=y_range, zoom_lock=False) if y_range else None,
        plot_legend=rrb.PlotLegend(corner="LeftTop", visible=legend),
    )


def default_blueprint(
    recorder=None, *, arena_half_size: float | None = None, training: bool | None = None
) -> rrb.Blueprint:
    """The blueprint for ``recorder`` (a :class:`hsr.viz.Recorder`; None: every view).

    It reads ``recorder.stages`` (the recorded entity families) and ``recorder.seen`` (what the
    attached environments had: ``envs``, ``pipeline``, ``rig``, ``cameras``,
    ``range_max``, and, where the recorder provides them, ``arena_half_size`` (m, default 2.5)
    and ``training`` (bool: show epsilon and loss)). The keyword arguments override those.
    """
    stages = set(getattr(recorder, "stages", ())) or {"world", "sensors", "stages", "sync", "rl", "eval"}
    seen = getattr(recorder, "seen", None) or {}
    attached = seen.get("envs", 0) > 0
    has_pipeline = seen.get("pipeline", False) or not attached
    has_rig = seen.get("rig", False) or not attached
    n_cams = int(seen.get("cameras", 0))
    range_max = float(seen.get("range_max", 0.0) or DEFAULT_PLANNER.range_max)
    half = float(arena_half_size if arena_half_size is not None else seen.get("arena_half_size") or 2.5)
    if training is None:
        training = bool(seen.get("training", False))
    bound = range_max + 0.3
    bounds = rrb.VisualBounds2D(x_range=[-bound, bound], y_range=[-bound, bound])

    top = []
    if stages & {"world", "sensors"}:
        # A depth image under a camera whose Pinhole is not logged yet (a later run of the
        # demo) is an error in a 3D view; the images have their own 2D views below.
        contents = ["+ $origin/**"] + [f"- $origin/robot/sensors/cam{k}/image/depth" for k in range(n_cams)]
        top.append(
            rrb.Spatial3DView(
                name="world",
                origin="world",
                contents=contents,
                # From behind the start (-y) and above: the whole arena fills the view.
                eye_controls=rrb.EyeControls3D(
                    kind="Orbital",
                    position=(0.0, -1.5 * half, 2.5 * half),
                    look_target=(0.0, -0.1 * half, 0.0),
                    eye_up=(0.0, 0.0, 1.0),
                ),
                line_grid=rrb.LineGrid3D(visible=False),
            )
        )
    if "stages" in stages:
        top.append(
            rrb.Spatial2DView(
                name="scan (m), forward up; grey: laser",
                origin="stages",
                contents=["$origin/rings", "$origin/map", "$origin/ranges", "$origin/laser", "$origin/estimates"],
                visual_bounds=bounds,
            )
        )
        side = []
        if has_pipeline:
            side += [
                rrb.Spatial2DView(
                    name="X: beams", origin="stages", contents=["$origin/rings", "$origin/X"], visual_bounds=bounds
                ),
                rrb.Spatial2DView(
                    name="Y: slots, grey unknown",
                    origin="stages",
                    contents=["$origin/rings", "$origin/Y"],
                    visual_bounds=bounds,
                ),
            ]
        if side:
            top.append(rrb.Vertical(*side))
    if "sensors" in stages and n_cams:
        # Depth images are wide strips (a few rows): one column of them, beside X and Y.
        depth = [
            rrb.Spatial2DView(name=f"depth cam{k}", origin=f"world/robot/sensors/cam{k}/image") for k in range(n_cams)
        ]
        top.append(depth[0] if n_cams == 1 else rrb.Vertical(*depth))

    plots = []
    if "rl" in stages:
        plots += [
            _plot("action (0…4)", "rl/action", y_range=[-0.3, 4.3]),
            _plot("reward", "rl/reward"),
            _plot("episode return", "rl/return"),
        ]
        if training:
            plots += [_plot("epsilon", "rl/epsilon", y_range=[0.0, 1.05]), _plot("loss", "rl/loss")]
    if "stages" in stages:
        plots.append(_plot("mean |error| (m)", "stages/mae", legend=True))  # the logger's colours
    if "eval" in stages:
        plots += [
            _plot("goals", "eval/goals"),
            _plot("collisions", "eval/collisions"),
            _plot("success (repeat)", "eval/success", y_range=[0.0, 1.05]),
        ]
    if "sync" in stages and has_rig:
        plots += [
            _plot("sync: new pair", "sync/synced", y_range=[-0.1, 1.1]),
            _plot("sync: offset (s)", "sync/offset"),
            _plot("sync: dropped", "sync/dropped", legend=True),
        ]
    if "rl" in stages:
        plots += [
            rrb.BarChartView(name=f"Q: {_ACTION_AXIS}", origin="rl/q", plot_legend=rrb.PlotLegend(visible=False)),
            _plot("Q − max Q", "rl/q_rel", legend=True),
        ]
    if "stages" in stages:
        plots.append(
            rrb.BarChartView(
                name="error per slot (m)", origin="stages/error", plot_legend=rrb.PlotLegend(visible=False)
            )
        )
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
    return rrb.Blueprint(
        root,
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        rrb.TimePanel(timeline="step", state="collapsed"),
    )
