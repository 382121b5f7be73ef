"""hsr.stats against independent references: the IQM by sorting and averaging by hand, the
stratified bootstrap against a numpy resampler written here, the two-stage (seed-level)
bootstrap against an exhaustive enumeration and the t interval against its formula with
tabled quantiles (tests/references.py), Holm's correction against hand-worked examples, the
Wilson interval against its closed form, the rule for a run without attempts, and bad input
named."""

from __future__ import annotations

import os
import sys

import numpy as np
import pytest

pytest.importorskip("scipy")

from hsr import stats  # noqa: E402

sys.path.insert(0, os.path.dirname(__file__))
from references import (  # noqa: E402
    T975,
    exact_paired_two_stage_ci,
    exact_two_stage_ci,
    iqm_by_hand,
    t_interval,
    wilson,
)


def test_iqm_is_the_mean_of_the_middle_half():
    x = [0.1, 0.9, 0.5, 0.55, 0.6, 1.0, 0.0, 0.7]  # sorted: 0 .1 .5 .55 .6 .7 .9 1
    assert stats.iqm(x) == pytest.approx((0.5 + 0.55 + 0.6 + 0.7) / 4)
    rng = np.random.default_rng(3)
    for n in (4, 12, 40):
        y = rng.random(n)
        assert stats.iqm(y) == pytest.approx(iqm_by_hand(y))
    # Robust to one wild repeat, unlike the mean.
    z = [0.8] * 7 + [0.0]
    assert stats.iqm(z) == pytest.approx(0.8) and np.mean(z) < 0.71


def _numpy_stratified_ci(strata, fn, n=20_000, seed=123):
    """An independent stratified percentile bootstrap: resample within each stratum."""
    rng = np.random.default_rng(seed)
    draws = np.empty(n)
    for b in range(n):
        draws[b] = fn(np.concatenate([s[rng.integers(0, len(s), len(s))] for s in strata]))
    return np.percentile(draws, [2.5, 97.5])


def test_stratified_ci_matches_an_independent_resampler():
    rng = np.random.default_rng(7)
    strata = [np.round(rng.uniform(lo, lo + 0.3, 8), 3) for lo in (0.5, 0.6, 0.7)]
    ours = stats.stratified_ci(strata, "iqm")
    ref = _numpy_stratified_ci(strata, iqm_by_hand)
    # Two Monte-Carlo estimates of the same percentiles: within a point of each other.
    assert ours[0] == pytest.approx(ref[0], abs=0.01) and ours[1] == pytest.approx(ref[1], abs=0.01)
    allv = np.concatenate(strata)
    assert ours[0] < iqm_by_hand(allv) < ours[1]
    mean_ci = stats.stratified_ci(strata, "mean")
    ref = _numpy_stratified_ci(strata, np.mean)
    assert mean_ci == pytest.approx(tuple(ref), abs=0.01)


def test_stratification_keeps_each_seed_share():
    # Each seed constant over its repeats: a within-seed resample cannot change anything, so
    # the stratified CI is a point. An unstratified resample of the 12 values would not be.
    strata = [[0.6] * 4, [0.8] * 4, [1.0] * 4]
    lo, hi = stats.stratified_ci(strata, "mean")
    assert lo == pytest.approx(0.8) and hi == pytest.approx(0.8)
    pooled = _numpy_stratified_ci([np.concatenate([np.asarray(s) for s in strata])], np.mean, n=2_000)
    assert pooled[1] - pooled[0] > 0.1


def test_ci_is_deterministic_and_none_without_repeats():
    s = [[0.5, 0.7, 0.9], [0.6, 0.8]]
    assert stats.stratified_ci(s) == stats.stratified_ci(s)
    assert stats.stratified_ci([[0.5], [0.7]]) is None
    # The seed drives the resampler: the default is BOOTSTRAP_SEED, another seed gives other
    # bounds (continuous data, 24 runs: the Monte-Carlo percentiles of two generators cannot
    # coincide), and each is the same interval as the independent resampler's.
    rng = np.random.default_rng(21)
    strata = [rng.uniform(0.3, 1.0, 8) for _ in range(3)]
    ci0, ci1 = stats.stratified_ci(strata, seed=stats.BOOTSTRAP_SEED), stats.stratified_ci(strata, seed=1)
    assert stats.stratified_ci(strata) == ci0 == stats.stratified_ci(strata, seed=stats.BOOTSTRAP_SEED)
    assert ci0[0] != ci1[0] and ci0[1] != ci1[1]
    ref = _numpy_stratified_ci(strata, iqm_by_hand)
    assert ci0 == pytest.approx(tuple(ref), abs=0.01) and ci1 == pytest.approx(tuple(ref), abs=0.01)


