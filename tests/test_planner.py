"""hsr.Planner: the observation it builds is the environment's, its actions are the
evaluation's on recorded observations, step's geometry is closed-form, its stops and its
errors; the ROS-free example loop drives the simulator."""

from __future__ import annotations

import importlib.util
import math
import os
import sys
from pathlib import Path

import hsr
import numpy as np
import pytest
from hsr.observation import OBSERVATION_LAYOUT, TRAINED_GOAL_DISTANCE_SCALE, build_observation, goal_geometry
from hsr.planner import DEFAULT_MAX_SCAN_AGE, STOP_INDEX, Planner, PolicyContract

sys.path.insert(0, os.path.dirname(__file__))
from nav_record import record  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
ACTIONS = (1.5, 0.75, 0.0, -0.75, -1.5)  # ROBOTIS turtlebot3_dqn: ((5 - 1)/2 - a) * 1.5 * 0.5
LASER_STEPS = 10_000


def _f32(v: float) -> float:
    return float(np.float32(v))


def _contract(**over) -> PolicyContract:
    fields = dict(
        observation_layout=OBSERVATION_LAYOUT,
        n_slots=24,
        range_max=3.5,
        goal_distance_scale=TRAINED_GOAL_DISTANCE_SCALE,
        linear_velocity=0.15,
        angular_velocities=ACTIONS,
        control_period=0.2,
        goal_radius=0.2,
        slot_angles=tuple(math.remainder(2 * math.pi * k / 24, 2 * math.pi) for k in range(24)),
        sensor="laser",
    )
    fields.update(over)
    return PolicyContract(**fields)


class Probe:
    """Q-values that prefer action ``best``, and the observations they were asked about."""

    def __init__(self, best: int = 3) -> None:
        self.best, self.seen = best, []

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        self.seen.append(obs.copy())
        q = np.zeros((len(obs), 5), np.float32)
        q[:, self.best] = 1.0
        return q


# --- the observation --------------------------------------------------------------------


def test_build_observation_by_hand():
    ranges = [0.0, 0.12, 1.75, 3.5, 4.0, math.inf, -math.inf, 0.5] + [2.0] * 16
    # written out: r / 3.5 in float32, clipped to [0, 1]; heading / pi clipped; distance / scale clipped
    want_r = [0.0, _f32(_f32(0.12) / 3.5), 0.5, 1.0, 1.0, 1.0, 0.0, _f32(_f32(0.5) / 3.5)] + [_f32(2.0 / 3.5)] * 16
    for heading, distance, h, d in (
        (math.pi / 2, 3.0, 0.5, 3.0 / 7.0),
        (-math.pi, 7.0, -1.0, 1.0),
        (4.0, 100.0, 1.0, 1.0),  # outside the bounds: clipped
        (-0.3, 0.0, -0.3 / math.pi, 0.0),
    ):
        obs = build_observation(ranges, heading, distance, 3.5, 7.0)
        assert obs.dtype == np.float32 and obs.shape == (26,)
        assert obs[:24].tolist() == want_r
        assert obs[24] == _f32(h) and obs[25] == _f32(d)
    batch = build_observation(np.tile(ranges, (3, 1)), [0.1, -2.0, 3.0], [0.5, 1.0, 9.0], 3.5, 7.0)
    assert batch.shape == (3, 26)
    for row, (h, d) in zip(batch, [(0.1, 0.5), (-2.0, 1.0), (3.0, 9.0)]):
        assert np.array_equal(row, build_observation(ranges, h, d, 3.5, 7.0))


def test_env_observation_is_build_observation_and_the_planners():
    rec = record("laser", "laser", LASER_STEPS)
    rebuilt = build_observation(rec.ranges, rec.heading, rec.distance, 3.5, rec.diagonal)
    assert np.array_equal(rebuilt, rec.obs)
    planner = Planner.load("laser")
    assert np.array_equal(planner.observation(rec.ranges, rec.distance, rec.heading), rec.obs)
    for i in range(0, LASER_STEPS, 997):
        assert np.array_equal(planner.observation(rec.ranges[i], rec.distance[i], rec.heading[i]), rec.obs[i])


