"""Independent references of the statistics hsr.stats and hsr.reproduce compute, written out
in numpy and closed form for the tests: the interquartile mean, the Wilson interval, the
percentile bootstrap and the two-stage (seed, then repeat) bootstrap by enumeration, the
Student t interval with its quantiles written out, and the seed derivations of hsr.seeds."""

from __future__ import annotations

import itertools
import math

import numpy as np


def iqm_by_hand(x) -> float:
    """Interquartile mean with scipy.stats.trim_mean's rule, written out: sort, drop
    floor(n / 4) values at each end, average the rest."""
    x = np.sort(np.asarray(x, float).ravel())
    k = len(x) // 4
    return float(x[k : len(x) - k].mean())


def wilson(k, n, z=1.959963984540054) -> tuple[float, float]:
    """The 95 % Wilson score interval of k successes in n trials, in closed form."""
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z / (1 + z * z / n) * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    return centre - half, centre + half


def _percentile_bounds(values, level: float) -> list[float]:
    """The percentile interval of equally likely ``values``: a bound is the smallest value whose
    cumulative probability reaches its percentile. Each bound's atom must extend at least 0.8 %
    of probability past the percentile on both sides (5 standard errors of a 10,000-draw
    Monte-Carlo percentile), so a bootstrap that samples instead of enumerating lands on the
    same value."""
    values = np.sort(np.asarray(values, float))
    out = []
    for q in ((1 - level) / 2, (1 + level) / 2):
        x = values[math.ceil(q * len(values)) - 1]
        below, upto = np.mean(values < x - 1e-12), np.mean(values <= x + 1e-12)
        assert below <= q - 0.008 and upto >= q + 0.008, (q, below, upto)
        out.append(float(x))
    return out


def exact_bootstrap_ci(strata, statistic, level=0.95) -> list[float]:
    """The percentile bootstrap CI of ``statistic`` by enumeration: each stratum resampled
    with replacement on its own, every combination equally likely (one stratum: all n**n
    resamples); bounds as :func:`_percentile_bounds`."""
    strata = [np.asarray(s, float) for s in strata]
    resamples = itertools.product(*[itertools.product(range(len(s)), repeat=len(s)) for s in strata])
    values = [statistic(np.concatenate([s[list(i)] for s, i in zip(strata, idx)])) for idx in resamples]
    return _percentile_bounds(values, level)


def _two_stage_resamples(k: int, n: int):
    """Every resample of the two-stage bootstrap of k seeds of n repeats each, equally likely:
    (the k drawn seeds, the n drawn repeat indices of each drawn seed)."""
    for picks in itertools.product(range(k), repeat=k):
        for reps in itertools.product(itertools.product(range(n), repeat=n), repeat=k):
            yield picks, reps


def exact_two_stage_ci(runs, statistic, level=0.95) -> list[float]:
    """The two-stage bootstrap CI by enumeration: the k training seeds drawn with replacement,
    then each drawn seed's n repeats drawn with replacement; ``statistic`` of the concatenated
    runs; every one of the k**k * (n**n)**k resamples equally likely."""
    runs = np.asarray(runs, float)
    k, n = runs.shape
    values = [
        statistic(np.concatenate([runs[p][list(r)] for p, r in zip(picks, reps)]))
        for picks, reps in _two_stage_resamples(k, n)
    ]
    return _percentile_bounds(values, level)


def exact_paired_two_stage_ci(a, b, statistic, level=0.95) -> list[float]:
    """As :func:`exact_two_stage_ci` for statistic(A) - statistic(B), A's and B's seed k drawn
    together and their repeats at the same drawn indices (the pairs kept)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    k, n = a.shape
    values = []
    for picks, reps in _two_stage_resamples(k, n):
        xa = np.concatenate([a[p][list(r)] for p, r in zip(picks, reps)])
        xb = np.concatenate([b[p][list(r)] for p, r in zip(picks, reps)])
        values.append(statistic(xa) - statistic(xb))
    return _percentile_bounds(values, level)


#: Student t quantiles t(0.975, df), from tables (df = 1, 2, 4).
T975 = {1: 12.706204736174705, 2: 4.302652729911275, 4: 2.7764451051977987}


def t_interval(values) -> list[float]:
    """The 95 % Student t interval of the mean of ``values``: mean -/+ t(0.975, k - 1) s / sqrt(k)."""
    v = np.asarray(values, float)
    k = v.size
    half = T975[k - 1] * v.std(ddof=1) / math.sqrt(k)
    return [float(v.mean() - half), float(v.mean() + half)]


def training_seed(seed: int, episode: int) -> int:
    """The environment seed of training episode ``episode`` of the run seeded ``seed``: the
    formula every cached training was made with."""
    return (seed * 1_000_003 + episode) % 2**31


def legacy_eval_seed(seed: int, repeat: int, episode: int) -> int:
    """Episode ``episode`` of repeat ``repeat`` of evaluation seed ``seed`` on the legacy
    stream (version 1): the training formula of the seed ``seed * 7919 + repeat``."""
    return ((seed * 7919 + repeat) * 1_000_003 + episode) % 2**31


#: The spawn-key codes of docs/reproduce.md's seed purposes.
PURPOSE_CODE = {"eval": 1, "finetune": 2, "precision": 3, "select": 4, "world": 5}


def stream_eval_seed(purpose: str, seed: int, repeat: int, episode: int) -> int:
    """The version-2 seed of docs/reproduce.md: SeedSequence(seed, spawn_key=(purpose code, 0,
    repeat, episode))'s first 64-bit word, mapped into [2**31, 2**63)."""
    word = np.random.SeedSequence(seed, spawn_key=(PURPOSE_CODE[purpose], 0, repeat, episode)).generate_state(
        1, np.uint64
    )[0]
    return 2**31 + int(word) % (2**63 - 2**31)
