"""A preallocated numpy ring buffer of transitions (s, a, r, s', terminated, discount)."""

from __future__ import annotations

import numpy as np
import torch


class ReplayBuffer:
    """Fixed-capacity experience replay; the oldest transitions are overwritten first.

    ``terminated`` is stored, not ``truncated``: a time-limit cut is not a terminal state, so
    its target still bootstraps from s'. ``discount`` is the factor on the bootstrapped value:
    gamma for a one-step transition, gamma**k for a k-step one (n-step returns).
    """

    def __init__(self, capacity: int, obs_dim: int) -> None:
        if capacity < 1 or obs_dim < 1:
            raise ValueError("capacity and obs_dim must be >= 1")
        self.capacity, self.obs_dim = int(capacity), int(obs_dim)
        self.obs = np.zeros((self.capacity, self.obs_dim), np.float32)
        self.next_obs = np.zeros((self.capacity, self.obs_dim), np.float32)
        self.actions = np.zeros(self.capacity, np.int64)
        self.rewards = np.zeros(self.capacity, np.float32)
        self.terminated = np.zeros(self.capacity, np.float32)
        self.discounts = np.zeros(self.capacity, np.float32)
        self.pos = 0  # next slot to write
        self.size = 0
        self._columns = (self.obs, self.actions, self.rewards, self.next_obs, self.terminated, self.discounts)

    def __len__(self) -> int:
        return self.size

    def add(self, obs, action: int, reward: float, next_obs, terminated: bool, discount: float) -> None:
        i = self.pos
        self.obs[i] = obs
        self.next_obs[i] = next_obs
        self.actions[i] = action
        self.rewards[i] = reward
        self.terminated[i] = float(terminated)
        self.discounts[i] = discount
        self.pos = (i + 1) % self.capacity
        self.size = min(self.size + 1, self.capacity)

    def sample(self, batch_size: int, rng: np.random.Generator) -> tuple[torch.Tensor, ...]:
        """Uniform sample with replacement, as tensors (copies): (obs, actions, rewards,
        next_obs, terminated, discounts)."""
        if self.size == 0:
            raise ValueError("cannot sample from an empty buffer")
        idx = rng.integers(0, self.size, size=batch_size)
        # numpy's take then a zero-copy tensor: the same rows as torch's index_select, at
        # a fraction of its per-call overhead for batches this small (tools/bench_train.py)
        return tuple(torch.from_numpy(c.take(idx, axis=0)) for c in self._columns)

    def state_dict(self) -> dict:
        n = self.size
        order = np.arange(n) if n < self.capacity else (np.arange(n) + self.pos) % n
        # Saved oldest first, only the filled part.
        return {
            "capacity": self.capacity,
            "obs_dim": self.obs_dim,
            "obs": self.obs[order].copy(),
            "next_obs": self.next_obs[order].copy(),
            "actions": self.actions[order].copy(),
            "rewards": self.rewards[order].copy(),
            "terminated": self.terminated[order].copy(),
            "discounts": self.discounts[order].copy(),
        }

    def load_state_dict(self, d: dict) -> None:
        if int(d["capacity"]) != self.capacity or int(d["obs_dim"]) != self.obs_dim:
            raise ValueError(
                f"replay buffer mismatch: checkpoint has capacity {d['capacity']} and obs_dim "
                f"{d['obs_dim']}, this run {self.capacity} and {self.obs_dim}"
            )
        n = len(d["actions"])
        for name in ("obs", "next_obs", "actions", "rewards", "terminated", "discounts"):
            getattr(self, name)[:n] = d[name]
        self.size = n
        self.pos = n % self.capacity
