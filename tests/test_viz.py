"""Rerun recordings (hsr.viz): recordings are read back with rerun.chunk.RrdReader and checked
against the entity tree of docs/recording.md: every path, its timelines and time types, the
number of rows for N steps, every-k and stage switches, values, and that recording leaves the
run unchanged. Kept small (tens of steps): the whole file runs in a few seconds."""

from __future__ import annotations

import math

import numpy as np
import pytest

rr = pytest.importorskip("rerun")
import hsr  # noqa: E402
from hsr.layout import make_layout  # noqa: E402
from hsr.names import DEFAULT_LAYOUT  # noqa: E402
from hsr.sim import NavEnv  # noqa: E402
from hsr.sim.sensors import FrameTiming, Rig360Config  # noqa: E402
from hsr.viz import STAGES, TIMELINES, Recorder, parse_stages  # noqa: E402
from hsr.viz._arrow import tensor_array  # noqa: E402
from hsr.viz.blueprint import ACTION_NAMES, HEADING_COLOR, ROBOT_COLOR, SERIES_COLORS, TRAIL_COLOR  # noqa: E402
from rerun.chunk import RrdReader  # noqa: E402

N = 30
TIMES = {"step", "sim_time", "episode"}

# docs/recording.md, per family: the per-step entities (one row per recorded step) and the
# static ones, for one camera with one sub-camera (camera90).
WORLD_STATIC = [
    "/world",
    "/world/arena/walls",
    "/world/arena/boxes",
    "/world/arena/cylinders",
    "/world/goals",
    "/world/robot/body",
    "/world/robot/heading",
]
WORLD_STEP = ["/world/robot", "/world/goal", "/world/trajectory"]
SENSORS_STEP = [
    "/world/robot/sensors/laser",
    "/world/robot/sensors/cam0/image/depth",
    "/world/robot/sensors/cam0/cloud",
]
SENSORS_ONCE = ["/world/robot/sensors/cam0", "/world/robot/sensors/cam0/image"]  # once per env
STAGES_STATIC = ["/stages", "/stages/rings"]
STAGES_STEP = [
    "/stages/X",
    "/stages/Y",
    "/stages/estimates",
    "/stages/ranges",
    "/stages/laser",
    "/stages/error",
    "/stages/mae",
]
RL_ENV_STEP = ["/rl/action", "/rl/reward"]


def read(path):
    """{entity: {"static": rows, "rows": temporal rows, "timelines": set}}, the index
    columns' Arrow types, and the store."""
    store = RrdReader(path).store()
    out: dict = {}
    for chunk in store.stream():
        e = out.setdefault(chunk.entity_path, {"static": 0, "rows": 0, "timelines": set()})
        if chunk.is_static:
            e["static"] += chunk.num_rows
        else:
            e["rows"] += chunk.num_rows
            e["timelines"].add(frozenset(chunk.timeline_names))
    types = {}
    for field in store.schema().to_arrow():
        meta = field.metadata or {}
        if meta.get(b"rerun:kind") == b"index":
            types[field.name] = str(field.type)
    return out, types, store


def column(store, entity, component):
    """Every temporal value of ``entity``'s ``component`` with its step, sorted by step."""
    vals = []
    for chunk in store.stream():
        if chunk.entity_path != entity or chunk.is_static:
            continue
        rb = chunk.to_record_batch()
        steps = rb.column(rb.schema.names.index("step")).to_pylist()
        data = rb.column(rb.schema.names.index(component)).to_pylist()
        vals += list(zip(steps, data))
    return [v for _, v in sorted(vals, key=lambda t: t[0])]


def static(store, entity, component):
    """The static value of ``entity``'s ``component`` (the last one logged)."""
    val = None
    for chunk in store.stream():
        if chunk.entity_path == entity and chunk.is_static:
            rb = chunk.to_record_batch()
            if component in rb.schema.names:
                val = rb.column(rb.schema.names.index(component)).to_pylist()[-1]
    assert val is not None, (entity, component)
    return val


def rgba(c) -> int:
    """A colour as Rerun stores it: 0xRRGGBBAA."""
    r, g, b, a = (*c, 255)[:4]
    return (r << 24) | (g << 16) | (b << 8) | a


def drive(env, steps, seed=0, infos=None):
    rng = np.random.default_rng(seed)
    env.reset(seed=seed)
    episodes = 1
    for _ in range(steps):
        obs, r, term, trunc, info = env.step(int(rng.integers(5)))
        if infos is not None:
            infos.append(info)
        if term or trunc:
            env.reset()
            episodes += 1
    return episodes


@pytest.fixture(scope="module")
def camera90(tmp_path_factory):
    path = tmp_path_factory.mktemp("viz") / "camera90.rrd"
    infos = []
    with Recorder(path, batch=7) as rec:  # several batches, one partial
        # whole-bin beams: every beam is a return or +inf, so X read back from the recording
        # is the trace's X (unseen beams, NaN, are drawn like +inf: test_unseen_beams_drawn_grey)
        env = rec.wrap(NavEnv("camera90", seed=0, max_steps=12, aperture=None, mark_unseen=False))
        episodes = drive(env, N, infos=infos)
        env.close()
    return path, rec, infos, episodes


