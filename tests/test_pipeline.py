"""Tests for hsr.Pipeline: cloud(s) + motion -> the planner's ranges.

Clouds are made here by ray casting a known room (tests/room.py) and expressed in each
camera's optical frame (z forward, x right, y down); the extrinsic maps optical -> robot base
(x forward, y left, z up). Expected scans come from a float64 numpy implementation of the
homogenization contract (docs/method.md) or directly from the room's true ranges.
"""

import math
import os
import sys

import hsr
import numpy as np
import pytest
from hsr.sync import ApproximateTimeSync

sys.path.insert(0, os.path.dirname(__file__))
import room as rm  # noqa: E402

TWO_PI = 2.0 * math.pi
F32 = np.float32
RMIN, RMAX = 0.12, 3.5
MIN_H, MAX_H = 0.02, 0.6
# The references below bin whole beams, every beam in range measured: the paper's beams. The
# default setup's ray-like beams are checked against a Homogenizer with the same options in
# test_default_pipeline_is_the_default_setup (and against numpy in test_homogenize).
BINS = dict(aperture=None, mark_unseen=False)

# optical -> robot for a camera looking along +x: columns are the images of x_opt (right ->
# -y), y_opt (down -> -z) and z_opt (forward -> +x)
R_OPT = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])


def extrinsic(x, y, z, yaw):
    c, s = math.cos(yaw), math.sin(yaw)
    rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    T = np.eye(4)
    T[:3, :3] = rz @ R_OPT
    T[:3, 3] = (x, y, z)
    return T


def to_optical(T, pts_robot):
    """(M, 3) robot-frame points -> the camera's optical frame."""
    return (np.asarray(pts_robot) - T[:3, 3]) @ T[:3, :3]


def homogenize_ref(points, spec_layout, T, min_h=MIN_H, max_h=MAX_H):
    """The contract, in float64 numpy: transform, filter, bin by centred intervals, min."""
    spec = spec_layout
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    q = p @ T[:3, :3].T + T[:3, 3]
    ok = np.all(np.isfinite(q), axis=1)
    q = q[ok]
    q = q[(q[:, 2] >= min_h) & (q[:, 2] <= max_h)]
    r = np.hypot(q[:, 0], q[:, 1])
    keep = (r >= spec.range_min) & (r <= spec.range_max)
    q, r = q[keep], r[keep]
    inc, n = spec.angle_increment, spec.n_beams
    off = np.remainder(np.arctan2(q[:, 1], q[:, 0]) - (spec.angle_min - inc / 2), TWO_PI)
    k = np.floor(off / inc).astype(int)
    full = n * inc >= TWO_PI * (1 - 1e-9)
    if full:
        k = np.minimum(k, n - 1)
    out = np.full(n, np.inf)
    sel = k < n
    np.minimum.at(out, k[sel], r[sel])
    return out.astype(F32)


def beam_centre_cloud(room, pose, bearings, T, rng, heights=(0.1, 0.3, 0.55)):
    """Wall points at exactly the given robot-frame bearings (ray cast from the robot's
    centre), at several heights, plus floor points, points above the band and invalid points,
    all in the camera's optical frame. Homogenized, each bearing's beam reads the true range."""
    r = room.ranges(pose, bearings)
    r = np.where(np.isfinite(r), r, 10.0)
    pts = [np.stack([r * np.cos(bearings), r * np.sin(bearings), np.full_like(r, h)], 1) for h in heights]
    n_floor = 200
    a = rng.uniform(-math.pi, math.pi, n_floor)
    d = rng.uniform(0.2, 2.0, n_floor)
    pts.append(np.stack([d * np.cos(a), d * np.sin(a), np.zeros(n_floor)], 1))  # floor: z < min
    pts.append(np.stack([d * np.cos(a), d * np.sin(a), np.full(n_floor, 1.2)], 1))  # above max
    cloud = to_optical(T, np.concatenate(pts))
    cloud = np.concatenate([cloud, np.full((5, 3), np.nan)])
    return cloud[rng.permutation(len(cloud))]


def pinhole_cloud(room, pose, T, width=160, height=120, hfov_deg=90.0, rng=None, invalid=0.03):
    """An organized (H, W, 3) cloud of a pinhole camera at extrinsic T on a robot at pose:
    ray cast against the room's walls and the floor (z = 0), in the optical frame."""
    fx = (width / 2) / math.tan(math.radians(hfov_deg / 2))
    fy, cx, cy = fx, (width - 1) / 2, (height - 1) / 2
    v, u = np.mgrid[0:height, 0:width].astype(np.float64)
    d_opt = np.stack([(u - cx) / fx, (v - cy) / fy, np.ones_like(u)], -1)
    d_rob = d_opt @ T[:3, :3].T
    cam = rm.to_world(pose, T[None, :2, 3])[0]
    horiz = np.hypot(d_rob[..., 0], d_rob[..., 1])
    heading = pose[2] + np.arctan2(d_rob[..., 1], d_rob[..., 0])
    s_wall = room.cast(cam, heading) / horiz
    with np.errstate(divide="ignore"):
        s_floor = np.where(d_rob[..., 2] < 0, -T[2, 3] / d_rob[..., 2], np.inf)
    s = np.minimum(s_wall, s_floor)
    cloud = d_opt * s[..., None]
    if rng is not None:
        cloud[rng.random((height, width)) < invalid] = np.nan
    return cloud


