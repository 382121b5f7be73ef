"""Method "map" through hsr.Estimator, against closed-form geometry.

References: the exact ray casting of tests/room.py (the analytic distance from a pose to the
walls along any direction), and circular linear interpolation written in numpy for the
memoryless baseline. A hit in the map can be off by where its cell's surface point lies along
the ray: at most a cell's diagonal (``cell_size * sqrt(2)``), the tolerance used below.
"""

import math
import os
import sys
import threading

import hsr
import numpy as np
import pytest
from hsr import _core

sys.path.insert(0, os.path.dirname(__file__))
import room as rm  # noqa: E402

F32 = np.float32
RMAX = 3.5
CELL_TOL = hsr.EstimatorConfig().map_cell_size * math.sqrt(2)
MAPPED, INTERPOLATED, MEASURED, PRIOR = (int(hsr.Source[n]) for n in ("MAPPED", "INTERPOLATED", "MEASURED", "PRIOR"))


def camera(room, layout, pose):
    """The layout's sorted slots as the camera sees the room (exact ranges, +inf beyond range_max)."""
    r = room.ranges(pose, layout.scan_spec.angles())
    return layout.sort(np.where(r > RMAX, np.inf, r).astype(F32))


def dense(room, layout, pose):
    """A dense scan of the same camera: one beam per degree over its field of view."""
    a = np.radians(np.arange(-layout.fov_deg / 2, layout.fov_deg / 2 + 1e-9, 1.0))
    r = room.ranges(pose, a)
    return a, np.where(r > RMAX, np.inf, r).astype(F32)


def truth(room, layout, pose):
    return np.minimum(room.ranges(pose, layout.slot_angles), RMAX)


def interp_ref(layout, y):
    """Memoryless circular interpolation of the measured slots over ccw angle (numpy)."""
    phi = np.asarray(layout.slot_angles)
    v = np.full(layout.n_total, np.nan)
    k = np.asarray(layout.known_slots)
    v[k] = np.minimum(y[k], RMAX)
    filled = np.flatnonzero(~np.isnan(v))
    out = v.copy()
    for i in np.flatnonzero(np.isnan(v)):
        nxt = filled[filled > i][0] if np.any(filled > i) else filled[0]
        prv = filled[filled < i][-1] if np.any(filled < i) else filled[-1]
        t = rm.ccw(phi[prv], phi[i]) / rm.ccw(phi[prv], phi[nxt])
        out[i] = v[prv] + (v[nxt] - v[prv]) * t
    return out


@pytest.mark.parametrize("kind", ["paper", "aligned"])
@pytest.mark.parametrize("use_dense", [True, False])
def test_turning_in_place_recovers_the_room_behind(kind, use_dense):
    """The robot turns once round in place in a rectangular room: afterwards every slot reads
    the analytic distance to the walls, also the slots behind that the camera saw on the way."""
    room = rm.Room.convex()
    L = (hsr.PaperLayout if kind == "paper" else hsr.AlignedLayout)(90)
    est = hsr.Estimator(L, "map")
    n = 12 if use_dense else 120  # the slots alone need finer steps to draw the walls whole
    pose = (1.4, 1.1, 0.0)
    for k in range(n + 1):
        if use_dense:
            est.observe(*dense(room, L, pose))
        out, src = est.step(camera(room, L, pose), 0.0, 0.0, 0.0 if k == 0 else 2 * math.pi / n)
        pose = (pose[0], pose[1], pose[2] + 2 * math.pi / n)
    pose = (pose[0], pose[1], pose[2] - 2 * math.pi / n)  # the pose of the last step
    unknown = np.asarray(L.unknown_slots)
    assert np.all(src[unknown] == MAPPED)
    want = truth(room, L, pose)
    np.testing.assert_allclose(out[unknown], want[unknown], atol=CELL_TOL)
    conf = est.confidence
    assert conf.dtype == np.float32 and conf.shape == (24,)
    assert np.all(conf[unknown] > 0.5) and np.all(conf[L.known_slots] == 1.0)
    # and it beats memoryless interpolation by far on the unseen slots
    base = interp_ref(L, camera(room, L, pose))
    assert np.abs(out[unknown] - want[unknown]).mean() * 5 < np.abs(base[unknown] - want[unknown]).mean()