def test_every_documented_entity_on_the_right_timelines(camera90):
    path, rec, infos, episodes = camera90
    ents, types, _ = read(path)
    for p in WORLD_STATIC:
        assert ents[p]["static"] >= 1 and ents[p]["rows"] == 0, p
    for p in WORLD_STEP + SENSORS_STEP + STAGES_STEP + RL_ENV_STEP:
        assert ents[p]["rows"] == N, (p, ents[p])
        assert ents[p]["timelines"] == {frozenset(TIMES)}, p
    for p in SENSORS_ONCE:
        assert ents[p]["rows"] == 1 and ents[p]["timelines"] == {frozenset(TIMES)}, p
    assert ents["/stages"]["static"] == 1  # the source-code annotation context
    for p in STAGES_STATIC:
        assert ents[p]["static"] >= 1 and ents[p]["rows"] == 0, p
    # rl/return: one row per finished episode (max_steps=12 truncates), no agent entities.
    finished = sum(bool(i["collision"]) or i["steps"] == 12 for i in infos)
    assert ents["/rl/return"]["rows"] == finished == episodes - 1
    for p in ("/rl/q", "/rl/epsilon", "/rl/loss", "/eval/goals", "/sync/offset", "/stages/map"):
        assert p not in ents, p  # no agent, no evaluation, no rig, no map estimator
    assert types == {"step": "int64", "sim_time": "duration[ns]", "episode": "int64"}
    assert TIMELINES == {"step": "sequence", "sim_time": "duration", "episode": "sequence"}
    assert rec.counts["stages/X"] == N
    assert len(RrdReader(path).blueprints()) >= 1  # the default blueprint is in the file


def test_timeline_values_and_recorded_values(camera90):
    path, rec, infos, _ = camera90
    _, _, store = read(path)
    # step 1..N, sim_time = step * dt, episode = resets so far (max_steps=12 -> new episodes).
    for chunk in store.stream():
        if chunk.entity_path != "/world/robot" or chunk.is_static:
            continue
        rb = chunk.to_record_batch()
        step = np.array(rb.column(rb.schema.names.index("step")).to_pylist())
        sim = rb.column(rb.schema.names.index("sim_time")).cast("int64").to_numpy()
        np.testing.assert_array_equal(sim, np.round(step * 0.2e9).astype(np.int64))
    episodes = []
    e = 0
    for i in infos:
        episodes.append(e)
        if i["collision"] or i["steps"] == 12:
            e += 1
    # The episode timeline of every per-step entity: the resets before that step (0 first).
    for p in WORLD_STEP + SENSORS_STEP + STAGES_STEP + RL_ENV_STEP:
        rows = []
        for chunk in store.stream():
            if chunk.entity_path == p and not chunk.is_static:
                rb = chunk.to_record_batch()
                names = rb.schema.names
                rows += zip(rb.column(names.index("step")).to_pylist(), rb.column(names.index("episode")).to_pylist())
        rows.sort()
        assert [s for s, _ in rows] == list(range(1, N + 1)), p
        np.testing.assert_array_equal([e for _, e in rows], episodes, err_msg=p)
    assert len(set(episodes)) > 1  # the run spans several episodes
    got = column(store, "/world/robot", "Transform3D:translation")
    assert len(got) == N
    np.testing.assert_allclose([g[0][:2] for g in got], [i["pose"][:2] for i in infos], atol=1e-6)
    goals = column(store, "/world/goal", "Points3D:positions")
    np.testing.assert_allclose([g[0][:2] for g in goals], [i["goal"] for i in infos], atol=1e-6)
    # The trajectory: each row one strip, its episode's poses so far after the reset pose
    # (the poses column of the same episode; batch=7 splits episodes across flushes).
    strips = column(store, "/world/trajectory", "LineStrips3D:strips")
    assert len(strips) == N and all(len(s) == 1 for s in strips)
    poses = np.array([i["pose"][:2] for i in infos])
    ep = np.array(episodes)
    for j, (s,) in enumerate(strips):
        s = np.array(s)
        mine = poses[: j + 1][ep[: j + 1] == ep[j]]
        assert len(s) == len(mine) + 1, j
        np.testing.assert_allclose(s[1:, :2], mine, atol=1e-6)
        np.testing.assert_allclose(s[:, 2], 0.02)
    starts = [j for j in range(N) if j == 0 or ep[j] != ep[j - 1]]
    assert len(starts) > 1  # a new episode starts a new strip
    for j in range(N):
        if j not in starts:  # within an episode each strip extends the previous one
            np.testing.assert_array_equal(np.array(strips[j][0])[:-1], np.array(strips[j - 1][0]))
    # The final beams: Arrows2D top-down (u, v) = (-y, -x) of range at the slot angle.
    env_angles = make_layout(DEFAULT_LAYOUT, 90).slot_angles  # the env's: the default setup's
    vec = column(store, "/stages/ranges", "Arrows2D:vectors")
    for v, info in zip(vec, infos):
        v = np.array(v)
        r = np.hypot(v[:, 0], v[:, 1])
        np.testing.assert_allclose(r, info["ranges"], atol=1e-5)
        np.testing.assert_allclose(np.arctan2(-v[:, 0], -v[:, 1]), env_angles, atol=1e-5)
    cls = column(store, "/stages/ranges", "Arrows2D:class_ids")
    np.testing.assert_array_equal(np.array(cls), np.stack([i["source"] for i in infos]))
    # The per-slot error bar chart: the planner's ranges minus the truth at the true pose.
    # The aligned layout's slots sit on the laser's rays from the robot's centre, so the truth
    # is the noise-free laser (info["laser_scan_exact"]), itself the closed 2-D geometry
    # (NavEnv.true_ranges: a ray cast at the slot angles, clamped into the band) to within
    # pybullet's ray test (< 1 mm).
    err = column(store, "/stages/error", "BarChart:values")
    assert len(err) == N and len(err[0][0]["buffer"]) == 24 and err[0][0]["shape"] == [24]
    ref_env = NavEnv("camera90", seed=0, aperture=None, mark_unseen=False)  # the same world and slots
    try:
        geometry = ref_env.true_ranges(np.array([i["pose"] for i in infos]))
    finally:
        ref_env.close()
    truth = np.stack([i["laser_scan_exact"] for i in infos]).astype(np.float64)
    np.testing.assert_allclose(truth, geometry, rtol=0, atol=1e-3)
    ranges = np.stack([i["ranges"] for i in infos]).astype(np.float64)
    want = ranges - truth
    assert np.abs(want).max() > 0.01  # the estimates are not exact: the check has teeth
    np.testing.assert_allclose(np.array([e[0]["buffer"] for e in err]), want, rtol=0, atol=1e-6)
    # The mean |error| series: [measured slots, estimated slots] (source 0 vs the rest), NaN
    # where a step has no slot of that kind.
    measured = np.stack([i["source"] for i in infos]) == 0
    assert measured.any() and (~measured).any()
    mae_ref = []
    for a, m in zip(np.abs(want), measured):
        mae_ref.append([a[m].mean() if m.any() else np.nan, a[~m].mean() if (~m).any() else np.nan])
    mae_ref = np.array(mae_ref)
    assert np.isfinite(mae_ref).all(axis=1).any()  # steps with both kinds tell the slots apart
    np.testing.assert_allclose(np.array(column(store, "/stages/mae", "Scalars:scalars")), mae_ref, atol=1e-5)
    assert static(store, "/stages/mae", "SeriesLines:names") == ["measured slots", "estimated slots"]
    # The laser: every one of its 24 beams top-down at the laser's angles, 15 degrees apart
    # from straight ahead: (u, v) = (-r sin a, -r cos a).
    a = np.deg2rad(np.arange(24) * 15.0)
    laser = column(store, "/stages/laser", "Points2D:positions")
    assert len(laser) == N
    for pts, info in zip(laser, infos):
        r = info["laser_scan"].astype(np.float64)
        np.testing.assert_allclose(np.array(pts), np.c_[-r * np.sin(a), -r * np.cos(a)], atol=1e-5)