def test_summary_keeps_the_paper_metric_per_seed():
    runs = [[0.5, 0.9, 0.7, 0.6, 0.8], [0.4, 0.4, 0.5, 1.0, 0.45], [0.9, 0.95, 1.0, 0.85, 0.9]]
    s = stats.summary(runs)
    assert s["per_seed"] == [0.7, 0.45, 0.9]
    assert s["median"] == 0.7
    flat = sorted(v for r in runs for v in r)  # 15 values: trim 3 (floor 3.75) at each end
    assert s["iqm"] == pytest.approx(np.mean(flat[3:12]))
    assert s["ci"][0] < s["iqm"] < s["ci"][1]


def test_paired_difference_cancels_the_shared_goal_sequences():
    rng = np.random.default_rng(11)
    # Repeats differ a lot (hard and easy goal sequences), B is A minus 0.05 on every one.
    a = [rng.uniform(0.4, 1.0, 8) for _ in range(3)]
    b = [x - 0.05 for x in a]
    d = stats.paired_difference(a, b)
    assert d["diff"] == pytest.approx(0.05) and d["mean_diff"] == pytest.approx(0.05)
    # Every resampled pair differs by exactly 0.05: the paired CI is a point, while the
    # unpaired intervals of A and B overlap widely.
    assert d["ci"] == pytest.approx([0.05, 0.05]) and d["n"] == 24
    ca, cb = stats.stratified_ci(a), stats.stratified_ci(b)
    assert ca[0] < cb[1]
    # A real paired difference, against the independent resampler on the pairs.
    b2 = [x - rng.uniform(-0.1, 0.2, x.size) for x in a]
    d2 = stats.paired_difference(a, b2)
    pairs = [np.stack([x, y], axis=1) for x, y in zip(a, b2)]
    rng2 = np.random.default_rng(5)
    draws = []
    for _ in range(20_000):
        res = np.concatenate([p[rng2.integers(0, len(p), len(p))] for p in pairs])
        draws.append(iqm_by_hand(res[:, 0]) - iqm_by_hand(res[:, 1]))
    ref = np.percentile(draws, [2.5, 97.5])
    assert d2["ci"] == pytest.approx(list(ref), abs=0.01)
    # diff is IQM(A) - IQM(B) over all 24 runs (by hand), not the mean of the paired
    # differences, which is mean_diff (numpy); on these runs the two are far apart.
    fa, fb = np.concatenate(a), np.concatenate(b2)
    assert d2["diff"] == pytest.approx(iqm_by_hand(fa) - iqm_by_hand(fb), abs=1e-12)
    assert d2["mean_diff"] == pytest.approx(np.mean(fa - fb), abs=1e-12)
    assert abs((iqm_by_hand(fa) - iqm_by_hand(fb)) - np.mean(fa - fb)) > 1e-3
    assert d2["n"] == 24
    with pytest.raises(ValueError, match="pair"):
        stats.paired_difference([[0.1, 0.2]], [[0.1]])
    # Unpaired (the two sides met other goal sequences): A's and B's repeats resampled each
    # within its seed, against the independent resampler on A and B apart; sizes may differ.
    b3 = [x[:6] - 0.05 for x in b2]
    d3 = stats.paired_difference(a, b3, paired=False)
    rng3 = np.random.default_rng(9)
    draws = []
    for _ in range(20_000):
        ra = np.concatenate([x[rng3.integers(0, x.size, x.size)] for x in a])
        rb = np.concatenate([x[rng3.integers(0, x.size, x.size)] for x in b3])
        draws.append(iqm_by_hand(ra) - iqm_by_hand(rb))
    assert d3["ci"] == pytest.approx(list(np.percentile(draws, [2.5, 97.5])), abs=0.01)
    assert d3["paired"] is False and d2["paired"] is True
    assert d3["mean_diff"] == pytest.approx(np.mean(fa) - np.mean(np.concatenate(b3)), abs=1e-12)


@pytest.mark.parametrize("goals,collisions", [(83, 11), (200, 0), (0, 5), (1, 1)])
def test_wilson_matches_the_closed_form(goals, collisions):
    lo, hi = stats.wilson_ci(goals, collisions)
    ref = wilson(goals, goals + collisions)
    assert lo == pytest.approx(max(0.0, ref[0]), abs=1e-9) and hi == pytest.approx(min(1.0, ref[1]), abs=1e-9)


