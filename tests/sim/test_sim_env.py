"""NavEnv: goal, collision and reward logic against hand-computed cases; Gymnasium rules
(check_env, reset(seed)); determinism; the 360 rig's synchronization; vector envs; errors."""

from __future__ import annotations

import gc
import math
import warnings

import gymnasium as gym
import hsr.sim
import numpy as np
import pybullet as p
import pytest
from gymnasium.utils.env_checker import check_env
from hsr.sim import SENSORS, NavEnv, RewardConfig, make_vec
from hsr.sim.sensors import FrameTiming, Rig360Config
from hsr.sim.world import World

STRAIGHT = 2  # w = 0


@pytest.fixture
def make():
    envs = []

    def factory(*args, **kw):
        env = NavEnv(*args, **kw)
        envs.append(env)
        return env

    yield factory
    for env in envs:
        env.close()


def robotis_yaw_reward(heading: float, action: int) -> float:
    """ROBOTIS turtlebot3_dqn environment_stage_*.py setReward, verbatim arithmetic."""
    angle = -math.pi / 4 + heading + (math.pi / 8 * action) + math.pi / 2
    return 1 - 4 * math.fabs(0.5 - math.modf(0.25 + 0.5 * angle % (2 * math.pi) / math.pi)[0])


def test_yaw_reward_is_robotis():
    rc = RewardConfig()
    for heading in np.linspace(-math.pi, math.pi, 97):
        for action, w in enumerate((1.5, 0.75, 0.0, -0.75, -1.5)):
            want = robotis_yaw_reward(heading, action)
            assert rc.yaw_reward(heading, w) == pytest.approx(want, abs=1e-12)


def test_spaces(make):
    env = make("camera90")
    assert env.action_space == gym.spaces.Discrete(5)
    box = env.observation_space
    assert box.shape == (26,) and box.dtype == np.float32
    assert np.all(np.isfinite(box.low)) and np.all(np.isfinite(box.high))
    assert box.low[24] == -1 and box.low[25] == 0 and np.all(box.high == 1)
    obs, info = env.reset(seed=0)
    assert obs in box and obs.dtype == np.float32
    assert env.slot_angles.shape == (24,)
    for key in (
        "laser_scan",
        "laser_scan_exact",
        "ranges",
        "source",
        "goal_reached",
        "collision",
        "pose",
        "goal_index",
        "goal",
        "goal_distance",
        "heading",
        "clearance",
        "odometry",
    ):
        assert key in info
    np.testing.assert_allclose(obs[:24], info["ranges"] / 3.5, rtol=1e-6)
    assert obs[24] == pytest.approx(info["heading"] / math.pi)
    assert obs[25] == pytest.approx(info["goal_distance"] / (5 * math.sqrt(2)))


def test_goal_reached_reward_and_new_goal(make):
    """Goal 0 is (0.6, 0), straight ahead of the start: 0.03 m per step, reached when the
    distance 0.6 - 0.03 k drops below 0.2, at k = 14 (0.18 m)."""
    env = make("laser", world=World.empty())
    obs, info = env.reset(seed=0, options={"goal_index": 0})
    assert info["goal_index"] == 0 and info["goal_distance"] == pytest.approx(0.6)
    for k in range(1, 15):
        obs, r, term, trunc, info = env.step(STRAIGHT)
        assert not (term or trunc)
        if k < 14:
            d = 0.6 - 0.03 * k
            assert not info["goal_reached"] and info["goal_distance"] == pytest.approx(d)
            # heading 0, action straight: yaw_reward 1, times 2^(d / 0.6)
            assert r == pytest.approx(5.0 * 2 ** (d / 0.6))
    assert info["goal_reached"] and r == 200.0
    assert info["goal_index"] != 0 and info["goals_reached"] == 1
    gx, gy = env.world.goals[info["goal_index"]]
    assert info["goal_distance"] == pytest.approx(math.hypot(gx - 0.42, gy))  # towards the new goal
    assert obs[25] == pytest.approx(info["goal_distance"] / env.world.diagonal)


