"""The independent units of work of ``hsr reproduce``, cached by a hash of their config.

A :class:`Job` is a kind (``train``, ``eval`` or ``estimation``) and a JSON-able dict of
parameters. Its :attr:`Job.key` hashes both (and :data:`JOB_VERSION`), so a result on disk is
reused exactly when the same work was asked for; anything that changes the work changes the
key. :func:`run_job` is the one function every backend calls: it returns the cached result
when ``<cache>/<key>.json`` exists, else runs the job and writes that file atomically. Every
job seeds all its randomness from its parameters, so its result does not depend on the
process, the machine or the order it ran in.

- ``train``: :func:`hsr.rl.train` into ``<cache>/<key>/`` (policy.pt, metrics.csv). It
  checkpoints as it goes and resumes after an interruption; the checkpoint (mostly the replay
  buffer) is deleted once the job is done.
- ``eval``: ``repeats`` repeats of the paper's protocol (:func:`hsr.rl.evaluate`) of a trained
  policy (named by its train job's key) on a sensor: the 5-minute tests, the 60-minute
  fine-tuning and the 60-minute precision run (``repeats=1``), each on the seed stream of its
  purpose (``streams`` and ``purpose`` in the parameters; a job without them is on the legacy
  stream version 1, :mod:`hsr.seeds`).
- ``estimation``: the estimator's accuracy on one sensor, layout and estimator method: the
  reactive controller (:mod:`hsr.rl.heuristic`) drives on the true laser scan, and each
  output range's error is summed per source code against each of :data:`REFERENCES`: the
  noise-free laser the planner was trained on (``laser``), and the exact range at the slot's
  own angle (``slot``, :meth:`hsr.sim.NavEnv.true_ranges`). With ``median`` (the ablation's
  fidelity runs) it also gives the MAE and median |error| of the measured slots, the
  estimated ones and all 24 (``<reference>_median``, :func:`fidelity_split`).

:func:`run_training` and :func:`run_evaluation` are the only calls into the RL engine
(:func:`hsr.rl.train`, :func:`hsr.rl.evaluate`, which steps greedy repeats side by side):
another engine replaces those two functions, nothing else.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import shutil
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hsr._io import atomic_write
from hsr.names import SOURCE_NAMES, Setup  # SOURCE_NAMES: hsr.Source codes, by value

#: Bumped when a job's computation changes in a way its parameters do not show.
JOB_VERSION = 1
KINDS = ("train", "eval", "estimation")


@dataclass(frozen=True)
class Job:
    """One unit of work: ``kind`` and its parameters (JSON-able; see the module docstring)."""

    kind: str
    params: dict = field(hash=False)

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"kind must be one of {KINDS}, got {self.kind!r}")
        if not isinstance(self.params, dict):
            raise TypeError(f"params must be a dict, got {type(self.params).__name__}")
        json.dumps(self.params)  # TypeError now rather than in a worker

    @property
    def key(self) -> str:
        """``<kind>-<16 hex digits>``: a hash of the kind, the parameters and JOB_VERSION."""
        blob = json.dumps(
            {"kind": self.kind, "params": self.params, "version": JOB_VERSION}, sort_keys=True, separators=(",", ":")
        )
        return f"{self.kind}-{hashlib.sha256(blob.encode()).hexdigest()[:16]}"

    def describe(self) -> str:
        p = self.params
        opts = (f", aperture {math.degrees(p['aperture']):g} deg" if "aperture" in p else "") + (
            ", unseen marked" if p.get("mark_unseen") else ""
        )
        if p.get("reward"):
            opts += ", reward " + ", ".join(f"{k}={v:g}" for k, v in p["reward"].items())
        if self.kind == "train":
            sel = f", best of every {p['select']['every']} steps" if p.get("select") else ""
            return f"train {p['sensor']} seed {p['config'].get('seed', 0)}{opts}{sel}"
        if self.kind == "eval":
            ft = f" {p['minutes']:g} min fine-tuned" if p["finetune"] else f" {p['minutes']:g} min"
            stream = "" if "streams" in p else ", legacy seed stream"
            return (
                f"eval {p['policy_sensor']} policy seed {p['policy_seed']} on {p['sensor']}{ft}, "
                f"{p['repeats']} repeat(s){opts}{stream}"
            )
        return f"estimation {p['sensor']} {p['layout']} layout, {p['estimator']} estimator{opts}"


def result_path(cache: str | os.PathLike, job: Job) -> Path:
    return Path(cache) / f"{job.key}.json"


def cached_result(cache: str | os.PathLike, job: Job) -> dict | None:
    """The stored result of ``job``, or None (missing, or unreadable: it is redone)."""
    path = result_path(cache, job)
    try:
        with open(path) as f:
            out = json.load(f)
    except (OSError, ValueError):
        return None
    return out if isinstance(out, dict) and out.get("key") == job.key else None


def run_job(job: Job, cache: str) -> dict:
    """Run ``job`` (or return its cached result); its result is also written to the cache."""
    done = cached_result(cache, job)
    if done is not None:
        return done
    Path(cache).mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    result = {"train": _train, "eval": _eval, "estimation": _estimation}[job.kind](job, Path(cache))
    result.update(key=job.key, kind=job.kind, params=job.params, wall_s=round(time.perf_counter() - start, 3))
    text = json.dumps(result, indent=1, sort_keys=True, allow_nan=True)
    atomic_write(result_path(cache, job), lambda tmp: Path(tmp).write_text(text))
    if job.kind == "train":
        # ~50 MB of replay buffer; the policy and the metrics are what is kept. Removed only
        # once the result is on disk: a run killed before that resumes the finished training.
        (Path(cache) / job.key / "checkpoint.pt").unlink(missing_ok=True)
    return json.loads(text)  # the same values a cached call returns


def _world_name(p: dict) -> str:
    w = p.get("world", "stage")
    return w["name"] if isinstance(w, dict) else w


def _setup(p: dict) -> dict:
    """A job's camera setup (hsr.names.Setup's fields). The homogenizer options are in a
    job's parameters only when set (the ablation's cells), so the paper's jobs keep their
    keys; absent, they are the paper's (whole bin, nothing marked), not the library default."""
    return Setup.from_mapping(p)._asdict()


