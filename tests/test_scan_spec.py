"""Tests for hsr.ScanSpec: construction, beam counting, the paper's eqs (2)-(7) and Table 1.

Every expected value here is computed in the test from the written contract
(docs/method.md and the paper), never from the library's own output.
"""

import copy
import math
import pickle

import hsr
import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

TWO_PI = 2.0 * math.pi


def expected_n_beams(angle_min, angle_max, inc):
    """n_beams = min(floor(span/inc + 1e-9) + 1, floor(2*pi/inc + 1e-9)): beams never
    overlap a full turn."""
    by_span = math.floor((angle_max - angle_min) / inc + 1e-9) + 1
    by_turn = math.floor(TWO_PI / inc + 1e-9)
    return min(by_span, by_turn)


def near_integer(x, tol=1e-6):
    return abs(x - round(x)) < tol


def fields(s):
    return (s.angle_min, s.angle_max, s.angle_increment, s.range_min, s.range_max)


# --------------------------------------------------------------------------------------
# construction, attributes, defaults
# --------------------------------------------------------------------------------------


def test_defaults_and_attributes():
    s = hsr.ScanSpec(-0.5, 0.5, 0.1)
    assert s.angle_min == -0.5
    assert s.angle_max == 0.5
    assert s.angle_increment == 0.1
    assert s.range_min == 0.12
    assert s.range_max == 3.5
    assert isinstance(s.n_beams, int)
    assert s.n_beams == 11
    assert isinstance(s.full_circle, bool)
    assert s.full_circle is False


def test_keyword_ranges():
    s = hsr.ScanSpec(-1.0, 1.0, 0.25, range_min=0.0, range_max=10.0)
    assert s.range_min == 0.0
    assert s.range_max == 10.0
    assert s.n_beams == 9


def test_keyword_arguments():
    s = hsr.ScanSpec(angle_min=-1.0, angle_max=1.0, angle_increment=0.5, range_min=0.2, range_max=4.0)
    assert fields(s) == (-1.0, 1.0, 0.5, 0.2, 4.0)
    assert s.n_beams == 5
    assert hsr.ScanSpec.from_fov(fov_deg=90) == hsr.ScanSpec.from_fov(90)


@pytest.mark.parametrize(
    "name", ["angle_min", "angle_max", "angle_increment", "range_min", "range_max", "n_beams", "full_circle"]
)
def test_attributes_are_read_only(name):
    s = hsr.ScanSpec(-0.5, 0.5, 0.1)
    before = getattr(s, name)
    with pytest.raises(AttributeError):
        setattr(s, name, 1)
    assert getattr(s, name) == before


@pytest.mark.parametrize(
    "amin, amax, inc, n",
    [
        (-0.5, 0.5, 0.1, 11),
        (0.0, 0.0, 0.1, 1),  # a single beam
        (0.0, 0.95, 0.1, 10),  # span not a multiple of inc: floor
        (0.0, 0.25, 0.1, 3),
        (3.0, 4.0, 0.2, 6),  # straddles +-pi
        (-4.0, -3.0, 0.25, 5),
        (-math.pi, math.pi, TWO_PI / 24, 24),  # not 25: the last beam would overlap the first
        (0.0, TWO_PI, TWO_PI / 24, 24),
        (-math.pi, math.pi - TWO_PI / 24, TWO_PI / 24, 24),
        (0.0, TWO_PI, 1.0, 6),  # 7 by span, 6 by turn
        (0.0, TWO_PI - 0.3, 0.3, 20),
        (1.0, 1.0 + 6 * TWO_PI / 7, TWO_PI / 7, 7),
    ],
)
def test_n_beams_examples(amin, amax, inc, n):
    s = hsr.ScanSpec(amin, amax, inc)
    assert s.n_beams == n
    assert s.n_beams == expected_n_beams(amin, amax, inc)


