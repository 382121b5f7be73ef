"""Seed streams: the one place where every environment seed and random generator of training,
evaluation, fine-tuning, precision runs, checkpoint selection and world generation is derived.

Each use of randomness has a named *purpose* (:data:`PURPOSES`). Training keeps the formula it
has always had, so every training run and its cache key are unchanged:

- ``train``: episode ``e`` of the run seeded ``seed`` is reset with
  ``(seed * 1_000_003 + e) % 2**31`` (:func:`train_episode_seed`), and the run's exploration
  and replay draw from ``numpy.random.default_rng(seed)``. Every training episode seed is
  below :data:`TRAIN_SEED_BOUND` (2**31).

Every other purpose is *domain-separated* from training and from each other (stream version 2,
:data:`STREAMS`): a value is ``numpy.random.SeedSequence(entropy=seed, spawn_key=(code,
kind, *keys))``, the purpose's code (:data:`PURPOSE_CODES`) first, then ``0`` for an episode
seed (keys: repeat, episode) or ``1`` for a random generator (keys: repeat). An episode seed is
the sequence's first 64-bit word mapped into ``[2**31, 2**63)``, so no evaluation, fine-tuning,
precision or selection episode can ever be reset with a training episode's seed; the purposes
are apart from each other by the hash (a 64-bit collision over a study's ~10^5 seeds has a
probability near 10^-9, and the study's ranges are checked in tests/test_rl_seeds.py).

Stream version 1 is the derivation every evaluation used before version 2, kept so that the
results computed with it can still be read, paired and re-rendered from the cache (their job
keys hold no ``streams`` field): repeat ``r`` of evaluation seed ``s`` reset episode ``e`` with
``train_episode_seed(s * 7919 + r, e)`` for every purpose, and a fine-tuning repeat drew from
``default_rng([s, r])``. That replays training: evaluation seed 0's repeat ``k`` meets training
seed ``k``'s episodes, and ``default_rng([0, 0])`` is ``default_rng(0)`` (numpy's SeedSequence
ignores trailing zero words). docs/reproduce.md, "Seeds".
"""

from __future__ import annotations

import numpy as np

from hsr._checks import as_int

#: Every purpose a seed is derived for. ``world`` is reserved for generated worlds.
PURPOSES = ("train", "eval", "finetune", "precision", "select", "world")
#: The spawn-key code of each domain-separated purpose (training has the formula of its own).
PURPOSE_CODES = {"eval": 1, "finetune": 2, "precision": 3, "select": 4, "world": 5}
#: The stream versions: 1 = the legacy derivation (evaluation replays training), 2 = separated.
STREAM_VERSIONS = (1, 2)
#: The stream version new evaluations use.
STREAMS = 2
#: Every training episode seed is below this; every version-2 seed is at or above it.
TRAIN_SEED_BOUND = 2**31
#: Version-2 seeds lie in [TRAIN_SEED_BOUND, SEED_END) (any non-negative int seeds a NavEnv).
SEED_END = 2**63
_EPISODE, _GENERATOR = 0, 1  # the second spawn-key word: what the value seeds


def check_streams(streams: object, name: str = "streams") -> int:
    """``streams`` as a known stream version (ValueError naming ``name`` otherwise)."""
    v = as_int(streams, name)
    if v not in STREAM_VERSIONS:
        raise ValueError(f"{name} must be one of {STREAM_VERSIONS}, got {v}")
    return v


def _check_purpose(purpose: str) -> None:
    if purpose not in PURPOSES:
        raise ValueError(f"purpose must be one of {PURPOSES}, got {purpose!r}")


def train_episode_seed(seed: int, episode: int) -> int:
    """The environment seed of training episode ``episode`` of the run seeded ``seed``."""
    return (int(seed) * 1_000_003 + int(episode)) % TRAIN_SEED_BOUND


def _sequence(purpose: str, seed: int, kind: int, keys: tuple[int, ...]) -> np.random.SeedSequence:
    keys = tuple(as_int(k, "key", minimum=0) for k in keys)
    return np.random.SeedSequence(as_int(seed, "seed", minimum=0), spawn_key=(PURPOSE_CODES[purpose], kind, *keys))


def stream_seed(purpose: str, seed: int, *keys: int) -> int:
    """A version-2 environment seed of ``purpose`` (not ``train``), in [2**31, 2**63): fixed by
    ``seed`` and the non-negative ``keys`` (an evaluation's: repeat, episode; a world's: index)."""
    _check_purpose(purpose)
    if purpose == "train":
        raise ValueError("training seeds are train_episode_seed(seed, episode), not a stream")
    word = int(_sequence(purpose, seed, _EPISODE, keys).generate_state(1, np.uint64)[0])
    return TRAIN_SEED_BOUND + word % (SEED_END - TRAIN_SEED_BOUND)


def episode_seed(purpose: str, seed: int, repeat: int, episode: int, streams: int = STREAMS) -> int:
    """The reset seed of episode ``episode`` of repeat ``repeat`` of an evaluation-like run of
    ``purpose`` (``eval``, ``finetune``, ``precision``, ``select``) seeded ``seed``."""
    _check_purpose(purpose)
    if purpose in ("train", "world"):
        raise ValueError(f"episode_seed is for evaluation-like runs, not {purpose!r}")
    if check_streams(streams) == 1:
        return train_episode_seed(int(seed) * 7919 + int(repeat), episode)
    return stream_seed(purpose, seed, repeat, episode)


def generator(purpose: str, seed: int, repeat: int, streams: int = STREAMS) -> np.random.Generator:
    """The random generator (exploration, replay sampling) of repeat ``repeat`` of a learning
    run of ``purpose`` (``finetune``) seeded ``seed``."""
    _check_purpose(purpose)
    if purpose == "train":
        raise ValueError("a training run's generator is numpy.random.default_rng(config.seed)")
    if check_streams(streams) == 1:
        return np.random.default_rng([int(seed), int(repeat)])
    return np.random.default_rng(_sequence(purpose, seed, _GENERATOR, (repeat,)))
