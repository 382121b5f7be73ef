"""Tests for hsr.PaperLayout and hsr.AlignedLayout (paper Section III-B, eqs. 8-15, Table 1).

Expected values are computed here in closed form from the paper's equations as the library
documents its reading of them (docs/method.md, cpp/src/layout.cpp), never read back from the
library:

  camera beams (eqs. 2-4, theta < 360):  N = round(theta/15) + 2,
      inc = theta_rad / (N - 1),  a_i = theta_rad/2 + 0.1 - (N - 1 - i) * inc
  360 (eqs. 5-7): 24 beams from -pi at 2*pi/24
  sort (eq. 8 as Table 1 reads it): X[N//2 .. N-1] -> slots 0 .. ; X[0 .. N//2-1] end at the
      last slot; Gamma = 2*pi - (a_{N-1} - a_0); xi = Gamma / (N_u + 1); unknown slot j
      (j = 0 .. N_u-1) at a_{N-1} + (j + 1) * xi
  aligned: slot k at k * 2*pi/n_total (wrapped to (-pi, pi]); known = |slot angle| <= FOV/2.

(Eq. 8 as *printed* starts Y with X[-1], the leftmost beam, which would run the slots
clockwise; Table 1 and Fig. 2 put the beam just left of the front first. The tests follow
Table 1, as the library's contract does.)
"""

import math

import hsr
import numpy as np
import pytest
from hsr.layout import make_layout
from hypothesis import given, settings
from hypothesis import strategies as st

TWO_PI = 2.0 * math.pi

# Table 1: known slot positions per camera FOV (24 slots).
TABLE1 = {
    90: list(range(0, 4)) + list(range(20, 24)),
    120: list(range(0, 5)) + list(range(19, 24)),
    150: list(range(0, 6)) + list(range(18, 24)),
    180: list(range(0, 7)) + list(range(17, 24)),
    360: list(range(24)),
}
TABLE1_N = {90: (8, 16), 120: (10, 14), 150: (12, 12), 180: (14, 10), 360: (24, 0)}


def wrap(a):
    a = np.asarray(a, dtype=np.float64)
    w = np.remainder(a + math.pi, TWO_PI) - math.pi
    return np.where(w <= -math.pi, w + TWO_PI, w)


def ang_close(a, b, tol=1e-9):
    """Equal as angles (modulo 2*pi)."""
    return np.all(np.abs(wrap(np.asarray(a) - np.asarray(b))) <= tol)


def paper_beams(fov):
    """The camera's beam angles, eqs. (2)-(7) with the library's documented readings."""
    if fov == 360:
        return -math.pi + np.arange(24) * (TWO_PI / 24)
    n = int(math.floor(fov / 15.0 + 0.5)) + 2
    th = math.radians(fov)
    inc = th / (n - 1)
    beams = th / 2 + 0.1 - (n - 1 - np.arange(n)) * inc
    # ScanSpec never lets beams overlap a full turn (docs/method.md): e.g. 346 deg gives
    # N = 25 beams of 14.42 deg by eq. (4), which would overlap; the spec keeps the first 24.
    return beams[: min(n, int(math.floor(TWO_PI / inc + 1e-9)))]


def paper_slot_of_beam(n, n_total):
    n_right = n // 2
    return np.array([n_total - n_right + i if i < n_right else i - n_right for i in range(n)])


def ccw_offsets(angles):
    """Counter-clockwise distance of every slot from slot 0."""
    d = np.remainder(np.asarray(angles) - angles[0], TWO_PI)
    return d


# ======================================================================================
# Table 1 and the paper layout
# ======================================================================================


@pytest.mark.parametrize("fov", sorted(TABLE1))
def test_table1_known_slots(fov):
    L = hsr.PaperLayout(fov)
    assert L.n_total == 24
    assert L.known_slots.tolist() == TABLE1[fov]
    assert L.unknown_slots.tolist() == sorted(set(range(24)) - set(TABLE1[fov]))
    n, n_u = TABLE1_N[fov]
    assert L.scan_spec.n_beams == n
    assert len(L.unknown_slots) == n_u
    assert L.c_x == pytest.approx(n / 2 - 1)  # eq. (11)