POSE = (1.15, 0.85, 0.6)


# ======================================================================================
# one camera
# ======================================================================================


@pytest.mark.parametrize("kind", ["paper", "aligned"])
@pytest.mark.parametrize("fov", [90, 120, 180])
def test_camera_beam_centres_give_true_ranges(kind, fov):
    room = rm.Room.convex()
    T = extrinsic(0.0, 0.0, 0.2, 0.0)
    pipe = hsr.Pipeline.camera(fov, T, layout=kind, min_height=MIN_H, max_height=MAX_H, **BINS)
    L = pipe.layout
    rng = np.random.default_rng(fov)
    cloud = beam_centre_cloud(room, POSE, L.scan_spec.angles(), T, rng)
    truth = room.ranges(POSE, L.scan_spec.angles())
    expect = np.where(truth > RMAX, np.inf, truth)
    np.testing.assert_allclose(pipe.scan(cloud), expect, rtol=1e-6)
    out, src = pipe.step(cloud, 0.0, 0.0, 0.0)
    known = L.known_slots
    assert np.all(src[known] == 0)
    np.testing.assert_allclose(out[known], np.minimum(room.ranges(POSE, L.slot_angles[known]), RMAX), rtol=1e-6)
    assert np.all(src[L.unknown_slots] != 0)


@pytest.mark.parametrize("kind", ["paper", "aligned"])
@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_camera_pinhole_cloud(kind, dtype):
    """A realistic organized cloud: the pipeline's scan equals the numpy contract and
    layout.sort(hsr.homogenize(...)); its step equals the estimator on the sorted scan."""
    room = rm.Room.default()
    T = extrinsic(0.08, 0.0, 0.2, 0.0)
    rng = np.random.default_rng(3)
    pipe = hsr.Pipeline.camera(90, T, layout=kind, min_height=MIN_H, max_height=MAX_H, **BINS)
    L = pipe.layout
    est = hsr.Estimator(L)
    traj = rm.drive(room, (0.75, 0.62, 0.37), 6, np.random.default_rng(1))
    prev = None
    for _, p, _ in traj:
        cloud = pinhole_cloud(room, p, T, rng=rng).astype(dtype)
        scan = pipe.scan(cloud)
        assert scan.dtype == np.float32 and scan.shape == (L.scan_spec.n_beams,)
        ref = homogenize_ref(cloud, L.scan_spec, T)
        if dtype == np.float64:
            np.testing.assert_allclose(scan, ref, rtol=1e-6)
        else:
            # float32 arithmetic in the library: a point can change bins only at an edge
            np.testing.assert_allclose(scan, ref, rtol=1e-5)
        np.testing.assert_array_equal(scan, hsr.homogenize(cloud, L.scan_spec, T, MIN_H, MAX_H))
        motion = (0.0, 0.0, 0.0) if prev is None else rm.relative_motion(prev, p)
        out, src = pipe.step(cloud, *motion)
        e_out, e_src = est.step(L.sort(scan), *motion)
        np.testing.assert_array_equal(out, e_out)
        np.testing.assert_array_equal(src, e_src)
        # at the known slots: the sorted scan (+inf -> range_max), source 0
        y = L.sort(ref)
        known = L.known_slots
        assert np.all(src[known] == 0)
        np.testing.assert_allclose(
            out[known], np.clip(np.where(np.isinf(y[known]), RMAX, y[known]), RMIN, RMAX), rtol=1e-3
        )
        prev = p


def test_camera_pinhole_sees_the_room():
    """The pinhole cloud's nearest wall along each beam centre matches the room's true range
    within the beam's angular width (a sanity check of the test's own cloud generator)."""
    room = rm.Room.convex()
    T = extrinsic(0.0, 0.0, 0.2, 0.0)
    L = hsr.PaperLayout(90)
    cloud = pinhole_cloud(room, POSE, T, width=640, height=60)
    scan = homogenize_ref(cloud, L.scan_spec, T)
    inc = L.scan_spec.angle_increment
    for i, a in enumerate(L.scan_spec.angles()):
        if abs(a) > math.radians(44):  # beyond the camera's +-45 degrees
            continue
        r = room.ranges(POSE, a + np.linspace(-inc / 2, inc / 2, 401))
        assert r.min() - 1e-3 <= scan[i] <= r.max() + 1e-3


