"""The paper's evaluation protocol: run a policy for a stretch of simulated time, count.

For each repeat: a fresh copy of the policy drives the robot for ``minutes`` of simulated
time (5 min = 1,500 steps of 0.2 s); a collision or the 500-step episode limit resets the
robot to the start and the count goes on. Success rate = goals / (goals + collisions) (0 when
neither happened). With ``finetune`` the agent keeps learning online, epsilon-greedy at the
config's eps_end (the paper's Tests 3 and 5). The result holds every repeat and the median.
"""

from __future__ import annotations

import statistics
from collections.abc import Callable

import numpy as np

from hsr.rl.policy import load_policy
from hsr.rl.nstep import NStepWriter
from hsr.rl.replay import ReplayBuffer
from hsr.rl.train import episode_seed, observation_layout


def success_rate(goals: int, collisions: int) -> float:
    """goals / (goals + collisions); 0.0 when the robot neither reached a goal nor crashed."""
    return goals / (goals + collisions) if goals + collisions else 0.0


def evaluate(
    policy,
    make_env: Callable[[], object],
    minutes: float = 5.0,
    repeats: int = 5,
    finetune: bool = False,
    seed: int = 0,
    on_step: Callable[[dict], None] | None = None,
    first_repeat: int = 0,
) -> dict:
    """Run ``policy`` (a file, a shipped name or an agent) on ``make_env()``: ``repeats``
    repeats of ``minutes`` simulated minutes each, fine-tuning online when ``finetune``.

    Repeat ``r`` depends only on (policy, env, minutes, finetune, seed, r): ``first_repeat``
    runs repeats ``first_repeat .. first_repeat + repeats - 1`` alone, with the results those
    repeats have in one longer call (a job runner spreads repeats over workers this way)."""
    if minutes <= 0 or repeats < 1:
        raise ValueError("minutes must be > 0 and repeats >= 1")
    if int(first_repeat) != first_repeat or first_repeat < 0:
        raise ValueError(f"first_repeat must be an integer >= 0, got {first_repeat!r}")
    env = make_env()
    dt = float(getattr(getattr(env.unwrapped, "robot", None), "dt", 0.2))
    steps = int(round(minutes * 60.0 / dt))
    obs_dim, n_actions = int(env.observation_space.shape[0]), int(env.action_space.n)
    layout = observation_layout(env)
    results = []
    for rep in range(int(first_repeat), int(first_repeat) + repeats):
        agent, meta = load_policy(policy, obs_dim, n_actions, layout)
        cfg = agent.config
        rng = np.random.default_rng([seed, rep])
        replay = ReplayBuffer(cfg.buffer_size, obs_dim) if finetune else None
        writer = NStepWriter(replay, cfg.n_step, cfg.gamma) if finetune else None
        goals = collisions = episodes = 0
        obs, info = env.reset(seed=episode_seed(seed * 7919 + rep, 0))
        for t in range(steps):
            eps = cfg.eps_end if finetune else 0.0
            action = agent.act(obs, eps, rng)
            next_obs, reward, terminated, truncated, info = env.step(action)
            goals += bool(info.get("goal_reached"))
            collisions += bool(info.get("collision"))
            if finetune:
                writer.add(obs, action, reward * cfg.reward_scale, next_obs, terminated, truncated)
                if len(replay) >= cfg.batch_size:
                    agent.update(replay.sample(cfg.batch_size, rng))
                if cfg.target_update == "hard" and (t + 1) % cfg.target_every == 0:
                    agent.sync_target()
            if on_step is not None:
                on_step({"repeat": rep, "step": t, "obs": next_obs, "action": action, "reward": reward,
                         "info": info, "agent": agent, "goals": goals, "collisions": collisions})
            obs = next_obs
            if terminated or truncated:
                episodes += 1
                obs, info = env.reset(seed=episode_seed(seed * 7919 + rep, episodes))
        results.append({"repeat": rep, "goals": goals, "collisions": collisions,
                        "success": success_rate(goals, collisions), "steps": steps})
    env.close()
    return {
        "policy": str(policy),
        "minutes": minutes,
        "finetune": finetune,
        "repeats": results,
        "median_success": statistics.median(r["success"] for r in results),
    }
