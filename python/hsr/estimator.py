"""Estimation of the unseen slots (paper Section IV): one strategy per method, one config each.

``Estimator(layout, method)``; ``step(y, dx, dy, dtheta)`` takes the sorted ranges ``y``
(``layout.sort``) and the robot's motion since the previous step in the previous step's frame,
and returns ``(ranges, source)``: ``n_total`` finite float32 ranges within the layout's band
``[range_min, range_max]`` and a uint8 code per slot (:class:`Source`).

The intake contract for ``y``, in the slots the layout calls known (values in unknown slots
are ignored):

- finite: measured (clamped into the band);
- ``+inf``: no return, reads ``range_max``, measured;
- ``-inf``: too close (the camera saw something nearer than its minimum depth), reads
  ``range_min``, measured (never ``range_max``);
- ``NaN``: unknown (e.g. a beam outside the camera's real view): handed to the strategy like
  an unknown slot, and never labelled measured.

Methods (each a C++ class with its own config; they share the intake and the final circular
interpolation of whatever is left):

- ``"paper"``: Algorithms 1-3 of the paper, with the previous step's full vector as memory.
- ``"reproject"`` (default): exact SE(2) reprojection of remembered *measured* points, binned
  into the slots not measured now (nearest wins).
- ``"none"``: no estimation: every slot not measured reads ``range_max`` ("nothing there"),
  source ``PRIOR``.
- ``"interpolate"``: memoryless circular interpolation between the slots measured now.
- ``"map"``: a rolling occupancy grid in the odometry frame, built from every measured beam (the
  step's measured slots, or the beams handed to :meth:`Estimator.observe`); the slots not
  measured are ray-cast in it (source ``MAPPED``), the rest interpolated. Per-slot
  :attr:`Estimator.confidence` after each step.
"""

from __future__ import annotations

import enum
import re
from dataclasses import dataclass

import numpy as np

from hsr import _core
from hsr._checks import as_float, as_int, choice
from hsr.layout import Layout
from hsr.names import ESTIMATORS

__all__ = ["Estimator", "EstimatorConfig", "Source", "METHODS", "motion_from_velocity"]

#: Where each output range came from; the codes are the C++ core's (hsr::Source).
Source = enum.IntEnum("Source", {name: int(v) for name, v in _core.Source.__members__.items()})
Source.__doc__ = "Where each output range came from (the C++ core's codes)."
"""Where each output range came from: ``measured``, ``geometric``, ``back_value``,
``interpolated``, ``prior``, ... (the C++ core's codes, hsr::Source; docs/method.md)."""
Source.__module__ = __name__

#: The estimation methods by name: the C++ strategy class and its config class.
_STRATEGIES = {
    "paper": (_core.PaperEstimator, _core.PaperConfig),
    "reproject": (_core.ReprojectEstimator, _core.ReprojectConfig),
    "none": (_core.NoneEstimator, _core.NoneConfig),
    "interpolate": (_core.InterpolateEstimator, _core.InterpolateConfig),
    "map": (_core.MapEstimator, _core.MapConfig),
}
METHODS = ESTIMATORS  #: the strategies above, in hsr.names order (tests/test_names.py checks)

_PAPER, _REPROJECT, _MAP = _core.PaperConfig(), _core.ReprojectConfig(), _core.MapConfig()