def test_range_rings_and_static_styles(camera90):
    path, _, _, _ = camera90
    _, _, store = read(path)
    range_max = NavEnv("camera90").range_max
    rings = [np.array(r) for r in static(store, "/stages/rings", "LineStrips2D:strips")]
    radii = [r for r in (1.0, 2.0, 3.0) if r < range_max] + [range_max]
    assert len(rings) == len(radii)
    for ring, r in zip(rings, radii):
        np.testing.assert_allclose(np.hypot(ring[:, 0], ring[:, 1]), r, atol=1e-5)  # a circle
        np.testing.assert_allclose(ring[0], ring[-1], atol=1e-5)  # closed
        ang = np.unwrap(np.arctan2(ring[:, 0], ring[:, 1]))
        assert abs(ang[-1] - ang[0]) == pytest.approx(2 * np.pi, abs=1e-4)  # all the way round
    # Labelled in metres at a point of each ring (a strip's own label sits at its centre).
    assert static(store, "/stages/rings", "Points2D:labels") == [f"{r:g} m" for r in radii]
    assert static(store, "/stages/rings", "Points2D:show_labels") == [True]
    marks = np.array(static(store, "/stages/rings", "Points2D:positions"))
    np.testing.assert_allclose(np.hypot(marks[:, 0], marks[:, 1]), radii, atol=1e-5)
    # The robot, its heading and trail: the blueprint's colours; no per-arrow source labels.
    assert static(store, "/world/robot/body", "Cylinders3D:colors") == [rgba(ROBOT_COLOR)]
    assert static(store, "/world/robot/heading", "Arrows3D:colors") == [rgba(HEADING_COLOR)]
    robot = NavEnv("camera90").robot
    np.testing.assert_allclose(
        static(store, "/world/robot/heading", "Arrows3D:vectors"), [[robot.radius + 0.2, 0, 0]], atol=1e-6
    )
    assert static(store, "/world/robot/heading", "Arrows3D:radii") == [pytest.approx(0.05)]
    assert static(store, "/world/trajectory", "LineStrips3D:colors") == [rgba(TRAIL_COLOR)]
    assert static(store, "/world/trajectory", "LineStrips3D:radii") == [pytest.approx(0.025)]
    assert static(store, "/stages/ranges", "Arrows2D:show_labels") == [False]
    assert static(store, "/stages/estimates", "Points2D:show_labels") == [False]
    assert static(store, "/rl/action", "SeriesLines:colors") == [rgba(SERIES_COLORS[0])]
    assert static(store, "/rl/reward", "SeriesLines:colors") == [rgba(SERIES_COLORS[2])]
    assert static(store, "/rl/return", "SeriesPoints:colors") == [rgba(SERIES_COLORS[1])]


def test_trajectory_strip_decimation():
    """At most 250 points a strip: every k-th pose from the first, the last always kept."""
    from hsr.viz.loggers.world import TRAIL_POINTS, _strip

    pts = np.c_[np.arange(2000.0), np.zeros(2000)]
    for m in (1, 2, 249, 250, 251, 500, 1000, 1999, 2000):
        s = _strip(pts, m)
        assert 1 <= len(s) <= TRAIL_POINTS, m
        assert s[0, 0] == 0 and s[-1, 0] == m - 1, m
        step = np.diff(s[:-1, 0])
        assert len(set(step)) <= 1 and (not len(step) or step[0] >= 1), m  # evenly spaced
        if m <= TRAIL_POINTS:
            np.testing.assert_array_equal(s[:, 0], np.arange(m))  # nothing dropped


