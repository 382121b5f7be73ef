"""The camera model (hsr.sim.sensors.CameraModel) and the too-close state end to end.

References are closed-form: a wall at a known distance, the planner's range band, the
D435 figures the model's docstring derives (RMS = k z^2), binomial bounds on drawn rates.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hsr.layout import DEFAULT_PLANNER
from hsr.sim import NavEnv
from hsr.sim.sensors import CAMERA_MODELS, CameraModel, DepthCamera, DepthCameraConfig
from hsr.sim.world import Box, Cylinder, World

RANGE_MIN, RANGE_MAX = DEFAULT_PLANNER.range_min, DEFAULT_PLANNER.range_max


def _wall_client(client, x: float):
    """A 4 m wide, 1 m high wall whose face is the plane x = ``x`` (no arena)."""
    import pybullet as p

    col = p.createCollisionShape(p.GEOM_BOX, halfExtents=[0.05, 2.0, 0.5], physicsClientId=client)
    p.createMultiBody(0, col, basePosition=[x + 0.05, 0.0, 0.5], physicsClientId=client)
    return client


def test_ideal_is_identity_and_realsense_has_the_datasheet_figures():
    cfg = DepthCameraConfig(fov_deg=120.0, x=0.1)
    assert CameraModel.ideal().apply(cfg) is cfg
    rs = CameraModel.realsense().apply(cfg)
    assert (rs.fov_deg, rs.x) == (120.0, 0.1)  # the mount and FOV are kept
    assert rs.columns_per_90deg == round(848 * 90 / 87)  # 848 columns over 87 degrees
    assert rs.depth_min == 0.28 and rs.too_close and rs.column_rays
    assert not DepthCameraConfig().column_rays  # the training camera: a ray per pixel
    # k = subpixel / (f * baseline), f = (848/2) / tan(87/2 deg), 0.08 subpixel, 50 mm baseline
    f = 424 / math.tan(math.radians(43.5))
    assert rs.noise_k == pytest.approx(0.08 / (f * 0.05), rel=0.02)
    assert set(CAMERA_MODELS) == {"ideal", "realsense"}
    with pytest.raises(ValueError, match="camera model"):
        CameraModel.named("kinect")


@pytest.mark.parametrize(
    "field,value,exc",
    [
        ("edge_hole_rate", 1.5, ValueError),
        ("far_hole_rate", -0.1, ValueError),
        ("frame_drop_rate", 1.0, ValueError),
        ("noise_k", -1.0, ValueError),
        ("too_close", 1, TypeError),
        ("column_rays", "yes", TypeError),
    ],
)
def test_bad_model_fields_are_named(field, value, exc):
    with pytest.raises(exc, match=field):
        DepthCameraConfig(**{field: value})
    with pytest.raises(exc, match=field):
        CameraModel("x", **{field: value})


def test_noise_grows_with_the_square_of_depth(client):
    cfg = DepthCameraConfig(
        fov_deg=60.0, columns_per_90deg=60, rows=20, noise_sigma=0.0, noise_k=0.004, depth_resolution=0.0, depth_max=6.0
    )
    rng = np.random.default_rng(1)
    stds = {}
    for z in (1.0, 2.0):
        import pybullet as p

        for b in range(p.getNumBodies(physicsClientId=client)):
            p.removeBody(p.getBodyUniqueId(b, physicsClientId=client), physicsClientId=client)
        _wall_client(client, z + cfg.x)
        cam = DepthCamera(client, cfg)
        exact = cam.true_depth((0.0, 0.0, 0.0))[0]
        err = np.concatenate([(cam.capture((0.0, 0.0, 0.0), rng)[0] - exact).ravel() for _ in range(20)])
        sigma_true = cfg.noise_k * exact**2  # per pixel (off-axis pixels are deeper)
        e = err / np.tile(sigma_true.ravel(), 20)
        assert np.isfinite(e).mean() > 0.5  # most pixels see the wall
        stds[z] = float(np.std(e[np.isfinite(e)]))
        assert stds[z] == pytest.approx(1.0, abs=0.05)  # normalized by k z^2: unit variance


def test_holes_at_edges_and_far_surfaces_at_their_rates(client):
    # A wall 3 m away (far) with a near box edge in front of the left half of the image.
    import pybullet as p

    _wall_client(client, 3.0)
    col = p.createCollisionShape(p.GEOM_BOX, halfExtents=[0.05, 1.0, 0.5], physicsClientId=client)
    p.createMultiBody(0, col, basePosition=[1.05, 1.0, 0.5], physicsClientId=client)  # y in [0, 2]
    cfg = DepthCameraConfig(
        fov_deg=90.0,
        columns_per_90deg=200,
        rows=50,
        noise_sigma=0.0,
        depth_resolution=0.0,
        edge_hole_rate=0.5,
        far_hole_rate=0.2,
        far_hole_depth=2.5,
        depth_max=5.0,
    )
    cam = DepthCamera(client, cfg)
    exact = cam.true_depth((0.0, 0.0, 0.0))[0]
    rng = np.random.default_rng(2)
    frames = np.stack([cam.capture((0.0, 0.0, 0.0), rng)[0] for _ in range(10)])
    holes = np.isnan(frames)
    far = exact > 2.5
    edge = np.zeros_like(far)
    with np.errstate(invalid="ignore"):  # a return beside no return is an edge
        jump = np.abs(np.diff(np.where(np.isfinite(exact), exact, np.inf), axis=1)) > 0.1
    edge[:, 1:] |= jump
    edge[:, :-1] |= jump
    edge &= np.isfinite(exact)  # a no-return pixel is NaN anyway
    assert far.any() and edge.any() and (~far & ~edge).any()
    n_far, n_edge = 10 * (far & ~edge).sum(), 10 * (edge & ~far).sum()
    # far-only pixels: rate 0.2; near edge pixels: 0.5; near non-edge pixels: never
    assert holes[:, far & ~edge].mean() == pytest.approx(0.2, abs=4 * math.sqrt(0.16 / n_far))
    assert holes[:, edge & ~far].mean() == pytest.approx(0.5, abs=4 * math.sqrt(0.25 / n_edge))
    assert not holes[:, ~far & ~edge & np.isfinite(exact)].any()


def _low_world() -> World:
    """The stage world's walls plus obstacles lower and higher than the 0.15 m camera, so the
    realsense strip sees obstacle tops, passes over low boxes and meets the floor."""
    return World(
        "low",
        obstacles=(
            Box(1.0, 0.0, 0.2, 0.4, 0.3, height=0.1),  # below the lens: its top cap is seen
            Box(-1.0, 0.8, 0.3, 0.2, 0.0, height=0.152),  # the strip's edge at ~0.1 m off
            Cylinder(0.0, 1.2, 0.2, height=0.16),
            Cylinder(-1.2, -1.0, 0.25),
            Box(1.2, -1.3, 0.3, 0.3, 0.7),
        ),
        goals=((1.8, 1.8), (-1.8, 1.8)),
        half_size=2.5,
    )


@pytest.mark.parametrize("world", ["stage", "dense", "low"])
@pytest.mark.parametrize("model", ["realsense", "ideal"])
def test_column_rays_equal_the_per_pixel_ray_cast(client, monkeypatch, world, model):
    import hsr.sim.sensors as sensors

    w = _low_world() if world == "low" else World.named(world)
    w.build(client)
    # The ideal camera's 4 rows span 5.4 degrees: its bottom row meets the floor at 3.2 m.
    cfg = CameraModel.named(model).apply(DepthCameraConfig(fov_deg=120.0))
    exact = DepthCamera(client, dataclasses.replace(cfg, column_rays=False))
    fast = DepthCamera(client, dataclasses.replace(cfg, column_rays=True))
    cast = []
    real = sensors._hit_fractions
    monkeypatch.setattr(sensors, "_hit_fractions", lambda c, a, b, t: cast.append(len(a)) or real(c, a, b, t))
    rng = np.random.default_rng(7)
    poses = []
    while len(poses) < 6:  # poses in free space, as the robot can be
        x, y = rng.uniform(-2.3, 2.3, 2)
        if w.clearance_at(x, y) > 0.2:
            poses.append((x, y, rng.uniform(-math.pi, math.pi)))
    n_fast = 0
    for pose in poses:
        ref = exact.true_depth(pose)
        cast.clear()
        got = fast.true_depth(pose)
        n_fast += sum(cast)
        for r, g in zip(ref, got):
            np.testing.assert_array_equal(np.isnan(g), np.isnan(r))  # the same no-return mask
            np.testing.assert_allclose(g[~np.isnan(r)], r[~np.isnan(r)], rtol=0, atol=2e-5)
        # capture: the same frame (noise, holes, too-close) from the same draws
        for r, g in zip(exact.capture(pose, np.random.default_rng(1)), fast.capture(pose, np.random.default_rng(1))):
            np.testing.assert_array_equal(np.isnan(g), np.isnan(r))
            np.testing.assert_array_equal(np.isneginf(g), np.isneginf(r))
            ok = np.isfinite(r)
            assert np.abs(g[ok] - r[ok]).max(initial=0) <= 1e-3 + 1e-6  # at most a rounding step
    n_cols = sum(sc.width for sc in fast.sub_cameras)
    assert 2 * n_cols * len(poses) <= n_fast  # the two end rays of every column were cast
    if model == "realsense" and world != "low":
        # the full walls settle every column: exactly two rays a column
        assert n_fast == 2 * n_cols * len(poses)
    else:
        # low obstacles (or the floor) leave columns to cast ray by ray, fewer than all pixels
        assert 2 * n_cols * len(poses) < n_fast < (2 * n_cols + exact.n_pixels) * len(poses)


def test_seeded_noise_is_deterministic_per_env_seed():
    def run(seed):
        env = NavEnv("camera90", camera_model="realsense", max_steps=30)
        try:
            env.reset(seed=seed)
            out = [env.step(0)[4]["ranges"] for _ in range(15)]
        finally:
            env.close()
        return np.stack(out)

    a, b, c = run(3), run(3), run(4)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)


def test_frame_drops_keep_the_last_scan_at_the_rate():
    env = NavEnv("camera90", camera=DepthCameraConfig(frame_drop_rate=0.3), max_steps=500)
    try:
        _, prev = env.reset(seed=0)
        synced = []
        for _ in range(200):
            _, _, term, trunc, info = env.step(1)  # turning in place: no collision
            synced.append(info["synced"])
            if not info["synced"]:  # a dropped frame: the planner keeps the last scan
                np.testing.assert_array_equal(info["ranges"], prev["ranges"])
                np.testing.assert_array_equal(info["source"], prev["source"])
            else:  # a new frame, turning: a new scan
                assert not np.array_equal(info["ranges"], prev["ranges"])
            prev = info
            if term or trunc:
                _, prev = env.reset()
    finally:
        env.close()
    assert not all(synced[i] or synced[i - 1] for i in range(1, 200))  # drops in a row, held too
    rate = 1.0 - np.mean(synced)
    assert rate == pytest.approx(0.3, abs=4 * math.sqrt(0.21 / 200))


def _facing_wall(too_close: bool, depth_min: float = 0.2):
    """camera90 whose lens is 0.15 m from the arena's +x wall, facing it; its scan."""
    world = World.empty()
    cam = DepthCameraConfig(depth_min=depth_min, too_close=True, noise_sigma=0.0)
    env = NavEnv("camera90", world=world, camera=cam, too_close=too_close, max_steps=10)
    try:
        # robot centre 0.20 m from the wall (clearance above collision_distance 0.15), lens 0.05 ahead
        start = (world.half_size - 0.15 - cam.x, 0.0, 0.0)
        _, info = env.reset(seed=0, options={"start_pose": start})
        return env.slot_angles.copy(), info
    finally:
        env.close()