def _make_env(p: dict):
    from hsr.sim import NavEnv, RewardConfig, World

    w = p.get("world", "stage")  # a built-in name, or a world file's World.to_dict()
    world = World.from_dict(w) if isinstance(w, dict) else World.named(w)
    # "reward" (RewardConfig overrides) is in a job's parameters only when changed
    return NavEnv(sensor=p["sensor"], world=world, reward=RewardConfig.from_dict(p.get("reward", {})), **_setup(p))


# --------------------------------------------------------------------------- the RL engine


def run_training(
    make_env, steps: int, out: Path, config: dict, checkpoint_every: int, meta: dict, select: dict | None = None
) -> dict:
    """Train (resuming from ``out``) a policy into ``out`` (policy.pt, metrics.csv): steps,
    episodes and the training's own wall time, summed over resumed sessions; with ``select``
    (a SelectConfig as a dict), also the selection's evaluations and the step policy.pt is from."""
    import torch

    from hsr.rl import DDQNConfig, SelectConfig, train

    torch.set_num_threads(1)
    res = train(
        make_env,
        int(steps),
        out,
        config=DDQNConfig.from_dict(config),
        checkpoint_every=int(checkpoint_every),
        resume=True,
        progress=False,
        meta=meta,
        select=SelectConfig.from_dict(select) if select else None,
    )
    out = {"steps": res.steps, "episodes": res.episodes, "train_wall_s": round(res.wall_s, 3)}
    if select:
        out.update(selection=res.selection, policy_step=res.policy_step)
    return out


def run_evaluation(
    policy: Path, make_env, minutes: float, repeats: int, finetune: bool, seed: int, purpose: str, streams: int
) -> list[dict]:
    """Repeats 0 .. ``repeats`` - 1 of ``policy`` on ``make_env()``: goals, collisions,
    success and steps of each (repeat r seeded by (``purpose``, ``seed``, r) on stream version
    ``streams``, as :func:`hsr.rl.evaluate`)."""
    import torch

    from hsr.rl import evaluate

    torch.set_num_threads(1)
    rep = evaluate(
        str(policy),
        make_env,
        minutes=float(minutes),
        repeats=int(repeats),
        finetune=bool(finetune),
        seed=int(seed),
        purpose=purpose,
        streams=int(streams),
    )
    return [{k: r[k] for k in ("goals", "collisions", "success", "steps")} for r in rep["repeats"]]


# --------------------------------------------------------------------------- jobs


def _train(job: Job, cache: Path) -> dict:
    import csv

    p = job.params
    out = cache / job.key
    meta = {
        "sensor": p["sensor"],
        **_setup(p),
        "world": _world_name(p),
        **({"reward": p["reward"]} if "reward" in p else {}),
    }
    res = run_training(
        lambda: _make_env(p), p["steps"], out, p["config"], p.get("checkpoint_every", 10_000), meta, p.get("select")
    )
    # Per-goal successes and collisions over the whole run (the paper's Fig. 9).
    succ, coll = None, None
    with open(out / "metrics.csv", newline="") as f:
        for row in csv.DictReader(f):
            n = sum(1 for k in row if k.endswith("_success"))
            if succ is None:
                succ, coll = [0] * n, [0] * n
            for k in range(n):
                succ[k] += int(row[f"goal{k}_success"])
                coll[k] += int(row[f"goal{k}_collision"])
    return {
        "policy": f"{job.key}/policy.pt",
        "metrics": f"{job.key}/metrics.csv",
        **res,
        "goal_success": succ or [],
        "goal_collision": coll or [],
    }


