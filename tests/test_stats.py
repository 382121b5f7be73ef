"""hsr.stats against independent references: the IQM by sorting and averaging by hand, the
stratified bootstrap against a numpy resampler written here, the Wilson interval against its
closed form, and bad input named."""

from __future__ import annotations

import os
import sys

import numpy as np
import pytest

pytest.importorskip("scipy")

from hsr import stats  # noqa: E402

sys.path.insert(0, os.path.dirname(__file__))
from references import iqm_by_hand, wilson  # noqa: E402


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


@pytest.mark.parametrize("goals,collisions", [(83, 11), (200, 0), (0, 5), (1, 1)])
def test_wilson_matches_the_closed_form(goals, collisions):
    lo, hi = stats.wilson_ci(goals, collisions)
    ref = wilson(goals, goals + collisions)
    assert lo == pytest.approx(max(0.0, ref[0]), abs=1e-9) and hi == pytest.approx(min(1.0, ref[1]), abs=1e-9)
    assert stats.wilson_ci(0, 0) is None


def test_bad_input_is_named():
    for bad, match in (([], "runs"), ([[0.5], []], r"runs\[1\]"), ([[0.5, float("nan")]], "finite"), ("abc", "runs")):
        with pytest.raises(ValueError, match=match):
            stats.summary(bad)
    with pytest.raises(ValueError, match="statistic"):
        stats.stratified_ci([[0.1, 0.2]], "mode")
    for g, c, match in ((-1, 0, "goals"), (1.5, 0, "goals"), (1, True, "collisions")):
        with pytest.raises(ValueError, match=match):
            stats.wilson_ci(g, c)
