"""``hsr sim-bag`` / ``hsr.io.write_sim_bag``: a simulated run written as a robot log.

References: the simulator itself. The round trip converts a sim-made log with ``hsr scan``
(``hsr.io.convert``) and requires the simulator's own scans of the same frames (the
environment's ``info["ranges"]``, kept in ``SimBag.ranges``); the messages are checked
against a second run of the environment with the same seed and actions (its depth images,
odometry, poses, goals, laser), against the sub-cameras' extrinsics and intrinsics, and the
goal's distance and heading from the odometry pose against the environment's.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rosbags")

import hsr  # noqa: E402
from hsr.cli import main  # noqa: E402
from hsr.estimator import Source  # noqa: E402
from hsr.io import Bag, convert, depth_frames, frame_pose, static_transforms, write_sim_bag  # noqa: E402
from hsr.io.simbag import T0_NS, depth_topic  # noqa: E402
from hsr.names import DEFAULT  # noqa: E402
from hsr.observation import goal_geometry  # noqa: E402

STEPS = 45


def _scans(path) -> dict[int, tuple[np.ndarray, np.ndarray]]:
    """stamp ns -> (ranges, source codes) of a converted log's /hsr/scan."""
    out = {}
    with Bag(path) as bag:
        for m in bag.messages(["/hsr/scan"]):
            ns = m.msg.header.stamp.sec * 10**9 + m.msg.header.stamp.nanosec
            out[ns] = (np.asarray(m.msg.ranges, np.float64), np.asarray(m.msg.intensities).astype(np.uint8))
    return out


@pytest.fixture(scope="module")
def bags(tmp_path_factory):
    """Sim-made logs of several cameras, models, encodings and formats (seed 1: no collision
    in these steps; from step 35 on the realistic camera has too-close pixels)."""
    d = tmp_path_factory.mktemp("simbags")
    cases = {
        # name: (sensor, camera model, encoding, output)
        "c90": ("camera90", "realsense", "32FC1", "c90.bag"),
        "c180mm": ("camera180", "realsense", "16UC1", "c180mm"),
        "c120": ("camera120", "ideal", "16UC1", "c120.mcap"),
        "c180": ("camera180", "realsense", "32FC1", "c180"),
        "rig": ("camera360", "realsense", "32FC1", "rig.bag"),
    }
    return {
        name: write_sim_bag(d / out, sensor=s, steps=STEPS, seed=1, camera_model=m, encoding=e, policy="laser")
        for name, (s, m, e, out) in cases.items()
    }


@pytest.mark.parametrize("name", ["c90", "c120", "c180"])
def test_hsr_scan_on_a_sim_bag_gives_the_simulators_scans(tmp_path, bags, name):
    """One camera (one pinhole, or two side by side): every frame's scan is the
    simulator's, to float32 rounding, once hsr scan runs the simulator's chain: the option that
    differs is the footprint (hsr scan's default homogenizes each pixel over its footprint u
    +- 1/2, the simulator at its centre: ``footprint=False``, ``--no-footprint``), and the
    too-close depth (the camera's Min-Z, or the state off for the ideal camera). camera180's
    log holds too-close beams (-inf pixels in 32FC1, REP-117): range_min, measured, in both."""
    b = bags[name]
    if name == "c180":
        assert ((b.ranges <= 0.12 + 1e-6) & (b.source == Source.MEASURED)).any()
    assert b.ended == "steps" and b.steps == STEPS
    report = convert(b.path, tmp_path / "out", b.scan_config())
    got = _scans(tmp_path / "out")
    assert sorted(got) == sorted(b.stamps_ns.tolist())  # the same frames (a dropped one in neither)
    assert len(got) >= STEPS - 3 and report.scans == len(got)
    for stamp, ranges, source in zip(b.stamps_ns, b.ranges, b.source):
        np.testing.assert_allclose(got[stamp][0], ranges, rtol=0, atol=1e-6, err_msg=f"stamp {stamp}")
        np.testing.assert_array_equal(got[stamp][1], source)
    # the named option matters: with hsr scan's default footprint the scans are not the same
    convert(b.path, tmp_path / "fp", b.scan_config(footprint=True))
    fp = _scans(tmp_path / "fp")
    assert any(np.abs(fp[s][0] - r).max() > 1e-3 for s, r in zip(b.stamps_ns, b.ranges))