def test_goal_geometry_closed_form_and_the_envs_wrap():
    from hsr.sim.robot import wrap_angle

    for pose, goal, d, h in (
        ((1.0, 2.0, math.pi / 2), (1.0, 5.0), 3.0, 0.0),
        ((0.0, 0.0, 0.0), (-1.0, 0.0), 1.0, math.pi),  # straight behind: +pi, not -pi
        ((2.0, -1.0, -3 * math.pi / 4), (1.0, -2.0), math.sqrt(2), 0.0),
        ((0.0, 0.0, 3 * math.pi / 4), (0.0, -1.0), 1.0, 3 * math.pi / 4),  # -5pi/4 wrapped
        ((0.5, 0.5, 0.0), (0.5, 1.5), 1.0, math.pi / 2),
    ):
        got_d, got_h = goal_geometry(pose, goal)
        assert got_d == pytest.approx(d, abs=1e-12) and got_h == pytest.approx(h, abs=1e-12)
    # goal_geometry wraps with the core's wrap_angle (no simulator import): the simulator's,
    # bit for bit, so the environment's headings did not change
    from hsr import _core

    rng = np.random.default_rng(0)
    values = list(rng.uniform(-40, 40, 20_000)) + [k * math.pi for k in range(-6, 7)] + [-0.0, 1e6]
    values += [float(np.nextafter(math.pi, 4)), float(np.nextafter(-math.pi, -4))]
    for v in values:
        a, b = _core.wrap_angle(v), wrap_angle(v)
        assert a == b and math.copysign(1, a) == math.copysign(1, b), v


def test_goal_distance_scale_is_the_training_arenas_diagonal():
    from hsr.names import WORLDS
    from hsr.rl.policy import load_policy_file
    from hsr.sim import World

    assert TRAINED_GOAL_DISTANCE_SCALE == pytest.approx(5 * math.sqrt(2), abs=1e-15)
    for w in WORLDS:  # every built-in arena: the scale a policy trained on it divides by
        assert World.named(w).diagonal == TRAINED_GOAL_DISTANCE_SCALE
    for name in ("laser", "camera90"):
        meta = load_policy_file(name)["meta"]
        assert "goal_distance_scale" not in meta  # the default is what is tested here
        planner = Planner.load(name)
        assert planner.contract.goal_distance_scale == TRAINED_GOAL_DISTANCE_SCALE
        assert planner.meta == meta


def test_contract_defaults_are_the_training_environments():
    from hsr.names import DEFAULT
    from hsr.sim import NavEnv

    for name, env in (("laser", NavEnv("laser")), ("camera90", NavEnv("camera90", **DEFAULT._asdict()))):
        try:
            trained = PolicyContract.from_env(env)
        finally:
            env.close()
        got = Planner.load(name).contract
        assert got.slot_angles == pytest.approx(trained.slot_angles, abs=1e-12)
        assert got.to_dict() | {"slot_angles": None} == trained.to_dict() | {"slot_angles": None}
        assert got.angular_velocities == ACTIONS and got.control_period == 0.2 and got.linear_velocity == 0.15


# --- actions ----------------------------------------------------------------------------


def test_planner_acts_as_the_evaluation_on_recorded_observations():
    rec = record("laser", "laser", LASER_STEPS)
    assert len(np.unique(rec.greedy)) == 5  # every action occurs: the comparison can fail
    planner = Planner.load("laser")
    cmds = planner.act_batch(rec.ranges, rec.distance, rec.heading)
    assert np.array_equal(cmds.index, rec.greedy)
    assert np.array_equal(cmds.angular, np.asarray(ACTIONS)[rec.greedy]) and set(cmds.linear) == {0.15}
    for i in range(0, LASER_STEPS, 20):
        c = planner.act(rec.ranges[i], rec.distance[i], rec.heading[i])
        assert (c.index, c.linear, c.angular, c.stop) == (rec.greedy[i], 0.15, ACTIONS[rec.greedy[i]], None)
        # from the pose and the goal: the same geometry as the environment's
        s = planner.step(rec.ranges[i], rec.pose[i], rec.goal[i])
        assert s.stop is None and s.index == rec.greedy[i]