def test_sorted_slots_match_layout_sort(camera90):
    """stages/Y: known slots at layout.sort(X) (vectorized in the recorder), unknown in grey."""
    path, rec, _, _ = camera90
    _, _, store = read(path)
    layout = make_layout(DEFAULT_LAYOUT, 90)  # the recorded env's: the default setup's
    xs = column(store, "/stages/X", "Arrows2D:vectors")
    ys = column(store, "/stages/Y", "Arrows2D:vectors")
    colors = column(store, "/stages/Y", "Arrows2D:colors")
    for x, y, c in zip(xs, ys, colors):
        x = np.hypot(*np.array(x).T).astype(np.float32)
        ref = layout.sort(x)
        y = np.hypot(*np.array(y).T)
        known = ~np.isnan(ref)
        np.testing.assert_allclose(y[known], ref[known], atol=1e-5)
        np.testing.assert_allclose(y[~known], 3.5, atol=1e-5)  # unknown: drawn to range_max
        grey = np.array(c)[~known]
        assert len(set(grey.tolist())) == 1  # Fig. 2: the unknown slots share one colour
        assert len(set(np.array(c)[known].tolist())) == known.sum()  # known: one per beam


def test_unseen_beams_drawn_grey(tmp_path):
    """The default setup marks beams outside the view NaN: X draws them faded at range_max,
    like no return, and their slots in Y are unknown (grey), as the trace's Y says."""
    from hsr.viz.loggers.stages import NO_RETURN_ALPHA, UNKNOWN_COLOR

    path = tmp_path / "unseen.rrd"
    traces = []
    with Recorder(path) as rec:
        env = rec.wrap(NavEnv("camera90", seed=0, trace=True))
        env.reset(seed=0)
        for a in (2, 2, 1, 3, 2):
            traces.append(env.step(a)[-1]["trace"])
        env.close()
    _, _, store = read(path)
    xcol = column(store, "/stages/X", "Arrows2D:colors")[-len(traces) :]
    ycol = column(store, "/stages/Y", "Arrows2D:colors")[-len(traces) :]
    grey = (UNKNOWN_COLOR[0] << 24) | (UNKNOWN_COLOR[1] << 16) | (UNKNOWN_COLOR[2] << 8) | UNKNOWN_COLOR[3]
    for t, xc, yc in zip(traces, xcol, ycol):
        nan_x, nan_y = np.isnan(t.x), np.isnan(t.y)
        assert nan_x.any() and nan_y.sum() > 24 - 7  # the view's edge beams and the unseen slots
        np.testing.assert_array_equal(np.array(xc)[nan_x] & 0xFF, NO_RETURN_ALPHA)
        np.testing.assert_array_equal(np.array(yc)[nan_y], grey)


def test_every_k_and_stage_switches(tmp_path):
    path = tmp_path / "k.rrd"
    with Recorder(path, every=4, stages=("world", "rl")) as rec:
        drive(rec.wrap(NavEnv("camera90", seed=1)), N)
    ents, _, store = read(path)
    for p in WORLD_STEP + RL_ENV_STEP:
        assert ents[p]["rows"] == N // 4, p
    assert not [p for p in ents if p.startswith(("/stages", "/world/robot/sensors", "/sync", "/eval"))]
    steps = []
    for chunk in store.stream():
        if chunk.entity_path == "/world/robot" and not chunk.is_static:
            rb = chunk.to_record_batch()
            steps += rb.column(rb.schema.names.index("step")).to_pylist()
    assert sorted(steps) == list(range(4, N + 1, 4))


@pytest.mark.parametrize("sensor", ["camera90", "camera360"])
def test_every_k_traces_only_the_steps_it_records(tmp_path, sensor):
    """every=k: the env's trace is on for steps k, 2k, ... only (the steps between cost no
    trace), and every value recorded at those steps equals the full recording's there."""
    k, full, sparse, infos = 4, tmp_path / "full.rrd", tmp_path / "k.rrd", []
    with Recorder(full) as rec:
        drive(rec.wrap(NavEnv(sensor, seed=1)), N)
    with Recorder(sparse, every=k) as rec:
        drive(rec.wrap(NavEnv(sensor, seed=1)), N, infos=infos)
    assert [i + 1 for i, info in enumerate(infos) if "trace" in info] == list(range(k, N + 1, k))
    want, got = read(full)[2], read(sparse)[2]
    compared = 0
    for entity in SENSORS_STEP + STAGES_STEP:
        for chunk in got.stream():
            if chunk.entity_path != entity or chunk.is_static:
                continue
            for name in chunk.to_record_batch().schema.names:
                if ":" not in name:
                    continue  # the index columns
                a, b = column(want, entity, name), column(got, entity, name)
                assert b == a[k - 1 :: k] and b, (entity, name)
                compared += 1
            break
    assert compared >= 10


