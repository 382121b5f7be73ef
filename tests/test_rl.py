"""Double DQN: the target, the replay buffer, the schedule, checkpoints, resume, evaluation."""

from __future__ import annotations

import csv
import dataclasses
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium import spaces
from hsr.rl import DDQNAgent, DDQNConfig, ReplayBuffer, double_q_target, evaluate, success_rate, train
from hsr.rl.policy import load_policy, save_policy
from hsr.rl.train import CHECKPOINT_NAME, load_checkpoint


class Corridor(gym.Env):
    """A tiny deterministic task: walk right to the goal at +5 (reward 10, new goal, go on),
    or left into the wall at -3 (reward -10, episode ends). 40 steps truncate."""

    observation_layout = "corridor-v1"

    def __init__(self):
        self.observation_space = spaces.Box(-1.0, 1.0, (3,), np.float32)
        self.action_space = spaces.Discrete(3)  # left, stay, right

    def _obs(self):
        return np.array([self.x / 5.0, (self.goal - self.x) / 10.0, self.t / 40.0], np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.x, self.t = int(self.np_random.integers(-1, 2)), 0
        self.goal, self.goal_index = 5, 0
        return self._obs(), {"goal_index": 0}

    def step(self, a):
        self.x += int(a) - 1
        self.t += 1
        reached, crash = self.x >= self.goal, self.x <= -3
        r = 10.0 if reached else (-10.0 if crash else -0.1)
        if reached:
            self.x, self.goal_index = 0, 1 - self.goal_index
        info = {"goal_reached": reached, "collision": crash, "goal_index": self.goal_index}
        return self._obs(), r, crash, self.t >= 40 and not crash, info


SMALL = DDQNConfig(
    hidden=(32, 32),
    learning_starts=100,
    batch_size=16,
    buffer_size=2_000,
    eps_decay_steps=1_500,
    target_every=200,
    lr=1e-3,
    seed=3,
)


# --- the pieces ----------------------------------------------------------------------------


def test_double_q_target_hand_computed():
    """Online argmax picks the action, the target net values it (not the target's max)."""

    class Fixed(torch.nn.Module):
        def __init__(self, table):
            super().__init__()
            self.table = torch.tensor(table, dtype=torch.float32)

        def forward(self, obs):
            return self.table[obs[:, 0].long()]

    online = Fixed([[1.0, 5.0, 2.0], [0.0, -1.0, 3.0]])  # argmax: action 1, then action 2
    target = Fixed([[7.0, 0.5, 9.0], [4.0, 8.0, -2.0]])  # max would be 9 and 8
    next_obs = torch.tensor([[0.0], [1.0]])
    rewards = torch.tensor([1.0, 2.0])
    terminated = torch.tensor([0.0, 1.0])
    y = double_q_target(online, target, rewards, next_obs, terminated, discount=0.9)
    # 1 + 0.9 * Q_target(s'0, 1) = 1 + 0.9 * 0.5; terminated: just the reward.
    np.testing.assert_allclose(y.numpy(), [1.45, 2.0], rtol=1e-6)


def test_epsilon_schedule():
    c = DDQNConfig(eps_start=1.0, eps_end=0.1, eps_decay_steps=100)
    assert c.epsilon(0) == 1.0
    assert c.epsilon(50) == pytest.approx(0.55)
    assert c.epsilon(100) == pytest.approx(0.1)
    assert c.epsilon(10_000) == pytest.approx(0.1)
    assert DDQNConfig(eps_decay_steps=0, eps_end=0.2).epsilon(0) == 0.2


def test_config_validation_and_roundtrip():
    with pytest.raises(ValueError, match="target_update"):
        DDQNConfig(target_update="soft")
    with pytest.raises(ValueError, match="gamma"):
        DDQNConfig(gamma=1.5)
    with pytest.raises(ValueError, match="unknown"):
        DDQNConfig.from_dict({"nope": 1})
    c = DDQNConfig(hidden=(8, 4), seed=9)
    assert DDQNConfig.from_dict(c.to_dict()) == c


def test_replay_ring_buffer():
    rb = ReplayBuffer(4, 2)
    for i in range(6):
        rb.add([i, -i], i % 3, float(i), [i + 1, 0], i == 5, 0.99)
    assert len(rb) == 4
    # Oldest two (0, 1) were overwritten: slots hold 4, 5, 2, 3.
    assert sorted(rb.rewards.tolist()) == [2.0, 3.0, 4.0, 5.0]
    obs, a, r, nxt, term, disc = (t.numpy() for t in rb.sample(1000, np.random.default_rng(0)))
    assert np.all(disc == np.float32(0.99))
    assert obs.shape == (1000, 2) and obs.dtype == np.float32 and a.dtype == np.int64
    np.testing.assert_array_equal(obs[:, 0], r)  # obs[0] == reward == i: rows stay together
    np.testing.assert_array_equal(term, (r == 5.0).astype(np.float32))
    assert set(r.tolist()) == {2.0, 3.0, 4.0, 5.0}
    # state_dict round trip keeps the order of overwriting.
    rb2 = ReplayBuffer(4, 2)
    rb2.load_state_dict(rb.state_dict())
    rb.add([9, 9], 0, 9.0, [0, 0], False, 0.99)
    rb2.add([9, 9], 0, 9.0, [0, 0], False, 0.99)
    assert sorted(rb.rewards.tolist()) == sorted(rb2.rewards.tolist()) == [3.0, 4.0, 5.0, 9.0]
    with pytest.raises(ValueError, match="mismatch"):
        ReplayBuffer(5, 2).load_state_dict(rb.state_dict())
    with pytest.raises(ValueError):
        ReplayBuffer(2, 1).sample(1, np.random.default_rng(0))


def test_replay_samples_only_the_filled_part():
    """3 of 10 slots written: sample() draws uniformly with replacement over the filled part
    only, i.e. the indices numpy's ``integers(0, 3)`` gives for the same generator, so the
    zeroed slots 3..9 are never returned."""
    rb = ReplayBuffer(10, 2)
    written = {i: ([10.0 + i, -i], i, 100.0 + i, [20.0 + i, 1.0], i == 1, 0.5 + i) for i in range(3)}
    for i in range(3):
        rb.add(*written[i])
    assert len(rb) == 3
    rng, ref = np.random.default_rng(42), np.random.default_rng(42)
    seen = set()
    for _ in range(50):
        obs, a, r, nxt, term, disc = (t.numpy() for t in rb.sample(64, rng))
        idx = ref.integers(0, 3, size=64)  # the documented contract, independently drawn
        np.testing.assert_array_equal(obs, np.array([written[i][0] for i in idx], np.float32))
        np.testing.assert_array_equal(a, idx)
        np.testing.assert_array_equal(r, (100.0 + idx).astype(np.float32))
        np.testing.assert_array_equal(nxt, np.array([written[i][3] for i in idx], np.float32))
        np.testing.assert_array_equal(term, (idx == 1).astype(np.float32))
        np.testing.assert_array_equal(disc, (0.5 + idx).astype(np.float32))
        seen |= set(r.tolist())
    assert seen == {100.0, 101.0, 102.0}  # every written row, and only those (no zeroed slot)


def test_nstep_returns_hand_computed():
    from hsr.rl.nstep import NStepWriter

    rb = ReplayBuffer(16, 1)
    w = NStepWriter(rb, 3, 0.5)
    # rewards 1, 2, 4, 8 then terminal at the 5th step (reward 16)
    for t, r in enumerate([1.0, 2.0, 4.0, 8.0, 16.0]):
        w.add([t], 0, r, [t + 1], t == 4, False)
    got = sorted(
        zip(
            rb.obs[: len(rb), 0],
            rb.rewards[: len(rb)],
            rb.next_obs[: len(rb), 0],
            rb.terminated[: len(rb)],
            rb.discounts[: len(rb)],
        )
    )
    expect = [
        (0, 1 + 0.5 * 2 + 0.25 * 4, 3, 0, 0.125),  # full 3-step
        (1, 2 + 0.5 * 4 + 0.25 * 8, 4, 0, 0.125),
        (2, 4 + 0.5 * 8 + 0.25 * 16, 5, 1, 0.125),  # ends in the terminal step
        (3, 8 + 0.5 * 16, 5, 1, 0.25),  # flushed short at the terminal
        (4, 16, 5, 1, 0.5),
    ]
    np.testing.assert_allclose(np.array(got, dtype=float), np.array(expect, dtype=float))
    # A truncation flushes as non-terminal, bootstrapping with gamma**k.
    rb2 = ReplayBuffer(8, 1)
    w2 = NStepWriter(rb2, 3, 0.5)
    w2.add([0], 0, 1.0, [1], False, False)
    w2.add([1], 0, 2.0, [2], False, True)
    np.testing.assert_allclose(sorted(rb2.discounts[:2].tolist()), [0.25, 0.5])
    assert rb2.terminated[:2].tolist() == [0.0, 0.0]


def test_success_rate_arithmetic():
    assert success_rate(3, 1) == 0.75
    assert success_rate(0, 0) == 0.0
    assert success_rate(0, 4) == 0.0


# --- training, checkpoints, resume -----------------------------------------------------------


def _rows(path):
    with open(path, newline="") as f:
        return [{k: v for k, v in r.items() if k != "wall_s"} for r in csv.DictReader(f)]


def test_short_training_beats_random(tmp_path):
    train(Corridor, 3_000, tmp_path / "run", SMALL, checkpoint_every=1_000, progress=False)
    trained = evaluate(tmp_path / "run" / "policy.pt", Corridor, minutes=1.0, repeats=3)
    # A random walk on the corridor: mostly crashes (three steps left) before five right.
    rng = np.random.default_rng(0)
    env = Corridor()
    env.reset(seed=0)
    goals = crashes = 0
    for _ in range(900):
        _, _, term, trunc, info = env.step(int(rng.integers(3)))
        goals += info["goal_reached"]
        crashes += info["collision"]
        if term or trunc:
            env.reset(seed=int(rng.integers(1000)))
    assert trained["median_success"] > success_rate(goals, crashes) + 0.3
    assert trained["median_success"] > 0.9


class Crash(Exception):
    pass


def _crash_at(n):
    def on_step(s):
        if s["step"] == n:
            raise Crash

    return on_step


def test_resume_equals_uninterrupted(tmp_path):
    """A run that dies at step 1,100 (after checkpoints near 400 and 800), resumed, produces
    exactly the metrics and weights of the run that never stopped."""
    full, part = tmp_path / "full", tmp_path / "part"
    train(Corridor, 2_400, full, SMALL, checkpoint_every=400, progress=False)
    with pytest.raises(Crash):
        train(Corridor, 2_400, part, SMALL, checkpoint_every=400, progress=False, on_step=_crash_at(1_100))
    assert 400 <= int(load_checkpoint(part / CHECKPOINT_NAME)["counters"]["step"]) < 1_100
    train(Corridor, 2_400, part, SMALL, checkpoint_every=400, resume=True, progress=False)
    assert _rows(full / "metrics.csv") == _rows(part / "metrics.csv")
    a = load_checkpoint(full / CHECKPOINT_NAME)["agent"]["online"]
    b = load_checkpoint(part / CHECKPOINT_NAME)["agent"]["online"]
    for k in a:
        assert torch.equal(a[k], b[k])


def test_resume_rejects_other_config_and_corrupt_files(tmp_path):
    run = tmp_path / "run"
    train(Corridor, 300, run, SMALL, checkpoint_every=100, progress=False)
    with pytest.raises(ValueError, match="different config"):
        train(Corridor, 600, run, DDQNConfig(hidden=(8,)), resume=True, progress=False)
    (run / CHECKPOINT_NAME).write_bytes(b"not a checkpoint")
    with pytest.raises(ValueError, match="corrupt|not an hsr"):
        train(Corridor, 600, run, SMALL, resume=True, progress=False)


SCRIPT = textwrap.dedent(
    """
    import sys
    sys.path.insert(0, {tests!r})
    from test_rl import Corridor, SMALL
    from hsr.rl import train
    train(Corridor, {steps}, {out!r}, SMALL, checkpoint_every=300, progress=False,
          resume=True, on_step=lambda s: __import__("time").sleep({delay}))
    """
)


def test_sigkill_then_resume(tmp_path):
    """Kill a training process mid-run (SIGKILL: no cleanup), resume: the same metrics as an
    uninterrupted run, and the checkpoint on disk was never half-written."""
    full, killed = tmp_path / "full", tmp_path / "killed"
    train(Corridor, 1_800, full, SMALL, checkpoint_every=300, progress=False)
    code = SCRIPT.format(tests=str(Path(__file__).parent), steps=1_800, out=str(killed), delay=0.002)
    proc = subprocess.Popen([sys.executable, "-c", code])
    # train() writes a checkpoint at step 0 at once: wait for a real one (step > 0), so the
    # kill interrupts a run with counters, replay and weights to resume, not a fresh start.
    deadline = time.monotonic() + 300  # a loaded machine starts python slowly
    while time.monotonic() < deadline and proc.poll() is None:
        ckpt = killed / CHECKPOINT_NAME
        if ckpt.exists() and int(load_checkpoint(ckpt)["counters"]["step"]) > 0:
            break
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    blob = load_checkpoint(killed / CHECKPOINT_NAME)  # readable: atomic writes
    step_at_kill = int(blob["counters"]["step"])
    assert 0 < step_at_kill < 1_800
    assert len(blob["replay"]["actions"]) == step_at_kill  # the replay it resumes from
    code = SCRIPT.format(tests=str(Path(__file__).parent), steps=1_800, out=str(killed), delay=0.0)
    subprocess.run([sys.executable, "-c", code], check=True)
    assert _rows(full / "metrics.csv") == _rows(killed / "metrics.csv")
    a = load_checkpoint(full / CHECKPOINT_NAME)["agent"]
    b = load_checkpoint(killed / CHECKPOINT_NAME)["agent"]
    assert a["updates"] == b["updates"]
    for k in a["online"]:
        assert torch.equal(a["online"][k], b["online"][k])


# --- policy files and evaluation ---------------------------------------------------------------


def test_policy_roundtrip_and_mismatch(tmp_path):
    agent = DDQNAgent(3, 3, SMALL)
    path = save_policy(tmp_path / "p.pt", agent, "corridor-v1", {"sensor": "test"})
    loaded, meta = load_policy(path, 3, 3, "corridor-v1")
    assert meta == {"sensor": "test"}
    x = np.array([0.1, -0.2, 0.3], np.float32)
    np.testing.assert_array_equal(loaded.q_values(x), agent.q_values(x))
    with pytest.raises(ValueError, match="expects observations"):
        load_policy(path, 26, 3, "hsr-nav-v1")
    with pytest.raises(ValueError, match="actions"):
        load_policy(path, 3, 5, "corridor-v1")
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"\x00garbage")
    with pytest.raises(ValueError, match="not a readable"):
        load_policy(bad, 3, 3, "corridor-v1")
    with pytest.raises(FileNotFoundError, match="neither a file"):
        load_policy(tmp_path / "missing.pt", 3, 3, "corridor-v1")