@pytest.mark.parametrize("fov", [90, 120, 150, 180])
@pytest.mark.parametrize("n_total", [24, 30, 48])
def test_paper_slot_of_beam_and_known_angles(fov, n_total):
    L = hsr.PaperLayout(fov, n_total)
    a = paper_beams(fov)
    n = len(a)
    assert L.scan_spec.n_beams == n
    np.testing.assert_allclose(L.scan_spec.angles(), a, atol=1e-12)
    expect = paper_slot_of_beam(n, n_total)
    assert L.slot_of_beam.tolist() == expect.tolist()
    # the known slots hold the angles of the beams they hold
    assert ang_close(L.slot_angles[expect], a, 1e-12)
    # the left half starts just left of the front, the right half ends just right of it
    assert 0.0 < L.slot_angles[0] < TWO_PI / 24
    assert -TWO_PI / 24 < L.slot_angles[n_total - 1] < 0.0


@pytest.mark.parametrize("fov", [90, 120, 150, 180])
@pytest.mark.parametrize("n_total", [24, 36])
def test_paper_unknown_angles_gamma_xi(fov, n_total):
    L = hsr.PaperLayout(fov, n_total)
    a = paper_beams(fov)
    n = len(a)
    n_u = n_total - n
    gamma = TWO_PI - (a[-1] - a[0])
    assert gamma == pytest.approx(TWO_PI - math.radians(fov), abs=1e-12)  # the beams span fov
    assert L.gamma == pytest.approx(gamma, abs=1e-12)
    xi = gamma / (n_u + 1)
    assert L.xi == pytest.approx(xi, abs=1e-12)
    n_left = n - n // 2
    slots = np.arange(n_left, n_left + n_u)
    assert L.unknown_slots.tolist() == slots.tolist()
    expect = a[-1] + (np.arange(n_u) + 1) * xi
    assert ang_close(L.slot_angles[slots], expect, 1e-12)
    # strictly inside the unseen gap, evenly spaced, with a gap of xi to the known beams too
    off = np.remainder(L.slot_angles[slots] - a[-1], TWO_PI)
    assert np.all(off > 0) and np.all(off < gamma)
    np.testing.assert_allclose(np.diff(off), xi, atol=1e-12)
    assert np.remainder(a[0] - L.slot_angles[slots[-1]], TWO_PI) == pytest.approx(xi, abs=1e-12)


def test_paper_360():
    L = hsr.PaperLayout(360)
    spec = L.scan_spec
    assert spec.n_beams == 24
    assert spec.angle_min == pytest.approx(-math.pi, abs=1e-15)
    assert spec.angle_increment == pytest.approx(TWO_PI / 24, abs=1e-15)
    assert L.slot_of_beam.tolist() == [(i - 12) % 24 for i in range(24)]
    assert L.slot_of_beam[12] == 0
    assert L.known_slots.tolist() == list(range(24)) and L.unknown_slots.size == 0
    assert ang_close(L.slot_angles, np.arange(24) * TWO_PI / 24, 1e-12)
    assert L.slot_angles[12] == pytest.approx(math.pi)  # (-pi, pi]: the back is +pi
    assert L.gamma == 0.0


# ======================================================================================
# the aligned layout
# ======================================================================================