@pytest.mark.parametrize("sensor", ["camera90", "camera360"])
def test_recording_leaves_the_run_unchanged(tmp_path, sensor):
    a, b = [], []
    env = NavEnv(sensor, seed=3, odom_noise=0.01)
    drive(env, 20, seed=3, infos=a)
    env.close()
    with Recorder(tmp_path / "x.rrd") as rec:
        env = rec.wrap(NavEnv(sensor, seed=3, odom_noise=0.01))
        drive(env, 20, seed=3, infos=b)
        u = env.unwrapped
        assert u.trace  # the wrapper records from the env's step trace
        env.close()
    assert len(a) == len(b) == 20
    for ia, ib in zip(a, b):
        assert "trace" not in ia and "trace" in ib
        for k in ia:
            np.testing.assert_array_equal(ia[k], ib[k], err_msg=k)
    # Nothing is patched: the objects keep their classes' methods; the trace is off again.
    assert not u.trace
    for obj in (u, u.pipeline, u.camera, u.rig, u.pipeline.sync):
        if obj is not None:
            assert not [k for k in vars(obj) if callable(getattr(type(obj), k, None))], obj


def test_camera360_sync_rows_follow_the_pairs(tmp_path):
    """A 4 Hz back camera: some steps get no new pair. Pipeline stages and sync/offset have a
    row per synchronized step, depth images one per frame, per-step entities N."""
    rig = Rig360Config(back_timing=FrameTiming(4.0, 0.05, 0.002))
    path = tmp_path / "rig.rrd"
    infos = []
    frames = {k: 0 for k in range(4)}
    with Recorder(path) as rec:
        env = rec.wrap(NavEnv("camera360", seed=0, rig=rig))
        u = env.unwrapped
        poll = u.rig.poll  # count the frames per camera (the test's own wrapper)

        def counting_poll(*a):
            out = poll(*a)
            for cam, *_ in out:
                for j in range(2):
                    frames[2 * cam + j] += 1
            return out

        u.rig.poll = counting_poll
        env.reset(seed=0)
        reset_frames = dict(frames)
        rng = np.random.default_rng(0)
        for _ in range(N):
            *_, term, trunc, info = env.step(int(rng.integers(5)))
            infos.append(info)
            assert not (term or trunc)
        u.rig.poll = poll
    ents, _, store = read(path)
    synced = sum(i["synced"] for i in infos)
    assert 0 < synced < N
    for p in ("/stages/X", "/stages/Y", "/sync/offset") + tuple(f"/world/robot/sensors/cam{k}/cloud" for k in range(4)):
        assert ents[p]["rows"] == synced, p
    for p in ("/sync/synced", "/sync/dropped", "/stages/ranges", "/stages/estimates", "/stages/error"):
        assert ents[p]["rows"] == N, p
    for k in range(4):
        assert ents[f"/world/robot/sensors/cam{k}/image/depth"]["rows"] == frames[k] - reset_frames[k]
    flags = column(store, "/sync/synced", "Scalars:scalars")
    assert [f[0] for f in flags] == [float(i["synced"]) for i in infos]
    off = np.array([o[0] for o in column(store, "/sync/offset", "Scalars:scalars")])
    assert np.all(np.abs(off) < 0.1)  # within the synchronizer's max_interval
    drops = column(store, "/sync/dropped", "Scalars:scalars")
    assert len(drops[0]) == 4


def test_map_estimator_records_its_occupied_cells(tmp_path):
    """estimator="map": stages/map holds, at every step, the grid's cells a cast ray stops at
    (Estimator.known_cells with log-odds >= map_occupied, read from the env's estimator after
    the step), top-down (u, v) = (-y, -x), coloured from dim to the "mapped" colour with the
    occupancy probability, squares of a cell's width; stages/estimates rings the mapped slots,
    and the estimated-slots MAE counts them (every slot not measured)."""
    from hsr.names import SOURCES
    from hsr.viz.loggers.stages import MAP_DIM_COLOR

    path = tmp_path / "map.rrd"
    cells, infos = [], []
    cfg = hsr.EstimatorConfig()
    p_occ = 1.0 / (1.0 + math.exp(-cfg.map_occupied))
    with Recorder(path, batch=4) as rec:
        env = rec.wrap(NavEnv("camera90", seed=0, estimator="map", max_steps=12))
        env.reset(seed=0)
        rng = np.random.default_rng(0)
        for _ in range(N):
            *_, term, trunc, info = env.step(int(rng.integers(5)))
            known = env.unwrapped.pipeline.estimator.known_cells
            cells.append(known[known[:, 2] >= p_occ])
            infos.append(info)
            if term or trunc:
                env.reset()
        env.close()
    ents, _, store = read(path)
    assert ents["/stages/map"]["rows"] == N and ents["/stages/map"]["timelines"] == {frozenset(TIMES)}
    pos = column(store, "/stages/map", "Points2D:positions")
    col = column(store, "/stages/map", "Points2D:colors")
    assert sum(len(c) for c in cells) > 0
    mapped = SOURCES[5]
    assert mapped.name == "mapped"
    for got, rgba_, want in zip(pos, col, cells):
        got = np.array(got).reshape(-1, 2)
        np.testing.assert_allclose(got, np.c_[-want[:, 1], -want[:, 0]], atol=1e-6)
        t = np.clip((want[:, 2] - 0.5) / 0.5, 0, 1)[:, None]
        rgb = np.round(np.array(MAP_DIM_COLOR) * (1 - t) + np.array(mapped.color) * t).astype(int)
        np.testing.assert_array_equal(rgba_, [rgba(c) for c in rgb])
    assert static(store, "/stages/map", "Points2D:radii") == [pytest.approx(cfg.map_cell_size / 2)]
    source = np.stack([i["source"] for i in infos])
    assert (source == 5).any()
    est = column(store, "/stages/estimates", "Points2D:class_ids")
    for e, s_ in zip(est, source):
        assert sorted(e) == sorted(int(v) for v in s_ if v in (1, 2, 5))
    err = np.abs(
        np.stack([i["ranges"] for i in infos]).astype(np.float64) - np.stack([i["laser_scan_exact"] for i in infos])
    )
    unmeasured = source != 0
    want = [a[m].mean() if m.any() else np.nan for a, m in zip(err, unmeasured)]
    got = np.array(column(store, "/stages/mae", "Scalars:scalars"))[:, 1]
    np.testing.assert_allclose(got, want, atol=1e-5)


