"""The paper's evaluation, end to end: plan the jobs, run them, write the results.

:func:`reproduce` trains one policy per sensor and training seed (5 by default) with the same
budget, then runs the paper's five tests and what the paper did not measure:

1. each policy on its own sensor, ``repeats`` x ``eval_minutes`` (Fig. 10);
2. the camera90 policy on every sensor, same protocol (Fig. 11a);
3. the same, ``repeats`` x ``finetune_minutes`` with online fine-tuning (Fig. 11b);
4. the camera360 policy on every sensor (Fig. 11c);
5. the same with fine-tuning (Fig. 11d);

plus the full transfer matrix (every policy on every sensor, 5-minute protocol: Tests 1, 2
and 4 are rows of it), a 60-minute greedy precision run per Table 3 cell, and the estimation
accuracy of both layouts and both estimator methods (:mod:`hsr.reproduce.jobs`). Every cell
gets the paper's metric per seed, the median over seeds, the IQM and a stratified bootstrap
CI; loaded policies are compared with the own policies by paired differences (:mod:`hsr.stats`).
Outputs, in ``out``: ``results.json`` (everything, with the protocol and the compute used),
``table3.csv``/``table3.md``, ``precision.md``, ``comparisons.md``, ``estimation.csv``/``.md``,
the PNG figures (:mod:`hsr.reproduce.report`), each only when its data exist (a laser-only
run has no estimation and no comparisons), and ``README.md``, which names and links only the
files the run wrote. Job results are cached in
``out/cache`` (or a ``cache`` folder that several output folders share) by a hash of their
config, so an interrupted run continues where it stopped and
a finished one only rewrites the outputs.
"""

from __future__ import annotations

import json
import math
import os
import platform
import statistics
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from hsr._io import atomic_write
from hsr.names import CAMERAS, ESTIMATORS, LAYOUTS, SENSORS, STUDY_ESTIMATORS
from hsr.reproduce.jobs import Job, _fov, cached_result
from hsr.reproduce.runner import run_jobs
from hsr.seeds import STREAMS, check_streams

#: The training settings of the shipped laser policy (docs/rl.md), over DDQNConfig's defaults:
#: n-step returns are what reach the paper's success rates in a few minutes of training.
RECIPE = {"hidden": [256, 256], "lr": 1e-3, "target_every": 500, "n_step": 5}


def recipes() -> dict:
    """Training recipes by name (DDQNConfig overrides): ``hsr.rl.config.RECIPES`` when the
    engine defines them, else today's :data:`RECIPE` as ``reproduce-v1``."""
    try:
        from hsr.rl.config import RECIPES
    except ImportError:
        return {"reproduce-v1": dict(RECIPE)}
    return {k: dict(v) for k, v in RECIPES.items()}


#: Policies the cross-loading tests load (Tests 2-3 and 4-5).
LOADED = ("camera90", "camera360")


