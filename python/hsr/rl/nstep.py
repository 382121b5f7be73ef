"""n-step transitions: (s_t, a_t, r_t + g r_t+1 + ... + g^(k-1) r_t+k-1, s_t+k, done, g^k)."""

from __future__ import annotations

from collections import deque

from hsr.rl.replay import ReplayBuffer


class NStepWriter:
    """Feeds a ReplayBuffer with n-step transitions built from one-step ones.

    A terminal step flushes every pending transition as terminal (shorter than n); a
    truncated one flushes them bootstrapping from the last observation with gamma**k. With
    n = 1 it writes exactly the one-step transitions.
    """

    def __init__(self, replay: ReplayBuffer, n: int, gamma: float) -> None:
        if n < 1:
            raise ValueError("n must be >= 1")
        self.replay, self.n, self.gamma = replay, int(n), float(gamma)
        self.pending: deque = deque()

    def add(self, obs, action: int, reward: float, next_obs, terminated: bool, truncated: bool) -> None:
        self.pending.append((obs, action, float(reward)))
        if len(self.pending) == self.n:
            self._write_front(next_obs, terminated)
        if terminated or truncated:
            self.flush(next_obs, terminated)

    def flush(self, next_obs, terminated: bool) -> None:
        """Write every pending transition (shorter than n), ending in ``next_obs``."""
        while self.pending:
            self._write_front(next_obs, terminated)

    def state(self) -> list:
        """The pending (obs, action, reward) triples, for a checkpoint."""
        return [(obs.copy(), int(a), float(r)) for obs, a, r in self.pending]

    def load_state(self, pending: list) -> None:
        self.pending = deque((obs.copy(), int(a), float(r)) for obs, a, r in pending)

    def _write_front(self, next_obs, terminated: bool) -> None:
        ret, g = 0.0, 1.0
        for _, _, r in self.pending:
            ret += g * r
            g *= self.gamma
        obs, action, _ = self.pending.popleft()
        self.replay.add(obs, action, ret, next_obs, terminated, g)