def test_map_cells_are_cleared_when_another_estimator_follows(tmp_path):
    """A map env, then a reproject env on the same timelines: stages/map is cleared at the
    second one's first step, and gets no rows from it."""
    path = tmp_path / "two.rrd"
    with Recorder(path) as rec:
        for est in ("map", "reproject"):
            env = rec.wrap(NavEnv("camera90", seed=0, estimator=est))
            drive(env, 3)
            env.close()
        assert rec.seen["map"]
    _, _, store = read(path)
    rows, cleared = [], []
    for chunk in store.stream():
        if chunk.entity_path != "/stages/map" or chunk.is_static:
            continue
        rb = chunk.to_record_batch()
        steps = rb.column(rb.schema.names.index("step")).to_pylist()
        if any("Clear" in n for n in rb.schema.names):
            cleared += steps
        else:
            rows += steps
    assert sorted(rows) == [1, 2, 3] and cleared == [4]


def test_laser_has_no_pipeline_stages_and_truth_is_the_laser(tmp_path):
    path = tmp_path / "laser.rrd"
    infos = []
    with Recorder(path) as rec:
        drive(rec.wrap(NavEnv("laser", seed=0)), N, infos=infos)
    ents, _, store = read(path)
    for p in ("/stages/ranges", "/stages/error", "/stages/mae", "/world/robot/sensors/laser"):
        assert ents[p]["rows"] == N
    for p in ("/stages/X", "/stages/Y", "/stages/estimates", "/stages/laser"):
        assert p not in ents
    assert not [p for p in ents if "/cam" in p]
    err = column(store, "/stages/error", "BarChart:values")
    for e, i in zip(err, infos):  # measured minus noise-free laser
        np.testing.assert_allclose(e[0]["buffer"], i["laser_scan"] - i["laser_scan_exact"], atol=1e-6)


def test_truth_is_exact_at_the_slot_angles():
    """The paper layouts' truth: World.ray_distances broadcast over a batch equals one call a
    pose (the recorder relies on it)."""
    w = hsr.sim.World.stage()
    rng = np.random.default_rng(1)
    poses = np.c_[rng.uniform(-2.3, 2.3, (40, 2)), rng.uniform(-math.pi, math.pi, 40)]
    angles = poses[:, 2:3] + hsr.PaperLayout(120).slot_angles
    batch = w.ray_distances(poses[:, 0, None, None], poses[:, 1, None, None], angles, 3.5)
    one = np.stack([w.ray_distances(float(x), float(y), a, 3.5) for (x, y, _), a in zip(poses, angles)])
    np.testing.assert_array_equal(batch, one)


def test_true_ranges_closed_form_in_the_empty_arena():
    """NavEnv.true_ranges against the closed form: from (x, y) inside the bare square arena
    [-2.5, 2.5]^2 the wall along world angle a is at min over the axes of the distance to the
    wall the ray points at; clamped into [range_min, range_max]."""
    env = NavEnv("camera120", world=hsr.sim.World.empty(), seed=0)
    try:
        rng = np.random.default_rng(3)
        poses = np.c_[rng.uniform(-2.0, 2.0, (25, 2)), rng.uniform(-math.pi, math.pi, 25)]
        got = env.true_ranges(poses)
        a = poses[:, 2:3] + np.asarray(env.slot_angles)[None, :]
        c, s_ = np.cos(a), np.sin(a)
        with np.errstate(divide="ignore"):
            tx = np.where(c > 0, (2.5 - poses[:, :1]) / c, np.where(c < 0, (-2.5 - poses[:, :1]) / c, np.inf))
            ty = np.where(s_ > 0, (2.5 - poses[:, 1:2]) / s_, np.where(s_ < 0, (-2.5 - poses[:, 1:2]) / s_, np.inf))
        want = np.clip(np.minimum(tx, ty), env.range_min, env.range_max)
        np.testing.assert_allclose(got, want, atol=1e-9)
        np.testing.assert_allclose(env.true_ranges(poses[3]), want[3], atol=1e-9)
        with pytest.raises(ValueError, match="poses"):
            env.true_ranges(np.zeros((4, 2)))
    finally:
        env.close()


def test_bar_chart_columns_roundtrip(tmp_path):
    """The hand-built tensor column has the SDK's own type and reads back bar for bar."""
    v = np.random.default_rng(0).normal(size=(9, 5)).astype(np.float32)
    single = rr.components.TensorDataBatch(v[0]).as_arrow_array()
    assert tensor_array(v).type == single.type
    assert tensor_array(v[:1]).to_pylist()[0]["buffer"] == single.to_pylist()[0]["buffer"]
    from hsr.viz._arrow import bar_chart_column

    path = tmp_path / "bars.rrd"
    st = rr.RecordingStream("hsr_test")
    st.save(path)
    st.send_columns(
        "q", indexes=[rr.TimeColumn("step", sequence=np.arange(9))], columns=[bar_chart_column(v)], strict=True
    )
    st.flush()
    st.disconnect()
    _, _, store = read(path)
    got = column(store, "/q", "BarChart:values")
    np.testing.assert_array_equal(np.array([g[0]["buffer"] for g in got], np.float32), v)


