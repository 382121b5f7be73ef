"""Tests for hsr.Estimator (paper Section IV, Algorithms 1-3), interpolation and motion.

Every expected value comes from an independent reference written here:

- the geometry of a known room (tests/room.py: exact ray casting, closed-form unicycle arcs);
- a world-frame model of method "reproject": remembered measured points are kept as *world*
  points and looked at from each new pose (the library moves them incrementally by SE(2)
  in the robot frame, so agreement checks its transforms, drop rules and binning);
- the paper's equations as the library documents its reading of them (eqs. 16-31: Alg. 1 as
  exact translation / law of cosines, Alg. 2 as printed, Alg. 3 with mu = pi - |phi|);
- circular linear interpolation over angle, written in numpy.

Decisions that depend on a bearing (the nearest unknown slot, inside or outside the camera's
coverage) are computed with their margins; the scenarios are chosen so that no decision is
within 1e-7 rad of a tie (asserted), so the library and the reference cannot legitimately
disagree on them.
"""

import math
import os
import sys

import hsr
import numpy as np
import pytest
from hsr import _core
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

sys.path.insert(0, os.path.dirname(__file__))
import room as rm  # noqa: E402

TWO_PI = 2.0 * math.pi
F32 = np.float32
RMIN, RMAX = 0.12, 3.5
TIE = 1e-7  # rad: a bearing decision closer than this to a tie is "ambiguous"


def wrap(a):
    return rm.wrap(a)


def ccw(a_from, a_to):
    return rm.ccw(a_from, a_to)


def make_layout(kind, fov, n_total=24, range_min=RMIN, range_max=RMAX):
    return (hsr.PaperLayout if kind == "paper" else hsr.AlignedLayout)(fov, n_total, range_min, range_max)


# ======================================================================================
# references
# ======================================================================================


class Geo:
    """Bearing decisions of a layout, from its slot angles and camera spec (both tested in
    test_layout.py): the coverage [a_0 - inc/2, a_{N-1} + inc/2) and the nearest unknown slot."""

    def __init__(self, layout):
        spec = layout.scan_spec
        self.n = layout.n_total
        self.phi = np.asarray(layout.slot_angles, dtype=np.float64)
        self.known = np.asarray(layout.known_slots)
        self.unknown = np.asarray(layout.unknown_slots)
        self.is_known = np.zeros(self.n, bool)
        self.is_known[self.known] = True
        self.inc = spec.angle_increment
        self.width = spec.n_beams * spec.angle_increment
        self.full = self.width >= TWO_PI * (1 - 1e-9)
        self.cov_lo = spec.angle_min - self.inc / 2
        self.cov_hi = self.cov_lo + self.width
        self.slot_of_beam = np.asarray(layout.slot_of_beam)
        self.n_beams = spec.n_beams

    def slot_in_view(self, b):
        """The known slot whose beam covers each (covered) bearing."""
        beam = np.floor(ccw(self.cov_lo, np.atleast_1d(b)) / self.inc).astype(int)
        return self.slot_of_beam[np.minimum(beam, self.n_beams - 1)]

    def covered(self, b):
        """(covered, margin to the coverage edges) per bearing."""
        b = np.atleast_1d(np.asarray(b, dtype=np.float64))
        if self.full:
            return np.ones(b.shape, bool), np.full(b.shape, np.inf)
        off = ccw(self.cov_lo, b)
        m = np.minimum(np.abs(wrap(b - self.cov_lo)), np.abs(wrap(b - self.cov_hi)))
        return off < self.width, m

    def nearest_unknown(self, b):
        """(slot, margin): the unknown slot nearest each bearing and the gap to the runner-up."""
        b = np.atleast_1d(np.asarray(b, dtype=np.float64))
        d = np.abs(wrap(self.phi[self.unknown][None, :] - b[:, None]))
        order = np.argsort(d, axis=1)
        best = d[np.arange(len(b)), order[:, 0]]
        second = d[np.arange(len(b)), order[:, 1]] if len(self.unknown) > 1 else np.full(len(b), np.inf)
        return self.unknown[order[:, 0]], second - best

    def bins(self):
        """Bearing interval [lo, hi] (hi = lo + width, ccw) of every unknown slot's bin: the
        bearings outside the coverage whose nearest unknown slot it is."""
        u = self.unknown[np.argsort(ccw(self.cov_hi, self.phi[self.unknown]))]
        off = ccw(self.cov_hi, self.phi[u])
        gap = TWO_PI - self.width
        out = {}
        for j, s in enumerate(u):
            lo = 0.0 if j == 0 else 0.5 * (off[j - 1] + off[j])
            hi = gap if j == len(u) - 1 else 0.5 * (off[j] + off[j + 1])
            out[int(s)] = (self.cov_hi + lo, hi - lo)
        return out


def measured(geo, y, rmin=RMIN, rmax=RMAX):
    """The measured slots as the intake contract states: +inf -> range_max; -inf (too close)
    -> range_min; NaN: not measured."""
    out = np.full(geo.n, np.nan)
    src = np.full(geo.n, 4, np.uint8)
    yy = np.asarray(y, dtype=F32)
    for s in geo.known:
        v = yy[s]
        if np.isnan(v):
            continue
        out[s] = rmax if v == np.inf else rmin if v == -np.inf else float(v)
        src[s] = 0
    return out, src


def interp_ref(angles, values, src, prior):
    """Circular linear interpolation over counter-clockwise angle (NaN slots filled)."""
    v = np.array(values, dtype=np.float64)
    s = np.array(src, dtype=np.uint8)
    filled = np.flatnonzero(~np.isnan(v))
    n = len(v)
    if len(filled) == 0:
        return np.full(n, prior), np.full(n, 4, np.uint8)
    for i in range(n):
        if not np.isnan(values[i]):
            continue
        if len(filled) == 1:
            v[i] = values[filled[0]]
        else:
            # the filled slots either side of i, walking by index (slots are in ccw order)
            nxt = filled[filled > i][0] if np.any(filled > i) else filled[0]
            prv = filled[filled < i][-1] if np.any(filled < i) else filled[-1]
            t = ccw(angles[prv], angles[i]) / ccw(angles[prv], angles[nxt])
            v[i] = values[prv] + (values[nxt] - values[prv]) * t
        s[i] = 3
    return v, s


def finish_ref(geo, out, src, rmin, rmax, prior):
    lo, hi = float(F32(rmin)), float(F32(rmax))
    o = np.where(np.isnan(out), np.nan, np.clip(out, lo, hi))
    v, s = interp_ref(geo.phi, o, src, prior)
    return np.clip(v, lo, hi), s


class ReprojectRef:
    """Method "reproject" with remembered points held in world coordinates."""

    def __init__(
        self,
        geo,
        rmin=RMIN,
        rmax=RMAX,
        max_age=50,
        max_points=4096,
        robot_radius=0.105,
        prior=None,
        free_space_margin=0.05,
    ):
        self.geo, self.rmin, self.rmax = geo, rmin, rmax
        self.free = free_space_margin
        self.max_age, self.max_points, self.rr = max_age, max_points, robot_radius
        self.prior = rmax if prior is None else prior
        self.world = np.zeros((0, 2))
        self.birth = np.zeros(0, dtype=int)
        self.t = 0
        self.margin = np.inf  # the closest call of any decision so far

    def step(self, y, pose):
        g = self.geo
        out, src = measured(g, y, self.rmin, self.rmax)
        est = {}
        winner = {}
        wpts = b = None
        remembered = np.zeros(g.n, bool)
        if len(self.world):
            p = rm.to_robot(pose, self.world)
            r2 = (p * p).sum(1)
            b = np.arctan2(p[:, 1], p[:, 0])
            cov, cm = g.covered(b)
            age = self.t - self.birth
            # In view: forgotten where the camera measures more than free_space_margin beyond
            # the point (free space seen through it), else kept but unused.
            rng = np.sqrt(r2)
            seen = np.zeros(len(p), bool)
            alive = (age <= self.max_age) & (r2 >= self.rr**2)
            if cov.any():
                k_in = g.slot_in_view(b[cov])
                beyond = (src[k_in] == 0) & (out[k_in] > rng[cov] + self.free)
                seen[np.flatnonzero(cov)[beyond]] = True
                # A surviving point its beam re-measures (within the margin) stands for the
                # new measurement: that beam adds no duplicate this step.
                again = (src[k_in] == 0) & ~beyond & (out[k_in] >= rng[cov] - self.free)
                again &= alive[cov]
                remembered[k_in[again]] = True
            keep = alive & ~seen
            if len(p):
                # coverage decisions (rad) and robot-radius decisions (|r^2 - radius^2| in m^2,
                # scaled so that 1e-10 m^2 counts as a 1e-7 "tie")
                self.margin = min(self.margin, float(cm.min()), float(np.abs(r2 - self.rr**2).min()) * 1e3)
            self.world, self.birth, p, b = self.world[keep], self.birth[keep], p[keep], b[keep]
            cov = cov[keep]
            p, b, wpts = p[~cov], b[~cov], self.world[~cov]
            if len(p):
                k, km = g.nearest_unknown(b)
                self.margin = min(self.margin, float(km.min()))
                r = np.hypot(p[:, 0], p[:, 1])
                for i in range(len(p)):
                    s = int(k[i])
                    if s not in est or r[i] < est[s]:
                        est[s], winner[s] = float(r[i]), i
        for s, v in est.items():
            out[s], src[s] = v, 1
        self.win_pts = {s: (wpts[i], b[i]) for s, i in winner.items()}
        # remember this step's valid measurements (never estimates)
        m, msrc = measured(g, y, self.rmin, self.rmax)
        new = [s for s in g.known if msrc[s] == 0 and m[s] < self.rmax and not remembered[s]]
        if new:
            rr = np.maximum(m[new], float(F32(self.rmin)))
            pts = np.stack([rr * np.cos(g.phi[new]), rr * np.sin(g.phi[new])], 1)
            self.world = np.concatenate([self.world, rm.to_world(pose, pts)])
            self.birth = np.concatenate([self.birth, np.full(len(new), self.t)])
        if len(self.world) > self.max_points:
            self.world = self.world[len(self.world) - self.max_points :]
            self.birth = self.birth[len(self.birth) - self.max_points :]
        self.t += 1
        self.memory = rm.to_robot(pose, self.world)
        v, s = finish_ref(g, out, src, self.rmin, self.rmax, self.prior)
        return v, s, est


