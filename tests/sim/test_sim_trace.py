"""The step trace (NavEnv(trace=True), info["trace"]) against independent references, its
cost-free off state (a traced run is bit-identical), the depth path, NavEnvConfig, the lazy
Gymnasium registration and the start-pose checks."""

from __future__ import annotations

import math
import subprocess
import sys

import gymnasium as gym
import hsr
import numpy as np
import pytest
from hsr.sim import NavEnv, NavEnvConfig
from hsr.sim.sensors import FrameTiming, Rig360Config


def _run(env, steps, seed):
    rng = np.random.default_rng(seed)
    out = [env.reset(seed=seed)]
    for _ in range(steps):
        out.append(env.step(int(rng.integers(5))))
        if out[-1][2] or out[-1][3]:
            out.append(env.reset())
    env.close()
    return out


@pytest.mark.parametrize("sensor", ["laser", "camera90", "camera150", "camera360"])
def test_a_traced_run_is_bit_identical(sensor):
    kw = dict(seed=4, odom_noise=0.01, max_steps=15)
    plain = _run(NavEnv(sensor, **kw), 25, 4)
    traced = _run(NavEnv(sensor, trace=True, **kw), 25, 4)
    assert len(plain) == len(traced)
    for a, b in zip(plain, traced):
        np.testing.assert_array_equal(a[0], b[0])  # the observation
        ia, ib = a[-1], b[-1]
        assert "trace" not in ia and isinstance(ib["trace"], hsr.StepTrace)
        assert set(ib) - set(ia) == {"trace"}
        for k in ia:
            np.testing.assert_array_equal(ia[k], ib[k], err_msg=k)
        assert a[1:-1] == b[1:-1]  # reward, terminated, truncated


def test_camera_trace_against_the_stages_run_alone():
    """Each traced quantity recomputed from the one before by the public stage functions:
    clouds = depth_to_points(depth), X = a fresh Homogenizer's bins of the clouds (the pipeline
    takes the C++ depth path), Y = layout.sort(X)."""
    env = NavEnv("camera90", trace=True, seed=0)
    try:
        env.reset(seed=0)
        (sc,) = env.sub_cameras
        cfg = env.config  # the default camera setup: its beam options, its layout
        h = hsr.Homogenizer(
            env.pipeline.layout.scan_spec, sc.extrinsic, 0.05, 0.25, aperture=cfg.aperture, mark_unseen=cfg.mark_unseen
        )
        layout = {"paper": hsr.PaperLayout, "aligned": hsr.AlignedLayout}[cfg.layout](90)
        for a in (0, 1, 2, 3, 4, 2, 2):
            t = env.step(a)[-1]["trace"]
            ((k, depth),) = t.depths
            assert k == 0 and depth.dtype == np.float32 and depth.shape == (sc.height, sc.width)
            np.testing.assert_array_equal(t.clouds[0], hsr.depth_to_points(depth, *sc.intrinsics))
            # One pinhole looking ahead: the depth path equals the cloud path bit for bit.
            np.testing.assert_array_equal(t.x, h(t.clouds[0]))
            np.testing.assert_array_equal(t.y, layout.sort(t.x))
            assert t.stepped and t.sets == [] and t.dropped is None
    finally:
        env.close()


def test_wide_camera_depth_path_matches_the_cloud_path():
    """Sub-cameras yawed off the front: the depth path transforms in double precision, the
    cloud path rounds the points to float32 first; they agree to float32 rounding."""
    env = NavEnv("camera150", trace=True, seed=1)
    try:
        env.reset(seed=1)
        for a in (0, 4, 2, 1, 3):
            t = env.step(a)[-1]["trace"]
            ref = env.pipeline.scan(t.clouds)  # the cloud path on the same images
            assert np.array_equal(np.isinf(ref), np.isinf(t.x))
            np.testing.assert_allclose(t.x[np.isfinite(ref)], ref[np.isfinite(ref)], rtol=1e-6)
    finally:
        env.close()