def test_a_run_without_attempts_scores_zero_with_the_whole_interval():
    """One rule for a run with neither a goal nor a collision (every episode timed out): it
    reached no goal, so its success is 0.0, and it holds no attempt, so its Wilson interval is
    the whole [0, 1] (it contains the score; it used to be None while the score was 0.0)."""
    assert stats.success_rate(0, 0) == 0.0
    assert stats.wilson_ci(0, 0) == (0.0, 1.0)
    assert stats.success_rate(3, 1) == 0.75 and stats.success_rate(0, 4) == 0.0
    from hsr.rl import success_rate as rl_success_rate

    assert rl_success_rate is stats.success_rate  # one definition
    for g, c, match in ((-1, 0, "goals"), (1.5, 0, "goals"), (1, True, "collisions")):
        with pytest.raises(ValueError, match=match):
            stats.success_rate(g, c)


def test_bad_input_is_named():
    for bad, match in (([], "runs"), ([[0.5], []], r"runs\[1\]"), ([[0.5, float("nan")]], "finite"), ("abc", "runs")):
        with pytest.raises(ValueError, match=match):
            stats.summary(bad)
    with pytest.raises(ValueError, match="statistic"):
        stats.stratified_ci([[0.1, 0.2]], "mode")
    for g, c, match in ((-1, 0, "goals"), (1.5, 0, "goals"), (1, True, "collisions")):
        with pytest.raises(ValueError, match=match):
            stats.wilson_ci(g, c)


@pytest.mark.parametrize(
    "runs,statistic",
    [
        ([[0.25, 0.5], [0.75, 1.0]], "mean"),  # 2 seeds x 2 repeats: 64 resamples
        ([[0.25, 0.5], [0.5, 0.75], [0.75, 1.0]], "mean"),  # 3 x 2: 1,728
        ([[0.25, 1.0], [1.0, 0.25]], "iqm"),  # equal per-seed IQMs: the t interval is a point
        ([[0.5, 1.0], [1.0, 0.5], [0.75, 0.75]], "mean"),
    ],
)
def test_two_stage_bootstrap_against_enumeration(runs, statistic):
    """The seed-level interval's bootstrap is the two-stage one (seeds drawn with replacement,
    then each drawn seed's repeats), equal to the exhaustive enumeration of every resample; its
    t interval is the formula with the tabled quantile over the per-seed statistics; ``ci`` is
    the wider of the two and ``method`` names it."""
    fn = {"mean": np.mean, "iqm": iqm_by_hand}[statistic]
    sl = stats.seed_level_ci(runs, statistic)
    assert sl["bootstrap"] == pytest.approx(exact_two_stage_ci(runs, fn), abs=1e-9)
    per_seed = [fn(r) for r in runs]
    assert sl["per_seed"] == pytest.approx(per_seed) and sl["seeds"] == len(runs)
    assert sl["t"] == pytest.approx(t_interval(per_seed), abs=1e-9)
    assert sl["estimate"] == pytest.approx(fn(np.ravel(runs)))
    widths = {m: sl[m][1] - sl[m][0] for m in ("bootstrap", "t")}
    wider = "t" if widths["t"] > widths["bootstrap"] else "bootstrap"
    assert sl["method"] == wider and sl["ci"] == sl[wider]
    # A single-seed repeat-level interval would not see the spread between seeds: with two
    # seeds far apart the seed-level interval is far wider than the repeat-level one.
    if len(runs) == 2 and statistic == "mean" and runs[0][0] == 0.25 and runs[1][0] == 0.75:
        lo, hi = stats.stratified_ci(runs, "mean")
        assert sl["ci"][1] - sl["ci"][0] > 4 * (hi - lo)


