"""hsr.io and ``hsr scan``: message decoding against numpy, and whole logs written by the tests
themselves (tests/io_logs.py, straight from the simulator with rosbags) converted in all
formats, one and two cameras, depth and clouds.

References: the planner's scan computed by hsr.Pipeline from the simulator's own arrays, true
extrinsics and true poses (so everything hsr.io adds -- decoding, K, /tf_static, odometry to
motion, synchronization, writing -- must reproduce it), and the true 2-D geometry
(World.ray_distances) for the measured slots.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

pytest.importorskip("rosbags")

import hsr.io as hsr_io  # noqa: E402
import io_logs as L  # noqa: E402
from hsr import Pipeline  # noqa: E402
from hsr.cli import main  # noqa: E402
from hsr.io import (  # noqa: E402
    Bag,
    BagError,
    OdometryTrack,
    ScanConfig,
    camera_intrinsics,
    convert,
    depth_image,
    frame_pose,
    pointcloud2_xyz,
    pose_matrix,
)
from hsr.io.scan import camera_fov_deg, slot_laser_ranges  # noqa: E402
from hsr.layout import make_layout  # noqa: E402
from hsr.names import DEFAULT_LAYOUT, SETUPS  # noqa: E402

#: whole-bin beams, nothing marked (the paper's), for the references that bin whole beams
BINS = dict(aperture=None, mark_unseen=False)
from rosbags.highlevel import AnyReader  # noqa: E402

DEPTH = "/camera/depth/image_raw"
SUFFIX = {"ros1": ".bag", "mcap": ".mcap", "ros2-sqlite3": "", "ros2-mcap": ""}


# ------------------------------------------------------------------ decoding


def _image(arr: np.ndarray, encoding: str, big: bool = False, pad: int = 0):
    a = arr.astype(arr.dtype.newbyteorder(">" if big else "<"))
    h, w = a.shape
    rows = np.zeros((h, w * a.itemsize + pad), np.uint8)
    rows[:, : w * a.itemsize] = np.frombuffer(a.tobytes(), np.uint8).reshape(h, -1)
    return SimpleNamespace(
        encoding=encoding, height=h, width=w, step=w * a.itemsize + pad, is_bigendian=int(big), data=rows.ravel()
    )


@pytest.mark.parametrize("big", [False, True])
def test_depth_image_16uc1_honours_step_and_byte_order(big):
    mm = np.arange(12, dtype=np.uint16).reshape(3, 4) * 500
    depth, scale = depth_image(_image(mm, "16UC1", big, pad=6), "/d")
    assert scale == 0.001 and depth.dtype == np.uint16
    np.testing.assert_array_equal(depth, mm)


def test_depth_image_32fc1_keeps_special_values():
    m = np.array([[1.5, 0.0, -np.inf], [np.inf, np.nan, 2.25]], np.float32)
    depth, scale = depth_image(_image(m, "32FC1"), "/d")
    assert scale == 1.0
    np.testing.assert_array_equal(depth, m)  # NaN == NaN positions too


def test_depth_image_rejects_unknown_encoding_and_short_data():
    with pytest.raises(BagError, match=r"/cam.*unknown depth encoding 'rgb8'"):
        depth_image(_image(np.zeros((2, 2), np.uint16), "rgb8"), "/cam")
    msg = _image(np.zeros((2, 2), np.uint16), "16UC1")
    msg.data = msg.data[:5]
    with pytest.raises(BagError, match="/cam: data holds 5 bytes"):
        depth_image(msg, "/cam")


def test_camera_intrinsics_reads_k_and_refuses_zero_focal_length():
    k = [100.0, 0, 31.5, 0, 101.0, 3.5, 0, 0, 1]
    (fx, fy, cx, cy), size = camera_intrinsics(SimpleNamespace(k=k, height=8, width=64), "/i")
    assert (fx, fy, cx, cy, size) == (100.0, 101.0, 31.5, 3.5, (8, 64))
    ros1 = SimpleNamespace(K=[0.0] * 9, height=8, width=64)
    with pytest.raises(BagError, match=r"/i: K has focal length fx=0.0"):
        camera_intrinsics(ros1, "/i")


def test_camera_fov_from_pixel_edges():
    # A pinhole whose outer pixel edges are at +-45 deg: fx = W / (2 tan 45), cx = (W - 1)/2.
    assert camera_fov_deg((32.0, 32.0, 31.5, 0.0), 64) == pytest.approx(90.0)
    # Off centre: pixel column u spans u -+ 1/2, so the left edge (column -1/2) is cx + 1/2
    # pixels left of the axis and the right edge (column W - 1/2) W - 1/2 - cx pixels right.
    for fx, cx, w in ((32.0, 20.0, 64), (50.0, 45.5, 64), (100.0, 0.0, 80), (40.0, 70.0, 64)):
        want = math.degrees(math.atan((cx + 0.5) / fx) + math.atan((w - 0.5 - cx) / fx))
        assert camera_fov_deg((fx, fx, cx, 0.0), w) == pytest.approx(want, rel=1e-12)
    # By hand: edges at 0.5 / 1 px and 1.5 / 1 px -> atan(0.5) + atan(1.5), for any fy and cy.
    assert camera_fov_deg((1.0, 7.0, 0.0, 3.0), 2) == pytest.approx(math.degrees(math.atan(0.5) + math.atan(1.5)))
    assert camera_fov_deg((32.0, 32.0, 20.0, 0.0), 64) < 90.0  # off centre, the same fx sees less


def _cloud(
    points: np.ndarray,
    layout: list[tuple[str, int, int]],
    point_step: int,
    big: bool,
    height: int = 1,
    row_pad: int = 0,
):
    """PointCloud2 with ``layout`` = [(name, offset, datatype)], filled with numpy."""
    kinds = {7: "f4", 8: "f8", 5: "i4", 2: "u1"}
    order = ">" if big else "<"
    n = points.shape[0]
    rec = np.zeros(
        n,
        dtype=np.dtype(
            {
                "names": [f[0] for f in layout],
                "formats": [order + kinds[f[2]] for f in layout],
                "offsets": [f[1] for f in layout],
                "itemsize": point_step,
            }
        ),
    )
    for j, name in enumerate("xyz"):
        rec[name] = points[:, j]
    width = n // height
    raw = np.frombuffer(rec.tobytes(), np.uint8).reshape(height, width * point_step)
    rows = np.zeros((height, width * point_step + row_pad), np.uint8)
    rows[:, : width * point_step] = raw
    fields = [SimpleNamespace(name=f[0], offset=f[1], datatype=f[2], count=1) for f in layout]
    return SimpleNamespace(
        fields=fields,
        height=height,
        width=width,
        point_step=point_step,
        row_step=width * point_step + row_pad,
        is_bigendian=big,
        data=rows.ravel(),
    )


@pytest.mark.parametrize("big", [False, True])
def test_pointcloud2_any_layout(big):
    rng = np.random.default_rng(0)
    pts = rng.normal(size=(12, 3))
    # z first, then a uint8 tag, then y as float64 and x: offsets, types and order all odd.
    layout = [("z", 0, 7), ("tag", 4, 2), ("y", 8, 8), ("x", 16, 7)]
    out = pointcloud2_xyz(_cloud(pts, layout, 24, big), "/c")
    assert out.shape == (12, 3) and out.dtype == np.float32
    np.testing.assert_allclose(out, pts.astype(np.float32), rtol=1e-6)
    org = pointcloud2_xyz(_cloud(pts, layout, 24, big, height=3, row_pad=5), "/c")
    assert org.shape == (3, 4, 3)
    np.testing.assert_allclose(org.reshape(-1, 3), pts.astype(np.float32), rtol=1e-6)


def test_pointcloud2_errors_name_the_field():
    pts = np.zeros((2, 3))
    with pytest.raises(BagError, match="/c: PointCloud2 has no field z"):
        pointcloud2_xyz(
            _cloud(pts, [("x", 0, 7), ("y", 4, 7), ("z", 8, 7)], 12, False).__class__(
                **{
                    **vars(_cloud(pts, [("x", 0, 7), ("y", 4, 7), ("z", 8, 7)], 12, False)),
                    "fields": [SimpleNamespace(name=n, offset=o, datatype=7, count=1) for n, o in (("x", 0), ("y", 4))],
                }
            ),
            "/c",
        )
    bad = _cloud(pts, [("x", 0, 7), ("y", 4, 7), ("z", 8, 7)], 12, False)
    bad.fields[2].datatype = 42
    with pytest.raises(BagError, match="field z has unknown datatype 42"):
        pointcloud2_xyz(bad, "/c")


def _rot(axis: str, a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return {
        "x": np.array([[1, 0, 0], [0, c, -s], [0, s, c]]),
        "y": np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]]),
        "z": np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]),
    }[axis]


def test_pose_matrix_is_rz_ry_rx():
    m = pose_matrix(1.0, 2.0, 3.0, 0.3, -0.4, 1.1)
    np.testing.assert_allclose(m[:3, :3], _rot("z", 1.1) @ _rot("y", -0.4) @ _rot("x", 0.3), atol=1e-12)
    np.testing.assert_allclose(m[:3, 3], (1, 2, 3))
    # The optical frame looking forward: roll -pi/2, yaw -pi/2.
    np.testing.assert_allclose(pose_matrix(0, 0, 0, -math.pi / 2, 0, -math.pi / 2)[:3, :3], L.OPTICAL, atol=1e-12)


def test_frame_pose_chains_static_transforms():
    a, b = pose_matrix(0.1, 0, 0.2, 0, 0, 0.5), pose_matrix(0, 0.3, 0, -1.0, 0.2, 0)
    tree = {"cam_link": ("base_link", a), "cam_optical": ("cam_link", b), "laser": ("base_link", np.eye(4))}
    np.testing.assert_allclose(frame_pose(tree, "cam_optical", "base_link"), a @ b, atol=1e-12)
    np.testing.assert_allclose(frame_pose(tree, "/cam_optical", "laser"), a @ b, atol=1e-12)
    np.testing.assert_allclose(frame_pose(tree, "base_link", "cam_optical"), np.linalg.inv(a @ b), atol=1e-12)
    assert frame_pose(tree, "cam_optical", "map") is None


def test_odometry_motion_is_the_relative_pose_and_refuses_time_going_back():
    from hsr.sim.robot import relative_motion

    poses = [(0.0, 0.0, 3.0), (0.5, 0.2, 3.1), (0.9, 0.1, -3.0)]  # yaw crosses +-pi
    track = OdometryTrack([1.0, 2.0, 3.0], *zip(*poses))
    np.testing.assert_allclose(track.motion(1.0, 3.0), relative_motion(poses[0], poses[2]), atol=1e-12)
    mid = track.pose_at(2.5)
    np.testing.assert_allclose(mid[:2], (0.7, 0.15))
    assert math.remainder(mid[2] - (3.1 + (2 * math.pi - 6.1) / 2), 2 * math.pi) == pytest.approx(0, abs=1e-12)
    with pytest.raises(BagError, match=r"/odom: odometry goes backwards in time: message 2"):
        OdometryTrack([1.0, 2.0, 1.5], [0] * 3, [0] * 3, [0] * 3, "/odom")
    twice = OdometryTrack([1.0, 2.0, 2.0, 3.0], [0.0, 1.0, 5.0, 2.0], [0.0] * 4, [0.0] * 4)
    assert twice.pose_at(2.0)[0] == 1.0 and twice.pose_at(2.5)[0] == 1.5  # the first of a repeated stamp


def test_slot_laser_ranges_takes_the_nearest_beam_as_the_planner_reads_it():
    angles = np.deg2rad(np.arange(360))
    ranges = np.arange(360) * 0.01
    ranges[10] = np.inf  # no return: range_max
    ranges[50] = np.nan  # invalid: range_max
    ranges[60] = -np.inf  # too close (REP-117): range_min
    ranges[70] = 0.05  # below the band: range_min
    slots = np.deg2rad([0.4, 10.2, 100.0, 359.7, -20.0, 49.8, 60.3, 70.0, 51.0, 59.4])
    out = slot_laser_ranges(angles, ranges, slots, 0.12, 3.5)
    np.testing.assert_allclose(out, [0.12, 3.5, 1.0, 0.12, 3.4, 3.5, 0.12, 0.12, 0.51, 0.59])


# ------------------------------------------------------------------ whole logs


@pytest.fixture(scope="module")
def one_camera():
    cams = [L.Camera("camera", 90.0)]
    return cams, L.simulate(cams)


def _read_scans(path: Path):
    """(header stamps ns, log times ns, ranges, sources, intensities) of /hsr/scan and
    /hsr/scan_source, read with rosbags."""
    stamps, logs, ranges, inten, sources = [], [], [], [], []
    with AnyReader([Path(path)]) as r:
        conns = [c for c in r.connections if c.topic == "/hsr/scan"]
        for c, t, raw in r.messages(conns):
            m = r.deserialize(raw, c.msgtype)
            stamps.append(m.header.stamp.sec * 10**9 + m.header.stamp.nanosec)
            logs.append(t)
            ranges.append(np.array(m.ranges))
            inten.append(np.array(m.intensities))
            assert m.angle_min == 0 and m.angle_increment == pytest.approx(2 * math.pi / 24)
            assert m.header.frame_id == "base_link"
        conns = [c for c in r.connections if c.topic == "/hsr/scan_source"]
        assert conns and conns[0].msgtype == "std_msgs/msg/UInt8MultiArray"
        for c, t, raw in r.messages(conns):
            sources.append(np.array(r.deserialize(raw, c.msgtype).data))
    return np.array(stamps), np.array(logs), np.array(ranges), np.array(sources), np.array(inten)


def _reference_depth(cams, layout=DEFAULT_LAYOUT, encoding="16UC1", two=False, **beams):
    """The planner's scans from the simulator's arrays through hsr.Pipeline, true motion
    (``beams``: the homogenizer's aperture / mark_unseen)."""
    from hsr.sim.robot import relative_motion

    subs = [c.sim.sub_cameras[0] for c in cams]
    kw = dict(min_height=0.05, max_height=0.25, **beams)
    if two:
        pipe = Pipeline(make_layout(layout, 360.0), [s.extrinsic for s in subs], **kw)
    else:
        pipe = Pipeline.camera(90.0, subs[0].extrinsic, layout=layout, **kw)
    out, prev = [], None
    for k in range(len(cams[0].frames)):
        frames = [c.frames[k] for c in cams]
        t = float(np.mean([f[0] for f in frames]))
        depths = []
        for _, data in frames:
            d = data[0][0]
            if encoding == "16UC1":  # what the log holds: whole millimetres, 0 = no return
                d = np.where(np.isfinite(d), np.round(d * 1000.0), 0).astype(np.uint16)
            depths.append(d.astype(np.float32) * (np.float32(0.001) if encoding == "16UC1" else 1))
        pose = L.pose_at(t)
        motion = (0.0, 0.0, 0.0) if prev is None else relative_motion(prev, pose)
        prev = pose
        out.append(pipe.step_depth(depths, [s.intrinsics for s in subs], *motion))
    return pipe.layout, out


@pytest.mark.parametrize("fmt", ["ros1", "ros2-sqlite3", "ros2-mcap", "mcap"])
def test_scan_depth_one_camera_every_format(tmp_path, one_camera, fmt):
    cams, sim = one_camera
    src = L.write_log(tmp_path / f"in{SUFFIX[fmt]}", fmt, cams, sim)
    out = tmp_path / f"out{SUFFIX[fmt]}"
    cfg = ScanConfig(depth_topics=(DEPTH,), odom_topic="/odom", laser_topic="/scan")
    report = convert(src, out, cfg)
    assert report.format == fmt and report.frames == report.scans == 12
    assert report.fov_deg == pytest.approx(90.0)
    stamps, logs, ranges, sources, inten = _read_scans(out)
    times = [f[0] for f in cams[0].frames]
    np.testing.assert_array_equal(stamps, [round(t * 1e9) for t in times])  # stamped like the frames
    np.testing.assert_array_equal(logs, stamps)
    layout, ref = _reference_depth(cams)
    np.testing.assert_allclose(ranges, [r for r, _ in ref], atol=1e-5)
    np.testing.assert_array_equal(sources, [s for _, s in ref])
    np.testing.assert_array_equal(inten, sources.astype(np.float32))
    # /tf_static gave the camera's true optical pose.
    np.testing.assert_allclose(report.extrinsics[0], cams[0].sim.sub_cameras[0].extrinsic, atol=1e-9)
    _check_fidelity(report, sim, layout, ranges, sources)


def _check_fidelity(report, sim, layout, ranges, sources):
    """The report's figures, recomputed in numpy from the written scans and the true laser."""
    errs = {"measured": [], "estimated": []}
    for k, (r, s) in enumerate(zip(ranges, sources)):
        i = np.rint(np.mod(layout.slot_angles, 2 * math.pi) / (2 * math.pi / 360)).astype(int) % 360
        ref = np.clip(np.where(np.isfinite(sim["lasers"][k][i]), sim["lasers"][k][i], 3.5), 0.12, 3.5)
        e = np.abs(r - ref.astype(np.float32))
        errs["measured"] += list(e[s == 0])
        errs["estimated"] += list(e[s != 0])
    assert report.compared == len(ranges)
    for g, e in errs.items():
        assert report.fidelity[g]["n"] == len(e)
        assert report.fidelity[g]["mae"] == pytest.approx(np.mean(e), abs=1e-5)
        assert report.fidelity[g]["median"] == pytest.approx(np.median(e), abs=1e-5)


def test_measured_slots_lie_within_the_true_geometry_of_their_beams(tmp_path, one_camera):
    """Each measured slot of the paper layout reads the nearest surface in its beam: between
    the true nearest range over the beam widened by one pixel spacing and over the beam
    narrowed by one, within half a pixel of depth error (the footprint's edge, at incidence
    up to 45 deg) plus a millimetre (16UC1). World.ray_distances is the truth."""
    cams, sim = one_camera
    src = L.write_log(tmp_path / "in.bag", "ros1", cams, sim)
    # whole-bin beams on the paper layout (v1): each measured slot is its bin's nearest surface
    convert(src, tmp_path / "out.bag", ScanConfig(depth_topics=(DEPTH,), odom_topic="/odom", **SETUPS["v1"]._asdict()))
    _, _, ranges, sources, _ = _read_scans(tmp_path / "out.bag")
    sub = cams[0].sim.sub_cameras[0]
    layout = make_layout("paper", 90.0)
    spec, delta, half = layout.scan_spec, 1.0 / sub.fx, math.radians(45.0)
    slot = layout.slot_of_beam
    checked = 0
    for k, (t, _) in enumerate(cams[0].frames):
        x, y, th = L.pose_at(t)

        def nearest(lo, hi):
            lo, hi = max(lo, -half), min(hi, half)  # the part of the beam the camera sees
            a = np.linspace(lo, hi, 301)
            return sim["world"].ray_distances(x, y, th + a, math.inf).min() if hi > lo else None

        for b, a in enumerate(spec.angles()):
            inc = spec.angle_increment
            lo, hi = (
                nearest(a - inc / 2 - delta, a + inc / 2 + delta),
                nearest(a - inc / 2 + delta, a + inc / 2 - delta),
            )
            if hi is None or hi > 3.5:
                continue
            r = ranges[k][slot[b]]
            assert sources[k][slot[b]] == 0
            tol = 0.5 * delta * r + 0.001
            assert lo - tol <= r <= hi + tol, (k, b, lo, r, hi)
            checked += 1
    assert checked >= 60


def test_scan_depth_32fc1_aligned_layout(tmp_path, one_camera):
    cams, sim = one_camera
    src = L.write_log(tmp_path / "in", "ros2-sqlite3", cams, sim, encoding="32FC1")
    out = tmp_path / "out.mcap"  # the suffix names the format
    report = convert(src, out, ScanConfig(depth_topics=(DEPTH,), odom_topic="/odom", layout="aligned"))
    assert report.format == "mcap" and out.is_file()
    _, _, ranges, sources, _ = _read_scans(out)
    _, ref = _reference_depth(cams, layout="aligned", encoding="32FC1")
    np.testing.assert_allclose(ranges, [r for r, _ in ref], atol=1e-5)
    np.testing.assert_array_equal(sources, [s for _, s in ref])


def test_scan_ray_like_beams_reach_the_pipeline_and_read_closer_to_the_laser(tmp_path, one_camera):
    # docs/results/ablation's recommendation: aligned layout, 1 degree aperture, unseen beams
    # estimated. The scans equal hsr.Pipeline's with the same options, and the measured slots
    # are closer to the true laser rays (recomputed in numpy) than whole-bin beams.
    cams, sim = one_camera
    src = L.write_log(tmp_path / "in.mcap", "mcap", cams, sim)
    beams = dict(aperture=math.radians(1.0), mark_unseen=True)
    reports = {}
    for name, kw in (("bin", BINS), ("ray", beams)):
        out = tmp_path / f"{name}.mcap"
        cfg = ScanConfig(depth_topics=(DEPTH,), odom_topic="/odom", laser_topic="/scan", layout="aligned", **kw)
        reports[name] = convert(src, out, cfg)
        _, _, ranges, sources, _ = _read_scans(out)
        layout, ref = _reference_depth(cams, layout="aligned", **kw)
        np.testing.assert_allclose(ranges, [r for r, _ in ref], atol=1e-5)
        np.testing.assert_array_equal(sources, [s for _, s in ref])
        _check_fidelity(reports[name], sim, layout, ranges, sources)
    bin_, ray = (reports[k].fidelity["measured"] for k in ("bin", "ray"))
    assert ray["n"] < bin_["n"]  # the edge beams went to the estimator
    assert ray["mae"] < bin_["mae"], (ray, bin_)
    for bad in (0.0, -1.0, math.nan):
        with pytest.raises(ValueError, match="aperture"):
            ScanConfig(depth_topics=(DEPTH,), aperture=bad)
    with pytest.raises(TypeError, match="mark_unseen"):
        ScanConfig(depth_topics=(DEPTH,), mark_unseen=1)


def test_scan_camera_pose_flag_instead_of_tf_static(tmp_path, one_camera):
    cams, sim = one_camera
    src = L.write_log(tmp_path / "in.mcap", "mcap", cams, sim, tf=False)
    with pytest.raises(BagError, match="has no /tf_static; pass --camera-pose"):
        convert(src, tmp_path / "o.mcap", ScanConfig(depth_topics=(DEPTH,)))
    pose = (0.05, 0.0, 0.15, -math.pi / 2, 0.0, -math.pi / 2)
    report = convert(
        src, tmp_path / "o.mcap", ScanConfig(depth_topics=(DEPTH,), odom_topic="/odom", camera_poses=(pose,))
    )
    np.testing.assert_allclose(report.extrinsics[0], cams[0].sim.sub_cameras[0].extrinsic, atol=1e-12)
    _, _, ranges, _, _ = _read_scans(tmp_path / "o.mcap")
    np.testing.assert_allclose(ranges, [r for r, _ in _reference_depth(cams)[1]], atol=1e-5)


def test_scan_two_depth_cameras_are_synchronized_into_the_360_rig(tmp_path):
    cams = [L.Camera("front", 120.0, 0.0, 0.05), L.Camera("back", 120.0, math.pi, -0.05, delay=0.03)]
    sim = L.simulate(cams)
    src = L.write_log(tmp_path / "in", "ros2-mcap", cams, sim)
    # v1 (whole bins, paper layout): the rig's unseen beams read range_max, so every slot is the
    # pair's measurement and the scans test the pairing alone
    v1 = SETUPS["v1"]._asdict()
    cfg = ScanConfig(depth_topics=("/front/depth/image_raw", "/back/depth/image_raw"), odom_topic="/odom", **v1)
    report = convert(src, tmp_path / "out", cfg)
    assert report.frames == 24 and report.scans == 12 and report.fov_deg == 360
    stamps, _, ranges, sources, _ = _read_scans(tmp_path / "out")
    # Each pair is stamped with its mean stamp.
    np.testing.assert_allclose(stamps, [round((t + 0.015) * 1e9) for t, _ in cams[0].frames], atol=1)
    _, ref = _reference_depth(cams, two=True, **v1)
    np.testing.assert_allclose(ranges, [r for r, _ in ref], atol=1e-5)
    np.testing.assert_array_equal(sources, [s for _, s in ref])


def _reference_cloud(cams, two: bool, layout: str, **beams):
    """Clouds built from the simulator's depth in the base frame, homogenized with identity."""
    kw = dict(min_height=0.05, max_height=0.25, **beams)
    if two:
        pipe = Pipeline(make_layout(layout, 360.0), [None, None], **kw)
    else:
        pipe = Pipeline.camera(cams[0].fov_deg, None, layout=layout, **kw)
    out = []
    for k in range(len(cams[0].frames)):
        clouds = []
        for c in cams:
            pts = []
            for depth, sub in c.frames[k][1]:
                u, v = np.meshgrid(np.arange(sub.width), np.arange(sub.height))
                ok = np.isfinite(depth)
                xyz = np.stack([(u - sub.cx) / sub.fx * depth, (v - sub.cy) / sub.fy * depth, depth], -1)[ok]
                pts.append(xyz @ sub.extrinsic[:3, :3].T + sub.extrinsic[:3, 3])
            clouds.append(np.concatenate(pts).astype(np.float32))
        out.append(pipe.scan(clouds))
    return out


@pytest.mark.parametrize("fmt,two", [("ros1", False), ("ros2-sqlite3", True), ("mcap", True)])
def test_scan_point_clouds(tmp_path, fmt, two):
    """180-degree cameras (two pinholes each) publish clouds in their body frame."""
    cams = [L.Camera("front", 180.0, 0.0, 0.05)] + (
        [L.Camera("back", 180.0, math.pi, -0.05, delay=0.02)] if two else []
    )
    sim = L.simulate(cams, n_frames=6)
    src = L.write_log(tmp_path / f"in{SUFFIX[fmt]}", fmt, cams, sim, kind="cloud")
    topics = tuple(f"/{c.name}/points" for c in cams)
    # v1 (whole bins, paper layout, nothing marked): every slot of the rig is measured
    v1 = SETUPS["v1"]._asdict()
    cfg = ScanConfig(cloud_topics=topics, odom_topic="/odom", fov_deg=None if two else 180.0, laser_topic="/scan", **v1)
    report = convert(src, tmp_path / f"out{SUFFIX[fmt]}", cfg)
    assert report.scans == 6
    _, _, ranges, sources, _ = _read_scans(tmp_path / f"out{SUFFIX[fmt]}")
    layout = make_layout("paper", 360.0 if two else 180.0)
    beams = {k: v1[k] for k in ("aperture", "mark_unseen")}
    for k, x in enumerate(_reference_cloud(cams, two, "paper", **beams)):
        y = layout.sort(x)
        meas = sources[k] == 0
        # Measured slots: the homogenized beams of the same points (float rounding only).
        np.testing.assert_allclose(ranges[k][meas], np.clip(np.nan_to_num(y[meas], posinf=3.5), 0.12, 3.5), atol=1e-4)
        assert not np.any(meas[np.isnan(y)])
    if two:  # the rig sees every slot
        assert np.all(sources == 0)
        assert report.fidelity["estimated"]["n"] == 0


# ------------------------------------------------------------------ bad input, through the CLI


def _run(capsys, *argv) -> tuple[int, str]:
    rc = main(["scan", *map(str, argv), "--quiet"])
    return rc, capsys.readouterr().err.strip()


def _leftovers(folder: Path, keep: set[str]) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name not in keep)