@pytest.mark.parametrize(
    "amin, amax, inc, full",
    [
        (-math.pi, math.pi, TWO_PI / 24, True),
        (0.0, TWO_PI, TWO_PI / 24, True),
        (-math.pi, math.pi - TWO_PI / 24, TWO_PI / 24, True),
        (1.0, 1.0 + 6 * TWO_PI / 7, TWO_PI / 7, True),
        (0.0, 0.0, TWO_PI, True),  # one beam covering everything
        (-0.5, 0.5, 0.1, False),
        (0.0, TWO_PI - 0.3, 0.3, False),  # 20 * 0.3 = 6 < 2*pi
        (0.0, TWO_PI, 1.0, False),  # 6 beams of 1 rad leave a gap
        (-math.pi, math.pi - 2 * TWO_PI / 24, TWO_PI / 24, False),  # 23 of 24
    ],
)
def test_full_circle_examples(amin, amax, inc, full):
    assert hsr.ScanSpec(amin, amax, inc).full_circle is full


@pytest.mark.parametrize("m", [1, 2, 3, 7, 24, 100, 360, 1000])
@pytest.mark.parametrize("start", [0.0, -math.pi, 1.234, -5.0])
def test_full_turn_of_m_beams(m, start):
    inc = TWO_PI / m
    for amax in (start + TWO_PI, start + (m - 1) * inc):
        s = hsr.ScanSpec(start, amax, inc)
        assert s.n_beams == m
        assert s.full_circle is True
    if m >= 3:
        s = hsr.ScanSpec(start, start + (m - 2) * inc, inc)
        assert s.n_beams == m - 1
        assert s.full_circle is False


@settings(max_examples=200, deadline=None)
@given(
    amin=st.floats(-10.0, 10.0),
    frac=st.floats(0.0, 1.0),
    inc=st.floats(1e-3, 0.999 * TWO_PI),
)
def test_n_beams_property(amin, frac, inc):
    span = frac * TWO_PI
    amax = amin + span
    span = amax - amin  # what the library sees
    assume(not near_integer(span / inc) and not near_integer(TWO_PI / inc))
    s = hsr.ScanSpec(amin, amax, inc)
    n = expected_n_beams(amin, amax, inc)
    assert s.n_beams == n
    # beams never overlap a full turn
    assert s.n_beams * inc <= TWO_PI + 1e-9
    total = n * inc
    if total < TWO_PI - 1e-6:
        assert s.full_circle is False
    elif total > TWO_PI - 1e-12 * inc:
        assert s.full_circle is True
    a = s.angles()
    assert isinstance(a, np.ndarray)
    assert a.dtype == np.float64
    assert a.shape == (n,)
    np.testing.assert_allclose(a, amin + np.arange(n) * inc, rtol=0, atol=1e-12)


def test_angles_values():
    s = hsr.ScanSpec(-0.5, 0.5, 0.1)
    a = s.angles()
    assert a.dtype == np.float64 and a.shape == (11,)
    np.testing.assert_allclose(a, -0.5 + 0.1 * np.arange(11), rtol=0, atol=1e-15)
    s = hsr.ScanSpec(-math.pi, math.pi, TWO_PI / 24)
    a = s.angles()
    assert a.shape == (24,)
    np.testing.assert_allclose(a, -math.pi + np.arange(24) * TWO_PI / 24, rtol=0, atol=1e-14)
    assert a[-1] < math.pi - 0.1  # the duplicate beam at +pi is not there


# --------------------------------------------------------------------------------------
# validation
# --------------------------------------------------------------------------------------

NAN, INF = float("nan"), float("inf")


_SPAN = r"^angle_max - angle_min must be <= 2\*pi"


