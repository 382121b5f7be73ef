"""Training: epsilon-greedy Double DQN on N environments at once, checkpoints and resume.

The loop is :class:`~hsr.rl.rollout.Rollout` (act on all N lanes in one forward pass, step
them, feed the one replay buffer, let the agent learn on its schedule) plus the bookkeeping:
episode numbering, metrics rows, checkpoints. Episodes are numbered in the order they start
(lanes in order within a step) and each is reset with the seed
:func:`hsr.seeds.train_episode_seed` derives from (config.seed, episode number), so a run
is fixed by its config (seed and ``n_envs`` included).

Checkpoints are taken after the first batched step past every ``checkpoint_every`` steps
(and at the start and the end), written atomically, and hold everything the rest of the run
depends on: both networks, the optimizer, the replay buffer, the RNG states, the counters,
and each lane's episode so far (its seed and actions: a resumed run rebuilds it by replaying
them). A run resumed after a crash, even a SIGKILL, repeats exactly what the uninterrupted
run would have done; at most the steps since the last checkpoint are redone. (Extending a
finished run with a larger ``total_steps`` starts new episodes where it had cut its last.)

With a :class:`~hsr.rl.config.SelectConfig` (``hsr train --select-every``), the greedy policy
is also evaluated every ``select.every`` steps and at the end, on environments of its own (and
on the selection's own seed stream, :mod:`hsr.seeds`), and
``policy.pt`` holds the best weights so far; ``selection.csv`` lists every evaluation. The
evaluations read the agent and touch nothing training uses, so the learning itself is that of
the run without selection, bit for bit; their history and the best weights are in the
checkpoints, so a resumed run selects as the uninterrupted one.
"""

from __future__ import annotations

import csv
import os
import random
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from dataclasses import fields as dc_fields
from pathlib import Path

import numpy as np
import torch

from hsr._io import atomic_write
from hsr.rl.agent import DDQNAgent
from hsr.rl.config import DDQNConfig, SelectConfig
from hsr.rl.policy import load_versioned, save_policy, save_versioned
from hsr.rl.replay import ReplayBuffer
from hsr.rl.rollout import Rollout
from hsr.seeds import train_episode_seed

CHECKPOINT_FORMAT = "hsr-checkpoint"
#: 2: N environments, mid-episode lane states, metrics row count; 3: the checksummed container
#: of hsr.rl.policy (version 2 files are still read, without a checksum)
CHECKPOINT_VERSION = 3
CHECKPOINT_NAME = "checkpoint.pt"
POLICY_NAME = "policy.pt"
METRICS_NAME = "metrics.csv"
SELECTION_NAME = "selection.csv"
RUN_FILES = (CHECKPOINT_NAME, POLICY_NAME, METRICS_NAME, SELECTION_NAME)
SELECTION_FIELDS = ("step", "goals", "collisions", "success", "best")
#: the run's description (``meta``) a resumed run must match
RUN_FIELDS = ("sensor", "layout", "estimator", "world", "aperture", "mark_unseen", "reward", "select")
#: what a field absent from ``meta`` means (a run made before the field, or left at its default)
RUN_DEFAULTS = {"reward": {}, "select": {}}


def observation_layout(env) -> str:
    """A name for the observation the environment produces (policies are checked against it)."""
    u = getattr(env, "unwrapped", env)
    layout = getattr(u, "observation_layout", None)
    return str(layout) if layout else f"box{env.observation_space.shape[0]}"


@dataclass
class TrainResult:
    steps: int
    episodes: int
    wall_s: float
    out_dir: Path
    #: the selection evaluations (rows of selection.csv as dicts); empty without selection
    selection: list = field(default_factory=list)
    #: the training step whose weights policy.pt holds (``steps`` without selection)
    policy_step: int = 0