def _set(msg, **fields):
    return dataclasses.replace(msg, **fields)


@pytest.mark.parametrize(
    "case,pattern",
    [
        ("topic", r"^hsr scan: depth topic /nope/image_raw: no such topic"),
        ("encoding", r"^hsr scan: /camera/depth/image_raw: unknown depth encoding 'rgb8'"),
        ("focal", r"^hsr scan: /camera/depth/camera_info: K has focal length fx=0.0"),
        ("odom", r"^hsr scan: /odom: odometry goes backwards in time: message 7"),
        ("empty", r"^hsr scan: .*: the log is empty"),
    ],
)
def test_bad_logs_exit_2_with_one_line_and_write_nothing(tmp_path, capsys, one_camera, case, pattern):
    cams, sim = one_camera

    def tweak(topic, i, msg):
        if case == "encoding" and topic == DEPTH:
            return _set(msg, encoding="rgb8")
        if case == "focal" and topic.endswith("camera_info") and i == 3:
            return _set(msg, k=np.zeros(9))
        if case == "odom" and topic == "/odom" and i == 7:
            return _set(msg, header=_set(msg.header, stamp=_set(msg.header.stamp, sec=50)))
        return msg

    if case == "empty":
        from rosbags.rosbag2 import Writer

        src = tmp_path / "in"
        with Writer(src, version=9) as w:
            from rosbags.typesys import Stores, get_typestore

            w.add_connection(DEPTH, "sensor_msgs/msg/Image", typestore=get_typestore(Stores.LATEST))
    else:
        src = L.write_log(tmp_path / "in", "ros2-sqlite3", cams, sim, tweak=tweak)
    topic = "/nope/image_raw" if case == "topic" else DEPTH
    rc, err = _run(capsys, src, "--out", tmp_path / "out", "--depth-topic", topic, "--odom-topic", "/odom")
    assert rc == 2
    assert len(err.splitlines()) == 1 and __import__("re").match(pattern, err), err
    assert _leftovers(tmp_path, {"in"}) == []  # no output, no temporary