@pytest.mark.parametrize("base", [1.0, 0.5, 3.0])
def test_distance_base_scales_the_heading_reward(make, base):
    """The same straight run to goal 0 as above with RewardConfig(distance_base=base): each
    step earns 5 * base ** (d / 0.6) (closed form; base 1 is no distance factor)."""
    env = make("laser", world=World.empty(), reward=RewardConfig(distance_base=base))
    env.reset(seed=0, options={"goal_index": 0})
    for k in range(1, 14):
        _, r, _, _, info = env.step(STRAIGHT)
        d = 0.6 - 0.03 * k
        assert info["goal_distance"] == pytest.approx(d)
        assert r == pytest.approx(5.0 * base ** (d / 0.6))


@pytest.mark.parametrize("bad", [0.0, -2.0, float("nan"), float("inf")])
def test_distance_base_must_be_positive_and_finite(bad):
    with pytest.raises(ValueError, match="distance_base"):
        RewardConfig(distance_base=bad)


def test_collision_terminates_with_the_penalty(make):
    """From (2.0, 0) facing the east wall (inner face x = 2.5): clearance 0.5 - 0.03 k falls
    below 0.15 at k = 12 (0.14 m; 0.17 m at k = 11)."""
    env = make("camera90", world=World.empty())
    env.reset(seed=0, options={"start_pose": (2.0, 0.0, 0.0), "goal_index": 11})
    for k in range(1, 12):
        _, r, term, _, info = env.step(STRAIGHT)
        assert not term and not info["collision"]
        assert info["clearance"] == pytest.approx(0.5 - 0.03 * k)
    _, r, term, trunc, info = env.step(STRAIGHT)
    assert term and not trunc and info["collision"] and r == -200.0
    assert info["clearance"] == pytest.approx(0.14)
    with pytest.raises(RuntimeError, match="reset"):
        env.step(STRAIGHT)


def test_truncation_at_max_steps(make):
    env = make("laser", world=World.empty(), max_steps=7)
    env.reset(seed=0, options={"goal_index": 15})
    for k in range(1, 8):
        _, _, term, trunc, info = env.step(0)  # circling in place-ish: no collision, no goal
        assert not term
        assert trunc == (k == 7)


def test_goals_never_repeat_and_a_greedy_policy_reaches_them(make):
    env = make("laser", world=World.empty(), max_steps=2000)
    obs, info = env.reset(seed=3)
    visited = [info["goal_index"]]
    ws = np.array(env.robot.angular_velocities)
    for _ in range(2000):
        # Turn towards the goal: the action whose aim (w * pi/6) is closest to the heading.
        obs, r, term, trunc, info = env.step(int(np.argmin(np.abs(ws * math.pi / 6 - info["heading"]))))
        assert not term
        if info["goal_reached"]:
            visited.append(info["goal_index"])
        if trunc:
            break
    assert len(visited) >= 10
    assert all(a != b for a, b in zip(visited, visited[1:]))
    # The replacement draw itself: uniform over the other goals, never the current one. The
    # env is seeded (reset(seed=3) above): the counts, and the chi-square p-value, are fixed.
    from scipy.stats import chisquare

    env._goal_index = 5
    draws = [env._next_goal() for _ in range(3000)]
    assert 5 not in draws and set(draws) == set(range(16)) - {5}
    counts = np.delete(np.bincount(draws, minlength=16), 5)
    assert counts.sum() == 3000
    # H0: 200 each of the 15 others; a skewed draw (the min of two uniform draws: p ~ 1e-200
    # at 3000 draws) fails by far, a uniform one fails one seed in a thousand.
    assert chisquare(counts).pvalue > 1e-3, counts


def test_reward_is_the_same_for_every_sensor():
    actions = np.random.default_rng(0).integers(5, size=120)
    results = []
    for sensor in SENSORS:
        env = NavEnv(sensor, odom_noise=0.01)
        env.reset(seed=11)
        out = []
        for a in actions:
            _, r, term, trunc, info = env.step(int(a))
            out.append((r, term, trunc, info["goal_index"], tuple(info["pose"])))
            if term or trunc:
                env.reset()
        env.close()
        results.append(out)
    assert all(r == results[0] for r in results[1:])


def _rollout(env, seed, actions):
    obs, info = env.reset(seed=seed)
    out = [(obs, info)]
    for a in actions:
        obs, r, term, trunc, info = env.step(int(a))
        out.append((obs, r, term, trunc, info))
        if term or trunc:
            out.append(env.reset())
    return out


def _same(a, b) -> bool:
    from gymnasium.utils.env_checker import data_equivalence

    return data_equivalence(a, b, exact=True)