@dataclass(frozen=True)
class EstimatorConfig:
    """Estimator settings, every method's in one place (a method reads only its own; the
    defaults are the C++ configs'). Units: metres, radians and steps. The range band is the
    layout's (``layout.range_min``, ``layout.range_max``): outputs are clamped into it. A field
    ``map_X`` is the map's ``X`` (its C++ ``MapConfig`` field), where another method has an
    ``X`` of its own or the name alone would not say whose it is."""

    back_init: float = _PAPER.back_init  #: paper: Alg. 3's initial back value (in the band)
    #: paper/reproject/interpolate/map: value when nothing is known; NaN: range_max
    prior: float = _PAPER.prior
    max_age: int = _REPROJECT.max_age  #: reproject: forget measured points older than this many steps
    max_points: int = _REPROJECT.max_points  #: reproject: keep at most this many points (newest)
    #: reproject: drop points now inside the robot; map: ray casts ignore cells this close, m
    robot_radius: float = _REPROJECT.robot_radius
    #: reproject: forget a point in view when the camera measures this far beyond it; map: a
    #: beam marks free the cells it crosses up to this far in front of its end, m
    free_space_margin: float = _REPROJECT.free_space_margin
    map_cell_size: float = _MAP.cell_size  #: map: the grid's cell, m
    #: map: half-width of the square window around the robot (odometry axes) the grid holds;
    #: evidence leaving it is forgotten, m (at most 512 cells)
    map_window: float = _MAP.window
    map_max_age: int = _MAP.max_age  #: map: forget evidence not updated for more than this many steps
    map_hit: float = _MAP.hit  #: map: log-odds added to the cell a beam ends in (> 0)
    map_miss: float = _MAP.miss  #: map: log-odds added to each cell a beam crosses (< 0)
    map_clamp: float = _MAP.clamp  #: map: |log-odds| is clamped to this (> 0)
    map_occupied: float = _MAP.occupied  #: map: a cell is occupied at log-odds >= this (in (0, clamp])
    map_free: float = _MAP.free  #: map: a cell is free at log-odds <= this (in [-clamp, 0))
    #: map: a cast ray may cross this much unknown ground before the map gives up on the slot, m
    map_max_unknown: float = _MAP.max_unknown
    #: map: a step moving more than this is an odometry jump: the map is cleared first, m
    map_jump_distance: float = _MAP.jump_distance
    #: map: a step turning more than this is an odometry jump: the map is cleared first, rad
    map_jump_angle: float = _MAP.jump_angle

    def __post_init__(self) -> None:
        # Type checks naming the field; the C++ core checks the values.
        for name, kind in _FIELD_TYPES.items():
            check = as_int if kind is int else as_float
            object.__setattr__(self, name, check(getattr(self, name), name))

    def _to_core(self, method: str) -> object:
        """The C++ config of ``method``, with the fields it has (``map_X`` sets the map's ``X``)."""
        c = _STRATEGIES[method][1]()
        for name, target in _core_fields(method):
            setattr(c, target, getattr(self, name))
        return c

    def validate(self, planner) -> None:
        """Every method's values against a band (``layout.planner``): ValueError naming the
        field as it is spelled here."""
        for m in METHODS:
            try:
                self._to_core(m).validate(planner)
            except ValueError as e:
                raise ValueError(_spelled_here(str(e), m)) from None


def _spelled_here(message: str, method: str) -> str:
    """A C++ config's message with its field names as EstimatorConfig spells them."""
    renamed = {target: name for name, target in _core_fields(method) if name != target}
    if not renamed:
        return message
    words = re.compile(r"\b(" + "|".join(map(re.escape, renamed)) + r")\b")
    return words.sub(lambda w: renamed[w.group(1)], message)


def _core_fields(method: str) -> list[tuple[str, str]]:
    """(EstimatorConfig field, C++ config field) pairs of ``method``."""
    c = _STRATEGIES[method][1]()
    prefix = method + "_"
    fields = EstimatorConfig.__dataclass_fields__
    out = []
    for name in fields:
        if name.startswith(prefix):
            target = name[len(prefix) :]
        elif prefix + name in fields:
            continue  # the method has a field of its own for it
        else:
            target = name
        if hasattr(c, target):
            out.append((name, target))
    return out


_FIELD_TYPES = {name: f.type for name, f in EstimatorConfig.__dataclass_fields__.items()}
_FIELD_TYPES = {n: (int if t in (int, "int") else float) for n, t in _FIELD_TYPES.items()}