class _Selection:
    """The best greedy policy so far (:class:`~hsr.rl.config.SelectConfig`): evaluates the
    agent on environments of its own and keeps the best online weights."""

    def __init__(self, config: SelectConfig, envs: list) -> None:
        from hsr.rl.evaluate import minutes_to_steps  # (evaluate imports this module)

        self.config, self.envs = config, envs
        self.steps = minutes_to_steps(envs[0], config.minutes)
        self.history: list[dict] = []
        self.best: dict | None = None  # the best row's online weights (copies)
        self.best_step = 0

    def due(self, before: int, after: int, last: bool) -> bool:
        """An evaluation is due after the steps ``before`` .. ``after``: a multiple of
        ``every`` was passed, or the run ends here."""
        return after // self.config.every > before // self.config.every or last

    def evaluate(self, agent: DDQNAgent, step: int) -> dict:
        from hsr.rl.evaluate import run_repeats, success_rate

        cfg = self.config
        reps = run_repeats(
            agent, self.envs, list(range(cfg.repeats)), self.steps, cfg.seed, False, None, "select", cfg.streams
        )
        goals, collisions = sum(r["goals"] for r in reps), sum(r["collisions"] for r in reps)
        success = success_rate(goals, collisions)
        best = not self.history or success > max(r["success"] for r in self.history)
        if best:
            self.best = {k: v.detach().clone() for k, v in agent.online.state_dict().items()}
            self.best_step = step
        row = {"step": step, "goals": goals, "collisions": collisions, "success": success, "best": int(best)}
        self.history.append(row)
        return row

    def state(self) -> dict:
        return {"history": [dict(r) for r in self.history], "best": self.best, "best_step": self.best_step}

    def load_state(self, d: dict) -> None:
        self.history = [dict(r) for r in d["history"]]
        self.best, self.best_step = d["best"], int(d["best_step"])


@dataclass
class EpisodeStats:
    """One lane's episode so far: what its metrics row will say."""

    episode: int
    pursued: int  # the goal index being pursued (per-goal columns)
    n_goals: int
    ret: float = 0.0
    length: int = 0
    loss_sum: float = 0.0
    loss_n: int = 0
    epsilon: float = 0.0
    succ: list = field(default_factory=list)
    coll: list = field(default_factory=list)

    def __post_init__(self) -> None:
        self.succ = list(self.succ) or [0] * self.n_goals
        self.coll = list(self.coll) or [0] * self.n_goals

    def row(self, step: int, wall_s: float) -> dict:
        row = {
            "episode": self.episode,
            "step": step,
            "return": round(self.ret, 4),
            "length": self.length,
            "goals": sum(self.succ),
            "collisions": sum(self.coll),
            "epsilon": round(self.epsilon, 4),
            "loss": round(self.loss_sum / self.loss_n, 6) if self.loss_n else "",
            "wall_s": round(wall_s, 2),
        }
        row.update({f"goal{k}_success": self.succ[k] for k in range(self.n_goals)})
        row.update({f"goal{k}_collision": self.coll[k] for k in range(self.n_goals)})
        return row

    def state(self) -> dict:
        return {f.name: getattr(self, f.name) for f in dc_fields(self)}


def _metric_fields(n_goals: int) -> list[str]:
    base = ["episode", "step", "return", "length", "goals", "collisions", "epsilon", "loss", "wall_s"]
    return base + [f"goal{k}_success" for k in range(n_goals)] + [f"goal{k}_collision" for k in range(n_goals)]


def _rng_state(rng: np.random.Generator) -> dict:
    return {
        "numpy": rng.bit_generator.state,
        "python": random.getstate(),
        "torch": torch.get_rng_state(),
    }


def _set_rng_state(rng: np.random.Generator, state: dict) -> None:
    rng.bit_generator.state = state["numpy"]
    random.setstate(state["python"])
    torch.set_rng_state(state["torch"])


def save_checkpoint(
    path: Path,
    agent: DDQNAgent,
    replay: ReplayBuffer,
    rng,
    counters: dict,
    meta: dict,
    lanes: dict | None = None,
    selection: dict | None = None,
) -> None:
    """Checksummed, atomic; refused (ValueError) when the agent holds non-finite values."""
    rb = replay.state_dict()
    contents = {
        "config": agent.config.to_dict(),
        "meta": meta,
        "counters": counters,
        "agent": agent.state_dict(),
        "replay": {k: (torch.from_numpy(v) if isinstance(v, np.ndarray) else v) for k, v in rb.items()},
        "rng": _rng_state(rng),
        "lanes": lanes,
        "selection": selection,
    }
    save_versioned(path, CHECKPOINT_FORMAT, CHECKPOINT_VERSION, contents, "checkpoint", finite=("agent",))


#: what a checkpoint must hold (the nested keys are checked by load_checkpoint)
_CHECKPOINT_KEYS = {"config": dict, "meta": dict, "counters": dict, "agent": dict, "replay": dict, "rng": dict}


