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
"""

from __future__ import annotations

import enum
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
}
METHODS = ESTIMATORS  #: the strategies above, in hsr.names order (tests/test_names.py checks)

_PAPER, _REPROJECT = _core.PaperConfig(), _core.ReprojectConfig()


@dataclass(frozen=True)
class EstimatorConfig:
    """Estimator settings, every method's in one place (a method reads only its own; the
    defaults are the C++ configs'). Units: metres and steps. The range band is the layout's
    (``layout.range_min``, ``layout.range_max``): outputs are clamped into it."""

    back_init: float = _PAPER.back_init  #: paper: Alg. 3's initial back value (in the band)
    prior: float = _PAPER.prior  #: paper/reproject/interpolate: value when nothing is known; NaN: range_max
    max_age: int = _REPROJECT.max_age  #: reproject: forget measured points older than this many steps
    max_points: int = _REPROJECT.max_points  #: reproject: keep at most this many points (newest)
    robot_radius: float = _REPROJECT.robot_radius  #: reproject: drop points now inside the robot, m
    #: reproject: forget a point in view when the camera measures this far beyond it, m
    free_space_margin: float = _REPROJECT.free_space_margin

    def __post_init__(self) -> None:
        # Type checks naming the field; the C++ core checks the values.
        for name, kind in _FIELD_TYPES.items():
            check = as_int if kind is int else as_float
            object.__setattr__(self, name, check(getattr(self, name), name))

    def _to_core(self, method: str) -> object:
        """The C++ config of ``method``, with the fields it has."""
        c = _STRATEGIES[method][1]()
        for name in self.__dataclass_fields__:
            if hasattr(c, name):
                setattr(c, name, getattr(self, name))
        return c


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
        for m in METHODS:
            self.config._to_core(m).validate(layout.planner)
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
