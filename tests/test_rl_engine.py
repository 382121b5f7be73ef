"""The vectorized engine: N environments, the replay ratio, determinism, resume, batched
evaluation, and the run-folder safety of ``train`` / ``hsr train``."""

from __future__ import annotations

import csv
import signal
import subprocess
import sys
import textwrap
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch
from hsr.rl import DDQNAgent, DDQNConfig, ReplayBuffer, evaluate, success_rate, train
from hsr.rl.agent import ACT_BLOCK
from hsr.rl.config import RECIPES
from hsr.rl.train import CHECKPOINT_NAME, load_checkpoint

sys.path.insert(0, str(Path(__file__).parent))
from references import stream_eval_seed  # noqa: E402
from test_rl import SMALL, Corridor  # noqa: E402

VEC = replace(SMALL, n_envs=3, replay_ratio=0.5, batch_size=32)


def _rows(path):
    with open(path, newline="") as f:
        return [{k: v for k, v in r.items() if k != "wall_s"} for r in csv.DictReader(f)]


def _weights(run):
    return load_checkpoint(run / CHECKPOINT_NAME)["agent"]["online"]


def _same_weights(a, b):
    return all(torch.equal(a[k], b[k]) for k in a)


# --- the schedule ----------------------------------------------------------------------------


class _Counting(DDQNAgent):
    """Records the environment step count at every gradient step and target copy."""

    def __init__(self, *a, **kw):
        super().__init__(*a, **kw)
        self.now, self.update_steps, self.sync_steps = 0, [], []

    def update(self, batch):
        self.update_steps.append(self.now)
        return super().update(batch)

    def sync_target(self):
        self.sync_steps.append(self.now)
        super().sync_target()


@pytest.mark.parametrize("ratio,n", [(1.0, 1), (0.25, 1), (0.25, 4), (2.0, 3), (0.1, 7)])
def test_replay_ratio_schedule(ratio, n):
    """After each batch of n environment steps the agent has taken floor(ratio * steps since
    learning_starts, counting it) gradient steps, and copied the target after every batch that
    passed a multiple of target_every (counted here by brute force over the steps)."""
    cfg = DDQNConfig(hidden=(8,), learning_starts=10, replay_ratio=ratio, target_every=6, batch_size=4)
    agent = _Counting(2, 3, cfg)
    rb = ReplayBuffer(100, 2)
    for i in range(20):
        rb.add([i, 0], 0, 0.0, [i, 1], False, 0.9)
    rng = np.random.default_rng(0)
    syncs = 0
    for steps in range(n, 120, n):
        agent.now = steps
        agent.learn(rb, steps, rng, steps_before=steps - n)
        if any(s % 6 == 0 for s in range(steps - n + 1, steps + 1)):
            syncs += 1
            for a, b in zip(agent.online.parameters(), agent.target.parameters()):
                assert torch.equal(a, b)
        # brute force: step s owes a fraction `ratio` of an update from s = learning_starts on
        owed = sum(ratio for s in range(10, steps + 1))
        assert len(agent.update_steps) == int(np.floor(owed + 1e-9))
        assert agent.updates == len(agent.update_steps)
        assert len(agent.sync_steps) == syncs
    if ratio == 1.0 and n == 1:  # the paper's schedule: one update per step from learning_starts
        assert agent.update_steps == list(range(10, 120))


def test_finetuning_learns_from_the_first_batch():
    """A loaded policy fine-tuned online starts learning once one batch of steps is in, not
    after learning_starts (5 minutes are only 1,500 steps), then follows the replay ratio."""
    cfg = DDQNConfig(hidden=(8,), learning_starts=1_000, replay_ratio=0.5, batch_size=16, target_every=10**6)
    agent = _Counting(2, 3, cfg)
    agent.start_finetuning()
    rb = ReplayBuffer(100, 2)
    rng = np.random.default_rng(0)
    for steps in range(1, 41):
        rb.add([steps, 0], 0, 0.0, [steps, 1], False, 0.9)
        agent.now = steps
        agent.learn(rb, steps, rng)
    # from step 16 on, one update per 2 steps: at 17, 19, ..., 39 (16 + 1 steps counted at 17)
    assert agent.update_steps == list(range(17, 41, 2))


