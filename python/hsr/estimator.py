"""Estimation of the unseen slots (paper Section IV): geometry from motion, then interpolation.

``Estimator(layout, method)``; ``step(y, dx, dy, dtheta)`` takes the sorted ranges ``y``
(NaN unknown, +inf no return) and the robot's motion since the previous step in the previous
step's frame, and returns ``(ranges, source)``: ``n_total`` finite float32 ranges within
``[range_min, range_max]`` and a uint8 code per slot (:class:`Source`).

- ``method="paper"``: Algorithms 1-3 of the paper, with the previous step's full vector as
  memory, then linear interpolation.
- ``method="reproject"`` (default): exact SE(2) reprojection of remembered *measured* points,
  binned into the unknown slots (nearest wins), then circular interpolation.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

import numpy as np

from hsr import _core
from hsr._checks import as_float, as_int
from hsr.layout import Layout

__all__ = ["Estimator", "EstimatorConfig", "Source", "motion_from_velocity"]


class Source(enum.IntEnum):
    MEASURED = 0
    GEOMETRIC = 1
    BACK_VALUE = 2
    INTERPOLATED = 3
    PRIOR = 4


@dataclass(frozen=True)
class EstimatorConfig:
    """Estimator settings. Units: metres and steps. The range band is the layout's
    (``layout.range_min``, ``layout.range_max``): outputs are clamped into it."""

    back_init: float = 3.0  #: paper: Alg. 3's initial back value (collision-free, < range_max)
    prior: float = math.nan  #: value when nothing is known; NaN means range_max
    max_age: int = 50  #: reproject: forget measured points older than this many steps
    max_points: int = 4096  #: reproject: keep at most this many remembered points (newest)
    robot_radius: float = 0.105  #: reproject: drop remembered points now inside the robot
    #: reproject: forget a point in view when the camera measures this far beyond it, m
    free_space_margin: float = 0.05

    def __post_init__(self) -> None:
        # Type checks naming the field; the C++ core checks the values.
        for name, kind in _FIELD_TYPES.items():
            check = as_int if kind is int else as_float
            object.__setattr__(self, name, check(getattr(self, name), name))

    def _to_core(self) -> _core.EstimatorConfig:
        c = _core.EstimatorConfig()
        for name in self.__dataclass_fields__:
            setattr(c, name, getattr(self, name))
        return c


_FIELD_TYPES = {name: f.type for name, f in EstimatorConfig.__dataclass_fields__.items()}
_FIELD_TYPES = {n: (int if t in (int, "int") else float) for n, t in _FIELD_TYPES.items()}

_METHODS = {"paper": _core.Estimator.Method.Paper, "reproject": _core.Estimator.Method.Reproject}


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
        if method not in _METHODS:
            raise ValueError(f"method must be 'paper' or 'reproject', got {method!r}")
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
        self.layout = layout
        self.method = method
        self._impl = _core.Estimator(layout._impl, _METHODS[method], self.config._to_core())

    def step(self, y: np.ndarray, dx: float, dy: float, dtheta: float) -> tuple[np.ndarray, np.ndarray]:
        """One step: sorted ranges and the motion since the last step -> (ranges, source)."""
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
        """The slots Algorithm 3 estimates (slots 10-13 of the paper's 24-slot layouts)."""
        return np.asarray(self._impl.back_slots, dtype=np.int64)

    @property
    def memory(self) -> np.ndarray:
        """reproject: (M, 2) remembered measured points in the current robot frame."""
        return np.asarray(self._impl.memory)


def motion_from_velocity(v: float, w: float, dt: float) -> tuple[float, float, float]:
    """(dx, dy, dtheta) of a unicycle holding (v, w) for dt, integrated exactly on the arc."""
    dx, dy, dth = _core.motion_from_velocity(v, w, dt)
    return float(dx), float(dy), float(dth)
