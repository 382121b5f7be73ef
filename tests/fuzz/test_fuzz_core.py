"""Fuzzing the C++ core through its Python API: homogenization, ScanSpec, layouts, the
estimator and the synchronizer. Every call ends in a valid result or a TypeError/ValueError."""

from __future__ import annotations

import json
import math
import subprocess
import sys
import textwrap

import hsr
import numpy as np
import pytest
from _strategies import HOSTILE_FLOAT, HOSTILE_INT, NOT_A_NUMBER, arrays, shapes
from hypothesis import example, given
from hypothesis import strategies as st

DOCUMENTED = (TypeError, ValueError)


def _call(f, *args, **kw):
    """f(...) or None when it raised a documented exception."""
    try:
        return f(*args, **kw)
    except DOCUMENTED:
        return None


def _raises_named(f, name: str) -> None:
    """f() raises TypeError/ValueError naming ``name`` in a sentence, not pybind11's
    "incompatible function arguments" signature dump (which names every argument)."""
    with pytest.raises((TypeError, ValueError), match=name) as info:
        f()
    assert "incompatible" not in str(info.value), str(info.value)[:200]


# --- homogenization -----------------------------------------------------------------------

SPECS = [hsr.ScanSpec.laser(24), hsr.ScanSpec.from_fov(90.0), hsr.ScanSpec.laser(360)]


@st.composite
def valid_clouds(draw):
    """An (N, 3) float32 or float64 cloud, any values (NaN and inf points are dropped), in any
    memory layout the API documents: every one must be accepted."""
    n = draw(st.integers(0, 40))
    a = np.array(draw(st.lists(HOSTILE_FLOAT, min_size=3 * n, max_size=3 * n)), np.float64).reshape(n, 3)
    with np.errstate(all="ignore"):
        a = a.astype(draw(st.sampled_from([np.float32, np.float64])))
    layout = draw(st.sampled_from(["c", "f", "strided"]))
    if layout == "f":
        a = np.asfortranarray(a)
    elif layout == "strided":
        a = np.repeat(a, 2, axis=0)[::2]
    return a


#: (valid, value): the hostile mix, and inputs the API must accept (a blanket TypeError or
#: ValueError fails there instead of passing as "documented").
CLOUDS = st.one_of(st.tuples(st.just(False), shapes(3).flatmap(arrays)), st.tuples(st.just(True), valid_clouds()))


@given(st.sampled_from(SPECS), CLOUDS)
@example(SPECS[0], (True, np.array([[1.0, 0.0, 0.0], [0.0, 2.0, 0.0]], np.float32)))
def test_homogenize_any_cloud(spec, case):
    valid, points = case
    out = hsr.homogenize(points, spec) if valid else _call(hsr.homogenize, points, spec)
    if out is None:
        return
    assert out.shape == (spec.n_beams,) and out.dtype == np.float32
    finite = out[np.isfinite(out)]
    # the range band, with float32 rounding of the band's ends
    assert np.all(finite >= np.float32(spec.range_min)) and np.all(finite <= np.float32(spec.range_max))
    assert not np.any(np.isnan(out))
    if valid and spec == SPECS[0] and points.shape[0] == 2 and points[0, 0] == 1.0:  # the example
        assert out[0] == 1.0 and out[6] == 2.0 and np.isinf(np.delete(out, [0, 6])).all()


@given(st.sampled_from(SPECS), arrays((12, 3)), arrays((12, 3)))
def test_homogenize_more_points_never_lengthen_a_beam(spec, a, b):
    """Each beam is the minimum over its points: adding points can only shorten it."""
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)  # valid dtype, hostile values
    one = hsr.homogenize(a, spec)
    both = hsr.homogenize(np.concatenate([a, b]), spec)
    assert np.all(both <= one)


def _rigid(yaw: float, t: tuple[float, float, float]) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0, t[0]], [s, c, 0, t[1]], [0, 0, 1, t[2]], [0, 0, 0, 1]], float)


#: (valid, lo, hi, extrinsic): hostile numbers and matrices, and configurations the API must
#: accept: finite lo <= hi and None or a rigid transform.
_BAND = st.floats(-1e6, 1e6)
HOMOGENIZERS = st.one_of(
    st.tuples(
        st.just(False),
        st.one_of(HOSTILE_FLOAT, NOT_A_NUMBER),
        st.one_of(HOSTILE_FLOAT, NOT_A_NUMBER),
        st.one_of(st.none(), arrays((4, 4)), arrays((3, 3))),
    ),
    st.tuples(
        st.just(True),
        _BAND,
        _BAND,
        st.one_of(st.none(), st.builds(_rigid, st.floats(-10, 10), st.tuples(_BAND, _BAND, _BAND))),
    ).map(lambda c: (c[0], min(c[1], c[2]), max(c[1], c[2]), c[3])),
)


