"""Tests for hsr.homogenize, hsr.Homogenizer, Homogenizer.from_depth and hsr.depth_to_points.

The expected outputs come from an independent float64 numpy reference of the written
contract (docs/method.md):

  p' = R p + t; drop non-finite p'; keep min_height <= z' <= max_height;
  r = hypot(x', y'), keep range_min <= r <= range_max;
  phi = atan2(y', x'), t = (phi - (angle_min - inc/2)) mod 2*pi, k = floor(t / inc),
  keep k < n_beams (clamped to n_beams - 1 on a full-circle spec);
  out[k] = min r, +inf for an empty beam; float32.

The library may use float math for float32 input, so random clouds are put in *generic
position* first: a point whose angle is within 1e-4 rad of a bin edge, whose range is within
1e-4 (relative) of range_min / range_max, or whose height is within 1e-5 of a height limit is
replaced by NaN (which must be dropped anyway). Exact-boundary behaviour has its own tests
with closed-form answers.
"""

import math
import os
import subprocess
import sys
import warnings
import zlib
from concurrent.futures import ThreadPoolExecutor

import hsr
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

TWO_PI = 2.0 * math.pi
INF = float("inf")
NAN = float("nan")
F32_EPS = float(np.finfo(np.float32).eps)


# ======================================================================================
# independent reference
# ======================================================================================


class Ref:
    """The beam layout computed from the numbers passed to the library, not read back."""

    def __init__(self, amin, amax, inc, rmin=0.12, rmax=3.5):
        self.amin, self.amax, self.inc = float(amin), float(amax), float(inc)
        self.rmin, self.rmax = float(rmin), float(rmax)
        by_span = math.floor((self.amax - self.amin) / self.inc + 1e-9) + 1
        by_turn = math.floor(TWO_PI / self.inc + 1e-9)
        self.n = int(min(by_span, by_turn))
        self.full = self.n * self.inc >= TWO_PI - 1e-9 * self.inc
        self.start = self.amin - self.inc / 2

    def offset(self, phi):
        t = np.mod(np.asarray(phi, dtype=np.float64) - self.start, TWO_PI)
        return np.where(t >= TWO_PI, t - TWO_PI, t)

    def beam(self, phi):
        """Beam index per direction, -1 outside every beam."""
        k = np.floor(self.offset(phi) / self.inc).astype(np.int64)
        if self.full:
            k = np.minimum(k, self.n - 1)
        return np.where(k < self.n, k, -1)

    def edge_distance(self, phi):
        """Circular distance (rad) of each direction to the nearest bin edge."""
        t = self.offset(phi)
        j = np.clip(np.round(t / self.inc), 0, self.n)
        d = np.abs(t - j * self.inc)
        return np.minimum(d, TWO_PI - t)  # the edge at 0 seen from just below 2*pi


def rot(yaw=0.0, pitch=0.0, roll=0.0):
    cy, sy = math.cos(yaw), math.sin(yaw)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cr, sr = math.cos(roll), math.sin(roll)
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1.0]])
    ry = np.array([[cp, 0, sp], [0, 1.0, 0], [-sp, 0, cp]])
    rx = np.array([[1.0, 0, 0], [0, cr, -sr], [0, sr, cr]])
    return rz @ ry @ rx


def rigid(R, t):
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = t
    return T


# Camera at (0.05, 0, 0.2) looking along robot +x: optical z -> robot x, optical x -> robot -y,
# optical y -> robot -z.
R_CAM = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
T_CAM = rigid(R_CAM, [0.05, 0.0, 0.2])


def random_extrinsic(rng):
    R = rot(rng.uniform(-math.pi, math.pi), rng.uniform(-0.2, 0.2), rng.uniform(-0.2, 0.2))
    return rigid(R, rng.uniform(-0.5, 0.5, 3))


def to_robot(points, T):
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if T is None:
        return p.copy()
    with np.errstate(invalid="ignore", over="ignore"):
        return p @ T[:3, :3].T + T[:3, 3]


def ref_homogenize(points, ref, T=None, zmin=-INF, zmax=INF):
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    q = to_robot(p, T)
    ok = np.isfinite(q).all(axis=1) & np.isfinite(p).all(axis=1)
    q = q[ok]
    q = q[(q[:, 2] >= zmin) & (q[:, 2] <= zmax)]
    with np.errstate(over="ignore"):  # huge finite coordinates: r = inf, dropped as out of range
        r = np.hypot(q[:, 0], q[:, 1])
    keep = (r >= ref.rmin) & (r <= ref.rmax)
    q, r = q[keep], r[keep]
    k = ref.beam(np.arctan2(q[:, 1], q[:, 0]))
    r, k = r[k >= 0], k[k >= 0]
    out = np.full(ref.n, np.inf)
    np.minimum.at(out, k, r)
    return out.astype(np.float32)


