"""The paper's evaluation protocol: run a policy for a stretch of simulated time, count.

For each repeat: the policy as saved (greedy repeats share one copy: nothing changes it)
drives the robot for ``minutes`` of simulated time (5 min = 1,500 steps of 0.2 s); a
collision or the 500-step episode limit resets the robot to the start and the count goes
on. Success rate = goals / (goals + collisions) (:func:`hsr.stats.success_rate`: 0 when
neither happened). With ``finetune`` the agent keeps learning online, epsilon-greedy at the
config's eps_end (the paper's Tests 3 and 5). The result holds every repeat and the median.

Every episode of repeat ``r`` is reset with a seed of (seed, r, its episode count) on the
stream of the run's purpose (``eval``, ``finetune``, ``precision`` or ``select``;
:mod:`hsr.seeds`), apart from every training episode's seed.

Greedy repeats run side by side through :class:`~hsr.rl.rollout.Rollout`, each in its own
environment with its own seeds, acting in one batched forward pass, at most ``batch`` at a
time (:data:`EVAL_BATCH`: each environment holds a simulator of about 29 MB; a repeat's result
does not depend on the repeats beside it, so the batch size changes nothing but memory and
speed); fine-tuning repeats (each needs its own agent) run one after the other through the
same routine.
"""

from __future__ import annotations

import math
import statistics
from collections.abc import Callable

from hsr._checks import as_int
from hsr.rl.policy import load_policy
from hsr.rl.replay import ReplayBuffer
from hsr.rl.rollout import Rollout
from hsr.rl.train import observation_layout
from hsr.seeds import STREAMS, check_streams, episode_seed, generator
from hsr.stats import success_rate

#: Greedy repeats stepped at once (and environments alive at once) by :func:`evaluate`.
EVAL_BATCH = 16
#: The purposes of an evaluation-like run (:mod:`hsr.seeds`): greedy ones, and fine-tuning.
GREEDY_PURPOSES = ("eval", "precision", "select")

__all__ = ["EVAL_BATCH", "evaluate", "minutes_to_steps", "run_repeats", "success_rate"]


def minutes_to_steps(env, minutes: float) -> int:
    """Control steps in ``minutes`` of simulated time on ``env`` (its robot's dt, 0.2 s)."""
    dt = float(getattr(getattr(env.unwrapped, "robot", None), "dt", 0.2))
    steps = int(round(minutes * 60.0 / dt))
    if steps < 1:
        raise ValueError(f"minutes={minutes!r} is shorter than one {dt:g} s step: nothing to evaluate")
    return steps


def run_repeats(
    agent,
    envs: list,
    reps: list[int],
    steps: int,
    seed: int,
    finetune: bool,
    on_step: Callable[[dict], None] | None,
    purpose: str | None = None,
    streams: int = STREAMS,
) -> list[dict]:
    """Repeats ``reps`` side by side, lane i in ``envs[i]``; each lane's episodes are reset
    with seeds of (``purpose``, seed, its repeat, its episode count) only
    (:func:`hsr.seeds.episode_seed`; ``purpose`` defaults to ``finetune`` or ``eval``).
    Greedy repeats leave ``agent`` as it was (training's selection evaluates its agent
    mid-run this way)."""
    purpose = _purpose(purpose, finetune)
    cfg = agent.config
    replay = None
    rng = None
    if finetune:  # one repeat (its own agent): learning online at eps_end
        agent.start_finetuning()
        replay = ReplayBuffer(cfg.buffer_size, agent.obs_dim)
        rng = generator(purpose, seed, reps[0], streams)
    rollout = Rollout(agent, envs, replay)
    n = len(reps)
    goals, collisions, episodes = [0] * n, [0] * n, [0] * n
    for i, rep in enumerate(reps):
        rollout.reset(i, episode_seed(purpose, seed, rep, 0, streams))
    eps = cfg.eps_end if finetune else 0.0
    for t in range(steps):
        st = rollout.step(eps, rng)
        for i, rep in enumerate(reps):
            info = st.infos[i]
            goals[i] += bool(info.get("goal_reached"))
            collisions[i] += bool(info.get("collision"))
            if on_step is not None:
                on_step(
                    {
                        "repeat": rep,
                        "step": t,
                        "obs": st.next_obs[i],
                        "action": int(st.actions[i]),
                        "reward": float(st.rewards[i]),
                        "info": info,
                        "agent": agent,
                        "goals": goals[i],
                        "collisions": collisions[i],
                    }
                )
            if st.ended[i]:
                episodes[i] += 1
                rollout.reset(i, episode_seed(purpose, seed, rep, episodes[i], streams))
    return [
        {
            "repeat": rep,
            "goals": goals[i],
            "collisions": collisions[i],
            "success": success_rate(goals[i], collisions[i]),
            "steps": steps,
        }
        for i, rep in enumerate(reps)
    ]


