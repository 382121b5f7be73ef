"""Double DQN settings: one dataclass, documented defaults and units."""

from __future__ import annotations

from dataclasses import InitVar, asdict, dataclass, fields

from hsr._checks import as_int, finite, positive
from hsr.seeds import STREAMS, check_streams

#: torch_threads above this are refused: torch's thread pool crashes the process on absurd
#: counts (100000 segfaults), and no CPU this runs on has more cores than this.
MAX_TORCH_THREADS = 256
#: seeds go to random, numpy and torch.manual_seed (which takes at most 64 bits)
MAX_SEED = 2**63 - 1
#: a wider hidden layer is certainly a typo (2**16 x 2**16 weights are 16 GiB)
MAX_HIDDEN = 2**16


@dataclass(frozen=True)
class DDQNConfig:
    """Hyper-parameters of :class:`~hsr.rl.agent.DDQNAgent` and the training loop.

    The default network is an MLP of two hidden layers of 512 ReLU units: our choice, the paper
    gives no network size. Steps are environment steps (0.2 s of robot time).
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
        # Types first (TypeError naming the field: ``batch_size=1.5`` is not silently 1), then
        # ranges; every float must be finite (``lr=1e400`` parses as inf and would train NaNs).
        for f in fields(self):
            if f.name == "hidden":
                continue
            v = getattr(self, f.name)
            if f.name in _INT_FIELDS:
                object.__setattr__(self, f.name, as_int(v, f.name))
            elif f.name in _FLOAT_FIELDS:
                object.__setattr__(self, f.name, finite(v, f.name))
        if train_every is not None:
            if as_int(train_every, "train_every") < 1:
                raise ValueError(f"train_every must be >= 1, got {train_every}")
            object.__setattr__(self, "replay_ratio", 1.0 / int(train_every))
        if not 1 <= self.n_envs <= 256:  # each one is a simulator instance
            raise ValueError(f"n_envs must be in [1, 256], got {self.n_envs!r}")
        if not (0.0 < self.replay_ratio <= 64.0):
            raise ValueError(
                f"replay_ratio must be in (0, 64] gradient steps per environment step, got {self.replay_ratio!r}"
            )
        if not isinstance(self.target_update, str) or self.target_update not in ("hard", "polyak"):
            raise ValueError(f"target_update must be 'hard' or 'polyak', got {self.target_update!r}")
        for name in ("batch_size", "buffer_size", "target_every", "torch_threads", "n_step", "n_envs"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")
        for name in ("learning_starts", "eps_decay_steps"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)}")
        if self.torch_threads > MAX_TORCH_THREADS:
            raise ValueError(f"torch_threads must be <= {MAX_TORCH_THREADS}, got {self.torch_threads}")
        if not 0 <= self.seed <= MAX_SEED:
            raise ValueError(f"seed must be in [0, {MAX_SEED}], got {self.seed}")
        if not 0.0 <= self.gamma <= 1.0:
            raise ValueError(f"gamma must be in [0, 1], got {self.gamma}")
        if not (0.0 < self.tau <= 1.0):
            raise ValueError(f"tau must be in (0, 1], got {self.tau}")
        for name in ("eps_start", "eps_end"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ValueError(f"{name} must be in [0, 1], got {getattr(self, name)}")
        for name in ("lr", "huber_delta", "grad_clip", "reward_scale"):
            if getattr(self, name) <= 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)}")
        if isinstance(self.hidden, (str, bytes)) or not hasattr(self.hidden, "__iter__"):
            raise TypeError(f"hidden must be a sequence of layer widths, got {type(self.hidden).__name__}")
        hidden = tuple(as_int(h, f"hidden[{i}]") for i, h in enumerate(self.hidden))
        if not hidden or any(h < 1 or h > MAX_HIDDEN for h in hidden):
            raise ValueError(f"hidden must list layer widths in [1, {MAX_HIDDEN}], got {list(hidden)}")
        object.__setattr__(self, "hidden", hidden)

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
        if not isinstance(d, dict):
            raise TypeError(f"a DDQNConfig must be read from a dict, got {type(d).__name__}")
        known = {f.name for f in fields(cls)} | {"train_every"}
        unknown = set(d) - known
        if unknown:
            raise ValueError(f"unknown DDQNConfig fields: {sorted(unknown)}")
        d = dict(d)
        if isinstance(d.get("hidden"), list):
            d["hidden"] = tuple(d["hidden"])
        return cls(**d)


#: The selection evaluation's seed (:class:`SelectConfig`). On its own stream (purpose
#: ``select``, :mod:`hsr.seeds`) its goal sequences are no evaluation's; on the legacy
#: stream they are evaluation seed 1000's, which ``hsr reproduce`` neither reports nor
#: validates on (0, 1, 2).
SELECT_SEED = 1_000


@dataclass(frozen=True)
class SelectConfig:
    """Keep the best policy seen during training instead of the last (``hsr train
    --select-every``). Off by default: the paper keeps the policy training ends with.

    Every ``every`` environment steps, and at the end, the greedy policy runs ``repeats``
    repeats of ``minutes`` simulated minutes side by side on the training environment, on the
    goal sequences of ``seed`` (an evaluation seed of its own, see :data:`SELECT_SEED`);
    ``policy.pt`` holds the weights with the highest success, goals / (goals + collisions)
    pooled over the repeats (a tie keeps the earlier). Training itself is unchanged: the
    weights it learns with, its random streams and the checkpoints' agent are those of the
    same run without selection."""

    every: int = 0  #: environment steps between selection evaluations; 0 = off
    repeats: int = 4  #: repeats per selection evaluation, run side by side
    minutes: float = 5.0  #: simulated minutes per repeat (1,500 steps of 0.2 s)
    seed: int = SELECT_SEED  #: seeds the selection's episodes (purpose ``select``, hsr.seeds)
    #: the seed-stream version of the selection's episodes (:mod:`hsr.seeds`): 2 = its own
    #: stream; 1 = the legacy one (evaluation seed ``seed``'s), which a dict without the field
    #: means (runs made before the field)
    streams: int = STREAMS

    def __post_init__(self) -> None:
        # named as the Protocol fields and CLI flags that set them (select_every, --select-every)
        object.__setattr__(self, "every", as_int(self.every, "select_every", minimum=0))
        object.__setattr__(self, "repeats", as_int(self.repeats, "select_repeats", minimum=1, maximum=256))
        object.__setattr__(self, "minutes", positive(self.minutes, "select_minutes"))
        object.__setattr__(self, "seed", as_int(self.seed, "select_seed", minimum=0, maximum=MAX_SEED))
        object.__setattr__(self, "streams", check_streams(self.streams, "select_streams"))

    @property
    def enabled(self) -> bool:
        return self.every > 0

    def to_dict(self) -> dict:
        """The fields as a dict; ``streams`` only when not the legacy 1 (a run's description
        and a training job's key: the runs made before the field keep theirs)."""
        d = asdict(self)
        if d["streams"] == 1:
            del d["streams"]
        return d

    @classmethod
    def from_dict(cls, d: dict) -> SelectConfig:
        """The inverse of :meth:`to_dict`: a dict without ``streams`` is stream version 1."""
        if not isinstance(d, dict):
            raise TypeError(f"a SelectConfig must be read from a dict, got {type(d).__name__}")
        unknown = set(d) - {f.name for f in fields(cls)}
        if unknown:
            raise ValueError(f"unknown SelectConfig fields: {sorted(unknown)}")
        return cls(**{"streams": 1, **d})


#: ``reproduce-v1`` on the vectorized engine: 8 environments, one gradient step of 256 per 4
#: environment steps (the same 64 replayed transitions per environment step as reproduce-v1,
#: in 4x fewer, larger updates); ~2x its speed, 1-5 points below it over 5 seeds (docs/rl.md)
_FAST = {
    "hidden": [256, 256],
    "lr": 1e-3,
    "target_every": 500,
    "n_step": 5,
    "n_envs": 8,
    "replay_ratio": 0.25,
    "batch_size": 256,
}

#: Named training recipes: DDQNConfig overrides over the defaults (``hsr train --recipe NAME``,
#: ``hsr reproduce``'s Protocol). What they are and how well they learn: docs/rl.md (success
#: follows the number of gradient updates); their speeds: docs/benchmarks.md.
RECIPES: dict[str, dict] = {
    #: the recipe of the shipped laser policy and of ``hsr reproduce``: one environment, one
    #: gradient step of 64 per environment step, n-step returns
    "reproduce-v1": {"hidden": [256, 256], "lr": 1e-3, "target_every": 500, "n_step": 5},
    "fast": _FAST,
    #: ``fast`` replaying 32 transitions per environment step (one update of 256 per 8 steps):
    #: 1.6x ``fast``'s speed, 12 points below reproduce-v1
    "fast32": {**_FAST, "replay_ratio": 0.125},
    #: ``fast`` replaying 16 per step (stable-baselines3's DQN defaults replay 8: batch 32 every
    #: 4 steps): 2.3x ``fast``'s speed, 27 points below reproduce-v1
    "fast16": {**_FAST, "replay_ratio": 0.0625},
    #: ``fast`` with a 128x128 network (about 4x fewer multiply-adds per sample) and one update
    #: of 128 per 2 environment steps (64 replayed transitions per step, in 2x fewer updates
    #: than reproduce-v1): 9 points below it
    "lean": {**_FAST, "hidden": [128, 128], "replay_ratio": 0.5, "batch_size": 128},
}

_INT_FIELDS = {f.name for f in fields(DDQNConfig) if f.type in (int, "int")}
_FLOAT_FIELDS = {f.name for f in fields(DDQNConfig) if f.type in (float, "float")}
