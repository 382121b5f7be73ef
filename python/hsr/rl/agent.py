"""Double DQN (van Hasselt et al. 2016), readable top to bottom.

The online network picks the next action, the target network values it:
``y = r + gamma * (1 - terminated) * Q_target(s', argmax_a Q_online(s', a))``
(with n-step returns, r is the discounted sum of n rewards and gamma becomes gamma**n).
(ROBOTIS turtlebot3_dqn, and the paper's earlier code, take ``max_a Q_target(s', a)``: plain
DQN. This one is truly double.)
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from hsr.rl.config import DDQNConfig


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


class DDQNAgent:
    """Online and target Q-networks, Adam, Huber loss, gradient clipping, target updates."""

    def __init__(self, obs_dim: int, n_actions: int, config: DDQNConfig) -> None:
        self.config = config
        self.obs_dim, self.n_actions = int(obs_dim), int(n_actions)
        torch.set_num_threads(config.torch_threads)
        self.online = QNetwork(obs_dim, n_actions, config.hidden)
        self.target = QNetwork(obs_dim, n_actions, config.hidden)
        self.target.load_state_dict(self.online.state_dict())
        self.target.requires_grad_(False)
        self.optimizer = torch.optim.Adam(self.online.parameters(), lr=config.lr)
        self.updates = 0  # gradient steps taken

    def q_values(self, obs: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            return self.online(torch.as_tensor(obs, dtype=torch.float32).reshape(1, -1))[0].numpy()

    def act(self, obs: np.ndarray, epsilon: float, rng: np.random.Generator) -> int:
        """Epsilon-greedy: a random action with probability epsilon, else the greedy one."""
        if rng.random() < epsilon:
            return int(rng.integers(self.n_actions))
        return int(np.argmax(self.q_values(obs)))

    def update(self, batch: tuple[np.ndarray, ...]) -> float:
        """One gradient step on a replay batch; returns the loss."""
        obs, actions, rewards, next_obs, terminated, discounts = (torch.as_tensor(x) for x in batch)
        y = double_q_target(self.online, self.target, rewards, next_obs, terminated, discounts)
        q = self.online(obs).gather(1, actions.reshape(-1, 1)).squeeze(1)
        loss = nn.functional.huber_loss(q, y, delta=self.config.huber_delta)
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        nn.utils.clip_grad_norm_(self.online.parameters(), self.config.grad_clip)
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