def _purpose(purpose: str | None, finetune: bool) -> str:
    """The run's seed purpose: ``finetune`` for fine-tuning, a greedy one otherwise."""
    if purpose is None:
        return "finetune" if finetune else "eval"
    allowed = ("finetune",) if finetune else GREEDY_PURPOSES
    if purpose not in allowed:
        kind = "a fine-tuning" if finetune else "a greedy"
        raise ValueError(f"purpose of {kind} evaluation must be one of {allowed}, got {purpose!r}")
    return purpose


def evaluate(
    policy,
    make_env: Callable[[], object],
    minutes: float = 5.0,
    repeats: int = 5,
    finetune: bool = False,
    seed: int = 0,
    on_step: Callable[[dict], None] | None = None,
    first_repeat: int = 0,
    purpose: str | None = None,
    streams: int = STREAMS,
    batch: int = EVAL_BATCH,
) -> dict:
    """Run ``policy`` (a file or a shipped name) on ``make_env()``: ``repeats`` repeats of
    ``minutes`` simulated minutes each, fine-tuning online when ``finetune``.

    ``purpose`` names the seed stream (:mod:`hsr.seeds`): ``eval`` (default when greedy),
    ``precision`` or ``select`` for greedy runs, ``finetune`` (the only one, and the default,
    with ``finetune``); ``streams`` the stream version (1: the legacy derivation, whose
    evaluation seed 0 replays training's episodes; kept to reproduce results made with it).

    Repeat ``r`` depends only on (policy, env, minutes, finetune, seed, purpose, streams, r):
    ``first_repeat`` runs repeats ``first_repeat .. first_repeat + repeats - 1`` alone, with
    the results those repeats have in one longer call (a job runner spreads repeats over
    workers this way). Greedy repeats step side by side, ``batch`` at a time, one environment
    each from ``make_env()`` (at most ``batch`` environments are made; each batch reuses
    them); fine-tuning repeats, and every repeat when ``on_step`` is given (a recording
    follows one environment), run one after the other in one environment."""
    try:
        minutes_ok = bool(math.isfinite(float(minutes)) and float(minutes) > 0)
    except (TypeError, ValueError):
        minutes_ok = False
    if not minutes_ok:
        raise ValueError(f"minutes must be a finite number > 0, got {minutes!r}")
    if int(repeats) != repeats or repeats < 1:
        raise ValueError(f"repeats must be an integer >= 1, got {repeats!r}")
    if int(first_repeat) != first_repeat or first_repeat < 0:
        raise ValueError(f"first_repeat must be an integer >= 0, got {first_repeat!r}")
    batch = as_int(batch, "batch", minimum=1)
    streams = check_streams(streams)
    purpose = _purpose(purpose, bool(finetune))
    seed = as_int(seed, "seed", minimum=0)
    reps = list(range(int(first_repeat), int(first_repeat) + int(repeats)))
    env = make_env()
    envs = [env]
    try:
        steps = minutes_to_steps(env, minutes)
        obs_dim, n_actions = int(env.observation_space.shape[0]), int(env.action_space.n)
        layout = observation_layout(env)
        results = []
        if finetune or on_step is not None:
            for rep in reps:
                agent, _ = load_policy(policy, obs_dim, n_actions, layout)
                results += run_repeats(agent, [env], [rep], steps, seed, finetune, on_step, purpose, streams)
        else:
            agent, _ = load_policy(policy, obs_dim, n_actions, layout)
            envs += [make_env() for _ in range(min(batch, len(reps)) - 1)]
            if len({id(e) for e in envs}) < len(envs):  # make_env hands out one environment
                envs = [env]
            for start in range(0, len(reps), len(envs)):
                chunk = reps[start : start + len(envs)]
                results += run_repeats(agent, envs[: len(chunk)], chunk, steps, seed, False, None, purpose, streams)
    finally:
        for e in envs:
            close = getattr(e, "close", None)
            if close:
                close()
    return {
        "policy": str(policy),
        "minutes": minutes,
        "finetune": finetune,
        "seed": seed,
        "purpose": purpose,
        "streams": streams,
        "repeats": results,
        "median_success": statistics.median(r["success"] for r in results),
    }