def alg2_printed(p, phi, d, turn):
    """Eqs. (20)-(28) as printed (d the chord, Theta = |w t_a|): (x, eta)."""
    lam = (math.pi - turn) / 2  # (22)
    beta = math.pi / 2 - lam  # (23)
    alpha = abs(phi) + beta  # (24)
    x = math.sqrt(max(0.0, p * p + d * d - 2 * p * d * math.cos(alpha)))  # (25)
    if x < 1e-9:
        return x, None
    zeta = math.acos(min(1.0, max(-1.0, (d * d + x * x - p * p) / (2 * d * x))))  # (26)
    rho = zeta - beta  # (27)
    return x, float(wrap((math.pi - rho) * (-1.0 if phi < 0 else 1.0)))  # (28)


def alg1_law_of_cosines(p, phi, dx, dy):
    """Eqs. (16)-(19) for a straight displacement (dx, dy): (x, eta). With mu the direction of
    the displacement (the paper's robot moves along its heading: mu = 0)."""
    d = math.hypot(dx, dy)  # (17)
    mu = math.atan2(dy, dx)
    f = float(wrap(phi - mu))
    x = math.sqrt(max(0.0, p * p + d * d - 2 * p * d * math.cos(abs(f))))  # (18)
    if x < 1e-9:
        return x, None
    rho = math.acos(min(1.0, max(-1.0, (d * d + x * x - p * p) / (2 * d * x))))  # (19)
    return x, float(wrap((math.pi - rho) * (-1.0 if f < 0 else 1.0) + mu))  # (16)


def exact_move(p, phi, dx, dy, dth):
    """A point at range p, bearing phi, seen after the SE(2) motion (dx, dy, dth): (x, eta)."""
    q = np.array([p * math.cos(phi) - dx, p * math.sin(phi) - dy])
    c, s = math.cos(dth), math.sin(dth)
    r = np.array([c * q[0] + s * q[1], -s * q[0] + c * q[1]])
    return float(np.hypot(*r)), float(math.atan2(r[1], r[0]))


def paper_ref(geo, back, prev, y, motion, first, rmin=RMIN, rmax=RMAX, back_init=3.0, prior=None):
    """Method "paper": Alg. 1-3 on the previous full vector, then interpolation.

    Returns (values, sources, est, margin, origin): est maps a slot to (x, previous slot)."""
    dx, dy, dth = motion
    out, src = measured(geo, y, rmin, rmax)
    margin = np.inf
    est = {}
    if first:
        for b in back:
            if src[b] != 0:
                out[b], src[b] = back_init, 2
    else:
        d, turn = math.hypot(dx, dy), abs(dth)
        for s in range(geo.n):
            p, phi = float(prev[s]), float(geo.phi[s])
            if d < 1e-9:
                x, eta = p, float(wrap(phi - dth))  # rotation in place
            elif turn < 1e-9:
                x, eta = exact_move(p, phi, dx, dy, 0.0)  # Alg. 1 is exact for translation
                if x < 1e-9:
                    continue
            else:
                x, eta = alg2_printed(p, phi, d, turn)
                if eta is None:
                    continue
            cov, cm = geo.covered(eta)
            margin = min(margin, float(cm[0]))
            if cov[0]:
                continue
            k, km = geo.nearest_unknown(eta)
            margin = min(margin, float(km[0]))
            k = int(k[0])
            if k not in est or F32(x) < F32(est[k][0]):
                est[k] = (x, s)
        for s in geo.unknown:
            if src[s] == 0 or s in back or s not in est:
                continue
            out[s], src[s] = est[s][0], 1
        for b in back:
            if src[b] == 0:
                continue
            c = math.cos(math.pi - abs(geo.phi[b]))  # (30)
            z = dx / c if abs(c) > 1e-3 else 0.0  # (31)
            out[b], src[b] = float(F32(float(prev[b]) + z)), 2  # (29)
    v, s = finish_ref(geo, out, src, rmin, rmax, rmax if prior is None else prior)
    return v, s, est, margin


def true_y(room, layout, pose):
    """The camera's measurement: true ranges at its beams, sorted; beyond range_max: +inf."""
    r = room.ranges(pose, layout.scan_spec.angles())
    r = np.where(r > RMAX, np.inf, r).astype(F32)
    return layout.sort(r)


def arc(w, n, pose, dt=rm.DT):
    out = []
    for _ in range(n):
        nxt = rm.integrate(pose, rm.V, w, dt)
        out.append((w, pose, nxt))
        pose = nxt
    return out


START = (0.75, 0.62, 0.37)


def trajectories():
    room = rm.Room.default()
    yield "mixed", rm.drive(room, START, 45, np.random.default_rng(7))
    for w in rm.OMEGAS:
        yield f"w={w:+g}", arc(w, 14, (1.9, 0.62, -2.6) if w == 0 else START)
    # straight, 0.15 m a step (dt = 1 s): at the planner's 3 cm a step, a point measured by
    # the camera rarely leaves its field of view in one step, and reproject drops any
    # remembered point that is still inside it (see test_reproject_in_a_room, "w=+0")
    fast = arc(0.0, 8, (2.9, 1.45, math.pi - 0.35), dt=1.0)
    assert all(room.clearance(p[0], p[1]) > 0.2 and room.inside(p[0], p[1]) for _, _, p in fast)
    yield "fast-straight", fast


TRAJ = dict(trajectories())


# ======================================================================================
# motion
# ======================================================================================


def arc_ref(v, w, dt):
    """The unicycle's exact displacement: r (sin th, 1 - cos th) with r = v / w, th = w dt,
    written as v dt (sin th / th, 2 sin^2(th/2) / th), which stays accurate as th -> 0."""
    th = w * dt
    if th == 0.0:
        return v * dt, 0.0, 0.0
    # Ratios first: (v dt sin th) / th would round in the subnormal range for tiny th.
    return v * dt * (math.sin(th) / th), v * dt * (2.0 * math.sin(th / 2) ** 2 / th), th


def arc_tol(v, w, dt):
    """The library evaluates r (1 - cos th) for |th| >= 1e-9, whose rounding error is a few
    eps * |r| (|r| = |v / w| is huge for tiny w: 1e-9 m at the planner's scale); allow that,
    nothing more."""
    th = w * dt
    return 1e-14 + (5e-16 * abs(v * dt / th) if abs(th) >= 1e-9 else 0.0)


@pytest.mark.parametrize("v", [0.15, -0.2, 0.0, 1.0])
@pytest.mark.parametrize("w", [0.0, 0.75, -0.75, 1.5, -1.5, 1e-12, -1e-7, 10.0])
@pytest.mark.parametrize("dt", [0.2, 0.0, 1.3])
def test_motion_from_velocity_is_the_exact_arc(v, w, dt):
    expect = arc_ref(v, w, dt)
    got = hsr.motion_from_velocity(v, w, dt)
    assert all(isinstance(c, float) for c in got)
    np.testing.assert_allclose(got[:2], expect[:2], rtol=1e-12, atol=arc_tol(v, w, dt))
    assert abs(float(wrap(got[2] - w * dt))) < 1e-15
    if abs(w * dt) > 1e-3 or w == 0.0:
        # the world-frame integrator of tests/room.py agrees (it is used by the room tests)
        other = rm.relative_motion((0.3, -0.2, 0.4), rm.integrate((0.3, -0.2, 0.4), v, w, dt))
        np.testing.assert_allclose(other[:2], expect[:2], atol=1e-12)