def _eval(job: Job, cache: Path) -> dict:
    p = job.params
    policy = cache / p["policy_job"] / "policy.pt"
    if not policy.exists():
        raise FileNotFoundError(f"{job.describe()}: the policy {policy} is missing (its train job has not run)")
    # A job without "streams" was made on the legacy stream (version 1), where every purpose
    # shares one derivation (hsr.seeds); "purpose" names the stream of version 2's.
    purpose = p.get("purpose", "finetune" if p["finetune"] else "eval")
    repeats = run_evaluation(
        policy, lambda: _make_env(p), p["minutes"], p["repeats"], p["finetune"], p["seed"], purpose, p.get("streams", 1)
    )
    return {"repeats": repeats}


#: The references an estimation job scores the 24 output ranges against.
REFERENCES = {
    # what the planner was trained on: the noise-free laser, ray k at k * 15 degrees
    "laser": lambda env, info: np.asarray(info["laser_scan_exact"], np.float64),
    # the estimator's own geometry: exact ranges at each slot's angle (NavEnv.true_ranges)
    "slot": lambda env, info: env.true_ranges(info["pose"]),
}


def _estimation(job: Job, cache: Path) -> dict:
    from hsr.rl.heuristic import reactive_action

    p = job.params
    refs = list(p.get("references", ["slot"]))
    unknown = [r for r in refs if r not in REFERENCES]
    if unknown:
        raise ValueError(f"references: unknown {unknown} (known: {sorted(REFERENCES)})")
    env = _make_env(p)
    n_src = len(SOURCE_NAMES)
    sums = {r: np.zeros(n_src) for r in refs}  # sum |error| per source code
    signed = {r: np.zeros(n_src) for r in refs}  # sum of (output - reference)
    counts = np.zeros(n_src, np.int64)
    keep = bool(p.get("median", False))
    errors = {r: [] for r in refs}  # |error| per step (24,) and the sources, for the medians
    sources = []
    try:
        obs, info = env.reset(seed=int(p["seed"]))
        rmax = float(env.range_max)
        episode = 0
        for _ in range(int(p["steps"])):
            # Drive on the true laser scan (the same trajectories whatever the camera sees).
            view = np.concatenate([info["laser_scan"] / rmax, obs[24:]])
            obs, _, terminated, truncated, info = env.step(reactive_action(view, rmax, env.robot.dt))
            out = np.asarray(info["ranges"], np.float64)
            src = np.asarray(info["source"], np.int64)
            for r in refs:
                err = out - REFERENCES[r](env, info)
                np.add.at(sums[r], src, np.abs(err))
                np.add.at(signed[r], src, err)
                if keep:
                    errors[r].append(np.abs(err))
            if keep:
                sources.append(src)
            np.add.at(counts, src, 1)
            if terminated or truncated:
                episode += 1
                obs, info = env.reset(seed=int(p["seed"]) * 1000 + episode)
    finally:
        env.close()
    result: dict = {"fov": _fov(p["sensor"])}
    for r in refs:
        rows = {
            name: {"sum_abs": float(sums[r][k]), "sum_err": float(signed[r][k]), "count": int(counts[k])}
            for k, name in enumerate(SOURCE_NAMES)
        }
        rows["all unknown"] = {
            "sum_abs": float(sums[r][1:].sum()),
            "sum_err": float(signed[r][1:].sum()),
            "count": int(counts[1:].sum()),
        }
        for row in rows.values():
            row["mae"] = row["sum_abs"] / row["count"] if row["count"] else math.nan
            row["bias"] = row["sum_err"] / row["count"] if row["count"] else math.nan
        result[r] = rows
        if keep:
            result[r + "_median"] = fidelity_split(np.asarray(errors[r]), np.asarray(sources))
    return result


def fidelity_split(abs_err: np.ndarray, source: np.ndarray) -> dict:
    """MAE and median of |error| over the measured slots (source 0), the estimated ones (every
    other code) and all: ``abs_err`` and ``source`` of the same shape (steps x slots)."""
    abs_err, source = np.asarray(abs_err, np.float64), np.asarray(source)
    if abs_err.shape != source.shape:
        raise ValueError(f"abs_err {abs_err.shape} and source {source.shape} must have one shape")
    out = {}
    for name, mask in (("measured", source == 0), ("estimated", source != 0), ("all", np.ones(source.shape, bool))):
        e = abs_err[mask]
        out[name] = {
            "count": int(e.size),
            "mae": float(e.mean()) if e.size else math.nan,
            "median": float(np.median(e)) if e.size else math.nan,
        }
    return out


def _fov(sensor: str) -> int:
    return 360 if sensor in ("laser", "camera360") else int(sensor.removeprefix("camera"))


def remove_job_files(cache: str | os.PathLike, job: Job) -> None:
    """Forget a job's result (and a train job's folder): it runs again next time."""
    result_path(cache, job).unlink(missing_ok=True)
    shutil.rmtree(Path(cache) / job.key, ignore_errors=True)