@pytest.mark.parametrize("fov", [90, 100, 120, 150, 180, 200, 270, 359, 360])
@pytest.mark.parametrize("n_total", [24, 36, 16])
def test_aligned_layout(fov, n_total):
    L = hsr.AlignedLayout(fov, n_total)
    inc = TWO_PI / n_total
    k = np.arange(n_total)
    assert ang_close(L.slot_angles, k * inc, 1e-12)
    assert np.all(L.slot_angles > -math.pi) and np.all(L.slot_angles <= math.pi)
    half = math.radians(fov) / 2
    known = [int(s) for s in k if abs(float(wrap(s * inc))) <= half + 1e-9]
    if fov == 360:
        known = list(range(n_total))
    assert L.known_slots.tolist() == known
    assert L.unknown_slots.tolist() == [int(s) for s in k if s not in known]
    # the beams are the laser's own: on the k * inc grid, each exactly at its slot's angle
    beams = L.scan_spec.angles()
    assert L.scan_spec.n_beams == len(known)
    assert L.scan_spec.angle_increment == pytest.approx(inc, abs=1e-15)
    assert np.all(np.abs(beams / inc - np.round(beams / inc)) < 1e-9)
    assert ang_close(L.slot_angles[L.slot_of_beam], beams, 1e-12)
    assert sorted(L.slot_of_beam.tolist()) == known


@pytest.mark.parametrize("fov", [90, 120, 150, 180])
def test_aligned_gamma_xi(fov):
    L = hsr.AlignedLayout(fov)
    # multiples of 30 degrees: the edge beams sit at +-fov/2, so the beams span the fov
    assert L.gamma == pytest.approx(TWO_PI - math.radians(fov), abs=1e-12)
    assert L.xi == pytest.approx(TWO_PI / 24, abs=1e-15)


@pytest.mark.parametrize("fov", [90, 180, 360])
def test_aligned_sort_is_identity_on_the_laser(fov):
    """A laser scan at the 24 slot angles, restricted to the camera's beams, sorts back."""
    L = hsr.AlignedLayout(fov)
    laser = (1.0 + np.arange(24) / 10.0).astype(np.float32)  # laser[k] at k * 15 deg
    beam_slot = np.round(wrap(L.scan_spec.angles()) / (TWO_PI / 24)).astype(int) % 24
    y = L.sort(laser[beam_slot])
    known = L.known_slots
    np.testing.assert_array_equal(y[known], laser[known])
    assert np.all(np.isnan(np.delete(y, known)))


# ======================================================================================
# slot order and sort
# ======================================================================================

LAYOUTS = [("paper", f) for f in (90, 120, 150, 180, 360)] + [("aligned", f) for f in (90, 120, 150, 180, 360)]


def make(kind, fov, n_total=24):
    return (hsr.PaperLayout if kind == "paper" else hsr.AlignedLayout)(fov, n_total)


@pytest.mark.parametrize("kind,fov", LAYOUTS)
def test_slot_order_counter_clockwise(kind, fov):
    L = make(kind, fov)
    a = L.slot_angles
    assert a.shape == (24,) and a.dtype == np.float64
    assert np.all(a > -math.pi) and np.all(a <= math.pi)
    off = ccw_offsets(a)
    assert np.all(np.diff(off) > 0), "slots must go counter-clockwise"
    assert off[-1] < TWO_PI
    # slot 0 at or just left of the front, the last slot just right of it
    assert 0.0 <= a[0] < TWO_PI / 24
    assert -TWO_PI / 24 - 1e-12 <= a[-1] < 0.0


@pytest.mark.parametrize("kind,fov", LAYOUTS)
def test_sort_places_beams(kind, fov):
    L = make(kind, fov)
    n = L.scan_spec.n_beams
    rng = np.random.default_rng(fov)
    x = rng.uniform(0.1, 4.0, n).astype(np.float32)
    x[0] = np.inf  # REP-117 values pass through sort untouched
    y = L.sort(x)
    assert y.shape == (24,) and y.dtype == np.float32
    sob = L.slot_of_beam
    assert len(set(sob.tolist())) == n, "slot_of_beam must be one-to-one"
    assert sorted(sob.tolist()) == L.known_slots.tolist()
    np.testing.assert_array_equal(y[sob], x)
    assert np.all(np.isnan(y[L.unknown_slots]))
    # the slot a beam lands in has that beam's angle
    assert ang_close(L.slot_angles[sob], L.scan_spec.angles(), 1e-12)
    # float64 input is accepted (converted), strided input too
    np.testing.assert_array_equal(L.sort(x.astype(np.float64)), y)
    big = np.repeat(x, 2)
    np.testing.assert_array_equal(L.sort(big[::2]), y)


