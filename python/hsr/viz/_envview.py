"""What the loggers need to know of a recorded environment, read once from the NavEnv itself
(its configs, its layout, its cameras): no defaults of its own, nothing recomputed."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from hsr.sim.env import N_BEAMS, NavEnv


@dataclass(frozen=True, eq=False)
class EnvView:
    """The geometry of one attached :class:`~hsr.sim.NavEnv` (None for other environments:
    only the rl family is recorded for those)."""

    env: NavEnv
    dt: float
    range_max: float
    max_steps: int
    slot_angles: np.ndarray  #: the planner's slots, robot frame
    laser_height: float
    laser_angles: np.ndarray  #: the 24 beams the env reports (k * 360/24 degrees)
    laser_angles_360: np.ndarray  #: every ray of the laser (info["laser_scan_360"])
    sub_cameras: tuple  #: the pipeline's cameras, in its order
    sub_camera_owner: tuple  #: physical camera of each (0; a rig: 0 front, 1 back)
    is_rig: bool
    has_pipeline: bool
    #: the layout's beams X and where they go in Y (cameras only)
    beam_angles: np.ndarray | None
    slot_of_beam: np.ndarray | None
    #: exact per-slot ranges from true poses (n, 3) -> (n, 24)
    true_ranges: Callable[[np.ndarray], np.ndarray]
    #: the slots sit on the laser's rays at the robot's centre: the env's noise-free laser
    #: reading is the exact truth (no ray casting needed)
    truth_is_laser: bool
    #: the ``map`` estimator's cell size, m (its occupied cells are recorded); None: no map
    map_cell_size: float | None

    @classmethod
    def of(cls, env) -> EnvView | None:
        u = env.unwrapped
        if not isinstance(u, NavEnv):
            return None
        laser = u.laser.config
        slots = np.asarray(u.slot_angles, np.float64)
        on_rays = len(slots) == N_BEAMS and np.allclose(
            np.mod(slots, 2 * math.pi), np.arange(N_BEAMS) * (2 * math.pi / N_BEAMS), rtol=0, atol=1e-9
        )
        layout = u.pipeline.layout if u.pipeline is not None else None
        return cls(
            env=u,
            dt=float(u.robot.dt),
            range_max=float(u.range_max),
            max_steps=int(u.max_steps),
            slot_angles=slots,
            laser_height=float(laser.height),
            laser_angles=np.arange(N_BEAMS) * (2 * math.pi / N_BEAMS),
            laser_angles_360=np.arange(laser.n_rays) * (2 * math.pi / laser.n_rays),
            sub_cameras=tuple(u.sub_cameras),
            sub_camera_owner=tuple(u.sub_camera_owner),
            is_rig=u.rig is not None,
            has_pipeline=layout is not None,
            beam_angles=None if layout is None else np.asarray(layout.scan_spec.angles()),
            slot_of_beam=None if layout is None else np.asarray(layout.slot_of_beam, np.int64),
            true_ranges=u.true_ranges,
            truth_is_laser=bool(on_rays and laser.x == 0.0),
            map_cell_size=_map_cell_size(u.pipeline),
        )


def _map_cell_size(pipeline) -> float | None:
    if pipeline is None or pipeline.estimator.method != "map":
        return None
    return float(pipeline.estimator.config.map_cell_size)