@dataclass(frozen=True)
class Protocol:
    """What :func:`reproduce` runs. Times are simulated minutes (300 steps of 0.2 s each)."""

    sensors: tuple[str, ...] = SENSORS  #: policies trained and sensors evaluated
    layout: str = "paper"  #: slot layout of the cameras (hsr.PaperLayout / AlignedLayout)
    estimator: str = "paper"  #: estimator method of the cameras (the paper's Algorithms 1-3)
    #: cameras' beam aperture, radians (NavEnvConfig.aperture); None = the whole bin (the paper's)
    aperture: float | None = None
    mark_unseen: bool = False  #: cameras: beams outside the view are unknown (NavEnvConfig.mark_unseen)
    world: str | dict = "stage"  #: a built-in world's name, or a world file's World.to_dict()
    train_steps: int = 100_000  #: environment steps of training per policy
    seeds: tuple[int, ...] = (0, 1, 2, 3, 4)  #: training seeds: one policy per sensor and seed
    recipe: str = "reproduce-v1"  #: training recipe (:func:`recipes`), DDQNConfig overrides
    ddqn: dict = field(default_factory=dict)  #: further DDQNConfig overrides, over the recipe
    #: RewardConfig overrides (training and fine-tuning learn from it); empty = ROBOTIS's reward
    reward: dict = field(default_factory=dict)
    checkpoint_every: int = 10_000  #: training steps between checkpoints (resume granularity)
    #: keep the best greedy policy of training, evaluated every this many steps on the
    #: selection seed (hsr.rl.SelectConfig's other defaults); 0 = the last policy (the paper's)
    select_every: int = 0
    repeats: int = 5  #: repeats per evaluation (the paper: 5)
    eval_minutes: float = 5.0  #: Tests 1, 2, 4 and the transfer matrix (the paper: 5)
    finetune_minutes: float = 60.0  #: Tests 3 and 5, fine-tuning online (the paper: 60)
    precision_minutes: float = 60.0  #: one long greedy run per policy and Table 3 cell (not in the paper)
    eval_seed: int = 0  #: seeds the evaluation episodes (the same for every policy)
    #: the seed-stream version of the evaluations, fine-tunings, precision runs and selection
    #: (hsr.seeds): 2 = each on a stream of its own, apart from training's; 1 = the legacy
    #: derivation (evaluation seed 0's repeat k replays training seed k's episodes), kept to
    #: read and re-render results made with it: its jobs have the keys they had
    streams: int = STREAMS
    estimation_steps: int = 3_000  #: steps per (sensor, layout, estimator) accuracy run
    estimation_layouts: tuple[str, ...] = LAYOUTS
    estimation_estimators: tuple[str, ...] = STUDY_ESTIMATORS
    curve_bins: int = 20  #: training-step bins of the learning curves (Fig. 9)

    def __post_init__(self) -> None:
        unknown = [s for s in self.sensors if s not in SENSORS]
        if unknown or not self.sensors:
            raise ValueError(f"sensors: unknown {unknown}; choose from {SENSORS}")
        if len(set(self.sensors)) != len(self.sensors):
            raise ValueError("sensors: listed twice")
        if self.layout not in LAYOUTS or not set(self.estimation_layouts) <= set(LAYOUTS):
            raise ValueError(f"layout: choose from {LAYOUTS}")
        if self.estimator not in ESTIMATORS or not set(self.estimation_estimators) <= set(ESTIMATORS):
            raise ValueError(f"estimator: choose from {ESTIMATORS}")
        if self.recipe not in recipes():
            raise ValueError(f"recipe: unknown {self.recipe!r}; choose from {sorted(recipes())}")
        for name in ("train_steps", "repeats", "estimation_steps", "checkpoint_every", "curve_bins"):
            v = getattr(self, name)
            if not isinstance(v, int) or isinstance(v, bool) or v < 1:
                raise ValueError(f"{name} must be an integer >= 1, got {v!r}")
        check_streams(self.streams, "streams")
        select = self.select_config()
        if select is not None and self.streams == 1 and select.seed == self.eval_seed:
            # on the legacy stream the selection's goal sequences are this evaluation seed's
            raise ValueError(f"eval_seed {self.eval_seed} is the selection's seed: the policies were chosen on it")
        if (
            not self.seeds
            or any(not isinstance(s, int) or isinstance(s, bool) or s < 0 for s in self.seeds)
            or len(set(self.seeds)) != len(self.seeds)
        ):
            raise ValueError(f"seeds must be distinct integers >= 0, got {self.seeds!r}")
        for name in ("eval_minutes", "finetune_minutes", "precision_minutes"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be > 0, got {v!r}")
        if self.aperture is not None and not (
            isinstance(self.aperture, (int, float))
            and not isinstance(self.aperture, bool)
            and math.isfinite(self.aperture)
            and self.aperture > 0
        ):
            raise ValueError(f"aperture must be None or > 0 radians, got {self.aperture!r}")
        if not isinstance(self.mark_unseen, bool):
            raise TypeError(f"mark_unseen must be a bool, got {type(self.mark_unseen).__name__}")
        if not isinstance(self.ddqn, dict):
            raise ValueError(f"ddqn must be a dict of DDQNConfig overrides, got {self.ddqn!r}")
        self.config(0)  # ValueError names the field
        self.reward_config()  # likewise

    @classmethod
    def quick(cls, **overrides) -> Protocol:
        """The whole pipeline on a tiny budget (minutes on two cores): the plumbing, not results."""
        base = dict(
            train_steps=1_500,
            checkpoint_every=500,
            seeds=(0, 1),
            repeats=2,
            eval_minutes=0.5,
            finetune_minutes=1.0,
            precision_minutes=1.0,
            estimation_steps=100,
            curve_bins=5,
            ddqn={"learning_starts": 200, "eps_decay_steps": 1_000, "buffer_size": 5_000},
        )
        ddqn = {**base.pop("ddqn"), **overrides.pop("ddqn", {})}  # --set adds to the tiny budget
        return cls(**{**base, **overrides, "ddqn": ddqn})

    def config(self, seed: int) -> dict:
        """The full DDQNConfig (as a dict) of the policy trained with ``seed``: DDQNConfig's
        defaults, then the recipe, then ``ddqn``."""
        from hsr.rl import DDQNConfig

        return DDQNConfig.from_dict(
            {**DDQNConfig().to_dict(), **recipes()[self.recipe], **self.ddqn, "seed": seed}
        ).to_dict()

    def select_config(self):
        """The training's SelectConfig, or None when training keeps the last policy."""
        from hsr.rl.config import SelectConfig

        if isinstance(self.select_every, bool) or not isinstance(self.select_every, int) or self.select_every < 0:
            raise ValueError(f"select_every must be an integer >= 0, got {self.select_every!r}")
        return SelectConfig(every=self.select_every, streams=self.streams) if self.select_every else None

    def reward_config(self):
        """The environment's RewardConfig: ROBOTIS's, with ``reward`` over it."""
        from hsr.sim import RewardConfig

        if not isinstance(self.reward, dict):
            raise ValueError(f"reward must be a dict of RewardConfig overrides, got {self.reward!r}")
        return RewardConfig.from_dict(self.reward)

    def to_dict(self) -> dict:
        d = asdict(self)
        for k, v in d.items():
            if isinstance(v, tuple):
                d[k] = list(v)
        return d


@dataclass
class Plan:
    """The jobs of a protocol, by role."""

    train: dict  #: (sensor, seed) -> Job
    transfer: dict  #: (policy sensor, seed, sensor) -> Job (``repeats`` x 5 minutes, greedy)
    finetune: dict  #: (policy sensor, seed, sensor) -> Job (``repeats`` x 60 minutes, fine-tuning)
    precision: dict  #: (policy sensor, seed, sensor) -> Job (one 60-minute greedy run)
    estimation: dict  #: (layout, estimator, sensor) -> Job

    def all(self) -> list[Job]:
        """Every job once: roles can share a job (camera360's estimation runs are one per
        layout, whatever the estimator: see :func:`env_params`)."""
        jobs = [
            *self.train.values(),
            *self.estimation.values(),
            *self.finetune.values(),
            *self.precision.values(),
            *self.transfer.values(),
        ]
        return list({j.key: j for j in jobs}.values())


#: The (layout, estimator) a job names where neither matters (the laser; a layout without
#: unknown slots): a fixed cache-key name, not the library's default, so that changing the
#: default keeps every cached job.
IDLE_VARIANT = ("paper", "reproject")


def env_params(protocol: Protocol, sensor: str, layout: str | None = None, estimator: str | None = None) -> dict:
    """The environment part of a job's parameters: ``protocol``'s camera settings (or
    ``layout``/``estimator``). The homogenizer options appear only when set, so the paper's
    jobs keep their keys and every variant that runs the same work shares its job."""
    pr = protocol
    # The laser has no layout or estimator: its jobs are shared by every protocol variant.
    if sensor == "laser":
        return _with_reward(pr, {"layout": IDLE_VARIANT[0], "estimator": IDLE_VARIANT[1], "world": pr.world})
    out = {"layout": layout or pr.layout, "estimator": estimator or pr.estimator, "world": pr.world}
    # A layout with no unknown slot (two 180-degree cameras, in either layout) never runs the
    # estimator, so its jobs are shared by every estimator, under IDLE_VARIANT's name, unless
    # beams outside a camera's view are made unknown (mark_unseen).
    if not pr.mark_unseen and not _has_unknown_slots(out["layout"], sensor):
        out["estimator"] = IDLE_VARIANT[1]
    if pr.aperture is not None:
        out["aperture"] = float(pr.aperture)
    if pr.mark_unseen:
        out["mark_unseen"] = True
    return _with_reward(pr, out)


def _with_reward(pr: Protocol, out: dict) -> dict:
    # Only a changed reward enters a job's parameters, so ROBOTIS's jobs keep their keys.
    if pr.reward:
        out["reward"] = {k: float(pr.reward[k]) for k in sorted(pr.reward)}
    return out


def _has_unknown_slots(layout: str, sensor: str) -> bool:
    from hsr.layout import make_layout

    return make_layout(layout, _fov(sensor)).unknown_slots.size > 0


def stream_params(protocol: Protocol, purpose: str) -> dict:
    """The seed-stream part of an evaluation job's parameters (:mod:`hsr.seeds`): the
    stream version and the run's purpose; nothing on the legacy version 1, so the jobs made
    with it keep their keys (and their cached results stay readable)."""
    if protocol.streams == 1:
        return {}
    return {"streams": protocol.streams, "purpose": purpose}


def estimation_job(protocol: Protocol, layout: str, estimator: str, sensor: str, median: bool = False) -> Job:
    """The accuracy run of one camera, layout and estimator under ``protocol``'s homogenizer
    options (``median``: also the medians and the measured/estimated split, the ablation's)."""
    pr = protocol
    params = {
        "sensor": sensor,
        **env_params(pr, sensor, layout, estimator),
        "steps": pr.estimation_steps,
        "seed": pr.eval_seed,
        "references": ["laser", "slot"],
    }
    if median:
        params["median"] = True
    return Job("estimation", params)


def plan(protocol: Protocol) -> Plan:
    """Every job of ``protocol`` (nothing runs)."""
    pr = protocol

    def env(sensor: str) -> dict:
        return env_params(pr, sensor)

    # Only a selecting training has "select" in its parameters: the others keep their keys.
    select = pr.select_config()
    train = {}
    for s in pr.sensors:
        for seed in pr.seeds:
            train[s, seed] = Job(
                "train",
                {
                    "sensor": s,
                    **env(s),
                    "steps": pr.train_steps,
                    "config": pr.config(seed),
                    "checkpoint_every": pr.checkpoint_every,
                    **({"select": select.to_dict()} if select is not None else {}),
                },
            )

    def evals(cells, minutes, finetune, repeats, purpose):
        out = {}
        for ps, s in cells:
            for seed in pr.seeds:
                out[ps, seed, s] = Job(
                    "eval",
                    {
                        "policy_job": train[ps, seed].key,
                        "policy_sensor": ps,
                        "policy_seed": seed,
                        "sensor": s,
                        **env(s),
                        "minutes": float(minutes),
                        "finetune": finetune,
                        "seed": pr.eval_seed,
                        "repeats": repeats,
                        **stream_params(pr, purpose),
                    },
                )
        return out

    loaded = [p for p in LOADED if p in pr.sensors]
    transfer = evals([(ps, s) for ps in pr.sensors for s in pr.sensors], pr.eval_minutes, False, pr.repeats, "eval")
    finetune = evals([(ps, s) for ps in loaded for s in pr.sensors], pr.finetune_minutes, True, pr.repeats, "finetune")
    # The precision run: Table 3's greedy cells (own policy; the loaded policies on every sensor).
    cells = [(s, s) for s in pr.sensors] + [(ps, s) for ps in loaded for s in pr.sensors if s != ps]
    precision = evals(cells, pr.precision_minutes, False, 1, "precision")
    estimation = {}
    for layout in pr.estimation_layouts:
        for est in pr.estimation_estimators:
            for s in CAMERAS:
                if s in pr.sensors:
                    estimation[layout, est, s] = estimation_job(pr, layout, est, s)
    return Plan(train, transfer, finetune, precision, estimation)


#: Environment steps per second of one worker, by (job kind, sensor): what :func:`budget`
#: assumes where the cache has no finished job of that kind to measure. Measured on the
#: project's 2-core VM with the per-repeat engine (docs/results/cache, December 2026).
DEFAULT_RATES = {
    ("train", "laser"): 320,
    ("train", "camera360"): 210,
    ("train", "camera"): 240,
    ("eval", "laser"): 6700,
    ("eval", "camera360"): 710,
    ("eval", "camera"): 1600,
    ("finetune", "laser"): 420,
    ("finetune", "camera360"): 260,
    ("finetune", "camera"): 335,
    ("estimation", "camera360"): 310,
    ("estimation", "camera"): 650,
}


def _rate_key(job: Job) -> tuple[str, str]:
    p = job.params
    kind = "finetune" if job.kind == "eval" and p["finetune"] else job.kind
    return kind, p["sensor"] if p["sensor"] in ("laser", "camera360") else "camera"


def _job_steps(job: Job) -> float:
    """Environment steps a job simulates (0.2 s per step)."""
    p = job.params
    if job.kind == "eval":
        return p["minutes"] * 300 * p["repeats"]
    return float(p["steps"])


def _cost(job: Job) -> float:
    """A rough relative duration, to start the longest jobs first (better packing)."""
    return _job_steps(job) / DEFAULT_RATES.get(_rate_key(job), 300)


def budget(p: Plan, cache: str | os.PathLike) -> dict:
    """What running ``p`` costs: jobs (by kind), how many are cached, and the estimated CPU
    seconds of the rest (one worker per job), from the rates of the cached jobs of the same
    kind and sensor class (their steps / wall_s), else :data:`DEFAULT_RATES`."""
    jobs = p.all()
    done = {j.key: cached_result(cache, j) for j in jobs}
    measured: dict = {}
    for j in jobs:
        r = done[j.key]
        if r is not None and r.get("wall_s"):
            measured.setdefault(_rate_key(j), []).append(_job_steps(j) / float(r["wall_s"]))
    rates = {**DEFAULT_RATES, **{k: statistics.median(v) for k, v in measured.items()}}
    kinds: dict = {}
    cpu = 0.0
    for j in jobs:
        k = kinds.setdefault(j.kind, {"jobs": 0, "cached": 0, "cpu_s": 0.0})
        k["jobs"] += 1
        if done[j.key] is not None:
            k["cached"] += 1
            continue
        s = _job_steps(j) / rates.get(_rate_key(j), 300)
        k["cpu_s"] += s
        cpu += s
    return {
        "jobs": len(jobs),
        "cached": sum(r is not None for r in done.values()),
        "cpu_s": cpu,
        "kinds": kinds,
        "measured_rates": sorted(measured),
    }


def reproduce(
    out: str | os.PathLike,
    protocol: Protocol | None = None,
    backend: str = "local",
    workers: int | None = None,
    log=None,
    cache: str | os.PathLike | None = None,
    versus: str | os.PathLike | None = None,
) -> dict:
    """Run ``protocol`` (default: the full one) and write every output into ``out``.

    ``cache``: where job results live (default ``out/cache``); variants of a protocol that
    share one reuse each other's common jobs (the laser's, the estimation runs).
    ``versus``: the output folder of another variant (e.g. the other estimator): every cell
    both have is compared, this run minus that one, paired on the evaluation seeds
    (``versus.md``). Returns the results dict (also ``out/results.json``)."""
    other = _load_versus(versus) if versus is not None else None
    protocol = protocol or Protocol()
    out = Path(out)
    cache = Path(cache) if cache is not None else out / "cache"
    out.mkdir(parents=True, exist_ok=True)
    p = plan(protocol)
    started = time.time()
    t0 = time.perf_counter()
    cpu0 = _cpu_s()
    to_run = sum(cached_result(cache, j) is None for j in p.all())
    # Stage 1: the trainings and the estimation runs; stage 2: the evaluations (they load the
    # policies stage 1 wrote).
    for stage in (
        [*p.train.values(), *p.estimation.values()],
        [*p.finetune.values(), *p.precision.values(), *p.transfer.values()],
    ):
        stage = sorted(stage, key=_cost, reverse=True)
        run_jobs(stage, cache, backend=backend, workers=workers, log=log)
    # A session that only rewrote the outputs from the cache is not compute: not logged.
    session = (
        None
        if not to_run
        else {
            "started": time.strftime("%Y-%m-%dT%H:%M:%S", time.localtime(started)),
            "wall_s": round(time.perf_counter() - t0, 1),
            "cpu_s": round(_cpu_s() - cpu0, 1),
            "backend": backend,
            "workers": workers or os.cpu_count(),
            "jobs_run": to_run,
        }
    )
    results = collect(out, protocol, p, session, cache)
    if other is not None:
        results["versus"] = versus_comparisons(results, other, os.path.relpath(versus, out))
    results["families"] = families(results)
    write_outputs(out, results)
    return results


#: The roles of a Plan, in the order :func:`run_roles` runs them (the trainings and estimation
#: runs first: the evaluations load the policies).
ROLES = ("train", "estimation", "transfer", "precision", "finetune")


def run_roles(
    protocol: Protocol,
    cache: str | os.PathLike,
    roles: tuple[str, ...],
    backend: str = "local",
    workers: int | None = None,
    log=None,
) -> int:
    """Run only the jobs of ``roles`` (of :data:`ROLES`) of ``protocol`` into ``cache``, the
    cached ones skipped, and write no output (:func:`reproduce` writes them once every job is
    cached): a study regenerated in stages, cheapest first (e.g. ``("transfer", "precision")``,
    the greedy evaluations, before ``("finetune",)``). Returns the number of jobs run."""
    unknown = [r for r in roles if r not in ROLES]
    if unknown or not roles:
        raise ValueError(f"roles: choose from {ROLES}, got {list(roles)}")
    p = plan(protocol)
    ran = 0
    for role in ROLES:
        if role in roles:
            jobs = sorted(getattr(p, role).values(), key=_cost, reverse=True)
            ran += sum(cached_result(cache, j) is None for j in {j.key: j for j in jobs}.values())
            run_jobs(jobs, cache, backend=backend, workers=workers, log=log)
    return ran


def _load_versus(folder: str | os.PathLike) -> dict:
    path = Path(folder) / "results.json"
    try:
        other = read_results(path)
    except ValueError as e:
        raise ValueError(f"versus: {e}") from e
    if not isinstance(other.get("transfer"), dict):
        raise ValueError(f"versus: {path} is not the results.json of hsr reproduce")
    return upgrade(other)


#: The Protocol fields versus.md names when two runs differ in them.
VERSUS_FIELDS = (
    "layout",
    "estimator",
    "aperture",
    "mark_unseen",
    "world",
    "recipe",
    "ddqn",
    "reward",
    "select_every",
    "train_steps",
    "repeats",
    "eval_minutes",
    "finetune_minutes",
)


def versus_comparisons(results: dict, other: dict, label: str) -> dict:
    """This run minus ``other`` on every (test, policy sensor, sensor) cell both evaluated with
    the same seeds and repeats: :func:`hsr.stats.paired_difference` (repeat r of training seed
    k of each run meets the same goal sequence when both used the same ``eval_seed``)."""
    from hsr import stats

    mine, theirs = results["protocol"], other["protocol"]
    if mine.get("eval_seed") != theirs.get("eval_seed"):
        raise ValueError(
            f"versus: evaluation seeds differ ({mine.get('eval_seed')} against "
            f"{theirs.get('eval_seed')}): the runs cannot be paired"
        )
    if mine.get("streams", 1) != theirs.get("streams", 1):  # a protocol without it ran on 1
        raise ValueError(
            f"versus: seed-stream versions differ ({mine.get('streams', 1)} against "
            f"{theirs.get('streams', 1)}): the runs met other goal sequences and cannot be paired"
        )
    # What makes the policies or their evaluations differ; a field an older results.json lacks
    # is the Protocol's default (Protocol.reward came later: absent is ROBOTIS's reward).
    default = Protocol().to_dict()
    diff = {
        k: (mine.get(k, default[k]), theirs.get(k, default[k]))
        for k in VERSUS_FIELDS
        if mine.get(k, default[k]) != theirs.get(k, default[k])
    }
    rows = []
    for block, test, minutes in (("transfer", "5min", "eval_minutes"), ("finetune", "60min", "finetune_minutes")):
        if mine.get(minutes, default[minutes]) != theirs.get(minutes, default[minutes]):
            continue  # runs of different lengths are not paired
        for ps, row in results.get(block, {}).items():
            for s, cell in row.items():
                o = other.get(block, {}).get(ps, {}).get(s)
                if not isinstance(o, dict) or not o.get("runs") or o.get("seeds") != cell["seeds"]:
                    continue
                if [len(r) for r in o["runs"]] != [len(r) for r in cell["runs"]]:
                    continue
                if o["runs"] == cell["runs"]:
                    continue  # the same jobs (the laser's, an idle estimator's): shared, no comparison
                rows.append(
                    {
                        "test": test,
                        "policy": ps,
                        "sensor": s,
                        **stats.paired_difference(cell["runs"], o["runs"]),
                        "seed_level": stats.paired_seed_level(cell["runs"], o["runs"]),
                    }
                )
    return {"other": label, "differs": {k: list(v) for k, v in diff.items()}, "cells": rows}


def _cpu_s() -> float:
    """CPU seconds of this process and of its finished children (the local worker pool; Ray's
    workers are not children, so a Ray session's CPU is its jobs' run time)."""
    import resource

    return sum(
        resource.getrusage(who).ru_utime + resource.getrusage(who).ru_stime
        for who in (resource.RUSAGE_SELF, resource.RUSAGE_CHILDREN)
    )


def _cell(results: list[dict], seeds) -> dict:
    """One evaluation cell from its jobs' results (one per training seed, in ``seeds`` order):
    the runs per seed and :func:`hsr.stats.summary` (per-seed medians, their median, IQM, CI)."""
    from hsr import stats

    runs = [[r["success"] for r in res["repeats"]] for res in results]
    flat = [r for res in results for r in res["repeats"]]
    return {
        "seeds": list(seeds),
        "runs": runs,
        "repeats": [r["success"] for r in flat],
        "goals": [r["goals"] for r in flat],
        "collisions": [r["collisions"] for r in flat],
        **stats.summary(runs),
    }


def _precision_stats(goals: list[int], collisions: list[int]) -> dict:
    """A precision cell's statistics from each seed's goals and collisions: success and Wilson
    interval per seed, their median, the runs pooled (evaluation noise only) and the
    seed-level interval of the mean success over the seeds (one run per seed: the two-stage
    bootstrap's second stage has nothing to resample, and the t interval is over the seeds)."""
    from hsr import stats

    success = [stats.success_rate(g, c) for g, c in zip(goals, collisions)]
    g, c = sum(goals), sum(collisions)
    return {
        "success": success,
        "ci": [list(stats.wilson_ci(a, b)) for a, b in zip(goals, collisions)],
        "median": statistics.median(success),
        "pooled": {"goals": g, "collisions": c, "success": stats.success_rate(g, c), "ci": list(stats.wilson_ci(g, c))},
        "seed_level": stats.seed_level_ci([[x] for x in success], "mean"),
    }


def _precision_cell(results: list[dict], seeds) -> dict:
    """A precision cell: one long greedy run per training seed, each with its Wilson interval,
    and the runs pooled (evaluation noise of these policies only; the spread over seeds is
    the per-seed values and the seed-level interval)."""
    runs = [res["repeats"][0] for res in results]
    goals, colls = [r["goals"] for r in runs], [r["collisions"] for r in runs]
    return {"seeds": list(seeds), "goals": goals, "collisions": colls, **_precision_stats(goals, colls)}


def _learning_curve(metrics: list[Path], steps: int, bins: int) -> dict:
    """Success during training, goals / (goals + collisions) per bin of training steps (an
    episode counts in the bin its last step falls in), per seed; the mean over seeds and its
    95 % bootstrap CI (resampling seeds; None with one seed) per bin."""
    import csv

    from hsr import stats

    edges = np.linspace(0, steps, bins + 1)
    per_seed = []
    for path in metrics:
        g, c = np.zeros(bins), np.zeros(bins)
        with open(path, newline="") as f:
            for row in csv.DictReader(f):
                k = min(bins - 1, max(0, int(np.searchsorted(edges, int(row["step"]), side="left")) - 1))
                g[k] += int(row["goals"])
                c[k] += int(row["collisions"])
        per_seed.append([float(a / (a + b)) if a + b else None for a, b in zip(g, c)])
    mean, ci = [], []
    for k in range(bins):
        vals = [s[k] for s in per_seed if s[k] is not None]
        mean.append(float(np.mean(vals)) if vals else None)
        band = stats.stratified_ci([vals], "mean") if len(vals) > 1 else None
        ci.append(None if band is None else list(band))
    return {"steps": [float(x) for x in (edges[:-1] + edges[1:]) / 2], "per_seed": per_seed, "mean": mean, "ci": ci}


def comparisons(transfer: dict, finetune: dict, sensors, streams: int = STREAMS) -> list[dict]:
    """The comparisons the discussion makes: every loaded policy (camera90, camera360, laser)
    against the sensor's own policy, greedy 5 minutes (Tests 2 and 4; paired on the same
    evaluation seeds), and fine-tuned for 60 minutes (Tests 3 and 5). A fine-tuning is on a
    stream of its own (``streams`` 2), so it is compared unpaired with the 5-minute runs; on
    the legacy stream 1 its repeat r started on the goal sequence of the 5-minute repeat r, and
    the pairs are kept. Each has the repeat-level difference (:func:`hsr.stats.paired_difference`)
    and ``seed_level`` (:func:`hsr.stats.paired_seed_level`, training seed k with seed k)."""
    from hsr import stats

    out = []
    for block, kind in ((transfer, "5min"), (finetune, "60min")):
        paired = kind == "5min" or streams == 1
        for ps in [p for p in (*LOADED, "laser") if p in block]:
            for s in sensors:
                if s == ps or s not in block[ps] or s not in transfer.get(s, {}):
                    continue
                a, b = block[ps][s]["runs"], transfer[s][s]["runs"]
                d = stats.paired_difference(a, b, paired=paired)
                out.append(
                    {
                        "a": {"policy": ps, "sensor": s, "test": kind},
                        "b": {"policy": s, "sensor": s, "test": "5min"},
                        **d,
                        "seed_level": stats.paired_seed_level(a, b, paired_repeats=paired),
                    }
                )
    return out


#: The version of results.json's layout (its ``schema`` field; a file without one is 1).
#: 2: ``seed_level`` intervals in every cell and comparison, ``families`` (Holm), the
#: protocol's seed-stream version ``streams``; the repeat-level ``ci`` fields are unchanged.
RESULTS_SCHEMA = 2


def check_schema(results: dict, source: str) -> int:
    """The schema version of ``results`` (1 when absent); ValueError naming ``source`` for
    anything else than a version this code reads."""
    v = results.get("schema", 1) if isinstance(results, dict) else None
    if isinstance(v, bool) or not isinstance(v, int) or not 1 <= v <= RESULTS_SCHEMA:
        raise ValueError(
            f"{source}: results schema {v!r} is not one this hsr reads (1 to {RESULTS_SCHEMA}; a newer hsr wrote it?)"
        )
    return v


def read_results(path: str | os.PathLike, study: str = "reproduce") -> dict:
    """A results.json of ``hsr reproduce`` (``study="reproduce"``) or of its ablation
    (``"ablation"``), its schema checked (ValueError naming the file)."""
    path = Path(path)
    try:
        results = json.loads(path.read_text())
    except (OSError, ValueError) as e:
        raise ValueError(f"cannot read {path}: {e}") from e
    ok = isinstance(results, dict) and (
        results.get("study") == "ablation" if study == "ablation" else "protocol" in results
    )
    if not ok:
        raise ValueError(
            f"{path} is not the results.json of hsr reproduce{' --ablation' if study == 'ablation' else ''}"
        )
    check_schema(results, str(path))
    return results


def upgrade(results: dict) -> dict:
    """``results`` (any schema this code reads) with every statistic of the current one
    recomputed from the runs it holds: each cell's :func:`hsr.stats.summary` (its seed-level
    interval; a one-seed file's cells hold only ``repeats``: they are its one seed's runs), the
    precision cells, the comparisons; a protocol without ``streams`` was run on the legacy
    stream 1. Nothing is run and no cache is read. ``versus`` and ``families``
    need the other run and the whole results: :func:`rerender` adds them."""
    import copy

    from hsr import stats

    out = copy.deepcopy(results)
    pr = out["protocol"] = {"streams": 1, **results["protocol"]}
    for block in ("transfer", "finetune"):
        for row in (out.get(block) or {}).values():
            for cell in row.values():
                if not cell.get("runs") and cell.get("repeats"):  # a one-seed file: its repeats
                    cell["runs"], cell["seeds"] = [list(cell["repeats"])], list(pr.get("seeds") or [0])[:1]
                if cell.get("runs"):
                    cell.update(stats.summary(cell["runs"]))
    for row in (out.get("precision") or {}).values():
        for cell in row.values():
            cell.update(_precision_stats(cell["goals"], cell["collisions"]))
    if out.get("transfer"):
        out["comparisons"] = comparisons(out["transfer"], out.get("finetune") or {}, out["sensors"], pr["streams"])
    out["schema"] = RESULTS_SCHEMA
    return out


def rerender(out: str | os.PathLike) -> dict:
    """Rewrite every output of a finished run in ``out`` from its results.json alone, with the
    statistics of the current schema (:func:`upgrade`; the run it was compared with, read from
    its own folder, for ``versus``; :func:`families`): no job runs and no cache is read, so a
    run evaluated on the legacy seed stream stays on it, and its pages say so."""
    out = Path(out)
    results = upgrade(read_results(out / "results.json"))
    if results.get("versus"):
        label = results["versus"]["other"]
        other = upgrade(_load_versus(out / label))
        results["versus"] = versus_comparisons(results, other, label)
    results["families"] = families(results)
    write_outputs(out, results)
    return results


#: The families of comparisons a results file holds, by key: (title, what each member tests).
FAMILIES = {
    "paper": (
        "ours vs the paper",
        "our IQM minus the paper's median, every distinct Table 3 cell with a paper value",
    ),
    "transfer": (
        "loaded policy vs own",
        "a loaded policy minus the sensor's own policy (comparisons.md)",
    ),
    "versus": (
        "this run vs the other variant",
        "this run minus the other on the same cell (versus.md)",
    ),
}


def paper_members(results: dict) -> list[dict]:
    """Every distinct Table 3 cell with a paper value (a cell two columns show, camera90's own
    policy and its 90-degree policy, counts once): our IQM minus the paper's median with the
    repeat-level interval shifted by the paper's value and the seed-level test against it."""
    from hsr import stats
    from hsr.reproduce.report import PAPER_TABLE3, TABLE3_CELLS, TABLE3_COLUMNS

    members: dict = {}
    for s in results.get("sensors") or []:
        for col, (policy, block), paper in zip(TABLE3_COLUMNS, TABLE3_CELLS, PAPER_TABLE3.get(s, ())):
            cell = ((results.get(block) or {}).get(policy or s) or {}).get(s)
            if paper is None or not cell or not cell.get("runs"):
                continue
            key = (block, policy or s, s)
            if key in members:
                members[key]["columns"].append(col.removesuffix("_median"))
                continue
            null = paper / 100
            ci = cell.get("ci")
            members[key] = {
                "label": f"{policy or s} policy on {s}, {'5 min' if block == 'transfer' else '60 min fine-tuned'}",
                "cell": list(key),
                "columns": [col.removesuffix("_median")],
                "paper": null,
                "estimate": cell["iqm"] - null,
                "ci": None if ci is None else [ci[0] - null, ci[1] - null],
                # the IQM moves with a shift of every run: the seed level of IQM - paper, against 0
                "seed_level": stats.seed_level_ci([np.asarray(r) - null for r in cell["runs"]], null=0.0),
            }
    return list(members.values())


def _member(label: str, d: dict) -> dict:
    return {"label": label, "estimate": d["diff"], "ci": d.get("ci"), "seed_level": d.get("seed_level")}


def _mark(sources: list[dict], fam: dict) -> None:
    """Each source entry (a comparison, a versus cell) gains ``holm``: its family's decision."""
    for src, m in zip(sources, fam["members"]):
        src["holm"] = {"family": fam["key"], "p": m["p"], "p_holm": m["p_holm"], "established": m["established"]}


def family(key: str, members: list[dict], name: str | None = None) -> dict:
    """A family of comparisons with Holm's correction over its members' seed-level p-values:
    each member gains ``p`` (its seed-level p-value, None without one), ``p_holm`` and
    ``established`` (Holm's decision at :data:`hsr.stats.ALPHA`); the family counts its
    ``size``, and how many are established, above and below 0."""
    from hsr import stats

    title, what = FAMILIES.get(key, (key, ""))
    ps = [(m.get("seed_level") or {}).get("p") for m in members]
    h = stats.holm(ps)
    for m, p, adj, rej in zip(members, ps, h["adjusted"], h["reject"]):
        m.update(p=p, p_holm=adj, established=rej)
    up = [m for m in members if m["established"] and m["estimate"] > 0]
    down = [m for m in members if m["established"] and m["estimate"] < 0]
    raw = [m for m in members if (m.get("seed_level") or {}).get("ci") and not _covers_zero(m["seed_level"]["ci"])]
    return {
        "key": key,
        "name": name or title,
        "what": what,
        "size": len(members),
        "alpha": h["alpha"],
        "established": len(up) + len(down),
        "above": len(up),
        "below": len(down),
        "uncorrected": len(raw),
        "members": members,
    }


def _covers_zero(ci) -> bool:
    return ci[0] <= 0 <= ci[1]


def families(results: dict) -> list[dict]:
    """The families of comparisons of a results dict (:data:`FAMILIES`), each corrected on
    its own by Holm's method; a family without members is left out. The comparisons and the
    versus cells of ``results`` gain ``holm`` (their family's decision) in place."""
    out = []
    paper = paper_members(results)
    if paper:
        out.append(family("paper", paper))
    comps = results.get("comparisons") or []
    trans = [
        _member(
            f"{c['a']['policy']} policy on {c['a']['sensor']}, "
            f"{'5 min' if c['a']['test'] == '5min' else '60 min fine-tuned'}, minus its own 5 min",
            c,
        )
        for c in comps
    ]
    if trans:
        out.append(family("transfer", trans))
        _mark(comps, out[-1])
    v = results.get("versus") or {}
    if v.get("cells"):
        differs = "; ".join(f"{k} {json.dumps(a)} vs {json.dumps(b)}" for k, (a, b) in (v.get("differs") or {}).items())
        members = [
            _member(f"{c['policy']} policy on {c['sensor']}, {'5 min' if c['test'] == '5min' else '60 min'}", c)
            for c in v["cells"]
        ]
        out.append(family("versus", members, differs or f"this run vs {v['other']}"))
        _mark(v["cells"], out[-1])
    return out


def collect(out: Path, protocol: Protocol, p: Plan, session: dict | None = None, cache: Path | None = None) -> dict:
    """The results dict (the schema of :mod:`hsr.reproduce.report`) from the cached jobs."""
    from hsr._machine import cpu_model

    cache = Path(cache) if cache is not None else out / "cache"
    rel = os.path.relpath(cache, out)
    got = {j.key: cached_result(cache, j) for j in p.all()}
    missing = [j.describe() for j in p.all() if got[j.key] is None]
    if missing:
        raise RuntimeError(f"{len(missing)} jobs have no result yet, e.g. {missing[0]}")
    pr = protocol

    def table(jobs: dict, cell=_cell) -> dict:
        out_: dict = {}
        for ps in [s for s in pr.sensors if any(k[0] == s for k in jobs)]:
            for s in pr.sensors:
                if (ps, pr.seeds[0], s) in jobs:
                    out_.setdefault(ps, {})[s] = cell([got[jobs[ps, seed, s].key] for seed in pr.seeds], pr.seeds)
        return out_

    training = {}
    for s in pr.sensors:
        runs = [got[p.train[s, seed].key] for seed in pr.seeds]
        n = len(runs[0]["goal_success"])
        training[s] = {
            "goal_success": [sum(r["goal_success"][k] for r in runs) for k in range(n)],
            "goal_collision": [sum(r["goal_collision"][k] for r in runs) for k in range(n)],
            "steps": sum(r["steps"] for r in runs),
            "wall_s": round(sum(r["train_wall_s"] for r in runs), 1),
            "metrics": [os.path.join(rel, r["metrics"]) for r in runs],
            "policies": [os.path.join(rel, r["policy"]) for r in runs],
            "curve": _learning_curve([cache / r["metrics"] for r in runs], pr.train_steps, pr.curve_bins),
        }
        if pr.select_config() is not None:  # the step each seed's policy is from, and why
            training[s]["policy_steps"] = [r["policy_step"] for r in runs]
            training[s]["selection"] = [r["selection"] for r in runs]
    transfer, finetune = table(p.transfer), table(p.finetune)
    estimation: dict = {"laser": [], "slot": []}
    for (layout, est, s), job in sorted(p.estimation.items()):
        for ref, rows in estimation.items():
            for source, row in got[job.key][ref].items():
                rows.append(
                    {
                        "layout": layout,
                        "estimator": est,
                        "sensor": s,
                        "fov": _fov(s),
                        "source": source,
                        "mae": row["mae"],
                        "bias": row["bias"],
                        "count": row["count"],
                    }
                )
    by_kind: dict = {}
    for j in p.all():
        by_kind[j.kind] = by_kind.get(j.kind, 0.0) + got[j.key]["wall_s"]
    sessions = _sessions(out, session)
    return {
        "schema": RESULTS_SCHEMA,
        "protocol": pr.to_dict(),
        "sensors": list(pr.sensors),
        "transfer": transfer,
        "finetune": finetune,
        "precision": table(p.precision, _precision_cell),
        "comparisons": comparisons(transfer, finetune, pr.sensors, pr.streams),
        "training": training,
        "estimation": estimation["laser"],
        "estimation_slot_angles": estimation["slot"],
        "cache": rel,
        "compute": {
            "machine": f"{cpu_model()}, {os.cpu_count()} CPUs, {platform.system()} {platform.machine()}",
            "job_cpu_s": {k: round(v, 1) for k, v in by_kind.items()},
            "jobs": len(got),
            "sessions": sessions,
        },
    }


def _sessions(out: Path, session: dict | None) -> list[dict]:
    """Every ``reproduce`` call that wrote these outputs (out/sessions.json), newest last."""
    path = out / "sessions.json"
    try:
        sessions = json.loads(path.read_text())
    except (OSError, ValueError):
        sessions = []
    if session is not None:
        sessions.append(session)
        text = json.dumps(sessions, indent=1)
        atomic_write(path, lambda tmp: Path(tmp).write_text(text))
    return sessions


def write_outputs(out: Path, results: dict) -> list[Path]:
    """results.json, the tables, the figures and README.md."""
    from hsr.reproduce import report

    text = json.dumps(results, indent=1, allow_nan=True)
    atomic_write(out / "results.json", lambda tmp: Path(tmp).write_text(text))
    written = [out / "results.json"]
    written += report.write_table3(results, out)
    written += report.write_precision_table(results, out)
    written += report.write_comparisons(results, out)
    written += report.write_versus(results, out)
    written += report.write_families(results, out)
    written += report.write_rliable(results, out)
    written += report.write_estimation_table(results, out)
    slot = {"estimation": results.get("estimation_slot_angles", [])}
    written += report.write_estimation_table(
        slot,
        out,
        stem="estimation_slot_angles",
        title="Range estimation error against the exact range at each slot's own angle",
    )
    written += report.write_figures(results, out)
    written += report.fig_estimation(
        slot,
        out / "estimation_mae_slot_angles.png",
        title="Range estimation error against the exact range at each slot's angle",
    )
    readme = _readme(out, results)
    atomic_write(out / "README.md", lambda tmp: Path(tmp).write_text(readme))
    return written + [out / "README.md"]


def _pct(x) -> str:
    return "–" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{100 * x:.0f}"


def _embed(path: Path, absent: str) -> str:
    """A generated markdown file inside the README: its title dropped, headings demoted;
    ``absent`` (one line saying why there is nothing) when the run did not write it."""
    if not path.exists():
        return absent
    lines = path.read_text().strip().splitlines()
    if lines and lines[0].startswith("# "):
        lines = lines[1:]
    return "\n".join("#" + ln if ln.startswith("#") else ln for ln in lines).strip()


#: What a README of a run on the legacy seed streams says first.
LEGACY_STREAMS_NOTE = (
    '**Evaluated on the legacy seed streams (version 1; docs/reproduce.md, "Seeds").** Every '
    "evaluation, fine-tuning and precision run here reset its episodes with seeds that training "
    "also used: evaluation seed 0's repeat k met training seed k's episodes (each policy's own "
    "training seed among them), the precision runs training seed 0's, and a fine-tuning repeat "
    "0 drew from training seed 0's generator. The statistics are recomputed from the stored "
    "runs (seed-level intervals, Holm's corrections); the evaluations themselves are to be "
    "rerun on the separated streams (version 2)."
)


def _streams_line(pr: dict) -> str:
    v = pr.get("streams", 1)
    if v == 1:
        return (
            f"- Evaluation episodes are seeded by (eval seed {pr['eval_seed']}, repeat, episode) on the "
            "**legacy stream (version 1)**, which replays training's episodes (see the note above): every "
            "policy meets the same goal sequences."
        )
    return (
        f"- Evaluation episodes are seeded by (purpose, eval seed {pr['eval_seed']}, repeat, episode) on "
        f"seed-stream version {v} (hsr.seeds): the 5-minute evaluations, the fine-tunings, the "
        "precision runs and the selection each on a stream of its own, none equal to a training "
        "episode's; every policy meets the same goal sequences of each."
    )


def _families_section(out: Path, results: dict) -> list[str]:
    """The README's summary of the families of comparisons (families.md has every member)."""
    fams = [f for f in results.get("families") or [] if f.get("members")]
    if not fams:
        return []
    rows = [
        f"| {f['name']} | {f['size']} | {f.get('uncorrected', '–')} | {f['established']} | {f['above']} | {f['below']} |"
        for f in fams
    ]
    return [
        "## Families of comparisons (Holm)",
        "",
        "Each family is corrected on its own by Holm's method at 5 % over the seed-level "
        "p-values; every member, with both intervals and its p-values: "
        + ("[families.md](families.md)." if (out / "families.md").exists() else "results.json's `families`."),
        "",
        "| family | size | seed-level CI excludes 0 (uncorrected) | established (Holm) | above 0 | below 0 |",
        "|---|---:|---:|---:|---:|---:|",
        *rows,
        "",
    ]


def _readme(out: Path, results: dict) -> str:
    pr = results["protocol"]
    comp = results["compute"]
    quick = pr["train_steps"] < 10_000
    seeds = pr["seeds"]
    sessions = comp["sessions"]
    wall = sum(s["wall_s"] for s in sessions)
    cpu = sum(s.get("cpu_s") or 0.0 for s in sessions)

    # The README names only files this run wrote (a laser-only run has no estimation or
    # paired comparisons): a name is shown, and linked, only when the file is in ``out``.
    def named(name: str, text: str) -> str:
        return text if (out / name).exists() else ""

    cameras = [s for s in pr["sensors"] if s in CAMERAS]
    estimated = [n for n in ("estimation.md", "estimation_slot_angles.md") if (out / n).exists()]
    if estimated:
        estimation_protocol = (
            f"- Estimation accuracy: the reactive controller (hsr.rl.heuristic) drives "
            f"{pr['estimation_steps']:,} steps on the true laser scan for each camera, layout and "
            "estimator; mean absolute error of the 24 output ranges, per source code, against the "
            "noise-free laser the planner was trained on (slot k = the laser ray at k·15°"
            + named("estimation.md", "; `estimation.md`")
            + "), and against the exact range at each slot's own angle (NavEnv.true_ranges"
            + named("estimation_slot_angles.md", "; `estimation_slot_angles.md`")
            + "). The two differ where the paper layout puts a slot off the 15° grid, and a "
            "measured beam holds the nearest return of its whole angular bin, not one ray."
        )
    elif not cameras:
        estimation_protocol = "- Estimation accuracy: not measured (no camera in this run)."
    else:
        estimation_protocol = "- Estimation accuracy: no estimation results in this run."
    training_figures = [
        text
        for name, text in (
            ("fig9_training.png", "Learning curves: `fig9_training.png`"),
            ("fig9_goals.png", "goals and collisions per goal: `fig9_goals.png`"),
        )
        if (out / name).exists()
    ]
    lines = [
        "# hsr reproduce: the paper's Tests 1–5, Table 3, Figs. 9–11, and more",
        "",
        "Generated by `hsr reproduce` (python/hsr/reproduce); every number below was measured by",
        "the run that wrote this folder. "
        + ("**A `--quick` run: a tiny budget that checks the pipeline; its numbers mean nothing.**" if quick else ""),
        "",
        *([LEGACY_STREAMS_NOTE, ""] if pr.get("streams", 1) == 1 else []),
        "## Protocol",
        "",
        f"- Sensors: {', '.join(pr['sensors'])}; camera layout `{pr['layout']}`, estimator "
        f"`{pr['estimator']}`, world `{pr['world']['name'] if isinstance(pr['world'], dict) else pr['world']}`.",
        f"- Training: one Double DQN per sensor and training seed ({len(seeds)} seed{'s' if len(seeds) != 1 else ''}: {seeds}), "
        f"{pr['train_steps']:,} environment steps each ({pr['train_steps'] * 0.2 / 3600:.1f} simulated "
        f"hours), recipe `{pr.get('recipe', 'reproduce-v1')}`"
        + (f" with {json.dumps(pr['ddqn'])}" if pr.get("ddqn") else "")
        + (f", reward {json.dumps(pr['reward'])} over ROBOTIS's (docs/sim.md)" if pr.get("reward") else "")
        + ". The policy evaluated is "
        + (
            f"each training's best greedy policy of every {pr['select_every']:,} steps and its last, on the "
            "selection seed's goal sequences (`--select-every`, hsr.rl.SelectConfig; each seed's "
            "selections and chosen step: results.json's `training`)."
            if pr.get("select_every")
            else "the one at the end of training (no checkpoint selection)."
        ),
        f"- Tests 1, 2, 4 and the transfer matrix: {pr['repeats']} repeats × {pr['eval_minutes']:g} "
        "simulated minutes per policy, greedy; Tests 3 and 5: "
        f"{pr['repeats']} × {pr['finetune_minutes']:g} min, learning online (ε = eps_end). "
        "Success = goals / (goals + collisions) per repeat: our reading of the paper's success "
        "rate, which the paper does not define.",
        "- Per cell: the paper's metric (the median over the repeats) for each training seed; "
        "the **median** over seeds (Table 3's first table); the **IQM** (interquartile mean) "
        "over all seed × repeat runs with two 95 % intervals (hsr.stats, docs/reproduce.md): the "
        "**seed-level** one (what other trainings would give: the wider of a two-stage bootstrap, "
        "training seeds then repeats, and a t interval over the per-seed IQMs), which every claim "
        "rests on, and the **repeat-level** one (repeats resampled within each seed: how "
        "precisely these trainings are measured).",
        (
            f"- Precision evaluation (not in the paper): one {pr.get('precision_minutes', 60):g}-minute "
            "greedy run per policy and Table 3 cell, with a 95 % Wilson interval"
            + named("precision.md", " (`precision.md`)")
            + "."
            if results.get("precision")
            else "- Precision evaluation: not run in this study."
        ),
        "- Comparisons" + named("comparisons.md", " (`comparisons.md`)") + ": policy A minus "
        "policy B, paired on the same evaluation seeds where both ran on one stream, with both "
        "intervals; each family of comparisons"
        + named("families.md", " (`families.md`)")
        + " is corrected by Holm's method, and a difference is claimed only when established.",
        _streams_line(pr),
        estimation_protocol,
        "",
        "## Compute",
        "",
        f"- Machine: {comp['machine']}.",
        f"- {comp['jobs']} jobs; their run time (wall clock of one worker each; above the CPU time on a loaded machine) by kind: "
        + ", ".join(f"{k} {v / 60:.1f} min" for k, v in comp["job_cpu_s"].items())
        + f"; in all {sum(comp['job_cpu_s'].values()) / 3600:.2f} h.",
        f"- Sessions that ran jobs into this folder: {wall / 60:.1f} min wall"
        + (f", {cpu / 3600:.2f} h CPU (this process and its worker processes)" if cpu else "")
        + " ("
        + named("sessions.json", "`sessions.json`; ")
        + "jobs another output folder ran into a shared cache are not counted here):",
        *(
            f"  - {s['started']}: {s['wall_s'] / 60:.1f} min wall"
            + (f", {s['cpu_s'] / 60:.1f} min CPU" if s.get("cpu_s") else "")
            + f", {s['backend']} backend, {s['workers']} worker(s), {s.get('jobs_run', '?')} jobs run"
            + (f" ({s['note']})" if s.get("note") else "")
            for s in sessions
        ),
        "",
        "## Table 3",
        "",
        _embed(out / "table3.md", "No Table 3 cell was evaluated in this run."),
        "",
        "## Precision evaluation",
        "",
        _embed(out / "precision.md", "No precision run in this run."),
        "",
        "## Paired comparisons",
        "",
        _embed(
            out / "comparisons.md",
            "None: a comparison pairs a policy loaded on a sensor with that sensor's own policy, "
            "and this run has no such pair."
            if len(pr["sensors"]) < 2
            else "None in this run.",
        ),
        "",
        *(
            (["## Against the other variant", "", _embed(out / "versus.md", "No cell shared with the other run."), ""])
            if results.get("versus")
            else []
        ),
        *_families_section(out, results),
        "## Training (Fig. 9)",
        "",
        "; ".join(training_figures) + "." if training_figures else "No training figure: the results hold no curve.",
        "",
        "| sensor | seeds | steps (all seeds) | training wall time (all seeds) | goals | collisions | "
        "success during training | last bin, mean over seeds |",
        "|---|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for s, t in results["training"].items():
        g, c = sum(t["goal_success"]), sum(t["goal_collision"])
        curve = t.get("curve") or {}
        last = (curve.get("mean") or [None])[-1]
        band = (curve.get("ci") or [None])[-1]
        lines.append(
            f"| {s} | {len(t.get('policies') or [])} | {t['steps']:,} | {t['wall_s'] / 60:.1f} min | "
            f"{g} | {c} | {_pct(g / (g + c) if g + c else None)} % | {_pct(last)} %"
            + (f" [{_pct(band[0])}, {_pct(band[1])}]" if band else "")
            + " |"
        )
    lines += [
        "",
        "## Transfer matrix (5-minute protocol; rows: policy, columns: sensor)",
        "",
        "Median over seeds, then IQM [seed-level 95 % CI] (ᵗ = the t interval), success %.",
        "",
        "| policy \\ sensor | " + " | ".join(results["sensors"]) + " |",
        "|---|" + "---:|" * len(results["sensors"]),
    ]
    for ps, row in results["transfer"].items():
        cells = []
        for s in results["sensors"]:
            c = row.get(s) or {}
            sl = c.get("seed_level") or {}
            ci = sl.get("ci")
            cells.append(
                f"{_pct(c.get('median'))} · {_pct(c.get('iqm'))}"
                + (f" [{_pct(ci[0])}, {_pct(ci[1])}]" + ("ᵗ" if sl.get("method") == "t" else "") if ci else "")
            )
        lines.append(f"| {ps} | " + " | ".join(cells) + " |")
    if estimated:
        lines += [
            "",
            "## Estimation accuracy",
            "",
            _embed(out / "estimation.md", "No estimation against the laser in this run."),
        ]
        if (out / "estimation_slot_angles.md").exists():
            lines += ["", "Against each slot's own angle: [estimation_slot_angles.md](estimation_slot_angles.md)."]
    lines += ["", "## Figures", ""]
    for name, what in (
        ("fig9_training.png", "Fig. 9: learning curves, mean and 95 % CI band over seeds"),
        ("fig9_goals.png", "the paper's Fig. 9: goals and collisions per goal during training"),
        ("fig10_own.png", "Fig. 10: own-policy success per sensor, every seed and the CI"),
        ("fig11a_load90_5min.png", "Fig. 11a: the camera90 policy on every sensor, 5 min"),
        ("fig11b_load90_60min.png", "Fig. 11b: the same, fine-tuning"),
        ("fig11c_load360_5min.png", "Fig. 11c: the camera360 policy on every sensor, 5 min"),
        ("fig11d_load360_60min.png", "Fig. 11d: the same, fine-tuning"),
        ("transfer_heatmap.png", "the full transfer matrix"),
        ("estimation_mae.png", "estimation MAE per FOV and source code, against the laser"),
        ("estimation_mae_slot_angles.png", "the same, against each slot's own angle"),
    ):
        if (out / name).exists():
            lines.append(f"- [{what}]({name})")
    if lines[-1] == "":
        lines.append("No figure: the results hold no data to draw.")
    discussion = out / "discussion.md"
    if discussion.exists():
        lines += ["", discussion.read_text().strip()]
    lines += [
        "",
        "Raw data: `results.json`; per-job results, policies and training metrics: "
        f"`{results.get('cache', 'cache')}/` (one file per job, named by the hash of its config; "
        "delete one to redo it).",
    ]
    return "\n".join(lines) + "\n"