def generic_mask(points, ref, T=None, zmin=-INF, zmax=INF):
    """True for points whose fate cannot depend on float32 vs float64 arithmetic."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    q = to_robot(p, T)
    fin = np.isfinite(q).all(axis=1) & np.isfinite(p).all(axis=1)
    safe = np.ones(len(p), dtype=bool)
    qf = q[fin]
    z = qf[:, 2]
    with np.errstate(over="ignore"):  # huge finite coordinates: r = inf is "far", as intended
        r = np.hypot(qf[:, 0], qf[:, 1])
    phi = np.arctan2(qf[:, 1], qf[:, 0])
    with np.errstate(invalid="ignore"):
        bad = (np.abs(z - zmin) < 1e-5) | (np.abs(z - zmax) < 1e-5)
        bad |= np.abs(r - ref.rmin) < 1e-4 * ref.rmin + 1e-12
        bad |= np.abs(r - ref.rmax) < 1e-4 * ref.rmax
        bad |= r < 1e-3
        bad |= ref.edge_distance(phi) < 1e-4
    safe[np.flatnonzero(fin)[bad]] = False
    return safe


def sanitize(points, ref, T=None, zmin=-INF, zmax=INF):
    """A copy of points (any shape (..., 3)) with non-generic points replaced by NaN."""
    a = np.array(points, copy=True)
    flat = a.reshape(-1, 3)
    m = generic_mask(flat, ref, T, zmin, zmax)
    flat[~m] = np.nan
    return a


def atol_for(points, T):
    """Absolute slack for float32 arithmetic on the transform: a few ulps of the largest
    coordinate among the points that can reach the output."""
    p = np.asarray(points).reshape(-1, 3)
    if p.dtype != np.float32:
        return 0.0
    q = to_robot(p, T)
    with np.errstate(invalid="ignore"):
        near = np.isfinite(q).all(axis=1) & (np.hypot(q[:, 0], q[:, 1]) <= 100.0)
    fin = p[near].astype(np.float64)
    scale = 1.0 + (float(np.abs(fin).max()) if fin.size else 0.0)
    if T is not None:
        scale += float(np.abs(T[:3, 3]).sum())
    return 8.0 * F32_EPS * scale


def assert_scan(out, expected, ref, rtol=2e-6, atol=0.0, msg=""):
    assert isinstance(out, np.ndarray), msg
    assert out.dtype == np.float32, msg
    assert out.shape == (ref.n,), msg
    assert not np.isnan(out).any(), msg
    np.testing.assert_array_equal(np.isinf(out), np.isinf(expected), err_msg="inf pattern " + msg)
    fin = np.isfinite(expected)
    np.testing.assert_allclose(out[fin], expected[fin], rtol=rtol, atol=atol, err_msg=msg)
    assert_valid_values(out, ref)


def assert_valid_values(out, ref):
    assert out.dtype == np.float32
    assert out.shape == (ref.n,)
    assert not np.isnan(out).any()
    fin = out[np.isfinite(out)]
    assert (fin >= np.float32(ref.rmin)).all(), fin.min()
    assert (fin <= np.float32(ref.rmax)).all(), fin.max()
    assert (out[~np.isfinite(out)] > 0).all()  # +inf, never -inf


# ======================================================================================
# specs under test: (constructor, independent reference)
# ======================================================================================

_I90 = (math.pi / 2) / 7
_I180 = math.pi / 13
_I241 = math.radians(241) / 17
SPECS = {
    "fov90": (lambda: hsr.ScanSpec.from_fov(90), Ref(math.pi / 4 + 0.1 - 7 * _I90, math.pi / 4 + 0.1, _I90)),
    "fov180_r": (
        lambda: hsr.ScanSpec.from_fov(180, range_min=0.3, range_max=2.5),
        Ref(math.pi / 2 + 0.1 - 13 * _I180, math.pi / 2 + 0.1, _I180, 0.3, 2.5),
    ),
    "laser24": (lambda: hsr.ScanSpec.laser(24), Ref(0.0, TWO_PI - TWO_PI / 24, TWO_PI / 24)),
    "laser360": (lambda: hsr.ScanSpec.laser(360, 0.05, 6.0), Ref(0.0, TWO_PI - TWO_PI / 360, TWO_PI / 360, 0.05, 6.0)),
    "pm_pi": (lambda: hsr.ScanSpec(-math.pi, math.pi, TWO_PI / 24), Ref(-math.pi, math.pi, TWO_PI / 24)),
    "wrap": (lambda: hsr.ScanSpec(3.0, 4.0, 0.2, 0.2, 3.0), Ref(3.0, 4.0, 0.2, 0.2, 3.0)),
    "wrap_neg": (lambda: hsr.ScanSpec(-4.0, -3.0, 0.25), Ref(-4.0, -3.0, 0.25)),
    "odd_full": (
        lambda: hsr.ScanSpec(1.0, 1.0 + 6 * TWO_PI / 7, TWO_PI / 7),
        Ref(1.0, 1.0 + 6 * TWO_PI / 7, TWO_PI / 7),
    ),
    "fine": (lambda: hsr.ScanSpec(-0.3, 0.3, 0.01), Ref(-0.3, 0.3, 0.01)),
    # 18 beams, a turn of 25.39 beams: the spec of the defect reported in docs/benchmarks.md
    "fov241": (
        lambda: hsr.ScanSpec.from_fov(241),
        Ref(math.radians(120.5) + 0.1 - 17 * _I241, math.radians(120.5) + 0.1, _I241),
    ),
}


def seed_of(*key):
    return zlib.crc32(repr(key).encode())


def get_spec(name):
    make, ref = SPECS[name]
    return make(), ref


def test_reference_layouts_are_what_the_library_builds():
    # Sanity of the test's own reference (and of the library's counting).
    expect_n = {
        "fov90": 8,
        "fov180_r": 14,
        "laser24": 24,
        "laser360": 360,
        "pm_pi": 24,
        "wrap": 6,
        "wrap_neg": 5,
        "odd_full": 7,
        "fine": 61,
        "fov241": 18,
    }
    expect_full = {"laser24", "laser360", "pm_pi", "odd_full"}
    for name, (make, ref) in SPECS.items():
        s = make()
        assert ref.n == expect_n[name], name
        assert ref.full == (name in expect_full), name
        assert s.n_beams == ref.n, name
        assert s.full_circle == ref.full, name


# ======================================================================================
# random clouds
# ======================================================================================


def random_robot_points(rng, n, zlo=-0.6, zhi=1.2, rmax=4.5):
    """Points in the robot frame: a mix of uniform and log-uniform ranges, all directions."""
    r = np.where(rng.random(n) < 0.5, rng.uniform(0.0, rmax, n), np.exp(rng.uniform(math.log(0.03), math.log(rmax), n)))
    phi = rng.uniform(-math.pi, math.pi, n)
    z = rng.uniform(zlo, zhi, n)
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=1)


def to_sensor(q, T):
    if T is None:
        return q
    return (q - T[:3, 3]) @ T[:3, :3]  # R^T (q - t)


def make_cloud(rng, n, ref, T, zmin, zmax, dtype, nonfinite=0.08):
    p = to_sensor(random_robot_points(rng, n), T).astype(dtype)
    m = rng.random(n) < nonfinite
    col = rng.integers(0, 3, n)
    vals = rng.choice(np.array([np.nan, np.inf, -np.inf]), n)
    p[m, col[m]] = vals[m]
    return sanitize(p, ref, T, zmin, zmax)


def garbage_like(rng, shape, ref, T, dtype):
    """Close, valid-looking points to fill the gaps of strided buffers: reading them by
    mistake changes the answer."""
    n = int(np.prod(shape[:-1]))
    r = rng.uniform(max(ref.rmin, 0.05) * 1.1, max(ref.rmin, 0.05) * 1.5, n)
    phi = rng.uniform(-math.pi, math.pi, n)
    q = np.stack([r * np.cos(phi), r * np.sin(phi), np.full(n, 0.1)], axis=1)
    return to_sensor(q, T).astype(dtype).reshape(shape)


VIEWS = ["c", "strided", "colstride", "fortran", "transposed_back", "reversed"]


def make_view(a, kind, rng, ref, T):
    """An array with the same points as `a` (order may differ) but another memory layout."""
    dt = a.dtype
    if kind == "c":
        v = np.ascontiguousarray(a)
    elif kind == "strided":
        if a.ndim == 2:
            big = garbage_like(rng, (2 * a.shape[0] + 1, 3), ref, T, dt)
            big[::2][: a.shape[0]] = a
            v = big[::2][: a.shape[0]]
        else:
            H, W, _ = a.shape
            big = garbage_like(rng, (H, 3 * W, 3), ref, T, dt)
            big[:, ::3] = a
            v = big[:, ::3]
    elif kind == "colstride":
        shape = a.shape[:-1] + (6,)
        big = np.empty(shape, dt)
        g = garbage_like(rng, a.shape, ref, T, dt)
        big[..., 1::2] = g
        big[..., ::2] = a
        v = big[..., ::2]
    elif kind == "fortran":
        v = np.asfortranarray(a)
    elif kind == "transposed_back":
        order = tuple(range(a.ndim))[::-1]
        v = np.ascontiguousarray(a.transpose(order)).transpose(order)
    elif kind == "reversed":
        v = a[::-1]
    else:
        raise AssertionError(kind)
    assert v.shape == a.shape and v.dtype == dt
    if kind not in ("c",):
        assert not v.flags.c_contiguous or v.shape[0] <= 1
    return v


EXTRINSICS = ["none", "random", "camera"]


def extrinsic_for(kind, rng):
    if kind == "none":
        return None
    if kind == "camera":
        return T_CAM.copy()
    return random_extrinsic(rng)


HEIGHTS = [(-INF, INF), (0.02, 0.5)]


@pytest.mark.parametrize("heights", HEIGHTS, ids=["nofilter", "height"])
@pytest.mark.parametrize("ext", EXTRINSICS)
@pytest.mark.parametrize("dtype", [np.float32, np.float64], ids=["f32", "f64"])
@pytest.mark.parametrize("spec_name", list(SPECS))
def test_random_clouds_match_reference(spec_name, dtype, ext, heights):
    rng = np.random.default_rng(seed_of(spec_name, np.dtype(dtype).name, ext, heights))
    spec, ref = get_spec(spec_name)
    zmin, zmax = heights
    n_finite = 0  # beams the reference fills, over the case: the comparison is not vacuous
    for layout in ("flat", "organized"):
        for view in VIEWS:
            T = extrinsic_for(ext, rng)
            if layout == "organized":
                H, W = int(rng.integers(1, 12)), int(rng.integers(1, 30))
                a = make_cloud(rng, H * W, ref, T, zmin, zmax, dtype).reshape(H, W, 3)
            else:
                a = make_cloud(rng, int(rng.integers(1, 400)), ref, T, zmin, zmax, dtype)
            v = make_view(a, view, rng, ref, T)
            before = np.array(v)
            expected = ref_homogenize(before, ref, T, zmin, zmax)
            kwargs = {}
            if T is not None:
                kwargs["extrinsic"] = T
            if zmin != -INF:
                kwargs["min_height"] = zmin
                kwargs["max_height"] = zmax
            out = hsr.homogenize(v, spec, **kwargs)
            assert_scan(out, expected, ref, atol=atol_for(v, T), msg=f"{spec_name} {layout} {view} ext={ext}")
            np.testing.assert_array_equal(np.array(v), before)  # input not modified
            n_finite += int(np.isfinite(expected).sum())
    assert n_finite > 0, "no random cloud of this case hit a beam: the comparison is vacuous"


def test_random_clouds_are_informative():
    # Guard against a vacuous comparison: the random clouds above hit many beams.
    rng = np.random.default_rng(0)
    spec, ref = get_spec("laser24")
    a = make_cloud(rng, 300, ref, None, -INF, INF, np.float64)
    e = ref_homogenize(a, ref)
    assert np.isfinite(e).sum() >= 20
    assert np.isnan(a).any()


# ======================================================================================
# closed-form cases
# ======================================================================================


def polar(r, phi, z=0.0):
    return [r * math.cos(phi), r * math.sin(phi), z]


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
@pytest.mark.parametrize("spec_name", list(SPECS))
def test_one_point_at_each_beam_centre(spec_name, dtype):
    spec, ref = get_spec(spec_name)
    centres = ref.amin + np.arange(ref.n) * ref.inc
    ranges = np.linspace(max(ref.rmin, 0.2) * 1.05, ref.rmax * 0.95, ref.n)
    pts = np.array([polar(r, a) for r, a in zip(ranges, centres)], dtype=dtype)
    out = hsr.homogenize(pts, spec)
    assert out.dtype == np.float32 and out.shape == (ref.n,)
    np.testing.assert_allclose(out, ranges.astype(np.float32), rtol=2e-6)
    # and reversed order, so that a bug that ignores the angle cannot pass
    out = hsr.homogenize(pts[::-1].copy(), spec)
    np.testing.assert_allclose(out, ranges.astype(np.float32), rtol=2e-6)


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
@pytest.mark.parametrize("y", [0.0, -0.0])
def test_point_at_plus_minus_pi_full_circle(dtype, y):
    spec = hsr.ScanSpec.laser(24)
    out = hsr.homogenize(np.array([[-1.0, y, 0.0]], dtype=dtype), spec)
    expected = np.full(24, np.inf, np.float32)
    expected[12] = 1.0  # beam 12 is centred at pi
    np.testing.assert_array_equal(out, expected)
    # from_fov(360) starts at -pi: the same direction is its beam 0
    spec = hsr.ScanSpec.from_fov(360)
    out = hsr.homogenize(np.array([[-2.0, y, 0.0]], dtype=dtype), spec)
    expected = np.full(24, np.inf, np.float32)
    expected[0] = 2.0
    np.testing.assert_array_equal(out, expected)


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_full_circle_every_direction_lands_somewhere(dtype):
    for spec_name in ("laser24", "pm_pi", "odd_full", "laser360"):
        spec, ref = get_spec(spec_name)
        phi = np.linspace(-math.pi, math.pi, 2001)
        # include the exact lower edge of beam 0, and directions just below it
        extra = np.array(
            [
                ref.start,
                ref.start - 1e-12,
                ref.start + TWO_PI - 1e-12,
                math.pi,
                -math.pi,
                np.nextafter(math.pi, 0),
                np.nextafter(-math.pi, 0),
            ]
        )
        phi = np.concatenate([phi, extra])
        for p in phi:
            pts = np.array([polar(1.0, p)], dtype=dtype)
            out = hsr.homogenize(pts, spec)
            assert np.isfinite(out).sum() == 1, (spec_name, p)
            r = np.hypot(*pts[0, :2].astype(np.float64))
            np.testing.assert_allclose(out[np.isfinite(out)], [r], rtol=2e-6)


def test_full_circle_clamps_the_sliver_after_the_last_beam():
    # 24 beams whose increment is a hair short of 2*pi/24: still a full circle (n*inc is
    # within 1e-9*inc of 2*pi), so a direction in the 6e-11 rad sliver between the last
    # beam's upper edge and the first beam's lower edge is clamped into the last beam.
    inc = TWO_PI / 24 * (1 - 1e-11)
    spec = hsr.ScanSpec(0.0, 23 * inc, inc)
    ref = Ref(0.0, 23 * inc, inc)
    assert ref.n == 24 and ref.full
    assert spec.n_beams == 24 and spec.full_circle
    phi = -inc / 2 - 3e-11
    assert ref.beam(np.array([phi]))[0] == 23
    out = hsr.homogenize(np.array([polar(1.25, phi)]), spec)
    e = np.full(24, np.inf, np.float32)
    e[23] = 1.25
    np.testing.assert_allclose(out, e, rtol=1e-7)


def _edge_delta(dtype):
    # 1e-7 rad is far outside double rounding; float32 arithmetic may move a direction by
    # ~1e-7 rad, so use a wider margin for float32 input.
    return 1e-7 if dtype == np.float64 else 2e-5


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_lower_and_upper_edges(dtype):
    spec = hsr.ScanSpec(-0.5, 0.5, 0.1)  # 11 beams, [-0.55, 0.55)
    d = _edge_delta(dtype)

    def run(phi):
        return hsr.homogenize(np.array([polar(1.5, phi)], dtype=dtype), spec)

    def one(k):
        e = np.full(11, np.inf, np.float32)
        e[k] = 1.5
        return e

    def check(got, want):  # float32 input: the range itself is rounded to float32
        np.testing.assert_allclose(got, want, rtol=2e-6)  # inf positions must match too

    none = np.full(11, np.inf, np.float32)
    check(run(-0.55 + d), one(0))  # just inside the first beam's lower edge: in
    check(run(-0.55 - d), none)  # just below it: out
    check(run(0.55 - d), one(10))  # ROS off-by-one: just below the last upper edge is the last beam
    check(run(0.55 + d), none)
    for j in range(1, 11):  # interior edges: [a_i - inc/2, a_i + inc/2)
        check(run(-0.55 + 0.1 * j + d), one(j))
        check(run(-0.55 + 0.1 * j - d), one(j - 1))


@pytest.mark.parametrize("amin", [-3.0, -2.2, -1.0, -0.5, 0.0, 0.7, 1.9, 2.6])
def test_first_beam_lower_edge_float64(amin):
    # float64 input, directions 1e-7 rad either side of the first beam's lower edge: far
    # outside double rounding, so the answer is exact: inside -> beam 0, outside -> nothing.
    spec = hsr.ScanSpec(amin, amin + 0.5, 0.1)
    start = amin - 0.05
    for d in (1e-7, 2e-7, 5e-7):
        inside = hsr.homogenize(np.array([polar(2.0, start + d)]), spec)
        e = np.full(6, np.inf, np.float32)
        e[0] = 2.0
        np.testing.assert_array_equal(inside, e, err_msg=f"start{start:+.2f} +{d}")
        outside = hsr.homogenize(np.array([polar(2.0, start - d)]), spec)
        assert np.isposinf(outside).all(), (start, -d)


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_last_beam_edge_many_points_never_out_of_bounds(dtype):
    # angle_max + inc/2 - tiny must be the last beam; far past it must be dropped, never
    # written past the end.
    for amin, amax, inc in [(-0.5, 0.5, 0.1), (-math.pi / 4, math.pi / 4, math.pi / 14), (0.0, 3.0, 0.3)]:
        spec = hsr.ScanSpec(amin, amax, inc)
        ref = Ref(amin, amax, inc)
        d = _edge_delta(dtype)
        top = ref.amin + (ref.n - 0.5) * ref.inc
        phis = np.concatenate([np.full(50, top - d), np.linspace(top + d, top + 1.0, 500)])
        rs = np.linspace(0.5, 3.0, len(phis))
        pts = np.stack([rs * np.cos(phis), rs * np.sin(phis), np.zeros_like(rs)], 1).astype(dtype)
        out = hsr.homogenize(pts, spec)
        e = np.full(ref.n, np.inf, np.float32)
        e[-1] = np.float32(np.hypot(pts[0, 0].astype(np.float64), pts[0, 1].astype(np.float64)))
        np.testing.assert_allclose(out, e, rtol=2e-6)
        assert np.isinf(out[:-1]).all()


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_span_not_a_multiple_of_increment(dtype):
    spec = hsr.ScanSpec(0.0, 0.95, 0.1)  # 10 beams, last centred at 0.9, upper edge 0.95
    assert spec.n_beams == 10
    d = _edge_delta(dtype)
    pts = np.array([polar(1.0, 0.95 - d), polar(2.0, 0.95 + d), polar(0.5, 0.999), polar(0.7, 1.0 + d)], dtype=dtype)
    out = hsr.homogenize(pts, spec)
    e = np.full(10, np.inf, np.float32)
    e[9] = 1.0
    np.testing.assert_allclose(out, e, rtol=2e-6)


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_wrap_around_spec(dtype):
    # Beams at 3.0, 3.2, ..., 4.0 rad straddle +-pi: [2.9, 4.1) in the spec's own terms.
    spec = hsr.ScanSpec(3.0, 4.0, 0.2)
    assert spec.n_beams == 6
    cases = [  # (angle as passed to atan2 space, range, expected beam or -1)
        (3.0, 1.0, 0),
        (3.14, 1.1, 1),  # just below +pi
        (-3.14, 1.2, 1),  # just above -pi: 3.143 in spec terms
        (3.2 - TWO_PI, 1.3, 1),
        (3.75 - TWO_PI, 1.4, 4),
        (4.0 - TWO_PI, 1.5, 5),
        (4.09 - TWO_PI, 1.6, 5),
        (4.11 - TWO_PI, 0.2, -1),  # past the last edge
        (2.89, 0.3, -1),  # before the first edge
        (0.0, 0.4, -1),
        (1.5, 0.5, -1),
    ]
    e = np.full(6, np.inf)
    pts = []
    for phi, r, k in cases:
        pts.append(polar(r, phi))
        if k >= 0:
            e[k] = min(e[k], r)
    out = hsr.homogenize(np.array(pts, dtype=dtype), spec)
    np.testing.assert_allclose(out, e.astype(np.float32), rtol=2e-6)
    assert np.isinf(out[[2, 3]]).all()


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_negative_angle_min_below_minus_pi(dtype):
    spec = hsr.ScanSpec(-4.0, -3.0, 0.25)  # [-4.125, -2.875): beams at -4, -3.75, ..., -3
    pts = np.array(
        [polar(1.0, -4.0 + TWO_PI), polar(1.1, -3.5), polar(1.2, -3.0), polar(1.3, -2.8), polar(1.4, 2.0)], dtype=dtype
    )
    out = hsr.homogenize(pts, spec)
    e = np.full(5, np.inf, np.float32)
    e[0], e[2], e[4] = 1.0, 1.1, 1.2
    np.testing.assert_allclose(out, e, rtol=2e-6)


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_minimum_is_kept(dtype):
    spec = hsr.ScanSpec(-0.5, 0.5, 0.1)
    pts = np.array([polar(r, 0.01) for r in [3.0, 1.0, 0.7, 2.0, 0.7001, 3.4]], dtype=dtype)
    out = hsr.homogenize(pts, spec)
    e = np.full(11, np.inf, np.float32)
    e[5] = 0.7
    np.testing.assert_allclose(out, e, rtol=2e-6)


def test_inclusive_range_and_height_limits():
    # float64, identity: the comparisons are exact. All limits are inclusive.
    spec = hsr.ScanSpec(-0.5, 0.5, 0.1, range_min=0.12, range_max=3.5)
    beam0 = -0.5  # beam centres at -0.5 + 0.1 i
    out = hsr.homogenize(np.array([[3.5, 0.0, 0.0]]), spec)
    assert out[5] == np.float32(3.5) and np.isinf(np.delete(out, 5)).all()
    out = hsr.homogenize(np.array([[np.nextafter(3.5, 4.0), 0.0, 0.0]]), spec)
    assert np.isinf(out).all()
    out = hsr.homogenize(np.array([[0.12, 0.0, 0.0]]), spec)
    assert out[5] == np.float32(0.12)
    out = hsr.homogenize(np.array([[np.nextafter(0.12, 0.0), 0.0, 0.0]]), spec)
    assert np.isinf(out).all()
    pts = np.array([polar(1.0, beam0, 0.5), polar(2.0, 0.0, 0.02), polar(1.5, 0.5, 0.51), polar(1.6, 0.3, 0.0199)])
    out = hsr.homogenize(pts, spec, min_height=0.02, max_height=0.5)
    e = np.full(11, np.inf, np.float32)
    e[0], e[5] = 1.0, 2.0
    np.testing.assert_allclose(out, e, rtol=1e-7)
    # min_height == max_height keeps exactly that height
    out = hsr.homogenize(pts, spec, min_height=0.5, max_height=0.5)
    e = np.full(11, np.inf, np.float32)
    e[0] = 1.0
    np.testing.assert_allclose(out, e, rtol=1e-7)


def test_range_min_zero_keeps_the_origin():
    spec = hsr.ScanSpec(-math.pi, math.pi, TWO_PI / 24, range_min=0.0)
    out = hsr.homogenize(np.array([[0.0, 0.0, 0.3]]), spec)
    e = np.full(24, np.inf, np.float32)
    e[12] = 0.0  # atan2(0, 0) = 0, the beam centred at 0
    np.testing.assert_array_equal(out, e)


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_known_extrinsics(dtype):
    spec = hsr.ScanSpec.laser(24)  # beam k centred at k*pi/12
    # yaw +90 degrees and a translation: sensor +x becomes robot +y
    T = rigid(rot(yaw=math.pi / 2), [0.5, 0.0, 0.0])
    pts = np.array([[1.0, 0.0, 0.0]], dtype=dtype)
    out = hsr.homogenize(pts, spec, extrinsic=T)
    e = np.full(24, np.inf, np.float32)
    e[int(round(math.degrees(math.atan2(1.0, 0.5)) / 15.0))] = math.hypot(0.5, 1.0)
    np.testing.assert_allclose(out, e, rtol=2e-6)
    # the camera extrinsic: optical (0, 0, 1) is 1.05 m straight ahead at z 0.2
    pts = np.array([[0.0, 0.0, 1.0], [0.3, 0.1, 2.0]], dtype=dtype)  # 2nd: -y, z 0.1
    out = hsr.homogenize(pts, spec, extrinsic=T_CAM, min_height=0.15, max_height=0.3)
    e = np.full(24, np.inf, np.float32)
    e[0] = 1.05
    np.testing.assert_allclose(out, e, rtol=2e-6)
    out = hsr.homogenize(pts, spec, extrinsic=T_CAM, min_height=0.05, max_height=0.3)
    # second point: robot (2.05, -0.3, 0.0)? optical y 0.1 -> robot z 0.1
    q = np.array([2.05, -0.3])
    k = int(math.floor((math.atan2(q[1], q[0]) % TWO_PI + math.pi / 24) / (math.pi / 12))) % 24
    e[k] = min(e[k], np.hypot(*q))
    np.testing.assert_allclose(out, e, rtol=2e-6)


# ======================================================================================
# empty, filtered, degenerate clouds
# ======================================================================================


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
@pytest.mark.parametrize("shape", [(0, 3), (0, 5, 3), (4, 0, 3)])
def test_empty_cloud_gives_all_inf(dtype, shape):
    spec = hsr.ScanSpec.from_fov(90)
    out = hsr.homogenize(np.zeros(shape, dtype=dtype), spec)
    assert out.dtype == np.float32 and out.shape == (8,)
    assert np.isposinf(out).all()


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_all_points_filtered_gives_all_inf(dtype):
    spec = hsr.ScanSpec.from_fov(90)
    rng = np.random.default_rng(1)
    phi = rng.uniform(-0.7, 0.9, 500)
    far = np.stack([5 * np.cos(phi), 5 * np.sin(phi), np.zeros(500)], 1).astype(dtype)
    near = (far / 100).astype(dtype)
    behind = np.stack([-np.abs(rng.uniform(0.5, 3, 500)), rng.uniform(-0.1, 0.1, 500), np.zeros(500)], 1).astype(dtype)
    ok = np.stack([np.cos(phi), np.sin(phi), np.zeros(500)], 1).astype(dtype)
    for pts, kw in [
        (far, {}),
        (near, {}),
        (behind, {}),
        (ok, dict(min_height=0.1)),
        (ok, dict(max_height=-0.1)),
        (np.concatenate([far, near, behind]), {}),
    ]:
        out = hsr.homogenize(pts, spec, **kw)
        assert out.dtype == np.float32 and out.shape == (8,)
        assert np.isposinf(out).all()
    out = hsr.homogenize(ok, spec)
    assert np.isfinite(out).sum() >= 6  # the control: the same directions in range do count


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_single_point(dtype):
    spec = hsr.ScanSpec.from_fov(90)
    ref = SPECS["fov90"][1]
    for k in range(ref.n):
        a = ref.amin + k * ref.inc + 0.3 * ref.inc
        out = hsr.homogenize(np.array([polar(2.0, a)], dtype=dtype), spec)
        e = np.full(ref.n, np.inf, np.float32)
        e[k] = 2.0
        np.testing.assert_allclose(out, e, rtol=2e-6)
        out = hsr.homogenize(np.array([[polar(2.0, a)]], dtype=dtype), spec)  # (1, 1, 3)
        np.testing.assert_allclose(out, e, rtol=2e-6)


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
@pytest.mark.parametrize("fill", [np.nan, np.inf, -np.inf])
def test_huge_non_finite_cloud(dtype, fill):
    spec = hsr.ScanSpec.laser(24)
    pts = np.full((1_000_000, 3), fill, dtype=dtype)
    out = hsr.homogenize(pts, spec)
    assert out.shape == (24,) and out.dtype == np.float32
    assert np.isposinf(out).all()
    out = hsr.homogenize(pts, spec, extrinsic=T_CAM, min_height=0.0, max_height=1.0)
    assert np.isposinf(out).all()
    # a single valid point among them still counts
    pts[123456] = [1.0, 0.0, 0.0]
    out = hsr.homogenize(pts.reshape(1000, 1000, 3), spec)
    e = np.full(24, np.inf, np.float32)
    e[0] = 1.0
    np.testing.assert_array_equal(out, e)


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_partially_non_finite_points_are_dropped(dtype):
    spec = hsr.ScanSpec.laser(24)
    # each point would be the closest in beam 0 if its finite coordinates were used
    pts = np.array(
        [[0.5, 0.0, np.nan], [0.6, np.inf, 0.0], [np.nan, 0.0, 0.0], [0.7, 0.0, -np.inf], [2.0, 0.0, 0.0]], dtype=dtype
    )
    out = hsr.homogenize(pts, spec)
    e = np.full(24, np.inf, np.float32)
    e[0] = 2.0
    np.testing.assert_array_equal(out, e)
    out = hsr.homogenize(pts, spec, min_height=-INF, max_height=INF)
    np.testing.assert_array_equal(out, e)


# ======================================================================================
# bad input
# ======================================================================================


@pytest.mark.parametrize(
    "points",
    [
        [[1.0, 0.0, 0.0]],
        ((1.0, 0.0, 0.0),),
        1.0,
        None,
        "points",
    ],
    ids=["list", "tuple", "float", "none", "str"],
)
def test_points_not_an_ndarray(points):
    with pytest.raises(TypeError, match="points"):
        hsr.homogenize(points, hsr.ScanSpec.laser(24))


@pytest.mark.parametrize(
    "dtype", [np.int32, np.int64, np.uint16, np.float16, np.complex64, np.complex128, object, bool]
)
def test_points_wrong_dtype(dtype):
    a = np.ones((4, 3)).astype(dtype)
    with pytest.raises(TypeError, match="points"):
        hsr.homogenize(a, hsr.ScanSpec.laser(24))


@pytest.mark.parametrize("shape", [(5, 2), (5,), (5, 4), (3, 5), (2, 3, 4), (2, 2, 2, 3), (), (3, 1), (1, 2, 3, 3)])
@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_points_wrong_shape(shape, dtype):
    a = np.ones(shape, dtype=dtype)
    with pytest.raises(ValueError, match="points"):
        hsr.homogenize(a, hsr.ScanSpec.laser(24))


def _bad_extrinsics_value():
    bad = []
    bad.append(("3x3", np.eye(3)))
    bad.append(("4x3", np.eye(4)[:, :3].copy()))
    bad.append(("3x4", np.eye(4)[:3].copy()))
    bad.append(("16", np.eye(4).ravel()))
    bad.append(("4x4x1", np.eye(4)[..., None]))
    m = np.eye(4)
    m[0, 3] = np.nan
    bad.append(("nan_t", m))
    m = np.eye(4)
    m[1, 1] = np.inf
    bad.append(("inf_R", m))
    m = np.eye(4)
    m[3] = [0, 0, 0, 2]
    bad.append(("last_row_2", m))
    m = np.eye(4)
    m[3] = [0.1, 0, 0, 1]
    bad.append(("last_row_shear", m))
    m = np.eye(4) * 2
    m[3, 3] = 1
    bad.append(("scale", m))
    m = np.diag([1.0, 1.0, -1.0, 1.0])
    bad.append(("reflection", m))
    m = np.diag([-1.0, -1.0, -1.0, 1.0])
    bad.append(("point_reflection", m))
    m = np.eye(4)
    m[0, 1] = 0.3
    bad.append(("shear", m))
    m = rigid(rot(0.3, 0.1, 0.2), [1, 2, 3])
    m[:3, :3] *= 1 + 1e-3
    bad.append(("near_rot", m))
    m = np.zeros((4, 4))
    m[3, 3] = 1
    bad.append(("zero_R", m))
    m = np.eye(4)
    m[2, 3] = -1e300  # finite, but inf in the float32 kernels (issue 16)
    bad.append(("huge_t", m))
    return bad


@pytest.mark.parametrize("name, T", _bad_extrinsics_value(), ids=[b[0] for b in _bad_extrinsics_value()])
def test_bad_extrinsic_value_error(name, T):
    pts = np.ones((3, 3))
    spec = hsr.ScanSpec.laser(24)
    with pytest.raises(ValueError, match="extrinsic"):
        hsr.homogenize(pts, spec, extrinsic=T)
    with pytest.raises(ValueError, match="extrinsic"):
        hsr.Homogenizer(spec, extrinsic=T)


@pytest.mark.parametrize("T", [np.full((4, 4), "a"), "identity", object()], ids=["str_array", "str", "object"])
def test_bad_extrinsic_type_error(T):
    with pytest.raises(TypeError, match="extrinsic"):
        hsr.homogenize(np.ones((3, 3)), hsr.ScanSpec.laser(24), extrinsic=T)


def test_nearly_rigid_extrinsic_accepted():
    # rotation orthonormal to ~1e-9: within the ~1e-6 tolerance
    R = rot(0.7, 0.05, -0.03) * (1 + 1e-9)
    T = rigid(R, [0.1, 0.2, 0.3])
    spec = hsr.ScanSpec.laser(24)
    out = hsr.homogenize(np.array([[1.0, 0.0, 0.0]]), spec, extrinsic=T)
    assert np.isfinite(out).sum() == 1
    hsr.Homogenizer(spec, extrinsic=T)


_HEIGHT_ORDER = r"^min_height must be <= max_height"
_HEIGHT_NAN = r"^min_height and max_height must not be NaN"


@pytest.mark.parametrize(
    "lo, hi, match",
    [
        (0.5, 0.1, _HEIGHT_ORDER),
        (NAN, 1.0, _HEIGHT_NAN),
        (0.0, NAN, _HEIGHT_NAN),
        (NAN, NAN, _HEIGHT_NAN),
        (INF, -INF, _HEIGHT_ORDER),
    ],
)
def test_bad_heights(lo, hi, match):
    spec = hsr.ScanSpec.laser(24)
    with pytest.raises(ValueError, match=match):
        hsr.homogenize(np.ones((3, 3)), spec, min_height=lo, max_height=hi)
    with pytest.raises(ValueError, match=match):
        hsr.Homogenizer(spec, min_height=lo, max_height=hi)


def test_bad_spec_type():
    with pytest.raises(TypeError, match=r"^spec must be a hsr\.ScanSpec, got tuple"):
        hsr.homogenize(np.ones((3, 3)), (0.0, 1.0, 0.1))
    with pytest.raises(TypeError, match=r"^spec must be a hsr\.ScanSpec, got str"):
        hsr.Homogenizer("spec")


# ======================================================================================
# hypothesis properties
# ======================================================================================

PROP_SPECS = list(SPECS)
PROP_EXT = [None, T_CAM, rigid(rot(2.0, 0.1, -0.15), [0.3, -0.2, 0.1])]
PROP_HEIGHTS = [(-INF, INF), (0.0, 0.5), (-1e30, 1e30), (0.3, 0.3), (-1.0, 0.0)]


@st.composite
def wild_points(draw):
    dt = draw(st.sampled_from([np.float32, np.float64]))
    width = 32 if dt == np.float32 else 64
    wild = st.floats(allow_nan=True, allow_infinity=True, allow_subnormal=True, width=width)
    tame = st.floats(-5.0, 5.0, width=width)
    tiny = st.floats(-(2.0**-100), 2.0**-100, width=width)
    elems = st.one_of(wild, tame, tame, tiny, st.sampled_from([0.0, -0.0, 1.0, -1.0]))
    if draw(st.booleans()):
        shape = (draw(st.integers(0, 60)), 3)
    else:
        shape = (draw(st.integers(0, 6)), draw(st.integers(0, 8)), 3)
    return draw(arrays(dt, shape, elements=elems))


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    pts=wild_points(),
    spec_i=st.sampled_from(PROP_SPECS),
    ext_i=st.integers(0, len(PROP_EXT) - 1),
    h_i=st.integers(0, len(PROP_HEIGHTS) - 1),
)
def test_property_arbitrary_floats_never_raise(pts, spec_i, ext_i, h_i):
    spec, ref = get_spec(spec_i)
    T = PROP_EXT[ext_i]
    zmin, zmax = PROP_HEIGHTS[h_i]
    out = hsr.homogenize(pts, spec, extrinsic=T, min_height=zmin, max_height=zmax)
    assert_valid_values(out, ref)
    # every finite beam value is the range of some input point (nothing invented)
    if np.isfinite(out).any():
        q = to_robot(pts, T)
        with np.errstate(invalid="ignore"):
            r = np.hypot(q[:, 0], q[:, 1])
        for v in out[np.isfinite(out)]:
            assert np.any(np.abs(r - v) <= 1e-5 * v + 1e-6), v
    # the same points put in generic position must agree with the reference exactly
    s = sanitize(pts, ref, T, zmin, zmax)
    out = hsr.homogenize(s, spec, extrinsic=T, min_height=zmin, max_height=zmax)
    expected = ref_homogenize(s, ref, T, zmin, zmax)
    assert_scan(out, expected, ref, atol=atol_for(s, T))
    # and through a Homogenizer
    h = hsr.Homogenizer(spec, extrinsic=T, min_height=zmin, max_height=zmax)
    np.testing.assert_array_equal(h(s), out)


@settings(max_examples=200, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    n=st.integers(0, 300),
    spec_i=st.sampled_from(PROP_SPECS),
    dt=st.sampled_from([np.float32, np.float64]),
    use_ext=st.booleans(),
    use_h=st.booleans(),
)
def test_property_random_generic_clouds(seed, n, spec_i, dt, use_ext, use_h):
    rng = np.random.default_rng(seed)
    spec, ref = get_spec(spec_i)
    T = random_extrinsic(rng) if use_ext else None
    zmin, zmax = (float(rng.uniform(-0.5, 0.2)), float(rng.uniform(0.3, 1.0))) if use_h else (-INF, INF)
    a = make_cloud(rng, n, ref, T, zmin, zmax, dt)
    out = hsr.homogenize(a, spec, extrinsic=T, min_height=zmin, max_height=zmax)
    assert_scan(out, ref_homogenize(a, ref, T, zmin, zmax), ref, atol=atol_for(a, T))


# ======================================================================================
# Homogenizer
# ======================================================================================


def test_homogenizer_attributes():
    spec = hsr.ScanSpec.from_fov(120)
    T = T_CAM.copy()
    h = hsr.Homogenizer(spec, extrinsic=T, min_height=0.02, max_height=0.5, n_threads=2)
    assert h.spec == spec
    assert isinstance(h.extrinsic, np.ndarray)
    assert h.extrinsic.shape == (4, 4) and h.extrinsic.dtype == np.float64
    np.testing.assert_array_equal(h.extrinsic, T_CAM)
    assert h.min_height == 0.02 and h.max_height == 0.5
    assert h.n_threads == 2
    h = hsr.Homogenizer(spec)
    np.testing.assert_array_equal(h.extrinsic, np.eye(4))
    assert h.min_height == -INF and h.max_height == INF
    assert h.n_threads == 1


def test_homogenizer_extrinsic_is_a_copy():
    spec = hsr.ScanSpec.laser(24)
    T = rigid(rot(yaw=math.pi / 2), [0.0, 0.0, 0.0])
    h = hsr.Homogenizer(spec, extrinsic=T)
    pts = np.array([[1.0, 0.0, 0.0]])
    e = np.full(24, np.inf, np.float32)
    e[6] = 1.0  # +y is beam 6 of laser(24)
    np.testing.assert_allclose(h(pts), e, rtol=1e-6)
    T[:3, :3] = np.eye(3)  # mutate the caller's array
    np.testing.assert_allclose(h(pts), e, rtol=1e-6)
    got = h.extrinsic
    try:
        got[:3, :3] = np.eye(3)
    except ValueError:
        pass  # a read-only view is fine too
    np.testing.assert_allclose(h(pts), e, rtol=1e-6)
    np.testing.assert_allclose(h.extrinsic[:3, :3], rot(yaw=math.pi / 2), atol=1e-15)


@pytest.mark.parametrize("spec_name", ["fov90", "laser24", "wrap", "fine"])
@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_homogenizer_matches_homogenize_and_reference(spec_name, dtype):
    rng = np.random.default_rng(7)
    spec, ref = get_spec(spec_name)
    for ext, (zmin, zmax) in [(None, (-INF, INF)), ("camera", (0.02, 0.5)), ("random", (-0.2, 0.6))]:
        T = extrinsic_for(ext, rng)
        h = hsr.Homogenizer(spec, extrinsic=T, min_height=zmin, max_height=zmax)
        for _ in range(3):  # reusable: no state leaks between calls
            a = make_cloud(rng, int(rng.integers(0, 2000)), ref, T, zmin, zmax, dtype)
            out = h(a)
            assert_scan(out, ref_homogenize(a, ref, T, zmin, zmax), ref, atol=atol_for(a, T))
            np.testing.assert_array_equal(out, hsr.homogenize(a, spec, extrinsic=T, min_height=zmin, max_height=zmax))
            np.testing.assert_array_equal(h(a.reshape(1, -1, 3)), out)


def test_homogenizer_validates_points_like_homogenize():
    h = hsr.Homogenizer(hsr.ScanSpec.laser(24))
    with pytest.raises(TypeError, match="points"):
        h([[1.0, 0.0, 0.0]])
    with pytest.raises(TypeError, match="points"):
        h(np.ones((3, 3), dtype=np.int64))
    with pytest.raises(ValueError, match="points"):
        h(np.ones((3, 2)))


@pytest.mark.parametrize("n", [-1, -8])
def test_homogenizer_negative_threads(n):
    with pytest.raises(ValueError, match=rf"^n_threads must be >= 0, got {n}$"):
        hsr.Homogenizer(hsr.ScanSpec.laser(24), n_threads=n)


@pytest.fixture(scope="module")
def big_cloud():
    rng = np.random.default_rng(2024)
    spec, ref = get_spec("fov90")
    T = T_CAM
    a = make_cloud(rng, 300_000, ref, T, 0.02, 0.5, np.float32, nonfinite=0.05)
    return spec, ref, T, a


def test_threads_bit_identical(big_cloud):
    spec, ref, T, a = big_cloud
    outs = {}
    for n in (1, 2, 0, 3):
        h = hsr.Homogenizer(spec, extrinsic=T, min_height=0.02, max_height=0.5, n_threads=n)
        outs[n] = (h(a), h(a.reshape(600, 500, 3)), h(a.astype(np.float64)))
    for n in (2, 0, 3):
        for x, y in zip(outs[1], outs[n]):
            assert np.array_equal(x, y), n
    assert_scan(outs[1][0], ref_homogenize(a, ref, T, 0.02, 0.5), ref, atol=atol_for(a, T))
    assert np.isfinite(outs[1][0]).all()


def test_concurrent_calls_from_python_threads(big_cloud):
    spec, ref, T, a = big_cloud
    h = hsr.Homogenizer(spec, extrinsic=T, min_height=0.02, max_height=0.5, n_threads=1)
    chunks = [np.ascontiguousarray(a[i::8]) for i in range(8)]
    serial = [h(c) for c in chunks]
    with ThreadPoolExecutor(4) as ex:
        par = list(ex.map(h, chunks))
    for s, p in zip(serial, par):
        assert np.array_equal(s, p)


# ======================================================================================
# depth images
# ======================================================================================


def ref_backproject(depth, fx, fy, cx, cy, scale=1.0):
    d = np.asarray(depth).astype(np.float64) * scale
    H, W = d.shape
    v, u = np.mgrid[0:H, 0:W].astype(np.float64)
    with np.errstate(invalid="ignore"):
        valid = np.isfinite(d) & (d > 0)
    x = (u - cx) / fx * d
    y = (v - cy) / fy * d
    pts = np.stack([x, y, d], axis=-1)
    pts[~valid] = np.nan
    return pts


def scene_depth(rng, H, W, fx, fy, cx, cy, invalid=0.05):
    """A depth image of a room seen by the forward camera: a back wall, a floor and a couple
    of boxes, plus noise and invalid pixels (0, NaN, inf, negative)."""
    v, u = np.mgrid[0:H, 0:W].astype(np.float64)
    dx, dy = (u - cx) / fx, (v - cy) / fy  # ray direction (dx, dy, 1)
    wall = rng.uniform(1.5, 4.0)
    d = np.full((H, W), wall)
    with np.errstate(divide="ignore"):
        floor = np.where(dy > 1e-6, 0.2 / dy, np.inf)  # camera 0.2 m above the floor
    d = np.minimum(d, floor)
    for _ in range(3):
        z = rng.uniform(0.3, 3.0)
        x0, x1 = np.sort(rng.uniform(-1.5, 1.5, 2))
        top = rng.uniform(-0.4, 0.1)  # optical y of the box top (y down)
        hit = (dx * z >= x0) & (dx * z <= x1) & (dy * z >= top)
        d = np.where(hit, np.minimum(d, z), d)
    d = d * (1 + rng.normal(0, 0.01, d.shape))
    m = rng.random(d.shape) < invalid
    d[m] = rng.choice(np.array([0.0, np.nan, np.inf, -1.0]), m.sum())
    return d


def intrinsics(H, W, hfov_deg=90.0):
    fx = (W / 2) / math.tan(math.radians(hfov_deg) / 2)
    return fx, fx, (W - 1) / 2, (H - 1) / 2


def depth_mm_u16(d):
    """A metric depth image as a 16UC1 one in millimetres (0: no return), as a driver writes it."""
    with np.errstate(invalid="ignore"):
        mm = np.where(np.isfinite(d) & (d > 0), np.round(d * 1000), 0)
    return np.clip(mm, 0, 65535).astype(np.uint16)


def sanitize_depth(depth, ref, T, zmin, zmax, fx, fy, cx, cy, scale=1.0):
    """Invalidate (0) the pixels whose point is not in generic position."""
    pts = ref_backproject(depth, fx, fy, cx, cy, scale).reshape(-1, 3)
    m = generic_mask(pts, ref, T, zmin, zmax).reshape(depth.shape)
    d = np.array(depth, copy=True)
    d[~m] = 0
    return d


@pytest.mark.parametrize("kind", ["f32", "f64", "u16mm", "f64_strided"])
@pytest.mark.parametrize("heights", HEIGHTS, ids=["nofilter", "height"])
@pytest.mark.parametrize("spec_name", ["fov90", "fov180_r", "laser24", "fine"])
def test_from_depth_no_footprint_matches_backprojection(spec_name, heights, kind):
    rng = np.random.default_rng(seed_of(spec_name, heights, kind))
    spec, ref = get_spec(spec_name)
    zmin, zmax = heights
    H, W = 24, 32
    fx, fy, cx, cy = intrinsics(H, W)
    fy *= 1.1
    cx += 0.3
    T = T_CAM
    h = hsr.Homogenizer(spec, extrinsic=T, min_height=zmin, max_height=zmax)
    for _ in range(3):
        d = scene_depth(rng, H, W, fx, fy, cx, cy)
        scale = 1.0
        if kind == "u16mm":
            d, scale = depth_mm_u16(d), 0.001
        elif kind == "f32":
            d = d.astype(np.float32)
        d = sanitize_depth(d, ref, T, zmin, zmax, fx, fy, cx, cy, scale)
        if kind == "f64_strided":
            big = np.full((H, 2 * W), 0.2)
            big[:, ::2] = d
            d = big[:, ::2]
        pts = ref_backproject(d, fx, fy, cx, cy, scale)
        expected = ref_homogenize(pts, ref, T, zmin, zmax)
        out = h.from_depth(d, fx, fy, cx, cy, depth_scale=scale, footprint=False)
        assert_scan(out, expected, ref, atol=1e-6 * 5, msg=kind)
        lib = hsr.homogenize(pts, spec, extrinsic=T, min_height=zmin, max_height=zmax)
        assert_scan(out, lib, ref, atol=1e-6 * 5, msg=kind)
        assert np.isfinite(expected).any()


def test_from_depth_uint16_equals_float_metres():
    spec, ref = get_spec("fov90")
    H, W = 20, 40
    fx, fy, cx, cy = intrinsics(H, W)
    rng = np.random.default_rng(3)
    mm = rng.integers(0, 4000, (H, W)).astype(np.uint16)
    mm[rng.random((H, W)) < 0.1] = 0
    metres = mm.astype(np.float64) / 1000
    metres = sanitize_depth(metres, ref, T_CAM, -INF, INF, fx, fy, cx, cy)
    mm = np.where(metres > 0, mm, 0).astype(np.uint16)
    h = hsr.Homogenizer(spec, extrinsic=T_CAM)
    a = h.from_depth(mm, fx, fy, cx, cy, depth_scale=0.001, footprint=False)
    b = h.from_depth(metres, fx, fy, cx, cy, footprint=False)
    expected = ref_homogenize(ref_backproject(metres, fx, fy, cx, cy), ref, T_CAM)
    assert_scan(a, expected, ref, atol=1e-6)
    assert_scan(b, expected, ref, atol=1e-6)


@pytest.mark.parametrize("edge", ["min_height", "max_height", "range_min", "range_max"])
def test_from_depth_uint16_band_and_range_edges_exact(edge):
    # An unrolled camera's fast pass tests the height band with a per-row depth window; a
    # uint16 pixel must pass exactly when its float32 point does (the documented float
    # arithmetic: d = q * scale, X = d * (colx + rowx) + tx, ...). One-pixel images at beam 4's
    # centre, q sweeping across min_height (looking down), max_height (looking up),
    # range_min and range_max (level).
    spec = hsr.ScanSpec.from_fov(90, range_min=0.3, range_max=3.5)
    zlo, zhi, scale = 0.05, 0.4, 1e-4
    h = hsr.Homogenizer(spec, extrinsic=rigid(R_CAM, [0.0, 0.0, 0.2]), min_height=zlo, max_height=zhi)
    tan_c = math.tan(spec.angle_min + 4 * spec.angle_increment)
    # the depth (metres) where the edge is crossed, in float64
    tan_v, edge_d = {
        "min_height": (-0.3, (0.2 - zlo) / 0.3),
        "max_height": (0.3, (zhi - 0.2) / 0.3),
        "range_min": (0.0, 0.3 / math.hypot(1, tan_c)),
        "range_max": (0.0, 3.5 / math.hypot(1, tan_c)),
    }[edge]
    q0 = round(edge_d / scale)
    f = 1000.0
    K = (f, f, f * tan_c, f * tan_v)
    f32 = np.float32
    kept = dropped = 0
    for q in range(q0 - 100, q0 + 101):
        out = h.from_depth(np.array([[q]], np.uint16), *K, depth_scale=scale, footprint=False)
        d = f32(q) * f32(scale)
        X, Y = d * (f32(1) + f32(0)), d * (f32(K[2] / f) + f32(0))
        Z = d * (f32(0) + f32(K[3] / f)) + f32(0.2)
        r = np.sqrt(X * X + Y * Y)
        inside = (f32(zlo) <= Z <= f32(zhi)) and (f32(0.3) <= r <= f32(3.5))
        assert out[4] == r if inside else np.isposinf(out[4]), q
        assert np.isposinf(np.delete(out, 4)).all()
        kept, dropped = kept + inside, dropped + (not inside)
    assert kept > 0 and dropped > 0  # the sweep straddles its edge


@pytest.mark.parametrize("bad", [0.0, -1.0, -0.5, np.nan, np.inf, -np.inf])
def test_from_depth_invalid_depth_is_no_point(bad):
    # a full-circle laser sees behind the camera too: a negative depth must not show up there
    spec = hsr.ScanSpec.laser(24, range_max=10.0)
    h = hsr.Homogenizer(spec, extrinsic=T_CAM)
    d = np.full((3, 4), bad)
    out = h.from_depth(d, 2.0, 2.0, 1.5, 1.0, footprint=False)
    assert np.isposinf(out).all()
    out = h.from_depth(d, 2.0, 2.0, 1.5, 1.0, footprint=True)
    assert np.isposinf(out).all()
    d32 = d.astype(np.float32)
    assert np.isposinf(h.from_depth(d32, 2.0, 2.0, 1.5, 1.0)).all()


def test_from_depth_empty_and_zero_images():
    spec = hsr.ScanSpec.from_fov(90)
    h = hsr.Homogenizer(spec, extrinsic=T_CAM)
    for d in (np.zeros((0, 0)), np.zeros((0, 5)), np.zeros((480, 640), np.uint16)):
        for fp in (True, False):
            out = h.from_depth(d, 100.0, 100.0, 2.0, 2.0, footprint=fp)
            assert out.shape == (8,) and out.dtype == np.float32
            assert np.isposinf(out).all()


def _wall(H=3, W=6):
    # W columns spanning 90 degrees (footprints from -45 to +45 degrees at the camera),
    # a flat wall 1 m in front of the camera.
    fx = fy = W / 2.0
    cx, cy = (W - 1) / 2.0, (H - 1) / 2.0
    return np.ones((H, W)), fx, fy, cx, cy


def test_footprint_fills_low_resolution_wall():
    spec, ref = get_spec("fov90")
    d, fx, fy, cx, cy = _wall()
    h = hsr.Homogenizer(spec, extrinsic=T_CAM)
    nofp = h.from_depth(d, fx, fy, cx, cy, footprint=False)
    fp = h.from_depth(d, fx, fy, cx, cy, footprint=True)
    fp_default = h.from_depth(d, fx, fy, cx, cy)
    np.testing.assert_array_equal(fp_default, fp)

    expected = ref_homogenize(ref_backproject(d, fx, fy, cx, cy), ref, T_CAM)
    assert_scan(nofp, expected, ref)
    # Robot-frame extent of the camera's footprints: the wall is at x = 1.05, y in [-1, 1].
    half = math.atan2(1.0, 1.05)
    lo = ref.amin + (np.arange(ref.n) - 0.5) * ref.inc
    hi = lo + ref.inc
    in_fov = (hi > -half + 1e-3) & (lo < half - 1e-3)
    outside = (lo > half + 1e-3) | (hi < -half - 1e-3)
    assert in_fov.sum() == 7 and outside.sum() == 1
    assert np.isinf(nofp[in_fov]).any(), "test premise: centres alone leave a bin empty"
    assert np.isfinite(fp[in_fov]).all(), fp
    assert np.isposinf(fp[outside]).all(), fp
    # the footprint never invents a closer or farther return than the wall allows
    fin = fp[np.isfinite(fp)]
    assert (fin >= np.float32(1.05) * (1 - 1e-6)).all()
    assert (fin <= np.float32(math.hypot(1.05, 1.0)) * (1 + 1e-6)).all()
    fin_nofp = np.isfinite(nofp)
    assert (fp[fin_nofp] <= nofp[fin_nofp] * (1 + 1e-6)).all()


def test_footprint_float32_and_uint16_wall():
    spec, ref = get_spec("fov90")
    d, fx, fy, cx, cy = _wall()
    h = hsr.Homogenizer(spec, extrinsic=T_CAM)
    a = h.from_depth(d.astype(np.float32), fx, fy, cx, cy)
    b = h.from_depth((d * 1000).astype(np.uint16), fx, fy, cx, cy, depth_scale=0.001)
    c = h.from_depth(d, fx, fy, cx, cy)
    for x in (a, b):
        np.testing.assert_array_equal(np.isinf(x), np.isinf(c))
        np.testing.assert_allclose(x[np.isfinite(c)], c[np.isfinite(c)], rtol=1e-5)


def footprint_samples(depth, fx, fy, cx, cy, scale, T, offsets):
    """Robot-frame points along each valid pixel's horizontal footprint u + offsets."""
    d = np.asarray(depth).astype(np.float64) * scale
    H, W = d.shape
    v, u = np.mgrid[0:H, 0:W].astype(np.float64)
    with np.errstate(invalid="ignore"):
        valid = np.isfinite(d) & (d > 0)
    dv, uv, vv = d[valid], u[valid], v[valid]
    out = []
    for o in offsets:
        p = np.stack([(uv + o - cx) / fx * dv, (vv - cy) / fy * dv, dv], axis=-1)
        out.append(to_robot(p, T))
    return np.stack(out, axis=1)  # (n_valid, n_offsets, 3)