class Estimator:
    """Fills the slots a camera cannot see. Stateful: call ``reset()`` between episodes."""

    def __init__(
        self,
        layout: Layout,
        method: str = "reproject",
        range_min: float | None = None,
        range_max: float | None = None,
        config: EstimatorConfig | None = None,
        **options: float,
    ) -> None:
        if not isinstance(layout, Layout):
            raise TypeError(f"layout must be a hsr Layout, got {type(layout).__name__}")
        choice(method, "method", METHODS)
        # The band is the layout's; an explicit one is accepted only where it agrees (a
        # different one would clamp to a band the homogenizer did not use).
        for name, value in (("range_min", range_min), ("range_max", range_max)):
            if value is not None and as_float(value, name) != getattr(layout, name):
                raise ValueError(
                    f"{name}={value} disagrees with the layout's {name}={getattr(layout, name)}: "
                    f"build the layout with the band, e.g. PaperLayout(fov, {name}={value})"
                )
        base = config or EstimatorConfig()
        fields = dict(base.__dict__)
        for key, value in options.items():
            if key not in EstimatorConfig.__dataclass_fields__:
                raise TypeError(f"unknown estimator option {key!r}")
            fields[key] = value
        self.config = EstimatorConfig(**fields)
        # Every field is checked, also those the method does not read: a bad value is an
        # error whichever method is picked.
        self.config.validate(layout.planner)
        self.layout = layout
        self.method = method
        self._impl = _STRATEGIES[method][0](layout._impl, self.config._to_core(method))

    def step(self, y: np.ndarray, dx: float, dy: float, dtheta: float) -> tuple[np.ndarray, np.ndarray]:
        """One step: sorted ranges (the intake contract above) and the motion since the last
        step (finite; ValueError naming the argument otherwise) -> (ranges, source)."""
        return self._impl.step(y, dx, dy, dtheta)

    def step_velocity(self, y: np.ndarray, v: float, w: float, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """``step`` with the motion given as (v, w) held for dt, integrated on the arc."""
        return self._impl.step(y, *_core.motion_from_velocity(v, w, dt))

    def reset(self) -> None:
        """Forget everything: the next step has no memory."""
        self._impl.reset()

    @property
    def range_min(self) -> float:
        """The range band (the layout's), metres."""
        return self.layout.range_min

    @property
    def range_max(self) -> float:
        return self.layout.range_max

    @property
    def back_slots(self) -> np.ndarray:
        """The slots Algorithm 3 estimates (slots 10-13 of the paper's 24-slot layouts); for
        the other methods, the slots it would estimate."""
        return np.asarray(_core.back_slots(self.layout._impl), dtype=np.int64)

    def observe(self, angles: np.ndarray, ranges: np.ndarray) -> None:
        """map: the beams of the current frame (e.g. a homogenizer's whole scan X, denser than
        the slots): ``angles`` (robot frame, radians, finite) and ``ranges`` (float, the same
        length; the intake contract: finite = a return, ``+inf`` = none within range_max,
        ``-inf`` = too close, NaN = unknown). They update the map at the next :meth:`step`
        instead of that step's measured slots; several calls before one step add up (several
        cameras). ValueError for the other methods, which have no map."""
        if self.method != "map":
            raise ValueError(f"observe() needs method='map', this estimator is {self.method!r}")
        self._impl.observe(angles, ranges)

    @property
    def confidence(self) -> np.ndarray | None:
        """map: (n_total,) float32 after each step, in [0, 1]: 1 for a measured slot; for a
        mapped slot the probability the map gives to what it reports (a hit: its cell's
        occupancy probability; range_max: the least free probability along the ray); 0 for an
        interpolated or prior slot. All 0 before the first step. None for the other methods."""
        if self.method != "map":
            return None
        return np.asarray(self._impl.confidence)

    @property
    def known_cells(self) -> np.ndarray:
        """map: (M, 3) the grid's known cells in the window now: the cell centre (x, y) in the
        current robot frame (m) and its occupancy probability (> 0.5 occupied, < 0.5 free);
        the other methods have no grid: (0, 3)."""
        if self.method != "map":
            return np.zeros((0, 3))
        return np.asarray(self._impl.known_cells)

    @property
    def memory(self) -> np.ndarray:
        """reproject: (M, 2) remembered measured points in the current robot frame, oldest
        first; the other methods remember no points: (0, 2)."""
        if self.method != "reproject":
            return np.zeros((0, 2))
        return np.asarray(self._impl.memory)


def motion_from_velocity(v: float, w: float, dt: float) -> tuple[float, float, float]:
    """(dx, dy, dtheta) of a unicycle holding (v, w) for dt, integrated exactly on the arc."""
    dx, dy, dth = _core.motion_from_velocity(v, w, dt)
    return float(dx), float(dy), float(dth)