@given(HOMOGENIZERS)
@example((True, -1.0, 1.0, None))
def test_homogenizer_construction(case):
    valid, lo, hi, extrinsic = case
    h = hsr.Homogenizer(SPECS[0], extrinsic, lo, hi) if valid else _call(hsr.Homogenizer, SPECS[0], extrinsic, lo, hi)
    if h is not None:
        out = h(np.zeros((1, 3)))
        assert out.shape == (24,)
    if valid and extrinsic is None and lo <= 0.0 <= hi:  # a point 1 m ahead, inside the band
        out = h(np.array([[1.0, 0.0, 0.0]]))
        assert out[0] == 1.0 and np.isinf(out[1:]).all()


@given(
    st.tuples(st.integers(0, 6), st.integers(0, 9)).flatmap(arrays),
    st.tuples(HOSTILE_FLOAT, HOSTILE_FLOAT, HOSTILE_FLOAT, HOSTILE_FLOAT),
    HOSTILE_FLOAT,
    st.booleans(),
)
def test_from_depth_any_image(depth, intrinsics, scale, footprint):
    h = hsr.Homogenizer(SPECS[1], None, -0.5, 0.5)
    out = _call(h.from_depth, depth, *intrinsics, depth_scale=scale, footprint=footprint)
    if out is not None:
        assert out.shape == (SPECS[1].n_beams,) and not np.any(np.isnan(out))
    pts = _call(hsr.depth_to_points, depth, *intrinsics, depth_scale=scale)
    if pts is not None:
        assert pts.shape == depth.shape + (3,) and pts.dtype == np.float32  # organized cloud


#: optical frame (z forward, x right, y down) -> robot base frame (x forward, y left, z up)
OPTICAL = np.array([[0, 0, 1, 0], [-1, 0, 0, 0], [0, -1, 0, 0], [0, 0, 0, 1]], float)


def test_footprint_edge_beyond_range_max_is_no_return():
    """Issue 16: one pixel at depth 3 m with fx = 0.5 spans +-45 degrees; its edges are
    3 / cos(45 deg) = 4.24 m away, beyond range_max = 3.5 m. Without the footprint only the
    centre beam has a return; with it, no beam may read exactly range_max (the footprint's
    ranges 3 / cos(theta) reach 3.5 m only at 31 degrees, inside a beam whose nearest point is
    nearer): that reading is a phantom obstacle where there is no return."""
    h = hsr.Homogenizer(hsr.ScanSpec.from_fov(90.0), OPTICAL, -1.0, 1.0)
    img = np.full((1, 1), 3.0, np.float32)
    with_fp = h.from_depth(img, 0.5, 0.5, 0.0, 0.0, footprint=True)
    without = h.from_depth(img, 0.5, 0.5, 0.0, 0.0, footprint=False)
    assert np.isfinite(without).sum() == 1
    assert not np.any((with_fp == np.float32(3.5)) & np.isinf(without)), with_fp


FOOTPRINT_REPRO = """
import json, sys, numpy as np, hsr
OPTICAL = np.array({optical})
spec = hsr.ScanSpec(*{spec}) if {partial} else hsr.ScanSpec.laser(*{spec})
h = hsr.Homogenizer(spec, OPTICAL)
img = np.full((1, 1), 2.0, np.{dtype})
out = [h.from_depth(img, {fx}, 1.0, {cx}, 0.0, footprint=fp).tolist() for fp in (True, False)]
json.dump(out, sys.stdout)
"""


def _footprint_child(spec, partial, fx, cx, dtype):
    """from_depth (footprint on, off) on one 2 m pixel, in a child process: a hang fails here
    after the timeout instead of hanging the suite."""
    code = FOOTPRINT_REPRO.format(optical=OPTICAL.tolist(), spec=spec, partial=partial, fx=fx, cx=cx, dtype=dtype)
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr[-500:]
    fp, plain = json.loads(r.stdout)
    return np.array(fp), np.array(plain)


@pytest.mark.parametrize("dtype", ["float32", "float64"])
@pytest.mark.parametrize("inc", [1e-3, 1e-20])
def test_footprint_across_a_partial_circles_gap(inc, dtype):
    """Issue 16, the slow input `make fuzz` found: a one-beam spec with a tiny increment (a
    turn is 2*pi/inc beams: 6e20 for 1e-20). The footprint loop stepped a double position
    from the centre's to the edge's, which never ended past 2**53; and it stopped n_beams
    from the centre, so it never reached the beam across the gap. The pixel's centre ray
    (cx = -1/4, fx = 1) is at -atan(1/4) = -14 degrees, outside the beam at 0; its left edge
    (u - 1/2) is at +14 degrees, so the footprint crosses 0: the beam reads that edge's range,
    2 * hypot(1, 1/4) m; without the footprint nothing reaches it."""
    fp, plain = _footprint_child((0.0, 0.0, inc, 0.0, 10.0), True, 1.0, -0.25, dtype)
    np.testing.assert_allclose(fp, [2.0 * math.hypot(1.0, 0.25)], rtol=1e-6)
    assert np.isposinf(plain).all()