@settings(deadline=None, max_examples=100)
@given(v=st.floats(-2, 2), w=st.floats(-5, 5), dt=st.floats(0, 2))
def test_motion_from_velocity_hypothesis(v, w, dt):
    got = hsr.motion_from_velocity(v, w, dt)
    expect = arc_ref(v, w, dt)
    np.testing.assert_allclose(got[:2], expect[:2], rtol=1e-9, atol=arc_tol(v, w, dt))
    assert abs(float(wrap(got[2] - expect[2]))) < 1e-12


@pytest.mark.parametrize(
    "args,match",
    [
        ((math.nan, 0, 1), r"^v must be finite"),
        ((0, math.inf, 1), r"^w must be finite"),
        ((0, 0, -math.inf), r"^dt must be finite"),
        ((0.1, 0.1, -0.1), r"^dt must be >= 0"),
    ],
)
def test_motion_from_velocity_errors(args, match):
    with pytest.raises(ValueError, match=match):
        hsr.motion_from_velocity(*args)


@pytest.mark.parametrize("method", ["reproject", "paper"])
def test_step_velocity_matches_step(method):
    room = rm.Room.default()
    L = hsr.PaperLayout(120)
    a, b = hsr.Estimator(L, method), hsr.Estimator(L, method)
    pose = START
    for w in (0.0, 1.5, -0.75, 0.75, -1.5, 0.0):
        y = true_y(room, L, pose)
        nxt = rm.integrate(pose, rm.V, w, rm.DT)
        ra, sa = a.step_velocity(y, rm.V, w, rm.DT)
        rb, sb = b.step(y, *rm.relative_motion(pose, nxt))
        np.testing.assert_allclose(ra, rb, atol=1e-5)
        np.testing.assert_array_equal(sa, sb)
        pose = nxt


# ======================================================================================
# interpolation
# ======================================================================================


def random_ccw_angles(rng, n):
    start = rng.uniform(-math.pi, math.pi)
    gaps = rng.uniform(0.2, 1.0, n)
    off = np.concatenate([[0.0], np.cumsum(gaps)[:-1]]) / gaps.sum() * TWO_PI * rng.uniform(0.8, 0.999)
    return wrap(start + off)


@settings(deadline=None, max_examples=200, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(2, 40))
def test_interpolate_circular_piecewise_linear(seed, n):
    rng = np.random.default_rng(seed)
    ang = random_ccw_angles(rng, n)
    vals = rng.uniform(0.1, 3.5, n).astype(F32)
    mask = rng.random(n) < rng.uniform(0.1, 0.9)
    vals[~mask] = np.nan
    prior = F32(1.25)
    out, src = _core.interpolate_circular(ang, vals, prior)
    assert out.dtype == np.float32 and src.dtype == np.uint8 and out.shape == (n,) and src.shape == (n,)
    filled = np.flatnonzero(mask)
    if len(filled) == 0:
        np.testing.assert_array_equal(out, np.full(n, prior))
        np.testing.assert_array_equal(src, np.full(n, 4))
        return
    np.testing.assert_array_equal(out[filled], vals[filled])
    np.testing.assert_array_equal(src[filled], 0)
    assert np.all(src[~mask] == 3)
    # a profile linear in ccw angle between consecutive filled slots
    for i in np.flatnonzero(~mask):
        if len(filled) == 1:
            assert out[i] == vals[filled[0]]
            continue
        nxt = filled[filled > i][0] if np.any(filled > i) else filled[0]
        prv = filled[filled < i][-1] if np.any(filled < i) else filled[-1]
        t = ccw(ang[prv], ang[i]) / ccw(ang[prv], ang[nxt])
        assert 0 < t < 1
        expect = float(vals[prv]) + (float(vals[nxt]) - float(vals[prv])) * t
        assert out[i] == pytest.approx(expect, abs=2e-6)


def test_interpolate_circular_goes_round_the_back():
    """Filled at 170 and -170 degrees: the slot at 180 is their midpoint (the short way round
    the back), and a slot at 0 is interpolated the long way, linearly in angle."""
    ang = np.radians([0.0, 90.0, 170.0, 180.0, -170.0, -90.0])
    vals = np.array([np.nan, np.nan, 1.0, np.nan, 2.0, np.nan], F32)
    out, src = _core.interpolate_circular(ang, vals, F32(3.0))
    assert out[3] == pytest.approx(1.5, abs=1e-6)
    # from -170 (=190) ccw to 170 (=530): span 340 degrees
    for i, a in ((5, 270.0), (0, 360.0), (1, 450.0)):
        assert out[i] == pytest.approx(2.0 + (1.0 - 2.0) * (a - 190.0) / 340.0, abs=1e-6)
    np.testing.assert_array_equal(src, [3, 3, 0, 3, 0, 3])


def test_interpolate_circular_exact_on_linear_profile():
    """f(angle) = a + b * angle on an arc: the interpolated slots reproduce f."""
    ang = np.radians(np.linspace(-150.0, 160.0, 24))
    f = (1.0 + 0.4 * (ang - ang[0])).astype(F32)
    vals = f.copy()
    vals[3:20] = np.nan
    out, src = _core.interpolate_circular(ang, vals, F32(0.5))
    np.testing.assert_allclose(out[3:20], f[3:20], atol=2e-6)
    assert np.all(src[3:20] == 3)


def test_interpolate_circular_single_and_none():
    ang = np.radians(np.arange(8) * 45.0)
    vals = np.full(8, np.nan, F32)
    out, src = _core.interpolate_circular(ang, vals, F32(2.5))
    np.testing.assert_array_equal(out, 2.5)
    np.testing.assert_array_equal(src, 4)
    vals[5] = 0.7
    out, src = _core.interpolate_circular(ang, vals, F32(2.5))
    np.testing.assert_array_equal(out, F32(0.7))
    np.testing.assert_array_equal(src, [3, 3, 3, 3, 3, 0, 3, 3])
    with pytest.raises(ValueError):
        _core.interpolate_circular(ang, np.zeros(7, F32), F32(1))
    with pytest.raises(TypeError):
        _core.interpolate_circular(ang, np.zeros(8, np.int32), F32(1))


@pytest.mark.parametrize("kind,fov", [("paper", 90), ("paper", 150), ("aligned", 120)])
def test_first_step_interpolates_across_the_gap(kind, fov):
    """reproject, no memory: the unknown slots lie on the line (in ccw angle) from the last left
    beam to the first right beam."""
    L = make_layout(kind, fov)
    g = Geo(L)
    y = np.full(24, np.nan, F32)
    y[g.known] = 1.0 + 0.05 * np.arange(len(g.known))
    left = g.unknown[0] - 1  # the last known slot before the gap
    right = g.unknown[-1] + 1  # the first known slot after it
    y[left], y[right] = 0.8, 2.6
    out, src = hsr.Estimator(L).step(y, 0.0, 0.0, 0.0)
    span = ccw(g.phi[left], g.phi[right])
    t = ccw(g.phi[left], g.phi[g.unknown]) / span
    np.testing.assert_allclose(out[g.unknown], 0.8 + (2.6 - 0.8) * t, atol=2e-6)
    assert np.all(src[g.unknown] == 3)
    np.testing.assert_array_equal(out[g.known], y[g.known])
    assert np.all(src[g.known] == 0)


def test_paper_first_step_back_init_then_interpolation():
    L = hsr.PaperLayout(90)
    g = Geo(L)
    est = hsr.Estimator(L, "paper", back_init=2.5)
    assert est.back_slots.tolist() == [10, 11, 12, 13]
    y = np.full(24, np.nan, F32)
    y[g.known] = np.linspace(0.5, 1.2, len(g.known))
    out, src = est.step(y, 0.0, 0.0, 0.0)
    exp, exp_src, _, _ = paper_ref(g, [10, 11, 12, 13], None, y, (0, 0, 0), True, back_init=2.5)
    np.testing.assert_array_equal(src, exp_src)
    np.testing.assert_array_equal(out[10:14], F32(2.5))
    np.testing.assert_allclose(out, exp, atol=2e-6)


# ======================================================================================
# geometry in a known room: method "reproject"
# ======================================================================================

ROOM_LAYOUTS = [("paper", 90), ("paper", 120), ("paper", 180), ("aligned", 90), ("aligned", 150)]


def _bin_truth(room, pose, geo, slots, n=4001):
    """min / max of the true range over each slot's bin (bearings, robot frame)."""
    bins = geo.bins()
    out = {}
    for s in slots:
        lo, width = bins[s]
        r = room.ranges(pose, lo + np.linspace(0.0, width, n))
        out[s] = (float(r.min()), float(r.max()))
    return out


