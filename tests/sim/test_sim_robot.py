"""Unicycle kinematics against the closed form; SE(2) helpers; odometry noise."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hsr.sim.robot import (
    ACTIONS,
    Odometry,
    OdometryNoise,
    RobotConfig,
    compose,
    compose_motion,
    integrate,
    relative_motion,
    wrap_angle,
)


def closed_form(pose, v, w, t):
    """Exact unicycle: a circular arc of radius v/w (a straight line for w = 0)."""
    x, y, th = pose
    if w == 0:
        return x + v * t * math.cos(th), y + v * t * math.sin(th), th
    return (
        x + v / w * (math.sin(th + w * t) - math.sin(th)),
        y - v / w * (math.cos(th + w * t) - math.cos(th)),
        wrap_angle(th + w * t),
    )


def test_defaults_are_the_papers():
    cfg = RobotConfig()
    assert (cfg.radius, cfg.height, cfg.dt, cfg.linear_velocity) == (0.105, 0.19, 0.2, 0.15)
    assert cfg.angular_velocities == ACTIONS == (1.5, 0.75, 0.0, -0.75, -1.5)
    assert cfg.n_actions == 5


@pytest.mark.parametrize("w", ACTIONS)
@pytest.mark.parametrize("pose", [(0.0, 0.0, 0.0), (1.0, -0.5, 2.0), (-2.0, 1.0, -3.0)])
def test_integrate_matches_the_closed_form(pose, w):
    cur = pose
    for k in range(1, 26):  # 5 s: errors would accumulate
        cur, motion = integrate(cur, 0.15, w, 0.2)
        want = closed_form(pose, 0.15, w, 0.2 * k)
        assert cur[:2] == pytest.approx(want[:2], abs=1e-12)
        assert wrap_angle(cur[2] - want[2]) == pytest.approx(0.0, abs=1e-12)
    # One step's motion in the starting frame: chord of the arc.
    _, (dx, dy, dth) = integrate((0.0, 0.0, 0.0), 0.15, w, 0.2)
    if w:
        assert (dx, dy) == pytest.approx((0.15 / w * math.sin(w * 0.2), 0.15 / w * (1 - math.cos(w * 0.2))))
    else:
        assert (dx, dy) == pytest.approx((0.03, 0.0))
    assert dth == pytest.approx(w * 0.2)


def test_se2_helpers_are_consistent():
    rng = np.random.default_rng(1)
    for _ in range(100):
        a = (rng.uniform(-2, 2), rng.uniform(-2, 2), rng.uniform(-math.pi, math.pi))
        m1 = tuple(rng.uniform(-0.5, 0.5, 3))
        m2 = tuple(rng.uniform(-0.5, 0.5, 3))
        b = compose(a, m1)
        got = relative_motion(a, b)
        assert got[:2] == pytest.approx(m1[:2], abs=1e-12)
        assert wrap_angle(got[2] - m1[2]) == pytest.approx(0, abs=1e-12)
        c1 = compose(compose(a, m1), m2)
        c2 = compose(a, compose_motion(m1, m2))
        assert c1[:2] == pytest.approx(c2[:2], abs=1e-12)
        assert wrap_angle(c1[2] - c2[2]) == pytest.approx(0, abs=1e-12)
    assert wrap_angle(-math.pi) == math.pi
    assert wrap_angle(3 * math.pi) == pytest.approx(math.pi)


def test_odometry_noise_is_seeded_and_has_the_stated_sigma():
    odo = Odometry((0.01, 0.002, 0.02))
    motion = (0.03, 0.0, 0.3)
    a = np.array([odo.measure(motion, np.random.default_rng(5)) for _ in range(3)])
    assert np.all(a == a[0]), "same rng state -> same reading"
    rng = np.random.default_rng(0)
    n = 20000
    sigma = np.array([0.01, 0.002, 0.02])
    r = np.array([odo.measure(motion, rng) for _ in range(n)]) - motion
    # Unbiased, to 5 standard errors per component (sigma / sqrt(n): 1.4e-5 for dy) -- a bias
    # of a tenth of a sigma is 7 standard errors.
    assert np.all(np.abs(r.mean(axis=0)) <= 5 * sigma / math.sqrt(n)), (r.mean(axis=0), 5 * sigma / math.sqrt(n))
    # The stated sigma, to 5 standard errors of a normal sample's std (sigma / sqrt(2 n)).
    np.testing.assert_allclose(r.std(axis=0), sigma, rtol=5 / math.sqrt(2 * n))
    # Independent components (|correlation| within 5 / sqrt(n)).
    c = np.corrcoef(r.T)
    assert np.all(np.abs(c[np.triu_indices(3, 1)]) <= 5 / math.sqrt(n)), c
    assert Odometry(0.0).measure(motion, None) == motion


def test_bad_inputs_raise():
    with pytest.raises(ValueError, match="dt"):
        RobotConfig(dt=0.0)
    with pytest.raises(TypeError, match="angular_velocities\\[1\\]"):
        RobotConfig(angular_velocities=(1.0, "fast"))
    with pytest.raises(ValueError, match="odom_noise.dx"):
        OdometryNoise(-0.1)
    with pytest.raises(TypeError, match="odom_noise"):
        Odometry("noisy")
    with pytest.raises(ValueError, match="rng"):
        Odometry(0.1).measure((0, 0, 0), None)