def test_output_is_never_overwritten_unasked(tmp_path, capsys, one_camera):
    cams, sim = one_camera
    src = L.write_log(tmp_path / "in.bag", "ros1", cams, sim)
    out = tmp_path / "out.bag"
    out.write_text("mine")
    rc, err = _run(capsys, src, "--out", out, "--depth-topic", DEPTH)
    assert rc == 2 and "exists" in err and out.read_text() == "mine"
    rc, _ = _run(capsys, src, "--out", out, "--depth-topic", DEPTH, "--overwrite", "--json", tmp_path / "r.json")
    assert rc == 0
    with Bag(out) as bag:
        assert bag.format == "ros1" and bag.count("/hsr/scan") == 12 and bag.count("/hsr/scan_source") == 12
    assert _leftovers(tmp_path, {"in.bag", "out.bag", "r.json"}) == []


def test_cli_camera_pose_and_report(tmp_path, capsys, one_camera):
    cams, sim = one_camera
    src = L.write_log(tmp_path / "in.mcap", "mcap", cams, sim, tf=False)
    rc = main(
        [
            "scan",
            str(src),
            "--out",
            str(tmp_path / "o.mcap"),
            "--depth-topic",
            DEPTH,
            "--quiet",
            "--odom-topic",
            "/odom",
            "--laser-topic",
            "/scan",
            "--camera-pose",
            "0.05 0 0.15 -pi/2 0 -pi/2",
        ]
    )
    out = capsys.readouterr().out
    assert rc == 0
    assert "12 scans from 12 frames" in out and "fidelity vs /scan, measured slots: MAE" in out
    with pytest.raises(SystemExit) as e:
        main(
            [
                "scan",
                str(src),
                "--out",
                str(tmp_path / "p.mcap"),
                "--depth-topic",
                DEPTH,
                "--camera-pose",
                "1 2 three 0 0 0",
            ]
        )
    assert e.value.code == 2
    assert "--camera-pose: 'three' is not a number" in capsys.readouterr().err