def test_too_close_wall_reads_range_min_end_to_end():
    angles, info = _facing_wall(too_close=True)
    front = np.abs(angles) < math.radians(15)
    assert front.any()
    # The truth: the wall is 0.20 m from the robot centre, nearer than the camera's Min-Z.
    assert info["laser_scan_exact"][0] == pytest.approx(0.2, abs=0.01)
    np.testing.assert_allclose(info["ranges"][front], RANGE_MIN)
    assert (info["ranges"][front] < RANGE_MAX).all()


def test_without_too_close_the_wall_is_free_space():
    angles, info = _facing_wall(too_close=False)
    front = np.abs(angles) < math.radians(15)
    # The ablation (today's reading): no return, range_max, the failure the state fixes.
    np.testing.assert_allclose(info["ranges"][front], RANGE_MAX)


def test_realsense_camera_step_is_finite_and_in_band():
    env = NavEnv("camera360", camera_model="realsense", max_steps=20)
    try:
        obs, info = env.reset(seed=1)
        for _ in range(10):
            obs, _, term, trunc, info = env.step(2)
            assert np.isfinite(obs).all() and (obs >= 0).all() and (obs <= 1).all()
            assert ((info["ranges"] >= RANGE_MIN) & (info["ranges"] <= RANGE_MAX)).all()
            if term or trunc:
                break
    finally:
        env.close()


def test_env_rejects_unknown_camera_model():
    with pytest.raises(ValueError, match="camera_model"):
        NavEnv("camera90", camera_model="kinect")