def load_checkpoint(path: Path) -> dict:
    """The contents of a checkpoint; ValueError naming the file and what is wrong with it
    (unreadable, checksum, a missing part, non-finite weights)."""
    # weights_only=False for the payload (verified by its checksum first): a checkpoint also
    # holds RNG states and numpy lane states (the run's own files only).
    blob = load_versioned(
        path,
        CHECKPOINT_FORMAT,
        CHECKPOINT_VERSION,
        "checkpoint",
        required=_CHECKPOINT_KEYS,
        finite=("agent",),
        legacy=(2,),
        weights_only=False,
    )
    for part, keys in (
        ("counters", ("step", "episode", "wall_s")),
        ("rng", ("numpy", "python", "torch")),
        ("agent", ("online", "target", "optimizer", "updates")),
        ("replay", ("capacity", "obs_dim", "obs", "next_obs", "actions", "rewards", "terminated", "discounts")),
    ):
        missing = [k for k in keys if k not in blob[part]]
        if missing:
            raise ValueError(f"{path}: checkpoint's {part!r} has no {', '.join(map(repr, missing))}")
    return blob


def _write_csv(path: Path, fields, rows: list[dict]) -> None:
    def write(tmp: str) -> None:
        with open(tmp, "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=list(fields))
            w.writeheader()
            w.writerows(rows)

    atomic_write(path, write)


def _truncate_metrics(path: Path, fields: list[str], rows_kept: int) -> None:
    """Keep the header and the first ``rows_kept`` rows (work after the last checkpoint is
    redone and must not be counted twice)."""
    rows = []
    if path.exists():
        with open(path, newline="") as f:
            rows = list(csv.DictReader(f))[:rows_kept]
    _write_csv(path, fields, rows)


def _remove_stale_temporaries(out: Path) -> None:
    """Temporary files of atomic writes that a SIGKILL interrupted (``.NAME.*.tmp``)."""
    for name in RUN_FILES:
        for tmp in out.glob(f".{name}.*.tmp"):
            tmp.unlink(missing_ok=True)


def _contract_fields(env) -> dict:
    """What a planner needs to act as the policy was trained (:class:`hsr.PolicyContract`: the
    scales, velocities, control period, goal radius, slot angles), recorded in the policy's meta;
    nothing for an environment that is not a NavEnv."""
    if not hasattr(getattr(env, "unwrapped", env), "goal_distance_scale"):
        return {}
    from hsr.planner import PolicyContract

    return PolicyContract.from_env(env).to_dict()


def _check_resume(out: Path, blob: dict | None, config: DDQNConfig | None, meta: dict) -> None:
    """Refuse to resume a run into something else: a missing checkpoint beside metrics, a
    different config field or run description (named)."""
    if blob is None:
        if (out / METRICS_NAME).exists():
            raise ValueError(
                f"--resume: {out} has {METRICS_NAME} but no {CHECKPOINT_NAME} to resume from "
                "(start a new run with --force to discard it)"
            )
        return
    saved = DDQNConfig.from_dict(blob["config"]).to_dict()
    if config is not None:
        for name, value in config.to_dict().items():
            if saved.get(name) != value:
                raise ValueError(
                    f"--resume: the checkpoint in {out} was trained with a different config: "
                    f"{name}={saved.get(name)!r}, not {value!r}"
                )
    for name in RUN_FIELDS:
        if name in RUN_DEFAULTS:
            mine, theirs = meta.get(name, RUN_DEFAULTS[name]), blob["meta"].get(name, RUN_DEFAULTS[name])
        elif name in meta and name in blob["meta"]:
            mine, theirs = meta[name], blob["meta"][name]
        else:
            continue
        if mine != theirs:
            raise ValueError(f"--resume: the checkpoint in {out} was trained with {name} {theirs!r}, not {mine!r}")


def train(
    make_env: Callable[[], object],
    total_steps: int,
    out_dir: str | os.PathLike,
    config: DDQNConfig | None = None,
    checkpoint_every: int = 10_000,
    resume: bool = False,
    progress: bool = True,
    meta: dict | None = None,
    on_step: Callable[[dict], None] | None = None,
    overwrite: bool = False,
    select: SelectConfig | None = None,
) -> TrainResult:
    """Train a DDQN on ``config.n_envs`` environments from ``make_env()`` for ``total_steps``
    environment steps (all environments together) into ``out_dir``.

    Writes ``metrics.csv`` (one row per episode), ``checkpoint.pt`` and ``policy.pt``. With
    ``resume``, continues from ``checkpoint.pt`` (its config and run description win; a
    different one given here is an error naming the field). A folder that already holds a run
    is refused unless ``resume`` or ``overwrite``. ``on_step`` receives a dict per
    environment step (``lane`` says which environment; for recordings). ``select``: keep the
    best greedy policy (:class:`~hsr.rl.config.SelectConfig`; part of the run's description,
    so a resumed run must be given the same).
    """
    if int(total_steps) != total_steps or total_steps < 1:
        raise ValueError(f"total_steps must be an integer >= 1, got {total_steps!r}")
    if int(checkpoint_every) != checkpoint_every or checkpoint_every < 1:
        raise ValueError(f"checkpoint_every must be an integer >= 1, got {checkpoint_every!r}")
    total_steps = int(total_steps)
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out {out} is a file, not a run directory")
    ckpt_path, metrics_path = out / CHECKPOINT_NAME, out / METRICS_NAME
    meta = dict(meta or {})
    if select is not None and not isinstance(select, SelectConfig):
        raise TypeError(f"select must be a SelectConfig, got {type(select).__name__}")
    if select is not None and select.enabled:
        meta["select"] = select.to_dict()
    if not resume and not overwrite and out.is_dir():
        found = [n for n in RUN_FILES if (out / n).exists()]
        if found:
            raise FileExistsError(
                f"--out {out} already holds a run ({', '.join(found)}): continue it with "
                "--resume, or overwrite it with --force"
            )
    out.mkdir(parents=True, exist_ok=True)
    _remove_stale_temporaries(out)

    blob = None
    if resume:
        blob = load_checkpoint(ckpt_path) if ckpt_path.exists() else None
        _check_resume(out, blob, config, meta)
        if blob is not None:
            config = DDQNConfig.from_dict(blob["config"])
            meta = {**blob["meta"], **meta}
    config = config or DDQNConfig()

    envs = [make_env() for _ in range(config.n_envs)]
    # the selection's own environments, made before anything is seeded (as the training's)
    selection = None
    if meta.get("select"):
        selection = _Selection(
            SelectConfig.from_dict(meta["select"]), [make_env() for _ in range(meta["select"]["repeats"])]
        )
    env0 = envs[0]
    obs_dim, n_actions = int(env0.observation_space.shape[0]), int(env0.action_space.n)
    layout = observation_layout(env0)
    world = getattr(getattr(env0, "unwrapped", env0), "world", None)
    n_goals = len(world.goals) if world is not None else 16
    fields = _metric_fields(n_goals)

    random.seed(config.seed)
    torch.manual_seed(config.seed)
    rng = np.random.default_rng(config.seed)
    agent = DDQNAgent(obs_dim, n_actions, config)
    replay = ReplayBuffer(config.buffer_size, obs_dim)
    rollout = Rollout(agent, envs, replay)
    stats: list[EpisodeStats | None] = [None] * rollout.n
    step = episode = rows = 0
    wall_before = 0.0
    if blob is not None:
        if (
            int(blob["meta"].get("obs_dim", obs_dim)) != obs_dim
            or blob["meta"].get("observation_layout", layout) != layout
        ):
            raise ValueError(f"checkpoint {ckpt_path} was made for another observation layout")
        agent.load_state_dict(blob["agent"])
        replay.load_state_dict({k: (v.numpy() if torch.is_tensor(v) else v) for k, v in blob["replay"].items()})
        _set_rng_state(rng, blob["rng"])
        c = blob["counters"]
        step, episode, rows, wall_before = int(c["step"]), int(c["episode"]), int(c["rows"]), float(c["wall_s"])
        rollout.load_state_dict(blob["lanes"]["rollout"])
        stats = [None if s is None else EpisodeStats(**s) for s in blob["lanes"]["stats"]]
        if selection is not None and blob.get("selection"):
            selection.load_state(blob["selection"])
    _truncate_metrics(metrics_path, fields, rows)
    if selection is not None:
        _write_csv(out / SELECTION_NAME, SELECTION_FIELDS, selection.history)
    meta.update(obs_dim=obs_dim, observation_layout=layout)
    meta.update({k: v for k, v in _contract_fields(env0).items() if k not in meta})

    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=total_steps, initial=step, unit="step", dynamic_ncols=True, smoothing=0.05)
    recent = deque(maxlen=20)  # (goals, collisions) of recent episodes
    start = time.perf_counter()

    def wall() -> float:
        return wall_before + time.perf_counter() - start

    def checkpoint() -> None:
        counters = {"step": step, "episode": episode, "rows": rows, "wall_s": wall()}
        lanes = {"rollout": rollout.state_dict(), "stats": [None if s is None else s.state() for s in stats]}
        sel = selection.state() if selection is not None else None
        save_checkpoint(ckpt_path, agent, replay, rng, counters, meta, lanes, sel)
        if selection is not None and selection.best is not None:
            save_policy(out / POLICY_NAME, agent, layout, {**meta, "steps": selection.best_step}, selection.best)
        else:
            save_policy(out / POLICY_NAME, agent, layout, {**meta, "steps": step})

    if blob is None:
        checkpoint()  # a run on disk always has a checkpoint to resume from
    last_ckpt = step

    with open(metrics_path, "a", newline="") as mf:
        writer = csv.DictWriter(mf, fieldnames=fields)

        def end_episode(lane: int, at_step: int) -> None:
            nonlocal rows
            s = stats[lane]
            writer.writerow(s.row(at_step, wall()))
            rows += 1
            recent.append((sum(s.succ), sum(s.coll)))
            stats[lane] = None

        while step < total_steps:
            for lane in range(rollout.n):  # lanes without an episode start one, in lane order
                if stats[lane] is None:
                    info = rollout.reset(lane, train_episode_seed(config.seed, episode))
                    stats[lane] = EpisodeStats(episode, int(info.get("goal_index", 0)), n_goals)
                    episode += 1
            k = min(rollout.n, total_steps - step)
            eps = config.epsilon(step)
            last = step + k >= total_steps
            st = rollout.step(eps, rng, lanes=k, cut=last)
            loss = st.losses[-1] if st.losses else None
            loss_sum, loss_n = sum(st.losses), len(st.losses)  # every lane shares this step's updates
            rewards, ended = st.rewards.tolist(), (st.ended | last).tolist()
            for i in range(k):
                s, info = stats[i], st.infos[i]
                s.ret += rewards[i]
                s.length += 1
                s.epsilon = eps
                s.loss_sum += loss_sum
                s.loss_n += loss_n
                if info.get("goal_reached"):
                    s.succ[s.pursued] += 1
                if info.get("collision"):
                    s.coll[s.pursued] += 1
                s.pursued = int(info.get("goal_index", s.pursued))
                if on_step is not None:
                    on_step(
                        {
                            "step": step + i + 1,
                            "episode": s.episode,
                            "lane": i,
                            "obs": st.next_obs[i],
                            "action": int(st.actions[i]),
                            "reward": float(st.rewards[i]),
                            "epsilon": eps,
                            "loss": loss,
                            "info": info,
                            "agent": agent,
                        }
                    )
                if ended[i]:
                    rollout.cut(i)
                    end_episode(i, step + i + 1)
            if selection is not None and selection.due(step, step + k, last):
                selection.evaluate(agent, step + k)
                _write_csv(out / SELECTION_NAME, SELECTION_FIELDS, selection.history)
            step += k
            if last:  # the lanes that sat out the final step end too
                for i in range(k, rollout.n):
                    if stats[i] is not None:
                        rollout.cut(i)
                        end_episode(i, step)
            mf.flush()
            if bar is not None:
                bar.update(k)
                g, c = sum(r[0] for r in recent), sum(r[1] for r in recent)
                bar.set_postfix(
                    eps=f"{eps:.2f}", success=f"{g / max(1, g + c):.0%}", goals=g, collisions=c, refresh=False
                )
            if step - last_ckpt >= checkpoint_every or step >= total_steps:
                mf.flush()
                checkpoint()
                last_ckpt = step
    if bar is not None:
        bar.close()
    for env in envs + (selection.envs if selection is not None else []):
        close = getattr(env, "close", None)
        if close:
            close()
    if selection is None:
        return TrainResult(step, episode, wall(), out, [], step)
    return TrainResult(step, episode, wall(), out, list(selection.history), selection.best_step)