@pytest.mark.parametrize("kind,fov", ROOM_LAYOUTS)
@pytest.mark.parametrize("traj", list(TRAJ))
def test_reproject_in_a_room(kind, fov, traj):
    """Source-1 estimates: (1) equal the world-frame model of the documented semantics
    (exact SE(2) reprojection of remembered measured points, drop rules, nearest unknown slot,
    nearest range wins) and the rest of the vector equals interpolation of what is filled;
    est.memory equals the model's points; (2) against the room itself.

    (2) The tolerance: a slot's estimate is the range of some remembered wall point whose
    bearing b lies somewhere in the slot's bin (the bearings that map to the slot, about one
    slot spacing wide), not at the slot angle phi. Any wall point at bearing b is at least as far
    as the first wall hit along b, so the estimate is >= min over the bin of the true range,
    always. If that point is still visible (unoccluded) from the current pose, it *is* the
    true range at b, so it is also <= max over the bin. On an oblique wall the true range
    varies across the bin by much more than rounding, hence the bin min/max and not a fixed
    tolerance around true(phi). The bins are sampled with 4001 bearings including their exact
    edges; true range is convex in bearing along a wall (h / cos), so the sampled max is exact
    up to corners; 2e-3 m covers a corner or an obstacle vertex falling between two samples
    (range <= 4 m, |dr/db| <= ~5 m/rad away from grazing incidence, spacing <= 1e-4 rad).
    """
    room = rm.Room.default()
    L = make_layout(kind, fov)
    g = Geo(L)
    est = hsr.Estimator(L, "reproject")
    ref = ReprojectRef(g)
    n_checked = n_visible = 0
    prev_pose = None
    for w, pose0, pose1 in TRAJ[traj]:
        pose = pose0
        motion = (0.0, 0.0, 0.0) if prev_pose is None else rm.relative_motion(prev_pose, pose)
        y = true_y(room, L, pose)
        out, src = est.step(y, *motion)
        exp, exp_src, ref_est = ref.step(y, pose)
        assert ref.margin > TIE, "scenario too close to a tie; pick another"
        np.testing.assert_array_equal(src, exp_src)
        np.testing.assert_allclose(out, exp, atol=1e-5, rtol=1e-6)
        mem = est.memory
        assert mem.shape == ref.memory.shape
        if len(mem):
            dist = np.hypot(*(mem[:, None, :] - ref.memory[None, :, :]).transpose(2, 0, 1)).min(1)
            assert dist.max() < 1e-5
        geo_slots = [int(s) for s in np.flatnonzero(src == 1)]
        truth = _bin_truth(room, pose, g, geo_slots)
        for s in geo_slots:
            lo, hi = truth[s]
            assert out[s] >= lo - 2e-3, (s, out[s], lo)
            wp, b = ref.win_pts[s]
            visible = room.ranges(pose, [b])[0] >= float(np.hypot(*(wp - pose[:2]))) - 1e-5
            if visible:
                assert out[s] <= hi + 2e-3, (s, out[s], hi)
                n_visible += 1
            n_checked += 1
        prev_pose = pose
    # Every trajectory, straight ones included (remembered points in view are kept, unused,
    # until they leave it), yields estimates.
    assert n_checked >= 10 and n_visible >= 10, (n_checked, n_visible)


def test_reproject_single_point_exact_se2():
    """One measured point, then a chain of motions: its estimate is exactly the SE(2) image."""
    L = hsr.AlignedLayout(90)
    est = hsr.Estimator(L)
    y = np.full(24, np.nan, F32)
    y[2] = 1.3  # 30 degrees
    est.step(y, 0.0, 0.0, 0.0)
    p = np.array([1.3 * math.cos(math.radians(30)), 1.3 * math.sin(math.radians(30))])
    nan = np.full(24, np.nan, F32)
    for m in [(0.05, 0.01, -1.2), (0.03, -0.02, -0.4), (-0.1, 0.0, 0.05), (0.0, 0.0, -0.9)]:
        out, src = est.step(nan, *m)
        c, s = math.cos(m[2]), math.sin(m[2])
        q = p - m[:2]
        p = np.array([c * q[0] + s * q[1], -s * q[0] + c * q[1]])
        np.testing.assert_allclose(est.memory, p[None], atol=1e-9)
        b = math.atan2(p[1], p[0])
        k = int(np.argmin(np.abs(wrap(L.slot_angles[L.unknown_slots] - b))))
        slot = L.unknown_slots[k]
        assert src[slot] == 1 and out[slot] == pytest.approx(np.hypot(*p), abs=1e-6)
        # the only information: every other slot is filled from it
        assert np.all(np.delete(src, slot) == 3)
        np.testing.assert_allclose(out, out[slot])


# ======================================================================================
# geometry in a known room: method "paper"
# ======================================================================================

PAPER_LAYOUTS = [("paper", 90), ("paper", 180), ("aligned", 120)]


@pytest.mark.parametrize("kind,fov", PAPER_LAYOUTS)
@pytest.mark.parametrize("traj", ["mixed", "w=+0", "w=+1.5", "w=-0.75"])
def test_paper_matches_algorithms(kind, fov, traj):
    """Full output vector = Alg. 1 (straight) / Alg. 2 (arcs, as printed) on the previous
    output vector, Alg. 3 on the back slots, then interpolation."""
    room = rm.Room.default()
    L = make_layout(kind, fov)
    g = Geo(L)
    est = hsr.Estimator(L, "paper")
    back = est.back_slots.tolist()
    prev, prev_pose = None, None
    n_geo = 0
    for w, pose, _ in TRAJ[traj]:
        motion = (0.0, 0.0, 0.0) if prev_pose is None else rm.relative_motion(prev_pose, pose)
        y = true_y(room, L, pose)
        out, src = est.step(y, *motion)
        exp, exp_src, _, margin = paper_ref(g, back, prev, y, motion, prev is None)
        assert margin > TIE, "scenario too close to a tie; pick another"
        np.testing.assert_array_equal(src, exp_src)
        np.testing.assert_allclose(out, exp, atol=1e-5, rtol=1e-6)
        n_geo += int((src == 1).sum())
        prev, prev_pose = out, pose
    assert n_geo > 0


def test_paper_alg1_single_slot_law_of_cosines():
    """Straight motion: the point of the leftmost beam lands, by eqs. (16)-(19), in the unknown
    slot nearest its new bearing, at the law-of-cosines distance."""
    L = hsr.PaperLayout(90)
    g = Geo(L)
    est = hsr.Estimator(L, "paper")
    y = np.full(24, np.nan, F32)
    y[g.known] = 2.0
    y[3] = 0.6  # X[7], the leftmost beam, at 50.73 degrees
    est.step(y, 0.0, 0.0, 0.0)
    d = 0.15
    out, src = est.step(y, d, 0.0, 0.0)
    phi = float(g.phi[3])
    x = math.sqrt(0.6**2 + d**2 - 2 * 0.6 * d * math.cos(abs(phi)))  # (18)
    rho = math.acos((d**2 + x**2 - 0.6**2) / (2 * d * x))  # (19)
    eta = math.pi - rho  # (16), phi > 0
    # the same thing by plain coordinates
    assert x == pytest.approx(math.hypot(0.6 * math.cos(phi) - d, 0.6 * math.sin(phi)), abs=1e-12)
    assert eta == pytest.approx(math.atan2(0.6 * math.sin(phi), 0.6 * math.cos(phi) - d), abs=1e-12)
    assert not g.covered(eta)[0][0]
    k = int(g.nearest_unknown(eta)[0][0])
    assert k == 4 and k not in est.back_slots
    assert src[k] == 1
    assert out[k] == pytest.approx(x, abs=1e-6)
    # and the law of cosines of the reference agrees for every slot, in any direction
    for p, ph, dx, dy in [
        (1.0, 0.3, 0.2, 0.0),
        (2.0, -2.5, 0.1, -0.05),
        (0.7, math.pi, -0.2, 0.1),
        (1.5, 0.0, 0.0, 0.3),
    ]:
        xa, ea = alg1_law_of_cosines(p, ph, dx, dy)
        xb, eb = exact_move(p, ph, dx, dy, 0.0)
        assert xa == pytest.approx(xb, abs=1e-12) and abs(float(wrap(ea - eb))) < 1e-7
    # (the library itself is stepped sideways in test_paper_alg1_sideways_translation)


@pytest.mark.parametrize("kind,fov", PAPER_LAYOUTS)
@pytest.mark.parametrize(
    "dx,dy",
    [(0.02, 0.03), (0.0, 0.12), (0.0, -0.1), (-0.05, 0.08), (0.1, -0.04), (-0.07, -0.07)],
)
def test_paper_alg1_sideways_translation(kind, fov, dx, dy):
    """Alg. 1 along a displacement that is not the heading (mu = atan2(dy, dx) != 0, no turn):
    the library's full output vector is the reference's (exact translation, which eqs. (16)-(19)
    equal -- checked above), on a varied previous vector."""
    L = make_layout(kind, fov)
    g = Geo(L)
    est = hsr.Estimator(L, "paper")
    rng = np.random.default_rng([fov, round(1000 * dx) % 997, round(1000 * dy) % 997])
    y = np.full(24, np.nan, F32)
    y[g.known] = rng.uniform(0.4, 3.0, len(g.known)).astype(F32)
    prev, _ = est.step(y, 0.0, 0.0, 0.0)
    out, src = est.step(y, dx, dy, 0.0)
    exp, exp_src, ref_est, margin = paper_ref(g, est.back_slots.tolist(), prev, y, (dx, dy, 0.0), False)
    assert margin > TIE, "scenario too close to a tie; pick another"
    assert (exp_src == 1).sum() >= 5  # the geometric estimates are what is checked
    np.testing.assert_array_equal(src, exp_src)
    np.testing.assert_allclose(out, exp, atol=1e-5, rtol=1e-6)
    for k, (x, _) in ref_est.items():
        if exp_src[k] == 1:
            assert out[k] == pytest.approx(min(max(x, RMIN), RMAX), abs=1e-5)