def test_a_wandering_robot_beats_interpolation_three_times():
    """In the benchmark's room (a notch, two boxes) along a random collision-free drive: the
    MAE on the unseen slots is under a third of memoryless interpolation's, for every FOV."""
    room = rm.Room.default()
    traj = rm.drive(room, (0.75, 0.62, 0.37), 300, np.random.default_rng(3))
    poses = [p for _, p, _ in traj]
    motions = [(0.0, 0.0, 0.0)] + [rm.relative_motion(a, b) for a, b in zip(poses[:-1], poses[1:])]
    for fov in (90, 180):
        L = hsr.AlignedLayout(fov)
        est = hsr.Estimator(L, "map")
        u = np.asarray(L.unknown_slots)
        e_map, e_int = [], []
        for pose, m in zip(poses, motions):
            y = camera(room, L, pose)
            out, _ = est.step(y, *m)
            want = truth(room, L, pose)
            e_map.append(np.abs(out[u] - want[u]))
            e_int.append(np.abs(interp_ref(L, y)[u] - want[u]))
        assert np.mean(e_map) * 3 < np.mean(e_int), fov


def test_a_known_slot_without_a_reading_is_ray_cast():
    """A NaN in a slot the camera covers is unknown: the map fills it (here: the wall seen the
    step before, straight ahead at 1.02 m), measured slots keep their values."""
    L = hsr.AlignedLayout(90)
    est = hsr.Estimator(L, "map")
    y = np.full(24, np.nan, F32)
    y[L.known_slots] = 1.02 / np.cos(np.asarray(L.slot_angles)[L.known_slots])  # the wall x = 1.02
    est.step(y, 0, 0, 0)
    y[0] = np.nan
    out, src = est.step(y, 0, 0, 0)
    assert src[0] == MAPPED and out[0] == pytest.approx(1.02, abs=1e-5)
    assert np.all(src[L.known_slots[1:]] == MEASURED)


def test_free_space_is_kept_in_the_window_and_forgotten_by_age():
    """No return within range_max ahead: the map reads range_max there after the robot turned
    away and back, while the evidence is no older than map_max_age; then nothing is known."""
    L = hsr.AlignedLayout(90)
    blind = np.full(24, np.nan, F32)
    for max_age in (2, 6):
        est = hsr.Estimator(L, "map", map_max_age=max_age)
        a, _ = dense(rm.Room.convex(), L, (1.4, 1.1, 0.0))
        est.observe(a, np.full(len(a), np.inf, F32))
        est.step(blind, 0, 0, 0)
        for k, dth in enumerate((math.pi / 4,) * 2 + (-math.pi / 4,) * 2 + (0.0,) * 4, start=1):
            out, src = est.step(blind, 0.0, 0.0, dth)
            if k < 4:
                continue
            if k <= max_age:
                assert np.all(src[L.known_slots] == MAPPED) and np.all(out[L.known_slots] == F32(RMAX))
            else:
                assert np.all(src == PRIOR)
                assert est.known_cells.shape == (0, 3)


@pytest.mark.parametrize(
    ("motion", "jump"),
    [
        ((0.45, 0, 0), False),
        ((0.55, 0, 0), True),
        ((0, 0.3, 0), False),
        ((0.4, 0.4, 0), True),
        ((0, 0, 0.95), False),
        ((0, 0, -1.05), True),
    ],
)
def test_odometry_jump_clears_the_map(motion, jump):
    """A step moving more than map_jump_distance (0.5 m) or turning more than map_jump_angle
    (1 rad) clears the map first; a smaller one keeps it and moves the wall by the motion."""
    cfg = hsr.EstimatorConfig()
    assert (cfg.map_jump_distance, cfg.map_jump_angle) == (0.5, 1.0)
    L = hsr.AlignedLayout(90)
    est = hsr.Estimator(L, "map")
    room = rm.Room(rm.polygon([(1.02, -3.0), (1.02, 3.0), (1.03, 3.0), (1.03, -3.0)]))  # a wall x = 1.02
    start = (0.0, 0.0, 0.0)
    est.observe(*dense(room, L, start))
    est.step(camera(room, L, start), 0, 0, 0)
    out, src = est.step(np.full(24, np.nan, F32), *motion)
    if jump:
        assert np.all(src == PRIOR)
        assert est._impl.pose == (0.0, 0.0, 0.0)
    else:
        # the slot nearest the start's heading looks at the part of the wall the camera saw
        pose = (motion[0], motion[1], motion[2])
        s = int(np.argmin(np.abs(rm.wrap(np.asarray(L.slot_angles) + motion[2]))))
        assert src[s] == MAPPED
        assert out[s] == pytest.approx(room.ranges(pose, [L.slot_angles[s]])[0], abs=CELL_TOL)