def test_camera_policy_acts_as_the_evaluation_on_recorded_observations():
    rec = record("camera90", "camera90", 800)
    cmds = Planner.load("camera90").act_batch(rec.ranges, rec.distance, rec.heading)
    assert np.array_equal(cmds.index, rec.greedy)


def test_step_geometry_and_velocities():
    for best in range(5):
        probe = Probe(best)
        planner = Planner(probe, _contract())
        c = planner.step(np.full(24, 1.0), (0.0, 0.0, 3 * math.pi / 4), (0.0, -2.0))
        assert c == (best, 0.15, ACTIONS[best], None, "")
        obs = probe.seen[-1][0]
        assert obs[24] == _f32(0.75) and obs[25] == _f32(2.0 / TRAINED_GOAL_DISTANCE_SCALE)
        assert obs[:24].tolist() == [_f32(1.0 / 3.5)] * 24


def test_velocities_and_period_from_the_policy_meta(tmp_path):
    from hsr.rl import DDQNAgent, DDQNConfig, save_policy

    agent = DDQNAgent(26, 3, DDQNConfig(hidden=(8,)))
    meta = dict(
        sensor="laser",
        world="stage",
        angular_velocities=[1.0, 0.0, -1.0],
        linear_velocity=0.1,
        control_period=0.25,
        goal_radius=0.3,
        goal_distance_scale=5.0,
    )
    path = save_policy(tmp_path / "p.pt", agent, OBSERVATION_LAYOUT, meta)
    planner = Planner.load(path)
    c = planner.contract
    assert (c.angular_velocities, c.linear_velocity, c.control_period, c.goal_distance_scale) == (
        (1.0, 0.0, -1.0),
        0.1,
        0.25,
        5.0,
    )
    ranges = np.full(24, 2.0)
    q = agent.q_values(build_observation(ranges, 0.4, 2.0, 3.5, 5.0))
    cmd = planner.act(ranges, 2.0, 0.4)
    assert cmd.index == int(np.argmax(q)) and cmd.angular == (1.0, 0.0, -1.0)[cmd.index] and cmd.linear == 0.1
    assert planner.goal_radius == 0.3
    assert planner.step(ranges, (0.0, 0.0, 0.0), (0.29, 0.0)).stop == "goal_reached"


# --- stops ------------------------------------------------------------------------------


def test_stop_reasons_in_their_order():
    planner = Planner(Probe(1), _contract())
    ok = np.full(24, 2.0)
    far = (2.0, 0.0)

    def stopped(c, reason):
        assert (c.index, c.linear, c.angular, c.stop) == (STOP_INDEX, 0.0, 0.0, reason), c
        assert c.detail
        return c

    assert planner.step(ok, (0, 0, 0), far).stop is None
    stopped(planner.step(ok, (1.0, 1.0, 2.0), (1.1, 1.15)), "goal_reached")  # 0.18 m
    assert planner.step(ok, (0.0, 0.0, 0.0), (0.21, 0.0)).stop is None
    # stale: beyond DEFAULT_MAX_SCAN_AGE, not at it
    assert DEFAULT_MAX_SCAN_AGE == 0.5
    assert planner.step(ok, (0, 0, 0), far, scan_age=0.5).stop is None
    assert "0.510 s" in stopped(planner.step(ok, (0, 0, 0), far, scan_age=0.51), "stale_scan").detail
    # the goal is checked first: a robot at its goal stops for that, whatever the scan
    stopped(planner.step(None, (0, 0, 0), (0.1, 0.0), scan_age=9.0), "goal_reached")
    for bad in (np.full(23, 2.0), np.full(25, 2.0), np.full((2, 24), 2.0), None, "scan", []):
        stopped(planner.step(bad, (0, 0, 0), far), "scan_size")
    nan = ok.copy()
    nan[[3, 17]] = np.nan
    assert "[3, 17]" in stopped(planner.step(nan, (0, 0, 0), far), "scan_nan").detail
    # +inf is no return (range_max), -inf too close (0): numbers the observation reads
    inf = ok.copy()
    inf[0], inf[1] = math.inf, -math.inf
    assert planner.step(inf, (0, 0, 0), far).stop is None
    p2 = Planner(Probe(1), _contract(), max_scan_age=2.0, goal_radius=0.5)
    assert p2.step(ok, (0, 0, 0), far, scan_age=1.9).stop is None
    assert p2.step(ok, (0, 0, 0), (0.45, 0.0)).stop == "goal_reached"


