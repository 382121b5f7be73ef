"""The ablation study: does estimation help learning and reuse?

A named study beside the paper's protocol (:mod:`hsr.reproduce.study`): its cells are
:class:`~hsr.reproduce.study.Protocol` variants, its jobs come from the same
:func:`~hsr.reproduce.study.plan` and :func:`~hsr.reproduce.study.estimation_job` (so a job
equal to one of the paper's protocol, e.g. the laser's trainings, is the same cached job), and
its statistics are :mod:`hsr.stats` through the protocol's cell and curve functions.

- **Learning** (:attr:`Ablation.cells`): the four estimators on the paper layout (stage 1),
  then on the ``best`` one the variants of ``stage2`` (each a set of the factors aligned layout,
  ray-like aperture, ``mark_unseen``). Per cell and
  camera, 5 seeds: the learning curve, the steps to reach ``target`` success (seeds that never
  reach it are reported as such), Test 1 (own policy, 5-minute protocol) and the laser and
  camera360 policies on the camera (Tests 2 and 4 of the issue) as paired differences to the
  camera's own policy.
- **Fidelity** (cheap, no training): the 24 outputs against the noise-free laser rays, MAE
  and median over the measured slots, the estimated ones and all, for every estimator,
  layout, aperture and unseen option (:func:`hsr.reproduce.jobs.fidelity_split`).
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import NamedTuple

import numpy as np

from hsr._io import atomic_write
from hsr.names import CAMERAS, ESTIMATORS, LAYOUTS, SETUPS, STUDY_ESTIMATORS, Setup
from hsr.reproduce.jobs import Job, cached_result
from hsr.reproduce.runner import run_jobs
from hsr.reproduce.study import (
    Protocol,
    _cell,
    _cost,
    _learning_curve,
    estimation_job,
    plan,
)

#: The parts of the study: the cheap fidelity runs, and the trainings with their evaluations.
PARTS = ("fidelity", "learning")
#: Stage 2's factors, varied on the best estimator (:attr:`Ablation.stage2`).
FACTORS = ("aligned", "aperture", "unseen")
#: The policies loaded on each camera (the issue's Tests 2 and 4): the laser's and camera360's.
REUSED = ("laser", "camera360")


class Cell(NamedTuple):
    """One configuration of the cameras."""

    layout: str
    estimator: str
    aperture_deg: float | None  #: None: the whole bin (the paper's)
    mark_unseen: bool

    @property
    def name(self) -> str:
        ap = "bin" if self.aperture_deg is None else f"{self.aperture_deg:g}deg"
        return f"{self.layout}/{self.estimator}/{ap}" + ("/unseen" if self.mark_unseen else "")

    @classmethod
    def of(cls, setup: Setup) -> Cell:
        """The cell of a camera setup (``hsr.names.SETUPS``; its aperture is in radians)."""
        ap = None if setup.aperture is None else round(math.degrees(setup.aperture), 9)
        return cls(setup.layout, setup.estimator, ap, setup.mark_unseen)


#: The cells every other is compared with, paired (``versus_<key>.md``): no estimation (does
#: estimation help?) and ``v1``, the library's default before this ablation (does a cell beat
#: it? the one that did is now ``hsr.names.DEFAULT``).
#: key -> (cell, title, what it is)
BASELINES = {
    "none": (
        Cell("paper", "none", None, False),
        "Against no estimation",
        "the paper layout, unknown slots read range_max",
    ),
    "v1": (
        Cell.of(SETUPS["v1"]),
        "Against v1, the default before the ablation",
        "hsr's default configuration before this ablation, hsr.names.SETUPS['v1']",
    ),
}


@dataclass(frozen=True)
class Ablation:
    """What the ablation runs. The training and evaluation budget is ``base``'s (a Protocol:
    train_steps, seeds, recipe, repeats, eval_minutes, eval_seed, curve_bins)."""

    base: Protocol = field(default_factory=Protocol)
    #: the cameras trained and evaluated; the laser is the reference and camera360 a reused policy
    sensors: tuple[str, ...] = ("laser", "camera90", "camera180", "camera360")
    estimators: tuple[str, ...] = STUDY_ESTIMATORS  #: stage 1, on the paper layout
    best: str = "paper"  #: stage 2's estimator (pick it from stage 1's results)
    #: which stages run: 1 = the estimators on the paper layout; 2 = the ``stage2`` variants of
    #: ``best`` (stage 1 alone answers "does estimation help")
    stages: tuple[int, ...] = (1, 2)
    #: stage 2's cells, each a "+"-joined set of :data:`FACTORS` applied to the paper layout's
    #: ``best`` cell: "aligned" (the aligned layout), "aperture" (``aperture_deg`` beams),
    #: "unseen" (``mark_unseen``). The default follows the fidelity part (no training): on the
    #: paper layout a thin aperture reads rays at Eq. 2's angles, not the laser's, and without
    #: ``mark_unseen`` it makes the edge beams spurious range_max readings; so stage 2 trains
    #: the layout alone and the one configuration meeting the 0.10 m goal.
    stage2: tuple[str, ...] = ("aligned", "aligned+aperture+unseen")
    aperture_deg: float = 1.0  #: stage 2's ray-like aperture, degrees (docs/method.md's pick for the sim camera)
    target: float = 0.8  #: learning speed: training steps until the success during training reaches this
    fidelity_sensors: tuple[str, ...] = ("camera90", "camera180")
    fidelity_apertures_deg: tuple = (None, 2.0, 1.0)  #: None: the whole bin
    fidelity_steps: int = 2_000  #: steps of each fidelity run (reactive controller)

    def __post_init__(self) -> None:
        if not isinstance(self.base, Protocol):
            raise TypeError(f"base must be a Protocol, got {type(self.base).__name__}")
        if "laser" not in self.sensors or not set(self.sensors) <= {"laser", *CAMERAS}:
            raise ValueError(f"sensors must hold the laser and cameras of {CAMERAS}, got {self.sensors}")
        if not self.stages or not set(self.stages) <= {1, 2} or len(set(self.stages)) != len(self.stages):
            raise ValueError(f"stages: a non-empty subset of (1, 2), got {self.stages!r}")
        if not isinstance(self.stage2, tuple) or not self.stage2 or len(set(self.stage2)) != len(self.stage2):
            raise ValueError(f"stage2: a non-empty tuple of distinct variants, got {self.stage2!r}")
        for v in self.stage2:
            f = v.split("+") if isinstance(v, str) else None
            if not f or not set(f) <= set(FACTORS) or len(set(f)) != len(f):
                raise ValueError(f"stage2: each variant is a '+'-joined set of {FACTORS}, got {v!r}")
        if not self.estimators or not set(self.estimators) <= set(ESTIMATORS) or self.best not in ESTIMATORS:
            raise ValueError(f"estimators/best: choose from {ESTIMATORS}")
        if not set(self.fidelity_sensors) <= set(CAMERAS) or not self.fidelity_sensors:
            raise ValueError(f"fidelity_sensors: choose from {CAMERAS}")
        for a in (self.aperture_deg, *[a for a in self.fidelity_apertures_deg if a is not None]):
            if not (isinstance(a, (int, float)) and not isinstance(a, bool) and math.isfinite(a) and a > 0):
                raise ValueError(f"apertures must be > 0 degrees, got {a!r}")
        if not (isinstance(self.target, (int, float)) and 0 < self.target <= 1):
            raise ValueError(f"target must be in (0, 1], got {self.target!r}")
        if not isinstance(self.fidelity_steps, int) or isinstance(self.fidelity_steps, bool) or self.fidelity_steps < 1:
            raise ValueError(f"fidelity_steps must be an integer >= 1, got {self.fidelity_steps!r}")

    @classmethod
    def quick(cls, **overrides) -> Ablation:
        """The whole pipeline on a tiny budget: the plumbing, not results."""
        base = {
            "base": Protocol.quick(),
            "fidelity_steps": 60,
            "fidelity_sensors": ("camera90",),
            "fidelity_apertures_deg": (None, 1.0),
            "estimators": ("none", "paper"),
        }
        return cls(**{**base, **overrides})

    @property
    def cells(self) -> list[Cell]:
        """Stage 1 (every estimator, paper layout), then stage 2 on ``best`` (those of ``stages``)."""
        out = [Cell("paper", e, None, False) for e in self.estimators] if 1 in self.stages else []
        for c in map(self.variant, self.stage2 if 2 in self.stages else ()):
            if c not in out:
                out.append(c)
        return out

    def variant(self, factors: str) -> Cell:
        """The cell of one stage-2 variant (see ``stage2``)."""
        f = set(factors.split("+"))
        return Cell(
            "aligned" if "aligned" in f else "paper",
            self.best,
            self.aperture_deg if "aperture" in f else None,
            "unseen" in f,
        )

    def protocol(self, cell: Cell) -> Protocol:
        """The Protocol of one cell (its jobs are that protocol's)."""
        return replace(
            self.base,
            sensors=tuple(self.sensors),
            layout=cell.layout,
            estimator=cell.estimator,
            aperture=None if cell.aperture_deg is None else math.radians(cell.aperture_deg),
            mark_unseen=cell.mark_unseen,
        )

    @property
    def fidelity_cells(self) -> list[Cell]:
        return [
            Cell(lay, est, a, mu)
            for lay in LAYOUTS
            for est in STUDY_ESTIMATORS
            for a in self.fidelity_apertures_deg
            for mu in (False, True)
        ]

    def to_dict(self) -> dict:
        return {
            "base": self.base.to_dict(),
            "sensors": list(self.sensors),
            "estimators": list(self.estimators),
            "best": self.best,
            "stages": list(self.stages),
            "stage2": list(self.stage2),
            "aperture_deg": self.aperture_deg,
            "target": self.target,
            "fidelity_sensors": list(self.fidelity_sensors),
            "fidelity_apertures_deg": list(self.fidelity_apertures_deg),
            "fidelity_steps": self.fidelity_steps,
            "cells": [c.name for c in self.cells],
        }


@dataclass
class AblationPlan:
    """The jobs of an ablation, by role."""

    train: dict  #: (cell, sensor, seed) -> Job
    transfer: dict  #: (cell, policy sensor, seed, sensor) -> Job (own, laser and camera360 policies)
    fidelity: dict  #: (cell, sensor) -> Job

    def all(self, parts=PARTS) -> list[Job]:
        jobs = [*self.fidelity.values()] if "fidelity" in parts else []
        if "learning" in parts:
            jobs += [*self.train.values(), *self.transfer.values()]
        unique = {j.key: j for j in jobs}  # the laser's jobs are shared by every cell
        return list(unique.values())


def ablation_plan(ab: Ablation) -> AblationPlan:
    """Every job of ``ab`` (nothing runs): the cells' protocol jobs it needs, and the fidelity runs."""
    train, transfer = {}, {}
    for cell in ab.cells:
        p = plan(ab.protocol(cell))
        for (s, seed), job in p.train.items():
            train[cell, s, seed] = job
        for (ps, seed, s), job in p.transfer.items():
            if s != "laser" and s != "camera360" and (ps == s or ps in REUSED):
                transfer[cell, ps, seed, s] = job
    fidelity = {}
    for cell in ab.fidelity_cells:
        pr = replace(ab.protocol(cell), estimation_steps=ab.fidelity_steps)
        for s in ab.fidelity_sensors:
            fidelity[cell, s] = estimation_job(pr, cell.layout, cell.estimator, s, median=True)
    return AblationPlan(train, transfer, fidelity)


def steps_to_reach(curve: dict, target: float) -> list[float | None]:
    """Per seed, the training steps at the end of the first bin of ``curve``
    (:func:`~hsr.reproduce.study._learning_curve`) whose success reaches ``target``; None for
    a seed that never does."""
    centres = np.asarray(curve["steps"], np.float64)
    half = (centres[1] - centres[0]) / 2 if len(centres) > 1 else centres[0]
    out = []
    for seed in curve["per_seed"]:
        hit = [k for k, v in enumerate(seed) if v is not None and v >= target]
        out.append(float(centres[hit[0]] + half) if hit else None)
    return out


def learning_speed(curve: dict, target: float) -> dict:
    """Steps to ``target`` per seed; how many seeds reached it; the mean over those that did and
    its 95 % bootstrap CI over seeds (None with fewer than two)."""
    from hsr import stats

    per_seed = steps_to_reach(curve, target)
    got = [v for v in per_seed if v is not None]
    ci = stats.stratified_ci([got], "mean") if len(got) > 1 else None
    return {
        "target": target,
        "per_seed": per_seed,
        "reached": len(got),
        "seeds": len(per_seed),
        "mean": float(np.mean(got)) if got else None,
        "ci": None if ci is None else list(ci),
    }


def collect_ablation(ab: Ablation, p: AblationPlan, cache: Path, parts=PARTS) -> dict:
    """The results dict from the cached jobs (every job of ``parts`` must have run)."""
    got = {j.key: cached_result(cache, j) for j in p.all(parts)}
    missing = [j.describe() for j in p.all(parts) if got[j.key] is None]
    if missing:
        raise RuntimeError(f"{len(missing)} jobs have no result yet, e.g. {missing[0]}")
    seeds = ab.base.seeds
    results: dict = {"study": "ablation", "ablation": ab.to_dict(), "parts": list(parts), "cache": str(cache)}
    if "fidelity" in parts:
        rows = []
        for (cell, s), job in p.fidelity.items():
            r = got[job.key]
            for split, v in r["laser_median"].items():
                rows.append(
                    {
                        "layout": cell.layout,
                        "estimator": cell.estimator,
                        "aperture_deg": cell.aperture_deg,
                        "mark_unseen": cell.mark_unseen,
                        "sensor": s,
                        "slots": split,
                        **v,
                    }
                )
        results["fidelity"] = rows
    if "learning" in parts:
        learning, trained = [], {}
        for cell in ab.cells:
            for s in ab.sensors:
                # Cells that train the same jobs (the laser everywhere, camera360 whatever the
                # estimator) have one learning entry, listing the cells it stands for.
                keys = tuple(p.train[cell, s, seed].key for seed in seeds)
                if keys in trained:
                    trained[keys]["shared_with"].append(cell.name)
                    continue
                runs = [got[k] for k in keys]
                curve = _learning_curve([cache / r["metrics"] for r in runs], ab.base.train_steps, ab.base.curve_bins)
                entry = {"cell": cell.name, "sensor": s, "curve": curve, "speed": learning_speed(curve, ab.target)}
                entry["shared_with"] = []
                trained[keys] = entry
                if s not in ("laser", "camera360"):
                    entry["own"] = {
                        "runs": _cell([got[p.transfer[cell, s, seed, s].key] for seed in seeds], seeds)["runs"]
                    }
                    for ps in REUSED:
                        if (cell, ps, seeds[0], s) in p.transfer:
                            other = _cell([got[p.transfer[cell, ps, seed, s].key] for seed in seeds], seeds)
                            entry.setdefault("reuse_runs", {})[ps] = other["runs"]
                learning.append(entry)
        results["learning"] = learning
    return learning_statistics(results)


def learning_statistics(results: dict) -> dict:
    """``results`` with the statistics of its learning entries computed from their runs: the
    own policy's median, IQM and both intervals (:func:`hsr.stats.summary`), each reused
    policy's IQM and its repeat-level and seed-level difference to the own policy, the
    ``versus_<baseline>`` rows and their Holm-corrected ``families``; the schema version."""
    from hsr import stats
    from hsr.reproduce.study import RESULTS_SCHEMA, family

    results = dict(results)
    for e in results.get("learning") or []:
        if "own" not in e:
            continue
        own = e["own"]["runs"]
        su = stats.summary(own)
        e["own"] = {"runs": own, **{k: su[k] for k in ("median", "iqm", "ci", "seed_level")}}
        e["reuse"] = {}
        for ps, runs in (e.get("reuse_runs") or {}).items():
            other = stats.summary(runs)
            e["reuse"][ps] = {
                "iqm": other["iqm"],
                "ci": other["ci"],
                **stats.paired_difference(runs, own),
                "seed_level": stats.paired_seed_level(runs, own),
            }
    fams = []
    if "learning" in results:
        for key, (cell, title, _) in BASELINES.items():
            rows = versus_baseline(results["learning"], cell.name)
            results[f"versus_{key}"] = rows
            if rows:
                members = [
                    {
                        "label": f"{r['cell']} minus {cell.name}, {r['sensor']}, {r['policy']} policy",
                        "estimate": r["diff"],
                        "ci": r["ci"],
                        "seed_level": r["seed_level"],
                    }
                    for r in rows
                ]
                f = family(f"versus_{key}", members, f"ablation: {title.lower()} (`{cell.name}`)")
                f["what"] = f"each cell minus `{cell.name}`, per camera and policy (versus_{key}.md)"
                for r, m in zip(rows, f["members"]):
                    r["holm"] = {
                        "family": f["key"],
                        "p": m["p"],
                        "p_holm": m["p_holm"],
                        "established": m["established"],
                    }
                fams.append(f)
    results["families"] = fams
    results["schema"] = RESULTS_SCHEMA
    return results


def rerender_ablation(out: str | os.PathLike) -> dict:
    """Rewrite every output of a finished ablation in ``out`` from its results.json alone, with
    the statistics of the current schema (:func:`learning_statistics`): no job runs and no cache
    is read."""
    from hsr.reproduce.study import read_results

    out = Path(out)
    results = read_results(out / "results.json", study="ablation")
    ab = results["ablation"]
    results["ablation"] = {**ab, "base": {"streams": 1, **ab["base"]}}  # a base without it ran on 1
    results = learning_statistics(results)
    write_ablation(out, results)
    return results


def versus_baseline(learning: list[dict], baseline: str) -> list[dict]:
    """Each cell minus ``baseline`` (the paper layout without estimation), per single camera
    and policy (its own, the laser's, camera360's), paired training seed by training seed and
    repeat by repeat (the same evaluation episodes): does estimation help, and how much."""
    from hsr import stats

    by = {(e["cell"], e["sensor"]): e for e in learning if "own" in e}
    out = []
    for (cell, s), e in by.items():
        base = by.get((baseline, s))
        if cell == baseline or base is None:
            continue
        pairs = [("own", e["own"]["runs"], base["own"]["runs"])]
        for ps in REUSED:
            a, b = (e.get("reuse_runs") or {}).get(ps), (base.get("reuse_runs") or {}).get(ps)
            if a is not None and b is not None:
                pairs.append((ps, a, b))
        for policy, a, b in pairs:
            out.append(
                {
                    "cell": cell,
                    "sensor": s,
                    "policy": policy,
                    **stats.paired_difference(a, b),
                    "seed_level": stats.paired_seed_level(a, b),
                }
            )
    return out


def _num(x, scale=1.0, fmt="{:.3f}") -> str:
    return "–" if x is None or (isinstance(x, float) and math.isnan(x)) else fmt.format(x * scale)


def _ci(ci, scale=100.0) -> str:
    return "" if not ci else f" [{ci[0] * scale:.0f}, {ci[1] * scale:.0f}]"


def _diff_ci(ci) -> str:
    """A repeat-level interval of a difference, signed whole points."""
    from hsr.reproduce import report

    return report._interval(tuple(ci) if ci else None, signed=True)


def _seed_ci(entry: dict | None, signed: bool = False) -> str:
    """An entry's seed-level interval (points), marked as hsr.reproduce.report marks it."""
    from hsr.reproduce import report

    return report._seed_interval(entry or {}, signed=signed)


def write_ablation(out: Path, results: dict) -> list[Path]:
    """results.json, fidelity.md/.csv, learning.md, the figures and README.md in ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    written = []

    def write(name: str, text: str) -> None:
        atomic_write(out / name, lambda tmp: Path(tmp).write_text(text))
        written.append(out / name)

    write("results.json", json.dumps(results, indent=1, allow_nan=True))
    from hsr.reproduce import report

    written += report.write_families(results, out)
    written += report.write_rliable(results, out)
    if "fidelity" in results:
        rows = results["fidelity"]
        write(
            "fidelity.csv",
            "layout,estimator,aperture_deg,mark_unseen,sensor,slots,count,mae,median\n"
            + "".join(
                f"{r['layout']},{r['estimator']},{'' if r['aperture_deg'] is None else r['aperture_deg']},"
                f"{int(r['mark_unseen'])},{r['sensor']},{r['slots']},{r['count']},{r['mae']:.6f},{r['median']:.6f}\n"
                for r in rows
            ),
        )
        write("fidelity.md", _fidelity_md(rows))
        written += fig_fidelity(rows, out / "fidelity.png")
    if "learning" in results:
        write("learning.md", _learning_md(results["learning"], results["ablation"]["target"]))
        for key in BASELINES:
            if results.get(f"versus_{key}"):
                write(f"versus_{key}.md", _versus_md(results[f"versus_{key}"], key))
        written += fig_learning(results["learning"], out / "learning_curves.png")
    write("README.md", _readme(out, results))
    return written


def _fidelity_md(rows: list[dict]) -> str:
    idx = {(r["layout"], r["estimator"], r["aperture_deg"], r["mark_unseen"], r["sensor"], r["slots"]): r for r in rows}
    sensors = sorted({r["sensor"] for r in rows}, key=lambda s: int(s.removeprefix("camera")))
    lines = [
        "# Fidelity: the 24 outputs against the noise-free laser rays",
        "",
        (
            "|output − laser ray| in metres, MAE / median, over the measured slots, the estimated "
            "ones and all 24; share of slots measured. Reactive controller on the true laser scan "
            "(the same trajectories for every configuration)."
        ),
        "",
        "| layout | estimator | aperture | unseen | "
        + " | ".join(f"{s} measured | {s} estimated | {s} all | {s} measured share" for s in sensors)
        + " |",
        "|---|---|---|---|" + "---:|" * (4 * len(sensors)),
    ]
    keys = sorted(
        {k[:4] for k in idx},
        # whole bin first, then the apertures from wide to thin (a total order: set order varies)
        key=lambda k: (LAYOUTS.index(k[0]), ESTIMATORS.index(k[1]), (0, 0.0) if k[2] is None else (1, -k[2]), k[3]),
    )
    for k in keys:
        cells = []
        for s in sensors:
            m, e, a = (idx.get((*k, s, split)) for split in ("measured", "estimated", "all"))
            for r in (m, e, a):
                cells.append("–" if r is None else f"{_num(r['mae'])} / {_num(r['median'])}")
            cells.append("–" if not a or not a["count"] else f"{100 * m['count'] / a['count']:.0f} %")
        ap = "bin" if k[2] is None else f"{k[2]:g}°"
        lines.append(f"| {k[0]} | {k[1]} | {ap} | {'yes' if k[3] else 'no'} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def _versus_md(rows: list[dict], key: str) -> str:
    baseline, title, what = BASELINES[key]
    lines = [
        f"# {title}",
        "",
        (
            f"Each configuration minus `{baseline.name}` ({what}), "
            "on the same camera and the same evaluation episodes, paired training seed by training seed "
            "and repeat by repeat: IQM difference [repeat-level 95 % CI] · [seed-level 95 % CI], points "
            "(ᵗ = the t interval over the seeds, wider than the two-stage bootstrap); ✓ = established "
            "after Holm's correction over this file's comparisons (`families.md`). own: the "
            "camera's own policy (Test 1); laser / camera360: that policy loaded on the camera, each trained "
            "with the configuration's own camera settings where it has cameras."
        ),
        "",
        "| cell | sensor | own policy | laser policy | camera360 policy |",
        "|---|---|---:|---:|---:|",
    ]
    by: dict = {}
    for r in rows:
        by.setdefault((r["cell"], r["sensor"]), {})[r["policy"]] = r
    for (cell, s), d in by.items():
        cells = []
        for policy in ("own", *REUSED):
            r = d.get(policy)
            if r is None:
                cells.append("–")
                continue
            mark = " ✓" if (r.get("holm") or {}).get("established") else ""
            cells.append(f"{_num(r['diff'], 100, '{:+.1f}')} {_diff_ci(r['ci'])} · {_seed_ci(r, signed=True)}{mark}")
        lines.append(f"| {cell} | {s} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def _learning_md(learning: list[dict], target: float) -> str:
    lines = [
        "# Learning speed, final success and reuse",
        "",
        (
            f"Steps to {100 * target:.0f} % success during training: the mean over the seeds that reached it "
            "[95 % CI over seeds], and how many did. Test 1: the camera's own policy, IQM over seed × repeat "
            "runs [repeat-level 95 % CI] · [seed-level 95 % CI]. Reuse: the laser / camera360 policy on the "
            "camera minus the own policy, paired on the evaluation seeds, IQM difference [repeat-level] "
            "· [seed-level 95 % CI], points (ᵗ = the t interval over the seeds; docs/reproduce.md)."
        ),
        "",
        (
            "| cell | sensor | steps to target | reached | own policy (Test 1) | laser policy − own | "
            "camera360 policy − own |"
        ),
        "|---|---|---:|---:|---:|---:|---:|",
    ]
    for e in learning:
        sp = e["speed"]
        steps = (
            "–"
            if sp["mean"] is None
            else f"{sp['mean']:,.0f}" + (f" [{sp['ci'][0]:,.0f}, {sp['ci'][1]:,.0f}]" if sp["ci"] else "")
        )
        own = e.get("own")
        ownt = "–" if not own else f"{_num(own['iqm'], 100, '{:.0f}')}{_ci(own['ci'])} · {_seed_ci(own)}"
        reuse = []
        for ps in REUSED:
            d = (e.get("reuse") or {}).get(ps)
            reuse.append(
                "–" if not d else f"{_num(d['diff'], 100, '{:+.0f}')} {_diff_ci(d['ci'])} · {_seed_ci(d, signed=True)}"
            )
        shared = e.get("shared_with") or []
        cell = e["cell"] + (f" (one training for {1 + len(shared)} cells)" if shared else "")
        lines.append(
            f"| {cell} | {e['sensor']} | {steps} | {sp['reached']}/{sp['seeds']} | {ownt} | " + " | ".join(reuse) + " |"
        )
    return "\n".join(lines) + "\n"


def fig_fidelity(rows: list[dict], path: Path) -> list[Path]:
    """Measured-slot and estimated-slot MAE per configuration, one panel per camera."""
    from hsr.reproduce import report

    sensors = sorted({r["sensor"] for r in rows}, key=lambda s: int(s.removeprefix("camera")))
    with report._figure(path, 1, len(sensors), figsize=(6.5 * len(sensors), 7)) as (_, axes):
        for ax, s in zip(axes[0], sensors):
            _fidelity_panel(ax, [r for r in rows if r["sensor"] == s], s)
    return [Path(path)]


def _fidelity_panel(ax, rows: list[dict], s: str) -> None:
    mine = [r for r in rows if r["slots"] != "all"]
    labels = sorted({Cell(r["layout"], r["estimator"], r["aperture_deg"], r["mark_unseen"]).name for r in mine})
    y = np.arange(len(labels))
    for k, split in enumerate(("measured", "estimated")):
        v = {
            Cell(r["layout"], r["estimator"], r["aperture_deg"], r["mark_unseen"]).name: r["mae"]
            for r in mine
            if r["slots"] == split
        }
        ax.barh(y + (k - 0.5) * 0.4, [v.get(lab, np.nan) for lab in labels], height=0.4, label=split)
    ax.axvline(0.10, color="k", ls="--", lw=0.8, label="0.10 m goal")
    ax.set_yticks(y, labels, fontsize=7)
    ax.set_xlabel("MAE against the laser ray (m)")
    ax.set_title(s)
    ax.legend(fontsize=8)


def fig_learning(learning: list[dict], path: Path) -> list[Path]:
    """Success during training over steps, the mean over seeds with its 95 % CI band, one
    panel per sensor, one line per cell."""
    from hsr.reproduce import report

    sensors = list(dict.fromkeys(e["sensor"] for e in learning))
    with report._figure(path, 1, len(sensors), figsize=(5 * len(sensors), 4)) as (_, axes):
        for ax, s in zip(axes[0], sensors):
            _learning_panel(ax, [e for e in learning if e["sensor"] == s], s)
    return [Path(path)]


def _learning_panel(ax, learning: list[dict], s: str) -> None:
    for e in learning:
        c = e["curve"]
        x = np.asarray(c["steps"])
        m = np.array([np.nan if v is None else v for v in c["mean"]])
        shared = e.get("shared_with") or []
        (line,) = ax.plot(x, 100 * m, label=e["cell"] + (f" (+{len(shared)} cells, one training)" if shared else ""))
        lo = np.array([np.nan if b is None else b[0] for b in c["ci"]])
        hi = np.array([np.nan if b is None else b[1] for b in c["ci"]])
        ax.fill_between(x, 100 * lo, 100 * hi, color=line.get_color(), alpha=0.15)
    ax.set_title(s)
    ax.set_xlabel("training steps")
    ax.set_ylabel("success during training (%)")
    ax.set_ylim(0, 100)
    ax.legend(fontsize=6)


def _readme(out: Path, results: dict) -> str:
    ab = results["ablation"]
    quick = ab["base"]["train_steps"] < 10_000 or ab["fidelity_steps"] < 500
    lines = [
        "# hsr reproduce --ablation: does estimation help learning and reuse?",
        "",
        "Generated by `hsr reproduce --ablation` (python/hsr/reproduce/ablation.py); every number below "
        "was measured by the run that wrote this folder."
        + (" **A tiny-budget run: it checks the pipeline; its numbers mean nothing.**" if quick else ""),
        "",
        f"- Parts run: {', '.join(results['parts'])}. Cells (layout/estimator/aperture[/unseen]): "
        + ", ".join(f"`{c}`" for c in ab["cells"])
        + ".",
        (
            f"- Learning: sensors {', '.join(ab['sensors'])}; {len(ab['base']['seeds'])} seeds, "
            f"{ab['base']['train_steps']:,} steps each, recipe `{ab['base']['recipe']}`; "
            f"{ab['base']['repeats']} × {ab['base']['eval_minutes']:g}-minute greedy repeats."
        ),
        f"- Fidelity: {ab['fidelity_steps']:,} steps per camera and configuration, the reactive controller "
        f"driving on the true laser scan; cameras {', '.join(ab['fidelity_sensors'])}; apertures "
        + ", ".join("bin" if a is None else f"{a:g}°" for a in ab["fidelity_apertures_deg"])
        + ".",
        "",
        *(
            [
                '**Evaluated on the legacy seed streams (version 1; docs/reproduce.md, "Seeds").** '
                "Every evaluation here reset its episodes with seeds that training also used (evaluation "
                "seed 0's repeat k met training seed k's episodes); the statistics are recomputed from the "
                "stored runs (seed-level intervals, Holm's corrections), the evaluations are to be rerun on "
                "the separated streams (version 2).",
                "",
            ]
            if "learning" in results["parts"] and ab["base"].get("streams", 1) == 1
            else []
        ),
    ]
    for name, title in (
        ("fidelity.md", "Fidelity"),
        ("learning.md", "Learning"),
        *((f"versus_{k}.md", title) for k, (_, title, _) in BASELINES.items()),
        ("families.md", "Families of comparisons (Holm)"),
    ):
        if (out / name).exists():
            body = (out / name).read_text().strip().splitlines()[1:]
            lines += [f"## {title}", "", *body, ""]
    for name in ("fidelity.png", "learning_curves.png"):
        if (out / name).exists():
            lines.append(f"- [{name}]({name})")
    if (out / "discussion.md").exists():
        lines += ["", (out / "discussion.md").read_text().strip()]
    lines += ["", f"Raw data: `results.json`; per-job results: the cache `{results['cache']}`."]
    return "\n".join(lines) + "\n"


def reproduce_ablation(
    out: str | os.PathLike,
    ab: Ablation | None = None,
    parts=PARTS,
    backend: str = "local",
    workers: int | None = None,
    log=None,
    cache: str | os.PathLike | None = None,
) -> dict:
    """Run ``parts`` of ``ab`` (default: the full study) and write the outputs into ``out``.
    ``cache``: the job cache (default ``out/cache``; the paper protocol's cache shares its
    equal jobs)."""
    ab = ab or Ablation()
    unknown = [x for x in parts if x not in PARTS]
    if unknown or not parts:
        raise ValueError(f"parts: unknown {unknown}; choose from {PARTS}")
    out = Path(out)
    cache = Path(cache) if cache is not None else out / "cache"
    p = ablation_plan(ab)
    stages = []
    if "fidelity" in parts:
        stages.append(list(p.fidelity.values()))
    if "learning" in parts:
        stages += [
            list({j.key: j for j in p.train.values()}.values()),
            list({j.key: j for j in p.transfer.values()}.values()),
        ]
    for stage in stages:
        run_jobs(sorted(stage, key=_cost, reverse=True), cache, backend=backend, workers=workers, log=log)
    results = collect_ablation(ab, p, cache, parts)
    results["cache"] = os.path.relpath(cache, out)
    write_ablation(out, results)
    return results