def test_rig_trace_holds_the_sets_and_drops():
    """A 4 Hz back camera: steps without a new pair trace images (the front's) but no step;
    a step happens exactly when the back camera delivers, 4 Hz x 20 steps of 0.2 s = 16 times
    (+-1 for the stamps' jitter at the steps' edges); the stamps of each set lie within
    max_interval; drops are the synchronizer's counters."""
    rig = Rig360Config(back_timing=FrameTiming(4.0, 0.05, 0.002))
    env = NavEnv("camera360", rig=rig, trace=True, seed=0)
    try:
        env.reset(seed=0)
        stepped = 0
        for i in range(20):
            info = env.step(2)[-1]
            t = info["trace"]
            assert t.stepped == info["synced"] == (t.x is not None)
            assert t.dropped == env.pipeline.sync.dropped and len(t.dropped) == 4
            for stamps in t.sets:
                assert len(stamps) == 4 and max(stamps) - min(stamps) <= rig.max_interval
            cams = sorted(k for k, _ in t.depths)
            if t.stepped:
                stepped += 1
                assert t.sets and len(t.clouds) == 4
                np.testing.assert_array_equal(t.y, env.pipeline.layout.sort(t.x))
                assert cams == [0, 1, 2, 3], i  # the new back pair and the front's images
            else:
                assert cams == [0, 1], i  # the front's images, traced though unused
                assert t.sets == [] and t.clouds is None and t.y is None
        assert 15 <= stepped <= 17, stepped
    finally:
        env.close()


def test_config_and_keywords_build_the_same_env():
    cfg = NavEnvConfig(sensor="camera120", layout="aligned", max_steps=9, estimator="paper")
    a, b = NavEnv(cfg, seed=2), NavEnv("camera120", layout="aligned", max_steps=9, estimator="paper", seed=2)
    c = gym.make("hsr/Nav-v0", sensor="camera120", layout="aligned", max_steps=9, estimator="paper")
    try:
        assert a.config == b.config == c.unwrapped.config
        assert a.max_steps == 9 and a.layout_kind == "aligned" and a.estimator_kind == "paper"
        ra, rb = _run(a, 12, 2), _run(b, 12, 2)
        for x, y in zip(ra, rb):
            np.testing.assert_array_equal(x[0], y[0])
        with pytest.raises(TypeError, match="unknown options"):
            NavEnv("laser", max_step=3)
        with pytest.raises(ValueError, match="layout"):
            NavEnvConfig(layout="nope")
        with pytest.raises(ValueError, match="max_steps"):
            NavEnv(cfg, max_steps=0)
        assert NavEnv(cfg, max_steps=3).config.max_steps == 3  # a config with overrides
    finally:
        c.close()


