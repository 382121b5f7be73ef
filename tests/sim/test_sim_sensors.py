"""Laser and depth cameras against the exact geometry of the world.

- Laser ranges against the analytic distances to the walls of the empty arena.
- Laser noise: Gaussian sigma, quantization, no return -> range_max, never NaN.
- Camera points lie on the true surfaces (both backends, every FOV, sub-cameras included);
  render and raycast give the same depth; a camera facing a wall satisfies its plane equation
  within the noise.
- The rig's frame clocks and stamp jitter.
"""

from __future__ import annotations

import math

import hsr
import numpy as np
import pybullet as p
import pytest
from hsr.sim.sensors import (
    CameraRig360,
    DepthCamera,
    DepthCameraConfig,
    FrameTiming,
    Laser,
    LaserConfig,
    Rig360Config,
)
from hsr.sim.world import World

NOISE_FREE_LASER = LaserConfig(noise_sigma=0.0, resolution=0.0)


def wall_distances(x, y, angles, half=2.5):
    """Distance from (x, y) along world angles to the square arena's inner walls."""
    c, s = np.cos(angles), np.sin(angles)
    with np.errstate(divide="ignore"):
        tx = np.where(c > 0, (half - x) / c, np.where(c < 0, (-half - x) / c, np.inf))
        ty = np.where(s > 0, (half - y) / s, np.where(s < 0, (-half - y) / s, np.inf))
    return np.minimum(tx, ty)


@pytest.fixture
def empty_client():
    cid = p.connect(p.DIRECT)
    World.empty().build(cid, visual=True)
    yield cid
    p.disconnect(physicsClientId=cid)


@pytest.fixture(scope="module")
def stage_client():
    cid = p.connect(p.DIRECT)
    World.stage().build(cid, visual=True)
    yield cid
    p.disconnect(physicsClientId=cid)


# ---------------------------------------------------------------------------- laser


@pytest.mark.parametrize("pose", [(0.0, 0.0, 0.0), (1.2, -0.7, 0.4), (-2.0, 2.1, -2.5), (2.3, -2.3, math.pi)])
def test_laser_ranges_match_the_analytic_wall_distances(empty_client, pose):
    laser = Laser(empty_client, NOISE_FREE_LASER)
    assert laser.n == 360
    np.testing.assert_allclose(np.degrees(laser.angles), np.arange(360))
    exact = laser.cast(pose)
    want = wall_distances(pose[0], pose[1], pose[2] + laser.angles)
    want[want > 3.5] = np.inf  # beyond range_max: no return
    assert np.array_equal(np.isinf(exact), np.isinf(want))
    np.testing.assert_allclose(exact[np.isfinite(want)], want[np.isfinite(want)], atol=1e-9)
    # The policy's view: no return reads range_max, never NaN or inf.
    r = laser.exact_ranges(exact)
    assert r.dtype == np.float32 and np.all(np.isfinite(r))
    assert np.all(r[np.isinf(want)] == 3.5)


def test_laser_24_beams_are_the_rays_at_15_degrees(stage_client):
    full = Laser(stage_client, NOISE_FREE_LASER)
    beams = Laser(stage_client, NOISE_FREE_LASER, n_beams=24)
    np.testing.assert_allclose(np.degrees(beams.angles), np.arange(0, 360, 15))
    for pose in [(0.0, 0.0, 0.0), (0.5, 1.3, 2.0), (-1.7, -0.9, -1.0)]:
        assert np.array_equal(beams.cast(pose), full.cast(pose)[::15])
    with pytest.raises(ValueError, match="n_beams"):
        Laser(stage_client, NOISE_FREE_LASER, n_beams=7)


def test_laser_mount_offset_measures_from_the_laser(empty_client):
    laser = Laser(empty_client, LaserConfig(noise_sigma=0.0, resolution=0.0, x=0.1), n_beams=4)
    r = laser.cast((0.0, 0.0, 0.0))  # laser at x = 0.1: front wall 2.4 m away, back 2.6 m
    np.testing.assert_allclose(r, [2.4, 2.5, 2.6, 2.5], atol=1e-9)


def test_laser_noise_quantization_and_band(empty_client):
    laser = Laser(empty_client, LaserConfig())
    rng = np.random.default_rng(0)
    exact = np.full(20000, 1.5)
    r = laser.measure(exact, rng).astype(np.float64)
    # Rounded to multiples of 0.015 m.
    np.testing.assert_allclose(r / 0.015, np.round(r / 0.015), atol=1e-4)
    # Gaussian sigma 0.01 plus the rounding's uniform error: sqrt(0.01^2 + 0.015^2 / 12).
    assert abs(r.mean() - 1.5) < 1e-3
    assert r.std() == pytest.approx(math.sqrt(0.01**2 + 0.015**2 / 12), rel=0.05)
    # Extremes: too close reads range_min, no return reads exactly range_max; never NaN.
    edge = laser.measure(np.array([0.05, 0.0, np.inf, 3.6, 3.499]), rng)
    assert edge.dtype == np.float32
    assert edge[0] == pytest.approx(0.12) and edge[1] == pytest.approx(0.12)
    assert edge[2] == np.float32(3.5) and edge[3] == np.float32(3.5)
    assert 3.45 <= edge[4] <= 3.5
    assert np.all(np.isfinite(edge))
    # The same generator state gives the same noise.
    a = laser.measure(exact[:10], np.random.default_rng(7))
    b = laser.measure(exact[:10], np.random.default_rng(7))
    assert np.array_equal(a, b)


