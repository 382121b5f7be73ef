"""Double DQN (van Hasselt et al. 2016), readable top to bottom.

The online network picks the next action, the target network values it:
``y = r + gamma * (1 - terminated) * Q_target(s', argmax_a Q_online(s', a))``
(with n-step returns, r is the discounted sum of n rewards and gamma becomes gamma**n).
(ROBOTIS turtlebot3_dqn, and the paper's earlier code, take ``max_a Q_target(s', a)``: plain
DQN. This one is truly double.)

The agent owns its learning schedule: :meth:`DDQNAgent.learn` is called after every (batched)
environment step with the number of environment steps so far, and takes the gradient steps
the replay ratio owes by then and the hard target copies due (no loop does either itself).
"""

from __future__ import annotations

import math

import numpy as np
import torch
from torch import nn

from hsr.rl.config import DDQNConfig
from hsr.rl.replay import ReplayBuffer

#: rows per forward pass when acting (see DDQNAgent.q_values)
ACT_BLOCK = 8


class QNetwork(nn.Module):
    """MLP: observation -> one Q-value per action."""

    def __init__(self, obs_dim: int, n_actions: int, hidden: tuple[int, ...]) -> None:
        super().__init__()
        layers: list[nn.Module] = []
        width = obs_dim
        for h in hidden:
            layers += [nn.Linear(width, h), nn.ReLU()]
            width = h
        layers.append(nn.Linear(width, n_actions))
        self.net = nn.Sequential(*layers)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return self.net(obs)


def double_q_target(
    online: nn.Module,
    target: nn.Module,
    rewards: torch.Tensor,
    next_obs: torch.Tensor,
    terminated: torch.Tensor,
    discount: float | torch.Tensor,
) -> torch.Tensor:
    """The double-Q target: the online net's argmax, valued by the target net. ``discount`` is
    gamma, or a per-sample gamma**k for k-step transitions."""
    with torch.no_grad():
        best = online(next_obs).argmax(dim=1, keepdim=True)
        value = target(next_obs).gather(1, best).squeeze(1)
        return rewards + discount * (1.0 - terminated) * value


def updates_due(env_steps: int, learning_starts: int, replay_ratio: float) -> int:
    """Gradient steps owed after ``env_steps`` environment steps: none before
    ``learning_starts``, then ``replay_ratio`` per step (the first one at learning_starts).
    (The small epsilon keeps ratios like 0.1 from losing a step to rounding.)"""
    if env_steps < learning_starts:
        return 0
    return int(math.floor((env_steps - learning_starts + 1) * replay_ratio + 1e-9))