@pytest.mark.parametrize(
    "args,match",
    [
        ((NAN, 0.5, 0.1), r"^angle_min must be finite, got nan"),
        ((-0.5, NAN, 0.1), r"^angle_max must be finite, got nan"),
        ((-0.5, 0.5, NAN), r"^angle_increment must be finite, got nan"),
        ((-INF, 0.5, 0.1), r"^angle_min must be finite, got -inf"),
        ((-0.5, INF, 0.1), r"^angle_max must be finite, got inf"),
        ((-0.5, 0.5, INF), r"^angle_increment must be finite, got inf"),
        ((-0.5, 0.5, 0.1, NAN, 3.5), r"^range_min must be finite, got nan"),
        ((-0.5, 0.5, 0.1, 0.12, NAN), r"^range_max must be finite, got nan"),
        ((-0.5, 0.5, 0.1, 0.12, INF), r"^range_max must be finite, got inf"),
        ((-0.5, 0.5, 0.1, -INF, 3.5), r"^range_min must be finite, got -inf"),
        ((-0.5, 0.5, 0.0), r"^angle_increment must be > 0"),  # inc <= 0
        ((-0.5, 0.5, -0.1), r"^angle_increment must be > 0"),
        ((-0.5, 0.5, -0.0), r"^angle_increment must be > 0"),
        ((0.5, -0.5, 0.1), r"^angle_max must be >= angle_min"),  # angle_max < angle_min
        ((0.0, -1e-6, 0.1), r"^angle_max must be >= angle_min"),
        ((-math.pi, math.pi + 1e-6, 0.1), _SPAN),  # span > 2*pi
        ((0.0, 7.0, 0.1), _SPAN),
        ((0.0, 100.0, 1.0), _SPAN),
        ((-0.5, 0.5, 0.1, -0.01, 3.5), r"^range_min must be >= 0"),  # range_min < 0
        ((-0.5, 0.5, 0.1, 1.0, 1.0), r"^range_min must be < range_max"),  # range_min >= range_max
        ((-0.5, 0.5, 0.1, 2.0, 1.0), r"^range_min must be < range_max"),
    ],
)
def test_invalid_spec_raises(args, match):
    with pytest.raises(ValueError, match=match):
        hsr.ScanSpec(*args)


@pytest.mark.parametrize(
    "args",
    [
        (-math.pi, math.pi, 0.1),  # span exactly 2*pi is allowed
        (0.0, TWO_PI, TWO_PI / 24),
        (0.0, 0.0, 0.1),  # a single beam
        (-0.5, 0.5, 0.1, 0.0, 3.5),  # range_min 0 is allowed
        (-0.5, 0.5, 0.1, 0.0, 1e-9),
    ],
)
def test_valid_edge_specs(args):
    s = hsr.ScanSpec(*args)
    assert s.n_beams == expected_n_beams(*args[:3])


# --------------------------------------------------------------------------------------
# equality, pickling, repr
# --------------------------------------------------------------------------------------


def test_equality_compares_all_fields():
    base = (-0.5, 0.5, 0.1, 0.12, 3.5)
    a = hsr.ScanSpec(*base)
    assert a == hsr.ScanSpec(*base)
    assert not (a != hsr.ScanSpec(*base))
    for i, delta in enumerate([0.01, 0.01, 0.001, 0.01, 0.01]):
        other = list(base)
        other[i] += delta
        b = hsr.ScanSpec(*other)
        assert a != b, f"field {i} ignored by =="
        assert not (a == b)


def test_equality_with_other_types():
    a = hsr.ScanSpec(-0.5, 0.5, 0.1)
    assert not (a == "spec")
    assert a != 3
    assert a != None  # noqa: E711


@pytest.mark.parametrize(
    "make",
    [
        lambda: hsr.ScanSpec(-0.5, 0.5, 0.1, 0.2, 4.0),
        lambda: hsr.ScanSpec.from_fov(90),
        lambda: hsr.ScanSpec.from_fov(360, range_max=8.0),
        lambda: hsr.ScanSpec.laser(24),
        lambda: hsr.ScanSpec(3.0, 4.0, 0.2),
    ],
)
def test_pickle_and_copy_round_trip(make):
    s = make()
    for t in (
        pickle.loads(pickle.dumps(s)),
        pickle.loads(pickle.dumps(s, protocol=pickle.HIGHEST_PROTOCOL)),
        copy.copy(s),
        copy.deepcopy(s),
    ):
        assert isinstance(t, hsr.ScanSpec)
        assert t == s
        assert fields(t) == fields(s)
        assert t.n_beams == s.n_beams
        assert t.full_circle == s.full_circle


