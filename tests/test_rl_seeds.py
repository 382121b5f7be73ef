"""The seed streams (hsr.seeds): training's unchanged (the cached trainings keep their keys and
their episodes), every other purpose apart from it and from each other over the ranges the
study uses, each run reset with the seeds of its purpose, and the legacy stream kept (and shown
to replay training) for the results made with it."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest
from hsr import seeds
from hsr.rl import DDQNConfig, SelectConfig, evaluate, train
from hsr.rl.rollout import Rollout

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))
from references import legacy_eval_seed, stream_eval_seed, training_seed  # noqa: E402
from test_rl import SMALL, Corridor  # noqa: E402

CACHE = ROOT / "docs" / "results" / "cache"


@pytest.fixture
def resets(monkeypatch) -> list[int]:
    """Every seed a Rollout resets an environment with, in order."""
    got: list[int] = []
    original = Rollout.reset

    def spy(self, lane, seed):
        got.append(int(seed))
        return original(self, lane, seed)

    monkeypatch.setattr(Rollout, "reset", spy)
    return got


@pytest.fixture(scope="module")
def corridor_policy(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("policy")
    train(Corridor, 300, out, SMALL, progress=False)
    return out / "policy.pt"


def test_no_evaluation_selection_or_finetuning_seed_equals_a_training_seed():
    """Over the study's ranges (hsr reproduce's protocol: training seeds 0-4, 100,000 steps, so
    at most 100,008 episodes each with up to 8 lanes; evaluation seeds 0, 1 and 2 (reported,
    validation) for the 5 repeats of 5 minutes and the 60-minute precision run, seed 0 (the
    only one any study fine-tunes on) for the 5 60-minute fine-tunings, every episode at least
    one step long; the selection's 4 repeats of 5 minutes on seed 1000), no episode of an
    evaluation, fine-tuning, precision run or selection is reset with a training episode's
    seed, and no two purposes share a seed."""
    train_seeds = {training_seed(k, e) for k in range(5) for e in range(100_009)}
    assert len(train_seeds) == 5 * 100_009
    ranges = {
        "eval": [(s, r, e) for s in (0, 1, 2) for r in range(5) for e in range(1_501)],
        "precision": [(s, 0, e) for s in (0, 1, 2) for e in range(18_001)],
        "finetune": [(0, r, e) for r in range(5) for e in range(18_001)],
        "select": [(1_000, r, e) for r in range(4) for e in range(1_501)],
    }
    by_purpose = {p: {seeds.episode_seed(p, *key) for key in keys} for p, keys in ranges.items()}
    for purpose, got in by_purpose.items():
        assert len(got) == len(ranges[purpose]), purpose  # no two episodes of a purpose share a seed
        assert not got & train_seeds, purpose
        assert min(got) >= seeds.TRAIN_SEED_BOUND > max(train_seeds)
    names = list(by_purpose)
    for i, a in enumerate(names):
        for b in names[i + 1 :]:
            assert not by_purpose[a] & by_purpose[b], (a, b)
    # the same ranges on the legacy stream: evaluation seed 0's repeat k is training seed k
    legacy = {seeds.episode_seed("eval", *key, streams=1) for key in ranges["eval"]}
    assert legacy & train_seeds


def test_the_legacy_stream_replays_training():
    """What stream version 2 fixes, on stream 1: evaluation seed 0's repeat k resets episode e
    with training seed k's episode e, the precision run (repeat 0) with training seed 0's, and
    a fine-tuning's repeat 0 draws from training seed 0's generator (numpy's SeedSequence
    ignores trailing zero words: [0, 0] is 0)."""
    for k in range(5):
        for e in (0, 1, 77):
            assert seeds.episode_seed("eval", 0, k, e, streams=1) == training_seed(k, e) == legacy_eval_seed(0, k, e)
            assert seeds.episode_seed("precision", 0, 0, e, streams=1) == training_seed(0, e)
    legacy = seeds.generator("finetune", 0, 0, streams=1).random(4)
    assert np.array_equal(legacy, np.random.default_rng(0).random(4))
    separated = seeds.generator("finetune", 0, 0).random(4)
    assert not np.array_equal(separated, np.random.default_rng(0).random(4))
    for k in range(5):  # no training seed's generator either
        assert not np.array_equal(seeds.generator("finetune", 0, k).random(4), np.random.default_rng(k).random(4))


def test_stream_seeds_follow_the_documented_derivation():
    """Version 2 is docs/reproduce.md's SeedSequence(seed, spawn_key=(code, 0, repeat,
    episode)) mapped into [2**31, 2**63) (tests/references.py writes it out); the generator of
    a fine-tuning repeat is SeedSequence(seed, spawn_key=(code, 1, repeat))'s."""
    for purpose in ("eval", "finetune", "precision", "select"):
        for key in ((0, 0, 0), (2, 4, 1499), (1_000, 3, 7)):
            assert seeds.episode_seed(purpose, *key) == stream_eval_seed(purpose, *key)
    want = np.random.default_rng(np.random.SeedSequence(3, spawn_key=(2, 1, 4))).random(3)
    assert np.array_equal(seeds.generator("finetune", 3, 4).random(3), want)
    assert seeds.stream_seed("world", 7, 0) != seeds.stream_seed("world", 7, 1)  # reserved purpose
    assert seeds.stream_seed("world", 7, 0) >= seeds.TRAIN_SEED_BOUND
    for bad, match in (
        (lambda: seeds.episode_seed("train", 0, 0, 0), "evaluation-like"),
        (lambda: seeds.episode_seed("bogus", 0, 0, 0), "purpose"),
        (lambda: seeds.episode_seed("eval", 0, 0, 0, streams=3), "streams"),
        (lambda: seeds.stream_seed("train", 0, 0), "train_episode_seed"),
        (lambda: seeds.episode_seed("eval", -1, 0, 0), "seed"),
    ):
        with pytest.raises(ValueError, match=match):
            bad()