# --- bad input --------------------------------------------------------------------------


def _save(tmp_path, obs_dim=26, n_actions=5, layout=OBSERVATION_LAYOUT, **meta):
    from hsr.rl import DDQNAgent, DDQNConfig, save_policy

    agent = DDQNAgent(obs_dim, n_actions, DDQNConfig(hidden=(8,)))
    return save_policy(tmp_path / "p.pt", agent, layout, {"sensor": "laser", **meta})


def test_unknown_policy_lists_the_shipped_ones():
    with pytest.raises(FileNotFoundError, match=r"policy 'lidar' .*\(camera90, laser\)"):
        Planner.load("lidar")
    with pytest.raises(FileNotFoundError, match="missing.onnx"):
        Planner.load("missing.onnx")
    with pytest.raises(TypeError, match="policy must be a name or a path"):
        Planner.load(3)


def test_policy_of_another_observation_is_refused(tmp_path):
    with pytest.raises(ValueError, match=r"reads observations 'corridor-v1'; hsr.Planner builds 'hsr-nav-v1"):
        Planner.load(_save(tmp_path, layout="corridor-v1"))
    with pytest.raises(ValueError, match=r"observations of size 27; .* 24 slots has size 26"):
        Planner.load(_save(tmp_path, obs_dim=27))
    with pytest.raises(ValueError, match=r"has 4 actions but 5 angular velocities"):
        Planner.load(_save(tmp_path, n_actions=4))
    with pytest.raises(ValueError, match=r"angular_velocities must hold finite numbers"):
        Planner.load(_save(tmp_path, angular_velocities=[1.0, math.nan, 0, 0, 0]))


def test_policy_of_a_world_file_needs_its_scale(tmp_path):
    path = _save(tmp_path, world="examples/worlds/corridor.json")
    with pytest.raises(ValueError, match=r"world 'examples/worlds/corridor.json' .* pass goal_distance_scale"):
        Planner.load(path)
    assert Planner.load(path, goal_distance_scale=6.5).contract.goal_distance_scale == 6.5
    with pytest.raises(ValueError, match="goal_distance_scale must be > 0"):
        Planner.load(path, goal_distance_scale=-1.0)