# ======================================================================================
# the two-camera rig
# ======================================================================================


FRONT = extrinsic(0.1, 0.0, 0.25, 0.0)
BACK = extrinsic(-0.1, 0.0, 0.25, math.pi)


def rig_clouds(room, pose, spec, rng):
    """Front camera: the beams strictly inside (-90, 90) degrees; back camera: the rest."""
    a = np.degrees(rm.wrap(spec.angles()))
    front = np.radians(a[(a > -90) & (a < 90)])
    back = np.radians(a[(a >= 90) | (a <= -90)])
    return beam_centre_cloud(room, pose, front, FRONT, rng), beam_centre_cloud(room, pose, back, BACK, rng)


@pytest.mark.parametrize("kind", ["paper", "aligned"])
def test_rig360_full_circle(kind):
    room = rm.Room.convex()
    pipe = hsr.Pipeline.rig360(FRONT, BACK, layout=kind, min_height=MIN_H, max_height=MAX_H, **BINS)
    L = pipe.layout
    assert pipe.n_cameras == 2
    assert L.known_slots.tolist() == list(range(24)) and L.unknown_slots.size == 0
    rng = np.random.default_rng(5)
    pose, prev = POSE, None
    for w in (0.0, 1.5, -0.75, 0.75):
        cf, cb = rig_clouds(room, pose, L.scan_spec, rng)
        motion = (0.0, 0.0, 0.0) if prev is None else rm.relative_motion(prev, pose)
        out, src = pipe.step((cf, cb), *motion)
        assert np.all(src == 0)
        truth = np.minimum(room.ranges(pose, L.slot_angles), RMAX)
        np.testing.assert_allclose(out, truth, rtol=1e-6)
        # each camera alone fills only its half; the merge is the union
        sf = pipe.homogenizers[0](cf)
        sb = pipe.homogenizers[1](cb)
        a = np.degrees(rm.wrap(L.scan_spec.angles()))
        assert np.all(np.isinf(sf[(a >= 90) | (a <= -90)]))
        assert np.all(np.isinf(sb[(a > -90) & (a < 90)]))
        prev, pose = pose, rm.integrate(pose, rm.V, w, rm.DT)


def test_rig_scan_is_min_of_cameras():
    rng = np.random.default_rng(11)
    pipe = hsr.Pipeline.rig360(FRONT, BACK, min_height=MIN_H, max_height=MAX_H, **BINS)
    spec = pipe.layout.scan_spec
    for _ in range(5):
        c = [rng.uniform([-4, -1, -4], [4, 1, 4], (3000, 3)) for _ in range(2)]
        c[1][::17] = np.nan
        expect = np.minimum(homogenize_ref(c[0], spec, FRONT), homogenize_ref(c[1], spec, BACK))
        np.testing.assert_allclose(pipe.scan(c), expect, rtol=1e-6)
        np.testing.assert_allclose(pipe.scan(tuple(c)), expect, rtol=1e-6)


# ======================================================================================
# push: pairing the rig's frames
# ======================================================================================


def test_push_pairs_frames():
    room = rm.Room.convex()
    pipe = hsr.Pipeline.rig360(FRONT, BACK, min_height=MIN_H, max_height=MAX_H, **BINS)
    assert isinstance(pipe.sync, ApproximateTimeSync) and pipe.sync.n_sources == 2
    rng = np.random.default_rng(2)
    cf, cb = rig_clouds(room, POSE, pipe.layout.scan_spec, rng)
    frames = {}
    sets = []
    for k in range(10):
        t0, t1 = 0.1 * k, 0.1 * k + 0.01
        f0, f1 = cf.copy(), cb.copy()
        frames[t0], frames[t1] = f0, f1
        sets += pipe.push(0, t0, f0)
        sets += pipe.push(1, t1, f1)
    assert len(sets) >= 8
    for j, (stamp, clouds) in enumerate(sets):
        t0, t1 = 0.1 * j, 0.1 * j + 0.01
        assert stamp == pytest.approx((t0 + t1) / 2)
        assert len(clouds) == 2
        assert clouds[0] is frames[t0] and clouds[1] is frames[t1]
    stamps = [s for s, _ in sets]
    assert stamps == sorted(stamps)
    out, src = pipe.step(sets[0][1], 0.0, 0.0, 0.0)
    assert np.all(src == 0)
    np.testing.assert_allclose(out, np.minimum(room.ranges(POSE, pipe.layout.slot_angles), RMAX), rtol=1e-6)


def _tagged(camera: int, k: int) -> np.ndarray:
    """A one-point cloud that says which camera and frame it is (x = camera, y = frame)."""
    return np.array([[camera, k, 0.0]], np.float32)