@pytest.mark.parametrize("sensor", SENSORS)
def test_same_seed_same_trajectory(sensor):
    actions = np.random.default_rng(1).integers(5, size=60)
    kw = dict(odom_noise=(0.002, 0.001, 0.01), estimator="paper" if sensor == "camera120" else "reproject")
    a, b = NavEnv(sensor, **kw), NavEnv(sensor, **kw)
    try:
        ra, rb = _rollout(a, 5, actions), _rollout(b, 5, actions)
        assert _same(ra, rb)
        rc = _rollout(a, 6, actions)
        assert not _same(ra, rc), "another seed gives other noise and goals"
    finally:
        a.close()
        b.close()


def test_reset_seed_rules(make):
    env = make("camera150", seed=42)
    obs_ctor, _ = env.reset()  # the constructor's seed, used by the first unseeded reset
    obs_42, _ = env.reset(seed=42)
    assert np.array_equal(obs_ctor, obs_42)
    # An unseeded reset continues the generator: the same sequence after the same seed.
    seq1 = [env.reset()[1]["goal_index"] for _ in range(8)]
    env.reset(seed=42)
    seq2 = [env.reset()[1]["goal_index"] for _ in range(8)]
    assert seq1 == seq2 and len(set(seq1)) > 1
    # np_random is the Gymnasium generator, replaced only by a seed.
    rng = env.np_random
    env.reset()
    assert env.np_random is rng
    env.reset(seed=1)
    assert env.np_random is not rng
    # Unseeded envs differ from each other.
    a, b = make("laser"), make("laser")
    ga = [a.reset()[1]["goal_index"] for _ in range(6)]
    gb = [b.reset()[1]["goal_index"] for _ in range(6)]
    assert ga != gb


@pytest.mark.parametrize("sensor", SENSORS)
def test_check_env_is_clean(sensor):
    env = gym.make("hsr/Nav-v0", sensor=sensor)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            check_env(env.unwrapped)
    finally:
        env.close()


def test_registered_id_and_module_prefix():
    assert hsr.sim.ENV_ID in gym.registry
    env = gym.make("hsr.sim:hsr/Nav-v0", sensor="laser", max_steps=3)
    try:
        env.reset(seed=0)
        assert isinstance(env.unwrapped, NavEnv) and env.unwrapped.max_steps == 3
    finally:
        env.close()


def test_rig360_syncs_every_step_by_default_and_holds_when_a_camera_lags(make):
    # whole-bin beams: every slot of the rig is then measured (with mark_unseen, the default,
    # its four seam beams are estimated: test_reproduce_ablation)
    bins = dict(aperture=None, mark_unseen=False)
    env = make("camera360", **bins)
    _, info = env.reset(seed=0)
    assert info["synced"] and np.all(info["source"] == 0)
    for _ in range(10):
        _, _, term, _, info = env.step(STRAIGHT)
        assert info["synced"]
    assert env.pipeline.sync.dropped == (0, 0, 0, 0)
    # A 2.5 Hz back camera: every other step has no new pair; the scan is held.
    slow = Rig360Config(back_timing=FrameTiming(rate_hz=2.5, phase_s=0.0, jitter_s=0.001))
    env = make("camera360", rig=slow, **bins)
    _, info = env.reset(seed=0)
    synced = [info["synced"]]
    prev = info["ranges"]
    for _ in range(8):
        _, _, _, _, info = env.step(STRAIGHT)
        synced.append(info["synced"])
        if not info["synced"]:
            assert np.array_equal(info["ranges"], prev)
        prev = info["ranges"]
    assert synced == [True, False, True, False, True, False, True, False, True]


def test_vector_envs():
    venv = make_vec(3, sensor="laser", seed=0)
    try:
        obs, infos = venv.reset(seed=123)
        assert obs.shape == (3, 26) and obs.dtype == np.float32
        for _ in range(5):
            obs, rew, term, trunc, infos = venv.step(venv.action_space.sample())
        assert rew.shape == (3,) and infos["pose"].shape == (3, 3)
        assert not np.array_equal(obs[0], obs[1]), "sub-envs are seeded differently"
    finally:
        venv.close()
    venv = make_vec(2, "async", sensor="camera90")
    try:
        obs, _ = venv.reset(seed=0)
        obs, *_ = venv.step(np.array([0, 4]))
        assert obs.shape == (2, 26)
    finally:
        venv.close()


