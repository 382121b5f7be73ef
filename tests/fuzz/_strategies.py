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


# ------------------------------------------------------------------ robot logs (hsr scan)

LOG_FORMATS = ("ros1", "ros2-sqlite3", "ros2-mcap", "mcap")
#: what a hostile /tf_static does to the camera's chain (tests/fuzz/test_fuzz_files.py models each)
TF_DAMAGE = (
    "none",
    "republished",
    "dropped edge",
    "cycle through the base",
    "self loop",
    "two parents",
    "two transforms",
)
#: the topic that also carries a connection of another message type ("/other": a topic hsr scan does not read)
MIXED_TOPICS = ("depth", "info", "odom", "tf", "laser", "/other")


def _float32(v: float) -> float:
    """``v`` as a float32 field holds it (LaserScan's angles): beyond float32's range, +-inf."""
    with np.errstate(over="ignore"):
        return float(np.float32(v))


@st.composite
def level_mounts(draw):
    """(x, y, yaw) of a level camera on the base: metres, radians."""
    return (
        draw(st.floats(-0.1, 0.3)),
        draw(st.floats(-0.1, 0.1)),
        draw(st.floats(-0.6, 0.6)),
    )


@st.composite
def log_recipes(draw):
    """A small depth-camera log with hostile parts: a wall before the camera (any depth,
    nearer than range_min included; none; or REP-117 -inf), a message frame that may change
    mid-log, a damaged /tf_static, an odometry child frame, a topic of two message types, a
    laser with hostile angles, a hostile principal point. Mostly one hostile part at a time, so
    that each is seen alone."""
    encoding = draw(st.sampled_from(["16UC1", "32FC1"]))
    wall = draw(
        st.one_of(
            st.integers(10, 1500).map(lambda mm: mm / 1000),  # whole millimetres: exact in 16UC1
            st.integers(10, 150).map(lambda mm: mm / 1000),  # near: around range_min
            st.sampled_from([math.nan, -math.inf] if encoding == "32FC1" else [math.nan]),
        )
    )
    n = draw(st.integers(1, 4))
    hostile = draw(
        st.lists(st.sampled_from(["tf", "mixed", "laser", "cx", "change"]), min_size=1, max_size=2, unique=True)
    )
    return {
        "fmt": draw(st.sampled_from(LOG_FORMATS)),
        "encoding": encoding,
        "wall": wall,
        "n": n,
        "change_at": draw(st.integers(1, n - 1)) if "change" in hostile and n > 1 else None,
        "mounts": {"a": draw(level_mounts()), "b": draw(level_mounts())},
        "tf": draw(st.sampled_from(TF_DAMAGE[1:])) if "tf" in hostile else "none",
        "dropped": draw(st.integers(0, 4)),
        "footprint": draw(st.booleans()),
        "odom_child": draw(st.sampled_from([None, "base_link", "base_footprint"])),
        "mixed": draw(st.sampled_from(MIXED_TOPICS)) if "mixed" in hostile else None,
        "laser": (
            (draw(st.sampled_from(["angle_min", "angle_increment"])), _float32(draw(HOSTILE_FLOAT)))
            if "laser" in hostile
            else draw(st.sampled_from([None, ("angle_min", 0.0)]))
        ),
        "cx": draw(st.one_of(HOSTILE_FLOAT, st.sampled_from([-0.5, 63.5, -0.6, 63.6, 1e6])))
        if "cx" in hostile
        else None,
    }


#: how a log file is damaged: cut at a fraction of its length, bytes flipped, emptied, removed
LOG_DAMAGE = st.one_of(
    st.tuples(st.just("truncate"), st.floats(0, 1, exclude_max=True)),
    st.tuples(
        st.just("flip"),
        st.lists(st.tuples(st.floats(0, 1, exclude_max=True), st.integers(1, 255)), min_size=1, max_size=8),
    ),
    st.tuples(st.just("empty"), st.none()),
    st.tuples(st.just("remove"), st.none()),
)