class Scripted(gym.Env):
    """Reaches a goal on every 3rd step and crashes on every 7th: known counts."""

    observation_layout = "corridor-v1"

    def __init__(self):
        self.observation_space = spaces.Box(-1.0, 1.0, (3,), np.float32)
        self.action_space = spaces.Discrete(3)
        self.t = 0

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return np.zeros(3, np.float32), {"goal_index": 0}

    def step(self, a):
        self.t += 1
        goal, crash = self.t % 3 == 0, self.t % 7 == 0 and self.t % 3 != 0
        return np.zeros(3, np.float32), 0.0, crash, False, {"goal_reached": goal, "collision": crash}


def test_evaluation_protocol_counts(tmp_path):
    path = save_policy(tmp_path / "p.pt", DDQNAgent(3, 3, SMALL), "corridor-v1", {})
    env = Scripted()
    # 1 minute = 300 steps of 0.2 s per repeat; the scripted env keeps its step counter, so
    # repeat k covers steps 300k+1 .. 300(k+1).
    report = evaluate(path, lambda: env, minutes=1.0, repeats=3)
    expect = []
    for k in range(3):
        t = np.arange(300 * k + 1, 300 * (k + 1) + 1)
        g = int((t % 3 == 0).sum())
        c = int(((t % 7 == 0) & (t % 3 != 0)).sum())
        expect.append(g / (g + c))
        assert report["repeats"][k]["goals"] == g and report["repeats"][k]["collisions"] == c
    assert report["median_success"] == pytest.approx(float(np.median(expect)))
    assert all(r["steps"] == 300 for r in report["repeats"])


