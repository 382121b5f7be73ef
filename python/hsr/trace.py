"""The step trace: what one step produced, stage by stage, for whoever wants to look.

A :class:`StepTrace` is handed to the stages that fill it (``Pipeline.step(..., trace=t)``,
``Pipeline.push(..., trace=t)``); :class:`hsr.sim.NavEnv` with ``trace=True`` puts one in
``info["trace"]`` each step. Nothing is traced unless a trace is passed: the stages then do
exactly the work they do without it (the only extra work is building the clouds of a depth
step, which the planner itself never needs, and for ``map`` reading its occupied cells). A
traced run is bit-identical to an untraced one (tested). Recordings (:mod:`hsr.viz`) are made from it; see docs/design.md.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["StepTrace"]


@dataclass(eq=False)
class StepTrace:
    """One step's intermediate data. Fields stay at their defaults for stages that did not run.

    Cameras are indexed in the pipeline's order (one index per homogenizer: a rig's front
    sub-cameras, then its back ones).
    """

    #: (camera, depth image) for every depth image captured this step: (H, W) float32 metres,
    #: NaN = no return. A rig captures 0, 1 or 2 cameras' images per step.
    depths: list[tuple[int, np.ndarray]] = field(default_factory=list)
    #: the organized (H, W, 3) clouds, one per camera, of the images the pipeline stepped on
    #: (built for the trace only: the depth path homogenizes without them)
    clouds: tuple[np.ndarray, ...] | None = None
    #: the homogenized, merged beams X: (n_beams,) float32, +inf = no return
    x: np.ndarray | None = None
    #: X sorted into the planner's slots Y (``layout.sort``): NaN in the unknown slots
    y: np.ndarray | None = None
    #: the estimator's per-slot confidence after the step (``Estimator.confidence``): (n_total,)
    #: float32 in [0, 1]; None for the estimators without one (all but ``map``)
    confidence: np.ndarray | None = None
    #: ``map``: the grid's occupied cells after the step, those a cast ray stops at (the rows
    #: of ``Estimator.known_cells`` with log-odds >= ``map_occupied``): (M, 3), the cell centre
    #: (x, y) in the robot frame, metres, and its occupancy probability. The free cells are
    #: left out (thousands a step). None for the other estimators.
    map_occupied: np.ndarray | None = None
    #: the stamps of every synchronized set completed this step, one tuple per set (source order)
    sets: list[tuple[float, ...]] = field(default_factory=list)
    #: the synchronizer's per-source drop counters after this step (None: no synchronizer)
    dropped: tuple[int, ...] | None = None
    #: whether the pipeline stepped this step (False: a rig step without a new set, or the laser)
    stepped: bool = False