def test_push_out_of_order_arrival_and_reset():
    pipe = hsr.Pipeline.rig360(FRONT, BACK, **BINS)
    got = []
    # camera 1 runs ahead by two frames
    for k in range(6):
        got += pipe.push(1, 0.1 * k + 0.02, _tagged(1, k))
        if k >= 2:
            got += pipe.push(0, 0.1 * (k - 2), _tagged(0, k - 2))
    for stamp, (f, b) in got:
        assert f[0, 0] == 0 and b[0, 0] == 1 and f[0, 1] == b[0, 1]
        assert stamp == pytest.approx(0.1 * f[0, 1] + 0.01)
    assert len(got) >= 2
    pipe.reset()
    # after reset, nothing old is paired with the new frames
    after = (
        pipe.push(0, 5.0, _tagged(0, 50))
        + pipe.push(1, 5.01, _tagged(1, 50))
        + pipe.push(0, 5.1, _tagged(0, 51))
        + pipe.push(1, 5.11, _tagged(1, 51))
    )
    assert after
    for stamp, (f, b) in after:
        assert f[0, 1] >= 50 and b[0, 1] >= 50


def test_push_checks_its_payload_when_pushed():
    """A bad cloud or depth image is refused by push, naming it, before it is queued."""
    pipe = hsr.Pipeline.rig360(FRONT, BACK, **BINS)
    for bad, err in (
        (("x", 1), TypeError),
        (np.zeros((4, 2)), ValueError),
        (np.zeros((4, 3), np.int32), TypeError),
        (np.zeros(3), ValueError),
    ):
        with pytest.raises(err, match="cloud"):
            pipe.push(0, 0.0, bad)
    for bad, err in ((np.zeros((2, 2, 1)), ValueError), (np.zeros((2, 2), bool), TypeError), ([[1.0]], TypeError)):
        with pytest.raises(err, match="depth"):
            pipe.push_depth(0, 0.0, bad)
    assert pipe.sync.pending == (0, 0)  # nothing was queued


def test_push_depth_pairs_depth_images_and_traces_the_sets():
    """push_depth + step_depth on a rig equals the cloud path on the same images (pixel
    centres), and the trace holds each set's stamps, X, Y = layout.sort(X) and the clouds."""
    # The stamps' minimum spacing lets the set be published as soon as both images are in.
    pipe = hsr.Pipeline.rig360(FRONT, BACK, inter_message_lower_bound=0.05, **BINS)
    k = (40.0, 40.0, 31.5, 1.5)
    rng = np.random.default_rng(0)
    d0, d1 = (rng.uniform(0.5, 3.0, (4, 64)).astype(np.float32) for _ in range(2))
    trace = hsr.StepTrace()
    sets = pipe.push_depth(0, 1.0, d0, trace) + pipe.push_depth(1, 1.02, d1, trace)
    assert len(sets) == 1 and trace.sets == [(1.0, 1.02)] and trace.dropped == (0, 0)
    stamp, depths = sets[0]
    assert stamp == pytest.approx(1.01) and depths[0] is d0 and depths[1] is d1
    out = pipe.step_depth(depths, k, 0.0, 0.0, 0.0, footprint=False, trace=trace)
    clouds = [hsr.depth_to_points(d, *k) for d in (d0, d1)]
    ref = hsr.Pipeline.rig360(FRONT, BACK, **BINS)
    np.testing.assert_allclose(trace.x, ref.scan(clouds), rtol=1e-6)
    np.testing.assert_array_equal(trace.y, pipe.layout.sort(trace.x))
    for got, want in zip(trace.clouds, clouds):
        np.testing.assert_array_equal(got, want)
    np.testing.assert_allclose(out[0], ref.step(clouds, 0.0, 0.0, 0.0)[0], rtol=1e-6)
    assert trace.stepped


def test_push_needs_a_rig():
    pipe = hsr.Pipeline.camera(90)
    with pytest.raises(ValueError):
        pipe.push(0, 0.0, np.zeros((1, 3)))


# ======================================================================================
# bad input and state
# ======================================================================================


def test_pipeline_errors():
    with pytest.raises(TypeError):
        hsr.Pipeline(hsr.ScanSpec.from_fov(90))
    with pytest.raises(ValueError):
        hsr.Pipeline(hsr.PaperLayout(90), extrinsics=())
    with pytest.raises(ValueError):
        hsr.Pipeline.camera(90, layout="circular")
    with pytest.raises(ValueError):
        hsr.Pipeline.camera(90, estimator="kalman")
    pipe = hsr.Pipeline.rig360(FRONT, BACK, **BINS)
    with pytest.raises(ValueError):
        pipe.scan(np.zeros((4, 3)))  # a rig needs one cloud per camera
    with pytest.raises(ValueError):
        pipe.step([np.zeros((4, 3))] * 3, 0, 0, 0)
    with pytest.raises(ValueError):
        hsr.Pipeline.camera(90).step(np.zeros((4, 3)), math.nan, 0, 0)