def test_finetune_changes_weights_only_in_the_run(tmp_path):
    """Fine-tuning learns online on the schedule of start_finetuning (first gradient step
    once one batch is in, then replay_ratio per step): the agent that drove ends with those
    updates and weights other than the file's, and the file itself is untouched."""
    from hsr.rl.agent import updates_due
    from hsr.rl.policy import load_policy_file

    cfg = dataclasses.replace(SMALL, replay_ratio=0.5)
    path = save_policy(tmp_path / "p.pt", DDQNAgent(3, 3, cfg), "corridor-v1", {})
    before = load_policy_file(path)["weights"]
    seen = []

    def on_step(s):
        seen.append((s["step"], s["agent"]))

    report = evaluate(path, Corridor, minutes=0.5, repeats=1, finetune=True, on_step=on_step)
    after = load_policy_file(path)["weights"]
    assert report["finetune"] is True
    steps = 150  # 0.5 simulated minutes of 0.2 s steps
    assert [t for t, _ in seen] == list(range(steps))
    agent = seen[-1][1]
    assert all(a is agent for _, a in seen)  # one agent drove the whole repeat
    # by hand: learning_starts = batch_size = 16; at step n (1-based) floor((n - 16 + 1) / 2)
    # updates are owed, 0 before step 16: after 150 steps floor(135 / 2) = 67
    assert updates_due(steps, cfg.batch_size, cfg.replay_ratio) == 67
    assert agent.updates == 67
    tuned = agent.online.state_dict()
    assert any(not torch.equal(before[k], tuned[k]) for k in before)  # it learned
    for k in before:  # the file itself is untouched
        assert torch.equal(before[k], after[k])


