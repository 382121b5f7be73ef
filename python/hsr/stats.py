"""Statistics of success rates over training seeds and evaluation repeats (``hsr reproduce``).

The paper reports one number per cell: the median success over 5 repeats of one policy. With
several training seeds a cell holds ``seeds x repeats`` runs; this module summarises them the
way Agarwal et al. ("Deep RL at the edge of the statistical precipice", NeurIPS 2021, the
rliable library) recommend, with scipy instead of rliable (rliable pulls in arch, statsmodels,
pandas and seaborn for two functions; see docs/reproduce.md):

- :func:`iqm`: the interquartile mean, ``scipy.stats.trim_mean(x, 0.25)`` (rliable's
  definition): the mean of the middle 50 % of all runs, robust to one outlying repeat and less
  noisy than the median.
- :func:`stratified_ci`: a percentile bootstrap CI of a statistic of all runs, resampling the
  repeats *within* each training seed (the strata), so every resample keeps every seed's
  share: ``scipy.stats.bootstrap`` with one sample per seed.
- :func:`paired_difference`: policy A minus policy B evaluated on the same evaluation seeds
  (same seed, same repeat = same goal sequence): IQM(A) - IQM(B) with a CI that resamples the
  (seed, repeat) *pairs*, stratified by the training seed.
- :func:`wilson_ci`: the Wilson score interval of goals / (goals + collisions) in one long
  run (``scipy.stats.binomtest(...).proportion_ci("wilson")``), for the precision evaluation.

Every function takes plain sequences (fractions in [0, 1]) and returns plain floats, so the
results stay JSON-able. ``None`` stands for "not defined" (too few runs).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

#: Confidence level of every interval.
CONFIDENCE = 0.95
#: Bootstrap resamples (rliable's default is 2,000; 10,000 makes the bounds stable to ~0.1 pt).
N_RESAMPLES = 10_000
#: Seed of the bootstrap's generator: the same data give the same interval.
BOOTSTRAP_SEED = 0


def _strata(runs: Sequence[Sequence[float]], name: str = "runs") -> list[np.ndarray]:
    """``runs`` (one sequence per training seed) as 1-D float arrays; checks the values."""
    if isinstance(runs, (str, bytes)) or not isinstance(runs, Sequence) or not runs:
        raise ValueError(f"{name}: one non-empty sequence of success values per seed, got {runs!r}")
    out = []
    for k, r in enumerate(runs):
        a = np.asarray(r, dtype=np.float64)
        if a.ndim != 1 or a.size == 0:
            raise ValueError(f"{name}[{k}]: a non-empty 1-D sequence, got shape {a.shape}")
        if not np.all(np.isfinite(a)):
            raise ValueError(f"{name}[{k}]: values must be finite, got {a.tolist()}")
        out.append(a)
    return out


def iqm(values, axis=None) -> float | np.ndarray:
    """Interquartile mean: the mean after trimming 25 % of the values at each end."""
    from scipy.stats import trim_mean

    return trim_mean(np.asarray(values, dtype=np.float64), 0.25, axis=axis)


def _bootstrap_indices(sizes: Sequence[int], statistic, n_resamples: int, seed: int) -> tuple[float, float]:
    """Percentile CI of ``statistic(index arrays, one per stratum)`` under a stratified bootstrap.

    scipy resamples each stratum's index array with replacement on its own (``paired=False``
    with one sample per stratum = stratified); ``statistic`` maps the resampled indices back
    to the data, so paired data stay paired."""
    from scipy.stats import bootstrap

    samples = [np.arange(n) for n in sizes]
    res = bootstrap(
        samples,
        statistic,
        n_resamples=n_resamples,
        confidence_level=CONFIDENCE,
        method="percentile",
        vectorized=True,
        axis=-1,
        paired=False,
        random_state=np.random.default_rng(seed),
    )
    lo, hi = float(res.confidence_interval.low), float(res.confidence_interval.high)
    return lo, hi


def stratified_ci(
    runs: Sequence[Sequence[float]], statistic: str = "iqm", n_resamples: int = N_RESAMPLES, seed: int = BOOTSTRAP_SEED
) -> tuple[float, float] | None:
    """95 % percentile-bootstrap CI of ``statistic`` ("iqm" or "mean") over all runs, the
    repeats resampled within each seed (``runs[k]``: the repeats of training seed k).

    None when every seed has a single run (nothing to resample within a stratum)."""
    strata = _strata(runs)
    fn = {"iqm": iqm, "mean": np.mean}.get(statistic)
    if fn is None:
        raise ValueError(f"statistic must be 'iqm' or 'mean', got {statistic!r}")
    if all(a.size < 2 for a in strata):
        return None

    def stat(*idx, axis=-1):
        return fn(np.concatenate([a[i] for a, i in zip(strata, idx)], axis=-1), axis=-1)

    return _bootstrap_indices([a.size for a in strata], stat, n_resamples, seed)


def summary(runs: Sequence[Sequence[float]]) -> dict:
    """One cell: ``per_seed`` (the paper's metric, the median over repeats, per seed),
    ``median`` (their median over seeds), ``iqm`` (over all seed x repeat runs) and ``ci``
    (its 95 % stratified bootstrap interval, or None)."""
    strata = _strata(runs)
    per_seed = [float(np.median(a)) for a in strata]
    ci = stratified_ci(strata)
    return {
        "per_seed": per_seed,
        "median": float(np.median(per_seed)),
        "iqm": float(iqm(np.concatenate(strata))),
        "ci": None if ci is None else list(ci),
    }


def paired_difference(
    a: Sequence[Sequence[float]],
    b: Sequence[Sequence[float]],
    n_resamples: int = N_RESAMPLES,
    seed: int = BOOTSTRAP_SEED,
) -> dict:
    """A minus B on the same evaluation seeds: ``a[k][r]`` and ``b[k][r]`` are repeat r of
    stratum k (a training seed) for each policy, the same goal sequence.

    Returns ``diff`` = IQM(A) - IQM(B) over all runs, ``mean_diff`` (the mean of the paired
    differences), ``ci`` (95 % bootstrap CI of ``diff``, resampling (seed, repeat) pairs
    within each seed; None when every seed has one pair) and ``n`` pairs."""
    sa, sb = _strata(a, "a"), _strata(b, "b")
    if [x.size for x in sa] != [x.size for x in sb]:
        raise ValueError(f"a and b must pair up: {[x.size for x in sa]} runs against {[x.size for x in sb]}")
    diff = float(iqm(np.concatenate(sa)) - iqm(np.concatenate(sb)))
    mean_diff = float(np.mean(np.concatenate(sa) - np.concatenate(sb)))
    ci = None
    if any(x.size >= 2 for x in sa):

        def stat(*idx, axis=-1):
            xa = np.concatenate([x[i] for x, i in zip(sa, idx)], axis=-1)
            xb = np.concatenate([x[i] for x, i in zip(sb, idx)], axis=-1)
            return iqm(xa, axis=-1) - iqm(xb, axis=-1)

        ci = list(_bootstrap_indices([x.size for x in sa], stat, n_resamples, seed))
    return {"diff": diff, "mean_diff": mean_diff, "ci": ci, "n": int(sum(x.size for x in sa))}


def wilson_ci(goals: int, collisions: int) -> tuple[float, float] | None:
    """95 % Wilson score interval of goals / (goals + collisions); None when both are 0.

    Each goal attempt of a long greedy run ends in a goal or a collision (timeouts are not
    counted, as in the success rate): a binomial count. Wilson keeps its coverage near 0 and 1,
    where our success rates sit, unlike the normal approximation."""
    for name, v in (("goals", goals), ("collisions", collisions)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 0:
            raise ValueError(f"{name} must be an integer >= 0, got {v!r}")
    n = int(goals) + int(collisions)
    if n == 0:
        return None
    from scipy.stats import binomtest

    ci = binomtest(int(goals), n).proportion_ci(confidence_level=CONFIDENCE, method="wilson")
    return float(ci.low), float(ci.high)
