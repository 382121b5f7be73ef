"""hsr's vocabulary, defined once: sensors, worlds, layouts, estimators and the estimator's
source codes (names and colours). The planner's slot count and range band are the layout's
``PlannerSpec`` (defaults in the C++ core: ``hsr.layout.DEFAULT_PLANNER``).

No heavy imports: the CLI's argument parser reads these before anything loads pybullet or the
C++ core. Everything else that lists one of these reads it from here.
"""

from __future__ import annotations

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
DEFAULT_LAYOUT = "paper"
#: Estimator methods: the paper's Algorithms 1-3 first, then ours (docs/method.md): exact SE(2)
#: reprojection, and two baselines of the ablation (issue 12): ``none`` (unknown slots read
#: range_max) and ``interpolate`` (memoryless circular interpolation of the measured slots).
ESTIMATORS = ("paper", "reproject", "none", "interpolate")
DEFAULT_ESTIMATOR = "reproject"
#: A (layout, estimator) pair is a variant: the paper's reading, and the default.
PAPER_VARIANT = ("paper", "paper")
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
)
SOURCE_NAMES = tuple(s.name for s in SOURCES)
#: The code of a slot nothing is known about (before the first measurement).
PRIOR = SOURCES[-1].code
