"""The one act-step-learn routine that training, greedy evaluation and fine-tuning all use.

:class:`Rollout` holds N environments ("lanes") stepped in lockstep by one agent. One
:meth:`Rollout.step` is, top to bottom:

1. act: one batched epsilon-greedy choice for the N current observations;
2. step every lane's environment with its action;
3. learn (when the rollout has a replay buffer): each lane's transition goes through its own
   n-step writer into the one shared replay buffer, then the agent takes whatever its schedule
   owes after these N environment steps (:meth:`DDQNAgent.learn`: gradient steps at the
   replay ratio, hard target copies).

Resets are the caller's: training numbers episodes across lanes, the evaluation per repeat,
so each calls :meth:`Rollout.reset` with the seed it derives. The rollout remembers each lane's
reset seed and the actions since, so :meth:`state_dict` / :meth:`load_state_dict` can rebuild
every lane mid-episode (reset with the seed, replay the actions) after a crash: the
environments are deterministic given their seed and actions, and this is checked.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hsr.rl.agent import DDQNAgent
from hsr.rl.nstep import NStepWriter
from hsr.rl.replay import ReplayBuffer


@dataclass
class Step:
    """What one :meth:`Rollout.step` did, lane by lane (the first ``len(actions)`` lanes)."""

    obs: np.ndarray  #: (k, obs_dim) the observations the actions were chosen on
    actions: np.ndarray  #: (k,) int64
    rewards: np.ndarray  #: (k,) float64, as the environment gave them (unscaled)
    next_obs: np.ndarray  #: (k, obs_dim) the observations the step produced (before any reset)
    terminated: np.ndarray  #: (k,) bool
    truncated: np.ndarray  #: (k,) bool: the environment's time limit (not the caller's cut)
    infos: list  #: k info dicts
    losses: list  #: the losses of the gradient steps taken after this step (may be empty)

    @property
    def ended(self) -> np.ndarray:
        return self.terminated | self.truncated


class Rollout:
    """N environments, one agent, and (for learning) one replay buffer fed through per-lane
    n-step writers. ``env_steps`` counts environment steps (all lanes) for the agent's
    schedule."""

    def __init__(self, agent: DDQNAgent, envs: list, replay: ReplayBuffer | None = None) -> None:
        if not envs:
            raise ValueError("a rollout needs at least one environment")
        self.agent, self.envs, self.replay = agent, list(envs), replay
        self.n = len(self.envs)
        self.obs = np.zeros((self.n, agent.obs_dim), np.float32)
        self.seeds: list[int | None] = [None] * self.n  # reset seed of each lane's episode
        self.history: list[list[int]] = [[] for _ in range(self.n)]  # actions since that reset
        cfg = agent.config
        self.writers = (
            [NStepWriter(replay, cfg.n_step, cfg.gamma) for _ in range(self.n)] if replay is not None else None
        )
        self.env_steps = 0

    def reset(self, lane: int, seed: int) -> dict:
        """Start a new episode in ``lane`` with the environment seed ``seed``; returns its info."""
        obs, info = self.envs[lane].reset(seed=int(seed))
        self.obs[lane] = obs
        self.seeds[lane], self.history[lane] = int(seed), []
        return info

    def step(
        self, epsilon: float, rng: np.random.Generator | None, lanes: int | None = None, cut: bool = False
    ) -> Step:
        """Act, step and learn on the first ``lanes`` lanes (default all). ``cut``: the caller
        stops here (the end of a training run), so pending n-step returns are written
        bootstrapped from the last observation, as at a time limit."""
        k = self.n if lanes is None else int(lanes)
        obs = self.obs[:k].copy()
        actions = np.asarray(self.agent.act(obs, epsilon, rng), np.int64).reshape(k)
        next_obs = np.empty_like(obs)
        rewards = np.empty(k)
        terminated, truncated = np.zeros(k, bool), np.zeros(k, bool)
        infos = []
        envs, history = self.envs, self.history
        actions_list = actions.tolist()  # Python ints, one conversion
        for i, a in enumerate(actions_list):
            o, r, te, tr, info = envs[i].step(a)
            next_obs[i], rewards[i], terminated[i], truncated[i] = o, r, te, tr
            infos.append(info)
            history[i].append(a)
        self.obs[:k] = next_obs
        losses: list[float] = []
        before = self.env_steps
        self.env_steps += k
        if self.replay is not None:
            # one n-step writer per lane, lanes in order (a numpy writer vectorized across the
            # lanes was tried: with 8 lanes its per-call overhead made it 2x slower)
            scaled = (rewards * self.agent.config.reward_scale).tolist()
            terms, truncs = terminated.tolist(), (truncated | cut).tolist()
            for i, w in enumerate(self.writers[:k]):
                w.add(obs[i], actions_list[i], scaled[i], next_obs[i], terms[i], truncs[i])
            losses = self.agent.learn(self.replay, self.env_steps, rng, steps_before=before)
        return Step(obs, actions, rewards, next_obs, terminated, truncated, infos, losses)

    def cut(self, lane: int) -> None:
        """End ``lane``'s episode where it stands (the run stops): its pending n-step returns
        are written bootstrapped from its current observation."""
        if self.writers is not None:
            self.writers[lane].flush(self.obs[lane], terminated=False)
        self.seeds[lane], self.history[lane] = None, []

    # --- checkpoints ---------------------------------------------------------------------

    def state_dict(self) -> dict:
        """Each lane's reset seed, its actions since, its observation and its pending n-step
        transitions; and the schedule's step counter."""
        return {
            "env_steps": self.env_steps,
            "seeds": list(self.seeds),
            "history": [list(h) for h in self.history],
            "obs": self.obs.copy(),
            "pending": [w.state() for w in self.writers] if self.writers is not None else None,
        }

    def load_state_dict(self, d: dict) -> None:
        """Rebuild every lane mid-episode: reset with its seed, replay its actions; the result
        must be the saved observation (ValueError otherwise: the environment is not
        deterministic, or the checkpoint is not from this environment)."""
        if len(d["seeds"]) != self.n:
            raise ValueError(f"the checkpoint has {len(d['seeds'])} environments, this run {self.n}")
        self.env_steps = int(d["env_steps"])
        saved = np.asarray(d["obs"], np.float32)
        for lane, seed in enumerate(d["seeds"]):
            if seed is None:
                self.seeds[lane], self.history[lane] = None, []
                continue
            self.reset(lane, seed)
            for a in d["history"][lane]:
                o, *_ = self.envs[lane].step(int(a))
                self.obs[lane] = o
            self.history[lane] = [int(a) for a in d["history"][lane]]
            if not np.array_equal(self.obs[lane], saved[lane]):
                raise ValueError(
                    f"resuming environment {lane}: replaying its {len(self.history[lane])} actions from "
                    f"seed {seed} does not reproduce the checkpoint's observation (another environment, "
                    "or a non-deterministic one)"
                )
        if self.writers is not None and d.get("pending") is not None:
            for w, p in zip(self.writers, d["pending"]):
                w.load_state(p)