def test_bad_arguments_name_themselves():
    planner = Planner(Probe(), _contract())
    ok = np.full(24, 2.0)
    cases = [
        (lambda: planner.act(ok, math.nan, 0.0), ValueError, "goal_distance must be a finite number"),
        (lambda: planner.act(ok, -0.1, 0.0), ValueError, "goal_distance must be >= 0"),
        (lambda: planner.act(ok, 1.0, math.inf), ValueError, "goal_heading must be a finite number"),
        (lambda: planner.act(ok, 1.0, 4.0), ValueError, r"goal_heading must be in \[-pi, pi\]"),
        (lambda: planner.act(ok, "far", 0.0), TypeError, "goal_distance must be a real number"),
        (lambda: planner.act(np.full(23, 2.0), 1.0, 0.0), ValueError, "ranges must hold 24 ranges"),
        (lambda: planner.act(np.full((2, 24), 2.0), 1.0, 0.0), ValueError, "goal_distance must have shape"),
        (lambda: planner.act(np.r_[np.nan, ok[1:]], 1.0, 0.0), ValueError, r"ranges holds NaN in slots \[0\]"),
        (lambda: planner.act(["a"] * 24, 1.0, 0.0), TypeError, "ranges must be an array of numbers"),
        (lambda: planner.act_batch(ok, [1.0], [0.0]), ValueError, r"ranges must have shape \(N, 24\)"),
        (lambda: planner.act_batch(np.tile(ok, (2, 1)), [1.0], [0.0, 0.0]), ValueError, "goal_distance must have"),
        (lambda: planner.act_batch(np.tile(ok, (2, 1)), [1.0, 1.0], [0.0, np.nan]), ValueError, "goal_heading"),
        (lambda: planner.step(ok, (0.0, 0.0, 0.0), (math.nan, 1.0)), ValueError, "goal_xy must be finite"),
        (lambda: planner.step(ok, (0.0, 0.0, 0.0), (1.0,)), ValueError, r"goal_xy must be \(x, y\)"),
        (lambda: planner.step(ok, (0.0, math.inf, 0.0), (1.0, 1.0)), ValueError, "odometry_pose must be finite"),
        (lambda: planner.step(ok, (0.0, 0.0), (1.0, 1.0)), ValueError, r"odometry_pose must be \(x, y, yaw\)"),
        (lambda: planner.step(ok, None, (1.0, 1.0)), ValueError, "odometry_pose must be"),
        (lambda: planner.step(ok, (0, 0, 0), (1.0, 1.0), scan_age=-0.1), ValueError, "scan_age must be >= 0"),
        (lambda: planner.step(ok, (0, 0, 0), (1.0, 1.0), scan_age=math.nan), ValueError, "scan_age must be finite"),
        (lambda: planner.q_values(np.zeros((2, 25))), ValueError, r"observations must have shape \(N, 26\)"),
        (lambda: Planner(Probe(), _contract(), max_scan_age=0.0), ValueError, "max_scan_age must be > 0"),
        (lambda: Planner(Probe(), _contract(), goal_radius=math.nan), ValueError, "goal_radius must be finite"),
        (lambda: Planner(Probe(), _contract(observation_layout="x")), ValueError, "reads observations 'x'"),
        (lambda: Planner(Probe(), {}), TypeError, "contract must be a PolicyContract"),
        (lambda: planner.stop("tired"), ValueError, "reason must be one of goal_reached"),
        (lambda: _contract(range_max=0.0), ValueError, "range_max must be > 0"),
        (lambda: _contract(slot_angles=(0.0,)), ValueError, r"slot_angles must hold n_slots \(24\)"),
        (lambda: PolicyContract.from_dict({"n_slots": 24}), ValueError, "missing fields"),
    ]
    for call, kind, message in cases:
        with pytest.raises(kind, match=message):
            call()


def test_check_slots_names_the_layout_mismatch():
    from hsr.layout import make_layout

    planner = Planner.load("laser")
    planner.check_slots(make_layout("aligned", 90))  # the laser's angles: the default setup
    planner.check_slots(hsr.Pipeline.camera(120))
    with pytest.raises(
        ValueError,
        match=r"slots: the scan's slot 0 is at 12.16 deg \(24 of 24 slots differ\), .*laser\) reads it at 0.00 deg",
    ):
        planner.check_slots(make_layout("paper", 90))
    with pytest.raises(ValueError, match=r"slots: the policy reads 24 slots, the scan has shape \(23,\)"):
        planner.check_slots(np.zeros(23))
    Planner.load("camera90").check_slots(make_layout("aligned", 90))
    with pytest.raises(ValueError, match="does not record its slot angles"):
        Planner(Probe(), _contract(slot_angles=None)).check_slots(np.zeros(24))