def test_huge_footprint_covers_every_beam_it_spans_once():
    """One 2 m pixel 100 focal lengths wide (fx = 0.01): its edges are at +-atan(50) = +-88.85
    degrees, 2 * hypot(1, 50) m away. On a 3600-beam laser (0.1 degree bins from 0) every bin
    that the arc from -88.85 to +88.85 degrees meets reads the edge range, across the first
    bin edge at -0.05 degrees (the wrap), except the centre's beam (0), which reads the centre;
    the rest read +inf."""
    n = 3600
    fp, plain = _footprint_child((n, 0.0, 200.0), False, 0.01, 0.0, "float64")
    edge = math.atan(50.0)
    centres = np.remainder(np.arange(n) * (2 * math.pi / n) + math.pi, 2 * math.pi) - math.pi
    reached = np.abs(centres) - math.pi / n < edge  # the bin [c - inc/2, c + inc/2) meets the arc
    expected = np.where(reached, 2.0 * math.hypot(1.0, 50.0), np.inf)
    expected[0] = 2.0
    np.testing.assert_allclose(fp, expected, rtol=1e-6)
    assert 1700 < reached.sum() < 1800  # about half the circle
    np.testing.assert_array_equal(plain, np.where(np.arange(n) == 0, 2.0, np.inf))


# --- ScanSpec and layouts -----------------------------------------------------------------


@given(st.tuples(*[st.one_of(HOSTILE_FLOAT, NOT_A_NUMBER)] * 5))
def test_scan_spec_any_numbers(args):
    s = _call(hsr.ScanSpec, *args)
    if s is not None:
        # a spec that exists is usable: a bounded, positive number of beams
        assert 1 <= s.n_beams <= 2**31 and s.range_min < s.range_max


@given(st.one_of(HOSTILE_FLOAT, st.integers(-10, 400)), st.integers(-4, 100))
def test_layouts_any_fov(fov, n_total):
    for cls in (hsr.PaperLayout, hsr.AlignedLayout):
        L = _call(cls, fov, n_total)
        if L is not None:
            assert L.n_total == n_total and 0 < L.fov_deg <= 360
            y = L.sort(np.full(L.scan_spec.n_beams, 2.0, np.float32))
            assert y.shape == (n_total,)


def test_paper_layout_refuses_non_numbers_and_fractional_slots():
    """Issue 16: PaperLayout(90, 24.7) became 24 slots; "90" and True were accepted."""
    for args in [("90",), (True,), (90, 24.7)]:
        with pytest.raises((TypeError, ValueError)):
            hsr.PaperLayout(*args)


def test_out_of_range_ints_get_named_errors():
    for f, name in [
        (lambda: hsr.ScanSpec.laser(2**40), "n_beams"),
        (lambda: hsr.Estimator(hsr.PaperLayout(90), max_points=2**31), "max_points"),
        (lambda: hsr.Estimator(hsr.PaperLayout(90)).step(np.zeros(24, np.float32), "1", 0, 0), "dx"),
    ]:
        _raises_named(f, name)


def test_homogenizer_huge_thread_count_named():
    _raises_named(lambda: hsr.Homogenizer(SPECS[0], n_threads=2**40), "n_threads")


# --- the estimator: random call sequences -------------------------------------------------

#: motions the estimator must survive: any float (beyond ~1e154, d*d overflowed and the paper
#: estimator segfaulted, issue 16; NaN/inf motion is a ValueError naming the argument).
MOTION = st.one_of(st.floats(-1e150, 1e150), st.sampled_from([0.0, 1e-300, -1e-300]), HOSTILE_FLOAT)

STEP = st.tuples(
    st.just("step"),
    st.one_of(shapes(), st.just((24,))).flatmap(lambda s: arrays(s, st.one_of(st.floats(0, 10), HOSTILE_FLOAT))),
    MOTION,
    MOTION,
    MOTION,
)
CALL = st.one_of(STEP, STEP, STEP, st.just(("reset",)), st.just(("memory",)))