def test_pipeline_reset_and_options():
    room = rm.Room.default()
    T = extrinsic(0.0, 0.0, 0.2, 0.0)
    a = hsr.Pipeline.camera(120, T, min_height=MIN_H, max_height=MAX_H, max_age=3, **BINS)
    assert a.estimator.config.max_age == 3
    traj = rm.drive(room, (0.75, 0.62, 0.37), 8, np.random.default_rng(4))
    clouds = [beam_centre_cloud(room, p, a.layout.scan_spec.angles(), T, np.random.default_rng(0)) for _, p, _ in traj]
    for (_, p0, p1), c in zip(traj, clouds):
        a.step(c, *rm.relative_motion(p0, p1))
    a.reset()
    b = hsr.Pipeline.camera(120, T, min_height=MIN_H, max_height=MAX_H, max_age=3, **BINS)
    for (_, p0, p1), c in zip(traj, clouds):
        ra, sa = a.step(c, *rm.relative_motion(p0, p1))
        rb, sb = b.step(c, *rm.relative_motion(p0, p1))
        np.testing.assert_array_equal(ra, rb)
        np.testing.assert_array_equal(sa, sb)


def test_default_pipeline_is_the_default_setup():
    # Pipeline.camera with no setup argument: hsr.names.DEFAULT (aligned slots, reproject,
    # +-1 degree beams, unseen beams NaN), the same beams as a Homogenizer given those options.
    from hsr import names

    room = rm.Room.default()
    T = extrinsic(0.08, 0.0, 0.2, 0.0)
    pipe = hsr.Pipeline.camera(90, T, min_height=MIN_H, max_height=MAX_H)
    assert isinstance(pipe.layout, hsr.AlignedLayout) and pipe.estimator.method == names.DEFAULT.estimator
    (h,) = pipe.homogenizers
    assert (h.aperture, h.mark_unseen) == (pytest.approx(math.radians(1.0)), True)
    ref = hsr.Homogenizer(pipe.layout.scan_spec, T, MIN_H, MAX_H, aperture=math.radians(1.0), mark_unseen=True)
    rng = np.random.default_rng(3)
    for _, p, _ in rm.drive(room, (0.75, 0.62, 0.37), 4, np.random.default_rng(1)):
        cloud = pinhole_cloud(room, p, T, rng=rng)
        np.testing.assert_array_equal(pipe.scan(cloud), ref(cloud))
    paper = hsr.Pipeline.camera(90, T, **names.SETUPS["paper"]._asdict())
    assert isinstance(paper.layout, hsr.PaperLayout) and paper.estimator.method == "paper"
    assert paper.homogenizers[0].aperture is None and paper.homogenizers[0].mark_unseen is False


# ======================================================================================
# the map estimator's dense scan (map_beam_spacing) and the step trace's map fields
# ======================================================================================

MAPPED = int(hsr.Source.MAPPED)
CELL_TOL = hsr.EstimatorConfig().map_cell_size * math.sqrt(2)  # a hit is off by at most a cell's diagonal


def trim_ref(x):
    """The map's reading of one camera's dense scan, by walking the circle: a no-return beam
    (+inf) is unknown (NaN) unless a return lies on both sides of it before the view's edge
    (a NaN beam)."""
    x = np.array(x, dtype=F32)
    n, out = len(x), x.copy()
    if np.isnan(x).all() or not np.isnan(x).any():
        return out
    for i in np.flatnonzero(np.isposinf(x)):
        for step in (-1, 1):
            j = (i + step) % n
            while np.isposinf(x[j]):
                j = (j + step) % n
            if np.isnan(x[j]):
                out[i] = np.nan
    return out


def test_trim_ref_hand_worked():
    from hsr.pipeline import _trim_view_edges

    n, i = np.nan, np.inf
    cases = [
        ([n, i, i, 1, i, 2, i, n], [n, n, n, 1, i, 2, n, n]),  # edges trimmed, the inside kept
        ([i, 1, i, n, i, i, 2, i], [i, 1, n, n, n, n, 2, i]),  # a view across the circle's start
        ([n, i, i, n, -i, n], [n, n, n, n, -i, n]),  # no return in a view; too close is a return
        ([1, i, 2, 3], [1, i, 2, 3]),  # no edge
    ]
    for x, want in cases:
        np.testing.assert_array_equal(trim_ref(x), np.array(want, F32))
        np.testing.assert_array_equal(_trim_view_edges(np.array(x, F32)), np.array(want, F32))