@pytest.mark.parametrize(
    "make",
    [
        lambda: hsr.ScanSpec(-0.5, 0.5, 0.1),
        lambda: hsr.ScanSpec(-0.5, 0.5, 0.1, 0.2, 4.0),
        lambda: hsr.ScanSpec.from_fov(90),
        lambda: hsr.ScanSpec.laser(24),
    ],
)
def test_repr(make):
    """repr names every field with 17 significant digits (printf %.17g), so it evaluates back
    to an equal spec."""
    s = make()
    names = ("angle_min", "angle_max", "angle_increment", "range_min", "range_max")
    expected = "ScanSpec(" + ", ".join(f"{n}={getattr(s, n):.17g}" for n in names) + ")"
    assert repr(s) == expected
    back = eval(repr(s), {"ScanSpec": hsr.ScanSpec})
    assert back == s and fields(back) == fields(s)


def test_repr_literal():
    # the format itself, spelled out once (0.1 is not exactly representable: 17 digits show it)
    assert repr(hsr.ScanSpec(-0.5, 0.5, 0.1)) == (
        "ScanSpec(angle_min=-0.5, angle_max=0.5, angle_increment=0.10000000000000001, range_min=0.12, range_max=3.5)"
    )


# --------------------------------------------------------------------------------------
# from_fov: the paper's eqs (2)-(7) and Table 1
# --------------------------------------------------------------------------------------


def fov_equations(fov):
    """Eqs (2)-(4) for fov < 360 (N = fov/15 + 2, exact when fov/15 is an integer, which
    is every configuration the paper uses; otherwise rounded half up), eqs (5)-(7) with
    theta_min = -pi for 360."""
    if fov == 360:
        inc = TWO_PI / 24
        return 24, -math.pi, math.pi - inc, inc
    n = math.floor(fov / 15.0 + 0.5) + 2
    rad = math.radians(fov)
    inc = rad / (n - 1)
    amax = rad / 2 + 0.1
    amin = amax - (n - 1) * inc
    return n, amin, amax, inc


# Table 1 (paper) for the three cameras whose printed values agree with the equations.
TABLE1 = [
    # fov, N, theta_min, theta_max, theta_delta
    (90, 8, -0.68, 0.88, 0.22),
    (120, 10, -0.95, 1.14, 0.23),
    (150, 12, -1.20, 1.40, 0.23),
]


@pytest.mark.parametrize("fov, n, amin, amax, inc", TABLE1)
def test_from_fov_matches_table1(fov, n, amin, amax, inc):
    s = hsr.ScanSpec.from_fov(fov)
    assert s.n_beams == n
    assert s.angle_min == pytest.approx(amin, abs=0.011)
    assert s.angle_max == pytest.approx(amax, abs=0.011)
    assert s.angle_increment == pytest.approx(inc, abs=0.011)
    assert s.full_circle is False
    assert s.range_min == 0.12 and s.range_max == 3.5


def test_from_fov_90_closed_form():
    s = hsr.ScanSpec.from_fov(90)
    assert s.n_beams == 8
    assert s.angle_increment == pytest.approx(math.pi / 14, abs=1e-12)
    assert s.angle_max == pytest.approx(math.pi / 4 + 0.1, abs=1e-12)
    assert s.angle_min == pytest.approx(math.pi / 4 + 0.1 - math.pi / 2, abs=1e-12)


def test_from_fov_180_uses_equations_not_the_printed_table():
    # Table 1 prints -1.45 / 1.65 / 0.23 for 180 degrees; eqs (2)-(4) give these.
    s = hsr.ScanSpec.from_fov(180)
    assert s.n_beams == 14
    assert s.angle_max == pytest.approx(math.pi / 2 + 0.1, abs=1e-12)
    assert s.angle_max == pytest.approx(1.6708, abs=1e-4)
    assert s.angle_min == pytest.approx(-math.pi / 2 + 0.1, abs=1e-12)
    assert s.angle_min == pytest.approx(-1.4708, abs=1e-4)
    assert s.angle_increment == pytest.approx(math.pi / 13, abs=1e-12)
    assert s.full_circle is False


def test_from_fov_360():
    s = hsr.ScanSpec.from_fov(360)
    assert s.n_beams == 24
    assert s.angle_increment == pytest.approx(TWO_PI / 24, abs=1e-12)
    assert s.angle_min == pytest.approx(-math.pi, abs=1e-12)
    assert s.angle_max == pytest.approx(math.pi - TWO_PI / 24, abs=1e-12)
    assert s.full_circle is True
    np.testing.assert_allclose(s.angles(), -math.pi + np.arange(24) * TWO_PI / 24, atol=1e-12)