def test_paper_rotation_in_place():
    L = hsr.AlignedLayout(90)
    g = Geo(L)
    est = hsr.Estimator(L, "paper")
    y = np.full(24, np.nan, F32)
    y[g.known] = np.linspace(0.6, 1.8, len(g.known))
    prev, _ = est.step(y, 0.0, 0.0, 0.0)
    out, src = est.step(y, 0.0, 0.0, 0.62)
    exp, exp_src, ref_est, margin = paper_ref(g, est.back_slots.tolist(), prev, y, (0, 0, 0.62), False)
    assert margin > TIE
    np.testing.assert_array_equal(src, exp_src)
    np.testing.assert_allclose(out, exp, atol=1e-5)
    # the right-side beams turned to the right by 0.62 rad keep their range
    assert any(src[k] == 1 and ref_est[k][1] in g.known for k in ref_est)


def alg2_exact_side(phi, dth):
    """Where eqs. (20)-(28) as printed are exact (see below)."""
    return phi * dth < 0 and abs(phi) + abs(dth) / 2 <= math.pi


def test_alg2_printed_is_exact_on_the_side_opposite_the_turn():
    """Eqs. (20)-(28) as printed are exact for points on the side opposite to the turn
    (phi < 0 for a left turn, phi > 0 for a right turn): there the angle between the point and
    the chord (at Theta/2 = beta to the turn's side) is |phi| + beta = alpha.

    NOT exact elsewhere -- the library implements the formula as printed, so the tests claim
    exactness only where it holds:
    - on the turn's side the angle to the chord is |phi - beta|, not alpha: x and eta are
      those of the mirror-image motion (a turn the other way);
    - on the opposite side within beta of the back (|phi| + beta > pi) x is still exact (cos
      is even) but eta is mirrored across the back: e.g. a left turn of 0.3 rad puts a point
      at phi = -179.9 deg at eta ~ +179.2 deg instead of the true +163.6 deg.
    """
    n_checked = 0
    for w in (1.5, 0.75, -0.75, -1.5):
        dx, dy, dth = hsr.motion_from_velocity(0.15, w, 0.2)
        d = math.hypot(dx, dy)
        for phi in np.linspace(-math.pi + 1e-3, math.pi - 1e-3, 181):
            if phi * dth >= 0:
                continue
            for p in (0.3, 1.0, 3.0):
                xa, ea = alg2_printed(p, phi, d, abs(dth))
                xb, eb = exact_move(p, phi, dx, dy, dth)
                assert xa == pytest.approx(xb, abs=1e-9)  # x: the whole opposite side
                if alg2_exact_side(phi, dth):
                    assert abs(float(wrap(ea - eb))) < 1e-7
                    n_checked += 1
    assert n_checked > 600


@pytest.mark.parametrize("kind,fov", [("paper", 90), ("paper", 150), ("aligned", 180)])
@pytest.mark.parametrize("w", [1.5, 0.75, -0.75, -1.5])
def test_paper_alg2_exact_on_the_opposite_side_in_a_room(kind, fov, w):
    """One arc step after a full measurement: wherever the estimate of an unknown slot comes
    from a measured wall point on the side opposite to the turn, it is that wall point's true
    distance from the new pose (room geometry, not formulas)."""
    room = rm.Room.default()
    L = make_layout(kind, fov)
    g = Geo(L)
    est = hsr.Estimator(L, "paper")
    n_exact = 0
    for pose0 in (START, (1.9, 0.62, -2.6), (0.8, 1.9, -0.6), (2.0, 1.6, 3.6)):
        est.reset()
        y0 = true_y(room, L, pose0)
        prev, _ = est.step(y0, 0.0, 0.0, 0.0)
        pose1 = rm.integrate(pose0, rm.V, w, rm.DT)
        motion = rm.relative_motion(pose0, pose1)
        out, src = est.step(true_y(room, L, pose1), *motion)
        _, exp_src, ref_est, margin = paper_ref(g, est.back_slots.tolist(), prev, true_y(room, L, pose1), motion, False)
        assert margin > TIE
        np.testing.assert_array_equal(src, exp_src)
        for k, (x, s_prev) in ref_est.items():
            if src[k] != 1 or not g.is_known[s_prev] or not np.isfinite(y0[s_prev]):
                continue
            if not alg2_exact_side(g.phi[s_prev], motion[2]):
                continue  # the turn's side (or just behind): Alg. 2 as printed is not exact
            wp = rm.to_world(pose0, [[y0[s_prev] * math.cos(g.phi[s_prev]), y0[s_prev] * math.sin(g.phi[s_prev])]])[0]
            true_dist = min(math.hypot(wp[0] - pose1[0], wp[1] - pose1[1]), RMAX)
            assert out[k] == pytest.approx(true_dist, abs=1e-5)
            n_exact += 1
    assert n_exact >= 2


@pytest.mark.parametrize("kind,fov", [("paper", 90), ("paper", 180), ("aligned", 120)])
def test_back_values_alg3(kind, fov):
    """Alg. 3: back_init on the first step, then s + dx / cos(mu), mu = pi - |phi| (eq. 30-31),
    clamped into the range band, whatever the rest of the vector does."""
    L = make_layout(kind, fov)
    g = Geo(L)
    est = hsr.Estimator(L, "paper", back_init=2.0)
    back = est.back_slots.tolist()
    assert len(back) == 4
    rng = np.random.default_rng(fov)
    y = np.full(24, np.nan, F32)
    y[g.known] = rng.uniform(0.3, 3.0, len(g.known))
    vals = np.full(4, 2.0)
    out, src = est.step(y, 0.0, 0.0, 0.0)
    np.testing.assert_array_equal(out[back], F32(2.0))
    assert np.all(src[back] == 2)
    for i in range(25):
        m = hsr.motion_from_velocity(rng.choice([0.15, -0.15, 0.4]), rng.choice(rm.OMEGAS), 0.2)
        out, src = est.step(y, *m)
        mu = math.pi - np.abs(g.phi[back])
        vals = np.clip(F32(vals + m[0] / np.cos(mu)).astype(np.float64), RMIN, RMAX)
        np.testing.assert_allclose(out[back], vals, atol=1e-5)
        assert np.all(src[back] == 2)
        vals = out[back].astype(np.float64)


def test_back_slots():
    for fov in (90, 120, 150, 180):
        assert hsr.Estimator(hsr.PaperLayout(fov), "paper").back_slots.tolist() == [10, 11, 12, 13]
    assert hsr.Estimator(hsr.PaperLayout(360), "paper").back_slots.tolist() == []
    for fov in (90, 180, 300):
        L = hsr.AlignedLayout(fov)
        b = hsr.Estimator(L, "paper").back_slots
        d = np.abs(wrap(L.slot_angles - math.pi))
        rest = [s for s in L.unknown_slots if s not in b]
        assert len(b) == min(4, len(L.unknown_slots)) and set(b) <= set(L.unknown_slots)
        assert all(d[s] <= d[r] + 1e-12 for s in b for r in rest)


# ======================================================================================
# the output contract
# ======================================================================================

CONTRACT_LAYOUTS = [("paper", 90), ("paper", 180), ("paper", 360), ("aligned", 120), ("aligned", 200), ("aligned", 360)]
_special = st.sampled_from([math.nan, math.inf, -math.inf, -1.0, 0.0, 1e30, -1e30, 1e-30, 0.05, 3.5, 3.6])
_value = st.one_of(st.floats(0.0, 5.0), _special, st.floats(allow_nan=True, allow_infinity=True, width=32))
_motion = st.tuples(st.floats(-2, 2), st.floats(-2, 2), st.floats(-7, 7))