def turn_in_place(pipe, room, T, pose, dtheta, depth=False):
    """One full turn in place in steps of ``dtheta`` (a pinhole camera at T, cloud or depth
    path): the final (ranges, source) and the pose of the last step."""
    n = math.ceil(TWO_PI / dtheta)
    w, h, hfov = 160, 120, 90.0
    fx = (w / 2) / math.tan(math.radians(hfov / 2))
    k = (fx, fx, (w - 1) / 2, (h - 1) / 2)
    for i in range(n + 1):
        if i:
            pose = (pose[0], pose[1], pose[2] + dtheta)
        cloud = pinhole_cloud(room, pose, T, w, h, hfov)
        motion = (0.0, 0.0, 0.0 if i == 0 else dtheta)
        if depth:  # the optical frame's z is the depth; no return (floor beyond, sky) = 0
            d = np.where(np.isfinite(cloud[..., 2]), cloud[..., 2], 0.0).astype(F32)
            out = pipe.step_depth(d, k, *motion)
        else:
            out = pipe.step(cloud.astype(F32), *motion)
    return out, pose


@pytest.mark.parametrize("kind", ["paper", "aligned"])
@pytest.mark.parametrize("depth", [False, True], ids=["cloud", "depth"])
def test_map_turning_in_place_recovers_the_room_behind_from_the_dense_scan(kind, depth):
    """A 90 degree camera turns once round in place at the planner's hard turn (0.3 rad a
    step) in a rectangular room: with the dense scan every slot behind reads the analytic
    distance to the walls within a cell's diagonal, at least as well as from the measured
    slots alone, which leave some of them to interpolation."""
    room = rm.Room.convex()
    T = extrinsic(0.0, 0.0, 0.2, 0.0)
    errs = {}
    for spacing in (None, math.radians(1.0)):
        pipe = hsr.Pipeline.camera(
            90, T, layout=kind, estimator="map", min_height=MIN_H, max_height=MAX_H, map_beam_spacing=spacing
        )
        (out, src), pose = turn_in_place(pipe, room, T, (1.4, 1.1, 0.3), 0.3, depth)
        u = pipe.layout.unknown_slots
        want = np.minimum(room.ranges(pose, pipe.layout.slot_angles), RMAX)
        errs[spacing] = np.abs(out[u] - want[u])
        if spacing is None:
            assert np.any(src[u] != MAPPED)  # the slots alone leave gaps in the walls
        else:
            assert np.all(src[u] == MAPPED)
            np.testing.assert_allclose(out[u], want[u], atol=CELL_TOL)
    assert errs[math.radians(1.0)].mean() <= errs[None].mean()


def test_map_dense_scan_of_a_rig_merges_both_cameras():
    """A rig of two 150 degree pinholes, one step from depth images: the map's occupied cells
    lie on the room's walls, and they cover the front camera's and the back camera's views
    at a few degrees' spacing (the 24 slots alone leave 15 degree gaps)."""
    room = rm.Room.convex()
    pose = (1.4, 1.1, 0.3)
    w, h, hfov = 200, 60, 150.0
    fx = (w / 2) / math.tan(math.radians(hfov / 2))
    k = (fx, fx, (w - 1) / 2, (h - 1) / 2)
    depths = []
    for E in (FRONT, BACK):
        z = pinhole_cloud(room, pose, E, w, h, hfov)[..., 2]
        depths.append(np.where(np.isfinite(z), z, 0.0).astype(F32))
    sectors = {}
    for spacing in (None, math.radians(1.0)):
        pipe = hsr.Pipeline.rig360(
            FRONT, BACK, estimator="map", min_height=MIN_H, max_height=MAX_H, map_beam_spacing=spacing
        )
        trace = hsr.StepTrace()
        pipe.step_depth(depths, k, 0.0, 0.0, 0.0, trace=trace)
        cells = trace.map_occupied
        world = rm.to_world(pose, cells[:, :2])
        assert np.all(room.clearance(world[:, 0], world[:, 1]) <= CELL_TOL)
        bearing = np.degrees(np.arctan2(cells[:, 1], cells[:, 0]))
        seen = np.zeros(72, bool)  # 5 degree sectors from -180
        seen[np.floor((bearing + 180) / 5).astype(int) % 72] = True
        sectors[spacing] = seen
    lo = np.arange(72) * 5 - 180  # each sector's lower edge
    in_view = (np.abs(lo + 2.5) < 70) | (np.abs(lo + 2.5) > 110)  # front: |a| < 75, back: |a| > 105
    assert sectors[math.radians(1.0)][in_view].all()
    assert not sectors[None][in_view].all()


