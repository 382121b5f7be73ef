"""The camera-derived scan (camera -> hsr.Pipeline) against the exact geometry and the laser.

1. Exactness of the chain: with a noise-free camera, every homogenized beam equals the same
   binning applied to the analytic hit points of the camera's own pixel rays (numpy ray
   casting of the world data), to 1 mm: sub-cameras, extrinsics, depth_to_points, the height
   band and both layouts are all in the loop.
2. Against the true laser: on the slots the camera measures, the camera's value matches the
   noise-free 360-ray laser's minimum over the slot's beam interval (a beam is the nearest
   return within its interval: pointcloud_to_laserscan semantics), within

       tol = 4 * sqrt(2) * sigma_cam + depth_resolution + sampling

   4 sigma: a beam is the minimum of ~10-60 noisy pixels, which lies 2-4 sigma below the
   truth; sqrt(2): at 45 degrees off a 90-degree pinhole's axis a depth error stretches the
   horizontal range by 1/cos(45); sampling: the camera and the laser sample the interval at
   different angles (camera columns up to 2.3 degrees apart at 120 degrees, laser 1 degree),
   so each sampled minimum lies above the true one by at most the rise of the range within
   one sample spacing of the true minimum (0 on a wall seen square, centimetres on an
   oblique one near the interval's edge). It is computed per slot from the analytic ranges.
   This runs in the walls-only arena, where every wall point is seen from both sensors; in
   cluttered worlds the two sensors also differ on slivers narrower than one sample (a box
   corner that one laser ray grazes), which is geometry, not noise: test 1 covers those
   worlds exactly.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hsr.sim import NavEnv
from hsr.sim.sensors import DepthCameraConfig, LaserConfig, Rig360Config
from hsr.sim.world import World

CAMERAS = ("camera90", "camera120", "camera150", "camera180", "camera360")
NOISE_FREE = dict(noise_sigma=0.0, depth_resolution=0.0)
# The references here bin whole beams and every beam in range is measured: the paper's beams,
# not the default's ray-like ones (those are tested against numpy in test_homogenize/test_io).
WHOLE_BIN = dict(aperture=None, mark_unseen=False)


def _noise_free_rig() -> Rig360Config:
    return Rig360Config(
        front=DepthCameraConfig(fov_deg=180, x=0.05, **NOISE_FREE),
        back=DepthCameraConfig(fov_deg=180, x=-0.05, yaw=math.pi, **NOISE_FREE),
    )


def _cameras(env):
    return env.rig.cameras if env.rig is not None else (env.camera,)


EDGE_MARGIN = 1e-12  # rad: a hit point this close to a beam edge has no certain beam


def _beam_of(spec, a) -> tuple[np.ndarray, np.ndarray]:
    """(beam, margin) of directions ``a`` by the written contract (scan_spec.hpp), not the
    library's beam_index: beam i covers [a_i - inc/2, a_i + inc/2) with a_i = angle_min + i inc;
    k = floor(mod(a - (angle_min - inc/2), 2 pi) / inc); k >= n_beams is beam n_beams - 1 on a
    full circle (the beams tile it: the last one takes the rounding remainder) and no beam (-1)
    otherwise. margin: the distance of each direction to the nearest beam edge (0 and 2 pi
    included)."""
    inc, n = spec.angle_increment, spec.n_beams
    full = n * inc >= 2 * math.pi * (1 - 1e-9)
    assert full == spec.full_circle
    t = np.mod(np.asarray(a, dtype=np.float64) - (spec.angle_min - inc / 2), 2 * math.pi)
    t = np.where(t >= 2 * math.pi, t - 2 * math.pi, t)
    k = np.floor(t / inc).astype(np.int64)
    k = np.where(k < n, k, n - 1 if full else -1)
    edges = np.append(np.arange(n + 1) * inc, 2 * math.pi)
    margin = np.abs(t[:, None] - edges[None, :]).min(axis=1) if t.size else t
    return k, np.minimum(margin, 2 * math.pi - t)


def _analytic_beams(env, pose) -> np.ndarray:
    """Homogenize, by the reference definition, the exact hit points of every pixel ray."""
    world, spec = env.world, env.pipeline.layout.scan_spec
    x, y, yaw = pose
    c, s = math.cos(yaw), math.sin(yaw)
    beams = np.full(spec.n_beams, np.inf)
    for cam in _cameras(env):
        cfg = cam.config
        for sc in cam.sub_cameras:
            u, v = np.meshgrid(np.arange(sc.width), np.arange(sc.height))
            d_opt = np.stack([(u - sc.cx) / sc.fx, (v - sc.cy) / sc.fy, np.ones(u.shape)], -1)
            d_opt = d_opt.reshape(-1, 3)
            d = d_opt @ sc.extrinsic[:3, :3].T  # robot frame, optical z component 1
            o = sc.extrinsic[:3, 3]
            horiz = np.hypot(d[:, 0], d[:, 1])
            az = yaw + np.arctan2(d[:, 1], d[:, 0])
            ox, oy = x + c * o[0] - s * o[1], y + s * o[0] + c * o[1]
            t_obstacle = world.ray_distances(ox, oy, az) / horiz  # z-depth of the obstacle hit
            assert np.all(o[2] + d[:, 2] * t_obstacle[np.isfinite(t_obstacle)] < 0.5), "below the tops"
            with np.errstate(divide="ignore"):
                t_floor = np.where(d[:, 2] < 0, o[2] / -d[:, 2], np.inf)
            depth = np.minimum(t_obstacle, t_floor)
            ok = (depth >= cfg.depth_min) & (depth <= cfg.depth_max)
            pts = o + d[ok] * depth[ok, None]
            band = (pts[:, 2] >= 0.05) & (pts[:, 2] <= 0.25)
            r = np.hypot(pts[band, 0], pts[band, 1])
            a = np.arctan2(pts[band, 1], pts[band, 0])
            keep = (r >= spec.range_min) & (r <= spec.range_max)
            k, margin = _beam_of(spec, a[keep])
            assert np.all(margin > EDGE_MARGIN), "a hit point on a beam edge: pick another pose"
            np.minimum.at(beams, k[k >= 0], r[keep][k >= 0])
    return beams


def _poses(world, n, seed, min_clearance=0.5):
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < n:
        x, y = rng.uniform(-2.3, 2.3, 2)
        if world.clearance(x, y) >= min_clearance:
            out.append((float(x), float(y), float(rng.uniform(-math.pi, math.pi))))
    return out


@pytest.mark.parametrize("sensor", CAMERAS)
@pytest.mark.parametrize("layout", ["paper", "aligned"])
def test_camera_chain_is_exact(sensor, layout):
    backend = "render" if layout == "paper" and sensor in ("camera90", "camera180") else "raycast"
    env = NavEnv(
        sensor,
        layout=layout,
        **WHOLE_BIN,
        world=World.stage(),
        render_backend=backend,
        camera=DepthCameraConfig(**NOISE_FREE),
        rig=_noise_free_rig(),
    )
    try:
        for pose in _poses(env.world, 8, seed=len(sensor)):
            depths = [d for cam in _cameras(env) for d in cam.capture(pose, None)]
            # The env's own depth path (NavEnv._sense): from_depth, pixel centres.
            got = env.pipeline.scan_depth(depths, [sc.intrinsics for sc in env.sub_cameras], footprint=False)
            want = _analytic_beams(env, pose)
            assert np.array_equal(np.isinf(got), np.isinf(want))
            np.testing.assert_allclose(got[np.isfinite(got)], want[np.isfinite(want)], atol=1e-3)
    finally:
        env.close()


def _sampling_error(world, pose, lo, hi, spacing) -> float:
    """How far a sampled minimum over [lo, hi) can lie above the true one: the largest rise of
    the exact range within ``spacing`` radians of its minimum (a sensor that samples the
    interval at most ``spacing`` apart has a sample that close to the minimum)."""
    th = np.arange(lo, hi, math.radians(0.05))
    r = np.minimum(world.ray_distances(pose[0], pose[1], pose[2] + th), 3.5)  # beyond: range_max
    i = int(np.argmin(r))
    near = np.abs(th - th[i]) <= spacing
    return float(r[near].max() - r[i])


@pytest.mark.parametrize("sensor", CAMERAS)
@pytest.mark.parametrize("layout", ["paper", "aligned"])
def test_camera_scan_matches_the_true_laser_within_noise(sensor, layout):
    cam_cfg = DepthCameraConfig()  # the default noise: sigma 0.01 m, 1 mm resolution
    env = NavEnv(
        sensor,
        layout=layout,
        **WHOLE_BIN,
        world=World.empty(),
        camera=cam_cfg,
        full_laser_scan=True,
        laser=LaserConfig(noise_sigma=0.0, resolution=0.0),
    )
    try:
        lay = env.pipeline.layout
        inc = lay.scan_spec.angle_increment
        laser_angles = np.radians(np.arange(360))
        # The coarser of the two samplings: the camera's widest column spacing (1/fx at the
        # pinhole's centre, 20% added for the 5 cm parallax), the laser's 1 degree.
        widest_column = max(1.2 / sc.fx for cam in _cameras(env) for sc in cam.sub_cameras)
        spacing = max(widest_column, math.radians(1.0))
        half_fov = math.radians(float(sensor[6:]) / 2) if sensor != "camera360" else math.inf
        noise = 4 * math.sqrt(2) * cam_cfg.noise_sigma + cam_cfg.depth_resolution
        checked = 0
        for k, pose in enumerate(_poses(env.world, 12, seed=7)):
            _, info = env.reset(seed=k, options={"start_pose": pose})
            for s in lay.known_slots:
                a = lay.slot_angles[s]
                lo, hi = a - inc / 2, a + inc / 2
                # The slots the camera sees: the whole beam interval inside the field of view
                # (2 degrees inside: the camera's optical centre is 5 cm ahead of the laser's).
                if max(abs(lo), abs(hi)) > half_fov - math.radians(2):
                    continue
                assert info["source"][s] == 0, "a slot in view is measured"
                d = (laser_angles - a + math.pi) % (2 * math.pi) - math.pi
                ref = info["laser_scan_360"][(d >= -inc / 2) & (d < inc / 2)].min()
                tol = noise + _sampling_error(env.world, pose, lo, hi, spacing)
                assert abs(info["ranges"][s] - ref) <= tol, (pose, s, info["ranges"][s], ref, tol)
                checked += 1
        assert checked >= 12 * 3
    finally:
        env.close()