def test_train_every_is_a_legacy_alias():
    assert DDQNConfig(train_every=4).replay_ratio == 0.25
    assert DDQNConfig.from_dict({"train_every": 1}).replay_ratio == 1.0
    assert "train_every" not in DDQNConfig().to_dict()
    with pytest.raises(ValueError, match="replay_ratio"):
        DDQNConfig(replay_ratio=0.0)
    with pytest.raises(ValueError, match="n_envs"):
        DDQNConfig(n_envs=0)


def test_recipes_are_valid_configs():
    assert {"reproduce-v1", "fast"} <= set(RECIPES)
    v1 = DDQNConfig.from_dict({**DDQNConfig().to_dict(), **RECIPES["reproduce-v1"]})
    assert v1.n_envs == 1 and v1.replay_ratio == 1.0 and v1.batch_size == 64
    fast = DDQNConfig.from_dict({**DDQNConfig().to_dict(), **RECIPES["fast"]})
    assert fast.n_envs > 1


def test_batched_act_equals_one_at_a_time():
    """One forward pass for N observations picks what N single calls pick (the network's
    last bits must not depend on the batch size)."""
    agent = DDQNAgent(26, 5, DDQNConfig(hidden=(256, 256)))
    obs = np.random.default_rng(1).normal(size=(37, 26)).astype(np.float32)
    single = np.array([agent.q_values(o) for o in obs])
    np.testing.assert_array_equal(agent.q_values(obs), single)
    np.testing.assert_array_equal(agent.act(obs, 0.0, None), single.argmax(axis=1))
    # and the values are the network's, computed independently
    with torch.no_grad():
        ref = agent.online(torch.from_numpy(obs)).numpy()
    np.testing.assert_allclose(single, ref, rtol=1e-5, atol=1e-6)
    # bit for bit what the network module gives on the same padded block (acting bypasses
    # nn.Module's call overhead with the same kernels: the results must not move)
    for o in obs[:5]:
        block = np.zeros((ACT_BLOCK, 26), np.float32)
        block[0] = o
        with torch.no_grad():
            np.testing.assert_array_equal(agent.q_values(o), agent.online(torch.from_numpy(block))[0].numpy())


# --- training on N environments ----------------------------------------------------------------


def test_vectorized_training_learns(tmp_path):
    train(Corridor, 3_000, tmp_path / "run", VEC, checkpoint_every=1_000, progress=False)
    rows = _rows(tmp_path / "run" / "metrics.csv")
    assert int(rows[-1]["step"]) <= 3_000 and max(int(r["step"]) for r in rows) == 3_000
    assert sorted(int(r["episode"]) for r in rows) == list(range(len(rows)))  # each episode once
    trained = evaluate(tmp_path / "run" / "policy.pt", Corridor, minutes=1.0, repeats=3)
    assert trained["median_success"] > 0.9


def test_same_seed_and_n_same_run(tmp_path):
    a, b, c = tmp_path / "a", tmp_path / "b", tmp_path / "c"
    train(Corridor, 1_200, a, VEC, checkpoint_every=10**9, progress=False)
    train(Corridor, 1_200, b, VEC, checkpoint_every=10**9, progress=False)
    assert _rows(a / "metrics.csv") == _rows(b / "metrics.csv")
    assert _same_weights(_weights(a), _weights(b))
    train(Corridor, 1_200, c, replace(VEC, seed=4), checkpoint_every=10**9, progress=False)
    assert not _same_weights(_weights(a), _weights(c))


class Crash(Exception):
    pass