def test_import_hsr_registers_the_env_without_pybullet():
    code = (
        "import sys, hsr, gymnasium; assert 'pybullet' not in sys.modules; "
        "assert 'hsr.sim' not in sys.modules; "
        "env = gymnasium.make('hsr/Nav-v0', sensor='laser', max_steps=3); env.reset(seed=0); "
        "print(type(env.unwrapped).__name__); env.close()"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip().endswith("NavEnv")


@pytest.mark.parametrize("pose", [(1e9, 0.0, 0.0), (0.0, -3.0, 0.0), (2.6, 2.6, 1.0)])
def test_start_pose_outside_the_arena_is_refused(pose):
    env = NavEnv("laser")
    try:
        with pytest.raises(ValueError, match="outside the arena"):
            env.reset(options={"start_pose": pose})
        # inside an obstacle: the clearance is negative
        with pytest.raises(ValueError, match="clearance"):
            env.reset(options={"start_pose": (2.45, 0.0, 0.0)})
    finally:
        env.close()


def test_the_lasers_band_reaches_the_layout():
    """A laser of range_max 5 m: the camera's layout (its PlannerSpec) gets the band, so a wall
    4.5 m ahead reads 4.5 m on the measured slots (with the default band it would be no
    return and read range_max), and the observation scales by 5."""
    from hsr.sim import LaserConfig, World
    from hsr.sim.sensors import DepthCameraConfig

    env = NavEnv(
        "camera90",
        world=World.empty(),
        laser=LaserConfig(range_max=5.0, noise_sigma=0.0),
        camera=DepthCameraConfig(depth_max=5.0, noise_sigma=0.0),
    )
    try:
        assert (env.pipeline.layout.range_min, env.pipeline.layout.range_max) == (0.12, 5.0)
        assert env.pipeline.estimator.range_max == 5.0
        obs, info = env.reset(options={"start_pose": (-2.0, 0.0, 0.0)})
        lay = env.pipeline.layout
        ahead = [s for s in lay.known_slots if abs(lay.slot_angles[s]) < 0.05]
        assert ahead and info["source"][ahead].tolist() == [0] * len(ahead)
        np.testing.assert_allclose(info["ranges"][ahead], 4.5, atol=0.01)
        np.testing.assert_allclose(obs[ahead], info["ranges"][ahead] / 5.0, rtol=1e-6)
    finally:
        env.close()


@pytest.mark.parametrize("estimator", ["paper", "reproject"])
def test_other_estimators_step_on_y_and_the_motion_alone(estimator):
    """paper / reproject in NavEnv: each step's ranges are those of a fresh Estimator of the
    method stepped on the trace's Y and the step's odometry, nothing else (no map scan, no
    observe); the trace has no confidence and no map; the map's option changes nothing."""
    kw = dict(estimator=estimator, seed=5, odom_noise=0.01, max_steps=15)
    env = NavEnv("camera90", trace=True, **kw)
    try:
        assert env.pipeline.map_homogenizers is None
        ref = hsr.Estimator(env.pipeline.layout, estimator)
        info = env.reset(seed=5)[1]  # a reset steps the pipeline too (the first observation)
        rng = np.random.default_rng(5)
        for _ in range(30):
            t = info["trace"]
            assert info["synced"] and t.stepped
            r, s = ref.step(t.y, *info["odometry"])
            np.testing.assert_array_equal(info["ranges"], r)
            np.testing.assert_array_equal(info["source"], s)
            assert t.confidence is None and t.map_occupied is None
            _, _, term, trunc, info = env.step(int(rng.integers(5)))
            if term or trunc:
                info = env.reset()[1]
                ref.reset()
    finally:
        env.close()
    plain = _run(NavEnv("camera90", **kw), 20, 5)
    off = _run(NavEnv("camera90", estimator_options={"map_beam_spacing": None}, **kw), 20, 5)
    for a, b in zip(plain, off):
        np.testing.assert_array_equal(a[0], b[0])
        for k in a[-1]:
            np.testing.assert_array_equal(a[-1][k], b[-1][k], err_msg=k)


@pytest.mark.parametrize("sensor", ["camera90", "camera360"])
def test_map_end_to_end(sensor):
    """estimator="map" in NavEnv: a traced run is bit-identical to an untraced one; each
    traced step has the estimator's confidence (1 measured, 0 interpolated or prior, in (0, 1]
    mapped) and the map's occupied cells; some slots are mapped. camera90: the cells lie on
    the world's obstacles and walls seen from the true pose (exact odometry, noise-free
    camera; the rig's frames are captured before the step, at other poses)."""
    from hsr.sim.sensors import DepthCameraConfig

    kw = dict(estimator="map", seed=2, max_steps=40, camera=DepthCameraConfig(noise_sigma=0.0))
    plain = _run(NavEnv(sensor, **kw), 40, 2)
    env = NavEnv(sensor, trace=True, **kw)
    traced = _run(env, 40, 2)
    assert len(plain) == len(traced)
    for a, b in zip(plain, traced):
        np.testing.assert_array_equal(a[0], b[0])
        for k in a[-1]:
            np.testing.assert_array_equal(a[-1][k], b[-1][k], err_msg=k)
    tol = hsr.EstimatorConfig().map_cell_size * math.sqrt(2)  # a cell's diagonal
    sources, cells_seen = set(), 0
    for *_, info in traced[1:]:
        if "trace" not in info or not info["trace"].stepped:
            continue
        t, src = info["trace"], info["source"]
        c = t.confidence
        assert c.dtype == np.float32 and c.shape == (24,)
        np.testing.assert_array_equal(c[src == 0], 1.0)
        assert np.all(c[(src == 3) | (src == 4)] == 0.0)
        assert np.all((c[src == 5] > 0) & (c[src == 5] <= 1))
        sources |= set(src.tolist())
        x, y, yaw = info["pose"]
        cells = t.map_occupied
        cells_seen += len(cells)
        if sensor != "camera90":
            continue
        wx = x + np.cos(yaw) * cells[:, 0] - np.sin(yaw) * cells[:, 1]
        wy = y + np.sin(yaw) * cells[:, 0] + np.cos(yaw) * cells[:, 1]
        assert np.all(np.abs(env.world.clearance(wx, wy)) <= tol)
    assert 5 in sources and cells_seen > 0