# ------------------------------------------------------------------ hsr scan --rrd


def _rrd(path: Path) -> dict:
    """{entity: [(step, {component: value})]} of the temporal rows, and the static entities."""
    from rerun.chunk import RrdReader

    rows, static = {}, set()
    for chunk in RrdReader(str(path)).store().stream():
        if chunk.is_static:
            static.add(chunk.entity_path)
            continue
        rb = chunk.to_record_batch()
        cols = {n: rb.column(i).to_pylist() for i, n in enumerate(rb.schema.names)}
        for i, step in enumerate(cols["step"]):
            rows.setdefault(chunk.entity_path, []).append((step, {n: v[i] for n, v in cols.items()}))
    return {e: sorted(r, key=lambda t: t[0]) for e, r in rows.items()}, static


@pytest.mark.parametrize("kind,two", [("depth", False), ("depth", True), ("cloud", False)])
def test_scan_rrd_records_every_scan(tmp_path, capsys, kind, two):
    if two:  # the 360 rig, as in test_scan_two_depth_cameras_are_synchronized_into_the_360_rig
        cams = [L.Camera("front", 120.0, 0.0, 0.05), L.Camera("back", 120.0, math.pi, -0.05, delay=0.03)]
    else:
        cams = [L.Camera("front", 90.0, 0.0, 0.05)]
    sim = L.simulate(cams, n_frames=8)
    src = L.write_log(tmp_path / "in.bag", "ros1", cams, sim, kind=kind)
    topic = "--depth-topic" if kind == "depth" else "--cloud-topic"
    argv = [src, "--out", tmp_path / "out.bag", "--laser-topic", "/scan", "--rrd", tmp_path / "run.rrd"]
    for c in cams:
        argv += [topic, f"/{c.name}/depth/image_raw" if kind == "depth" else f"/{c.name}/points"]
    if kind == "cloud":
        argv += ["--fov", "90"]
    rc, err = _run(capsys, *argv)
    assert rc == 0, err
    rows, static = _rrd(tmp_path / "run.rrd")
    _, _, ranges, sources, _ = _read_scans(tmp_path / "out.bag")
    n = len(ranges)
    assert n == 8
    cam_entities = [
        f"/world/robot/sensors/cam{k}/{'image/depth' if kind == 'depth' else 'cloud'}" for k in range(len(cams))
    ]
    cam_frames = [f"/world/robot/sensors/cam{k}" for k in range(len(cams))]
    assert set(rows) == {"/stages/ranges", "/stages/laser", *cam_entities, *cam_frames}
    assert {"/stages", "/stages/rings"} <= static
    for e in set(rows) - set(cam_frames):
        assert [s for s, _ in rows[e]] == list(range(1, n + 1)), e  # one row per scan, steps 1..n
    # Each camera's message frame in the base frame, once (it never changes in this log): the
    # simulator's optical frame (depth) or the camera body (the cloud's frame).
    for c, e in zip(cams, cam_frames):
        assert [s for s, _ in rows[e]] == [1], e
        want = c.sim.sub_cameras[0].extrinsic if kind == "depth" else c.body
        got = rows[e][0][1]
        np.testing.assert_allclose(np.ravel(got["Transform3D:translation"]), want[:3, 3], atol=1e-6)
        # Rerun stores the matrix column-major
        np.testing.assert_allclose(np.reshape(got["Transform3D:mat3x3"], (3, 3)).T, want[:3, :3], atol=1e-6)
    # The scan as written, drawn at the layout's slot angles (as a simulator recording draws
    # it), top-down: (u, v) = (-y, -x).
    a = make_layout(DEFAULT_LAYOUT, 360.0 if two else 90.0).slot_angles
    for k, (_, r) in enumerate(rows["/stages/ranges"]):
        np.testing.assert_allclose(
            np.array(r["Arrows2D:vectors"]), np.c_[-ranges[k] * np.sin(a), -ranges[k] * np.cos(a)], atol=1e-5
        )
        np.testing.assert_array_equal(r["Arrows2D:class_ids"], sources[k])
    for k, (_, r) in enumerate(rows["/stages/laser"]):
        assert len(r["Points2D:positions"]) == 360
        # The matched laser, read as the planner reads it, top-down at its beam angles (the
        # log's LaserScan: angle_min 0, one beam a degree): (u, v) = (-r sin a, -r cos a).
        lz = np.clip(np.nan_to_num(sim["lasers"][k], posinf=3.5), 0.12, 3.5)
        la = np.deg2rad(np.arange(360))
        pts = np.array(r["Points2D:positions"])
        np.testing.assert_allclose(pts, np.c_[-lz * np.sin(la), -lz * np.cos(la)], rtol=0, atol=1e-5)
    for c, e in zip(cams, cam_entities):
        for k, (_, r) in enumerate(rows[e]):
            depth = c.frames[k][1][0][0]
            if kind == "depth":
                # 16UC1 millimetres in the log, metres in the recording; no return = 0
                img = np.frombuffer(
                    bytes(np.array(r["DepthImage:buffer"]).ravel().astype(np.uint8)), np.float32
                ).reshape(depth.shape)
                np.testing.assert_allclose(img, np.nan_to_num(depth, nan=0.0), atol=6e-4)
            else:
                finite = sum(int(np.isfinite(d).sum()) for d, _ in c.frames[k][1])
                assert len(r["Points3D:positions"]) == finite


def test_scan_rrd_bad_paths_are_one_line_and_nothing_is_written(tmp_path, capsys, one_camera):
    cams, sim = one_camera
    src = L.write_log(tmp_path / "in.bag", "ros1", cams, sim)
    (tmp_path / "adir").mkdir()
    (tmp_path / "afile").write_text("x")
    cases = [
        (tmp_path / "adir", r"^hsr scan: --rrd .*adir: is a directory"),
        (tmp_path / "afile" / "run.rrd", r"^hsr scan: --rrd .*afile/run.rrd: a parent folder is a file"),
    ]
    for rrd, pattern in cases:
        rc, err = _run(capsys, src, "--out", tmp_path / "out.bag", "--depth-topic", DEPTH, "--rrd", rrd)
        assert rc == 2 and len(err.splitlines()) == 1 and __import__("re").match(pattern, err), err
    # A log that fails mid-way (an unknown encoding) leaves neither the scan nor the recording.
    bad = L.write_log(
        tmp_path / "bad.bag",
        "ros1",
        cams,
        sim,
        tweak=lambda t, i, m: _set(m, encoding="rgb8") if t == DEPTH and i == 3 else m,
    )
    rc, err = _run(capsys, bad, "--out", tmp_path / "out.bag", "--depth-topic", DEPTH, "--rrd", tmp_path / "run.rrd")
    assert rc == 2 and "unknown depth encoding" in err
    assert _leftovers(tmp_path, {"in.bag", "bad.bag", "adir", "afile"}) == []