@pytest.mark.parametrize("spec_name", ["fov90", "fov180_r", "fine"])
@pytest.mark.parametrize("res", [(12, 8), (30, 40), (6, 200)])
def test_footprint_properties(spec_name, res):
    rng = np.random.default_rng(seed_of(spec_name, res))
    spec, ref = get_spec(spec_name)
    H, W = res
    fx, fy, cx, cy = intrinsics(H, W, hfov_deg=float(rng.uniform(60, 120)))
    zmin, zmax = 0.02, 0.5
    h = hsr.Homogenizer(spec, extrinsic=T_CAM, min_height=zmin, max_height=zmax)
    offsets = np.linspace(-0.5, 0.5, 41)
    for _ in range(3):
        d = scene_depth(rng, H, W, fx, fy, cx, cy)
        d = sanitize_depth(d, ref, T_CAM, zmin, zmax, fx, fy, cx, cy)
        nofp = h.from_depth(d, fx, fy, cx, cy, footprint=False)
        fp = h.from_depth(d, fx, fy, cx, cy, footprint=True)
        assert_valid_values(fp, ref)
        fin = np.isfinite(nofp)
        assert np.isfinite(fp[fin]).all()
        assert (fp[fin] <= nofp[fin] * (1 + 2e-6)).all()
        # Pixels whose whole footprint is comfortably inside every filter: each bin that
        # their footprint clearly enters must be finite.
        S = footprint_samples(d, fx, fy, cx, cy, 1.0, T_CAM, offsets)
        if len(S) == 0:
            continue
        r = np.hypot(S[..., 0], S[..., 1])
        z = S[..., 2]
        comfy = ((r > ref.rmin * 1.01) & (r < ref.rmax * 0.99) & (z > zmin + 1e-3) & (z < zmax - 1e-3)).all(axis=1)
        inner = S[comfy][:, 1:-1]  # drop the extreme end samples
        if len(inner):
            phi = np.arctan2(inner[..., 1], inner[..., 0]).ravel()
            phi = phi[ref.edge_distance(phi) > 1e-4]
            k = ref.beam(phi)
            must = np.unique(k[k >= 0])
            assert np.isfinite(fp[must]).all(), (must, fp)
        # no value closer than any footprint point of any valid pixel
        all_r = r[(z >= zmin) & (z <= zmax)]
        if np.isfinite(fp).any() and all_r.size:
            assert np.nanmin(fp[np.isfinite(fp)]) >= all_r.min() * (1 - 1e-3)