def test_train_and_eval_log_the_agent(tmp_path):
    from hsr.rl import DDQNConfig, evaluate, train

    cfg = DDQNConfig(
        hidden=(16, 16), learning_starts=8, batch_size=8, buffer_size=200, train_every=2, eps_decay_steps=20, seed=0
    )
    losses = []
    path = tmp_path / "train.rrd"
    with Recorder(path) as rec:

        def on_step(d):
            losses.append(d["loss"])
            rec.on_train_step(d)

        train(
            lambda: rec.wrap(NavEnv("laser", max_steps=15)),
            N,
            tmp_path / "run",
            config=cfg,
            progress=False,
            on_step=on_step,
        )
    ents, _, store = read(path)
    assert ents["/rl/q"]["rows"] == ents["/rl/epsilon"]["rows"] == ents["/rl/action"]["rows"] == N
    assert ents["/rl/loss"]["rows"] == sum(x is not None for x in losses) > 0
    assert ents["/rl/return"]["rows"] >= 1
    q = column(store, "/rl/q", "BarChart:values")
    assert q[0][0]["shape"] == [5]
    # rl/q_rel: q - max q of the same row (the greedy action at 0), named by action.
    q_raw = np.array([v[0]["buffer"] for v in q])
    q_rel = np.array(column(store, "/rl/q_rel", "Scalars:scalars"))
    np.testing.assert_allclose(q_rel, q_raw - q_raw.max(axis=1, keepdims=True), atol=1e-5)
    assert (q_rel.max(axis=1) == 0).all()
    assert static(store, "/rl/q_rel", "SeriesLines:names") == list(ACTION_NAMES)
    assert static(store, "/rl/q_rel", "SeriesLines:colors") == [rgba(c) for c in SERIES_COLORS[:5]]
    assert rec.seen["training"] and len(RrdReader(path).blueprints()) >= 1
    eps = [e[0] for e in column(store, "/rl/epsilon", "Scalars:scalars")]
    assert eps[0] == pytest.approx(cfg.epsilon(0)) and eps[-1] < eps[0]

    path = tmp_path / "eval.rrd"
    steps = 25
    with Recorder(path) as rec:
        report = evaluate(
            tmp_path / "run" / "policy.pt",
            lambda: rec.wrap(NavEnv("camera90")),
            minutes=steps * 0.2 / 60,
            repeats=2,
            on_step=rec.on_eval_step,
        )
        rec.log_eval_report(report)
    ents, _, store = read(path)
    for p in ("/eval/goals", "/eval/collisions", "/eval/success", "/eval/repeat", "/rl/q", "/rl/action"):
        assert ents[p]["rows"] == 2 * steps, p
    assert "/rl/epsilon" not in ents and ents["/eval/report"]["rows"] == 1
    rep = [r[0] for r in column(store, "/eval/repeat", "Scalars:scalars")]
    assert rep == [0.0] * steps + [1.0] * steps
    goals = [g[0] for g in column(store, "/eval/goals", "Scalars:scalars")]
    assert goals[steps - 1] == report["repeats"][0]["goals"] and goals[-1] == report["repeats"][1]["goals"]
    text = column(store, "/eval/report", "TextDocument:text")[0][0]
    assert text.startswith("### Evaluation: ")  # not an H1
    assert f"{report['minutes']:.6g} simulated minutes" in text and "3333333" not in text
    assert static(store, "/eval/goals", "SeriesLines:colors") == [rgba(SERIES_COLORS[2])]
    assert static(store, "/eval/collisions", "SeriesLines:colors") == [rgba(SERIES_COLORS[3])]
    assert static(store, "/eval/success", "SeriesLines:colors") == [rgba(SERIES_COLORS[0])]


def test_bad_arguments(tmp_path):
    with pytest.raises(ValueError, match="every"):
        Recorder(tmp_path / "a.rrd", every=0)
    with pytest.raises(TypeError, match="every"):
        Recorder(tmp_path / "a.rrd", every=1.5)
    with pytest.raises(ValueError, match="stages"):
        Recorder(tmp_path / "a.rrd", stages=("world", "nope"))
    with pytest.raises(ValueError, match="path"):
        Recorder()
    with pytest.raises(TypeError, match="stream"):
        Recorder(stream="x")
    rec = Recorder(tmp_path / "b.rrd")
    rec.close()
    rec.close()  # idempotent
    with pytest.raises(RuntimeError, match="closed"):
        rec.wrap(NavEnv("laser"))
    assert set(STAGES) == {"world", "sensors", "stages", "sync", "rl", "eval"}


@pytest.mark.parametrize("stages", [(), [], iter(())], ids=["tuple", "list", "iterator"])
def test_a_recorder_of_no_stage_cannot_wrap_an_environment(tmp_path, stages):
    """A recorder of no stage records only its caller's own entities (hsr scan's); wrapping an
    environment with it would record nothing and crashed at its first step (TypeError in the
    flush): refused by wrap, naming every known stage, before any step."""
    rec = Recorder(tmp_path / "a.rrd", stages=stages, blueprint=False)
    try:
        assert rec.stages == frozenset()
        with pytest.raises(ValueError, match="^wrap: this recorder records no stage") as e:
            rec.wrap(NavEnv("laser"))
        assert "world, sensors, stages, sync, rl, eval" in str(e.value)
    finally:
        rec.close()


