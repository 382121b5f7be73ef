"""Statistics of success rates over training seeds and evaluation repeats (``hsr reproduce``).

The paper reports one number per cell: the median success over 5 repeats of one policy. With
several training seeds a cell holds ``seeds x repeats`` runs; this module summarises them the
way Agarwal et al. ("Deep RL at the edge of the statistical precipice", NeurIPS 2021, the
rliable library) recommend, with scipy instead of rliable (rliable pulls in arch, statsmodels,
pandas and seaborn for two functions; see docs/reproduce.md):

- :func:`success_rate`: goals / (goals + collisions) of one run, and the rule for a run with
  neither (0.0; :func:`wilson_ci` gives it the whole [0, 1]).
- :func:`iqm`: the interquartile mean, ``scipy.stats.trim_mean(x, 0.25)`` (rliable's
  definition): the mean of the middle 50 % of all runs, robust to one outlying repeat and less
  noisy than the median.

Two levels of interval, for two questions:

- **repeat level** (how precisely *these* trainings are measured): :func:`stratified_ci`, a
  percentile bootstrap of a statistic of all runs resampling the repeats *within* each
  training seed (``scipy.stats.bootstrap`` with one sample per seed), and
  :func:`paired_difference`, A minus B on the same evaluation seeds with a CI resampling the
  (seed, repeat) *pairs* within each training seed. Neither includes the spread between
  trainings.
- **seed level** (what another training would give: every claim about a policy or a method):
  :func:`seed_level_ci` and its paired form :func:`paired_seed_level`. A two-stage bootstrap
  (resample the training seeds with replacement, then the repeats within each drawn seed)
  beside a Student t interval over the per-seed values; with as few as 5 seeds a percentile
  bootstrap under-covers, so the wider of the two is reported and ``method`` says which.
  Each gives a two-sided p-value against a null value (the larger of the bootstrap's and the
  t test's, as the interval is the wider of the two).

- :func:`holm`: Holm's step-down correction of a family of p-values (decisions at
  :data:`ALPHA` with the family-wise error rate controlled).
- :func:`wilson_ci`: the Wilson score interval of goals / (goals + collisions) in one long
  run (``scipy.stats.binomtest(...).proportion_ci("wilson")``), for the precision evaluation.

Every function takes plain sequences (fractions in [0, 1]) and returns plain floats, so the
results stay JSON-able. ``None`` stands for "not defined" (too few runs or seeds).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

__all__ = [
    "CONFIDENCE",
    "N_RESAMPLES",
    "BOOTSTRAP_SEED",
    "ALPHA",
    "STATISTICS",
    "success_rate",
    "iqm",
    "stratified_ci",
    "summary",
    "paired_difference",
    "wilson_ci",
    "bootstrap_p",
    "seed_level_ci",
    "paired_seed_level",
    "holm",
]

#: Confidence level of every interval.
CONFIDENCE = 0.95
#: Bootstrap resamples (rliable's default is 2,000; 10,000 makes the bounds stable to ~0.1 pt).
N_RESAMPLES = 10_000
#: Seed of the bootstrap's generator: the same data give the same interval.
BOOTSTRAP_SEED = 0
#: Significance level of every decision (two-sided; 1 - CONFIDENCE).
ALPHA = 0.05
#: The statistics a cell's interval can be of.
STATISTICS = ("iqm", "mean")


def _counts(goals, collisions) -> tuple[int, int]:
    for name, v in (("goals", goals), ("collisions", collisions)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 0:
            raise ValueError(f"{name} must be an integer >= 0, got {v!r}")
    return int(goals), int(collisions)


def success_rate(goals: int, collisions: int) -> float:
    """goals / (goals + collisions): the share of the run's goal attempts that reached the goal
    (time-outs count in neither).

    A run with no attempt (no goal and no collision: every episode timed out) reached no goal
    and scores 0.0, so it counts against its policy like any failure; :func:`wilson_ci` of it
    is the whole [0, 1] (it holds no attempt, so it says nothing about the rate)."""
    g, c = _counts(goals, collisions)
    return g / (g + c) if g + c else 0.0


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


def _statistic(name: str):
    fn = {"iqm": iqm, "mean": np.mean}.get(name)
    if fn is None:
        raise ValueError(f"statistic must be one of {STATISTICS}, got {name!r}")
    return fn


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
    fn = _statistic(statistic)
    if all(a.size < 2 for a in strata):
        return None

    def stat(*idx, axis=-1):
        return fn(np.concatenate([a[i] for a, i in zip(strata, idx)], axis=-1), axis=-1)

    return _bootstrap_indices([a.size for a in strata], stat, n_resamples, seed)


def summary(runs: Sequence[Sequence[float]]) -> dict:
    """One cell: ``per_seed`` (the paper's metric, the median over repeats, per seed),
    ``median`` (their median over seeds), ``iqm`` (over all seed x repeat runs), ``ci`` (its
    95 % repeat-level interval, :func:`stratified_ci`, or None) and ``seed_level`` (its
    seed-level interval, :func:`seed_level_ci`, or None with one seed)."""
    strata = _strata(runs)
    per_seed = [float(np.median(a)) for a in strata]
    ci = stratified_ci(strata)
    return {
        "per_seed": per_seed,
        "median": float(np.median(per_seed)),
        "iqm": float(iqm(np.concatenate(strata))),
        "ci": None if ci is None else list(ci),
        "seed_level": seed_level_ci(strata),
    }


def paired_difference(
    a: Sequence[Sequence[float]],
    b: Sequence[Sequence[float]],
    n_resamples: int = N_RESAMPLES,
    seed: int = BOOTSTRAP_SEED,
    paired: bool = True,
) -> dict:
    """A minus B at the repeat level: ``a[k]`` and ``b[k]`` are the repeats of stratum k (a
    training seed) of each policy; with ``paired``, ``a[k][r]`` and ``b[k][r]`` met the same
    goal sequence (the same evaluation stream, seed and repeat).

    Returns ``diff`` = IQM(A) - IQM(B) over all runs, ``mean_diff`` (the mean of the paired
    differences; with ``paired=False`` the difference of the means), ``ci`` (95 % bootstrap CI
    of ``diff``: resampling (seed, repeat) pairs within each seed, or, unpaired, A's and B's
    repeats each within its seed; None when no stratum has two runs), ``n`` (pairs, or runs
    of A) and ``paired``."""
    sa, sb = _strata(a, "a"), _strata(b, "b")
    if paired and [x.size for x in sa] != [x.size for x in sb]:
        raise ValueError(f"a and b must pair up: {[x.size for x in sa]} runs against {[x.size for x in sb]}")
    if len(sa) != len(sb):
        raise ValueError(f"a and b must have the same training seeds: {len(sa)} against {len(sb)}")
    fa, fb = np.concatenate(sa), np.concatenate(sb)
    diff = float(iqm(fa) - iqm(fb))
    mean_diff = float(np.mean(fa - fb)) if paired else float(np.mean(fa) - np.mean(fb))
    ci = None
    k = len(sa)
    if paired and any(x.size >= 2 for x in sa):

        def stat(*idx, axis=-1):
            xa = np.concatenate([x[i] for x, i in zip(sa, idx)], axis=-1)
            xb = np.concatenate([x[i] for x, i in zip(sb, idx)], axis=-1)
            return iqm(xa, axis=-1) - iqm(xb, axis=-1)

        ci = list(_bootstrap_indices([x.size for x in sa], stat, n_resamples, seed))
    elif not paired and any(x.size >= 2 for x in (*sa, *sb)):

        def stat(*idx, axis=-1):
            xa = np.concatenate([x[i] for x, i in zip(sa, idx[:k])], axis=-1)
            xb = np.concatenate([x[i] for x, i in zip(sb, idx[k:])], axis=-1)
            return iqm(xa, axis=-1) - iqm(xb, axis=-1)

        ci = list(_bootstrap_indices([x.size for x in (*sa, *sb)], stat, n_resamples, seed))
    return {"diff": diff, "mean_diff": mean_diff, "ci": ci, "n": int(fa.size), "paired": bool(paired)}


def wilson_ci(goals: int, collisions: int) -> tuple[float, float]:
    """95 % Wilson score interval of goals / (goals + collisions); (0.0, 1.0) when both are 0
    (no attempt: nothing is known; :func:`success_rate`'s rule scores the run 0.0).

    Each goal attempt of a long greedy run ends in a goal or a collision (timeouts are not
    counted, as in the success rate): a binomial count. Wilson keeps its coverage near 0 and 1,
    where our success rates sit, unlike the normal approximation."""
    g, c = _counts(goals, collisions)
    if g + c == 0:
        return 0.0, 1.0
    from scipy.stats import binomtest

    ci = binomtest(g, g + c).proportion_ci(confidence_level=CONFIDENCE, method="wilson")
    return float(ci.low), float(ci.high)


# --------------------------------------------------------------------------- seed level


def _equal_sizes(strata: list[np.ndarray]) -> int | None:
    sizes = {a.size for a in strata}
    return sizes.pop() if len(sizes) == 1 else None


def _resample(strata: list[np.ndarray], picks: np.ndarray, reps: list[np.ndarray] | np.ndarray) -> list:
    """Resample b: the drawn seeds' repeats at the drawn indices, concatenated (one array per
    resample: the strata may have different sizes)."""
    return [np.concatenate([strata[k][i] for k, i in zip(p, r)]) for p, r in zip(picks, reps)]


def _two_stage(strata_sets: list[list[np.ndarray]], fn, n_resamples: int, seed: int, paired_repeats: bool):
    """Two-stage bootstrap draws of ``fn`` over each set of strata (one set per policy; several
    sets share the drawn seeds, and the drawn repeat indices when ``paired_repeats``):
    resample the k seeds with replacement, then each drawn seed's repeats with replacement.
    Returns one array of ``n_resamples`` statistics per set."""
    rng = np.random.default_rng(seed)
    k = len(strata_sets[0])
    picks = rng.integers(0, k, size=(n_resamples, k))
    n = _equal_sizes([a for s in strata_sets for a in s])
    out = []
    shared = None
    for strata in strata_sets:
        if n is not None:  # every stratum the same size: one vectorized draw
            if shared is None or not paired_repeats:
                idx = rng.integers(0, n, size=(n_resamples, k, n))
                shared = idx
            data = np.stack(strata)  # (k, n)
            x = data[picks[..., None], shared].reshape(n_resamples, k * n)
            out.append(np.asarray(fn(x, axis=-1), np.float64))
            continue
        if shared is None or not paired_repeats:
            shared = [[rng.integers(0, strata[j].size, size=strata[j].size) for j in p] for p in picks]
        out.append(np.array([fn(x) for x in _resample(strata, picks, shared)], np.float64))
    return out


def _t_interval(values: np.ndarray) -> tuple[list[float], float, float]:
    """The Student t interval of the mean of ``values`` (one per seed), its mean and standard
    error (0 when every value is the same)."""
    from scipy.stats import t

    k = values.size
    mean, se = float(values.mean()), float(values.std(ddof=1) / np.sqrt(k))
    half = float(t.ppf(1 - ALPHA / 2, k - 1)) * se
    return [mean - half, mean + half], mean, se


def _p_t(mean: float, se: float, k: int, null: float) -> float:
    """Two-sided p-value of the one-sample t test of ``mean`` against ``null``."""
    from scipy.stats import t

    if se == 0.0:
        return 1.0 if mean == null else 0.0
    return float(min(1.0, 2 * t.sf(abs(mean - null) / se, k - 1)))


def bootstrap_p(draws, null: float = 0.0) -> float:
    """Two-sided bootstrap p-value of ``null``: twice the smaller share of the resampled
    statistics on either side of it (each count + 1, over resamples + 1, so it is never 0),
    at most 1. An interval of level 1 - p from the same draws just reaches ``null``."""
    d = np.asarray(draws, np.float64)
    le, ge = int(np.sum(d <= null)), int(np.sum(d >= null))
    return float(min(1.0, 2 * (min(le, ge) + 1) / (d.size + 1)))


def _seed_level(estimate: float, draws: np.ndarray, per_seed: np.ndarray, null: float | None) -> dict:
    boot = [float(v) for v in np.percentile(draws, [100 * ALPHA / 2, 100 * (1 - ALPHA / 2)])]
    t_ci, mean, se = _t_interval(per_seed)
    wider_t = t_ci[1] - t_ci[0] > boot[1] - boot[0]
    out = {
        "estimate": float(estimate),
        "ci": t_ci if wider_t else boot,
        "method": "t" if wider_t else "bootstrap",
        "bootstrap": boot,
        "t": t_ci,
        "per_seed": [float(v) for v in per_seed],
        "seeds": int(per_seed.size),
    }
    if null is not None:
        pb, pt = bootstrap_p(draws, null), _p_t(mean, se, per_seed.size, null)
        out.update(null=float(null), p=max(pb, pt), p_bootstrap=pb, p_t=pt)
    return out


def seed_level_ci(
    runs: Sequence[Sequence[float]],
    statistic: str = "iqm",
    null: float | None = None,
    n_resamples: int = N_RESAMPLES,
    seed: int = BOOTSTRAP_SEED,
) -> dict | None:
    """The seed-level 95 % interval of ``statistic`` ("iqm" or "mean") over all runs
    (``runs[k]``: the repeats of training seed k): what another set of trainings would give.

    Returns ``estimate`` (the statistic of all runs), ``bootstrap`` (the two-stage percentile
    bootstrap: training seeds resampled with replacement, then each drawn seed's repeats),
    ``t`` (the Student t interval of the mean of the per-seed statistics, ``per_seed``), ``ci``
    (the wider of the two) and ``method`` (``"bootstrap"`` or ``"t"``: which one ``ci`` is),
    ``seeds``; with ``null``, also ``p_bootstrap`` (:func:`bootstrap_p`), ``p_t`` (the one-sample
    t test over the per-seed values) and ``p``, the larger. None with one seed."""
    strata = _strata(runs)
    fn = _statistic(statistic)
    if len(strata) < 2:
        return None
    (draws,) = _two_stage([strata], fn, n_resamples, seed, True)
    per_seed = np.array([float(fn(a)) for a in strata])
    return _seed_level(float(fn(np.concatenate(strata))), draws, per_seed, null)


def paired_seed_level(
    a: Sequence[Sequence[float]],
    b: Sequence[Sequence[float]],
    statistic: str = "iqm",
    paired_repeats: bool = True,
    n_resamples: int = N_RESAMPLES,
    seed: int = BOOTSTRAP_SEED,
) -> dict | None:
    """The seed-level 95 % interval of statistic(A) - statistic(B) over all runs, training
    seed k of A paired with training seed k of B (the same training seed: the same
    initialisation and training episodes): the resample draws the same seeds for both and,
    with ``paired_repeats`` (repeat r of each met the same goal sequence), the same repeat
    indices; without, each side's repeats are drawn on their own. The t interval is over the
    per-seed differences. The keys of :func:`seed_level_ci` (``estimate`` is the difference of
    all runs' statistics), with the p-values against 0. None with one seed."""
    sa, sb = _strata(a, "a"), _strata(b, "b")
    if len(sa) != len(sb):
        raise ValueError(f"a and b must have the same training seeds: {len(sa)} against {len(sb)}")
    if paired_repeats and [x.size for x in sa] != [x.size for x in sb]:
        raise ValueError(f"a and b must pair up: {[x.size for x in sa]} runs against {[x.size for x in sb]}")
    fn = _statistic(statistic)
    if len(sa) < 2:
        return None
    da, db = _two_stage([sa, sb], fn, n_resamples, seed, paired_repeats)
    per_seed = np.array([float(fn(x)) - float(fn(y)) for x, y in zip(sa, sb)])
    estimate = float(fn(np.concatenate(sa))) - float(fn(np.concatenate(sb)))
    return _seed_level(estimate, da - db, per_seed, 0.0)


def holm(pvalues: Sequence[float | None], alpha: float = ALPHA) -> dict:
    """Holm's step-down correction of a family of ``m`` p-values: sorted ascending, the i-th
    smallest (from 1) is rejected while it is at most alpha / (m - i + 1), and none after the
    first that is not. Returns ``adjusted`` (Holm's adjusted p-values, in the input order:
    ``max over j <= i of min(1, (m - j + 1) p_(j))``), ``reject`` (adjusted <= alpha, the same
    decisions), ``size`` (m) and ``alpha``. A member without a p-value (None: no interval)
    counts in the family as p = 1."""
    p = np.array([1.0 if v is None else float(v) for v in pvalues], np.float64)
    if np.any(~np.isfinite(p)) or np.any((p < 0) | (p > 1)):
        raise ValueError(f"pvalues must be in [0, 1] (or None), got {list(pvalues)}")
    if not 0 < alpha < 1:
        raise ValueError(f"alpha must be in (0, 1), got {alpha!r}")
    m = p.size
    order = np.argsort(p, kind="stable")
    adjusted = np.empty(m)
    running = 0.0
    for rank, i in enumerate(order):
        running = max(running, min(1.0, (m - rank) * p[i]))
        adjusted[i] = running
    return {
        "adjusted": [float(v) for v in adjusted],
        "reject": [bool(v <= alpha) for v in adjusted],
        "size": int(m),
        "alpha": float(alpha),
    }