def test_footprint_threads_identical():
    spec, ref = get_spec("fov90")
    rng = np.random.default_rng(11)
    H, W = 480, 640
    fx, fy, cx, cy = intrinsics(H, W)
    d = scene_depth(rng, H, W, fx, fy, cx, cy).astype(np.float32)
    res = []
    for n in (1, 2, 0):
        h = hsr.Homogenizer(spec, extrinsic=T_CAM, min_height=0.02, max_height=0.5, n_threads=n)
        res.append((h.from_depth(d, fx, fy, cx, cy), h.from_depth(d, fx, fy, cx, cy, footprint=False)))
    for r in res[1:]:
        assert np.array_equal(r[0], res[0][0]) and np.array_equal(r[1], res[0][1])


def ref_footprint(depth, fx, fy, cx, cy, ref, T, zmin, zmax, aperture=None, margin=1e-7, min_depth=None):
    """The footprint rule (docs/method.md) in float64 numpy, from angles on the circle: a valid
    pixel whose centre passes the height and range filters puts its range in the centre's beam
    (if the centre is in that beam's aperture); per side, its edge u +- 1/2 at the same depth,
    at range re = max(hypot, range_min) <= range_max, reaches every other beam whose aperture
    arc meets the arc from the centre's azimuth to the edge's (the shorter way round), which
    takes re. Two arcs meet when their midpoints are at most the sum of their half-lengths
    apart. With ``min_depth``, a too-close pixel (depth in (0, min_depth), or -inf placed at
    min_depth on its ray) whose centre passes the height filter (the range band does not apply)
    marks the centre's beam and every beam its edges reach the same way; a marked beam with no
    valid return reads -inf. Returns (scan, generic): generic is False for the pixels within
    ``margin`` (rad, relative for ranges) of a decision boundary, which the caller invalidates."""
    d = np.asarray(depth, np.float64)
    H, W = d.shape
    v, u = np.mgrid[0:H, 0:W].astype(np.float64)
    with np.errstate(invalid="ignore"):
        if min_depth is None:
            close = np.zeros(d.shape, bool)
        else:
            close = ((d > 0) & (d < min_depth)) | (d == -np.inf)
            d = np.where(d == -np.inf, min_depth, d)
        valid = (np.isfinite(d) & (d > 0) & ~close).ravel()
    close = close.ravel()
    dd, uu, vv = d.ravel(), u.ravel(), v.ravel()

    def robot(du):
        with np.errstate(invalid="ignore"):  # inf * 0 at invalid pixels: dropped by `valid`
            return to_robot(np.stack([(uu + du - cx) / fx * dd, (vv - cy) / fy * dd, dd], -1), T)

    q = robot(0.0)
    rc = np.hypot(q[:, 0], q[:, 1])
    band = (q[:, 2] >= zmin) & (q[:, 2] <= zmax)
    keep = valid & band & (rc >= ref.rmin) & (rc <= ref.rmax)
    mark = close & band
    phi = np.arctan2(q[:, 1], q[:, 0])
    centres = ref.amin + ref.inc * np.arange(ref.n)
    half_beam = ref.inc / 2 if aperture is None else min(aperture, ref.inc / 2)
    to_centre = np.abs(np.remainder(phi[:, None] - centres[None, :] + math.pi, TWO_PI) - math.pi)
    bc = np.where((to_centre <= half_beam).any(axis=1), to_centre.argmin(axis=1), -1)
    generic = ~(valid | close) | (
        (np.abs(to_centre - half_beam) > margin).all(axis=1)
        & (np.abs(q[:, 2] - zmin) > margin)
        & (np.abs(q[:, 2] - zmax) > margin)
        & (close | ((np.abs(rc - ref.rmin) > margin * ref.rmin) & (np.abs(rc - ref.rmax) > margin * ref.rmax)))
    )
    out = np.full(ref.n, np.inf)
    hit = keep & (bc >= 0)
    np.minimum.at(out, bc[hit], rc[hit])
    marked = np.zeros(ref.n, bool)
    marked[bc[mark & (bc >= 0)]] = True
    for du in (-0.5, 0.5):
        pe = robot(du)
        re = np.maximum(np.hypot(pe[:, 0], pe[:, 1]), ref.rmin)
        dphi = np.remainder(np.arctan2(pe[:, 1], pe[:, 0]) - phi + math.pi, TWO_PI) - math.pi
        mid = phi + dphi / 2
        gap = np.abs(np.remainder(mid[:, None] - centres[None, :] + math.pi, TWO_PI) - math.pi)
        reach = np.abs(dphi)[:, None] / 2 + half_beam
        meets = (gap <= reach) & (np.arange(ref.n)[None, :] != bc[:, None])
        side_ok = keep & (re <= ref.rmax)
        out = np.minimum(out, np.where(meets & side_ok[:, None], re[:, None], np.inf).min(axis=0))
        marked |= (meets & mark[:, None]).any(axis=0)
        generic &= ~(keep | mark) | (
            (np.abs(gap - reach) > margin).all(axis=1) & (~keep | (np.abs(re - ref.rmax) > margin * ref.rmax))
        )
    out[marked & np.isposinf(out)] = -np.inf
    return out.astype(np.float32), generic.reshape(H, W)