def test_the_rig_agrees_where_measured_and_its_estimates_differ_by_the_motion(tmp_path, bags):
    """The 360 rig (four pinholes on four topics, put together by the synchronizer): the same
    sets, and every measured slot the simulator's. The estimated slots (the seams between the
    pinholes at 0, 90, 180 and 270 degrees) differ by the motion the estimator is handed: the
    simulator's is the odometry of the control steps since the last set, hsr scan's the
    odometry between the sets' stamps (interpolated at each): a millimetre in the median, a few
    centimetres at most for nine in ten (one estimate now and then takes another source)."""
    b = bags["rig"]
    assert len(b.depth_topics) == 4 and b.fov_deg == 360
    convert(b.path, tmp_path / "out", b.scan_config())
    got = _scans(tmp_path / "out")
    assert sorted(got) == sorted(b.stamps_ns.tolist()) and b.sets_skipped == 0
    err = []
    for stamp, ranges, source in zip(b.stamps_ns, b.ranges, b.source):
        r, s = got[stamp]
        meas = source == Source.MEASURED
        np.testing.assert_array_equal(s == Source.MEASURED, meas)  # an estimate's kind may differ
        np.testing.assert_allclose(r[meas], ranges[meas], rtol=0, atol=1e-6)
        err += np.abs(r[~meas] - ranges[~meas]).tolist()
    err = np.array(err)
    assert len(err) >= 3 * len(b.stamps_ns)  # the four seams are estimated
    assert np.median(err) < 0.005 and np.quantile(err, 0.9) < 0.05, (np.median(err), np.quantile(err, 0.9))


def test_16uc1_has_no_too_close_value(tmp_path, bags):
    """The difference 16UC1 makes: a too-close pixel is written 0, no return (the format has
    no other value, as a D435 writes it), so a beam the simulator reads too close (range_min)
    reads no return (range_max) in hsr scan; every scan before the first such frame is the
    simulator's."""
    b = bags["c180mm"]
    convert(b.path, tmp_path / "out", b.scan_config())
    got = _scans(tmp_path / "out")
    close = (b.ranges <= 0.12 + 1e-6) & (b.source == Source.MEASURED)
    first = int(np.flatnonzero(close.any(axis=1))[0])
    for i, stamp in enumerate(b.stamps_ns):
        r = got[stamp][0]
        if i < first:
            np.testing.assert_allclose(r, b.ranges[i], rtol=0, atol=1e-6)
        np.testing.assert_array_equal(r[close[i]], 3.5)


def _replay(b):
    """The same run again, step by step: (info per step, the environment)."""
    from hsr.sim import NavEnv, NavEnvConfig, World

    env = NavEnv(
        NavEnvConfig(
            sensor=b.sensor,
            world=World.load(b.world),
            max_steps=b.steps,
            camera_model=b.camera_model,
            odom_noise=b.odom_noise,
            full_laser_scan=True,
            trace=True,
            **b.setup._asdict(),
        )
    )
    _, info = env.reset(seed=b.seed)
    infos = [info]
    for a in b.actions:
        infos.append(env.step(int(a))[4])
    return infos, env


@pytest.mark.parametrize("name", ["c90", "c180mm"])
def test_the_messages_are_the_simulators(bags, name):
    from hsr.sim.robot import relative_motion

    b = bags[name]
    infos, env = _replay(b)
    try:
        with Bag(b.path) as bag:
            tree = static_transforms(bag)
            n_frames = too_close = 0
            for j, sub in enumerate(env.sub_cameras):
                # /tf_static: the optical frame where the simulator mounts the pinhole
                np.testing.assert_allclose(
                    frame_pose(tree, f"camera{j}_optical_frame", "base_link"), sub.extrinsic, atol=1e-12
                )
                # depth images: 32FC1 as captured (NaN holes, -inf too close); 16UC1 whole mm, 0 for both
                images = {f.stamp_ns: f for f in depth_frames(bag, depth_topic(j))}
                for k, info in enumerate(infos):
                    stamp = T0_NS + k * 200_000_000
                    depths = dict(info["trace"].depths)
                    if not depths:
                        assert stamp not in images  # a dropped frame is not in the log
                        continue
                    n_frames += 1
                    f, want = images[stamp], depths[j]
                    too_close += int(np.isneginf(want).sum())
                    assert f.intrinsics == sub.intrinsics and f.frame_id == f"camera{j}_optical_frame"
                    if b.encoding == "32FC1":
                        np.testing.assert_array_equal(f.depth, want)
                    else:
                        mm = np.round(np.where(np.isfinite(want), want, 0.0) * 1000)
                        np.testing.assert_array_equal(f.depth, mm.astype(np.uint16))
                assert len(images) == n_frames / (j + 1)
            assert n_frames == b.images and too_close > 0
            msgs = {t: list(bag.messages([t])) for t in ("/odom", "/ground_truth", "/goal", "/scan")}
        assert all(len(v) == len(infos) for v in msgs.values())
        prev = None
        for k, info in enumerate(infos):
            o, g, s = (msgs[t][k].msg for t in ("/odom", "/goal", "/scan"))
            truth = msgs["/ground_truth"][k].msg.pose.pose
            for m in (o, g, s):
                assert m.header.stamp.sec * 10**9 + m.header.stamp.nanosec == T0_NS + k * 200_000_000
            yaw = lambda q: 2 * math.atan2(q.z, q.w)  # noqa: E731
            np.testing.assert_allclose(
                [
                    truth.position.x,
                    truth.position.y,
                    math.remainder(yaw(truth.orientation) - info["pose"][2], 2 * math.pi),
                ],
                [info["pose"][0], info["pose"][1], 0.0],
                atol=1e-12,
            )
            pose = (o.pose.pose.position.x, o.pose.pose.position.y, yaw(o.pose.pose.orientation))
            if prev is not None:  # the odometry's motion of each step is the simulator's (with its noise)
                np.testing.assert_allclose(relative_motion(prev, pose), info["odometry"], atol=1e-12)
            prev = pose
            # the goal in the odometry frame: distance and heading from the odometry pose
            d, h = goal_geometry(pose, (g.pose.position.x, g.pose.position.y))
            assert d == pytest.approx(info["goal_distance"], abs=1e-9)
            assert math.remainder(h - info["heading"], 2 * math.pi) == pytest.approx(0.0, abs=1e-9)
            assert s.angle_increment == pytest.approx(2 * math.pi / 360) and len(s.ranges) == 360
            np.testing.assert_array_equal(np.asarray(s.ranges), info["laser_scan_360"])
        noisy = np.array([i["odometry"] for i in infos[1:]])
        true = np.array([relative_motion(a["pose"], c["pose"]) for a, c in zip(infos, infos[1:])])
        assert np.abs(noisy - true).max() > 1e-4  # the odometry carries its noise
    finally:
        env.close()