def test_close_releases_the_client():
    env = NavEnv("laser")
    cid = env.client
    assert p.isConnected(physicsClientId=cid)
    env.close()
    env.close()  # idempotent
    assert not p.isConnected(physicsClientId=cid)
    with pytest.raises(RuntimeError, match="closed"):
        env.reset()
    env = NavEnv("camera90")
    cid = env.client
    del env
    gc.collect()
    assert not p.isConnected(physicsClientId=cid)


@pytest.mark.parametrize(
    "kwargs, exc, match",
    [
        (dict(sensor="camera45"), ValueError, "sensor"),
        (dict(sensor=90), TypeError, "sensor"),
        (dict(layout="table1"), ValueError, "layout"),
        (dict(estimator="kalman"), ValueError, "estimator"),
        (dict(render_backend="opengl"), ValueError, "render_backend"),
        (dict(world="stage"), TypeError, "world"),
        (dict(max_steps=0), ValueError, "max_steps"),
        (dict(max_steps=1.5), TypeError, "max_steps"),
        (dict(seed="1"), TypeError, "seed"),
        (dict(collision_distance=-0.1), ValueError, "collision_distance"),
        (dict(odom_noise="lots"), TypeError, "odom_noise"),
        (dict(render_mode="human"), ValueError, "render_mode"),
        (dict(reward={"goal_bonus": 1}), TypeError, "reward"),
    ],
)
def test_bad_constructor_arguments(kwargs, exc, match):
    with pytest.raises(exc, match=match):
        NavEnv(**kwargs)


def test_bad_step_and_reset_arguments(make):
    env = make("laser")
    with pytest.raises(RuntimeError, match="reset"):
        env.step(0)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action"):
        env.step(5)
    with pytest.raises(TypeError, match="action"):
        env.step(1.0)
    env.step(np.int64(2))  # numpy integers are fine
    env.step(np.array(2))
    with pytest.raises(ValueError, match="goal_index"):
        env.reset(options={"goal_index": 16})
    with pytest.raises(ValueError, match="start_pose"):
        env.reset(options={"start_pose": (2.45, 0.0, 0.0)})
    with pytest.raises(ValueError, match="unknown reset options"):
        env.reset(options={"goal": 1})


def test_rig_frames_are_taken_at_the_pose_of_their_capture_time(make):
    """The back camera's frames come 1/15 - 0.05 s before each control step ends (its phase
    is 0.05 s): they must be rendered at the robot's pose at that time, on the step's arc."""
    from hsr.sim.robot import integrate

    env = make("camera360")
    env.reset(seed=0)
    taken = []
    back = env.rig.cameras[1]
    original = back.capture
    back.capture = lambda pose, rng: (taken.append(pose), original(pose, rng))[1]
    prev = env.pose
    env.step(0)  # w = 1.5 rad/s: the capture pose differs visibly from both ends of the step
    (pose,) = taken
    t_c = 0.2 - 1 / 15 + 0.05
    want, _ = integrate(prev, 0.15, 1.5, t_c)
    assert pose == pytest.approx(want, abs=1e-12)
    assert abs(pose[2] - env.pose[2]) > 0.02


def test_estimator_options_reach_the_estimator(make):
    env = make("camera90", estimator="reproject", estimator_options={"max_age": 5})
    assert env.pipeline.estimator.config.max_age == 5
    assert env.pipeline.estimator.method == "reproject"
    with pytest.raises(TypeError, match="max_agee"):
        NavEnv("camera90", estimator_options={"max_agee": 5})
    with pytest.raises(TypeError, match="estimator_options"):
        NavEnv("camera90", estimator_options=[("max_age", 5)])


def test_full_laser_scan_is_consistent_with_the_24_beams(make):
    env = make("camera120", full_laser_scan=True)
    _, info = env.reset(seed=0)
    for _ in range(3):
        assert info["laser_scan_360"].shape == (360,)
        np.testing.assert_array_equal(info["laser_scan"], info["laser_scan_360"][::15])
        _, _, _, _, info = env.step(1)
    with pytest.raises(ValueError, match="min_height"):
        NavEnv("camera90", min_height=0.3, max_height=0.2)
    with pytest.raises(TypeError, match="max_height"):
        NavEnv("camera90", max_height="high")