@pytest.mark.parametrize("aperture", [None, 0.3], ids=["bin", "aperture"])
@pytest.mark.parametrize("spec_name", ["fov90", "laser24", "fine", "wrap"])
@pytest.mark.parametrize("res", [(3, 5), (8, 24)])
def test_footprint_matches_numpy_reference(spec_name, res, aperture):
    """footprint=True against the rule in numpy on random frames: coarse images (each pixel
    spans several beams of the finer specs), random camera poses (footprints across the first
    edge, a full circle's +-pi and a partial circle's gap), float64 depth (double compute)."""
    rng = np.random.default_rng(seed_of("fp_ref", spec_name, res, aperture))
    spec, ref = get_spec(spec_name)
    ap = None if aperture is None else aperture * ref.inc
    H, W = res
    informative = 0
    for _ in range(4):
        fx, fy, cx, cy = intrinsics(H, W, hfov_deg=float(rng.uniform(60, 150)))
        # facing the spec's middle, give or take 70 degrees, tilted and rolled a little
        yaw = (ref.amin + ref.amax) / 2 + rng.uniform(-1.2, 1.2)
        T = rigid(rot(yaw, rng.uniform(-0.2, 0.2), rng.uniform(-0.2, 0.2)) @ R_CAM, rng.uniform(-0.3, 0.3, 3))
        h = hsr.Homogenizer(spec, extrinsic=T, min_height=-0.3, max_height=0.8, aperture=ap)
        d = scene_depth(rng, H, W, fx, fy, cx, cy)
        _, generic = ref_footprint(d, fx, fy, cx, cy, ref, T, -0.3, 0.8, ap)
        d[~generic] = 0.0
        expected, _ = ref_footprint(d, fx, fy, cx, cy, ref, T, -0.3, 0.8, ap)
        out = h.from_depth(d, fx, fy, cx, cy, footprint=True)
        np.testing.assert_array_equal(np.isinf(out), np.isinf(expected))
        np.testing.assert_allclose(out, expected, rtol=1e-6)
        plain = h.from_depth(d, fx, fy, cx, cy, footprint=False)
        informative += int((out != plain).sum())  # beams the edges reached or brought nearer
    assert informative > 0


