"""The paper's evaluation, end to end: plan the jobs, run them, write the results.

:func:`reproduce` trains one policy per sensor (and per seed) with the same budget, then runs
the paper's five tests and what the paper did not measure:

1. each policy on its own sensor, ``repeats`` x ``eval_minutes`` (Fig. 10);
2. the camera90 policy on every sensor, same protocol (Fig. 11a);
3. the same, ``repeats`` x ``finetune_minutes`` with online fine-tuning (Fig. 11b);
4. the camera360 policy on every sensor (Fig. 11c);
5. the same with fine-tuning (Fig. 11d);

plus the full transfer matrix (every policy on every sensor, 5-minute protocol: Tests 1, 2
and 4 are rows of it) and the estimation accuracy of both layouts and both estimator methods
(:mod:`hsr.reproduce.jobs`). Outputs, in ``out``: ``results.json`` (everything, with the
protocol and the compute used), ``table3.csv``/``table3.md``, ``estimation.csv``/``.md``, the
PNG figures (:mod:`hsr.reproduce.report`) and ``README.md``. Job results are cached in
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

from hsr._io import atomic_write
from hsr.reproduce.jobs import Job, _fov, cached_result
from hsr.names import CAMERAS, SENSORS
from hsr.reproduce.runner import run_jobs

#: The training settings of the shipped laser policy (docs/rl.md), over DDQNConfig's defaults:
#: n-step returns are what reach the paper's success rates in a few minutes of training.
RECIPE = {"hidden": [256, 256], "lr": 1e-3, "target_every": 500, "n_step": 5}
#: Policies the cross-loading tests load (Tests 2-3 and 4-5).
LOADED = ("camera90", "camera360")


@dataclass(frozen=True)
class Protocol:
    """What :func:`reproduce` runs. Times are simulated minutes (300 steps of 0.2 s each)."""

    sensors: tuple[str, ...] = SENSORS  #: policies trained and sensors evaluated
    layout: str = "paper"  #: slot layout of the cameras (hsr.PaperLayout / AlignedLayout)
    estimator: str = "reproject"  #: estimator method of the cameras
    world: str | dict = "stage"  #: a built-in world's name, or a world file's World.to_dict()
    train_steps: int = 100_000  #: environment steps of training per policy
    seeds: tuple[int, ...] = (0,)  #: training seeds: one policy per sensor and seed
    ddqn: dict = field(default_factory=lambda: dict(RECIPE))  #: DDQNConfig overrides
    checkpoint_every: int = 10_000  #: training steps between checkpoints (resume granularity)
    repeats: int = 5  #: repeats per evaluation (the paper: 5)
    eval_minutes: float = 5.0  #: Tests 1, 2, 4 and the transfer matrix (the paper: 5)
    finetune_minutes: float = 60.0  #: Tests 3 and 5, fine-tuning online (the paper: 60)
    eval_seed: int = 0  #: seeds the evaluation episodes (the same for every policy)
    estimation_steps: int = 3_000  #: steps per (sensor, layout, estimator) accuracy run
    estimation_layouts: tuple[str, ...] = ("paper", "aligned")
    estimation_estimators: tuple[str, ...] = ("paper", "reproject")

    def __post_init__(self) -> None:
        unknown = [s for s in self.sensors if s not in SENSORS]
        if unknown or not self.sensors:
            raise ValueError(f"sensors: unknown {unknown}; choose from {SENSORS}")
        if len(set(self.sensors)) != len(self.sensors):
            raise ValueError("sensors: listed twice")
        if self.layout not in ("paper", "aligned") or not set(self.estimation_layouts) <= {"paper", "aligned"}:
            raise ValueError("layout: 'paper' or 'aligned'")
        if self.estimator not in ("paper", "reproject") or not set(self.estimation_estimators) <= {"paper", "reproject"}:
            raise ValueError("estimator: 'paper' or 'reproject'")
        for name in ("train_steps", "repeats", "estimation_steps", "checkpoint_every"):
            v = getattr(self, name)
            if not isinstance(v, int) or isinstance(v, bool) or v < 1:
                raise ValueError(f"{name} must be an integer >= 1, got {v!r}")
        if not self.seeds or any(not isinstance(s, int) or s < 0 for s in self.seeds):
            raise ValueError(f"seeds must be integers >= 0, got {self.seeds!r}")
        for name in ("eval_minutes", "finetune_minutes"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be > 0, got {v!r}")
        from hsr.rl import DDQNConfig

        DDQNConfig.from_dict({**DDQNConfig().to_dict(), **self.ddqn})  # ValueError names the field

    @classmethod
    def quick(cls, **overrides) -> Protocol:
        """The whole pipeline on a tiny budget (minutes on two cores): the plumbing, not results."""
        base = dict(train_steps=1_500, checkpoint_every=500, repeats=2, eval_minutes=0.5,
                    finetune_minutes=1.0, estimation_steps=100,
                    ddqn={**RECIPE, "learning_starts": 200, "eps_decay_steps": 1_000, "buffer_size": 5_000})
        return cls(**{**base, **overrides})

    def config(self, seed: int) -> dict:
        """The full DDQNConfig (as a dict) of the policy trained with ``seed``."""
        from hsr.rl import DDQNConfig

        return DDQNConfig.from_dict({**DDQNConfig().to_dict(), **self.ddqn, "seed": seed}).to_dict()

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
    transfer: dict  #: (policy sensor, seed, sensor, repeat) -> Job (5-minute, greedy)
    finetune: dict  #: (policy sensor, seed, sensor, repeat) -> Job (fine-tuning)
    estimation: dict  #: (layout, estimator, sensor) -> Job

    def all(self) -> list[Job]:
        return [*self.train.values(), *self.estimation.values(), *self.finetune.values(),
                *self.transfer.values()]


def plan(protocol: Protocol) -> Plan:
    """Every job of ``protocol`` (nothing runs)."""
    pr = protocol

    def env(sensor: str) -> dict:
        # The laser has no layout or estimator: its jobs are shared by every protocol variant.
        if sensor == "laser":
            return {"layout": "paper", "estimator": "reproject", "world": pr.world}
        return {"layout": pr.layout, "estimator": pr.estimator, "world": pr.world}

    train = {}
    for s in pr.sensors:
        for seed in pr.seeds:
            train[s, seed] = Job("train", {"sensor": s, **env(s), "steps": pr.train_steps,
                                           "config": pr.config(seed), "checkpoint_every": pr.checkpoint_every})

    def evals(policies, minutes, finetune):
        out = {}
        for ps in policies:
            for seed in pr.seeds:
                for s in pr.sensors:
                    for r in range(pr.repeats):
                        out[ps, seed, s, r] = Job("eval", {
                            "policy_job": train[ps, seed].key, "policy_sensor": ps, "policy_seed": seed,
                            "sensor": s, **env(s), "minutes": float(minutes), "finetune": finetune,
                            "seed": pr.eval_seed, "repeat": r})
        return out

    transfer = evals(pr.sensors, pr.eval_minutes, False)
    finetune = evals([p for p in LOADED if p in pr.sensors], pr.finetune_minutes, True)
    estimation = {}
    for layout in pr.estimation_layouts:
        for est in pr.estimation_estimators:
            for s in CAMERAS:
                if s in pr.sensors:
                    estimation[layout, est, s] = Job("estimation", {
                        "sensor": s, "layout": layout, "estimator": est, "world": pr.world,
                        "steps": pr.estimation_steps, "seed": pr.eval_seed,
                        "references": ["laser", "slot"]})
    return Plan(train, transfer, finetune, estimation)


def _cost(job: Job) -> float:
    """A rough relative duration, to start the longest jobs first (better packing)."""
    p = job.params
    camera = {"laser": 1.0, "camera360": 2.0}.get(p["sensor"], 1.4)
    if job.kind == "train":
        return p["steps"] * 3.0 * camera
    if job.kind == "eval":
        return p["minutes"] * 300 * (3.0 if p["finetune"] else 0.3) * camera
    return p["steps"] * 0.5 * camera


def reproduce(
    out: str | os.PathLike,
    protocol: Protocol | None = None,
    backend: str = "local",
    workers: int | None = None,
    log=None,
    cache: str | os.PathLike | None = None,
) -> dict:
    """Run ``protocol`` (default: the full one) and write every output into ``out``.

    ``cache``: where job results live (default ``out/cache``); variants of a protocol that
    share one reuse each other's common jobs (the laser's, the estimation runs).
    Returns the results dict (also ``out/results.json``)."""
    protocol = protocol or Protocol()
    out = Path(out)
    cache = Path(cache) if cache is not None else out / "cache"
    out.mkdir(parents=True, exist_ok=True)
    p = plan(protocol)
    started = time.time()
    t0 = time.perf_counter()
    to_run = sum(cached_result(cache, j) is None for j in p.all())
    # Stage 1: the trainings and the estimation runs; stage 2: the evaluations (they load the
    # policies stage 1 wrote).
    for stage in ([*p.train.values(), *p.estimation.values()], [*p.finetune.values(), *p.transfer.values()]):
        stage = sorted(stage, key=_cost, reverse=True)
        run_jobs(stage, cache, backend=backend, workers=workers, log=log)
    # A session that only rewrote the outputs from the cache is not compute: not logged.
    session = None if not to_run else {
        "started": time.strftime("%Y-%m-%dT%H:%M:%S", time.localtime(started)),
        "wall_s": round(time.perf_counter() - t0, 1), "backend": backend,
        "workers": workers or os.cpu_count(), "jobs_run": to_run}
    results = collect(out, protocol, p, session, cache)
    write_outputs(out, results)
    return results


def _summary(res: list[dict]) -> dict:
    succ = [r["success"] for r in res]
    return {"repeats": succ, "median": statistics.median(succ),
            "goals": [r["goals"] for r in res], "collisions": [r["collisions"] for r in res]}


def collect(out: Path, protocol: Protocol, p: Plan, session: dict | None = None,
            cache: Path | None = None) -> dict:
    """The results dict (the schema of :mod:`hsr.reproduce.report`) from the cached jobs."""
    from hsr._machine import cpu_model

    cache = Path(cache) if cache is not None else out / "cache"
    rel = os.path.relpath(cache, out)
    got = {j.key: cached_result(cache, j) for j in p.all()}
    missing = [j.describe() for j in p.all() if got[j.key] is None]
    if missing:
        raise RuntimeError(f"{len(missing)} jobs have no result yet, e.g. {missing[0]}")
    pr = protocol

    def table(jobs: dict) -> dict:
        out_: dict = {}
        for ps in [s for s in pr.sensors if any(k[0] == s for k in jobs)]:
            for s in pr.sensors:
                res = [got[jobs[ps, seed, s, r].key] for seed in pr.seeds for r in range(pr.repeats)]
                out_.setdefault(ps, {})[s] = _summary(res)
        return out_

    training = {}
    for s in pr.sensors:
        runs = [got[p.train[s, seed].key] for seed in pr.seeds]
        n = len(runs[0]["goal_success"])
        training[s] = {
            "goal_success": [sum(r["goal_success"][k] for r in runs) for k in range(n)],
            "goal_collision": [sum(r["goal_collision"][k] for r in runs) for k in range(n)],
            "steps": sum(r["steps"] for r in runs), "wall_s": round(sum(r["train_wall_s"] for r in runs), 1),
            "metrics": [os.path.join(rel, r["metrics"]) for r in runs],
            "policies": [os.path.join(rel, r["policy"]) for r in runs],
        }
    estimation: dict = {"laser": [], "slot": []}
    for (layout, est, s), job in sorted(p.estimation.items()):
        for ref, rows in estimation.items():
            for source, row in got[job.key][ref].items():
                rows.append({"layout": layout, "estimator": est, "sensor": s, "fov": _fov(s),
                             "source": source, "mae": row["mae"], "bias": row["bias"], "count": row["count"]})
    by_kind: dict = {}
    for j in p.all():
        by_kind[j.kind] = by_kind.get(j.kind, 0.0) + got[j.key]["wall_s"]
    sessions = _sessions(out, session)
    return {
        "protocol": pr.to_dict(),
        "sensors": list(pr.sensors),
        "transfer": table(p.transfer),
        "finetune": table(p.finetune),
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
    written += report.write_estimation_table(results, out)
    slot = {"estimation": results.get("estimation_slot_angles", [])}
    written += report.write_estimation_table(
        slot, out, stem="estimation_slot_angles",
        title="Range estimation error against the exact range at each slot's own angle")
    written += report.write_figures(results, out)
    written += report.fig_estimation(
        slot, out / "estimation_mae_slot_angles.png",
        title="Range estimation error against the exact range at each slot's angle")
    readme = _readme(out, results)
    atomic_write(out / "README.md", lambda tmp: Path(tmp).write_text(readme))
    return written + [out / "README.md"]


def _pct(x) -> str:
    return "–" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{100 * x:.0f}"


def _embed(path: Path) -> str:
    """A generated markdown file inside the README: its title dropped, headings demoted."""
    if not path.exists():
        return "(not written)"
    lines = path.read_text().strip().splitlines()
    if lines and lines[0].startswith("# "):
        lines = lines[1:]
    return "\n".join("#" + ln if ln.startswith("#") else ln for ln in lines).strip()


def _readme(out: Path, results: dict) -> str:
    pr = results["protocol"]
    comp = results["compute"]
    quick = pr["train_steps"] < 10_000
    lines = [
        "# hsr reproduce: the paper's Tests 1–5, Table 3, Figs. 9–11, and more",
        "",
        "Generated by `hsr reproduce` (python/hsr/reproduce); every number below was measured by",
        "the run that wrote this folder. " + ("**A `--quick` run: a tiny budget that checks the "
                                               "pipeline; its numbers mean nothing.**" if quick else ""),
        "",
        "## Protocol",
        "",
        f"- Sensors: {', '.join(pr['sensors'])}; camera layout `{pr['layout']}`, estimator "
        f"`{pr['estimator']}`, world `{pr['world']['name'] if isinstance(pr['world'], dict) else pr['world']}`.",
        f"- Training: one Double DQN per sensor and seed (seeds {pr['seeds']}), {pr['train_steps']:,} "
        f"environment steps each ({pr['train_steps'] * 0.2 / 3600:.1f} simulated hours), DDQNConfig "
        f"defaults with {json.dumps(pr['ddqn'])}. The policy evaluated is the one at the end of "
        "training (no checkpoint selection).",
        f"- Tests 1, 2, 4 and the transfer matrix: {pr['repeats']} repeats × {pr['eval_minutes']:g} "
        "simulated minutes, greedy; Tests 3 and 5: "
        f"{pr['repeats']} × {pr['finetune_minutes']:g} min, learning online (ε = eps_end). "
        "Success = goals / (goals + collisions) per repeat; the tables give the median over repeats"
        + (" and seeds." if len(pr["seeds"]) > 1 else "."),
        f"- Evaluation episodes are seeded by (eval seed {pr['eval_seed']}, repeat, episode): every "
        "policy meets the same goal sequences.",
        f"- Estimation accuracy: the reactive controller (hsr.rl.heuristic) drives "
        f"{pr['estimation_steps']:,} steps on the true laser scan for each camera, layout and "
        "estimator; mean absolute error of the 24 output ranges, per source code, against the "
        "noise-free laser the planner was trained on (slot k = the laser ray at k·15°; "
        "`estimation.md`), and against the exact range at each slot's own angle "
        "(NavEnv.true_ranges; `estimation_slot_angles.md`). The two differ where the paper "
        "layout puts a slot off the 15° grid, and a measured beam holds the nearest return of "
        "its whole angular bin, not one ray.",
        "",
        "## Compute",
        "",
        f"- Machine: {comp['machine']}.",
        f"- {comp['jobs']} jobs; their run time (one worker each) by kind: "
        + ", ".join(f"{k} {v / 60:.1f} min" for k, v in comp["job_cpu_s"].items()) + ".",
        "- Sessions (`sessions.json`; jobs another output folder ran into a shared cache are "
        "not counted here):",
        *(f"  - {s['started']}: {s['wall_s'] / 60:.1f} min wall, {s['backend']} backend, "
          f"{s['workers']} worker(s), {s.get('jobs_run', '?')} jobs run"
          + (f" ({s['note']})" if s.get("note") else "") for s in comp["sessions"]),
        "",
        "## Table 3 (ours / paper, median success %)",
        "",
        _embed(out / "table3.md"),
        "",
        "## Training (Fig. 9)",
        "",
        "| sensor | steps | training wall time | goals | collisions | success during training |",
        "|---|---:|---:|---:|---:|---:|",
    ]
    for s, t in results["training"].items():
        g, c = sum(t["goal_success"]), sum(t["goal_collision"])
        lines.append(f"| {s} | {t['steps']:,} | {t['wall_s'] / 60:.1f} min | {g} | {c} | "
                     f"{_pct(g / (g + c) if g + c else None)} % |")
    lines += ["", "## Transfer matrix (5-minute protocol, median success %; rows: policy, "
              "columns: sensor)", "",
              "| policy \\ sensor | " + " | ".join(results["sensors"]) + " |",
              "|---|" + "---:|" * len(results["sensors"])]
    for ps, row in results["transfer"].items():
        lines.append(f"| {ps} | " + " | ".join(_pct(row[s]["median"]) for s in results["sensors"]) + " |")
    lines += ["", "## Estimation accuracy", "",
              _embed(out / "estimation.md"),
              "", "Against each slot's own angle: [estimation_slot_angles.md](estimation_slot_angles.md).",
              "", "## Figures", ""]
    for name, what in (("fig9_training.png", "Fig. 9: goals and collisions per goal during training"),
                       ("fig10_own.png", "Fig. 10: own-policy success per sensor, laser reference"),
                       ("fig11a_load90_5min.png", "Fig. 11a: the camera90 policy on every sensor, 5 min"),
                       ("fig11b_load90_60min.png", "Fig. 11b: the same, fine-tuning"),
                       ("fig11c_load360_5min.png", "Fig. 11c: the camera360 policy on every sensor, 5 min"),
                       ("fig11d_load360_60min.png", "Fig. 11d: the same, fine-tuning"),
                       ("transfer_heatmap.png", "the full transfer matrix"),
                       ("estimation_mae.png", "estimation MAE per FOV and source code, against the laser"),
                       ("estimation_mae_slot_angles.png", "the same, against each slot's own angle")):
        if (out / name).exists():
            lines.append(f"- [{what}]({name})")
    discussion = out / "discussion.md"
    if discussion.exists():
        lines += ["", discussion.read_text().strip()]
    lines += ["", "Raw data: `results.json`; per-job results, policies and training metrics: "
              f"`{results.get('cache', 'cache')}/` (one file per job, named by the hash of its config; "
              "delete one to redo it)."]
    return "\n".join(lines) + "\n"