def test_vectorized_resume_equals_uninterrupted(tmp_path):
    """N = 3: the run dies mid-episode in every lane; resumed, it equals the run that never
    stopped (metrics rows and weights), total not a multiple of N included."""
    full, part = tmp_path / "full", tmp_path / "part"
    train(Corridor, 2_401, full, VEC, checkpoint_every=400, progress=False)

    def crash(s):
        if s["step"] == 1_100:
            raise Crash

    with pytest.raises(Crash):
        train(Corridor, 2_401, part, VEC, checkpoint_every=400, progress=False, on_step=crash)
    ck = load_checkpoint(part / CHECKPOINT_NAME)
    assert 400 <= int(ck["counters"]["step"]) < 1_100
    assert any(h for h in ck["lanes"]["rollout"]["history"])  # checkpointed mid-episode
    res = train(Corridor, 2_401, part, VEC, checkpoint_every=400, resume=True, progress=False)
    assert res.steps == 2_401
    assert _rows(full / "metrics.csv") == _rows(part / "metrics.csv")
    assert _same_weights(_weights(full), _weights(part))


SCRIPT = textwrap.dedent(
    """
    import sys
    sys.path.insert(0, {tests!r})
    from test_rl_engine import VEC
    from hsr.rl import train
    train(__import__("test_rl").Corridor, {steps}, {out!r}, VEC, checkpoint_every=300, progress=False,
          resume=True, on_step=lambda s: __import__("time").sleep({delay}))
    """
)


def test_vectorized_sigkill_then_resume(tmp_path):
    full, killed = tmp_path / "full", tmp_path / "killed"
    train(Corridor, 1_800, full, VEC, checkpoint_every=300, progress=False)
    code = SCRIPT.format(tests=str(Path(__file__).parent), steps=1_800, out=str(killed), delay=0.001)
    proc = subprocess.Popen([sys.executable, "-c", code])
    deadline = time.monotonic() + 300  # a loaded machine starts python slowly
    while time.monotonic() < deadline:
        if (killed / CHECKPOINT_NAME).exists() and int(
            load_checkpoint(killed / CHECKPOINT_NAME)["counters"]["step"]
        ) > 0:
            break
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert 0 < int(load_checkpoint(killed / CHECKPOINT_NAME)["counters"]["step"]) < 1_800
    code = SCRIPT.format(tests=str(Path(__file__).parent), steps=1_800, out=str(killed), delay=0.0)
    subprocess.run([sys.executable, "-c", code], check=True)
    assert _rows(full / "metrics.csv") == _rows(killed / "metrics.csv")
    assert _same_weights(_weights(full), _weights(killed))


# --- the run folder -----------------------------------------------------------------------------


def test_existing_run_is_not_overwritten(tmp_path):
    run = tmp_path / "run"
    train(Corridor, 200, run, SMALL, checkpoint_every=100, progress=False)
    before = (run / "metrics.csv").read_bytes()
    with pytest.raises(FileExistsError, match="--resume.*--force"):
        train(Corridor, 100, run, SMALL, progress=False)
    assert (run / "metrics.csv").read_bytes() == before
    train(Corridor, 100, run, SMALL, progress=False, overwrite=True)
    assert max(int(r["step"]) for r in _rows(run / "metrics.csv")) == 100


def test_resume_refusals(tmp_path):
    run = tmp_path / "run"
    train(Corridor, 200, run, SMALL, checkpoint_every=100, progress=False, meta={"sensor": "laser", "layout": "paper"})
    with pytest.raises(ValueError, match="sensor 'laser', not 'camera90'"):
        train(Corridor, 400, run, SMALL, resume=True, progress=False, meta={"sensor": "camera90", "layout": "paper"})
    # a changed reward is another run; absent means ROBOTIS's (a run made before the field)
    with pytest.raises(ValueError, match="reward .*distance_base"):
        train(
            Corridor,
            400,
            run,
            SMALL,
            resume=True,
            progress=False,
            meta={"sensor": "laser", "reward": {"distance_base": 1.0}},
        )
    flat = tmp_path / "flat"
    train(Corridor, 200, flat, SMALL, checkpoint_every=100, progress=False, meta={"reward": {"distance_base": 1.0}})
    with pytest.raises(ValueError, match="reward"):
        train(Corridor, 400, flat, SMALL, resume=True, progress=False, meta={})
    with pytest.raises(ValueError, match="layout"):
        train(Corridor, 400, run, SMALL, resume=True, progress=False, meta={"sensor": "laser", "layout": "aligned"})
    with pytest.raises(ValueError, match="lr=0.001, not 0.002"):
        train(Corridor, 400, run, replace(SMALL, lr=2e-3), resume=True, progress=False)
    with pytest.raises(ValueError, match="n_envs"):
        train(Corridor, 400, run, replace(SMALL, n_envs=2), resume=True, progress=False)
    (run / CHECKPOINT_NAME).unlink()
    rows = (run / "metrics.csv").read_bytes()
    with pytest.raises(ValueError, match="no checkpoint.pt"):
        train(Corridor, 400, run, SMALL, resume=True, progress=False)
    assert (run / "metrics.csv").read_bytes() == rows


