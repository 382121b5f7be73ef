"""Training loop: epsilon-greedy Double DQN with replay, checkpoints and resume.

Checkpoints are taken at episode ends (the first one after every ``checkpoint_every`` steps,
and at the end), written atomically, and hold everything the next episodes depend on: both
networks, the optimizer, the replay buffer, the RNG states and the counters. Each episode's
environment is reset with a seed derived from (config.seed, episode index), so a run resumed
after a crash, even a SIGKILL, repeats exactly what the uninterrupted run would have done;
at most the steps since the last checkpoint are redone. (Extending a run that finished, with
a larger ``total_steps``, starts a new episode where the finished run had cut its last one.)
"""

from __future__ import annotations

import csv
import os
import random
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from hsr._io import atomic_write
from hsr.rl.agent import DDQNAgent
from hsr.rl.config import DDQNConfig
from hsr.rl.policy import load_versioned, save_policy, save_versioned
from hsr.rl.nstep import NStepWriter
from hsr.rl.replay import ReplayBuffer

CHECKPOINT_FORMAT = "hsr-checkpoint"
CHECKPOINT_VERSION = 2
CHECKPOINT_NAME = "checkpoint.pt"
POLICY_NAME = "policy.pt"
METRICS_NAME = "metrics.csv"


def observation_layout(env) -> str:
    """A name for the observation the environment produces (policies are checked against it)."""
    u = getattr(env, "unwrapped", env)
    layout = getattr(u, "observation_layout", None)
    return str(layout) if layout else f"box{env.observation_space.shape[0]}"


def episode_seed(seed: int, episode: int) -> int:
    """The environment seed of an episode: fixed by the run's seed and the episode index."""
    return (int(seed) * 1_000_003 + int(episode)) % (2**31)


@dataclass
class TrainResult:
    steps: int
    episodes: int
    wall_s: float
    out_dir: Path


def _metric_fields(n_goals: int) -> list[str]:
    base = ["episode", "step", "return", "length", "goals", "collisions", "epsilon", "loss", "wall_s"]
    return base + [f"goal{k}_success" for k in range(n_goals)] + [f"goal{k}_collision" for k in range(n_goals)]


def _rng_state(rng: np.random.Generator) -> dict:
    return {
        "numpy": rng.bit_generator.state,
        "python": random.getstate(),
        "torch": torch.get_rng_state(),
    }


def _set_rng_state(rng: np.random.Generator, state: dict) -> None:
    rng.bit_generator.state = state["numpy"]
    random.setstate(state["python"])
    torch.set_rng_state(state["torch"])


def save_checkpoint(path: Path, agent: DDQNAgent, replay: ReplayBuffer, rng, counters: dict, meta: dict) -> None:
    """Checksummed, atomic; refused (ValueError) when the agent holds non-finite values."""
    rb = replay.state_dict()
    contents = {
        "config": agent.config.to_dict(),
        "meta": meta,
        "counters": counters,
        "agent": agent.state_dict(),
        "replay": {k: (torch.from_numpy(v) if isinstance(v, np.ndarray) else v) for k, v in rb.items()},
        "rng": _rng_state(rng),
    }
    save_versioned(path, CHECKPOINT_FORMAT, CHECKPOINT_VERSION, contents, "checkpoint", finite=("agent",))


#: what a checkpoint must hold (the nested keys are checked by load_checkpoint)
_CHECKPOINT_KEYS = {"config": dict, "meta": dict, "counters": dict, "agent": dict, "replay": dict, "rng": dict}


def load_checkpoint(path: Path) -> dict:
    """The contents of a checkpoint; ValueError naming the file and what is wrong with it
    (unreadable, checksum, a missing part, non-finite weights)."""
    blob = load_versioned(path, CHECKPOINT_FORMAT, CHECKPOINT_VERSION, "checkpoint",
                          required=_CHECKPOINT_KEYS, finite=("agent",))
    for part, keys in (("counters", ("step", "episode", "wall_s")), ("rng", ("numpy", "python", "torch")),
                       ("agent", ("online", "target", "optimizer", "updates")),
                       ("replay", ("capacity", "obs_dim", "obs", "next_obs", "actions", "rewards",
                                   "terminated", "discounts"))):
        missing = [k for k in keys if k not in blob[part]]
        if missing:
            raise ValueError(f"{path}: checkpoint's {part!r} has no {', '.join(map(repr, missing))}")
    return blob