def test_cached_trainings_keep_their_keys_and_evaluations_change_theirs():
    """The protocol's training jobs have the keys of the trainings in docs/results/cache (the
    laser's seed 3 written out), so no training reruns; on the legacy stream its evaluation
    jobs are the cached ones too (their results re-render), while the default stream's are
    new jobs that name their stream and purpose."""
    from hsr.reproduce.study import Protocol, plan

    new, legacy = plan(Protocol()), plan(Protocol(streams=1))
    job = new.train["laser", 3]
    assert job.key == "train-78a8aacbd6e208c0" == legacy.train["laser", 3].key
    stored = json.loads((CACHE / f"{job.key}.json").read_text())
    assert stored["key"] == job.key and stored["params"] == job.params
    for key, train_job in new.train.items():
        assert (CACHE / f"{train_job.key}.json").exists(), key
    for role in ("transfer", "finetune", "precision"):
        for key, old in getattr(legacy, role).items():
            assert (CACHE / f"{old.key}.json").exists(), (role, key)
            fresh = getattr(new, role)[key]
            assert fresh.key != old.key and fresh.params["streams"] == 2
            assert "streams" not in old.params and {**old.params, **fresh.params} == fresh.params
    assert {j.params["purpose"] for j in new.transfer.values()} == {"eval"}
    assert {j.params["purpose"] for j in new.finetune.values()} == {"finetune"}
    assert {j.params["purpose"] for j in new.precision.values()} == {"precision"}
    # a selecting training is new on the separated stream (its selection changed), not on 1
    sel, sel1 = plan(Protocol(select_every=10_000)), plan(Protocol(select_every=10_000, streams=1))
    assert sel1.train["laser", 0].params["select"] == {"every": 10_000, "repeats": 4, "minutes": 5.0, "seed": 1_000}
    assert (CACHE / f"{sel1.train['laser', 0].key}.json").exists()
    assert sel.train["laser", 0].params["select"]["streams"] == 2