# --- the example loop -------------------------------------------------------------------


def _example():
    spec = importlib.util.spec_from_file_location("planner_loop", ROOT / "examples" / "planner_loop.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules["planner_loop"] = module  # dataclasses resolve the module's annotations
    spec.loader.exec_module(module)
    return module


def test_example_loop_drives_the_simulator():
    from hsr.rl.policy import load_policy

    ex = _example()
    planner = hsr.Planner.load("laser")
    robot = ex.SimRobot("camera90", seed=0)
    agent, _ = load_policy("laser", 26, 5, robot.env.observation_layout)
    seen = []  # what the environment itself gave the policy, before each command
    frame = robot.frame

    def frame_and_env():
        seen.append((robot.info["ranges"].copy(), agent.act(robot.obs, 0.0, None)))
        return frame()

    robot.frame = frame_and_env
    log = ex.Log()
    try:
        last = ex.drive(planner, robot, ex.camera_pipeline(robot.fov_deg, robot.extrinsics), 300, log)
    finally:
        robot.close()
    assert len(log.commands) == 300 and last.stop is None
    # the loop's own pipeline, fed the robot's frames and odometry, gives the env's scan
    assert np.abs(np.array(log.ranges) - np.array([r for r, _ in seen])).max() < 1e-4
    agree = np.mean([c.index == g for c, (_, g) in zip(log.commands, seen)])
    assert agree >= 0.99, agree
    assert robot.goals >= 2 and robot.collisions <= 1, (robot.goals, robot.collisions)


def test_example_main_and_its_stops(capsys):
    ex = _example()
    assert ex.main(["--steps", "20"]) == 0
    assert "20 control periods:" in capsys.readouterr().out
    # a robot whose camera went quiet: the scan ages past max_scan_age and the loop stops
    robot = ex.SimRobot("camera90", seed=1)
    frames = iter([True, True])
    frame = robot.frame
    robot.frame = lambda: frame() if next(frames, False) else None
    try:
        last = ex.drive(hsr.Planner.load("laser"), robot, ex.camera_pipeline(robot.fov_deg, robot.extrinsics), 50)
    finally:
        robot.close()
    assert last.stop == "stale_scan" and robot.now == pytest.approx(0.8)  # 2 frames, then 0.2 ... 0.6 s old
    with pytest.raises(ValueError, match="slots: the scan's slot 0 is at 12.16 deg"):
        ex.drive(hsr.Planner.load("laser"), robot, hsr.Pipeline.camera(90, layout="paper"), 1)


def test_training_records_the_contract_in_the_policy_meta(tmp_path):
    """Training writes what a planner needs into the policy's meta (the values the environment
    used), and the planner reads them from there."""
    from hsr.rl import DDQNConfig, train
    from hsr.rl.policy import load_policy_file
    from hsr.sim import NavEnv, NavEnvConfig

    cfg = DDQNConfig(hidden=(16, 16), learning_starts=50, batch_size=8, buffer_size=500, eps_decay_steps=100)
    train(lambda: NavEnv(NavEnvConfig(sensor="laser")), 120, tmp_path / "run", cfg, progress=False)
    meta = load_policy_file(tmp_path / "run" / "policy.pt")["meta"]
    env = NavEnv(NavEnvConfig(sensor="laser"))
    try:
        assert meta["goal_distance_scale"] == pytest.approx(env.world.diagonal)
        assert meta["control_period"] == pytest.approx(env.config.robot.dt)
        assert meta["goal_radius"] == pytest.approx(env.config.goal_radius)
        assert tuple(meta["angular_velocities"]) == tuple(env.robot.angular_velocities)
        assert len(meta["slot_angles"]) == 24
    finally:
        env.close()
    planner = Planner.load(tmp_path / "run" / "policy.pt")
    assert planner.contract.goal_distance_scale == pytest.approx(meta["goal_distance_scale"])