@settings(deadline=None, max_examples=150, suppress_health_check=[HealthCheck.too_slow])
@given(
    layout=st.sampled_from(CONTRACT_LAYOUTS),
    method=st.sampled_from(["reproject", "paper", "none", "interpolate"]),
    steps=st.lists(st.tuples(st.lists(_value, min_size=24, max_size=24), _motion), min_size=1, max_size=6),
    band=st.sampled_from([(0.12, 3.5), (0.0, 1.0), (0.5, 10.0)]),
    f64=st.booleans(),
)
def test_output_contract(layout, method, steps, band, f64):
    rmin, rmax = band
    # The band is the layout's (it used to be passed to the Estimator alone).
    L = make_layout(*layout, range_min=rmin, range_max=rmax)
    g = Geo(L)
    est = hsr.Estimator(L, method, back_init=rmax, robot_radius=0.0)
    twin = hsr.Estimator(L, method, range_min=rmin, range_max=rmax, back_init=rmax, robot_radius=0.0)
    for vals, motion in steps:
        y = np.array(vals, dtype=np.float64 if f64 else F32)
        out, src = est.step(y, *motion)
        assert out.shape == (24,) and out.dtype == np.float32
        assert src.shape == (24,) and src.dtype == np.uint8
        assert np.all(np.isfinite(out))
        assert np.all(out >= F32(rmin)) and np.all(out <= F32(rmax))
        assert np.all(src <= 4)
        y32 = y.astype(F32)
        for s in range(24):
            v = y32[s]
            if not g.is_known[s]:
                assert src[s] != 0
            elif np.isnan(v):
                assert src[s] != 0
            else:
                # the intake contract: +inf no return (range_max), -inf too close (range_min)
                assert src[s] == 0
                want = F32(rmax) if v == np.inf else F32(rmin) if v == -np.inf else np.clip(v, F32(rmin), F32(rmax))
                assert out[s] == want
        # values in the unknown slots of y are ignored
        y_clean = y.copy()
        y_clean[g.unknown] = np.nan
        out2, src2 = twin.step(y_clean, *motion)
        np.testing.assert_array_equal(out2, out)
        np.testing.assert_array_equal(src2, src)
        if method != "paper" or len(g.unknown) == 0:
            assert not np.any(src == 2)
        if method == "none":
            assert set(np.unique(src)) <= {0, 4} and np.all(out[src == 4] == F32(rmax))
        if method == "interpolate":
            assert set(np.unique(src)) <= {0, 3, 4}
        if len(g.unknown) == 0:
            # all slots known: only a NaN (not measured now) can take a memory's estimate
            assert np.all(np.isnan(y32[src == 1]))
        if np.all(src != 0) and np.all(src != 1) and np.all(src != 2):
            # nothing known at all
            assert np.all(src == 4) and np.all(out == F32(rmax))


def test_measured_values_and_prior():
    L = hsr.AlignedLayout(90)
    g = Geo(L)
    y = np.full(24, np.nan, F32)
    y[g.known] = [1.0, np.inf, 0.05, 7.0, -2.0, 3.5, 0.12]
    for method in ("reproject", "paper"):
        out, src = hsr.Estimator(L, method).step(y, 0.0, 0.0, 0.0)
        np.testing.assert_array_equal(out[g.known], F32([1.0, 3.5, 0.12, 3.5, 0.12, 3.5, 0.12]))
        assert np.all(src[g.known] == 0)
    # nothing known: the prior (reproject; paper has back values)
    out, src = hsr.Estimator(L, prior=1.7).step(np.full(24, np.nan, F32), 0.0, 0.0, 0.0)
    np.testing.assert_array_equal(out, F32(1.7))
    assert np.all(src == 4)
    out, src = hsr.Estimator(L).step(np.full(24, np.nan, F32), 0.0, 0.0, 0.0)
    np.testing.assert_array_equal(out, F32(RMAX))
    out, src = hsr.Estimator(hsr.PaperLayout(360), "paper").step(np.full(24, np.nan, F32), 0.1, 0.0, 0.0)
    assert np.all(src == 4)
    est = hsr.Estimator(L, "paper")
    out, src = est.step(np.full(24, np.nan, F32), 0.0, 0.0, 0.0)
    back = est.back_slots
    assert np.all(src[back] == 2) and np.all(out[back] == F32(3.0))
    assert np.all(np.delete(src, back) == 3) and np.all(out == F32(3.0))


@pytest.mark.parametrize("method", ["reproject", "paper"])
def test_360_all_measured(method):
    room = rm.Room.default()
    L = hsr.PaperLayout(360)
    est = hsr.Estimator(L, method)
    pose = START
    for w in (0.0, 1.5, -0.75):
        nxt = rm.integrate(pose, rm.V, w, rm.DT)
        y = true_y(room, L, pose)
        out, src = est.step(y, *rm.relative_motion(pose, nxt))
        truth = np.minimum(room.ranges(pose, L.slot_angles), RMAX)
        assert np.all(src == 0)
        np.testing.assert_allclose(out, truth, atol=1e-6)
        pose = nxt


# ======================================================================================
# state: reset, memory bounds and drop rules
# ======================================================================================


@pytest.mark.parametrize("method", ["reproject", "paper"])
@pytest.mark.parametrize("kind,fov", [("paper", 90), ("aligned", 150)])
def test_reset_forgets(method, kind, fov):
    room = rm.Room.default()
    L = make_layout(kind, fov)
    used = hsr.Estimator(L, method)
    for w, p0, p1 in TRAJ["mixed"][:20]:
        used.step(true_y(room, L, p0), *rm.relative_motion(p0, p1))
    used.reset()
    assert used.memory.shape == (0, 2)
    fresh = hsr.Estimator(L, method)
    for w, p0, p1 in TRAJ["w=-1.5"]:
        y = true_y(room, L, p1)
        m = rm.relative_motion(p0, p1)
        a, sa = used.step(y, *m)
        b, sb = fresh.step(y, *m)
        np.testing.assert_array_equal(a, b)
        np.testing.assert_array_equal(sa, sb)
        np.testing.assert_array_equal(used.memory, fresh.memory)


def _turn_around(L, est, y, k_steps):
    """Measure once, turn by pi in place, then wait: the remembered points sit behind."""
    nan = np.full(L.n_total, np.nan, F32)
    est.step(y, 0.0, 0.0, 0.0)
    hist = [(est.memory.copy(),) + est.step(nan, 0.0, 0.0, math.pi)]
    for _ in range(k_steps):
        hist.append((est.memory.copy(),) + est.step(nan, 0.0, 0.0, 0.0))
    return hist


@pytest.mark.parametrize("max_age", [0, 1, 3, 7])
def test_memory_max_age(max_age):
    L = hsr.PaperLayout(90)
    g = Geo(L)
    y = np.full(24, np.nan, F32)
    y[g.known] = np.linspace(0.5, 2.5, 8)
    est = hsr.Estimator(L, max_age=max_age)
    nan = np.full(24, np.nan, F32)
    est.step(y, 0.0, 0.0, 0.0)
    assert len(est.memory) == 8
    for k in range(1, 10):
        out, src = est.step(nan, 0.0, 0.0, math.pi if k == 1 else 0.0)
        mem = est.memory
        if k <= max_age:
            assert len(mem) == 8  # the estimates made from them are never remembered
            # turned by pi: every point is mirrored through the robot
            pts = np.stack([y[g.known] * np.cos(g.phi[g.known]), y[g.known] * np.sin(g.phi[g.known])], 1)
            np.testing.assert_allclose(np.sort(mem, axis=0), np.sort(-pts, axis=0), atol=1e-6)
            assert np.any(src == 1)
        else:
            assert len(mem) == 0
            assert not np.any(src == 1)
            assert np.all(src == 4)


@pytest.mark.parametrize("max_points", [0, 5, 13])
def test_memory_max_points_keeps_the_newest(max_points):
    L = hsr.PaperLayout(90)
    g = Geo(L)
    est = hsr.Estimator(L, max_points=max_points)
    rng = np.random.default_rng(max_points)
    for i in range(12):
        y = np.full(24, np.nan, F32)
        y[g.known] = rng.uniform(0.3, 3.0, 8)
        est.step(y, 0.0, 0.0, 0.9)  # keep turning: old points leave the camera's view
        mem = est.memory
        assert len(mem) <= max_points
        if max_points:
            newest = np.stack([y[g.known] * np.cos(g.phi[g.known]), y[g.known] * np.sin(g.phi[g.known])], 1)
            tail = newest[-min(max_points, 8) :]
            d = np.hypot(*(tail[:, None, :] - mem[None, :, :]).transpose(2, 0, 1)).min(1)
            # A new measurement is either kept, or stands in memory as an older point on its
            # beam within free_space_margin of it (no duplicates).
            near = np.hypot(*(tail[:, None, :] - mem[None, :, :]).transpose(2, 0, 1))
            rt = np.hypot(tail[:, 0], tail[:, 1])[:, None]
            rm_ = np.hypot(mem[:, 0], mem[:, 1])[None, :]
            stand_in = (np.abs(rt - rm_) <= 0.05 + 1e-6) & (near <= rt * g.inc + 0.05)
            assert np.all((d < 1e-6) | stand_in.any(1)), "the newest points must be kept"
    if max_points == 0:
        out, src = est.step(np.full(24, np.nan, F32), 0.0, 0.0, 0.5)
        assert not np.any(src == 1)