def test_an_unknown_stage_is_refused_before_the_file_is_written(tmp_path):
    """An empty string is one stage named "" (unknown): refused in the constructor, naming
    stages and every known one, before the .rrd exists."""
    path = tmp_path / "a.rrd"
    with pytest.raises(ValueError, match="^stages: unknown") as e:
        Recorder(path, stages="")
    assert "world, sensors, stages, sync, rl, eval" in str(e.value)
    assert not path.exists() and not list(tmp_path.iterdir())


def test_stages_of_a_bad_type_are_refused(tmp_path):
    with pytest.raises(TypeError, match="^stages: must be a stage name or an iterable"):
        Recorder(tmp_path / "a.rrd", stages=None)
    assert not list(tmp_path.iterdir())


@pytest.mark.parametrize("text", ["", ",", " , ", ",,,"])
def test_parse_stages_refuses_a_list_of_none(text):
    with pytest.raises(ValueError, match="^--rrd-stages: names no stage") as e:
        parse_stages(text)
    assert "world, sensors, stages, sync, rl, eval" in str(e.value)


def test_parse_stages():
    assert parse_stages(None) == STAGES  # the flag not given: every stage
    assert parse_stages("rl") == ("rl",)
    assert parse_stages(" world , rl,") == ("world", "rl")  # blanks and a trailing comma skipped
    with pytest.raises(ValueError, match=r"^--rrd-stages: unknown \['nope'\] \(known: world, sensors"):
        parse_stages("world,nope")
    with pytest.raises(ValueError, match="^--stages: names no stage"):
        parse_stages(",", "--stages")


def test_cli_demo_and_eval_write_recordings(tmp_path, capsys, monkeypatch):
    from hsr import cli

    out = tmp_path / "demo.rrd"
    assert cli.main(["demo", "--out", str(out), "--steps", "15"]) == 0
    text = capsys.readouterr().out
    assert f"rerun {out}" in text and "laser" in text and "camera90" in text
    ents, _, _ = read(out)
    assert ents["/world/robot"]["rows"] == 30 and ents["/stages/X"]["rows"] == 15
    assert ents["/eval/report"]["rows"] == 2
    # A sensor without a shipped policy is driven by the laser policy, and says so.
    import hsr.rl

    monkeypatch.setattr(
        hsr.rl, "shipped_policies", lambda: {k: v for k, v in hsr.rl.policy.shipped_policies().items() if k == "laser"}
    )
    assert cli.main(["demo", "--out", str(out), "--overwrite", "--steps", "5", "--sensor", "camera120"]) == 0
    assert "no shipped 'camera120' policy" in capsys.readouterr().out
    monkeypatch.setattr(hsr.rl, "shipped_policies", lambda: {})
    assert cli.main(["demo", "--out", str(out), "--overwrite", "--steps", "5", "--sensor", "laser"]) == 0
    assert "random actions" in capsys.readouterr().out
    assert cli.main(["demo", "--out", str(out), "--overwrite", "--steps", "5", "--rrd-stages", "world,bogus"]) == 2

    rrd = tmp_path / "eval.rrd"
    assert (
        cli.main(
            [
                "eval",
                "--policy",
                "laser",
                "--sensor",
                "laser",
                "--minutes",
                str(10 * 0.2 / 60),
                "--repeats",
                "1",
                "--rrd",
                str(rrd),
                "--rrd-every",
                "2",
            ]
        )
        == 0
    )
    ents, _, _ = read(rrd)
    assert ents["/world/robot"]["rows"] == 5 and ents["/eval/report"]["rows"] == 1


def test_cli_eval_with_the_map_estimator_records_the_map(tmp_path):
    """hsr eval --sensor camera90 --estimator map: runs (exit 0) and its recording holds the
    map's cells at every recorded step, which a reproject run's does not have."""
    from hsr import cli

    for est in ("map", "reproject"):
        rrd = tmp_path / f"{est}.rrd"
        args = ["eval", "--policy", "laser", "--sensor", "camera90", "--estimator", est, "--repeats", "1"]
        assert cli.main(args + ["--minutes", str(10 * 0.2 / 60), "--rrd", str(rrd)]) == 0
        ents, _, _ = read(rrd)
        assert ents["/stages/ranges"]["rows"] == 10
        assert (ents["/stages/map"]["rows"] == 10) if est == "map" else ("/stages/map" not in ents)


def test_the_recorder_stays_small():
    """Issue 13: the recorder is a wrapper plus one small logger per family; no class over
    ~200 lines, no function over ~60, nothing replaces another object's attributes."""
    import ast
    from pathlib import Path

    import hsr.viz

    root = Path(hsr.viz.__file__).parent
    files = [f for f in root.rglob("*.py") if f.name != "blueprint.py"]  # the viewer's own
    assert {f.stem for f in (root / "loggers").glob("*.py")} >= {
        "world",
        "sensors",
        "stages",
        "sync",
        "rl",
        "evaluation",
    }
    for f in files:
        tree = ast.parse(f.read_text())
        for node in ast.walk(tree):
            n = getattr(node, "end_lineno", 0) - getattr(node, "lineno", 0) + 1
            if isinstance(node, ast.ClassDef):
                assert n <= 220, (f.name, node.name, n)
            elif isinstance(node, ast.FunctionDef):
                assert n <= 60, (f.name, node.name, n)
            elif isinstance(node, ast.Call) and getattr(node.func, "id", None) == "setattr":
                raise AssertionError(f"{f.name}:{node.lineno}: setattr (monkeypatching)")