def test_sort_bad_input():
    L = hsr.PaperLayout(90)
    with pytest.raises(ValueError):
        L.sort(np.zeros(7, np.float32))
    with pytest.raises(ValueError):
        L.sort(np.zeros((8, 1), np.float32))
    with pytest.raises(ValueError):
        L.sort(np.zeros(24, np.float32))
    with pytest.raises(TypeError):
        L.sort(np.zeros(8, np.int32))
    with pytest.raises(TypeError):
        L.sort([1.0] * 8)


# ======================================================================================
# errors
# ======================================================================================


@pytest.mark.parametrize("cls", [hsr.PaperLayout, hsr.AlignedLayout])
@pytest.mark.parametrize("fov", [0.0, -15.0, 360.5, 720.0, math.nan, math.inf, -math.inf])
def test_bad_fov(cls, fov):
    with pytest.raises(ValueError):
        cls(fov)


@pytest.mark.parametrize("cls", [hsr.PaperLayout, hsr.AlignedLayout])
@pytest.mark.parametrize("n_total", [1, 0, -24])
def test_bad_n_total(cls, n_total):
    with pytest.raises(ValueError):
        cls(90, n_total)


def test_paper_too_many_beams():
    with pytest.raises(ValueError):
        hsr.PaperLayout(180, 13)  # 14 beams do not fit in 13 slots
    with pytest.raises(ValueError):
        hsr.PaperLayout(345)  # eq. (4): 25 beams > 24
    hsr.PaperLayout(180, 14)  # exactly fits: no unknown slot


def test_bad_types():
    with pytest.raises(TypeError):
        hsr.PaperLayout(None)
    with pytest.raises(TypeError):
        hsr.AlignedLayout(90, None)


@pytest.mark.parametrize("cls", [hsr.PaperLayout, hsr.AlignedLayout])
def test_bad_argument_types_name_the_argument(cls):
    # 24.7 slots used to become 24; "90" and True used to be accepted.
    with pytest.raises(TypeError, match="n_total"):
        cls(90, 24.7)
    with pytest.raises(TypeError, match="fov_deg"):
        cls("90")
    with pytest.raises(TypeError, match="fov_deg"):
        cls(True)
    with pytest.raises(TypeError, match="n_total"):
        cls(90, True)
    with pytest.raises(TypeError, match="range_max"):
        cls(90, range_max="5")
    with pytest.raises(ValueError, match="n_total"):
        cls(90, 2**40)  # beyond a C++ int: a ValueError, not pybind11's signature dump
    with pytest.raises(ValueError, match="n_total"):
        cls(90, 2000)
    cls(90, np.int64(24))  # numpy integers are ints


# ======================================================================================
# the planner spec: slot count and range band, owned by the layout
# ======================================================================================


def test_planner_spec_defaults_are_the_papers():
    # The paper's planner: a TurtleBot3 LDS-01, 24 slots, 0.12-3.5 m (Section V).
    p = hsr.PlannerSpec()
    assert (p.n_total, p.range_min, p.range_max) == (24, 0.12, 3.5)
    assert hsr.PlannerSpec(30, 0.2, 5.0) == hsr.PlannerSpec(n_total=30, range_min=0.2, range_max=5.0)
    assert hsr.PlannerSpec(30, 0.2, 5.0) != p
    assert hash(hsr.PlannerSpec()) == hash(p)
    with pytest.raises(AttributeError):
        p.range_max = 5.0  # immutable: a layout's band cannot drift from its ScanSpec's
    for bad in (
        dict(range_min=-0.1),
        dict(range_min=3.5),
        dict(range_max=math.inf),
        dict(range_max=math.nan),
        dict(n_total=1),
    ):
        with pytest.raises(ValueError, match=next(iter(bad))):
            hsr.PlannerSpec(**bad)
    with pytest.raises(TypeError, match="n_total"):
        hsr.PlannerSpec(n_total=24.0)