@pytest.mark.parametrize(
    "radius,back,kept", [(0.105, 0.25, False), (0.105, 0.15, True), (0.2, 0.15, False), (0.0, 0.299, True)]
)
def test_memory_robot_radius(radius, back, kept):
    """A point measured 0.3 m ahead; turn around (it is now 0.3 m behind); back up towards it:
    once it is within robot_radius of the centre it is dropped."""
    L = hsr.AlignedLayout(90)
    est = hsr.Estimator(L, robot_radius=radius)
    y = np.full(24, np.nan, F32)
    y[0] = 0.3
    nan = np.full(24, np.nan, F32)
    est.step(y, 0.0, 0.0, 0.0)
    est.step(nan, 0.0, 0.0, math.pi)
    np.testing.assert_allclose(est.memory, [[-0.3, 0.0]], atol=1e-7)
    out, src = est.step(nan, -back, 0.0, 0.0)
    if kept:
        np.testing.assert_allclose(est.memory, [[-0.3 + back, 0.0]], atol=1e-6)
        assert src[12] == 1 and out[12] == pytest.approx(max(0.3 - back, RMIN), abs=1e-6)
    else:
        assert est.memory.shape == (0, 2)
        assert np.all(src == 4)


def test_memory_points_lie_on_their_beams():
    """est.memory holds the measured points at (beam angle, measured range). An invalid
    negative range must not become a point on the opposite bearing (a phantom obstacle behind
    the robot): the measured slot reads range_min (clamped), and nothing is estimated from it
    behind the robot."""
    L = hsr.AlignedLayout(90)
    g = Geo(L)
    y = np.full(24, np.nan, F32)
    y[g.known] = [1.0, np.inf, 0.6, -0.5, 2.0, 1.1, 0.9]
    est = hsr.Estimator(L)
    out, src = est.step(y, 0.0, 0.0, 0.0)
    assert out[g.known[3]] == F32(RMIN) and src[g.known[3]] == 0
    mem = est.memory
    b = np.arctan2(mem[:, 1], mem[:, 0])
    on_a_beam = np.abs(wrap(b[:, None] - g.phi[g.known][None, :])).min(1) < 1e-6
    assert np.all(on_a_beam), f"memory points off every beam: {mem[~on_a_beam]}"
    # the valid ones are there, at their measured ranges
    for s, v in zip(g.known, y[g.known]):
        if np.isfinite(v) and RMIN <= v < RMAX:
            p = np.array([v * math.cos(g.phi[s]), v * math.sin(g.phi[s])])
            assert np.hypot(*(mem - p).T).min() < 1e-6


def test_negative_range_no_phantom_behind():
    """Minimal: a single negative reading in front, then a step without motion or measurement:
    nothing was seen behind, so nothing can be 'geometric' there. (The NaN now in slot 0 is
    handed to the strategy, which puts the remembered point back on its own beam, in front, at
    range_min: that is no phantom.)"""
    L = hsr.AlignedLayout(90)
    y = np.full(24, np.nan, F32)
    y[0] = -0.5
    est = hsr.Estimator(L)
    est.step(y, 0.0, 0.0, 0.0)
    out, src = est.step(np.full(24, np.nan, F32), 0.0, 0.0, 0.0)
    assert np.flatnonzero(src == 1).tolist() in ([], [0]), (
        f"phantom estimate {out[src == 1]} at slots {np.flatnonzero(src == 1)}"
    )
    assert out[0] == F32(RMIN)


# ======================================================================================
# bad input
# ======================================================================================


@pytest.mark.parametrize("method", ["reproject", "paper"])
def test_bad_step_input(method):
    L = hsr.PaperLayout(90)
    est = hsr.Estimator(L, method)
    ok = np.full(24, 1.0, F32)
    with pytest.raises(ValueError, match=r"^y must have shape \(24,\), got \(23,\)"):
        est.step(np.ones(23, F32), 0, 0, 0)
    with pytest.raises(ValueError, match=r"^y must have shape \(24,\), got \(24, 1\)"):
        est.step(np.ones((24, 1), F32), 0, 0, 0)
    with pytest.raises(ValueError, match=r"^y must have shape \(24,\), got \(8,\)"):
        est.step(np.ones(8, F32), 0, 0, 0)  # the camera's beams, not sorted
    with pytest.raises(TypeError, match=r"^y must be a float array, got int64"):
        est.step(np.ones(24, np.int64), 0, 0, 0)
    with pytest.raises(TypeError, match=r"^y must be a numpy\.ndarray, got list"):
        est.step([1.0] * 24, 0, 0, 0)
    for m, name in [((math.nan, 0, 0), "dx"), ((0, math.inf, 0), "dy"), ((0, 0, -math.inf), "dtheta")]:
        with pytest.raises(ValueError, match=rf"^{name} must be finite"):
            est.step(ok, *m)
    with pytest.raises(ValueError, match=r"^w must be finite"):
        est.step_velocity(ok, 0.1, math.nan, 0.2)
    with pytest.raises(ValueError, match=r"^dt must be >= 0"):
        est.step_velocity(ok, 0.1, 0.1, -0.2)
    # strided and float64 y are fine and equal to the contiguous float32 one
    big = np.repeat(np.linspace(0.5, 2, 24).astype(np.float64), 2)
    a, sa = hsr.Estimator(L, method).step(big[::2], 0, 0, 0)
    b, sb = hsr.Estimator(L, method).step(np.ascontiguousarray(big[::2], F32), 0, 0, 0)
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(sa, sb)


@pytest.mark.parametrize(
    "kw,match",
    [
        # a band option of the estimator must be the layout's (the band is the layout's)
        (dict(range_min=-0.1), r"^range_min=-0\.1 disagrees with the layout's range_min=0\.12"),
        (dict(range_min=3.5), r"^range_min=3\.5 disagrees with the layout's range_min=0\.12"),
        (dict(range_max=math.inf), r"^range_max=inf disagrees with the layout's range_max=3\.5"),
        (dict(range_min=math.nan), r"^range_min=nan disagrees with the layout's range_min=0\.12"),
        (dict(back_init=5.0), r"^back_init must lie in \[range_min, range_max\]"),
        (dict(back_init=0.05), r"^back_init must lie in \[range_min, range_max\]"),
        (dict(back_init=math.nan), r"^back_init must lie in \[range_min, range_max\]"),
        (dict(prior=4.0), r"^prior must be NaN or lie in \[range_min, range_max\]"),
        (dict(prior=0.0), r"^prior must be NaN or lie in \[range_min, range_max\]"),
        (dict(max_age=-1), r"^max_age must be in \[0, 2147483647\], got -1"),
        (dict(max_points=-1), r"^max_points must be in \[0, 2147483647\], got -1"),
        (dict(robot_radius=-0.1), r"^robot_radius must be finite and >= 0"),
        (dict(robot_radius=math.nan), r"^robot_radius must be finite and >= 0"),
        (
            dict(method="kalman"),
            r"^method must be one of 'paper', 'reproject', 'none', 'interpolate', 'map', got 'kalman'",
        ),
    ],
)
def test_bad_options_value_error(kw, match):
    kw = dict(kw)
    method = kw.pop("method", "reproject")
    with pytest.raises(ValueError, match=match):
        hsr.Estimator(hsr.PaperLayout(90), method, **kw)


@pytest.mark.parametrize("layout", [hsr.PaperLayout, hsr.AlignedLayout])
@pytest.mark.parametrize(
    "band,match",
    [
        ((-0.1, 3.5), r"^range_min must be >= 0"),
        ((3.5, 3.5), r"^range_min must be < range_max"),
        ((4.0, 3.5), r"^range_min must be < range_max"),
        ((0.12, math.inf), r"^range_max must be finite, got inf"),
        ((math.nan, 3.5), r"^range_min must be finite, got nan"),
        ((0.12, math.nan), r"^range_max must be finite, got nan"),
    ],
)
def test_bad_band_through_the_layout(layout, band, match):
    """An invalid range band is rejected where the band is set -- the layout -- naming it."""
    with pytest.raises(ValueError, match=match):
        layout(90, 24, *band)


@pytest.mark.parametrize("kw", [dict(max_age=1.5), dict(max_points="many"), dict(robot_radius=None)])
def test_bad_option_types_name_the_option(kw):
    (name,) = kw
    with pytest.raises(TypeError, match=name):
        hsr.Estimator(hsr.PaperLayout(90), **kw)


def test_bad_layout_and_unknown_option():
    with pytest.raises(TypeError):
        hsr.Estimator(hsr.ScanSpec.from_fov(90))
    with pytest.raises(TypeError, match="colour"):
        hsr.Estimator(hsr.PaperLayout(90), colour=1.0)


# ======================================================================================
# methods "none" and "interpolate" (issue 12), the intake contract, hostile input (issue 16)
# ======================================================================================


def interpolate_numpy(angles, y, known, rmax):
    """Independent reference of method "interpolate": per unmeasured slot, the measured slots
    just before and after it counter-clockwise, and np.interp over ccw angle between them."""
    a = np.asarray(angles, dtype=np.float64)
    yy = np.asarray(y, dtype=F32).astype(np.float64)
    meas = [s for s in known if not np.isnan(yy[s])]
    n = len(a)
    out = np.empty(n)
    src = np.empty(n, np.uint8)
    if not meas:
        return np.full(n, rmax), np.full(n, 4, np.uint8)
    val = {s: (rmax if yy[s] == np.inf else RMIN if yy[s] == -np.inf else yy[s]) for s in meas}
    for s in range(n):
        if s in val:
            out[s], src[s] = val[s], 0
            continue
        back = np.array([np.remainder(a[s] - a[m], TWO_PI) for m in meas])
        fwd = np.array([np.remainder(a[m] - a[s], TWO_PI) for m in meas])
        p, q = meas[int(np.argmin(back))], meas[int(np.argmin(fwd))]
        db, df = back.min(), fwd.min()
        out[s] = np.interp(db, [0.0, db + df], [val[p], val[q]])
        src[s] = 3
    return np.clip(out, F32(RMIN), F32(rmax)), src