class DDQNAgent:
    """Online and target Q-networks, Adam, Huber loss, gradient clipping, target updates, and
    the schedule of both (:meth:`learn`)."""

    def __init__(self, obs_dim: int, n_actions: int, config: DDQNConfig) -> None:
        self.config = config
        self.obs_dim, self.n_actions = int(obs_dim), int(n_actions)
        torch.set_num_threads(config.torch_threads)
        self.online = QNetwork(obs_dim, n_actions, config.hidden)
        self.target = QNetwork(obs_dim, n_actions, config.hidden)
        self.target.load_state_dict(self.online.state_dict())
        self.target.requires_grad_(False)
        # fused: one kernel per step over all parameters, not a dozen per tensor
        self.optimizer = torch.optim.Adam(self.online.parameters(), lr=config.lr, fused=True)
        self.updates = 0  # gradient steps taken
        self.learning_starts = config.learning_starts  # env steps before the first update

    # --- acting --------------------------------------------------------------------------

    def q_values(self, obs: np.ndarray) -> np.ndarray:
        """Q-values of one observation (shape (n_actions,)) or of a batch (shape (N, n_actions)).

        The batch goes through the network in padded blocks of ``ACT_BLOCK`` rows: a matrix
        product's last bits depend on its number of rows, and acting must not depend on how
        many environments are stepped together (an evaluation repeat gives the same result
        alone or beside others; tested)."""
        x = np.asarray(obs, np.float32)
        batch = x.reshape(-1, self.obs_dim)
        n = len(batch)
        padded = np.zeros((n + (-n % ACT_BLOCK), self.obs_dim), np.float32)
        padded[:n] = batch
        blocks = torch.from_numpy(padded)
        with torch.inference_mode():
            q = torch.cat([self.online(b) for b in blocks.split(ACT_BLOCK)])[:n].numpy()
        return q[0] if x.ndim == 1 else q

    def act(self, obs: np.ndarray, epsilon: float, rng: np.random.Generator | None):
        """Epsilon-greedy for one observation (returns an int) or a batch (N, obs_dim)
        (returns N actions): a random action with probability epsilon, else the greedy one.
        Greedy (epsilon 0) draws nothing from ``rng``."""
        q = self.q_values(obs)
        single = q.ndim == 1
        actions = np.atleast_2d(q).argmax(axis=1)
        if epsilon > 0.0:
            explore = rng.random(len(actions)) < epsilon
            k = int(explore.sum())
            if k:
                actions[explore] = rng.integers(self.n_actions, size=k)
        return int(actions[0]) if single else actions

    # --- learning ------------------------------------------------------------------------

    def learn(
        self, replay: ReplayBuffer, env_steps: int, rng: np.random.Generator, steps_before: int | None = None
    ) -> list[float]:
        """The schedule, after the environment steps ``steps_before`` (default
        ``env_steps - 1``) .. ``env_steps``: the gradient steps the replay ratio owes by
        ``env_steps`` (each on a fresh uniform batch), then a hard target copy if a multiple of
        ``target_every`` was passed. Returns the losses of the gradient steps taken."""
        cfg = self.config
        before = env_steps - 1 if steps_before is None else int(steps_before)
        owed = updates_due(env_steps, self.learning_starts, cfg.replay_ratio) - updates_due(
            before, self.learning_starts, cfg.replay_ratio
        )
        losses = []
        if len(replay) > 0:
            for _ in range(owed):
                losses.append(self.update(replay.sample(cfg.batch_size, rng)))
        if cfg.target_update == "hard" and env_steps // cfg.target_every > before // cfg.target_every:
            self.sync_target()
        return losses

    def start_finetuning(self) -> None:
        """Fine-tuning a loaded policy online (the paper's Tests 3 and 5): the schedule starts
        over at environment step 0 and gradient steps begin as soon as the replay can fill one
        batch (``batch_size`` steps), not after ``learning_starts``: a 5-minute test is only
        1,500 steps."""
        self.learning_starts = self.config.batch_size

    def update(self, batch: tuple[torch.Tensor, ...]) -> float:
        """One gradient step on a replay batch (tensors, as ReplayBuffer.sample gives);
        returns the loss."""
        obs, actions, rewards, next_obs, terminated, discounts = batch
        y = double_q_target(self.online, self.target, rewards, next_obs, terminated, discounts)
        q = self.online(obs).gather(1, actions.reshape(-1, 1)).squeeze(1)
        loss = nn.functional.huber_loss(q, y, delta=self.config.huber_delta)
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        nn.utils.clip_grad_norm_(self.online.parameters(), self.config.grad_clip, foreach=True)
        self.optimizer.step()
        self.updates += 1
        if self.config.target_update == "polyak":
            with torch.no_grad():
                for t, o in zip(self.target.parameters(), self.online.parameters()):
                    t.mul_(1.0 - self.config.tau).add_(o, alpha=self.config.tau)
        return loss.item()

    def sync_target(self) -> None:
        """Hard target update: copy the online weights."""
        self.target.load_state_dict(self.online.state_dict())

    def state_dict(self) -> dict:
        return {
            "online": self.online.state_dict(),
            "target": self.target.state_dict(),
            "optimizer": self.optimizer.state_dict(),
            "updates": self.updates,
        }

    def load_state_dict(self, d: dict) -> None:
        self.online.load_state_dict(d["online"])
        self.target.load_state_dict(d["target"])
        self.optimizer.load_state_dict(d["optimizer"])
        self.updates = int(d["updates"])