def test_actions_on_a_sim_bag_are_the_simulators(tmp_path, bags):
    """The laser policy drove on the laser: hsr scan's action on the log's laser is the action
    the simulator took, every frame; the agreement figures are those of the two action lists."""
    b = bags["c90"]
    report = convert(b.path, tmp_path / "out", b.scan_config(policy="laser", goal_topic="/goal"))
    a = report.agreement
    per = a["per_scan"]
    steps = [round((s * 1e9 - T0_NS) / 2e8) for s in per["stamp"]]
    taken = [int(b.actions[k]) for k in steps if k < b.steps]
    assert len(taken) >= STEPS - 3
    assert per["laser"][: len(taken)] == taken
    cam, las = np.array(per["camera"]), np.array(per["laser"])
    assert a["compared"] == len(cam) and a["agreement"] == pytest.approx(np.mean(cam == las))
    assert a["within_one"] == pytest.approx(np.mean(np.abs(cam - las) <= 1))


def test_a_camera_policy_driving_on_its_camera_acts_in_hsr_scan_as_in_the_simulator(tmp_path):
    b = write_sim_bag(tmp_path / "in", sensor="camera90", steps=25, seed=2, policy="camera90", encoding="32FC1")
    report = convert(b.path, tmp_path / "out", b.scan_config(policy="camera90", goal_topic="/goal"))
    per = report.agreement["per_scan"]
    steps = [round((s * 1e9 - T0_NS) / 2e8) for s in per["stamp"]]
    pairs = [(c, int(b.actions[k])) for c, k in zip(per["camera"], steps) if k < b.steps]
    assert len(pairs) >= 22 and all(c == t for c, t in pairs)


def _cli(capsys, *argv) -> tuple[int, str, str]:
    rc = main(["sim-bag", *map(str, argv), "--quiet"])
    out = capsys.readouterr()
    return rc, out.out, out.err.strip()


def test_cli_writes_the_log_and_the_scan_command_it_prints_runs(tmp_path, capsys):
    out = tmp_path / "run.bag"
    rc, text, err = _cli(capsys, "--out", out, "--steps", 6, "--sensor", "camera180", "--json", tmp_path / "r.json")
    assert rc == 0, err
    line = next(x for x in text.splitlines() if x.startswith("the simulator's chain in hsr scan: "))
    assert "note: 16UC1 has no too-close value" in text  # the default encoding of the realistic camera
    import json
    import shlex

    d = json.loads((tmp_path / "r.json").read_text())
    assert d["steps"] == 6 and d["format"] == "ros1" and d["depth_topics"] == [depth_topic(0), depth_topic(1)]
    argv = shlex.split(line.split(": ", 1)[1])
    assert argv[:2] == ["hsr", "scan"] and "--no-footprint" in argv and "--fov" in argv
    argv[argv.index("--out") + 1] = str(tmp_path / "scan.bag")
    assert main([*argv[1:], "--quiet"]) == 0
    with Bag(out) as bag:
        assert bag.format == "ros1"
        assert {"/odom", "/scan", "/goal", "/tf_static", "/ground_truth", depth_topic(1)} <= set(bag.topics)