def test_training_on_the_empty_arena_beats_random(tmp_path):
    """The real environment (laser, walls only): a small network trained for 6,000 steps
    (about 10 s here) against uniformly random actions, same protocol and seeds."""
    from hsr.sim import NavEnv, World

    cfg = DDQNConfig(hidden=(64, 64), learning_starts=500, eps_decay_steps=4_000, target_every=500, lr=1e-3, seed=1)

    def make():
        return NavEnv(sensor="laser", world=World.empty())

    train(make, 6_000, tmp_path / "run", cfg, checkpoint_every=10**9, progress=False)
    trained = evaluate(tmp_path / "run" / "policy.pt", make, minutes=2.0, repeats=3)
    env = make()
    env.reset(seed=5)
    rng = np.random.default_rng(0)
    goals = crashes = 0
    for _ in range(1_800):
        _, _, term, trunc, info = env.step(int(rng.integers(5)))
        goals += info["goal_reached"]
        crashes += info["collision"]
        if term or trunc:
            env.reset()
    env.close()
    assert trained["median_success"] >= success_rate(goals, crashes) + 0.4


def test_shipped_policies_load_and_drive():
    """The package ships at least the laser and camera90 policies; each loads by name into
    the environment of its own sensor and of another one, and drives (a short protocol run)."""
    from hsr.rl import shipped_policies
    from hsr.rl.policy import load_policy_file
    from hsr.sim import NavEnv

    shipped = shipped_policies()
    assert {"laser", "camera90"} <= set(shipped)
    for name in ("laser", "camera90"):
        blob = load_policy_file(name)
        assert blob["meta"]["sensor"] == name
        for sensor in (name, "camera120"):
            report = evaluate(name, lambda sensor=sensor: NavEnv(sensor=sensor), minutes=0.5, repeats=1)
            r = report["repeats"][0]
            assert r["steps"] == 150