def test_stale_temporary_checkpoint_is_removed(tmp_path):
    run = tmp_path / "run"
    train(Corridor, 200, run, SMALL, checkpoint_every=100, progress=False)
    stale = run / ".checkpoint.pt.abc123.tmp"
    stale.write_bytes(b"\0" * 1000)  # what a SIGKILL during torch.save leaves
    train(Corridor, 300, run, SMALL, resume=True, progress=False)
    assert not stale.exists()


# --- batched evaluation --------------------------------------------------------------------------


def _plain_repeat(agent, make_env, steps, seed, rep, purpose="eval"):
    """The protocol written out for one repeat, its episodes reset with ``purpose``'s seeds:
    the reference for the batched evaluation."""
    env = make_env()
    episodes = goals = collisions = 0
    obs, _ = env.reset(seed=stream_eval_seed(purpose, seed, rep, 0))
    for _ in range(steps):
        obs, _, term, trunc, info = env.step(int(np.argmax(agent.q_values(obs))))
        goals += bool(info["goal_reached"])
        collisions += bool(info["collision"])
        if term or trunc:
            episodes += 1
            obs, _ = env.reset(seed=stream_eval_seed(purpose, seed, rep, episodes))
    env.close()
    return goals, collisions


def test_batched_evaluation_equals_single_repeats():
    """Repeats stepping side by side give exactly what each gives alone (first_repeat), and
    what the protocol written out as a plain loop gives."""
    from hsr.rl.policy import load_policy
    from hsr.sim import NavEnv

    def make():
        return NavEnv(sensor="laser")

    together = evaluate("laser", make, minutes=1.0, repeats=3, seed=2)
    for r in range(3):
        alone = evaluate("laser", make, minutes=1.0, repeats=1, seed=2, first_repeat=r)
        assert alone["repeats"][0] == together["repeats"][r]
    env = make()
    agent, _ = load_policy("laser", env.observation_space.shape[0], env.action_space.n, env.observation_layout)
    env.close()
    g, c = _plain_repeat(agent, make, 300, 2, 1)
    assert (together["repeats"][1]["goals"], together["repeats"][1]["collisions"]) == (g, c)
    assert together["repeats"][1]["success"] == success_rate(g, c)
    assert together["median_success"] == float(np.median([r["success"] for r in together["repeats"]]))


class _Live:
    """A factory of laser NavEnvs that counts the environments made and alive (not closed)."""

    def __init__(self):
        self.made = self.alive = self.most = 0

    def __call__(self):
        from hsr.sim import NavEnv

        env = NavEnv(sensor="laser")
        close = env.close

        def counted_close():
            self.alive -= 1
            close()

        env.close = counted_close
        self.made, self.alive = self.made + 1, self.alive + 1
        self.most = max(self.most, self.alive)
        return env