def test_confidence_and_known_cells():
    """One beam along 0 rad ending at 1.02 m: the hit cell's occupancy probability is
    sigmoid(map_hit), the cells before it are free, all on the beam; other methods have none."""
    L = hsr.AlignedLayout(90)
    est = hsr.Estimator(L, "map")
    assert np.all(est.confidence == 0) and est.known_cells.shape == (0, 3)
    est.observe(np.array([0.0]), np.array([1.02], F32))
    out, src = est.step(np.full(24, np.nan, F32), 0, 0, 0)
    hit = 1 / (1 + math.exp(-hsr.EstimatorConfig().map_hit))
    assert src[0] == MAPPED and est.confidence[0] == pytest.approx(hit, abs=1e-6)
    assert np.all(src[1:] == INTERPOLATED) and np.all(est.confidence[1:] == 0)
    cells = est.known_cells
    assert cells.shape[1] == 3 and np.all(np.abs(cells[:, 1] - 0.025) < 1e-9)
    occupied = cells[cells[:, 2] > 0.5]
    np.testing.assert_allclose(occupied, [[1.025, 0.025, hit]], atol=1e-6)
    assert np.all(cells[cells[:, 2] < 0.5, 0] < 1.0)
    for m in ("paper", "reproject", "none", "interpolate"):
        other = hsr.Estimator(L, m)
        assert other.confidence is None and other.known_cells.shape == (0, 3)


def test_observe_adds_up_and_replaces_the_slots():
    """Beams observed before a step update the map instead of that step's measured slots; two
    calls add up; reset() drops beams not yet used."""
    L = hsr.AlignedLayout(90)
    est = hsr.Estimator(L, "map")
    est.observe(np.array([0.0]), np.array([1.02], F32))
    est.observe(np.array([-0.5]), np.array([1.5], F32))
    y = np.full(24, np.nan, F32)
    y[0] = 0.5
    est.step(y, 0, 0, 0)
    cells = est.known_cells
    occupied = cells[cells[:, 2] > 0.5, :2]
    ends = np.array([[1.02, 0.0], [1.5 * math.cos(0.5), -1.5 * math.sin(0.5)]])
    assert len(occupied) == 2
    assert np.all(np.abs(occupied[:, None, :] - ends[None]).max(-1).min(0) <= 0.05)
    est.reset()
    est.observe(np.array([0.0]), np.array([1.02], F32))
    est.reset()
    est.step(y, 0, 0, 0)  # the slot's 0.5 m, not the dropped beam
    out, src = est.step(np.full(24, np.nan, F32), 0, 0, 0)
    assert src[0] == MAPPED and out[0] == pytest.approx(0.5, abs=1e-6)


def test_observe_bad_input_names_the_argument():
    L = hsr.AlignedLayout(90)
    est = hsr.Estimator(L, "map")
    ok = np.zeros(3, F32)
    with pytest.raises(TypeError, match="^angles must be a numpy.ndarray"):
        est.observe([0.0, 0.1, 0.2], ok)
    with pytest.raises(TypeError, match="^angles must be a real array"):
        est.observe(np.array(["a", "b", "c"]), ok)
    with pytest.raises(ValueError, match="^angles must be 1-D"):
        est.observe(np.zeros((3, 1)), ok)
    with pytest.raises(ValueError, match="^angles must be finite"):
        est.observe(np.array([0.0, np.inf, 0.1]), ok)
    with pytest.raises(ValueError, match=r"^ranges must have shape \(3,\)"):
        est.observe(np.zeros(3), np.zeros(2, F32))
    with pytest.raises(TypeError, match="^ranges must be a float array"):
        est.observe(np.zeros(3), np.zeros(3, np.int32))
    with pytest.raises(ValueError, match="^observe\\(\\) needs method='map'"):
        hsr.Estimator(L, "reproject").observe(np.zeros(3), ok)
    # a refused call keeps nothing: the next step has no observed beams
    est.step(np.full(24, np.nan, F32), 0, 0, 0)
    assert est.known_cells.shape == (0, 3)