def _random_protocol(make_env, steps, repeats, seed=0):
    """evaluate()'s protocol (each repeat's episodes reset with the same seeds) driven by
    uniformly random actions: (goals, collisions) per repeat."""
    from references import stream_eval_seed

    out = []
    rng = np.random.default_rng(seed)
    for rep in range(repeats):
        env = make_env()
        env.reset(seed=stream_eval_seed("eval", seed, rep, 0))
        goals = crashes = episodes = 0
        for _ in range(steps):
            _, _, term, trunc, info = env.step(int(rng.integers(env.action_space.n)))
            goals += bool(info.get("goal_reached"))
            crashes += bool(info.get("collision"))
            if term or trunc:
                episodes += 1
                env.reset(seed=stream_eval_seed("eval", seed, rep, episodes))
        env.close()
        out.append((goals, crashes))
    return out


@pytest.mark.parametrize("name", ["laser", "camera90"])
def test_shipped_policies_beat_random_and_untrained(tmp_path, name):
    """Each shipped policy, on its own sensor, is a trained one: over 3 repeats of one
    simulated minute it reaches goals far more reliably than random actions on the same
    seeds and than an untrained network of the same shape loaded the same way."""
    from hsr.rl.policy import load_policy_file
    from hsr.sim import NavEnv

    def make():
        return NavEnv(sensor=name)

    blob = load_policy_file(name)
    trained = evaluate(name, make, minutes=1.0, repeats=3)
    assert all(r["steps"] == 300 for r in trained["repeats"])
    torch.manual_seed(0)
    fresh = DDQNAgent(blob["obs_dim"], blob["n_actions"], DDQNConfig.from_dict(blob["config"]))
    untrained_path = save_policy(tmp_path / "untrained.pt", fresh, blob["observation_layout"], blob["meta"])
    untrained = evaluate(untrained_path, make, minutes=1.0, repeats=3)
    rand = _random_protocol(make, 300, 3)
    rand_success = float(np.median([success_rate(g, c) for g, c in rand]))
    trained_goals = sum(r["goals"] for r in trained["repeats"])
    assert trained["median_success"] >= 0.75
    assert trained["median_success"] >= rand_success + 0.5
    assert trained["median_success"] >= untrained["median_success"] + 0.5
    assert trained_goals >= 6  # at least 2 goals a minute: it drives, not just survives
    assert trained_goals >= 3 * sum(g for g, _ in rand) + 3
    assert trained_goals >= 3 * sum(r["goals"] for r in untrained["repeats"]) + 3