@pytest.mark.parametrize("cls", [hsr.PaperLayout, hsr.AlignedLayout])
@pytest.mark.parametrize("fov", [90, 180, 360])
def test_layout_band_flows_into_its_scan_spec(cls, fov):
    L = cls(fov, 24, range_min=0.2, range_max=5.0)
    assert (L.range_min, L.range_max, L.n_total) == (0.2, 5.0, 24)
    assert L.planner == hsr.PlannerSpec(24, 0.2, 5.0)
    assert (L.scan_spec.range_min, L.scan_spec.range_max) == (0.2, 5.0)
    # the angles do not depend on the band
    np.testing.assert_array_equal(L.scan_spec.angles(), cls(fov).scan_spec.angles())
    D = cls(fov)
    assert (D.range_min, D.range_max) == (0.12, 3.5)
    assert (D.scan_spec.range_min, D.scan_spec.range_max) == (0.12, 3.5)
    assert "range_max=5" in repr(L)


def _hits(L, r):
    """A cloud in the robot frame: one point at range r on each beam centre of L's camera."""
    a = L.scan_spec.angles()
    return np.stack([r * np.cos(a), r * np.sin(a), np.zeros_like(a)], axis=1)


@pytest.mark.parametrize("layout", ["paper", "aligned"])
@pytest.mark.parametrize("estimator", ["paper", "reproject"])
def test_range_max_5_keeps_a_hit_at_4m(layout, estimator):
    """The bug of issue 13: the layout built its ScanSpec with the default band (3.5 m) while
    the estimator got range_max 5; the homogenizer dropped a hit at 4 m (+inf) and the
    estimator read it as 5 m. Through Pipeline the hit now reads 4 m, a hit at 6 m (beyond the
    band: no return) reads 5 m, and with the default band the 4 m hit reads 3.5 m. Whole-bin
    beams, nothing marked: every known slot is then measured (the paper layout's last beam is
    mostly outside a 90-degree view, which mark_unseen would hand to the estimator)."""
    bins = dict(aperture=None, mark_unseen=False)
    p = hsr.Pipeline.camera(90, layout=layout, estimator=estimator, range_max=5.0, **bins)
    assert p.layout.range_max == 5.0 and p.layout.scan_spec.range_max == 5.0
    assert p.estimator.range_max == 5.0
    known = p.layout.known_slots
    out, src = p(_hits(p.layout, 4.0), 0.0, 0.0, 0.0)
    np.testing.assert_array_equal(out[known], np.float32(4.0))
    assert np.all(src[known] == hsr.Source.MEASURED)
    assert np.all(out <= 5.0)
    out, src = p(_hits(p.layout, 6.0), 0.0, 0.0, 0.0)
    np.testing.assert_array_equal(out[known], np.float32(5.0))
    assert np.all(src[known] == hsr.Source.MEASURED)
    d = hsr.Pipeline.camera(90, layout=layout, estimator=estimator, **bins)
    out, _ = d(_hits(d.layout, 4.0), 0.0, 0.0, 0.0)
    np.testing.assert_array_equal(out[d.layout.known_slots], np.float32(3.5))
    # the same through a layout built with the band and Pipeline's own constructor
    L = make_layout(layout, 90, range_max=5.0)
    q = hsr.Pipeline(L, estimator=estimator, **bins)
    out, _ = q(_hits(L, 4.0), 0.0, 0.0, 0.0)
    np.testing.assert_array_equal(out[known], np.float32(4.0))


def test_a_band_beyond_float32_is_refused():
    # the outputs are float32: a band near float's limit overflowed to inf, and the
    # interpolating estimators turned inf - inf into NaN slots (found by fuzz_estimator)
    for cls in (hsr.PaperLayout, hsr.AlignedLayout):
        with pytest.raises(ValueError, match="range_max must be <= 1e6"):
            cls(90, range_min=3.36e94, range_max=1.19e103)
        with pytest.raises(ValueError, match="range_max"):
            cls(90, range_max=2e6)
        assert cls(90, range_max=1e6).range_max == 1e6