@pytest.mark.parametrize(
    "fov", [15, 30, 45, 60, 75, 90, 105, 120, 135, 150, 165, 180, 195, 210, 225, 240, 270, 300, 330, 345, 360]
)
def test_from_fov_equations_multiples_of_15(fov):
    n, amin, amax, inc = fov_equations(fov)
    if fov < 360:
        assert n == fov // 15 + 2
    s = hsr.ScanSpec.from_fov(fov)
    assert s.angle_increment == pytest.approx(inc, abs=1e-12)
    assert s.angle_max == pytest.approx(amax, abs=1e-12)
    assert s.angle_min == pytest.approx(amin, abs=1e-12)
    assert s.n_beams == expected_n_beams(amin, amax, inc)
    assert s.n_beams == min(n, math.floor(TWO_PI / inc + 1e-9))
    # the beams are symmetric about +0.1 rad
    assert (s.angle_min + s.angle_max) / 2 == pytest.approx(0.1 if fov < 360 else -TWO_PI / 48, abs=1e-12)


@pytest.mark.parametrize(
    "fov, n", [(7.5, 3), (22.5, 4), (97.5, 9), (1.0, 2), (7.0, 2), (8.0, 3), (100.0, 9), (96.0, 8)]
)
def test_from_fov_rounds_half_up(fov, n):
    s = hsr.ScanSpec.from_fov(fov)
    assert s.n_beams == n
    rad = math.radians(fov)
    assert s.angle_increment == pytest.approx(rad / (n - 1), abs=1e-12)
    assert s.angle_max == pytest.approx(rad / 2 + 0.1, abs=1e-12)


@settings(max_examples=200, deadline=None)
@given(fov=st.floats(0.01, 359.99))
def test_from_fov_property(fov):
    q = fov / 15.0
    frac = q - math.floor(q)
    assume(abs(frac - 0.5) > 1e-9 or frac == 0.5)  # rounding of N well defined
    n, amin, amax, inc = fov_equations(fov)
    assume(not near_integer(TWO_PI / inc))  # the full-turn cap is not ambiguous
    s = hsr.ScanSpec.from_fov(fov)
    assert s.angle_increment == pytest.approx(inc, rel=1e-12)
    assert s.angle_max == pytest.approx(amax, abs=1e-12)
    assert s.angle_min == pytest.approx(amin, abs=1e-11)
    assert s.n_beams == min(n, math.floor(TWO_PI / inc + 1e-9))
    assert s.full_circle is False
    assert s.range_min == 0.12 and s.range_max == 3.5


def test_from_fov_ranges_pass_through():
    s = hsr.ScanSpec.from_fov(120, range_min=0.3, range_max=5.0)
    assert s.range_min == 0.3 and s.range_max == 5.0
    s = hsr.ScanSpec.from_fov(360, 0.2, 6.0)
    assert s.range_min == 0.2 and s.range_max == 6.0


@pytest.mark.parametrize("fov", [0.0, -1.0, -90.0, 360.0001, 361.0, 720.0, NAN, INF, -INF])
def test_from_fov_invalid(fov):
    with pytest.raises(ValueError, match=r"^fov_deg must be finite and in \(0, 360\], got "):
        hsr.ScanSpec.from_fov(fov)


def test_from_fov_invalid_ranges():
    with pytest.raises(ValueError, match=r"^range_min must be < range_max"):
        hsr.ScanSpec.from_fov(90, range_min=2.0, range_max=1.0)
    with pytest.raises(ValueError, match=r"^range_min must be >= 0"):
        hsr.ScanSpec.from_fov(90, range_min=-1.0)


# --------------------------------------------------------------------------------------
# laser
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize("n", [1, 2, 4, 24, 360, 720])
def test_laser(n):
    s = hsr.ScanSpec.laser(n)
    inc = TWO_PI / n
    assert s.n_beams == n
    assert s.angle_min == 0.0
    assert s.angle_increment == pytest.approx(inc, rel=1e-14)
    assert s.angle_max == pytest.approx(TWO_PI - inc, abs=1e-12)
    assert s.full_circle is True
    np.testing.assert_allclose(s.angles(), np.arange(n) * inc, atol=1e-12)