def test_greedy_repeats_run_in_bounded_batches_with_the_same_results():
    """``hsr eval --repeats N`` keeps at most ``batch`` environments (each a simulator of about
    29 MB) alive whatever N: the repeats step ``batch`` at a time in reused environments, with
    bit for bit the results of stepping all N side by side (and of each repeat alone)."""
    from hsr.rl.evaluate import EVAL_BATCH

    results = {}
    for batch in (5, 2, 1):
        live = _Live()
        results[batch] = evaluate("laser", live, minutes=0.5, repeats=5, seed=1, batch=batch)["repeats"]
        assert live.most == live.made == batch and live.alive == 0
    assert results[2] == results[1] == results[5]
    assert len({(r["goals"], r["collisions"]) for r in results[5]}) > 1  # the repeats differ
    assert evaluate("laser", _Live(), minutes=0.5, repeats=1, seed=1, first_repeat=3)["repeats"] == [results[5][3]]
    live = _Live()
    evaluate("laser", live, minutes=0.01, repeats=EVAL_BATCH + 3)
    assert live.most == live.made == EVAL_BATCH <= 32 and live.alive == 0
    with pytest.raises(ValueError, match="batch"):
        evaluate("laser", _Live(), batch=0)


def test_evaluation_rejects_minutes_below_one_step():
    from hsr.sim import NavEnv

    with pytest.raises(ValueError, match="minutes"):
        evaluate("laser", lambda: NavEnv(sensor="laser"), minutes=0.0001)
    with pytest.raises(ValueError, match="minutes"):
        evaluate("laser", lambda: NavEnv(sensor="laser"), minutes=float("nan"))


# --- the CLI -------------------------------------------------------------------------------------


def _hsr(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "hsr.cli", *args], capture_output=True, text=True, cwd=cwd)


def test_cli_train_refuses_existing_out_and_mismatched_resume(tmp_path):
    out = tmp_path / "run"
    base = ["train", "--world", "empty", "--steps", "60", "--out", str(out), "--quiet"]
    assert _hsr(*base).returncode == 0
    before = (out / "metrics.csv").read_bytes()
    r = _hsr(*base)
    assert r.returncode == 2 and "--force" in r.stderr and "Traceback" not in r.stderr
    assert len([ln for ln in r.stderr.splitlines() if ln.startswith("hsr train")]) == 1
    assert (out / "metrics.csv").read_bytes() == before
    r = _hsr(*base[:4], "120", *base[5:], "--resume", "--sensor", "camera90")
    assert r.returncode == 2 and "sensor" in r.stderr and "camera90" in r.stderr
    r = _hsr(*base[:4], "120", *base[5:], "--resume", "--envs", "2")
    assert r.returncode == 2 and "n_envs" in r.stderr
    assert _hsr(*base, "--force", "--envs", "2").returncode == 0
    r = _hsr("eval", "--policy", "laser", "--minutes", "0.0001")
    assert r.returncode == 2 and "minutes" in r.stderr
    r = _hsr("train", "--steps", "10", "--out", str(tmp_path / "x"), "--envs", "2", "--rrd", str(tmp_path / "x.rrd"))
    assert r.returncode == 2 and "--envs 1" in r.stderr and not (tmp_path / "x").exists()
    r = _hsr("train", "--steps", "10", "--out", str(tmp_path / "x"), "--recipe", "nope")
    assert r.returncode == 2 and "--recipe" in r.stderr and "reproduce-v1" in r.stderr


def test_replay_sample_is_index_select_of_the_drawn_rows():
    """The sample is the rows the RNG draws (one ``integers`` call), as torch's index_select
    of the columns picks them: dtypes, contiguity and values."""
    rng = np.random.default_rng(2)
    rb = ReplayBuffer(50, 4)
    for i in range(70):  # wrapped around
        rb.add(rng.normal(size=4), i % 5, rng.normal(), rng.normal(size=4), i % 7 == 0, 0.99 ** (i % 3))
    got = rb.sample(33, np.random.default_rng(9))
    idx = torch.from_numpy(np.random.default_rng(9).integers(0, 50, size=33))
    columns = (rb.obs, rb.actions, rb.rewards, rb.next_obs, rb.terminated, rb.discounts)
    for g, c in zip(got, columns):
        ref = torch.from_numpy(c).index_select(0, idx)
        assert g.dtype == ref.dtype and g.is_contiguous() and torch.equal(g, ref)
