"""Independent references of the statistics hsr.stats and hsr.reproduce compute, written out
in numpy and closed form for the tests: the interquartile mean, the Wilson interval and the
percentile bootstrap by enumeration."""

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


def exact_bootstrap_ci(strata, statistic, level=0.95) -> list[float]:
    """The percentile bootstrap CI of ``statistic`` by enumeration: each stratum resampled
    with replacement on its own, every combination equally likely (one stratum: all n**n
    resamples); a bound is the smallest value whose cumulative probability reaches its
    percentile. Each bound's atom must extend at least 0.8 % of probability past the
    percentile on both sides (5 standard errors of a 10,000-draw Monte-Carlo percentile), so a
    bootstrap that samples instead of enumerating lands on the same value."""
    strata = [np.asarray(s, float) for s in strata]
    resamples = itertools.product(*[itertools.product(range(len(s)), repeat=len(s)) for s in strata])
    values = np.sort([statistic(np.concatenate([s[list(i)] for s, i in zip(strata, idx)])) for idx in resamples])
    out = []
    for q in ((1 - level) / 2, (1 + level) / 2):
        x = values[math.ceil(q * len(values)) - 1]
        below, upto = np.mean(values < x), np.mean(values <= x)
        assert below <= q - 0.008 and upto >= q + 0.008, (q, below, upto)
        out.append(float(x))
    return out