# ------------------------------------------------------------------ the messages a log writer builds


def test_messages_follow_the_ros_layouts():
    """hsr.io.messages (hsr sim-bag's messages and these tests' logs) against REP 118 and the
    sensor_msgs/CameraInfo and geometry_msgs definitions, by hand."""
    from hsr.io.messages import camera_info_message, image_message, quaternion, tf_message
    from rosbags.typesys import Stores, get_typestore

    T = get_typestore(Stores.LATEST).types
    hdr = T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=1, nanosec=2), frame_id="f")
    depth = np.array([[0.5, np.nan, -np.inf], [1.2344, 0.0, 2.0]])
    m = image_message(T, hdr, depth, "16UC1")
    assert (m.height, m.width, m.step, m.encoding, m.is_bigendian) == (2, 3, 6, "16UC1", 0)
    # millimetres; no return, too close (-inf) and 0 m all 0 (REP 118: 0 = no return)
    assert np.frombuffer(m.data.tobytes(), "<u2").tolist() == [500, 0, 0, 1234, 0, 2000]
    m = image_message(T, hdr, depth, "32FC1")
    v = np.frombuffer(m.data.tobytes(), "<f4")
    assert m.step == 12 and v[0] == 0.5 and np.isnan(v[1]) and v[2] == -np.inf
    assert v[3] == np.float32(1.2344) and v[4] == 0.0 and v[5] == 2.0

    sub = SimpleNamespace(width=64, height=4, fx=30.0, fy=31.0, cx=31.5, cy=1.5)
    info = camera_info_message(T, hdr, sub, ros1=False)
    assert (info.width, info.height, info.distortion_model) == (64, 4, "plumb_bob")
    assert info.k.tolist() == [30, 0, 31.5, 0, 31, 1.5, 0, 0, 1]
    assert info.p.tolist() == [30, 0, 31.5, 0, 0, 31, 1.5, 0, 0, 0, 1, 0]
    assert info.r.tolist() == [1, 0, 0, 0, 1, 0, 0, 0, 1] and info.d.tolist() == [0] * 5
    T1 = get_typestore(Stores.ROS1_NOETIC).types
    hdr1 = T1["std_msgs/msg/Header"](seq=0, stamp=T1["builtin_interfaces/msg/Time"](sec=1, nanosec=2), frame_id="f")
    info1 = camera_info_message(T1, hdr1, sub, ros1=True)
    assert info1.K.tolist() == info.k.tolist() and info1.P.tolist() == info.p.tolist()

    h = math.sqrt(0.5)
    yaw90 = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    assert quaternion(yaw90) == pytest.approx((0.0, 0.0, h, h), abs=1e-15)
    assert quaternion(np.diag([1.0, -1.0, -1.0])) == pytest.approx((1.0, 0.0, 0.0, 0.0), abs=1e-15)  # trace -1
    assert quaternion(np.diag([-1.0, -1.0, 1.0])) == pytest.approx((0.0, 0.0, 1.0, 0.0), abs=1e-15)
    pose = np.eye(4)
    pose[:3, :3], pose[:3, 3] = yaw90, (1.0, 2.0, 3.0)
    tf = tf_message(
        T, [("base_link", "cam_link", pose)], lambda parent: T["std_msgs/msg/Header"](stamp=hdr.stamp, frame_id=parent)
    )
    (t,) = tf.transforms
    assert (t.header.frame_id, t.child_frame_id) == ("base_link", "cam_link")
    tr, q = t.transform.translation, t.transform.rotation
    assert (tr.x, tr.y, tr.z) == (1.0, 2.0, 3.0)
    assert (q.x, q.y, q.z, q.w) == pytest.approx((0.0, 0.0, h, h), abs=1e-15)


# ------------------------------------------------------------------ hostile logs
#
# Small synthetic logs (tests/io_logs.py write_frames): a pinhole in front of a flat wall
# perpendicular to its axis, so every pixel has the same depth d, and the wall's range along
# a base-frame ray of angle phi is closed-form: (d + a . t) / cos(phi - yaw) for a level camera
# at t turned by yaw (a = its axis).

# 64 x 4 pixels over 90 degrees: a pixel's centre within 1 degree (the default aperture) of every beam
CAM = L.Pinhole()
OPT = L.optical()


def _wall(d: float, cam: L.Pinhole = CAM) -> np.ndarray:
    return np.full((cam.height, cam.width), d)


def test_frame_pose_refuses_a_cycle_naming_its_frames():
    a = pose_matrix(0.05, 0, 0, 0, 0, 0)
    # The hostile pass's tree: camera_link -> base_link (x = 0.05), cam_opt -> camera_link,
    # base_link -> cam_opt (parent -> child): it used to give the identity.
    tree = {"base_link": ("camera_link", a), "camera_link": ("cam_opt", OPT), "cam_opt": ("base_link", np.eye(4))}
    for frame, base in (("cam_opt", "base_link"), ("base_link", "cam_opt"), ("camera_link", "map")):
        with pytest.raises(BagError, match=r"cycle: (\w+) -> (\w+) -> (\w+) -> \1") as e:
            frame_pose(tree, frame, base)
        assert {"base_link", "camera_link", "cam_opt"} <= set(str(e.value).replace(",", " ").split())
    with pytest.raises(BagError, match=r"cycle: x -> x"):
        frame_pose({"x": ("x", a)}, "x", "base_link")
    # A cycle above the base, away from the camera's chain, is met on the base's way up.
    tree = {"cam": ("base_link", a), "base_link": ("odom", a), "odom": ("base_link", a)}
    with pytest.raises(BagError, match=r"cycle: (base_link|odom) -> (odom|base_link) -> \1"):
        frame_pose(tree, "cam", "base_link")


def test_frame_pose_resolves_a_branching_tree_against_hand_composed_transforms():
    # base_footprint -> base_link -> mast -> cam_link -> cam_opt, and base_link -> laser
    f = pose_matrix(0, 0, 0.01, 0, 0, 0)
    b = pose_matrix(0.1, -0.02, 0.3, 0, 0.1, 0.4)
    m = pose_matrix(0.0, 0.05, 0.2, 0.2, 0, -0.3)
    c = pose_matrix(0.03, 0, 0, 0, 0, 0)
    las = pose_matrix(-0.05, 0, 0.12, 0, 0, math.pi)
    tree = {
        "base_link": ("base_footprint", f),
        "mast": ("base_link", b),
        "cam_link": ("mast", m),
        "cam_opt": ("cam_link", c),
        "laser": ("base_link", las),
    }
    chain = b @ m @ c  # cam_opt in base_link
    np.testing.assert_allclose(frame_pose(tree, "cam_opt", "base_link"), chain, atol=1e-12)
    np.testing.assert_allclose(frame_pose(tree, "cam_opt", "base_footprint"), f @ chain, atol=1e-12)
    np.testing.assert_allclose(frame_pose(tree, "cam_opt", "laser"), np.linalg.inv(las) @ chain, atol=1e-12)
    np.testing.assert_allclose(frame_pose(tree, "mast", "cam_opt"), np.linalg.inv(m @ c), atol=1e-12)


@pytest.mark.parametrize("fmt", ["ros1", "ros2-sqlite3"])
def test_static_transforms_refuse_an_ambiguous_tree(tmp_path, fmt):
    from hsr.io import static_transforms

    cam = L.mount(0.05, 0, 0.15, 0.0)
    frames = [(100.0, "cam_opt", _wall(1.0))]
    # republished as is: one edge
    src = L.write_frames(
        tmp_path / f"same{SUFFIX[fmt]}", fmt, frames, tf=[L.camera_tf(("cam", cam)), L.camera_tf(("cam", cam))]
    )
    with Bag(src) as bag:
        tree = static_transforms(bag)
    np.testing.assert_allclose(frame_pose(tree, "cam_opt", "base_link"), cam @ OPT, atol=1e-6)
    cases = {
        "parents": (
            [L.camera_tf(("cam", cam)), [("odom", "cam_link", cam)]],
            r"^/tf_static: frame 'cam_link' has two parents, 'base_link' and 'odom'",
        ),
        "transforms": (
            [L.camera_tf(("cam", cam)), [("base_link", "cam_link", L.mount(0.05, 0, 0.25, 0.0))]],
            r"^/tf_static: frame 'cam_link' is given two different transforms from 'base_link'",
        ),
    }
    for name, (tf, pattern) in cases.items():
        src = L.write_frames(tmp_path / f"{name}{SUFFIX[fmt]}", fmt, frames, tf=tf)
        with Bag(src) as bag, pytest.raises(BagError, match=pattern):
            static_transforms(bag)