def test_estimator_band_comes_from_the_layout():
    L = hsr.PaperLayout(90, range_min=0.3, range_max=5.0)
    e = hsr.Estimator(L)
    assert (e.range_min, e.range_max) == (0.3, 5.0)
    hsr.Estimator(L, range_min=0.3, range_max=5.0)  # agreeing explicit values are fine
    with pytest.raises(ValueError, match="range_max"):
        hsr.Estimator(L, range_max=3.5)
    with pytest.raises(ValueError, match="range_min"):
        hsr.Estimator(L, range_min=0.12)
    with pytest.raises(ValueError, match="range_max"):
        hsr.Pipeline(L, range_max=3.5)
    # every output lies in the layout's band
    y = L.sort(np.array([0.01, 4.5, np.inf, 9.0, 0.2, 1.0, 2.0, 3.0], np.float32))
    out, _ = e.step(y, 0.0, 0.0, 0.0)
    assert np.all(out >= np.float32(0.3)) and np.all(out <= np.float32(5.0))
    np.testing.assert_array_equal(out[L.slot_of_beam], np.float32([0.3, 4.5, 5.0, 5.0, 0.3, 1.0, 2.0, 3.0]))


# ======================================================================================
# properties over random FOVs and slot counts
# ======================================================================================


@settings(deadline=None, max_examples=150)
@given(fov=st.floats(0.5, 360.0), n_total=st.integers(2, 64), aligned=st.booleans())
def test_layout_invariants(fov, n_total, aligned):
    if aligned:
        L = hsr.AlignedLayout(fov, n_total)
    else:
        n = n_total if fov == 360 else len(paper_beams(fov))
        if n > n_total:
            with pytest.raises(ValueError):
                hsr.PaperLayout(fov, n_total)
            return
        L = hsr.PaperLayout(fov, n_total)
        assert L.scan_spec.n_beams == n
        if fov < 360:
            np.testing.assert_allclose(L.scan_spec.angles(), paper_beams(fov), atol=1e-12)
            assert L.slot_of_beam.tolist() == paper_slot_of_beam(n, n_total).tolist()
            n_u = n_total - n
            if n_u:
                a = L.scan_spec.angles()
                gamma = TWO_PI - (a[-1] - a[0])
                assert L.gamma == pytest.approx(gamma, abs=1e-12)
                assert L.xi == pytest.approx(gamma / (n_u + 1), abs=1e-12)
                off = np.remainder(L.slot_angles[L.unknown_slots] - a[-1], TWO_PI)
                np.testing.assert_allclose(off, (np.arange(n_u) + 1) * gamma / (n_u + 1), atol=1e-9)
    a = L.slot_angles
    assert L.n_total == n_total and a.shape == (n_total,)
    assert np.all(np.isfinite(a)) and np.all(a > -math.pi) and np.all(a <= math.pi)
    off = ccw_offsets(a)
    assert np.all(np.diff(off) > 0) and off[-1] < TWO_PI
    known, unknown = L.known_slots.tolist(), L.unknown_slots.tolist()
    assert sorted(known + unknown) == list(range(n_total))
    assert known == sorted(known) and unknown == sorted(unknown)
    assert sorted(L.slot_of_beam.tolist()) == known
    assert ang_close(a[L.slot_of_beam], L.scan_spec.angles(), 1e-9)
    if aligned:
        half = math.radians(fov) / 2
        inc = TWO_PI / n_total
        assert ang_close(a, np.arange(n_total) * inc, 1e-12)
        for s in range(n_total):
            inside = abs(float(wrap(s * inc))) <= half
            # a slot within 1e-9 rad of the edge may go either way
            if abs(abs(float(wrap(s * inc))) - half) > 1e-9 and fov < 360:
                assert (s in known) == inside
