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

import functools
import math
from collections.abc import Callable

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


#: torch's reduction enum for "mean" (huber_loss and its backward take the int)
_MEAN = 1


def _transposed(net: QNetwork) -> list[torch.Tensor]:
    """[W1.t(), b1, W2.t(), b2, ...]: views of a QNetwork's parameters, as F.linear multiplies them."""
    return [p.t() if p.dim() == 2 else p for p in net.parameters()]


def _forward(wt: list[torch.Tensor], x: torch.Tensor, acts: list[torch.Tensor] | None = None) -> torch.Tensor:
    """QNetwork.forward on transposed views (:func:`_transposed`), with the kernels F.linear
    and ReLU call; appends each hidden activation to ``acts`` (the backward pass needs them)."""
    last = len(wt) // 2 - 1
    for i in range(last + 1):
        x = torch.addmm(wt[2 * i + 1], x, wt[2 * i])
        if i < last:
            x = torch.relu(x)
            if acts is not None:
                acts.append(x)
    return x


def double_q_target(
    online: Callable[[torch.Tensor], torch.Tensor],
    target: Callable[[torch.Tensor], torch.Tensor],
    rewards: torch.Tensor,
    next_obs: torch.Tensor,
    terminated: torch.Tensor,
    discount: float | torch.Tensor,
) -> torch.Tensor:
    """The double-Q target: the online net's argmax, valued by the target net (each a QNetwork
    or a function of the observations). ``discount`` is gamma, or a per-sample gamma**k for
    k-step transitions."""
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
        # fused: one kernel per step over all parameters, not a dozen per tensor. update()
        # calls that kernel itself, on this optimizer's state (its layout is the checkpoints')
        self.optimizer = torch.optim.Adam(self.online.parameters(), lr=config.lr, fused=True)
        self._bind()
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
        # _q_online: the online network's kernels (addmm, relu) without nn.Module's call
        # overhead, the same bits as self.online (tested); one block needs no cat
        with torch.inference_mode():
            if len(padded) == ACT_BLOCK:
                q = self._q_online(blocks)[:n].numpy()
            else:
                q = torch.cat([self._q_online(b) for b in blocks.split(ACT_BLOCK)])[:n].numpy()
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
        returns the loss.

        The mathematics of autograd + ``clip_grad_norm_`` + ``torch.optim.Adam(fused=True)``,
        written out: for these small MLPs most of an autograd update was per-call overhead
        (building and walking the graph, module calls, the optimizer's Python), not the
        matrix products. Each step here calls the aten kernel autograd calls, in its order
        and on its operands, so the result is bit for bit autograd's (tested against it)."""
        obs, actions, rewards, next_obs, terminated, discounts = batch
        cfg = self.config
        w = self._w
        with torch.inference_mode():
            y = double_q_target(self._q_online, self._q_target, rewards, next_obs, terminated, discounts)
            acts = [obs]  # every layer's input, for the backward pass
            q_all = _forward(self._wt_online, obs, acts)
            index = actions.reshape(-1, 1)
            q = q_all.gather(1, index).squeeze(1)
            loss = torch._C._nn.huber_loss(q, y, _MEAN, cfg.huber_delta)
            # backward: d loss / d q, scattered back to the taken actions' columns
            g_q = torch.ops.aten.huber_loss_backward(self._one, q, y, _MEAN, cfg.huber_delta)
            g = torch.zeros_like(q_all).scatter_(1, index, g_q.unsqueeze(1))
            grads = [None] * len(w)
            for i in range(len(w) // 2 - 1, -1, -1):
                grads[2 * i] = g.t().mm(acts[i])  # weight (out, in)
                grads[2 * i + 1] = g.sum(0)  # bias
                if i:  # through this layer's input and the ReLU that made it
                    g = torch.ops.aten.threshold_backward(g.mm(w[2 * i]), acts[i], 0)
            # clip_grad_norm_(foreach=True): the norm of the per-tensor norms
            total = torch.linalg.vector_norm(torch.stack(torch._foreach_norm(grads, 2.0)), 2.0)
            torch._foreach_mul_(grads, torch.clamp(cfg.grad_clip / (total + 1e-6), max=1.0))
            # Adam(fused=True).step(): the same kernel on the optimizer's own state tensors
            group = self.optimizer.param_groups[0]
            beta1, beta2 = group["betas"]
            torch._foreach_add_(self._adam_steps, 1)
            torch._fused_adam_(
                w,
                grads,
                self._adam_m,
                self._adam_v,
                [],
                self._adam_steps,
                amsgrad=False,
                lr=group["lr"],
                beta1=beta1,
                beta2=beta2,
                weight_decay=group["weight_decay"],
                eps=group["eps"],
                maximize=False,
                grad_scale=None,
                found_inf=None,
            )
            if cfg.target_update == "polyak":
                targets = list(self.target.parameters())
                torch._foreach_mul_(targets, 1.0 - cfg.tau)
                torch._foreach_add_(targets, w, alpha=cfg.tau)
        self.updates += 1
        return loss.item()

    def _bind(self) -> None:
        """Cache what :meth:`update` works on: the online parameters, transposed weight views
        of both networks, and Adam's per-parameter state in ``self.optimizer.state``, created
        as ``torch.optim.Adam(fused=True)`` creates it on its first step (so state_dict() and
        checkpoints keep its layout). Called again after load_state_dict, which replaces the
        state tensors. (Weights are only ever copied into in place, so views stay valid.)"""
        self._w = list(self.online.parameters())
        self._wt_online = _transposed(self.online)
        self._q_online = functools.partial(_forward, self._wt_online)  # = self.online, leaner
        self._q_target = functools.partial(_forward, _transposed(self.target))
        state = self.optimizer.state
        for p in self._w:
            if not state[p]:
                state[p]["step"] = torch.zeros((), dtype=torch.float32)
                state[p]["exp_avg"] = torch.zeros_like(p, memory_format=torch.preserve_format)
                state[p]["exp_avg_sq"] = torch.zeros_like(p, memory_format=torch.preserve_format)
        self._adam_steps = [state[p]["step"] for p in self._w]
        self._adam_m = [state[p]["exp_avg"] for p in self._w]
        self._adam_v = [state[p]["exp_avg_sq"] for p in self._w]
        self._one = torch.ones(())  # d loss / d loss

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
        self._bind()