@pytest.mark.parametrize("method", ["paper", "reproject", "none", "interpolate"])
def test_map_beam_spacing_has_no_effect_on_the_other_estimators(method):
    """Another estimator: no dense scan is made; its outputs are those of its Estimator
    stepped on layout.sort(X) and the motion alone; the trace has no confidence, no map."""
    room = rm.Room.default()
    T = extrinsic(0.08, 0.0, 0.2, 0.0)
    pipe = hsr.Pipeline.camera(90, T, estimator=method, min_height=MIN_H, max_height=MAX_H)
    assert pipe.map_homogenizers is None and pipe.map_beam_angles is None
    ref = hsr.Estimator(pipe.layout, method)
    rng = np.random.default_rng(2)
    for _, p0, p1 in rm.drive(room, (0.75, 0.62, 0.37), 10, np.random.default_rng(5)):
        cloud = pinhole_cloud(room, p1, T, rng=rng)
        m = rm.relative_motion(p0, p1)
        trace = hsr.StepTrace()
        r, s = pipe.step(cloud, *m, trace=trace)
        rr_, sr = ref.step(pipe.layout.sort(pipe.scan(cloud)), *m)
        np.testing.assert_array_equal(r, rr_)
        np.testing.assert_array_equal(s, sr)
        assert trace.confidence is None and trace.map_occupied is None


def test_map_observes_the_dense_scan_before_each_step():
    """map: the step's output is the Estimator's after observe(dense angles, the dense
    homogenizer's scan), on the cloud and the depth path; without it, the output differs
    (the check has teeth)."""
    room = rm.Room.default()
    T = extrinsic(0.08, 0.0, 0.2, 0.0)
    pipe = hsr.Pipeline.camera(90, T, estimator="map", min_height=MIN_H, max_height=MAX_H)
    n = 360
    angles = np.asarray(pipe.map_beam_angles)
    np.testing.assert_allclose(angles, -math.pi + np.arange(n) * TWO_PI / n, atol=1e-12)
    (h,) = pipe.map_homogenizers
    assert h.aperture is None and h.mark_unseen and h.spec.n_beams == n
    ref, plain = hsr.Estimator(pipe.layout, "map"), hsr.Estimator(pipe.layout, "map")
    dense = hsr.Homogenizer(hsr.ScanSpec(-math.pi, math.pi - TWO_PI / n, TWO_PI / n), T, MIN_H, MAX_H, mark_unseen=True)
    differs = False
    for _, p0, p1 in rm.drive(room, (0.75, 0.62, 0.37), 12, np.random.default_rng(6)):
        cloud = pinhole_cloud(room, p1, T).astype(F32)
        m = rm.relative_motion(p0, p1)
        r, s = pipe.step(cloud, *m)
        y = pipe.layout.sort(pipe.scan(cloud))
        ref.observe(angles, trim_ref(dense(cloud)))
        rr_, sr = ref.step(y, *m)
        rp, _ = plain.step(y, *m)
        np.testing.assert_array_equal(r, rr_)
        np.testing.assert_array_equal(s, sr)
        differs |= not np.array_equal(r, rp)
    assert differs


@pytest.mark.parametrize("width, coarse", [(160, False), (64, True)])
def test_map_depth_scan_uses_the_footprint_only_for_coarse_columns(width, coarse):
    """The depth path's dense scan: a 90 degree camera of 160 columns (0.72 degrees apart, finer
    than the 1 degree beams) is homogenized without the pixel footprint, one of 64 columns
    (1.79 degrees) with it; either way every beam inside the view has its pixels, and the
    beams at the view's edges that get none (the camera sits ahead of the robot's centre) are
    unknown, so the map knows no cell beyond the room's walls (a beam left empty would read
    "free to range_max" through the wall)."""
    room = rm.Room.convex()  # from its centre every wall is within range_max
    T = extrinsic(0.08, 0.0, 0.2, 0.0)
    pipe = hsr.Pipeline.camera(90, T, estimator="map", min_height=MIN_H, max_height=MAX_H)
    fx = (width / 2) / math.tan(math.radians(45))
    k = (fx, fx, (width - 1) / 2, 3.5)
    dense = hsr.Homogenizer(
        hsr.ScanSpec(-math.pi, math.pi - TWO_PI / 360, TWO_PI / 360), T, MIN_H, MAX_H, mark_unseen=True
    )
    ref = hsr.Estimator(pipe.layout, "map")
    pose = (1.5, 1.2, 0.0)
    for i in range(4):
        pose = (pose[0], pose[1], 0.4 * i)
        z = pinhole_cloud(room, pose, T, width, 8)[..., 2]
        d = np.where(np.isfinite(z), z, 0.0).astype(F32)
        m = (0.0, 0.0, 0.0 if i == 0 else 0.4)
        r, s_ = pipe.step_depth(d, k, *m)
        ref.observe(pipe.map_beam_angles, trim_ref(dense.from_depth(d, *k, footprint=coarse)))
        rr_, sr = ref.step(pipe.layout.sort(pipe.scan_depth(d, k)), *m)
        np.testing.assert_array_equal(r, rr_)
        np.testing.assert_array_equal(s_, sr)
        cells = pipe.estimator.known_cells
        world = rm.to_world(pose, cells[:, :2])
        outside = ~room.inside(world[:, 0], world[:, 1]) & (room.clearance(world[:, 0], world[:, 1]) > CELL_TOL)
        assert not outside.any(), world[outside]
    if coarse:  # without the footprint some beams would get no pixel
        x = dense.from_depth(d, *k, footprint=False)
        assert np.isposinf(x).any()


