"""hsr's vocabulary, defined once: sensors, worlds, layouts, estimators, the camera setups
(and the default one) and the estimator's source codes (names and colours). The planner's
slot count and range band are the layout's ``PlannerSpec`` (defaults in the C++ core:
``hsr.layout.DEFAULT_PLANNER``).

No heavy imports: the CLI's argument parser reads these before anything loads pybullet or the
C++ core. Everything else that lists one of these reads it from here.
"""

from __future__ import annotations

import math
from typing import NamedTuple

#: The sensors hsr simulates: the laser, one depth camera of 90-180 degrees, two 180 degree
#: cameras (``camera360``).
SENSORS = ("laser", "camera90", "camera120", "camera150", "camera180", "camera360")
CAMERAS = SENSORS[1:]
#: The Gymnasium id of :class:`hsr.sim.NavEnv`, registered by ``import hsr``.
ENV_ID = "hsr/Nav-v0"
#: The arenas of :meth:`hsr.sim.World.named`.
WORLDS = ("stage", "empty", "dense")

#: Slot layouts of the cameras: the paper's (Table 1, ``hsr.PaperLayout``) first, then slots at
#: the laser's angles (``hsr.AlignedLayout``, ours).
LAYOUTS = ("paper", "aligned")
#: Estimator methods: the paper's Algorithms 1-3 first, then ours (docs/method.md): exact SE(2)
#: reprojection, two baselines of the ablation (docs/results/ablation): ``none`` (unknown slots read
#: range_max) and ``interpolate`` (memoryless circular interpolation of the measured slots), and
#: ``map`` (ray casts in a rolling occupancy grid of every measured beam).
ESTIMATORS = ("paper", "reproject", "none", "interpolate", "map")
#: The estimators the reproduction measures by default (``hsr.reproduce``: the ablation's stage
#: 1 and fidelity cells, the study's estimation runs): those its committed results in
#: docs/results cover. ``map`` is measured by tools/bench_estimation.py; a study or an ablation
#: takes it when it is named (``estimators=...``, ``estimation_estimators=...``).
STUDY_ESTIMATORS = ESTIMATORS[:4]


class Setup(NamedTuple):
    """How a camera's cloud becomes the planner's 24 slots: the four choices of hsr's camera
    chain that change what a policy reads (docs/method.md). ``NavEnv(sensor, **s._asdict())``,
    ``Pipeline.camera(fov, **s._asdict())`` and ``ScanConfig(..., **s._asdict())`` take them
    as keywords; the CLI as ``--preset NAME`` and ``--layout/--estimator/--aperture/--mark-unseen``."""

    layout: str  #: one of :data:`LAYOUTS`
    estimator: str  #: one of :data:`ESTIMATORS`
    #: ray-like beams: the nearest return within +-aperture (radians) of each beam's centre;
    #: None = the nearest return of the whole bin (Eq. 2, the paper's)
    aperture: float | None
    #: a beam mostly outside the camera's view is unknown (handed to the estimator), not a
    #: measured range_max (False: the paper's)
    mark_unseen: bool

    @classmethod
    def from_mapping(cls, d) -> Setup:
        """From a job's parameters or a policy's meta. Absent homogenizer options are the
        paper's (whole bin, nothing marked): what ran before they were recorded."""
        return cls(d["layout"], d["estimator"], d.get("aperture"), bool(d.get("mark_unseen", False)))


#: The named setups (``--preset``):
#: - ``paper``: the paper's reading: Table 1's slots, Eq. 2's whole-bin beams, Algorithms 1-3;
#: - ``v1``: hsr's default until the ablation (the paper's layout and beams, our reprojection);
#:   policies trained before the ablation were trained on it;
#: - ``recommended``: the ablation's pick (docs/results/ablation/discussion.md): slots at the
#:   laser's angles, reprojection, +-1 degree beams, beams outside the view estimated.
SETUPS = {
    "paper": Setup("paper", "paper", None, False),
    "v1": Setup("paper", "reproject", None, False),
    "recommended": Setup("aligned", "reproject", math.radians(1.0), True),
}
#: The library's default setup: it beat ``v1`` with 95 % CIs excluding 0 on 5 of 6 paired
#: comparisons and on none was it significantly worse (docs/results/ablation/versus_v1.md).
DEFAULT_SETUP = "recommended"
DEFAULT = SETUPS[DEFAULT_SETUP]
DEFAULT_LAYOUT, DEFAULT_ESTIMATOR, DEFAULT_APERTURE, DEFAULT_MARK_UNSEEN = DEFAULT
#: A (layout, estimator) pair is a variant: the paper's reading, and the default.
PAPER_VARIANT = (SETUPS["paper"].layout, SETUPS["paper"].estimator)
DEFAULT_VARIANT = (DEFAULT_LAYOUT, DEFAULT_ESTIMATOR)


class SourceCode(NamedTuple):
    """One value of ``hsr.Source``: where a slot's range came from."""

    code: int
    name: str  #: human label (tables, recordings, figures)
    color: tuple[int, int, int]  #: RGB, the same in recordings and figures

    @property
    def hex(self) -> str:
        return "#{:02x}{:02x}{:02x}".format(*self.color)


#: The estimator's source codes, by value (``hsr.Source``; estimator.hpp holds the C++ enum).
SOURCES = (
    SourceCode(0, "measured", (46, 160, 67)),
    SourceCode(1, "geometric", (31, 119, 180)),
    SourceCode(2, "back value", (148, 103, 189)),
    SourceCode(3, "interpolated", (255, 127, 14)),
    SourceCode(4, "prior", (214, 39, 40)),
    SourceCode(5, "mapped", (23, 190, 207)),
)
SOURCE_NAMES = tuple(s.name for s in SOURCES)
#: The code of a slot nothing is known about (before the first measurement).
PRIOR = SOURCE_NAMES.index("prior")
