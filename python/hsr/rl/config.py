"""Double DQN settings: one dataclass, documented defaults and units."""

from __future__ import annotations

from dataclasses import InitVar, asdict, dataclass, fields


@dataclass(frozen=True)
class DDQNConfig:
    """Hyper-parameters of :class:`~hsr.rl.agent.DDQNAgent` and the training loop.

    The network follows the prior work the paper builds on (ROBOTIS turtlebot3_dqn): an MLP of
    two hidden layers of 512 ReLU units. Steps are environment steps (0.2 s of robot time).
    """

    hidden: tuple[int, ...] = (512, 512)  #: hidden layer widths (ReLU)
    gamma: float = 0.99  #: discount per step
    n_step: int = 1  #: n-step returns: rewards summed over n steps, bootstrapped with gamma**n
    lr: float = 5e-4  #: Adam learning rate
    batch_size: int = 64  #: transitions per gradient step
    buffer_size: int = 200_000  #: replay capacity, transitions (ring buffer)
    learning_starts: int = 1_000  #: steps of experience before the first gradient step
    #: the replay ratio: gradient steps per environment step (fractional allowed: 0.25 is one
    #: step every 4 environment steps); with N environments, the steps owed after each batched
    #: environment step are taken together (``DDQNAgent.learn``)
    replay_ratio: float = 1.0
    target_update: str = "hard"  #: "hard": copy every target_every steps; "polyak": soft
    target_every: int = 1_000  #: steps between hard target copies
    tau: float = 0.005  #: Polyak factor per gradient step (target_update="polyak")
    eps_start: float = 1.0  #: epsilon-greedy: initial exploration rate
    eps_end: float = 0.05  #: final exploration rate
    eps_decay_steps: int = 20_000  #: steps of the linear decay from eps_start to eps_end
    huber_delta: float = 1.0  #: Huber (smooth L1) loss threshold
    #: rewards are multiplied by this before learning (metrics keep the raw rewards): the
    #: environment's +-200 terminal rewards would otherwise put Q-values in the thousands,
    #: far past the Huber loss's linear threshold
    reward_scale: float = 1.0
    grad_clip: float = 10.0  #: max global gradient norm
    torch_threads: int = 1  #: torch intra-op threads (fixed, for speed and determinism)
    seed: int = 0  #: seeds python, numpy, torch and the environment
    #: environments stepped at once in one process (batched action selection, one replay)
    n_envs: int = 1
    #: legacy alias, not stored: ``train_every=k`` (older files and scripts) is replay_ratio 1/k
    train_every: InitVar[int | None] = None

    def __post_init__(self, train_every: int | None) -> None:
        if train_every is not None:
            if int(train_every) < 1:
                raise ValueError("train_every must be >= 1")
            object.__setattr__(self, "replay_ratio", 1.0 / int(train_every))
        if not (0.0 < float(self.replay_ratio) <= 64.0):
            raise ValueError(f"replay_ratio must be in (0, 64] gradient steps per environment step, got {self.replay_ratio!r}")
        if self.target_update not in ("hard", "polyak"):
            raise ValueError(f"target_update must be 'hard' or 'polyak', got {self.target_update!r}")
        for name in ("batch_size", "buffer_size", "target_every", "torch_threads", "n_step", "n_envs"):
            if int(getattr(self, name)) < 1:
                raise ValueError(f"{name} must be >= 1")
        for name in ("learning_starts", "eps_decay_steps"):
            if int(getattr(self, name)) < 0:
                raise ValueError(f"{name} must be >= 0")
        if not 0.0 <= self.gamma <= 1.0:
            raise ValueError("gamma must be in [0, 1]")
        if not (0.0 < self.tau <= 1.0):
            raise ValueError("tau must be in (0, 1]")
        if not (0.0 <= self.eps_end <= 1.0 and 0.0 <= self.eps_start <= 1.0):
            raise ValueError("eps_start and eps_end must be in [0, 1]")
        if self.lr <= 0 or self.huber_delta <= 0 or self.grad_clip <= 0 or self.reward_scale <= 0:
            raise ValueError("lr, huber_delta, grad_clip and reward_scale must be > 0")
        if not self.hidden or any(int(h) < 1 for h in self.hidden):
            raise ValueError("hidden must list positive layer widths")
        object.__setattr__(self, "hidden", tuple(int(h) for h in self.hidden))

    def epsilon(self, step: int) -> float:
        """The linear epsilon schedule at a given environment step."""
        if self.eps_decay_steps == 0 or step >= self.eps_decay_steps:
            return self.eps_end
        return self.eps_start + (self.eps_end - self.eps_start) * step / self.eps_decay_steps

    def to_dict(self) -> dict:
        d = asdict(self)
        d["hidden"] = list(self.hidden)
        return d

    @classmethod
    def from_dict(cls, d: dict) -> DDQNConfig:
        known = {f.name for f in fields(cls)} | {"train_every"}
        unknown = set(d) - known
        if unknown:
            raise ValueError(f"unknown DDQNConfig fields: {sorted(unknown)}")
        d = dict(d)
        if "hidden" in d:
            d["hidden"] = tuple(d["hidden"])
        return cls(**d)


#: Named training recipes: DDQNConfig overrides over the defaults (``hsr train --recipe NAME``,
#: ``hsr reproduce``'s Protocol). Their measured speeds and results: docs/rl.md.
RECIPES: dict[str, dict] = {
    #: the recipe of the shipped laser policy and of ``hsr reproduce`` until the vectorized
    #: engine: one environment, one gradient step of 64 per environment step, n-step returns
    "reproduce-v1": {"hidden": [256, 256], "lr": 1e-3, "target_every": 500, "n_step": 5},
    #: the vectorized engine: 8 environments, one gradient step of 256 per 4 environment steps
    #: (the same 64 replayed transitions per environment step, in 4x fewer, larger updates)
    "fast": {"hidden": [256, 256], "lr": 1e-3, "target_every": 500, "n_step": 5,
             "n_envs": 8, "replay_ratio": 0.25, "batch_size": 256},
}
