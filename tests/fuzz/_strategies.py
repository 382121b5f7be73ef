"""Shared hypothesis strategies: hostile numbers, shapes, dtypes and memory layouts."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import strategies as st

#: every float a user can type: huge, tiny, subnormal, signed zeros, inf and NaN
FLOATS = st.floats(allow_nan=True, allow_infinity=True, allow_subnormal=True)
EXTREMES = st.sampled_from(
    [0.0, -0.0, 5e-324, 1e-300, 1e154, 1e300, 1.7976931348623157e308, -1e300, math.inf, -math.inf, math.nan]
)
HOSTILE_FLOAT = st.one_of(FLOATS, EXTREMES)
#: what else lands where a number is expected
NOT_A_NUMBER = st.sampled_from(["1", b"1", None, [1.0], (1.0,), {"x": 1}, object(), 1j, True])
HOSTILE_INT = st.one_of(st.integers(-(2**70), 2**70), st.sampled_from([0, -1, 2**31, 2**63, -(2**63)]))

DTYPES = st.sampled_from(
    [np.float32, np.float64, np.float16, np.int32, np.int64, np.uint16, np.uint8, np.bool_, np.complex64, object]
)


@st.composite
def arrays(draw, shape, elements=HOSTILE_FLOAT):
    """A float64 array of ``shape`` with hostile values, then a hostile dtype and layout:
    C or Fortran order, a strided view, or a transposed one."""
    n = int(np.prod(shape)) if len(shape) else 1
    values = draw(st.lists(elements, min_size=n, max_size=n))
    a = np.array(values, dtype=np.float64).reshape(shape)
    dtype = draw(st.one_of(st.just(np.float64), st.just(np.float32), DTYPES))
    with np.errstate(all="ignore"):
        try:
            a = a.astype(dtype)
        except (TypeError, ValueError):
            pass
    layout = draw(st.sampled_from(["c", "f", "strided", "transposed"]))
    if layout == "f":
        a = np.asfortranarray(a)
    elif layout == "strided" and a.ndim >= 1:
        big = np.repeat(a, 2, axis=0)
        a = big[::2]
    elif layout == "transposed" and a.ndim == 2:
        a = np.ascontiguousarray(a.T).T
    return a


def shapes(last=None, max_rows=40):
    """Shapes around the expected one: (N, last) mostly, with wrong ranks and widths."""
    good = st.tuples(st.integers(0, max_rows), st.just(last)) if last else st.tuples(st.integers(0, max_rows))
    bad = st.sampled_from([(), (3,), (0,), (4, 2), (2, 4), (2, 3, 1), (1, 1, 3), (0, 0)])
    return st.one_of(good, good, bad)