def test_scan_refuses_a_tf_cycle_naming_the_frames(tmp_path, capsys):
    tf = [
        ("camera_link", "base_link", pose_matrix(0.05, 0, 0, 0, 0, 0)),
        ("cam_opt", "camera_link", OPT),
        ("base_link", "cam_opt", np.eye(4)),
    ]
    src = L.write_frames(tmp_path / "in.bag", "ros1", [(100.0, "cam_opt", _wall(1.0))], tf=tf)
    rc, err = _run(capsys, src, "--out", tmp_path / "out.bag", "--depth-topic", L.DEPTH_TOPIC)
    assert rc == 2 and len(err.splitlines()) == 1, err
    assert __import__("re").match(r"^hsr scan: /tf_static: the static transforms form a cycle: \S+ -> ", err), err
    assert all(f in err for f in ("base_link", "camera_link", "cam_opt"))
    assert _leftovers(tmp_path, {"in.bag"}) == []


def test_scan_looks_each_frame_id_up(tmp_path):
    """The log's second half names another camera frame, mounted elsewhere and turned: each
    half's measured slots must lie where the wall is seen from its own camera."""
    a, b = L.mount(0.05, 0.0, 0.15, 0.0), L.mount(0.25, 0.1, 0.15, 0.2)
    d = 0.8
    frames = [(100 + 0.1 * k, "a_opt" if k < 6 else "b_opt", _wall(d)) for k in range(12)]
    src = L.write_frames(tmp_path / "in.bag", "ros1", frames, tf=L.camera_tf(("a", a), ("b", b)))
    report = convert(src, tmp_path / "out.bag", ScanConfig(depth_topics=(L.DEPTH_TOPIC,)))
    assert report.scans == 12
    assert any("frame changes mid-log ('a_opt', 'b_opt')" in n for n in report.notes), report.notes
    ranges, sources, _ = L.read_scans(tmp_path / "out.bag")
    angles = make_layout(DEFAULT_LAYOUT, 90.0).slot_angles
    delta = math.radians(1.0) + math.radians(90.0 / CAM.width)  # aperture + one pixel's footprint
    for k in range(12):
        body = a if k < 6 else b
        brackets = {j: L.wall_bracket(angles[j], d, body, delta) for j in np.flatnonzero(sources[k] == 0)}
        assert sum(b is not None for b in brackets.values()) >= 3, sources[k]
        for j, bracket in brackets.items():
            if bracket is not None:
                assert bracket[0] - 1e-4 <= ranges[k, j] <= bracket[1] + 1e-4, (k, j, ranges[k, j], bracket)
    # straight ahead: 0.85 m from camera a; from b the wall's nearest point within the beam
    assert ranges[0, 0] == pytest.approx(0.85, abs=2e-3)
    assert 1.07 < ranges[11, 0] < 1.087


def test_scan_refuses_a_frame_change_under_one_camera_pose(tmp_path, capsys):
    frames = [(100 + 0.1 * k, "a_opt" if k < 2 else "b_opt", _wall(0.8)) for k in range(4)]
    src = L.write_frames(tmp_path / "in.bag", "ros1", frames)
    rc, err = _run(
        capsys,
        src,
        "--out",
        tmp_path / "out.bag",
        "--depth-topic",
        L.DEPTH_TOPIC,
        "--camera-pose",
        "0.05 0 0.15 -pi/2 0 -pi/2",
    )
    assert rc == 2 and len(err.splitlines()) == 1, err
    assert "message frame changes from 'a_opt' to 'b_opt'" in err and "--camera-pose" in err
    assert _leftovers(tmp_path, {"in.bag"}) == []


def test_too_close_depth_is_the_deepest_return_nearer_than_range_min():
    from hsr.io.scan import too_close_depth

    # a level forward camera 5 cm ahead: the base's 0.12 m circle ends 0.07 m before it
    e = L.mount(0.05, 0, 0.15, 0.0) @ OPT
    assert too_close_depth(e, 0.12, 0.05, 0.25) == pytest.approx(0.07, abs=1e-12)
    assert too_close_depth(L.mount(0.3, 0, 0.15, 0.0) @ OPT, 0.12, 0.05, 0.25) == 0.0  # nothing can be so near
    # a camera pitched 30 degrees down, turned and offset: brute force over the cylinder
    rng = np.random.default_rng(3)
    for pitch, yaw, t in ((0.52, 0.3, (0.05, 0.02, 0.3)), (-0.2, 2.0, (-0.04, 0.06, 0.1))):
        e = pose_matrix(*t, 0, pitch, yaw) @ OPT
        r = 0.12 * np.sqrt(rng.random(200_000))
        phi = rng.random(200_000) * 2 * math.pi
        p = np.c_[r * np.cos(phi), r * np.sin(phi), rng.uniform(0.05, 0.25, 200_000)]
        depth = (p - e[:3, 3]) @ e[:3, 2]
        want = too_close_depth(e, 0.12, 0.05, 0.25)
        assert depth.max() <= want + 1e-12 and depth.max() > want - 2e-3


@pytest.mark.parametrize("encoding", ["16UC1", "32FC1"])
def test_a_wall_nearer_than_range_min_reads_too_close_not_free_space(tmp_path, capsys, encoding):
    """A camera 5 cm ahead of the base, a wall 0.068 m before it: 0.118 m from the base, under
    range_min. It used to read 3.5 m, measured, in slot 0."""
    body = L.mount(0.05, 0, 0.15, 0.0)
    frames = [(100 + 0.1 * k, "cam_opt", _wall(0.068)) for k in range(3)]
    src = L.write_frames(tmp_path / "in.bag", "ros1", frames, tf=L.camera_tf(("cam", body)), encoding=encoding)
    out = tmp_path / "out.bag"
    rc, err = _run(capsys, src, "--out", out, "--depth-topic", L.DEPTH_TOPIC)
    assert rc == 0, err
    ranges, sources, _ = L.read_scans(out)
    # the estimator's too-close rule: range_min, measured; every slot in view is too close
    assert np.all(ranges[:, 0] == np.float32(0.12)) and np.all(sources[:, 0] == 0), (ranges[:, 0], sources[:, 0])
    assert np.all(ranges[sources == 0] == np.float32(0.12))
    # the ablation (NavEnv's too_close=False): no return, the planner's range_max
    rc, err = _run(capsys, src, "--out", tmp_path / "off.bag", "--depth-topic", L.DEPTH_TOPIC, "--no-too-close")
    assert rc == 0, err
    assert np.all(L.read_scans(tmp_path / "off.bag")[0][:, 0] == np.float32(3.5))
    # a wall beyond range_min is a return as before: 0.2 + 0.05 m straight ahead
    far = L.write_frames(tmp_path / "far.bag", "ros1", [(100.0, "cam_opt", _wall(0.2))], tf=L.camera_tf(("cam", body)))
    convert(far, tmp_path / "far_out.bag", ScanConfig(depth_topics=(L.DEPTH_TOPIC,)))
    assert L.read_scans(tmp_path / "far_out.bag")[0][0, 0] == pytest.approx(0.25, abs=1e-3)


def test_a_cloud_return_nearer_than_range_min_reads_too_close(tmp_path):
    """A cloud has no too-close marker: a wall 0.1 m before the base (its points in the height
    band, under range_min) used to read free space."""
    body = L.mount(0.05, 0, 0.15, 0.0)
    y = np.linspace(-0.05, 0.05, 101)
    pts = np.c_[np.full(101, 0.05), y, np.zeros(101)].astype(np.float32)  # in cam_link: base x = 0.1

    def clouds(log):
        for k in range(2):
            log.write(
                "/camera/points",
                "sensor_msgs/msg/PointCloud2",
                100 + 0.1 * k,
                log.cloud(100 + 0.1 * k, "cam_link", pts),
            )

    src = L.write_frames(tmp_path / "in.bag", "ros1", [], tf=[("base_link", "cam_link", body)], extra=clouds)
    for too_close, want in ((True, 0.12), (False, 3.5)):
        out = tmp_path / f"out-{too_close}.bag"
        convert(src, out, ScanConfig(cloud_topics=("/camera/points",), fov_deg=90.0, too_close=too_close))
        ranges, sources, _ = L.read_scans(out)
        assert np.all(ranges[:, 0] == np.float32(want)) and np.all(sources[:, 0] == 0), (ranges, sources)


def test_the_camera_min_depth_defaults_to_the_simulator_camera(tmp_path, capsys):
    """A camera 0.3 m ahead of the base: no return can lie inside range_min, so the too-close
    depth is the camera's Min-Z, by default the simulator camera's (0.05 m)."""
    from hsr.sim.sensors import DepthCameraConfig

    body = L.mount(0.3, 0, 0.15, 0.0)
    src = L.write_frames(tmp_path / "in.bag", "ros1", [(100.0, "cam_opt", _wall(0.04))], tf=L.camera_tf(("cam", body)))
    report = convert(src, tmp_path / "a.bag", ScanConfig(depth_topics=(L.DEPTH_TOPIC,)))
    assert report.min_depth == DepthCameraConfig().depth_min == 0.05
    assert L.read_scans(tmp_path / "a.bag")[0][0, 0] == np.float32(0.12)  # 4 cm before the lens: too close
    rc, err = _run(capsys, src, "--out", tmp_path / "b.bag", "--depth-topic", L.DEPTH_TOPIC, "--min-depth", "0.01")
    assert rc == 0, err
    assert L.read_scans(tmp_path / "b.bag")[0][0, 0] == pytest.approx(0.34, abs=1e-3)  # a return: 0.3 + 0.04 m
    rc, err = _run(capsys, src, "--out", tmp_path / "c.bag", "--depth-topic", L.DEPTH_TOPIC, "--min-depth", "-1")
    assert rc == 2 and err == "hsr scan: min_depth must be >= 0, got -1.0", err