@pytest.mark.parametrize("aperture", [None, 0.3], ids=["bin", "aperture"])
@pytest.mark.parametrize("spec_name", ["fov90", "laser24", "fine", "wrap"])
@pytest.mark.parametrize("res", [(3, 5), (8, 24)])
def test_footprint_too_close_matches_numpy_reference(spec_name, res, aperture):
    """footprint=True with min_depth against the rule in numpy (ref_footprint): too-close
    pixels, nearer than min_depth and REP-117's -inf, scattered and in whole columns, mark every
    beam their extent reaches, as a valid pixel's extent gives those beams its range; valid
    returns still win. Coarse images and random poses as in the test above."""
    rng = np.random.default_rng(seed_of("fp_close", spec_name, res, aperture))
    spec, ref = get_spec(spec_name)
    ap = None if aperture is None else aperture * ref.inc
    H, W = res
    md = 0.4
    reached = marked = 0
    for rep in range(4):
        fx, fy, cx, cy = intrinsics(H, W, hfov_deg=float(rng.uniform(60, 150)))
        yaw = (ref.amin + ref.amax) / 2 + rng.uniform(-1.2, 1.2)
        T = rigid(rot(yaw, rng.uniform(-0.2, 0.2), rng.uniform(-0.2, 0.2)) @ R_CAM, rng.uniform(-0.3, 0.3, 3))
        h = hsr.Homogenizer(spec, extrinsic=T, min_height=-0.3, max_height=0.8, aperture=ap, min_depth=md)
        d = scene_depth(rng, H, W, fx, fy, cx, cy)
        d[rng.random(d.shape) < 0.3] = -np.inf
        near = rng.random(d.shape) < 0.2
        d[near] = rng.uniform(0.05, md, near.sum())
        if rep % 2:
            d[:, rng.integers(0, W, max(1, W // 3))] = -np.inf
        _, generic = ref_footprint(d, fx, fy, cx, cy, ref, T, -0.3, 0.8, ap, min_depth=md)
        d[~generic] = 0.0
        expected, _ = ref_footprint(d, fx, fy, cx, cy, ref, T, -0.3, 0.8, ap, min_depth=md)
        out = h.from_depth(d, fx, fy, cx, cy, footprint=True)
        np.testing.assert_array_equal(np.isneginf(out), np.isneginf(expected))
        np.testing.assert_array_equal(np.isposinf(out), np.isposinf(expected))
        np.testing.assert_allclose(out, expected, rtol=1e-6)
        plain = h.from_depth(d, fx, fy, cx, cy, footprint=False)
        reached += int((np.isneginf(out) & np.isposinf(plain)).sum())  # marked by an edge only
        marked += int(np.isneginf(out).sum())
    assert marked > 0
    if res == (3, 5):  # pixels wider than the beams: some beams hold no pixel centre
        assert reached > 0


@pytest.mark.parametrize("opts", ["plain", "aperture", "min_depth"])
@pytest.mark.parametrize("spec_name", ["fov90", "laser24", "fine"])
@pytest.mark.parametrize("pose", ["level", "level_yaw", "level_right", "level_ahead"])
def test_footprint_level_cameras_match_numpy_reference(pose, spec_name, opts):
    """footprint=True on level cameras (the column sweep, which splats a depth segment's nearest
    pixel for every pixel of the segment whose footprint reaches other beams) against the rule
    in numpy (ref_footprint), uint16 millimetres: a room, independent depths from 1 cm (every
    column crosses bin edges at some depth) and a few pixels alone (beams that only an edge
    reaches show whether it got there), too-close pixels with min_depth."""
    spec, ref = get_spec(spec_name)
    rng = np.random.default_rng(seed_of("fp_level", pose, spec_name, opts))
    T = LEVEL_POSES[pose]
    ap = 0.3 * ref.inc if opts == "aperture" else None
    md = 0.2475 if opts == "min_depth" else None
    zmin, zmax = -0.1, 0.45
    h = hsr.Homogenizer(spec, extrinsic=T, min_height=zmin, max_height=zmax, aperture=ap, min_depth=md)
    reached = 0
    for scene in ("room", "random", "sparse"):
        H, W = (24, 64) if spec_name != "fine" else (12, 200)
        fx, fy, cx, cy = intrinsics(H, W, hfov_deg=float(rng.uniform(60, 120)))
        if scene == "room":
            d = scene_depth(rng, H, W, fx, fy, cx, cy)
        else:
            d = np.exp(rng.uniform(np.log(0.01), np.log(5.0), (H, W)))
            if scene == "sparse":
                d[rng.random(d.shape) < 0.95] = 0.0
        mm = depth_mm_u16(d)
        metres = (mm.astype(np.float32) * np.float32(0.001)).astype(np.float64)  # the library's
        _, generic = ref_footprint(metres, fx, fy, cx, cy, ref, T, zmin, zmax, ap, margin=1e-6, min_depth=md)
        mm[~generic] = 0
        metres[~generic] = 0.0
        expected, _ = ref_footprint(metres, fx, fy, cx, cy, ref, T, zmin, zmax, ap, min_depth=md)
        out = h.from_depth(mm, fx, fy, cx, cy, depth_scale=0.001)
        np.testing.assert_array_equal(np.isneginf(out), np.isneginf(expected), err_msg=scene)
        np.testing.assert_array_equal(np.isposinf(out), np.isposinf(expected), err_msg=scene)
        np.testing.assert_allclose(out, expected, rtol=1e-6, err_msg=scene)
        plain = h.from_depth(mm, fx, fy, cx, cy, depth_scale=0.001, footprint=False)
        reached += int((out != plain).sum())
    assert reached > 0


def dtl_camera():
    """depthimage_to_laserscan's test camera (test/DepthImageToLaserScanTest.cpp: 640 x 480,
    fx = fy = 570.3422241210938, cx = 314.5, cy = 235.5, range 0.45-10 m) and its scan layout:
    one beam per column, from column W - 1's azimuth to column 0's, evenly spaced."""
    W, H = 640, 480
    fx, cx, cy = 570.3422241210938, 314.5, 235.5
    amax, amin = math.atan2(cx, fx), -math.atan2(W - 1 - cx, fx)
    return (H, W, fx, fx, cx, cy), Ref(amin, amax, (amax - amin) / (W - 1), 0.45, 10.0)


def coarse_camera():
    """8 columns over 90 degrees against 1-degree beams over +-60 degrees: each column spans
    about 11 beams, and the beams beyond +-45 degrees are outside the view."""
    W, H = 8, 4
    fx, fy, cx, cy = intrinsics(H, W)
    return (H, W, fx, fy, cx, cy), Ref(-math.radians(60), math.radians(60), math.radians(1), 0.12, 3.5)


@pytest.mark.parametrize("camera", [dtl_camera, coarse_camera], ids=["dtl", "coarse"])
@pytest.mark.parametrize("image", ["f32_minus_inf", "f64_minus_inf", "f32_near", "u16_near"])
def test_footprint_too_close_image_marks_every_beam_its_columns_cover(camera, image):
    """depthimage_to_laserscan's -inf test (testNegativeInf: every pixel -inf, no positive range
    allowed) with min_depth, and the same image too close in metres: every beam whose bin the
    columns' horizontal extent overlaps reads -inf (too close, REP-117), never +inf (free
    space); the beams beyond it stay +inf. A level camera at the robot's origin: column u's
    edges u +- 1/2 are at azimuth -atan((u +- 1/2 - cx) / fx), so the extent is closed form.
    Beams holding no pixel centre (narrower than a column) are what the footprint must cover."""
    (H, W, fx, fy, cx, cy), ref = camera()
    spec = hsr.ScanSpec(ref.amin, ref.amax, ref.inc, ref.rmin, ref.rmax)
    assert spec.n_beams == ref.n
    md = 0.45
    scale = 1.0
    if image == "f32_minus_inf":
        d = np.full((H, W), -np.inf, np.float32)
    elif image == "f64_minus_inf":
        d = np.full((H, W), -np.inf)
    elif image == "f32_near":
        d = np.full((H, W), 0.2, np.float32)
    else:
        d, scale = np.full((H, W), 200, np.uint16), 0.001
    h = hsr.Homogenizer(spec, extrinsic=rigid(R_CAM, [0.0, 0.0, 0.0]), min_depth=md)
    lo, hi = -math.atan((W - 0.5 - cx) / fx), math.atan((cx + 0.5) / fx)
    centres = ref.amin + ref.inc * np.arange(ref.n)
    overlap = np.minimum(hi, centres + ref.inc / 2) - np.maximum(lo, centres - ref.inc / 2)
    covered, outside = overlap > 1e-6, overlap < -1e-6
    has_centre = np.zeros(ref.n, bool)
    has_centre[ref.beam(-np.arctan((np.arange(W) - cx) / fx))] = True
    assert (covered & ~has_centre).sum() >= (22 if camera is dtl_camera else 50)
    out = h.from_depth(d, fx, fy, cx, cy, depth_scale=scale)
    np.testing.assert_array_equal(np.flatnonzero(np.isposinf(out[covered])), [])
    assert np.isneginf(out[covered]).all()
    assert np.isposinf(out[outside]).all()
    # without the footprint, the beams without a pixel centre are free space, as in
    # depthimage_to_laserscan's own one-column-per-beam reading
    plain = h.from_depth(d, fx, fy, cx, cy, depth_scale=scale, footprint=False)
    np.testing.assert_array_equal(np.isneginf(plain), has_centre)


def one_pixel_footprint(spec, centre, half, depth=2.0, aperture=None, per_pixel=False):
    """A 1x1 float64 image of a level camera at the robot's origin whose one pixel is centred at
    azimuth ``centre`` and spans [centre - half, centre + half] (rad): the footprint placed
    exactly, its centre at range ``depth``, its edges at depth / cos(half). per_pixel: a
    min_depth of 0 (no pixel is too close: depth > 0) sends the image through the per-pixel
    pass instead of the column sweep."""
    T = rigid(rot(centre) @ R_CAM, [0.0, 0.0, 0.0])
    h = hsr.Homogenizer(spec, extrinsic=T, aperture=aperture, min_depth=0.0 if per_pixel else None)
    fx = 0.5 / math.tan(half)
    d = np.full((1, 1), depth)
    return h.from_depth(d, fx, fx, 0.0, 0.0, footprint=True), (d, fx, T)


# Where a footprint sits against the first bin edge (position 0 = a turn) and the last one
# (position n), in beams: its lower and upper end. "below"/"above" a few 1e-6 beams off (still
# generic for the reference: > 1e-7 rad), about a quarter of a beam off, and across.
EDGE_SPECS = ["fov90", "wrap", "fov241", "laser24", "odd_full"]


def _edge_cases(n, width):
    cases = []
    for edge, name in ((0.0, "first"), (float(n), "last")):
        for gap in (3e-6, 1e-3, 0.27):
            cases.append((f"{name} below {gap:g}", edge - gap - width, edge - gap))
            cases.append((f"{name} above {gap:g}", edge + gap, edge + gap + width))
        for frac in (0.1, 0.35, 0.9):  # the centre off the edge
            cases.append((f"{name} across {frac}", edge - frac * width, edge + (1 - frac) * width))
    return cases


@pytest.mark.parametrize("per_pixel", [False, True], ids=["sweep", "per_pixel"])
@pytest.mark.parametrize("aperture", [None, 0.12, 0.3], ids=["bin", "ap012", "ap03"])
@pytest.mark.parametrize("spec_name", EDGE_SPECS)
def test_footprint_at_the_first_and_last_bin_edges(spec_name, aperture, per_pixel):
    """One pixel's footprint placed just below, just above and across the first and the last
    bin edge (partial circles: into the gap; full circles and `wrap`: across the wrap), narrow
    (0.05 beams), a beam and a half wide and 2.3 beams wide, against the numpy reference of the
    rule (ref_footprint). Issue 17: a footprint in the gap just below the first edge of a
    partial circle with an aperture was said to reach beam 0."""
    spec, ref = get_spec(spec_name)
    ap = None if aperture is None else aperture * ref.inc
    seen = set()
    for width in (0.05, 1.5, 2.3):
        for label, lo, hi in _edge_cases(ref.n, width):
            centre = ref.start + 0.5 * (lo + hi) * ref.inc
            half = 0.5 * (hi - lo) * ref.inc
            out, (d, fx, T) = one_pixel_footprint(spec, centre, half, aperture=ap, per_pixel=per_pixel)
            expected, generic = ref_footprint(d, fx, fx, 0.0, 0.0, ref, T, -INF, INF, ap)
            assert generic.all(), (label, width)  # the case is decidable by the reference
            np.testing.assert_array_equal(np.isinf(out), np.isinf(expected), err_msg=f"{label} width {width}")
            np.testing.assert_allclose(out, expected, rtol=1e-6, err_msg=f"{label} width {width}")
            seen.add(tuple(np.isfinite(out)))
    assert len(seen) > 3  # the cases reach different sets of beams


# Specs with a bin edge at azimuth 0 exactly (start = angle_min - inc / 2 and the last edge are
# exact in floats): P0 a partial circle whose first edge is there, F0 a full circle likewise,
# L0 a partial circle whose last edge is there (start -1, inc 1/4: position 4 = n).
_EXACT_SPECS = {
    "P0": lambda: hsr.ScanSpec(0.1, 0.9, 0.2),
    "F0": lambda: hsr.ScanSpec(math.pi / 24, math.pi / 24 + 23 * (math.pi / 12), math.pi / 12),
    "L0": lambda: hsr.ScanSpec(-0.875, -0.125, 0.25),
}


@pytest.mark.parametrize("per_pixel", [False, True], ids=["sweep", "per_pixel"])
@pytest.mark.parametrize("aperture", [None, 0.1], ids=["bin", "ap01"])
@pytest.mark.parametrize("spec_name", list(_EXACT_SPECS))
@pytest.mark.parametrize("side", ["below", "above"])
def test_footprint_ending_exactly_on_the_first_or_last_edge(spec_name, aperture, per_pixel, side):
    """A footprint whose one end lies exactly on the edge at azimuth 0 (the pixel's edge ray on
    the optical axis of a camera looking along +x: y = 0 exactly), the rest of it below (the
    gap, or the last beam) or above, 60 widths up to 0.95 beams. The rule at the boundary is a
    point's: the end reaches the beam Homogenizer.beam_index gives its azimuth (half-open bins,
    closed apertures), so an end exactly on the first edge reaches beam 0 and one exactly on a
    partial circle's last edge reaches nothing (the splat once took the end's position from
    fc + dphi / inc: for 76 of 200 widths the first case missed beam 0, for 41 the second
    reached the last beam). Closed forms: the pixel covers [-t1, 0] (below) or [0, t1] (above)."""
    spec = _EXACT_SPECS[spec_name]()
    inc, n = spec.angle_increment, spec.n_beams
    ap = None if aperture is None else aperture * inc
    h = hsr.Homogenizer(
        spec, extrinsic=rigid(R_CAM, [0.0, 0.0, 0.0]), aperture=ap, min_depth=0.0 if per_pixel else None
    )
    # The beam on the pixel's side of the edge, and the one across it that the end on the edge
    # belongs to as a point (None: the gap, or a partial circle's outside).
    inside, across = {
        ("P0", "below"): (None, 0),
        ("P0", "above"): (0, None),
        ("F0", "below"): (n - 1, 0),
        ("F0", "above"): (0, None),  # the end at 0 is beam 0's, not the last beam's
        ("L0", "below"): (n - 1, None),  # the end at n is in no beam
        ("L0", "above"): (None, None),
    }[(spec_name, side)]
    d = 2.0
    for w in np.linspace(0.013, 0.95, 60):
        t1 = w * inc
        fx = 1.0 / math.tan(t1)  # the far edge at s = +-1/fx, the centre at +-1/(2 fx)
        c = math.atan(0.5 / fx) / inc  # the centre's distance from the edge, in beams
        rc = d * math.hypot(1.0, 0.5 / fx)  # the centre's range
        re1 = d * math.hypot(1.0, 1.0 / fx)  # the far edge's; the near edge's is d itself
        expected = np.full(n, np.inf)
        if inside is not None:
            if aperture is None or abs(c - 0.5) <= aperture:  # the centre in the beam's aperture
                expected[inside] = rc
            else:  # [0.5 - a, 0.5 + a] from the edge: the near side reaches it if the centre is
                # beyond it, the far side if the far edge reaches it
                if c > 0.5 + aperture:
                    expected[inside] = d
                elif w >= 0.5 - aperture:
                    expected[inside] = re1
        if across is not None and aperture is None:  # an aperture is not at the bin's edge
            expected[across] = d
        # cx = -1/2: the left edge (u - 1/2) on the axis, the pixel at negative azimuths
        out = h.from_depth(np.full((1, 1), d), fx, fx, -0.5 if side == "below" else 0.5, 0.0, footprint=True)
        np.testing.assert_array_equal(np.isinf(out), np.isinf(expected), err_msg=f"width {w} beams")
        np.testing.assert_allclose(out, expected.astype(np.float32), rtol=1e-6, err_msg=f"width {w} beams")


@pytest.mark.parametrize(
    "depth", [np.ones(5), np.ones((2, 2, 1)), np.ones((2, 2, 3)), np.float64(1.0)], ids=["1d", "3d1", "3d3", "0d"]
)
def test_from_depth_bad_shape(depth):
    h = hsr.Homogenizer(hsr.ScanSpec.from_fov(90))
    with pytest.raises((TypeError, ValueError), match="depth"):
        h.from_depth(depth, 1.0, 1.0, 0.0, 0.0)


@pytest.mark.parametrize("dtype", [np.int32, np.int64, np.float16, np.complex64, bool, object])
def test_from_depth_bad_dtype(dtype):
    h = hsr.Homogenizer(hsr.ScanSpec.from_fov(90))
    with pytest.raises((TypeError, ValueError), match="depth"):
        h.from_depth(np.ones((4, 4)).astype(dtype), 1.0, 1.0, 0.0, 0.0)


def test_from_depth_not_an_array():
    h = hsr.Homogenizer(hsr.ScanSpec.from_fov(90))
    with pytest.raises((TypeError, ValueError), match="depth"):
        h.from_depth([[1.0, 2.0], [3.0, 4.0]], 1.0, 1.0, 0.0, 0.0)


BAD_INTRINSICS = [
    ("fx", dict(fx=0.0)),
    ("fx", dict(fx=-1.0)),
    ("fx", dict(fx=np.nan)),
    ("fx", dict(fx=np.inf)),
    ("fy", dict(fy=0.0)),
    ("fy", dict(fy=-2.0)),
    ("fy", dict(fy=np.nan)),
    ("cx", dict(cx=np.nan)),
    ("cx", dict(cx=np.inf)),
    ("cy", dict(cy=np.nan)),
    ("cy", dict(cy=-np.inf)),
    ("depth_scale", dict(depth_scale=0.0)),
    ("depth_scale", dict(depth_scale=-0.001)),
    ("depth_scale", dict(depth_scale=np.nan)),
    ("depth_scale", dict(depth_scale=np.inf)),
    # beyond float32 (issue 16): inf or 0 in the float32 tables and kernels
    ("fx", dict(fx=1e300)),
    ("fx", dict(fx=1e-300)),
    ("fx", dict(fx=5e-324)),
    ("fy", dict(fy=3.5e38)),
    ("fy", dict(fy=1e-39)),  # a float32 subnormal: 1/fy overflows
    ("cx", dict(cx=1e300)),
    ("cy", dict(cy=-1e300)),
    ("depth_scale", dict(depth_scale=1e300)),
    ("depth_scale", dict(depth_scale=1e-300)),
]


@pytest.mark.parametrize("name, kw", BAD_INTRINSICS, ids=[f"{n}{i}" for i, (n, _) in enumerate(BAD_INTRINSICS)])
def test_from_depth_bad_intrinsics(name, kw):
    h = hsr.Homogenizer(hsr.ScanSpec.from_fov(90))
    args = dict(fx=10.0, fy=10.0, cx=2.0, cy=2.0)
    args.update({k: v for k, v in kw.items() if k != "depth_scale"})
    extra = {"depth_scale": kw["depth_scale"]} if "depth_scale" in kw else {}
    with pytest.raises(ValueError, match=name):
        h.from_depth(np.ones((4, 4)), args["fx"], args["fy"], args["cx"], args["cy"], **extra)
    # depth_to_points computes in float32 with numpy: refused before any cast (fx = 1e300
    # was inf there with only an overflow warning), warnings are errors here
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(ValueError, match=name):
            hsr.depth_to_points(np.ones((4, 4)), args["fx"], args["fy"], args["cx"], args["cy"], **extra)


# ======================================================================================
# depth_to_points
# ======================================================================================


@pytest.mark.parametrize("kind", ["f32", "f64", "u16", "f64_strided"])
def test_depth_to_points(kind):
    rng = np.random.default_rng(5)
    H, W = 17, 23
    fx, fy, cx, cy = 20.0, 22.0, 11.3, 8.1
    d = scene_depth(rng, H, W, fx, fy, cx, cy, invalid=0.2)
    scale = 1.0
    if kind == "u16":
        with np.errstate(invalid="ignore"):
            d = np.where(np.isfinite(d) & (d > 0), np.round(d * 1000), 0).astype(np.uint16)
        scale = 0.001
    elif kind == "f32":
        d = d.astype(np.float32)
    elif kind == "f64_strided":
        big = np.full((2 * H, W), 0.5)
        big[::2] = d
        d = big[::2]
    out = hsr.depth_to_points(d, fx, fy, cx, cy, depth_scale=scale)
    exp = ref_backproject(d, fx, fy, cx, cy, scale)
    assert isinstance(out, np.ndarray)
    assert out.shape == (H, W, 3) and out.dtype == np.float32
    inv = np.isnan(exp[..., 0])
    assert inv.any() and (~inv).any()
    assert np.isnan(out[inv]).all()
    assert np.isfinite(out[~inv]).all()
    np.testing.assert_allclose(out[~inv], exp[~inv], rtol=2e-6, atol=1e-6)


def test_depth_to_points_default_scale_and_pixel_convention():
    d = np.zeros((2, 3))
    d[1, 2] = 2.0
    out = hsr.depth_to_points(d, 4.0, 5.0, 1.0, 0.5)
    # pixel (row 1, column 2): x = (2 - 1)/4 * 2, y = (1 - 0.5)/5 * 2, z = 2
    np.testing.assert_allclose(out[1, 2], [0.5, 0.2, 2.0], rtol=1e-7)
    assert np.isnan(out[0]).all() and np.isnan(out[1, :2]).all()


def test_depth_to_points_bad_input():
    with pytest.raises((TypeError, ValueError), match="depth"):
        hsr.depth_to_points(np.ones(4), 1.0, 1.0, 0.0, 0.0)
    with pytest.raises((TypeError, ValueError), match="depth"):
        hsr.depth_to_points(np.ones((3, 3), np.int32), 1.0, 1.0, 0.0, 0.0)
    with pytest.raises(ValueError, match="fx"):
        hsr.depth_to_points(np.ones((3, 3)), 0.0, 1.0, 0.0, 0.0)
    with pytest.raises(ValueError, match="depth_scale"):
        hsr.depth_to_points(np.ones((3, 3)), 1.0, 1.0, 0.0, 0.0, depth_scale=-1.0)


def test_from_depth_roundtrip_through_depth_to_points():
    # from_depth(footprint=False) and homogenize(depth_to_points(...)) describe the same
    # points; both must agree with the reference.
    spec, ref = get_spec("fov90")
    rng = np.random.default_rng(9)
    H, W = 48, 64
    fx, fy, cx, cy = intrinsics(H, W)
    d = sanitize_depth(scene_depth(rng, H, W, fx, fy, cx, cy), ref, T_CAM, 0.02, 0.5, fx, fy, cx, cy)
    h = hsr.Homogenizer(spec, extrinsic=T_CAM, min_height=0.02, max_height=0.5)
    expected = ref_homogenize(ref_backproject(d, fx, fy, cx, cy), ref, T_CAM, 0.02, 0.5)
    assert_scan(h.from_depth(d, fx, fy, cx, cy, footprint=False), expected, ref, atol=5e-6)
    pts = hsr.depth_to_points(d, fx, fy, cx, cy)
    assert_scan(h(pts), expected, ref, atol=5e-6)


# ======================================================================================
# the depth kernel's tables against the cloud path, on tilted and rolled cameras
# ======================================================================================


def camera_pose(yaw=0.0, pitch=0.0, roll=0.0, t=(0.05, 0.0, 0.2)):
    """The forward camera (R_CAM) turned by yaw, pitched down by pitch, rolled by roll."""
    return rigid(rot(yaw, pitch, 0.0) @ rot(0.0, 0.0, roll) @ R_CAM, t)


POSES = {
    "level": camera_pose(),
    "pitch_down": camera_pose(pitch=0.35),
    "pitch_up": camera_pose(pitch=-0.25, t=(0.3, -0.1, 0.5)),
    "roll": camera_pose(roll=0.3),
    "tilt_roll_yaw": camera_pose(yaw=0.3, pitch=0.2, roll=-0.4, t=(-0.2, 0.3, 0.3)),
    "no_offset": camera_pose(t=(0.0, 0.0, 0.25)),
}


@pytest.mark.parametrize("kind", ["f32", "u16mm"])
@pytest.mark.parametrize("spec_name", ["fov90", "laser24", "fine"])
@pytest.mark.parametrize("pose", sorted(POSES))
def test_from_depth_equals_cloud_path_on_tilted_and_rolled_cameras(pose, spec_name, kind):
    # 96x128 over 90 degrees: most columns take the table path, the columns at a bin edge
    # (and every column of a rolled camera near one) the exact kernel; both must give the
    # reference's beam_index membership.
    spec, ref = get_spec(spec_name)
    rng = np.random.default_rng(seed_of(pose, spec_name, kind))
    H, W = 96, 128
    fx, fy, cx, cy = intrinsics(H, W)
    T = POSES[pose]
    zmin, zmax = -0.1, 0.45
    h = hsr.Homogenizer(spec, extrinsic=T, min_height=zmin, max_height=zmax)
    for _ in range(2):
        d = scene_depth(rng, H, W, fx, fy, cx, cy)
        scale = 1.0
        if kind == "u16mm":
            d, scale = depth_mm_u16(d), 0.001
        else:
            d = d.astype(np.float32)
        d = sanitize_depth(d, ref, T, zmin, zmax, fx, fy, cx, cy, scale)
        pts = ref_backproject(d, fx, fy, cx, cy, scale)
        expected = ref_homogenize(pts, ref, T, zmin, zmax)
        out = h.from_depth(d, fx, fy, cx, cy, depth_scale=scale, footprint=False)
        assert_scan(out, expected, ref, atol=5e-6, msg=pose)
        cloud = hsr.homogenize(pts, spec, extrinsic=T, min_height=zmin, max_height=zmax)
        assert_scan(out, cloud, ref, atol=5e-6, msg=pose)
        assert np.isfinite(expected).sum() >= 2
        # the footprint only adds beams (nearer or equal, never farther)
        fp = h.from_depth(d, fx, fy, cx, cy, depth_scale=scale, footprint=True)
        fin = np.isfinite(out)
        assert (fp[fin] <= out[fin]).all()


def ref_too_close(pts, ref, T, zmin, zmax, close, a=None):
    """ref_homogenize (ref_aperture with a) plus REP-117's too-close state: a too-close pixel
    (mask `close`) is no return, and a beam with no return but a too-close pixel whose point is
    in the height band reads -inf; the range band does not apply to too-close pixels."""
    p = np.asarray(pts, np.float64).reshape(-1, 3)
    close = close.reshape(-1)
    valid = np.where(close[:, None], np.nan, p)
    out = ref_homogenize(valid, ref, T, zmin, zmax) if a is None else ref_aperture(valid, ref, a, T, zmin, zmax)
    q = to_robot(p[close], T)
    q = q[(q[:, 2] >= zmin) & (q[:, 2] <= zmax)]
    phi = np.arctan2(q[:, 1], q[:, 0])
    k = ref.beam(phi)
    if a is not None:
        dev = np.abs(np.remainder(phi - (ref.amin + k * ref.inc) + math.pi, TWO_PI) - math.pi)
        k = k[dev <= a]
    k = k[k >= 0]
    out[np.intersect1d(k, np.flatnonzero(np.isposinf(out)))] = -np.inf
    return out


# Level cameras: every column is one vertical ray fan, the depth kernel's column sweep.
LEVEL_POSES = {
    "level": camera_pose(),
    "level_yaw": camera_pose(yaw=0.4),
    # looking right from beside the origin: every column's ray has y < 0, like the offset
    "level_right": camera_pose(yaw=-0.9, t=(0.0, -0.1, 0.3)),
    # far ahead of the origin: near pixels of many columns fall in a neighbouring beam (the
    # sweep's near segments) and some columns cross a bin edge at a depth in the image
    "level_ahead": camera_pose(yaw=0.1, t=(0.3, 0.0, 0.25)),
    # the offset points against the rays of some columns (their range is not monotone in
    # the depth): the per-pixel pass
    "level_side_offset": camera_pose(t=(0.05, 0.2, 0.2)),
    "tilted": camera_pose(pitch=0.3),
    "rolled": camera_pose(roll=0.2),
}


@pytest.mark.parametrize("kind", ["f32", "u16mm"])
@pytest.mark.parametrize("opts", ["plain", "min_depth", "aperture"])
@pytest.mark.parametrize("spec_name", ["fov90", "laser24", "fov180_r"])
@pytest.mark.parametrize("pose", sorted(LEVEL_POSES))
def test_from_depth_level_cameras_match_reference_and_cloud(pose, spec_name, opts, kind):
    # A room with pixels nearer than range_min, too close (min_depth), beyond range_max and at
    # the largest uint16 value, on level cameras (the column sweep) and, as controls, a tilted
    # and a rolled one (the per-pixel pass): the numpy reference and the cloud path agree.
    spec, ref = get_spec(spec_name)
    rng = np.random.default_rng(seed_of(pose, spec_name, opts, kind))
    H, W = 60, 160
    fx, fy, cx, cy = intrinsics(H, W)
    T = LEVEL_POSES[pose]
    zmin, zmax = -0.1, 0.45
    kw = {}
    a = None
    if opts == "min_depth":
        kw["min_depth"] = 0.2475  # not a whole millimetre: no tie between float and double
    elif opts == "aperture":
        a = 0.3 * spec.angle_increment
        kw["aperture"] = a
    h = hsr.Homogenizer(spec, extrinsic=T, min_height=zmin, max_height=zmax, **kw)
    for rep in range(2):
        d = scene_depth(rng, H, W, fx, fy, cx, cy)
        d[rng.random(d.shape) < 0.01] = rng.uniform(0.01, 0.1)  # nearer than range_min
        d[rng.random(d.shape) < 0.01] = rng.uniform(0.12, 0.25)  # too close with min_depth
        d[rng.random(d.shape) < 0.02] = rng.uniform(4.0, 70.0)  # beyond range_max
        if rep == 1:
            d[:, rng.integers(0, W, 8)] = 0.03  # whole columns nearer than range_min
            d[:, W // 2 - 30 : W // 2 + 30] = 0.2  # too close with min_depth: a -inf beam
        scale = 1.0
        if kind == "u16mm":
            d, scale = depth_mm_u16(d), 0.001
        else:
            d = d.astype(np.float32)
        d = sanitize_depth(d, ref, T, zmin, zmax, fx, fy, cx, cy, scale)
        if a is not None:
            pts = aperture_generic(ref_backproject(d, fx, fy, cx, cy, scale), ref, a, T)
            d = np.where(np.isnan(pts[:, 2]).reshape(d.shape), 0, d).astype(d.dtype)
        pts = ref_backproject(d, fx, fy, cx, cy, scale)
        with np.errstate(invalid="ignore"):
            close = (pts[..., 2] < 0.2475) if opts == "min_depth" else np.zeros(d.shape, bool)
        expected = ref_too_close(pts, ref, T, zmin, zmax, close, a)
        out = h.from_depth(d, fx, fy, cx, cy, depth_scale=scale, footprint=False)
        cloud = h(pts.astype(np.float32) if kind == "f32" else pts)
        for want in (expected, cloud):  # -inf (too close) and +inf where the reference has them
            np.testing.assert_array_equal(out[np.isinf(want)], want[np.isinf(want)], err_msg=pose)
            assert_scan(np.where(np.isneginf(out), np.inf, out), np.abs(want), ref, atol=5e-6, msg=pose)
        # the too-close block is the image's middle: inside the spec except for level_right
        # on fov90, which sees only the spec's rightmost beams
        if (
            opts == "min_depth"
            and rep == 1
            and pose.startswith("level")
            and (pose, spec_name) != ("level_right", "fov90")
        ):
            assert np.isneginf(expected).any()
        assert np.isfinite(expected).sum() >= (2 if pose != "tilted" else 0)
        # two threads: the same scan, bit for bit
        h2 = hsr.Homogenizer(spec, extrinsic=T, min_height=zmin, max_height=zmax, n_threads=2, **kw)
        big = np.tile(d, (8, 1))
        Hb = big.shape[0]
        one = h.from_depth(big, fx, fy, cx, Hb / 2 - 0.5, depth_scale=scale, footprint=False)
        two = h2.from_depth(big, fx, fy, cx, Hb / 2 - 0.5, depth_scale=scale, footprint=False)
        np.testing.assert_array_equal(one, two)


@pytest.mark.parametrize("footprint", [False, True])
@pytest.mark.parametrize("spec_name", ["fov90", "laser24", "laser360"])
@pytest.mark.parametrize("pose", ["level", "level_yaw", "level_right", "level_ahead"])
def test_from_depth_sweep_segments_equal_per_pixel_pass(pose, spec_name, footprint):
    # The column sweep's depth segments (a beam edge crossed at a depth inside a column, near
    # pixels in a neighbouring beam, footprint-wide segments) against the per-pixel pass with
    # its exact kernel, bit for bit: a float32 image with min_depth=0 takes the per-pixel pass
    # (the sweep leaves float images with min_depth to it) and, without -inf pixels, nothing is
    # too close, so both compute the same function. Depths from 1 cm: nearer than range_min,
    # close to the camera (where its offset moves the azimuth most) and far.
    spec, ref = get_spec(spec_name)
    rng = np.random.default_rng(seed_of(pose, spec_name, footprint))
    H, W = 48, 200
    fx, fy, cx, cy = intrinsics(H, W, hfov_deg=100.0)
    T = LEVEL_POSES[pose]
    apertures = [None] if (footprint and spec_name == "fov90") else [None, 0.3 * spec.angle_increment]
    for a in apertures:
        kw = {} if a is None else {"aperture": a}
        sweep = hsr.Homogenizer(spec, extrinsic=T, min_height=-0.1, max_height=0.45, **kw)
        per_pixel = hsr.Homogenizer(spec, extrinsic=T, min_height=-0.1, max_height=0.45, min_depth=0.0, **kw)
        for _ in range(3):
            d = np.exp(rng.uniform(np.log(0.01), np.log(6.0), (H, W))).astype(np.float32)
            d[rng.random(d.shape) < 0.05] = 0
            d[rng.random(d.shape) < 0.02] = np.nan
            got = sweep.from_depth(d, fx, fy, cx, cy, footprint=footprint)
            want = per_pixel.from_depth(d, fx, fy, cx, cy, footprint=footprint)
            np.testing.assert_array_equal(got, want, err_msg=f"{pose} aperture={a}")
            assert np.isfinite(want).sum() >= 2
            if not footprint and a is None:  # and the reference definition
                pts = ref_backproject(d, fx, fy, cx, cy, 1.0)
                expected = ref_homogenize(pts, ref, T, -0.1, 0.45)
                assert_scan(got, expected, ref, atol=5e-6, msg=pose)


@pytest.mark.parametrize("footprint", [False, True])
@pytest.mark.parametrize("opts", ["plain", "min_depth", "aperture"])
@pytest.mark.parametrize("spec_name", ["fov90", "laser24"])
@pytest.mark.parametrize("pose", ["level", "level_yaw", "level_right", "level_ahead"])
def test_from_depth_sweep_on_unrelated_depths_equals_per_pixel_pass(pose, spec_name, opts, footprint):
    # Independent depths per pixel (tools/bench_homogenize.py's random scene, in millimetres):
    # every column holds near pixels, so the columns that cross a bin edge at some depth are
    # decided segment by segment ("mixed" columns, their vectorized slots and the flagged pixels
    # between segments or too close). uint16 through the column sweep against the same values
    # as float32 through the per-pixel pass (min_depth set: the sweep leaves float images with
    # min_depth to it; 0 makes nothing too close), bit for bit: both compute a pixel's depth as
    # float(value) * float(depth_scale).
    spec, ref = get_spec(spec_name)
    rng = np.random.default_rng(seed_of("unrelated", pose, spec_name, opts, footprint))
    H, W = 96, 320
    fx, fy, cx, cy = intrinsics(H, W)
    T = LEVEL_POSES[pose]
    kw = {}
    if opts == "aperture":
        kw["aperture"] = 0.3 * spec.angle_increment
    md = 0.2475 if opts == "min_depth" else None
    sweep = hsr.Homogenizer(spec, extrinsic=T, min_height=0.02, max_height=0.5, min_depth=md, **kw)
    per_pixel = hsr.Homogenizer(
        spec, extrinsic=T, min_height=0.02, max_height=0.5, min_depth=0.0 if md is None else md, **kw
    )
    informative = 0
    for _ in range(2):
        mm = rng.integers(10, 4000, (H, W)).astype(np.uint16)
        mm[rng.random(mm.shape) < 0.05] = 0
        mm[rng.random(mm.shape) < 0.01] = 65535
        got = sweep.from_depth(mm, fx, fy, cx, cy, depth_scale=0.001, footprint=footprint)
        want = per_pixel.from_depth(mm.astype(np.float32), fx, fy, cx, cy, depth_scale=0.001, footprint=footprint)
        np.testing.assert_array_equal(got, want, err_msg=f"{pose} {opts}")
        informative += int(np.isfinite(want).sum())
        if md is not None:
            informative += int(np.isneginf(want).sum())
    assert informative >= 4


def test_from_depth_tables_follow_size_and_intrinsics():
    # the cached tables are per (size, intrinsics): alternating frames give what a fresh
    # Homogenizer gives
    spec = hsr.ScanSpec.from_fov(90)
    rng = np.random.default_rng(5)
    h = hsr.Homogenizer(spec, extrinsic=T_CAM)
    frames = []
    for H, W, hfov in [(24, 32, 90.0), (30, 40, 80.0), (24, 32, 100.0)]:
        fx, fy, cx, cy = intrinsics(H, W, hfov)
        frames.append((scene_depth(rng, H, W, fx, fy, cx, cy), (fx, fy, cx, cy)))
    for _ in range(2):
        for d, K in frames:
            for fp in (False, True):
                fresh = hsr.Homogenizer(spec, extrinsic=T_CAM).from_depth(d, *K, footprint=fp)
                np.testing.assert_array_equal(h.from_depth(d, *K, footprint=fp), fresh)


# ======================================================================================
# ray-like beams: aperture
# ======================================================================================


def ref_aperture(points, ref, a, T=None, zmin=-INF, zmax=INF):
    """ref_homogenize, keeping only points within +-a of their beam's centre angle."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    q = to_robot(p, T)
    phi = np.arctan2(q[:, 1], q[:, 0])
    with np.errstate(invalid="ignore"):  # NaN points: any beam, dropped below anyway
        k = ref.beam(phi)
        centre = ref.amin + k * ref.inc
        dev = np.abs(np.remainder(phi - centre + math.pi, TWO_PI) - math.pi)
        keep = (k >= 0) & (dev <= a)
    p = np.where(keep[:, None], p, np.nan)
    return ref_homogenize(p, ref, T, zmin, zmax)


def aperture_generic(points, ref, a, T=None):
    """NaN for points within 1e-4 rad of an aperture boundary (float vs double)."""
    p = np.array(points, dtype=np.float64).reshape(-1, 3)
    q = to_robot(p, T)
    phi = np.arctan2(q[:, 1], q[:, 0])
    with np.errstate(invalid="ignore"):
        k = ref.beam(phi)
        centre = ref.amin + k * ref.inc
        dev = np.abs(np.remainder(phi - centre + math.pi, TWO_PI) - math.pi)
        bad = np.abs(dev - a) < 1e-4
    p[bad] = np.nan
    return p


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
@pytest.mark.parametrize("spec_name", ["fov90", "laser24", "wrap", "fine"])
@pytest.mark.parametrize("frac", [0.02, 0.1, 0.3, 0.499])
def test_aperture_matches_numpy_reference(spec_name, dtype, frac):
    spec, ref = get_spec(spec_name)
    a = frac * ref.inc
    rng = np.random.default_rng(seed_of(spec_name, frac, str(dtype)))
    T = random_extrinsic(rng)
    h = hsr.Homogenizer(spec, extrinsic=T, min_height=-0.3, max_height=0.3, aperture=a)
    assert h.aperture == pytest.approx(a)
    for _ in range(3):
        pts = make_cloud(rng, 4000, ref, T, -0.3, 0.3, dtype)
        pts = sanitize(aperture_generic(pts, ref, a, T).astype(dtype), ref, T, -0.3, 0.3)
        expected = ref_aperture(pts, ref, a, T, -0.3, 0.3)
        out = h(pts)
        assert_scan(out, expected, ref, atol=atol_for(pts, T))
        whole = hsr.Homogenizer(spec, extrinsic=T, min_height=-0.3, max_height=0.3)(pts)
        fin = np.isfinite(out)
        assert (out[fin] >= whole[fin]).all()  # a subset of the bin's points
    # the reference definition, one direction at a time
    phis = rng.uniform(-4, 4, 500)
    got = np.array([h.beam_index(float(x)) for x in phis])
    k = ref.beam(phis)
    dev = np.abs(np.remainder(phis - (ref.amin + k * ref.inc) + math.pi, TWO_PI) - math.pi)
    np.testing.assert_array_equal(got, np.where((k >= 0) & (dev <= a), k, -1))


@pytest.mark.parametrize("pose", ["level", "roll", "pitch_down"])
def test_aperture_from_depth_matches_reference(pose):
    spec, ref = get_spec("fov90")
    a = math.radians(1.5)
    H, W = 48, 160
    fx, fy, cx, cy = intrinsics(H, W)
    T = POSES[pose]
    rng = np.random.default_rng(seed_of("apdepth", pose))
    h = hsr.Homogenizer(spec, extrinsic=T, min_height=-0.1, max_height=0.45, aperture=a)
    d = scene_depth(rng, H, W, fx, fy, cx, cy).astype(np.float32)
    d = sanitize_depth(d, ref, T, -0.1, 0.45, fx, fy, cx, cy)
    pts = ref_backproject(d, fx, fy, cx, cy)
    bad = ~np.isfinite(aperture_generic(pts, ref, a, T)).all(axis=1).reshape(d.shape)
    d[bad & np.isfinite(pts).all(axis=-1)] = 0
    pts = ref_backproject(d, fx, fy, cx, cy)
    expected = ref_aperture(pts, ref, a, T, -0.1, 0.45)
    assert np.isfinite(expected).sum() >= 3
    out = h.from_depth(d, fx, fy, cx, cy, footprint=False)
    assert_scan(out, expected, ref, atol=5e-6)
    assert_scan(h(pts.astype(np.float32)), out, ref, atol=5e-6)


def test_aperture_whole_bin_is_the_default():
    spec, ref = get_spec("fov90")
    rng = np.random.default_rng(8)
    pts = make_cloud(rng, 3000, ref, T_CAM, -INF, INF, np.float64)
    base = hsr.Homogenizer(spec, extrinsic=T_CAM)
    assert base.aperture is None
    for a in (ref.inc / 2, 1.0, math.inf):
        np.testing.assert_array_equal(hsr.Homogenizer(spec, extrinsic=T_CAM, aperture=a)(pts), base(pts))


def test_aperture_footprint_reaches_the_ray():
    # 4 columns over 90 degrees and 1-degree apertures: without the footprint only the beams
    # whose aperture holds a pixel centre (at +-14 and +-37 degrees) see the wall; with it,
    # each beam whose aperture the image's extent covers reads it.
    spec = hsr.ScanSpec.from_fov(90, range_max=10.0)
    a = math.radians(1.0)
    d, fx, fy, cx, cy = _wall(H=1, W=4)
    R_only = rigid(R_CAM, [0, 0, 0])
    h = hsr.Homogenizer(spec, extrinsic=R_only, aperture=a)
    plain = h.from_depth(d, fx, fy, cx, cy, footprint=False)
    fp = h.from_depth(d, fx, fy, cx, cy, footprint=True)
    centres = spec.angle_min + spec.angle_increment * np.arange(spec.n_beams)
    seen = np.abs(centres) <= math.pi / 4 - a  # the image's extent is +-45 degrees
    pix = -np.arctan((np.arange(4) - cx) / fx)
    hit = (np.abs(centres[:, None] - pix[None, :]) <= a).any(axis=1)
    assert 0 < hit.sum() < seen.sum()
    assert np.isfinite(plain[hit]).all() and np.isposinf(plain[~hit]).all()
    assert np.isfinite(fp[seen]).all() and np.isposinf(fp[~seen]).all()
    # a flat wall 1 m ahead: the range along any direction phi is between 1 and 1/cos(phi)
    assert (fp[seen] >= 1.0 - 1e-6).all() and (fp[seen] <= 1 / np.cos(np.pi / 4) + 1e-6).all()


# ======================================================================================
# beams outside the view: mark_unseen
# ======================================================================================


def unseen_ref(spec, lo, hi, a=None):
    """Beams with less than half of their aperture (bin) inside [lo, hi] (radians)."""
    half = spec.angle_increment / 2 if a is None else min(a, spec.angle_increment / 2)
    c = spec.angle_min + spec.angle_increment * np.arange(spec.n_beams)
    overlap = np.clip(np.minimum(hi, c + half) - np.maximum(lo, c - half), 0, None)
    return overlap < half


@pytest.mark.parametrize("fov", [60, 90, 120])
def test_mark_unseen_depth_from_intrinsics(fov):
    spec = hsr.ScanSpec.from_fov(90)  # the 90-degree layout on cameras of other widths
    H, W = 8, 64
    fx, fy, cx, cy = intrinsics(H, W, fov)
    d = np.full((H, W), 2.0, np.float32)  # a wall 2 m ahead of the lens
    R_only = rigid(R_CAM, [0, 0, 0])
    h = hsr.Homogenizer(spec, extrinsic=R_only, mark_unseen=True)
    assert h.mark_unseen
    out = h.from_depth(d, fx, fy, cx, cy)
    half = math.atan((W / 2) / fx)  # the border rays of a level camera
    expected = unseen_ref(spec, -half, half)
    np.testing.assert_array_equal(np.isnan(out), expected)
    off = hsr.Homogenizer(spec, extrinsic=R_only).from_depth(d, fx, fy, cx, cy)
    assert not np.isnan(off).any()
    np.testing.assert_array_equal(out[~expected], off[~expected])
    if fov == 90:
        # eq. 2's +0.1 rad puts the last beam at 50.7 degrees, mostly outside a 45-degree half
        assert expected.tolist() == [False] * 7 + [True]


@pytest.mark.parametrize("fov", [60, 90, 120])
def test_mark_unseen_a_beam_half_in_view_is_unseen(fov):
    # The laser's beams (k * 15 degrees) with +-1 degree apertures, and a camera yawed by each
    # multiple of 15 degrees: both edges of its view fall exactly on beam centres. Half of such
    # a beam is in view, which is not "mostly inside": it is unseen, whatever the rounding of
    # the edges' azimuths (rounding used to decide it, differently at the two edges).
    spec = hsr.ScanSpec.laser(24)
    H, W = 4, 64
    fx, fy, cx, cy = intrinsics(H, W, fov)
    d = np.full((H, W), 2.0, np.float32)
    centres = np.degrees(spec.angle_min + spec.angle_increment * np.arange(spec.n_beams))
    for k in range(24):
        yaw = k * 15.0
        E = rigid(rot(math.radians(yaw)) @ R_CAM, [0.0, 0.0, 0.0])
        h = hsr.Homogenizer(spec, extrinsic=E, aperture=math.radians(1.0), mark_unseen=True)
        out = h.from_depth(d, fx, fy, cx, cy)
        off = (centres - yaw + 180.0) % 360.0 - 180.0  # each centre from the optical axis
        seen = np.abs(off) < fov / 2 - 1e-6  # the view is +-fov/2 exactly; its edges are not
        np.testing.assert_array_equal(~np.isnan(out), seen, err_msg=f"yaw {yaw}")
        assert seen.sum() == fov // 15 - 1


def test_mark_unseen_cloud_from_its_extent():
    spec = hsr.ScanSpec.from_fov(90)
    phi = np.linspace(-math.pi / 4, math.pi / 4, 500)
    pts = np.stack([2 * np.cos(phi), 2 * np.sin(phi), np.zeros_like(phi)], axis=1)
    out = hsr.Homogenizer(spec, mark_unseen=True)(pts)
    expected = unseen_ref(spec, -math.pi / 4, math.pi / 4)
    np.testing.assert_array_equal(np.isnan(out), expected)
    np.testing.assert_allclose(out[~expected], 2.0, rtol=1e-6)
    # points filtered out by height still show where the sensor looked
    pts[:, 2] = 5.0
    out = hsr.Homogenizer(spec, mark_unseen=True, max_height=1.0)(pts)
    np.testing.assert_array_equal(np.isnan(out), expected)
    assert np.isposinf(out[~expected]).all()
    # nothing finite: nothing seen
    assert np.isnan(hsr.Homogenizer(spec, mark_unseen=True)(np.full((4, 3), np.nan))).all()
    # with an aperture, the aperture decides
    a = math.radians(2)
    out = hsr.Homogenizer(spec, mark_unseen=True, aperture=a)(pts * [1, 1, 0])
    np.testing.assert_array_equal(np.isnan(out), unseen_ref(spec, -math.pi / 4, math.pi / 4, a))


def test_mark_unseen_threads_identical(big_cloud):
    spec, ref, T, a = big_cloud
    outs = [
        hsr.Homogenizer(spec, extrinsic=T, n_threads=n, mark_unseen=True, min_depth=0.3, aperture=0.05)(a)
        for n in (1, 2, 3)
    ]
    for o in outs[1:]:
        np.testing.assert_array_equal(o, outs[0])


# ======================================================================================
# too close: min_depth
# ======================================================================================


def test_too_close_wall_reads_minus_inf():
    # closed form: a wall 0.1 m ahead of the lens with min_depth 0.2 is too close
    spec = hsr.ScanSpec.from_fov(90, range_max=10.0)
    H, W = 4, 32
    fx, fy, cx, cy = intrinsics(H, W)
    R_only = rigid(R_CAM, [0, 0, 0])
    h = hsr.Homogenizer(spec, extrinsic=R_only, min_depth=0.2)
    assert h.min_depth == 0.2
    wall = np.full((H, W), 0.1)
    for fp in (False, True):
        out = h.from_depth(wall, fx, fy, cx, cy, footprint=fp)
        seen = out[:7]
        assert np.isneginf(seen).all(), out
        # beam 7 (50.7 degrees, its bin from 44.3) holds no pixel centre (the view ends at 45):
        # +inf without the footprint; with it, column 0's left edge at 45 degrees reaches the
        # bin and marks it too close (as a valid wall's pixel gives it its edge's range)
        assert np.isneginf(out[7]) if fp else np.isposinf(out[7])
    # the paper's reading (no min_depth): the wall's middle, nearer than range_min (0.12 m),
    # reads +inf, "nothing there" (what the too-close state fixes)
    plain = hsr.Homogenizer(spec, extrinsic=R_only).from_depth(wall, fx, fy, cx, cy)
    assert np.isposinf(plain[1:6]).all()
    # REP-117 marks: -inf pixels are too close with min_depth, no return without
    marks = np.full((H, W), -np.inf)
    assert np.isneginf(h.from_depth(marks, fx, fy, cx, cy)[:7]).all()
    assert np.isposinf(hsr.Homogenizer(spec, extrinsic=R_only).from_depth(marks, fx, fy, cx, cy)).all()
    # 0 stays "no return" (a camera's invalid pixel)
    assert np.isposinf(h.from_depth(np.zeros((H, W)), fx, fy, cx, cy)).all()


def test_too_close_loses_to_any_valid_return():
    spec = hsr.ScanSpec.from_fov(90, range_max=10.0)
    H, W = 4, 64
    fx, fy, cx, cy = intrinsics(H, W)
    R_only = rigid(R_CAM, [0, 0, 0])
    h = hsr.Homogenizer(spec, extrinsic=R_only, min_depth=0.3)
    d = np.full((H, W), 0.1)
    d[2, 40] = 1.5  # one valid pixel; column 40 is at atan((40 - 31.5) / 32) = 14.9 deg right
    out = h.from_depth(d, fx, fy, cx, cy, footprint=False)
    phi = -math.atan((40 - cx) / fx)
    b = spec_beam(spec, phi)
    assert out[b] == pytest.approx(1.5 / math.cos(phi), rel=1e-6)
    others = [i for i in range(7) if i != b]
    assert np.isneginf(out[others]).all()


def spec_beam(spec, phi):
    return int(np.floor(np.mod(phi - (spec.angle_min - spec.angle_increment / 2), TWO_PI) / spec.angle_increment))


def test_too_close_cloud_uses_sensor_z_and_height_band():
    spec = hsr.ScanSpec.laser(24, range_max=10.0)
    # optical-frame points 0.1 m ahead (z), some below the height band
    pts = np.array([[0.0, 0.0, 0.1], [0.0, 0.3, 0.15], [0.02, 0.0, 0.5]], np.float64)
    h = hsr.Homogenizer(spec, extrinsic=T_CAM, min_depth=0.2, min_height=0.0, max_height=0.5)
    out = h(pts)
    # points 0 and 1 are too close, but point 1 sits 0.3 m below the lens (robot z = -0.1),
    # out of the band: it marks nothing; point 2 is a valid return in beam 0 and wins there
    assert out[0] == pytest.approx(math.hypot(0.55, 0.02), rel=1e-6)
    assert np.isposinf(np.delete(out, 0)).all()
    out2 = h(pts[:2])
    assert np.isneginf(out2[0]) and np.isposinf(np.delete(out2, 0)).all()
    # without min_depth, point 0 is a return at 0.15 m
    plain = hsr.Homogenizer(spec, extrinsic=T_CAM, min_height=0.0, max_height=0.5)(pts[:2])
    assert plain[0] == pytest.approx(0.15, rel=1e-6)


@pytest.mark.parametrize("bad", [-0.1, math.nan, math.inf])
def test_min_depth_bad_values(bad):
    with pytest.raises(ValueError, match="min_depth"):
        hsr.Homogenizer(hsr.ScanSpec.laser(24), min_depth=bad)


# ======================================================================================
# footprint beyond range_max, float->index audit, out-of-range ints
# ======================================================================================


def test_footprint_edge_beyond_range_max_is_no_phantom():
    # one row of 4 pixels over 90 degrees on a flat wall 1 m ahead: the outer pixels' centres
    # (36.9 degrees) are at 1.25 m, their outer edges (45 degrees) at 1.414 m; range_max 1.3.
    spec = hsr.ScanSpec(-math.radians(50), math.radians(50), math.radians(1), 0.1, 1.3)
    d, fx, fy, cx, cy = _wall(H=1, W=4)
    R_only = rigid(R_CAM, [0, 0, 0])
    h = hsr.Homogenizer(spec, extrinsic=R_only)
    fp = h.from_depth(d, fx, fy, cx, cy, footprint=True)
    plain = h.from_depth(d, fx, fy, cx, cy, footprint=False)
    centres = np.degrees(spec.angle_min + spec.angle_increment * np.arange(spec.n_beams))
    beyond = (np.abs(centres) > 37.5) & (np.abs(centres) < 44.5)
    assert np.isposinf(plain[beyond]).all()
    assert np.isposinf(fp[beyond]).all(), fp[beyond]
    assert not (fp == np.float32(1.3)).any()
    fin = np.isfinite(fp)
    assert (fp[fin] < 1.3).all()


# At the ends of what check_intrinsics accepts (float32's normal range; beyond it:
# BAD_INTRINSICS).
F32_TINY, F32_MAX = float(np.finfo(np.float32).tiny), float(np.finfo(np.float32).max)
EXTREME_K = [
    dict(fx=F32_TINY, fy=1.0, cx=1.5, cy=1.0),
    dict(fx=F32_MAX, fy=F32_MAX, cx=1.5, cy=1.0),
    dict(fx=2.0, fy=F32_TINY, cx=1.5, cy=1.0),
    dict(fx=2.0, fy=2.0, cx=F32_MAX, cy=-F32_MAX),
    dict(fx=F32_TINY, fy=F32_TINY, cx=0.0, cy=0.0),
]


@pytest.mark.parametrize("k", range(len(EXTREME_K)))
@pytest.mark.parametrize("opts", [{}, dict(aperture=0.01, min_depth=0.3, mark_unseen=True)])
def test_extreme_intrinsics_and_depths_never_crash(k, opts):
    spec = hsr.ScanSpec.laser(24, range_max=10.0)
    h = hsr.Homogenizer(spec, extrinsic=T_CAM, **opts)
    depths = [
        np.array([[1.0, 3.4e38, np.inf, -np.inf], [1e-38, 5e-45, np.nan, 2.0], [0.5, 1.0, 1.5, 1e30]], np.float32)
    ]
    with np.errstate(over="ignore"):
        depths.append(depths[0].astype(np.float64) * 1e270)
    depths.append(np.array([[65535, 0, 1, 1000]] * 3, np.uint16))
    for d in depths:
        for fp in (False, True):
            out = h.from_depth(d, footprint=fp, **EXTREME_K[k])
            assert out.shape == (24,) and out.dtype == np.float32
            fin = out[np.isfinite(out)]
            assert ((fin >= spec.range_min) & (fin <= spec.range_max)).all()


def test_huge_clouds_with_options_never_crash():
    spec = hsr.ScanSpec.from_fov(90)
    pts = np.array(
        [[1e300, 1e300, 1e300], [-1e308, 1e-308, 0.5], [1.0, 0.0, 1e300], [np.inf, 0, 0], [1.0, 0.0, 0.1]], np.float64
    )
    for opts in ({}, dict(aperture=1e-12), dict(min_depth=1e300, mark_unseen=True)):
        for T in (None, T_CAM):
            out = hsr.Homogenizer(spec, extrinsic=T, **opts)(pts)
            assert out.shape == (8,)
            with np.errstate(over="ignore"):
                p32 = pts.astype(np.float32)
            out = hsr.Homogenizer(spec, extrinsic=T, **opts)(p32)
            assert out.shape == (8,)


@pytest.mark.parametrize("n", [2**40, 257, 2**31, -(2**40)])
def test_out_of_range_threads_name_the_argument(n):
    with pytest.raises(ValueError, match="n_threads"):
        hsr.Homogenizer(hsr.ScanSpec.laser(24), n_threads=n)


@pytest.mark.parametrize(
    "kw,exc",
    [
        (dict(aperture=0.0), ValueError),
        (dict(aperture=-0.1), ValueError),
        (dict(aperture=math.nan), ValueError),
        (dict(aperture="1"), TypeError),
        (dict(min_depth="0.2"), TypeError),
        (dict(mark_unseen="yes"), TypeError),
        (dict(n_threads=1.5), TypeError),
    ],
)
def test_bad_options_name_the_argument(kw, exc):
    with pytest.raises(exc, match=next(iter(kw))):
        hsr.Homogenizer(hsr.ScanSpec.laser(24), **kw)


# ======================================================================================
# the baseline (non-AVX2) kernels: HSR_NO_AVX2 is read once per process, so a subprocess
# ======================================================================================

# The numpy-reference tests above (random clouds, from_depth, footprint, aperture).
_REFERENCE_SUBSET = " or ".join(
    [
        "test_random_clouds_match_reference",
        "test_from_depth_no_footprint_matches_backprojection",
        "test_from_depth_level_cameras_match_reference",
        "test_footprint_matches_numpy_reference",
        "test_aperture_matches_numpy_reference",
        "test_aperture_from_depth_matches_reference",
    ]
)

# Deterministic inputs for both kernels; prints nothing, saves every output to argv[1].
_KERNEL_OUTPUTS = r"""
import math, sys
import numpy as np
import hsr
rng = np.random.default_rng(20240611)
out = {}
specs = [hsr.ScanSpec.from_fov(90), hsr.ScanSpec.laser(360, 0.05, 6.0), hsr.ScanSpec(3.0, 4.0, 0.2, 0.2, 3.0)]
R = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
T = np.eye(4); T[:3, :3] = R; T[:3, 3] = [0.05, 0.0, 0.2]
for i, spec in enumerate(specs):
    for dt in (np.float32, np.float64):
        p = rng.uniform(-4, 4, (5003, 3)).astype(dt)
        p[rng.random(5003) < 0.05] = np.nan
        out[f"cloud{i}{dt.__name__}"] = hsr.homogenize(p, spec)
        out[f"cloud_h{i}{dt.__name__}"] = hsr.homogenize(p, spec, min_height=-0.5, max_height=1.0)
        out[f"cloud_t{i}{dt.__name__}"] = hsr.homogenize(p @ R, spec, extrinsic=T, min_height=-1, max_height=1)
    depth = rng.uniform(0.2, 5.0, (48, 64)).astype(np.float32)
    depth[rng.random(depth.shape) < 0.05] = 0.0
    for fp in (False, True):
        for ap in (None, 0.02):
            h = hsr.Homogenizer(spec, extrinsic=T, min_height=-1.0, max_height=1.0, aperture=ap)
            out[f"depth{i}{fp}{ap}"] = h.from_depth(depth, 40.0, 40.0, 31.5, 23.5, footprint=fp)
            u16 = (depth * 1000).astype(np.uint16)
            out[f"u16{i}{fp}{ap}"] = h.from_depth(u16, 40.0, 40.0, 31.5, 23.5, 0.001, footprint=fp)
np.savez(sys.argv[1], **out)
"""


@pytest.mark.skipif(os.environ.get("HSR_NO_AVX2") is not None, reason="already the baseline run")
def test_baseline_kernel_passes_the_reference_tests():
    """The numpy-reference subset of this file, rerun with HSR_NO_AVX2=1 (the baseline kernels)."""
    r = subprocess.run(
        [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", __file__, "-k", _REFERENCE_SUBSET],
        env={**os.environ, "HSR_NO_AVX2": "1"},
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert r.returncode == 0, r.stdout[-4000:] + r.stderr[-2000:]
    tail = r.stdout.strip().splitlines()[-1]
    assert " passed" in tail and "failed" not in tail and "error" not in tail, tail
    assert int(tail.split(" passed")[0].split()[-1]) >= 300, tail  # the subset ran, not nothing


@pytest.mark.skipif(os.environ.get("HSR_NO_AVX2") is not None, reason="already the baseline run")
def test_baseline_and_avx2_kernels_are_bit_identical(tmp_path):
    """Both builds compute the same values (no FMA contraction): identical float32 bits."""
    paths = {}
    for name, extra in (("default", {}), ("baseline", {"HSR_NO_AVX2": "1"})):
        paths[name] = tmp_path / f"{name}.npz"
        env = {k: v for k, v in os.environ.items() if k != "HSR_NO_AVX2"}
        r = subprocess.run(
            [sys.executable, "-c", _KERNEL_OUTPUTS, str(paths[name])],
            env={**env, **extra},
            capture_output=True,
            text=True,
            timeout=300,
        )
        assert r.returncode == 0, r.stderr[-4000:]
    a, b = np.load(paths["default"]), np.load(paths["baseline"])
    assert sorted(a.files) == sorted(b.files) and len(a.files) == 42
    n_finite = 0
    for k in a.files:
        assert a[k].dtype == np.float32 and a[k].shape == b[k].shape, k
        np.testing.assert_array_equal(a[k].view(np.uint32), b[k].view(np.uint32), err_msg=k)
        n_finite += int(np.isfinite(a[k]).sum())
    assert n_finite > 1000