@pytest.mark.parametrize("kind,fov", [("paper", 90), ("paper", 180), ("aligned", 120), ("aligned", 200)])
def test_method_interpolate_matches_numpy(kind, fov):
    L = make_layout(kind, fov)
    g = Geo(L)
    rng = np.random.default_rng(7)
    est = hsr.Estimator(L, "interpolate")
    fresh_each_step = []
    for i in range(12):
        x = rng.uniform(0.2, 4.0, L.scan_spec.n_beams).astype(F32)
        x[rng.random(len(x)) < 0.2] = np.inf
        if i % 3 == 1:
            x[rng.integers(len(x))] = np.nan  # a beam outside the real view: not measured
        y = L.sort(np.where(x > RMAX, np.inf, x).astype(F32))
        motion = rng.uniform(-0.3, 0.3, 3)
        out, src = est.step(y, *motion)
        want, wsrc = interpolate_numpy(g.phi, y, g.known, RMAX)
        np.testing.assert_allclose(out, want, atol=2e-6)
        np.testing.assert_array_equal(src, wsrc)
        fresh_each_step.append(hsr.Estimator(L, "interpolate").step(y, 0.0, 0.0, 0.0))
        # memoryless: the same as a fresh estimator, whatever came before and the motion
        np.testing.assert_array_equal(out, fresh_each_step[-1][0])
    out, src = est.step(np.full(24, np.nan, F32), 0, 0, 0)
    assert np.all(src == 4) and np.all(out == F32(RMAX))
    out, src = hsr.Estimator(L, "interpolate", prior=1.5).step(np.full(24, np.nan, F32), 0, 0, 0)
    assert np.all(out == F32(1.5))


@pytest.mark.parametrize("kind,fov", [("paper", 90), ("aligned", 120), ("paper", 360)])
def test_method_none_reads_range_max(kind, fov):
    L = make_layout(kind, fov, range_max=4.0)
    g = Geo(L)
    est = hsr.Estimator(L, "none")
    rng = np.random.default_rng(3)
    for _ in range(5):
        y = np.full(24, np.nan, F32)
        y[g.known] = rng.uniform(0.0, 5.0, len(g.known))
        if len(g.known) > 2:
            y[g.known[1]] = np.nan
            y[g.known[2]] = -np.inf
        out, src = est.step(y, *rng.uniform(-1, 1, 3))
        meas = ~np.isnan(y) & g.is_known
        want = np.where(meas, np.clip(np.nan_to_num(y, neginf=RMIN), F32(RMIN), F32(4.0)), F32(4.0))
        np.testing.assert_array_equal(out, want.astype(F32))
        np.testing.assert_array_equal(src, np.where(meas, 0, 4))
        assert est.memory.shape == (0, 2)


@pytest.mark.parametrize("method", hsr.estimator.METHODS)
def test_intake_minus_inf_reads_range_min_and_nan_is_not_measured(method):
    L = hsr.PaperLayout(90, range_min=0.2, range_max=5.0)
    y = L.sort(np.array([-np.inf, np.inf, np.nan, 4.0, 1.0, 1.0, 1.0, 1.0], F32))
    s_minf, s_inf, s_nan, s_4 = L.slot_of_beam[:4]
    out, src = hsr.Estimator(L, method).step(y, 0, 0, 0)
    assert out[s_minf] == F32(0.2) and src[s_minf] == hsr.Source.MEASURED  # never range_max
    assert out[s_inf] == F32(5.0) and src[s_inf] == hsr.Source.MEASURED
    assert src[s_nan] != hsr.Source.MEASURED
    assert out[s_4] == F32(4.0) and src[s_4] == hsr.Source.MEASURED


@pytest.mark.parametrize("method", ["paper", "reproject"])
def test_nan_in_a_known_slot_is_filled_from_memory(method):
    """A beam that leaves the camera's real view (NaN) is handed to the strategy: standing
    still, the remembered 1 m point fills it (geometric), not range_max."""
    L = hsr.AlignedLayout(90)
    g = Geo(L)
    est = hsr.Estimator(L, method)
    y = np.full(24, np.nan, F32)
    y[g.known] = 2.0
    y[0] = 1.0
    est.step(y, 0, 0, 0)
    y[0] = np.nan
    out, src = est.step(y, 0, 0, 0)
    assert src[0] == hsr.Source.GEOMETRIC and out[0] == pytest.approx(1.0, abs=1e-6)


def test_source_comes_from_the_core():
    assert {m.name: int(m) for m in hsr.Source} == {k: int(v) for k, v in _core.Source.__members__.items()}
    assert [m.name for m in hsr.Source] == ["MEASURED", "GEOMETRIC", "BACK_VALUE", "INTERPOLATED", "PRIOR", "MAPPED"]


def test_strategies_are_separate_core_classes():
    L = hsr.PaperLayout(90)
    kinds = {m: type(hsr.Estimator(L, m)._impl) for m in hsr.estimator.METHODS}
    assert kinds == {
        "paper": _core.PaperEstimator,
        "reproject": _core.ReprojectEstimator,
        "none": _core.NoneEstimator,
        "interpolate": _core.InterpolateEstimator,
        "map": _core.MapEstimator,
    }
    assert all(issubclass(k, _core.Estimator) for k in kinds.values())
    assert not hasattr(_core.NoneConfig(), "back_init")
    assert hsr.Estimator(L, "paper", back_init=2.0)._impl.config.back_init == 2.0
    assert hsr.Estimator(L, "reproject", max_age=7)._impl.config.max_age == 7
    # map_X sets the map's X; reproject's max_age is not the map's
    both = dict(max_age=7, map_max_age=11)
    assert hsr.Estimator(L, "map", **both)._impl.config.max_age == 11
    assert hsr.Estimator(L, "reproject", **both)._impl.config.max_age == 7


@pytest.mark.parametrize("method", hsr.estimator.METHODS)
def test_huge_motion_does_not_crash(method):
    """Issue 16: this sequence segfaulted the paper estimator (d*d overflowed, eta became NaN,
    NaN was cast to an index)."""
    L = hsr.PaperLayout(90)
    E = hsr.Estimator(L, method=method)
    y = L.sort(np.full(8, 2, np.float32))
    E.step(y, 0.01, 0, 0.01)
    for motion in [
        (1e300, 0, 0),
        (0, 1e300, 0),
        (-1.7e308, 0, 0),
        (1e154, 1e154, 0.5),
        (0, 0, 1e300),
        (1.7e308, 0, 0),
        (-1.7e308, 0, 0),
        (1e200, 0, 1e-12),
    ]:
        out, src = E.step(y, *motion)
        assert np.all(np.isfinite(out)) and np.all(out >= F32(RMIN)) and np.all(out <= F32(RMAX))
        assert np.all(src <= 4)


@pytest.mark.parametrize("method", hsr.estimator.METHODS)
def test_bad_motion_names_the_argument(method):
    E = hsr.Estimator(hsr.PaperLayout(90), method)
    y = np.full(24, 1.0, F32)
    for i, name in enumerate(("dx", "dy", "dtheta")):
        for bad in (math.nan, math.inf, -math.inf):
            m = [0.0, 0.0, 0.0]
            m[i] = bad
            with pytest.raises(ValueError, match=name):
                E.step(y, *m)
        for bad in ("1", None, True, 1j):
            m = [0.0, 0.0, 0.0]
            m[i] = bad
            with pytest.raises(TypeError, match=name):
                E.step(y, *m)
    E.step(y, np.float32(0.1), np.int64(0), 0)  # numpy scalars are numbers
    with pytest.raises(ValueError, match="v"):
        E.step_velocity(y, math.nan, 0.0, 0.1)
    with pytest.raises(TypeError, match="dt"):
        E.step_velocity(y, 0.1, 0.0, "0.2")


def test_out_of_range_ints_are_value_errors_naming_the_argument():
    L = hsr.PaperLayout(90)
    with pytest.raises(ValueError, match="max_points"):
        hsr.Estimator(L, max_points=2**31)
    with pytest.raises(ValueError, match="max_age"):
        hsr.Estimator(L, max_age=2**63)
    with pytest.raises(ValueError, match="max_age"):
        hsr.Estimator(L, "paper", max_age=-1)  # every field is checked, whichever the method
    with pytest.raises(ValueError, match="back_init"):
        hsr.Estimator(L, "none", back_init=9.0)
    hsr.Estimator(L, max_points=2**31 - 1)
    with pytest.raises(TypeError, match="method"):
        hsr.Estimator(L, method=1)
    with pytest.raises(ValueError, match="method"):
        hsr.Estimator(L, method="kalman")