def test_paired_two_stage_against_enumeration():
    """The paired seed-level interval draws the same seeds, and the same repeat indices, for A
    and B (the enumeration of tests/references.py); unpaired repeats widen it on these runs,
    where B is A shifted repeat by repeat; the t interval is over the per-seed differences."""
    a, b = [[0.25, 0.25], [0.5, 0.75]], [[0.25, 0.25], [0.5, 0.5]]
    sl = stats.paired_seed_level(a, b, "mean")
    assert sl["bootstrap"] == pytest.approx(exact_paired_two_stage_ci(a, b, np.mean), abs=1e-9)
    assert sl["t"] == pytest.approx(t_interval([0.0, 0.125]), abs=1e-9)
    assert sl["estimate"] == pytest.approx(0.0625) and sl["method"] == "t"
    rng = np.random.default_rng(4)
    a = [rng.uniform(0.3, 1.0, 5) for _ in range(5)]
    b = [x - 0.05 for x in a]
    paired = stats.paired_seed_level(a, b)
    assert paired["bootstrap"] == pytest.approx([0.05, 0.05]) and paired["t"] == pytest.approx([0.05, 0.05])
    unpaired = stats.paired_seed_level(a, b, paired_repeats=False)
    assert unpaired["bootstrap"][1] - unpaired["bootstrap"][0] > 0.05 and unpaired["method"] == "bootstrap"
    assert stats.paired_seed_level([[0.5, 0.6]], [[0.4, 0.5]]) is None  # one seed
    with pytest.raises(ValueError, match="pair"):
        stats.paired_seed_level([[0.1, 0.2], [0.3, 0.4]], [[0.1], [0.3]])
    with pytest.raises(ValueError, match="same training seeds"):
        stats.paired_seed_level([[0.1, 0.2], [0.3, 0.4]], [[0.1, 0.2]])


def test_seed_level_p_values():
    """The t test's p-value: per-seed values 0.5 -/+ 0.1 x (2, 1, 0) have standard error
    0.1 * sqrt(2.5 / 5); a null t(0.975, 4) standard errors below their mean is at p = 0.05
    exactly. The bootstrap p-value counts the resamples on each side (+1 over resamples + 1)."""
    values = [0.3, 0.4, 0.5, 0.6, 0.7]
    se = 0.1 * np.sqrt(2.5 / 5)
    sl = stats.seed_level_ci([[v] for v in values], "mean", null=0.5 - T975[4] * se)
    assert sl["p_t"] == pytest.approx(0.05, abs=1e-9)
    assert sl["t"][0] == pytest.approx(0.5 - T975[4] * se, abs=1e-12)  # the interval just reaches it
    assert sl["p"] == max(sl["p_t"], sl["p_bootstrap"])
    assert stats.bootstrap_p([-1.0, 0.0, 1.0, 2.0, 3.0], 0.0) == pytest.approx(1.0)  # 2 * (2 + 1) / 6
    assert stats.bootstrap_p([0.5] * 10, 0.0) == pytest.approx(2 / 11)
    assert stats.bootstrap_p([-1.0, 2.0, 3.0], 0.0) == pytest.approx(2 * 2 / 4)
    assert stats.seed_level_ci([[0.5, 0.6]]) is None  # one seed: no seed-level interval


def test_holm_against_hand_worked_examples():
    """Holm's step-down method worked by hand. p = (0.01, 0.04, 0.03, 0.005), m = 4: sorted
    0.005 x 4 = 0.02, 0.01 x 3 = 0.03, 0.03 x 2 = 0.06, 0.04 x 1 = 0.04 -> 0.06 (monotone):
    the first two are rejected at 0.05, then it stops. p = (0.02, 0.024, 0.03): 0.02 x 3 =
    0.06 > 0.05 stops at once, although 0.03 alone is below 0.05 (a Bonferroni-free claim
    would make three)."""
    h = stats.holm([0.01, 0.04, 0.03, 0.005])
    assert h["adjusted"] == pytest.approx([0.03, 0.06, 0.06, 0.02])
    assert h["reject"] == [True, False, False, True] and h["size"] == 4
    h = stats.holm([0.02, 0.024, 0.03])
    assert h["adjusted"] == pytest.approx([0.06, 0.06, 0.06]) and h["reject"] == [False, False, False]
    h = stats.holm([0.001, 0.02, 0.013])  # 0.003, 0.026, 0.026: all three
    assert h["adjusted"] == pytest.approx([0.003, 0.026, 0.026]) and all(h["reject"])
    h = stats.holm([0.4, None, 0.001])  # a member without a p-value counts as p = 1
    assert h["adjusted"] == pytest.approx([0.8, 1.0, 0.003]) and h["reject"] == [False, False, True]
    assert stats.holm([])["size"] == 0
    with pytest.raises(ValueError, match="pvalues"):
        stats.holm([0.5, 1.5])
    with pytest.raises(ValueError, match="alpha"):
        stats.holm([0.5], alpha=0.0)