def test_cli_bad_arguments_are_one_line_and_write_nothing(tmp_path, capsys):
    out = tmp_path / "run"
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "notes.txt").write_text("keep")
    cases = [
        (["--out", out, "--steps", 2, "--policy", "lidar"], "--policy: policy 'lidar' is neither a file"),
        (["--out", tmp_path / "mine", "--steps", 2], "exists"),
        (["--out", tmp_path / "mine", "--steps", 2, "--overwrite"], "is a folder that is not a ROS 2 bag"),
        (["--out", out, "--json", out, "--steps", 2], "--json"),
    ]
    for argv, text in cases:
        rc, _, err = _cli(capsys, *argv)
        assert rc == 2 and len(err.splitlines()) == 1 and text in err, (argv, err)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["mine"]
    assert (tmp_path / "mine" / "notes.txt").read_text() == "keep"
    for argv in (["--sensor", "laser"], ["--odom-noise", "1 nan 2"], ["--encoding", "rgb8"]):
        with pytest.raises(SystemExit) as e:
            main(["sim-bag", "--out", str(out), *argv])
        assert e.value.code == 2
    capsys.readouterr()
    with pytest.raises(ValueError, match="sensor"):
        write_sim_bag(out, sensor="laser")
    with pytest.raises(TypeError, match="setup"):
        write_sim_bag(out, setup=tuple(DEFAULT))
    assert not out.exists()


def test_an_existing_log_is_replaced_only_with_overwrite(tmp_path, capsys):
    out = tmp_path / "run.mcap"
    assert _cli(capsys, "--out", out, "--steps", 2)[0] == 0
    size = out.stat().st_size
    rc, _, err = _cli(capsys, "--out", out, "--steps", 4)
    assert rc == 2 and "exists" in err and out.stat().st_size == size
    assert _cli(capsys, "--out", out, "--steps", 4, "--overwrite")[0] == 0
    with Bag(out) as bag:
        assert bag.format == "mcap" and bag.count("/odom") == 5
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.mcap"]


def test_a_log_of_a_collision_ends_there(tmp_path):
    """A run that collides ends at that step: the log holds the frames up to it."""
    b = write_sim_bag(tmp_path / "in", sensor="camera90", steps=300, seed=1, camera_model="ideal", policy="laser")
    assert b.ended == "collision" and b.steps < 300
    with Bag(b.path) as bag:
        assert bag.count("/odom") == b.steps + 1


ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "docs" / "results" / "action_agreement"


@pytest.mark.parametrize("folder", [RESULTS, RESULTS / "ideal"])
def test_the_committed_agreement_tables_are_the_tools_and_add_up(folder):
    """docs/io.md and the result folder show the table tools/action_agreement.py renders from
    the committed JSON; each pooled figure is the per-log figures weighted by their counts."""
    import json
    import runpy

    results = json.loads((folder / "action_agreement.json").read_text())
    tool = runpy.run_path(str(ROOT / "tools" / "action_agreement.py"))
    table = tool["table"](results)
    assert table in (folder / "action_agreement.md").read_text()
    assert table in (ROOT / "docs" / "io.md").read_text()
    for sensor in results["sensors"]:
        runs = [r for r in results["runs"] if r["sensor"] == sensor]
        for setup in ("paper", "recommended"):
            n = sum(r[setup]["compared"] for r in runs)
            agree = sum(r[setup]["agreement"] * r[setup]["compared"] for r in runs) / n
            p = results["pooled"][sensor][setup]
            assert p["compared"] == n and p["agreement"] == pytest.approx(agree)
            full = [r for r in runs if r["steps"] == results["steps"]]
            assert full and all(r["frames"] >= 300 for r in full)  # logs of 300 frames and more
            assert results["pooled_full"][sensor][setup]["compared"] == sum(r[setup]["compared"] for r in full)


def test_a_held_output_fails_at_once_naming_the_holder(tmp_path):
    """--out is locked like every output of the CLI: a second writer (here another process,
    while this one holds the lock) fails at the start with one line, and writes nothing."""
    import os
    import subprocess
    import sys

    from hsr._io import output_lock

    out = tmp_path / "run.bag"
    with output_lock(out, "--out"):
        r = subprocess.run(
            [sys.executable, "-m", "hsr.cli", "sim-bag", "--out", str(out), "--steps", "100000", "--quiet"],
            capture_output=True,
            text=True,
            timeout=120,
            # the child imports the hsr this test imported (installed, or a PYTHONPATH source tree)
            env={**os.environ, "PYTHONPATH": str(Path(hsr.__file__).resolve().parents[1])},
        )
    err = [x for x in r.stderr.splitlines() if x.startswith("hsr sim-bag:")]
    assert r.returncode == 2 and len(err) == 1 and f"in use by process {os.getpid()}" in err[0], r.stderr
    assert not out.exists() and not list(tmp_path.glob(".run.bag*"))
