"""Slot layouts (paper Section III-B, eqs. 8-15): the camera's beams among the planner's slots.

Slot 0 is the first slot counter-clockwise of the robot's front; slots go counter-clockwise
and the last one is just right of the front. ``sort`` puts homogenized beams (from
``layout.scan_spec``) into their slots, NaN in the slots the camera cannot see.

- :class:`PaperLayout`: the paper's layout (Table 1): ``ScanSpec.from_fov`` beams, the left
  half in slots ``0..N/2-1``, the right half ending at the last slot, the unknown slots
  spread evenly over the unseen angle Gamma (eqs. 10, 14, 15; see docs/method.md).
- :class:`AlignedLayout`: slots at the laser's own angles ``k * 360/n_total`` degrees; the
  camera's beams are the laser beams inside its field of view.

Every layout holds the planner's :class:`PlannerSpec` (``n_total`` slots and the range band
``range_min``/``range_max``, metres; defaults 24, 0.12, 3.5 from the C++ core): its
``scan_spec`` is built with that band and an :class:`~hsr.estimator.Estimator` takes its band
from it, so a hit between 3.5 m and a larger ``range_max`` is kept as measured.
"""

from __future__ import annotations

import numpy as np

from hsr import _core
from hsr._checks import as_float, as_int, choice
from hsr.names import LAYOUTS  # the layout kinds by name, for make_layout and the CLI
from hsr.scan_spec import ScanSpec

__all__ = ["Layout", "PaperLayout", "AlignedLayout", "PlannerSpec", "make_layout", "LAYOUTS"]

PlannerSpec = _core.PlannerSpec
"""The planner's input: ``n_total`` slots over the full circle and its range band
``[range_min, range_max]`` in metres (the C++ core's hsr::PlannerSpec)."""
#: The defaults of the planner (the C++ core's): n_total, range_min, range_max.
DEFAULT_PLANNER = PlannerSpec()


def _planner(n_total: object, range_min: object, range_max: object) -> PlannerSpec:
    return PlannerSpec(as_int(n_total, "n_total"), as_float(range_min, "range_min"), as_float(range_max, "range_max"))


class Layout:
    """A slot layout. Build one with :class:`PaperLayout` or :class:`AlignedLayout`."""

    _impl: _core.Layout

    @property
    def kind(self) -> str:
        return "paper" if self._impl.kind == _core.Layout.Kind.Paper else "aligned"

    @property
    def fov_deg(self) -> float:
        return self._impl.fov_deg

    @property
    def scan_spec(self) -> ScanSpec:
        """The ScanSpec to homogenize this camera with."""
        return self._impl.scan_spec

    @property
    def planner(self) -> PlannerSpec:
        """The planner's slot count and range band (the core's PlannerSpec)."""
        return self._impl.planner

    @property
    def n_total(self) -> int:
        return self._impl.n_total

    @property
    def range_min(self) -> float:
        """The planner's range band, metres: nearer readings read range_min."""
        return self._impl.planner.range_min

    @property
    def range_max(self) -> float:
        """The planner's range band, metres: no return reads range_max."""
        return self._impl.planner.range_max

    @property
    def slot_angles(self) -> np.ndarray:
        """(n_total,) float64 radians in (-pi, pi], slot 0 first counter-clockwise of the front."""
        return np.asarray(self._impl.slot_angles)

    @property
    def known_slots(self) -> np.ndarray:
        return np.asarray(self._impl.known_slots, dtype=np.int64)

    @property
    def unknown_slots(self) -> np.ndarray:
        return np.asarray(self._impl.unknown_slots, dtype=np.int64)

    @property
    def slot_of_beam(self) -> np.ndarray:
        """slot_of_beam[i]: the slot that homogenized beam i fills."""
        return np.asarray(self._impl.slot_of_beam, dtype=np.int64)

    @property
    def gamma(self) -> float:
        """The angle the camera does not see (eq. 14), radians."""
        return self._impl.gamma

    @property
    def xi(self) -> float:
        """The spacing of the unknown slots, radians (eq. 10, read as Gamma/(N_u + 1))."""
        return self._impl.xi

    @property
    def c_x(self) -> float:
        """Eq. (11): N/2 - 1."""
        return self._impl.c_x

    def sort(self, ranges: np.ndarray) -> np.ndarray:
        """Eq. (8): (n_beams,) homogenized ranges -> (n_total,) float32, NaN where unknown."""
        return self._impl.sort(ranges)

    def __repr__(self) -> str:
        return (
            f"{type(self).__name__}({self.fov_deg:g}, n_total={self.n_total}, "
            f"range_min={self.range_min:g}, range_max={self.range_max:g})"
        )


class PaperLayout(Layout):
    """The paper's layout for a camera of ``fov_deg`` degrees (Table 1), for a planner of
    ``n_total`` slots and the range band ``[range_min, range_max]`` (metres)."""

    def __init__(
        self,
        fov_deg: float,
        n_total: int = DEFAULT_PLANNER.n_total,
        range_min: float = DEFAULT_PLANNER.range_min,
        range_max: float = DEFAULT_PLANNER.range_max,
    ) -> None:
        self._impl = _core.Layout.paper(as_float(fov_deg, "fov_deg"), _planner(n_total, range_min, range_max))


class AlignedLayout(Layout):
    """Slots at the laser's beam angles; the camera fills those inside its field of view.
    Arguments as :class:`PaperLayout`."""

    def __init__(
        self,
        fov_deg: float,
        n_total: int = DEFAULT_PLANNER.n_total,
        range_min: float = DEFAULT_PLANNER.range_min,
        range_max: float = DEFAULT_PLANNER.range_max,
    ) -> None:
        self._impl = _core.Layout.aligned(as_float(fov_deg, "fov_deg"), _planner(n_total, range_min, range_max))


def make_layout(
    kind: str,
    fov_deg: float,
    n_total: int = DEFAULT_PLANNER.n_total,
    range_min: float = DEFAULT_PLANNER.range_min,
    range_max: float = DEFAULT_PLANNER.range_max,
) -> Layout:
    """A layout by name (one of :data:`LAYOUTS`: ``"paper"`` or ``"aligned"``)."""
    cls = {"paper": PaperLayout, "aligned": AlignedLayout}[choice(kind, "layout", LAYOUTS)]
    return cls(fov_deg, n_total, range_min, range_max)