def test_laser_config_validation():
    with pytest.raises(ValueError, match="range_min"):
        LaserConfig(range_min=4.0)
    with pytest.raises(TypeError, match="n_rays"):
        LaserConfig(n_rays=360.0)
    with pytest.raises(ValueError, match="noise_sigma"):
        LaserConfig(noise_sigma=-0.01)


# ---------------------------------------------------------------------------- cameras


@pytest.mark.parametrize("fov, n_sub, width", [(90, 1, 64), (120, 1, 85), (150, 2, 53), (180, 2, 64)])
def test_sub_cameras_tile_the_field_of_view(stage_client, fov, n_sub, width):
    cam = DepthCamera(stage_client, DepthCameraConfig(fov_deg=fov))
    subs = cam.sub_cameras
    assert len(subs) == n_sub and all(sc.width == width and sc.height == 4 for sc in subs)
    assert sum(sc.fov_deg for sc in subs) == pytest.approx(fov)
    # Side by side: each sub-camera's right edge is the next one's left edge.
    for a, b in zip(subs, subs[1:]):
        assert b.yaw - a.yaw == pytest.approx(math.radians(fov / n_sub))
    for sc in subs:
        e = sc.extrinsic
        assert np.allclose(e[:3, :3].T @ e[:3, :3], np.eye(3))
        assert np.linalg.det(e[:3, :3]) == pytest.approx(1)
        assert np.allclose(e[:3, 3], (0.05, 0.0, 0.15))
        # Optical z (forward) along the sub-camera's yaw, optical y (down) along -z.
        assert np.allclose(e[:3, 2], (math.cos(sc.yaw), math.sin(sc.yaw), 0.0))
        assert np.allclose(e[:3, 1], (0.0, 0.0, -1.0))


def _world_points(cam, depths, pose):
    """Each valid pixel's point in the world frame, from hsr.depth_to_points and the extrinsic."""
    x, y, yaw = pose
    c, s = math.cos(yaw), math.sin(yaw)
    out = []
    for sc, depth in zip(cam.sub_cameras, depths):
        cloud = hsr.depth_to_points(depth, *sc.intrinsics)
        pts = cloud.reshape(-1, 3).astype(np.float64)
        pts = pts[np.all(np.isfinite(pts), axis=1)]
        rob = pts @ sc.extrinsic[:3, :3].T + sc.extrinsic[:3, 3]
        wx = x + c * rob[:, 0] - s * rob[:, 1]
        wy = y + s * rob[:, 0] + c * rob[:, 1]
        out.append(np.stack([wx, wy, rob[:, 2]], 1))
    return np.concatenate(out)


@pytest.mark.parametrize("backend", ["raycast", "render"])
@pytest.mark.parametrize("fov", [90, 120, 150, 180])
def test_camera_points_lie_on_the_true_surfaces(stage_client, backend, fov):
    """Noise-free: every point is on an obstacle or wall surface (|clearance| ~ 0) or on the
    floor (z ~ 0), to the 64-gon's 0.1 mm (0.5 mm allowed for float32 clouds)."""
    world = World.stage()
    cfg = DepthCameraConfig(fov_deg=fov, rows=8, vertical_fov_deg=40.0, noise_sigma=0.0, depth_resolution=0.0)
    cam = DepthCamera(stage_client, cfg, backend)
    rng = np.random.default_rng(fov)
    n_floor = n_wall = 0
    for _ in range(6):
        while True:
            pose = (*rng.uniform(-2.0, 2.0, 2), rng.uniform(-math.pi, math.pi))
            if world.clearance(pose[0], pose[1]) > 0.4:
                break
        w = _world_points(cam, cam.capture(pose, None), pose)
        dist = np.minimum(np.abs(world.clearance(w[:, 0], w[:, 1])), np.abs(w[:, 2]))
        assert dist.max() < 5e-4
        n_floor += np.sum(np.abs(w[:, 2]) < 1e-3)
        n_wall += np.sum(w[:, 2] > 0.01)
    assert n_floor > 0 and n_wall > 0, "the 40-degree view should see both the floor and walls"


@pytest.mark.parametrize("fov", [90, 150])
def test_render_and_raycast_agree(stage_client, fov):
    cfg = DepthCameraConfig(fov_deg=fov)
    a = DepthCamera(stage_client, cfg, "raycast")
    b = DepthCamera(stage_client, cfg, "render")
    rng = np.random.default_rng(1)
    total = mismatched = 0
    for _ in range(10):
        pose = (*rng.uniform(-1.5, 1.5, 2), rng.uniform(-math.pi, math.pi))
        for da, db in zip(a.true_depth(pose), b.true_depth(pose)):
            total += da.size
            same = np.isnan(da) == np.isnan(db)
            both = ~np.isnan(da) & ~np.isnan(db)
            close = np.zeros_like(same)
            close[both] = np.abs(da[both] - db[both]) < 1e-4
            mismatched += np.sum(~(close | (np.isnan(da) & np.isnan(db))))
    # Rasterization and ray casting may split a ray that grazes an edge differently.
    assert mismatched <= 0.005 * total