def test_training_resets_its_first_episodes_with_the_formula_it_always_had(resets):
    """A training with the config of a cached one (the laser's seed 3: its seed, its single
    lane) resets its episodes with (seed * 1,000,003 + episode) mod 2**31; with 3 lanes the
    episodes are numbered in the order they start."""
    from hsr.reproduce.study import Protocol, plan

    cfg = DDQNConfig.from_dict(plan(Protocol()).train["laser", 3].params["config"])
    assert cfg.seed == 3 and cfg.n_envs == 1
    train(Corridor, 200, Path(pytest.importorskip("tempfile").mkdtemp()), cfg, progress=False)
    assert len(resets) >= 5
    assert resets == [(3 * 1_000_003 + e) % 2**31 for e in range(len(resets))]
    resets.clear()
    vec = DDQNConfig.from_dict({**SMALL.to_dict(), "n_envs": 3, "seed": 5})
    train(Corridor, 200, Path(pytest.importorskip("tempfile").mkdtemp()), vec, progress=False)
    assert resets == [(5 * 1_000_003 + e) % 2**31 for e in range(len(resets))] and len(resets) >= 6


@pytest.mark.parametrize(
    "purpose,finetune,streams",
    [("eval", False, 2), ("precision", False, 2), ("finetune", True, 2), ("eval", False, 1), ("finetune", True, 1)],
)
def test_evaluate_resets_on_its_purpose_stream(resets, corridor_policy, purpose, finetune, streams):
    """Every reset of an evaluation is its purpose's seed of (seed, repeat, episode), the
    reference written out; the legacy stream the formula it had; a repeat gives the same result
    whatever the repeats beside it, and another purpose other goal sequences."""
    rep = evaluate(
        corridor_policy, Corridor, minutes=0.5, repeats=3, finetune=finetune, seed=2, purpose=purpose, streams=streams
    )
    assert rep["purpose"] == purpose and rep["streams"] == streams
    ref = (
        (lambda r, e: stream_eval_seed(purpose, 2, r, e)) if streams == 2 else (lambda r, e: legacy_eval_seed(2, r, e))
    )
    firsts = {ref(r, 0) for r in range(3)}
    assert firsts <= set(resets)
    for r in range(3):
        mine = [s for s in resets if any(s == ref(r, e) for e in range(151))]
        assert mine == [ref(r, e) for e in range(len(mine))] and len(mine) >= 4  # 150 steps, 40-step episodes
    assert set(resets) == {ref(r, e) for r in range(3) for e in range(151)} & set(resets)


def test_purposes_are_checked():
    with pytest.raises(ValueError, match="purpose"):
        evaluate("laser", Corridor, purpose="finetune")
    with pytest.raises(ValueError, match="purpose"):
        evaluate("laser", Corridor, finetune=True, purpose="eval")
    with pytest.raises(ValueError, match="streams"):
        evaluate("laser", Corridor, streams=0)


def test_selection_evaluates_on_its_own_stream(resets, tmp_path):
    """A selecting training's evaluations reset with the ``select`` stream's seeds of its seed
    (1000) on stream 2, and with evaluation seed 1000's on the legacy stream; the training's
    own episodes are the formula's either way."""
    for streams, ref in ((2, lambda r, e: stream_eval_seed("select", 1_000, r, e)), (1, None)):
        resets.clear()
        select = SelectConfig(every=100, repeats=2, minutes=0.2, streams=streams)
        train(Corridor, 200, tmp_path / str(streams), SMALL, progress=False, select=select)
        ref = ref or (lambda r, e: legacy_eval_seed(1_000, r, e))
        sel = {ref(r, e) for r in range(2) for e in range(61)}
        trained = {training_seed(SMALL.seed, e) for e in range(201)}
        assert set(resets) <= sel | trained and set(resets) & sel and set(resets) & trained
        assert {ref(0, 0), ref(1, 0)} <= set(resets)


def test_select_config_keeps_the_legacy_description():
    """A SelectConfig's dict (a selecting training's key and run description) names its stream
    only when it is not the legacy one, and a dict without it reads as the legacy one."""
    assert SelectConfig(every=10).to_dict() == {"every": 10, "repeats": 4, "minutes": 5.0, "seed": 1_000, "streams": 2}
    legacy = {"every": 10, "repeats": 4, "minutes": 5.0, "seed": 1_000}
    assert SelectConfig(every=10, streams=1).to_dict() == legacy
    assert SelectConfig.from_dict(legacy).streams == 1
    assert SelectConfig.from_dict(SelectConfig(every=10).to_dict()) == SelectConfig(every=10)
    with pytest.raises(ValueError, match="select_streams"):
        SelectConfig(every=10, streams=5)