def test_map_trace_confidence_and_occupied_cells():
    """The trace of a map step: the estimator's per-slot confidence (1 measured, 0
    interpolated or prior, in (0, 1] mapped) and its occupied cells, each on a wall of the
    room seen from the true pose (exact odometry)."""
    room = rm.Room.default()
    T = extrinsic(0.08, 0.0, 0.2, 0.0)
    pipe = hsr.Pipeline.camera(90, T, estimator="map", min_height=MIN_H, max_height=MAX_H)
    sources = set()
    for _, p0, p1 in rm.drive(room, (0.75, 0.62, 0.37), 25, np.random.default_rng(7)):
        trace = hsr.StepTrace()
        _, src = pipe.step(pinhole_cloud(room, p1, T).astype(F32), *rm.relative_motion(p0, p1), trace=trace)
        c = trace.confidence
        assert c.dtype == np.float32 and c.shape == (24,)
        np.testing.assert_array_equal(c[src == 0], 1.0)
        assert np.all(c[(src == 3) | (src == 4)] == 0.0)
        assert np.all((c[src == MAPPED] > 0) & (c[src == MAPPED] <= 1))
        sources |= set(src.tolist())
        cells = trace.map_occupied
        assert cells.shape[1] == 3 and len(cells) > 0
        assert np.all(cells[:, 2] > 0.5)
        world = rm.to_world(p1, cells[:, :2])
        assert np.all(room.clearance(world[:, 0], world[:, 1]) <= CELL_TOL)
    assert {0, MAPPED} <= sources


def test_map_a_refused_motion_leaves_no_beams_for_the_next_step():
    """A step refused for its motion (after its frame was homogenized) observes nothing: the
    next step equals that of a pipeline that never saw the refused one. The refused frames
    are 120 degree views of walls 0.6 m round the robot, where the room has none: the next
    step's slots beside its 90 degree view, which it does not measure, would be cast into
    them."""
    room = rm.Room.default()
    pose = (1.6, 1.3, 0.37)
    near = rm.Room(rm.box(pose[0] - 0.6, pose[1] - 0.6, pose[0] + 0.6, pose[1] + 0.6))
    T = extrinsic(0.08, 0.0, 0.2, 0.0)
    a, b = (hsr.Pipeline.camera(90, T, estimator="map", min_height=MIN_H, max_height=MAX_H) for _ in range(2))
    c0 = pinhole_cloud(room, pose, T).astype(F32)
    refused = pinhole_cloud(near, pose, T, hfov_deg=120.0).astype(F32)
    depth = np.where(np.isfinite(refused[..., 2]), refused[..., 2], 0.0).astype(F32)
    for p in (a, b):
        p.step(c0, 0.0, 0.0, 0.0)
    for bad, exc in ((math.nan, ValueError), (math.inf, ValueError), ("x", TypeError)):
        with pytest.raises(exc, match="dtheta"):
            a.step(refused, 0.0, 0.0, bad)
        with pytest.raises(exc, match="dx"):
            a.step_depth(depth, (80.0, 80.0, 79.5, 59.5), bad, 0.0, 0.0)
    turned = pinhole_cloud(room, (pose[0], pose[1], pose[2] + 0.6), T).astype(F32)
    (ra, sa), (rb, sb) = (p.step(turned, 0.0, 0.0, 0.6) for p in (a, b))
    assert np.any(sb == MAPPED)  # slots cast into the walls seen before the turn
    np.testing.assert_array_equal(ra, rb)
    np.testing.assert_array_equal(sa, sb)


@pytest.mark.parametrize(
    "value, exc",
    [
        (0.0, ValueError),
        (-0.1, ValueError),
        (math.nan, ValueError),
        (math.inf, ValueError),
        (1e-4, ValueError),
        ("1", TypeError),
        (True, TypeError),
    ],
)
def test_map_beam_spacing_bad_values_name_it(value, exc):
    for method in ("map", "reproject"):  # checked whatever the estimator
        with pytest.raises(exc, match="map_beam_spacing"):
            hsr.Pipeline.camera(90, estimator=method, map_beam_spacing=value)


def test_map_beam_spacing_divides_the_circle():
    pipe = hsr.Pipeline.camera(90, estimator="map", map_beam_spacing=math.radians(0.7))
    n = math.ceil(360 / 0.7)  # 515 beams of 0.699 degrees
    assert len(pipe.map_beam_angles) == n
    np.testing.assert_allclose(np.diff(pipe.map_beam_angles), TWO_PI / n, rtol=1e-9)