@pytest.mark.parametrize("backend", ["raycast", "render"])
def test_noisy_points_satisfy_the_wall_plane_within_noise(empty_client, backend):
    """Facing the east wall (x = 2.5) squarely, a pixel's depth error moves its point along
    x by the same amount: |x - 2.5| <= 5 sigma + resolution/2, spread ~ sigma."""
    cfg = DepthCameraConfig(noise_sigma=0.01, depth_resolution=0.001)
    cam = DepthCamera(empty_client, cfg, backend)
    rng = np.random.default_rng(3)
    errs = []
    for k in range(20):
        pose = (1.0, 0.3 - 0.02 * k, 0.0)
        w = _world_points(cam, cam.capture(pose, rng), pose)
        w = w[w[:, 2] > 0.02]  # the wall, not the floor
        errs.append(w[:, 0] - 2.5)
    e = np.concatenate(errs)
    assert len(e) > 1000
    assert np.abs(e).max() <= 5 * 0.01 + 0.0005
    assert abs(e.mean()) < 0.002
    assert e.std() == pytest.approx(math.sqrt(0.01**2 + 0.001**2 / 12), rel=0.1)


def test_depth_band_and_no_return(empty_client):
    cfg = DepthCameraConfig(noise_sigma=0.0, depth_resolution=0.0, depth_max=2.0)
    cam = DepthCamera(empty_client, cfg)
    (d,) = cam.capture((0.0, 0.0, 0.0), None)
    assert d.dtype == np.float32 and d.shape == (4, 64)
    assert np.all(np.isnan(d)), "the walls are 2.45 m ahead, beyond depth_max = 2.0"
    (d,) = cam.capture((1.0, 0.0, 0.0), None)
    assert np.nanmax(d) <= 2.0 and np.all(np.isfinite(d[:, 20:44]))


def test_camera_config_validation(stage_client):
    with pytest.raises(ValueError, match="fov_deg"):
        DepthCameraConfig(fov_deg=200)
    with pytest.raises(ValueError, match="depth_min"):
        DepthCameraConfig(depth_min=4.0)
    with pytest.raises(TypeError, match="rows"):
        DepthCameraConfig(rows=2.5)
    with pytest.raises(ValueError, match="backend"):
        DepthCamera(stage_client, DepthCameraConfig(), "opengl")
    with pytest.raises(ValueError, match="rng"):
        DepthCamera(stage_client, DepthCameraConfig()).capture((0, 0, 0), None)


# ---------------------------------------------------------------------------- the rig


def test_rig_frame_clocks_stamps_and_poses(stage_client):
    rig = CameraRig360(stage_client, Rig360Config(), dt=0.2)
    poses = {}

    def pose_at(t):
        poses[round(t, 9)] = True
        return (0.0, 0.0, 0.0)

    frames = rig.poll(0.0, pose_at, np.random.default_rng(0), np.random.default_rng(1))
    # Front at 0, back at 0.05 - 1/15 (its newest frame at or before t = 0), stamp order.
    assert [f[0] for f in frames] == [1, 0]
    assert frames[0][2] == pytest.approx(0.05 - 1 / 15) and frames[1][2] == pytest.approx(0.0)
    for cam, stamp, t_c, depths in frames:
        assert abs(stamp - t_c) <= 3 * 0.002 + 1e-12
        assert len(depths) == 2 and depths[0].shape == (4, 64)
    assert rig.poll(0.0, pose_at, None, np.random.default_rng(1)) == [], "no new frame yet"
    frames = rig.poll(0.2, pose_at, np.random.default_rng(0), np.random.default_rng(1))
    assert sorted(round(f[2], 9) for f in frames) == [round(0.2 - 1 / 15 + 0.05, 9), 0.2]
    # The synchronizer's bound: 3 frames per step at 15 Hz, minus two 3-sigma jitters.
    assert rig.inter_message_lower_bound() == pytest.approx([0.2 - 0.012, 0.2 - 0.012])


def test_slow_camera_skips_steps(stage_client):
    cfg = Rig360Config(back_timing=FrameTiming(rate_hz=2.5, phase_s=0.0, jitter_s=0.0))
    rig = CameraRig360(stage_client, cfg, dt=0.2)
    got = []
    for k in range(6):
        rng = np.random.default_rng(k)
        frames = rig.poll(0.2 * k, lambda t: (0.0, 0.0, 0.0), rng, rng)
        got.append(sorted(f[0] for f in frames))
    assert got == [[0, 1], [0], [0, 1], [0], [0, 1], [0]]
    assert rig.inter_message_lower_bound()[1] == pytest.approx(0.4)