def test_laser_defaults():
    s = hsr.ScanSpec.laser()
    assert s.n_beams == 24
    assert s.angle_min == 0.0
    assert s.angle_increment == pytest.approx(math.pi / 12, rel=1e-14)
    assert s.range_min == 0.12 and s.range_max == 3.5
    s = hsr.ScanSpec.laser(24, range_min=0.2, range_max=8.0)
    assert s.range_min == 0.2 and s.range_max == 8.0
    s = hsr.ScanSpec.laser(n_beams=12)
    assert s.n_beams == 12


def test_laser_invalid_ranges():
    with pytest.raises(ValueError, match=r"^range_min must be < range_max"):
        hsr.ScanSpec.laser(24, range_min=3.0, range_max=1.0)
    with pytest.raises(ValueError, match=r"^range_min must be >= 0"):
        hsr.ScanSpec.laser(24, range_min=-0.5)
    with pytest.raises(ValueError, match=r"^range_max must be finite, got inf"):
        hsr.ScanSpec.laser(24, range_max=INF)


# ----------------------------------------------------------------------------------------
# hostile scalars (issue 16): a named TypeError/ValueError, never pybind11's signature dump


@pytest.mark.parametrize(
    "call,exc,name",
    [
        (lambda: hsr.ScanSpec.laser(2**40), ValueError, "n_beams"),
        (lambda: hsr.ScanSpec.laser(2**31), ValueError, "n_beams"),
        (lambda: hsr.ScanSpec.laser(10**7 + 1), ValueError, "n_beams"),
        (lambda: hsr.ScanSpec.laser(0), ValueError, "n_beams"),
        (lambda: hsr.ScanSpec.laser(24.0), TypeError, "n_beams"),
        (lambda: hsr.ScanSpec.laser(True), TypeError, "n_beams"),
        (lambda: hsr.ScanSpec.laser("24"), TypeError, "n_beams"),
        (lambda: hsr.ScanSpec.laser(24, range_max="5"), TypeError, "range_max"),
        (lambda: hsr.ScanSpec.from_fov("90"), TypeError, "fov_deg"),
        (lambda: hsr.ScanSpec.from_fov(None), TypeError, "fov_deg"),
        (lambda: hsr.ScanSpec.from_fov(90, range_min=[0.1]), TypeError, "range_min"),
        (lambda: hsr.ScanSpec("0", 1.0, 0.1), TypeError, "angle_min"),
        (lambda: hsr.ScanSpec(0, 1.0, 1j), TypeError, "angle_increment"),
        (lambda: hsr.ScanSpec(0, 10**400, 0.1), ValueError, "angle_max"),
        (lambda: hsr.ScanSpec.laser().beam_index("0"), TypeError, "angle"),
        (lambda: hsr._core.wrap_angle(None), TypeError, "angle"),
    ],
)
def test_bad_scalars_name_the_argument(call, exc, name):
    with pytest.raises(exc, match=name):
        call()


def test_numpy_scalars_and_beam_index_of_non_finite():
    s = hsr.ScanSpec.laser(np.int64(24), np.float32(0.5), np.float64(4.0))
    assert s.n_beams == 24 and s.range_min == pytest.approx(0.5) and s.range_max == 4.0
    for a in (math.nan, math.inf, -math.inf):
        assert s.beam_index(a) == -1
        assert hsr.ScanSpec.from_fov(90).beam_index(a) == -1
    # a huge finite angle is an ordinary direction (modulo 2*pi)
    assert 0 <= s.beam_index(1e300) < 24
    assert s.beam_index(10**30) == s.beam_index(float(10**30))


def test_defaults_come_from_the_planner_spec():
    p = hsr.PlannerSpec()
    s = hsr.ScanSpec(0.0, 1.0, 0.1)
    assert (s.range_min, s.range_max) == (p.range_min, p.range_max)
    assert hsr.ScanSpec.laser().n_beams == p.n_total