def test_rep117_minus_inf_pixels_read_too_close(tmp_path):
    body = L.mount(0.05, 0, 0.15, 0.0)
    src = L.write_frames(
        tmp_path / "in.bag",
        "ros1",
        [(100.0, "cam_opt", _wall(-np.inf))],
        tf=L.camera_tf(("cam", body)),
        encoding="32FC1",
    )
    convert(src, tmp_path / "on.bag", ScanConfig(depth_topics=(L.DEPTH_TOPIC,)))
    convert(src, tmp_path / "off.bag", ScanConfig(depth_topics=(L.DEPTH_TOPIC,), too_close=False))
    assert L.read_scans(tmp_path / "on.bag")[0][0, 0] == np.float32(0.12)
    assert L.read_scans(tmp_path / "off.bag")[0][0, 0] == np.float32(3.5)


@pytest.mark.parametrize("fmt", ["ros1", "ros2-mcap"])
def test_a_topic_of_two_message_types_is_refused_naming_it(tmp_path, capsys, fmt):
    body = L.mount(0.05, 0, 0.15, 0.0)
    frames = [(100.0, "cam_opt", _wall(1.0))]

    def info_on_depth(log):  # a CameraInfo published on the depth topic as well
        log.write(L.DEPTH_TOPIC, "sensor_msgs/msg/CameraInfo", 100.0, log.info(100.0, "cam_opt", CAM))

    def laser_on_odom(log):
        log.write("/odom", "sensor_msgs/msg/LaserScan", 100.0, log.laser(100.0, np.ones(360)))

    for name, extra, topic, flags in (
        ("depth", info_on_depth, L.DEPTH_TOPIC, []),
        ("odom", laser_on_odom, "/odom", ["--odom-topic", "/odom"]),
    ):
        src = L.write_frames(
            tmp_path / f"{name}{SUFFIX[fmt]}",
            fmt,
            frames,
            tf=L.camera_tf(("cam", body)),
            odom_child="base_link",
            extra=extra,
        )
        rc, err = _run(capsys, src, "--out", tmp_path / "out.bag", "--depth-topic", L.DEPTH_TOPIC, *flags)
        assert rc == 2 and len(err.splitlines()) == 1, err
        assert f"topic {topic}: carries 2 message types" in err, err
        other = "sensor_msgs/msg/CameraInfo" if name == "depth" else "sensor_msgs/msg/LaserScan"
        assert other in err and ("sensor_msgs/msg/Image" if name == "depth" else "nav_msgs/msg/Odometry") in err
        assert not (tmp_path / "out.bag").exists()


def test_base_frame_defaults_to_the_odometry_child_frame(tmp_path, capsys):
    """A TurtleBot: the odometry is of base_footprint, /tf_static hangs base_link under it."""
    foot = pose_matrix(0.0, 0.0, 0.01, 0, 0, 0)
    body = L.mount(0.05, 0, 0.15, 0.0)
    tf = [("base_footprint", "base_link", foot), *L.camera_tf(("cam", body))]
    frames = [(100 + 0.1 * k, "cam_opt", _wall(1.0)) for k in range(3)]
    src = L.write_frames(tmp_path / "in.bag", "ros1", frames, tf=tf, odom_child="base_footprint")
    report = convert(src, tmp_path / "out.bag", ScanConfig(depth_topics=(L.DEPTH_TOPIC,), odom_topic="/odom"))
    assert report.base_frame == "base_footprint"
    np.testing.assert_allclose(report.extrinsics[0], foot @ body @ OPT, atol=1e-6)
    assert set(L.read_scans(tmp_path / "out.bag")[2]) == {"base_footprint"}
    # an explicit --base-frame still wins
    report = convert(
        src,
        tmp_path / "out2.bag",
        ScanConfig(depth_topics=(L.DEPTH_TOPIC,), odom_topic="/odom", base_frame="base_link"),
    )
    np.testing.assert_allclose(report.extrinsics[0], body @ OPT, atol=1e-6)
    # /tf_static without the base frame: the error names the frames it holds, suggests --base-frame
    src = L.write_frames(tmp_path / "chassis.bag", "ros1", frames, tf=[("chassis", "cam_opt", body @ OPT)])
    rc, err = _run(capsys, src, "--out", tmp_path / "o.bag", "--depth-topic", L.DEPTH_TOPIC)
    assert rc == 2 and len(err.splitlines()) == 1, err
    assert "does not link it to the base frame 'base_link' (it holds cam_opt, chassis)" in err
    assert "--base-frame" in err


def test_same_depth_topic_twice_is_named(tmp_path, capsys):
    src = L.write_frames(tmp_path / "in.bag", "ros1", [(100.0, "cam_opt", _wall(1.0))])
    rc, err = _run(
        capsys, src, "--out", tmp_path / "o.bag", "--depth-topic", L.DEPTH_TOPIC, "--depth-topic", L.DEPTH_TOPIC
    )
    assert rc == 2 and err == f"hsr scan: depth topic {L.DEPTH_TOPIC} given twice: each camera needs its own topic"


def test_default_info_topic_of_a_name_without_namespace():
    from hsr.io import default_info_topic

    assert default_info_topic("image_raw") == "camera_info"
    assert default_info_topic("/image_raw") == "/camera_info"
    assert default_info_topic("cam/image_raw") == "cam/camera_info"
    assert default_info_topic("/camera/depth/image_raw") == "/camera/depth/camera_info"


@pytest.mark.parametrize(
    "field,value", [("angle_min", math.nan), ("angle_min", math.inf), ("angle_increment", math.nan)]
)
def test_a_laser_scan_with_non_finite_angles_is_refused(tmp_path, capsys, field, value):
    body = L.mount(0.05, 0, 0.15, 0.0)
    kw = {field: value}

    def laser(log):
        log.write("/scan", "sensor_msgs/msg/LaserScan", 100.0, log.laser(100.0, np.ones(360), **kw))

    src = L.write_frames(
        tmp_path / "in.bag", "ros1", [(100.0, "cam_opt", _wall(1.0))], tf=L.camera_tf(("cam", body)), extra=laser
    )
    rc, err = _run(capsys, src, "--out", tmp_path / "o.bag", "--depth-topic", L.DEPTH_TOPIC, "--laser-topic", "/scan")
    assert rc == 2 and len(err.splitlines()) == 1, err
    assert err.startswith("hsr scan: /scan: LaserScan") and field in err, err
    assert not (tmp_path / "o.bag").exists()


def test_a_principal_point_outside_the_image_is_named(tmp_path, capsys):
    body = L.mount(0.05, 0, 0.15, 0.0)
    cam = L.Pinhole(cx_override=1e6)
    src = L.write_frames(
        tmp_path / "in.bag", "ros1", [(100.0, "cam_opt", _wall(1.0, cam))], cam=cam, tf=L.camera_tf(("cam", body))
    )
    rc, err = _run(capsys, src, "--out", tmp_path / "o.bag", "--depth-topic", L.DEPTH_TOPIC)
    assert rc == 2 and len(err.splitlines()) == 1, err
    assert err.startswith(f"hsr scan: {L.INFO_TOPIC}: the principal point cx=1e+06 lies outside the image"), err
    # with --fov the conversion runs, but nothing is measured: a note says so
    rc = main(
        ["scan", str(src), "--out", str(tmp_path / "o.bag"), "--depth-topic", L.DEPTH_TOPIC, "--fov", "90", "--quiet"]
    )
    out = capsys.readouterr().out
    assert rc == 0 and "note: no slot of any scan was measured" in out, out
    assert not np.any(L.read_scans(tmp_path / "o.bag")[1] == 0)


@pytest.mark.parametrize("fmt, name, lower", [("ros1", "in.BAG", "in.bag"), ("mcap", "in.Mcap", "in.mcap")])
def test_an_input_suffix_in_capitals_is_named(tmp_path, one_camera, fmt, name, lower):
    """The reader tells a file's format by its lower-case suffix: a log named in capitals gets
    one error naming the file and the name to give it, not "not a log hsr reads"."""
    cams, sim = one_camera
    src = L.write_log(tmp_path / f"in{SUFFIX[fmt]}", fmt, cams, sim).rename(tmp_path / name)
    with pytest.raises(hsr_io.BagError, match=f"{name}: rename it to {lower} "):
        hsr_io.bag_format(src)
    with pytest.raises(hsr_io.BagError, match=f"rename it to {lower} "):
        convert(src, tmp_path / f"out{SUFFIX[fmt]}", ScanConfig(depth_topics=(DEPTH,), odom_topic="/odom"))


# ------------------------------------------------------------------ hsr scan --policy: actions and agreement

GOAL = (1.5, 1.0)  #: in the odometry frame, which is the world frame in io_logs' logs


def _reference_actions(sim, ranges):
    """The laser policy's action per frame, worked out without hsr.io: on the reference scan
    (hsr.Pipeline on the simulator's arrays), and on the true laser at its beams k * 15 degrees
    (every 15th of the 360, read as the planner reads a laser: no return 3.5 m, clamped into
    [0.12, 3.5]), the goal's distance and heading from the true pose."""
    from hsr import Planner
    from hsr.observation import goal_geometry

    planner = Planner.load("laser")
    cam, las = [], []
    for t, r, lz in zip(sim["times"], ranges, sim["lasers"]):
        d, h = goal_geometry(L.pose_at(t), GOAL)
        cam.append(planner.act(r, d, h).index)
        laser24 = np.clip(np.where(np.isfinite(lz[::15]), lz[::15], 3.5), 0.12, 3.5)
        las.append(planner.act(laser24, d, h).index)
    return np.array(cam), np.array(las)