def test_config_defaults_are_the_cores():
    cfg, core = hsr.EstimatorConfig(), _core.MapConfig()
    for name in (
        "cell_size",
        "window",
        "max_age",
        "hit",
        "miss",
        "clamp",
        "occupied",
        "free",
        "max_unknown",
        "jump_distance",
        "jump_angle",
    ):
        assert getattr(cfg, "map_" + name) == getattr(core, name), name
    assert cfg.robot_radius == core.robot_radius and cfg.free_space_margin == core.free_space_margin
    got = hsr.Estimator(hsr.PaperLayout(90), "map", map_cell_size=0.1, map_window=3.0, robot_radius=0.2)._impl.config
    assert (got.cell_size, got.window, got.robot_radius) == (0.1, 3.0, 0.2)


@pytest.mark.parametrize(
    ("kw", "match"),
    [
        (dict(map_cell_size=0.0), "^map_cell_size must be finite and > 0"),
        (dict(map_cell_size=math.nan), "^map_cell_size must be finite and > 0"),
        (dict(map_window=0.01), "^map_window must be finite and >= map_cell_size"),
        (dict(map_window=30.0), "^map_window must be at most 512 times map_cell_size"),
        (dict(map_max_age=-1), "^map_max_age must be in"),
        (dict(map_hit=0.0), "^map_hit must be finite and > 0"),
        (dict(map_miss=0.2), "^map_miss must be finite and < 0"),
        (dict(map_clamp=-1.0), "^map_clamp must be finite and > 0"),
        (dict(map_occupied=5.0), r"^map_occupied must be in \(0, map_clamp\]"),
        (dict(map_free=0.0), r"^map_free must be in \[-map_clamp, 0\)"),
        (dict(map_max_unknown=-0.1), "^map_max_unknown must be finite and >= 0"),
        (dict(map_jump_distance=0.0), "^map_jump_distance must be finite and > 0"),
        (dict(map_jump_angle=math.inf), "^map_jump_angle must be finite and > 0"),
    ],
)
def test_bad_config_names_the_field(kw, match):
    # whatever the method: every field is checked
    for method in ("map", "reproject"):
        with pytest.raises(ValueError, match=match):
            hsr.Estimator(hsr.PaperLayout(90), method, **kw)


@pytest.mark.parametrize("name", ["map_max_age", "map_cell_size"])
def test_bad_config_types_name_the_field(name):
    with pytest.raises(TypeError, match=f"^{name} must be"):
        hsr.EstimatorConfig(**{name: "x"})


def test_deterministic_and_safe_to_share_between_threads():
    """The same inputs give the same outputs, bit for bit. Like the other strategies a call
    holds the GIL, so threads sharing one estimator step it one call at a time: with the same
    input every step, any interleaving ends in the state of as many sequential steps."""
    L = hsr.PaperLayout(120)
    room = rm.Room.default()
    traj = rm.drive(room, (0.75, 0.62, 0.37), 60, np.random.default_rng(5))
    poses = [p for _, p, _ in traj]
    motions = [(0.0, 0.0, 0.0)] + [rm.relative_motion(a, b) for a, b in zip(poses[:-1], poses[1:])]
    ys = [camera(room, L, p) for p in poses]

    def run():
        est = hsr.Estimator(L, "map")
        return [est.step(y, *m) for y, m in zip(ys, motions)]

    results = [None] * 4
    threads = [threading.Thread(target=lambda i=i: results.__setitem__(i, run())) for i in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    first = run()
    for r in results:
        assert all(np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1]) for a, b in zip(r, first))
    shared, alone = hsr.Estimator(L, "map"), hsr.Estimator(L, "map")
    y, m = ys[10], (0.01, 0.0, 0.05)
    workers = [threading.Thread(target=lambda: [shared.step(y, *m) for _ in range(50)]) for _ in range(4)]
    for t in workers:
        t.start()
    for t in workers:
        t.join()
    for _ in range(200):
        alone.step(y, *m)
    np.testing.assert_array_equal(shared.known_cells, alone.known_cells)
    assert shared._impl.pose == alone._impl.pose