def _truncate_metrics(path: Path, fields: list[str], episodes: int) -> None:
    """Keep the header and the rows of episodes before ``episodes`` (work after the last
    checkpoint is redone and must not be counted twice)."""
    rows = []
    if path.exists():
        with open(path, newline="") as f:
            rows = [r for r in csv.DictReader(f) if int(r["episode"]) < episodes]

    def write(tmp: str) -> None:
        with open(tmp, "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=fields)
            w.writeheader()
            w.writerows(rows)

    atomic_write(path, write)


def train(
    make_env: Callable[[], object],
    total_steps: int,
    out_dir: str | os.PathLike,
    config: DDQNConfig | None = None,
    checkpoint_every: int = 10_000,
    resume: bool = False,
    progress: bool = True,
    meta: dict | None = None,
    on_step: Callable[[dict], None] | None = None,
) -> TrainResult:
    """Train a DDQN on ``make_env()`` for ``total_steps`` environment steps into ``out_dir``.

    Writes ``metrics.csv`` (one row per episode), ``checkpoint.pt`` and ``policy.pt``. With
    ``resume``, continues from ``checkpoint.pt`` (its config wins; a different one given here
    is an error). ``on_step`` receives a dict per step (for recordings).
    """
    if total_steps < 1:
        raise ValueError("total_steps must be >= 1")
    if checkpoint_every < 1:
        raise ValueError("checkpoint_every must be >= 1")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    ckpt_path, metrics_path = out / CHECKPOINT_NAME, out / METRICS_NAME
    meta = dict(meta or {})

    blob = None
    if resume and ckpt_path.exists():
        blob = load_checkpoint(ckpt_path)
        saved = DDQNConfig.from_dict(blob["config"])
        if config is not None and config != saved:
            raise ValueError(f"--resume: the checkpoint in {out} was trained with a different config")
        config = saved
    config = config or DDQNConfig()

    env = make_env()
    obs_dim, n_actions = int(env.observation_space.shape[0]), int(env.action_space.n)
    layout = observation_layout(env)
    n_goals = len(getattr(getattr(env, "unwrapped", env), "world").goals) if hasattr(
        getattr(env, "unwrapped", env), "world") else 16
    fields = _metric_fields(n_goals)

    random.seed(config.seed)
    torch.manual_seed(config.seed)
    rng = np.random.default_rng(config.seed)
    agent = DDQNAgent(obs_dim, n_actions, config)
    replay = ReplayBuffer(config.buffer_size, obs_dim)
    nstep = NStepWriter(replay, config.n_step, config.gamma)
    step = episode = 0
    wall_before = 0.0
    if blob is not None:
        if int(blob["meta"].get("obs_dim", obs_dim)) != obs_dim or blob["meta"].get("observation_layout", layout) != layout:
            raise ValueError(f"checkpoint {ckpt_path} was made for another observation layout")
        agent.load_state_dict(blob["agent"])
        replay.load_state_dict({k: (v.numpy() if torch.is_tensor(v) else v) for k, v in blob["replay"].items()})
        _set_rng_state(rng, blob["rng"])
        step, episode = int(blob["counters"]["step"]), int(blob["counters"]["episode"])
        wall_before = float(blob["counters"]["wall_s"])
    _truncate_metrics(metrics_path, fields, episode)
    meta.update(obs_dim=obs_dim, observation_layout=layout)

    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=total_steps, initial=step, unit="step", dynamic_ncols=True, smoothing=0.05)
    recent = deque(maxlen=20)  # (goals, collisions) of recent episodes
    start = time.perf_counter()
    last_ckpt = step

    def checkpoint() -> None:
        counters = {"step": step, "episode": episode, "wall_s": wall_before + time.perf_counter() - start}
        save_checkpoint(ckpt_path, agent, replay, rng, counters, meta)
        save_policy(out / POLICY_NAME, agent, layout, {**meta, "steps": step})

    with open(metrics_path, "a", newline="") as mf:
        writer = csv.DictWriter(mf, fieldnames=fields)
        while step < total_steps:
            obs, info = env.reset(seed=episode_seed(config.seed, episode))
            pursued = int(info.get("goal_index", 0))
            ep_return, ep_len, losses = 0.0, 0, []
            succ, coll = np.zeros(n_goals, int), np.zeros(n_goals, int)
            while True:
                eps = config.epsilon(step)
                action = agent.act(obs, eps, rng)
                next_obs, reward, terminated, truncated, info = env.step(action)
                cut = truncated or step + 1 >= total_steps
                nstep.add(obs, action, reward * config.reward_scale, next_obs, terminated, cut)
                step += 1
                ep_len += 1
                ep_return += float(reward)
                if info.get("goal_reached"):
                    succ[pursued] += 1
                if info.get("collision"):
                    coll[pursued] += 1
                pursued = int(info.get("goal_index", pursued))
                loss = None
                if step >= config.learning_starts and step % config.train_every == 0:
                    loss = agent.update(replay.sample(config.batch_size, rng))
                    losses.append(loss)
                if config.target_update == "hard" and step % config.target_every == 0:
                    agent.sync_target()
                if on_step is not None:
                    on_step({"step": step, "episode": episode, "obs": next_obs, "action": action,
                             "reward": reward, "epsilon": eps, "loss": loss, "info": info, "agent": agent})
                obs = next_obs
                if bar is not None:
                    bar.update(1)
                if terminated or truncated or step >= total_steps:
                    break
            row = {
                "episode": episode, "step": step, "return": round(ep_return, 4), "length": ep_len,
                "goals": int(succ.sum()), "collisions": int(coll.sum()), "epsilon": round(eps, 4),
                "loss": round(float(np.mean(losses)), 6) if losses else "",
                "wall_s": round(wall_before + time.perf_counter() - start, 2),
            }
            row.update({f"goal{k}_success": int(succ[k]) for k in range(n_goals)})
            row.update({f"goal{k}_collision": int(coll[k]) for k in range(n_goals)})
            writer.writerow(row)
            mf.flush()
            episode += 1
            recent.append((int(succ.sum()), int(coll.sum())))
            if bar is not None:
                g, c = sum(r[0] for r in recent), sum(r[1] for r in recent)
                bar.set_postfix(eps=f"{eps:.2f}", success=f"{g / max(1, g + c):.0%}", goals=g, collisions=c)
            if step - last_ckpt >= checkpoint_every or step >= total_steps:
                checkpoint()
                last_ckpt = step
    if bar is not None:
        bar.close()
    close = getattr(env, "close", None)
    if close:
        close()
    return TrainResult(step, episode, wall_before + time.perf_counter() - start, out)