@given(st.sampled_from(hsr.estimator.METHODS), st.sampled_from([90.0, 120.0, 180.0]), st.lists(CALL, max_size=12))
def test_estimator_random_sequences(method, fov, calls):
    L = hsr.PaperLayout(fov)
    E = hsr.Estimator(L, method=method)
    lo, hi = L.range_min, L.range_max
    for c in calls:
        if c[0] == "reset":
            E.reset()
        elif c[0] == "memory":
            m = E.memory
            assert m.ndim == 2 and m.shape[1] == 2 and np.all(np.isfinite(m))
        else:
            _, y, dx, dy, dth = c
            r = _call(E.step, y, dx, dy, dth)
            if r is None:
                continue
            ranges, source = (np.asarray(v) for v in r)
            assert ranges.shape == (24,) and source.shape == (24,)
            assert np.all((ranges >= np.float32(lo)) & (ranges <= np.float32(hi))), ranges
            assert set(source.tolist()) <= {int(s) for s in hsr.Source}
            # Measured slots read the measurement clamped into the band (+inf: range_max).
            ym = np.asarray(y, np.float64)
            meas = source == int(hsr.Source.MEASURED)
            want = np.clip(np.where(np.isposinf(ym), hi, ym), lo, hi)[meas]
            np.testing.assert_allclose(ranges[meas], want, rtol=1e-6, atol=1e-6)


ESTIMATOR_REPRO = """
import numpy as np, hsr
L = hsr.PaperLayout(90); E = hsr.Estimator(L, method="paper")
y = L.sort(np.full(L.scan_spec.n_beams, 2, np.float32))
E.step(y, .01, 0, .01)
try:
    E.step(y, {dx}, 0, 0)
except (TypeError, ValueError):
    pass
"""


def test_estimator_huge_motion_does_not_crash():
    """Issue 16's repro, in a child process (a segfault must not take pytest down)."""
    for dx in ("1e300", "1e154", "-1e200"):
        r = subprocess.run(
            [sys.executable, "-c", textwrap.dedent(ESTIMATOR_REPRO.format(dx=dx))],
            capture_output=True,
            text=True,
            timeout=120,
        )
        assert r.returncode == 0, f"dx={dx}: exit {r.returncode} {r.stderr[-300:]}"


# --- the synchronizer: random push sequences -----------------------------------------------

PUSH = st.tuples(st.one_of(st.integers(-1, 3), NOT_A_NUMBER), st.one_of(st.floats(0, 100), HOSTILE_FLOAT, NOT_A_NUMBER))


@given(
    st.integers(2, 3),
    st.integers(1, 4),
    st.one_of(st.floats(0, 5), st.just(math.inf)),
    st.lists(st.one_of(PUSH, st.just("reset")), max_size=40),
)
def test_sync_random_sequences(n, q, max_interval, pushes):
    s = hsr.ApproximateTimeSync(n, q, max_interval)
    used, last_set = set(), [-math.inf] * n
    for k, item in enumerate(pushes):
        if item == "reset":
            s.reset()
            last_set = [-math.inf] * n
            continue
        source, stamp = item
        sets = _call(s.push, source, stamp, k)
        for st_ in sets or ():
            assert len(st_) == n
            stamps = [m[0] for m in st_]
            assert max(stamps) - min(stamps) <= max_interval
            for i, (t, payload) in enumerate(st_):
                assert payload not in used  # each message in at most one set
                used.add(payload)
                assert t >= last_set[i]  # sets do not cross
                last_set[i] = t
        assert all(0 <= p <= q for p in s.pending)


#: (valid, n, q, max_interval, age_penalty): hostile values, and configurations the API must
#: accept (2 <= n, 1 <= q, max_interval >= 0 or inf, finite age_penalty >= 0).
SYNCS = st.one_of(
    st.tuples(
        st.just(False),
        st.one_of(HOSTILE_INT, NOT_A_NUMBER),
        st.one_of(HOSTILE_INT, NOT_A_NUMBER),
        st.one_of(HOSTILE_FLOAT, NOT_A_NUMBER),
        st.one_of(HOSTILE_FLOAT, NOT_A_NUMBER),
    ),
    st.tuples(
        st.just(True),
        st.integers(2, 16),
        st.integers(1, 1000),
        st.one_of(st.floats(0, 1e300), st.just(math.inf)),
        st.floats(0, 1e300),
    ),
)


@given(SYNCS)
@example((True, 2, 10, math.inf, 0.1))
def test_sync_construction(case):
    valid, n, q, mi, ap = case
    s = hsr.ApproximateTimeSync(n, q, mi, ap) if valid else _call(hsr.ApproximateTimeSync, n, q, mi, ap)
    if s is not None:
        assert s.n_sources == n and s.queue_size == q
    if valid:  # one message per source, all at one stamp: one set, exact, at the last push
        for i in range(n - 1):
            assert s.push(i, 5.0, i) == []
        assert s.push(n - 1, 5.0, n - 1) == [tuple((5.0, i) for i in range(n))]


def test_pipeline_push_checks_the_cloud_when_pushed():
    p = hsr.Pipeline.rig360(np.eye(4), np.diag([-1.0, -1.0, 1.0, 1.0]))
    for bad in ("not a cloud", np.zeros((5, 2)), np.zeros(3)):
        with pytest.raises((TypeError, ValueError)):
            p.push(0, 0.0, bad)
