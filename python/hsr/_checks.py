"""Argument checks shared by the Python wrappers: a clear TypeError naming the argument."""

from __future__ import annotations

from numbers import Integral, Real

import numpy as np


def as_int(value: object, name: str) -> int:
    """``value`` as an int; bools and non-integers raise TypeError naming ``name``."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (Integral, np.integer)):
        raise TypeError(f"{name} must be an int, got {type(value).__name__}")
    return int(value)


def as_float(value: object, name: str) -> float:
    """``value`` as a float; bools and non-reals raise TypeError naming ``name``."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (Real, np.floating, np.integer)):
        raise TypeError(f"{name} must be a real number, got {type(value).__name__}")
    return float(value)
