"""n-step transitions: (s_t, a_t, r_t + g r_t+1 + ... + g^(k-1) r_t+k-1, s_t+k, done, g^k)."""

from __future__ import annotations

import numpy as np

from hsr.rl.replay import ReplayBuffer


class NStepWriter:
    """Feeds a ReplayBuffer with n-step transitions built from one-step ones, for ``lanes``
    environments stepped in lockstep (each lane its own episode and its own pending steps).

    A terminal step flushes every pending transition as terminal (shorter than n); a
    truncated one flushes them bootstrapping from the last observation with gamma**k. With
    n = 1 it writes exactly the one-step transitions.

    The pending steps live in per-lane ring buffers (numpy arrays), so a step of all lanes
    where no episode ends is a few array operations and one slice write into the replay.
    The transitions reach the replay in the order a writer per lane would write them, lanes
    in order: for each lane its full n-step sum, then (if its episode ended) the shorter
    ones, oldest first. The sums are formed in the same order too (``ret += g * r`` from the
    oldest step, in float64), so the replay's contents do not depend on the vectorization.
    """

    def __init__(self, replay: ReplayBuffer, n: int, gamma: float, lanes: int = 1) -> None:
        if n < 1:
            raise ValueError("n must be >= 1")
        if lanes < 1:
            raise ValueError("lanes must be >= 1")
        self.replay, self.n, self.gamma, self.lanes = replay, int(n), float(gamma), int(lanes)
        self._obs = np.zeros((self.lanes, self.n, replay.obs_dim), np.float32)
        self._actions = np.zeros((self.lanes, self.n), np.int64)
        self._rewards = np.zeros((self.lanes, self.n), np.float64)
        self._head = np.zeros(self.lanes, np.int64)  # slot of each lane's oldest pending step
        self._count = np.zeros(self.lanes, np.int64)  # pending steps per lane (< n between calls)

    def add(self, obs, actions, rewards, next_obs, terminated, truncated) -> None:
        """One step of the first ``k = len(actions)`` lanes: ``obs`` and ``next_obs`` (k,
        obs_dim), ``actions`` (k,), ``rewards`` (k,) (float64, already scaled),
        ``terminated`` and ``truncated`` (k,) bool."""
        actions, next_obs, terminated = np.asarray(actions), np.asarray(next_obs), np.asarray(terminated)
        k = len(actions)
        lanes = np.arange(k)
        slot = (self._head[:k] + self._count[:k]) % self.n
        self._obs[lanes, slot] = obs
        self._actions[lanes, slot] = actions
        self._rewards[lanes, slot] = rewards
        self._count[:k] += 1
        ended = np.logical_or(terminated, truncated)
        if ended.any():
            # rare (an episode ends): lane by lane, in the order described above
            for i in range(k):
                if self._count[i] == self.n:
                    self._write_front(i, next_obs[i], bool(terminated[i]))
                if ended[i]:
                    self.flush(i, next_obs[i], bool(terminated[i]))
            return
        full = np.flatnonzero(self._count[:k] == self.n)
        if len(full) == 0:
            return
        # the common case: every full lane writes its one n-step sum, in one slice
        head = self._head[full]
        ret, g = np.zeros(len(full)), 1.0
        for j in range(self.n):
            ret += g * self._rewards[full, (head + j) % self.n]
            g *= self.gamma
        self.replay.add_batch(
            self._obs[full, head],
            self._actions[full, head],
            ret,
            next_obs[full],
            terminated[full],
            np.full(len(full), g),
        )
        self._head[full] = (head + 1) % self.n
        self._count[full] -= 1

    def flush(self, lane: int, next_obs, terminated: bool) -> None:
        """Write every pending transition of ``lane`` (shorter than n), ending in ``next_obs``."""
        while self._count[lane]:
            self._write_front(lane, next_obs, terminated)

    def state(self) -> list:
        """Each lane's pending (obs, action, reward) triples, oldest first, for a checkpoint."""
        return [
            [
                (self._obs[i, s].copy(), int(self._actions[i, s]), float(self._rewards[i, s]))
                for s in self._slots(i)
            ]
            for i in range(self.lanes)
        ]

    def load_state(self, pending: list) -> None:
        if len(pending) != self.lanes:
            raise ValueError(f"pending n-step state for {len(pending)} lanes, this writer has {self.lanes}")
        for i, steps in enumerate(pending):
            if len(steps) >= self.n:
                raise ValueError(f"lane {i}: {len(steps)} pending steps, at most {self.n - 1} with n = {self.n}")
            self._head[i], self._count[i] = 0, len(steps)
            for s, (obs, a, r) in enumerate(steps):
                self._obs[i, s], self._actions[i, s], self._rewards[i, s] = obs, int(a), float(r)

    def _slots(self, lane: int) -> list[int]:
        return [(int(self._head[lane]) + j) % self.n for j in range(int(self._count[lane]))]

    def _write_front(self, lane: int, next_obs, terminated: bool) -> None:
        slots = self._slots(lane)
        ret, g = 0.0, 1.0
        for s in slots:
            ret += g * float(self._rewards[lane, s])
            g *= self.gamma
        front = slots[0]
        self.replay.add(self._obs[lane, front], int(self._actions[lane, front]), ret, next_obs, terminated, g)
        self._head[lane] = (front + 1) % self.n
        self._count[lane] -= 1