def test_scan_policy_acts_on_each_scan_and_on_the_laser(tmp_path, capsys, one_camera):
    from hsr.sim.robot import ACTIONS

    cams, sim = one_camera
    src = L.write_log(tmp_path / "in.bag", "ros1", cams, sim)
    out, js = tmp_path / "out.bag", tmp_path / "r.json"
    argv = ["--depth-topic", DEPTH, "--odom-topic", "/odom", "--laser-topic", "/scan", "--policy", "laser"]
    rc = main(["scan", str(src), "--out", str(out), *argv, "--goal", "1.5,1", "--json", str(js), "--quiet"])
    text = capsys.readouterr().out
    assert rc == 0, text
    _, ref = _reference_depth(cams)
    cam, las = _reference_actions(sim, [r for r, _ in ref])
    assert len(set(zip(cam, las))) > 1 and (cam != las).any() and (cam == las).any()  # both cases occur
    import json

    a = json.loads(js.read_text())["agreement"]
    assert a["per_scan"]["camera"] == cam.tolist() and a["per_scan"]["laser"] == las.tolist()
    assert a["compared"] == a["actions"] == 12 and a["stops"] == {} and a["no_goal"] == 0
    assert a["agreement"] == pytest.approx(np.mean(cam == las))
    assert a["within_one"] == pytest.approx(np.mean(np.abs(cam - las) <= 1))
    want = np.zeros((5, 5), int)
    np.add.at(want, (cam, las), 1)
    assert a["confusion"] == want.tolist()
    assert [(d["camera"], d["laser"]) for d in a["disagreements"]] == [(c, b) for c, b in zip(cam, las) if c != b]
    assert f"action agreement vs /scan: {100 * np.mean(cam == las):.1f} %" in text
    # the log: a command per scan, the two actions of each disagreeing scan at its log time
    scan_log = dict(zip(_read_scans(out)[1].tolist(), range(12)))
    with Bag(out) as bag:
        cmds = [m for m in bag.messages(["/hsr/cmd_vel"])]
        dis = [m for m in bag.messages(["/hsr/disagreement"])]
    assert [m.msg.twist.angular.z for m in cmds] == pytest.approx([ACTIONS[c] for c in cam])
    assert all(m.msg.twist.linear.x == pytest.approx(0.15) for m in cmds)
    assert [(scan_log[m.log_time_ns], *m.msg.data.tolist()) for m in dis] == [
        (k, c, b) for k, (c, b) in enumerate(zip(cam, las)) if c != b
    ]


def test_scan_policy_goal_topic_takes_the_newest_goal_at_or_before_each_scan(tmp_path, one_camera):
    """Goals on a PoseStamped topic: none before the first frame's stamp + 0.5 s (those scans
    get no action), then two goals; each scan acts toward the newest stamped at or before it."""
    from hsr import Planner
    from hsr.observation import goal_geometry

    cams, sim = one_camera
    goals = [(L.T0 + 0.5, (1.5, 1.0)), (L.T0 + 1.2, (-1.0, 2.0))]

    def extra(log):
        T = log.T
        for t, (x, y) in goals:
            pose = T["geometry_msgs/msg/Pose"](
                position=T["geometry_msgs/msg/Point"](x=x, y=y, z=0.0),
                orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
            )
            msg = T["geometry_msgs/msg/PoseStamped"](header=log.header(t, "odom"), pose=pose)
            log.write("/goal", "geometry_msgs/msg/PoseStamped", t, msg)

    log = L._Log(tmp_path / "goals", "ros2-sqlite3")
    extra(log)
    log.close()
    # the camera's log and the goals' in one: io_logs writes one log per call
    src = L.write_log(tmp_path / "cam", "ros2-sqlite3", cams, sim)
    merged = _merge_logs([tmp_path / "goals", src], tmp_path / "both")
    report = convert(
        merged,
        tmp_path / "out",
        ScanConfig(depth_topics=(DEPTH,), odom_topic="/odom", policy="laser", goal_topic="/goal"),
    )
    a = report.agreement
    _, ref = _reference_depth(cams)
    planner = Planner.load("laser")
    want = []
    for t, (r, _) in zip(sim["times"], ref):
        g = [xy for s, xy in goals if s <= t + 1e-9]
        if g:
            want.append((t, planner.act(r, *goal_geometry(L.pose_at(t), g[-1])).index))
    assert a["no_goal"] == 12 - len(want) == 3
    assert a["per_scan"]["stamp"] == pytest.approx([t for t, _ in want])
    assert a["per_scan"]["camera"] == [c for _, c in want]
    assert a["compared"] == 0 and a["agreement"] is None  # no laser topic given


def _merge_logs(sources, out):
    """One ROS 2 log of every message of the ROS 2 logs ``sources`` (rosbags' own reader and
    writer)."""
    from rosbags.highlevel import AnyReader
    from rosbags.rosbag2 import Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.LATEST)
    with AnyReader([Path(s) for s in sources], default_typestore=ts) as r, Writer(out, version=9) as w:
        conns = {}
        for c, t, raw in r.messages():
            key = (c.topic, c.msgtype)
            if key not in conns:
                conns[key] = w.add_connection(c.topic, c.msgtype, typestore=ts)
            w.write(conns[key], t, ts.serialize_cdr(r.deserialize(raw, c.msgtype), c.msgtype))
    return out


def test_scan_policy_bad_input_is_one_line(tmp_path, capsys, one_camera):
    from hsr.observation import OBSERVATION_LAYOUT
    from hsr.rl import DDQNAgent, DDQNConfig, save_policy

    cams, sim = one_camera
    src = L.write_log(tmp_path / "in.bag", "ros1", cams, sim)
    no_odom = L.write_log(tmp_path / "still.bag", "ros1", cams, sim, odom=False)
    wide = save_policy(tmp_path / "wide.pt", DDQNAgent(30, 5, DDQNConfig(hidden=(8,))), OBSERVATION_LAYOUT, {})
    base = ["--out", tmp_path / "o.bag", "--depth-topic", DEPTH]
    odom = ["--odom-topic", "/odom"]
    cases = [
        ([src, *base, *odom, "--policy", "lidar", "--goal", "1,1"], "policy 'lidar' is neither a file nor a shipped"),
        ([src, *base, *odom, "--policy", wide, "--goal", "1,1"], "takes observations of size 30"),
        (
            [src, *base, *odom, "--policy", "laser", "--goal", "1,1", "--layout", "paper"],
            "policy: slots: the scan's slot",
        ),
        ([src, *base, "--policy", "laser", "--goal", "1,1"], "goal: the goal is in the odometry frame"),
        ([no_odom, *base, *odom, "--policy", "laser", "--goal", "1,1"], "odometry topic /odom: no such topic"),
        ([src, *base, *odom, "--policy", "laser"], "policy: the planner needs a goal"),
        ([src, *base, *odom, "--goal", "1,1"], "goal: a goal is for the planner"),
        ([src, *base, *odom, "--policy", "laser", "--goal-topic", "/odom"], "goal topic /odom: has type"),
    ]
    for argv, text in cases:
        rc, err = _run(capsys, *argv)
        assert rc == 2 and len(err.splitlines()) == 1 and text in err, (argv, err)
    assert _leftovers(tmp_path, {"in.bag", "still.bag", "wide.pt"}) == []
    for goal in ("nan,1", "1", "1,inf"):  # argparse refuses it: exit 2 naming --goal
        with pytest.raises(SystemExit) as e:
            main(["scan", str(src), *map(str, base), *odom, "--policy", "laser", "--goal", goal])
        assert e.value.code == 2 and "--goal" in capsys.readouterr().err
    with pytest.raises(ValueError, match="goal must be two finite numbers"):
        ScanConfig(depth_topics=(DEPTH,), odom_topic="/odom", policy="laser", goal=(math.nan, 1.0))
    # the paper's reading on purpose: --no-slot-check runs it, and says so
    rc = main(
        ["scan", str(src), *map(str, base), *odom, "--policy", "laser", "--goal", "1,1"]
        + ["--layout", "paper", "--no-slot-check", "--quiet"]
    )
    out = capsys.readouterr().out
    assert rc == 0 and "note: policy: the scan's slot" in out, out


def test_scan_policy_is_recorded(tmp_path, capsys, one_camera):
    cams, sim = one_camera
    src = L.write_log(tmp_path / "in.bag", "ros1", cams, sim)
    argv = [src, "--out", tmp_path / "o.bag", "--depth-topic", DEPTH, "--odom-topic", "/odom"]
    argv += ["--laser-topic", "/scan", "--policy", "laser", "--goal", "1.5,1", "--rrd", tmp_path / "run.rrd"]
    rc, err = _run(capsys, *argv)
    assert rc == 0, err
    rows, _ = _rrd(tmp_path / "run.rrd")
    _, ref = _reference_depth(cams)
    cam, las = _reference_actions(sim, [r for r, _ in ref])
    assert [r["Scalars:scalars"][0] for _, r in rows["/rl/action"]] == cam.tolist()
    assert [r["Scalars:scalars"][0] for _, r in rows["/rl/action_laser"]] == las.tolist()
    differ = [k + 1 for k in range(12) if cam[k] != las[k]]
    assert [s for s, _ in rows["/rl/disagreement"]] == differ
