"""Fuzzing configs and files: DDQNConfig from any dict, policy files with flipped bytes.

A config that constructs holds only finite floats and true ints in range; a policy file with
any byte flipped either fails to load with a ValueError naming the file, or loads the very
same weights (a flip the format does not depend on), never different ones silently."""

from __future__ import annotations

import math
from dataclasses import fields

import pytest
import torch
from _strategies import HOSTILE_FLOAT, HOSTILE_INT, NOT_A_NUMBER
from hsr.rl import DDQNAgent, DDQNConfig
from hsr.rl.config import MAX_TORCH_THREADS
from hsr.rl.policy import load_policy, save_policy
from hypothesis import given
from hypothesis import strategies as st

NAMES = [f.name for f in fields(DDQNConfig)]
VALUE = st.one_of(
    HOSTILE_FLOAT,
    HOSTILE_INT,
    NOT_A_NUMBER,
    st.sampled_from(["hard", "polyak", "soft"]),
    st.lists(st.integers(-2, 600), max_size=3),
)


@given(st.dictionaries(st.sampled_from(NAMES + ["bogus"]), VALUE, max_size=4))
def test_ddqn_config_from_any_dict(overrides):
    try:
        c = DDQNConfig.from_dict({**DDQNConfig().to_dict(), **overrides})
    except (TypeError, ValueError):
        return
    for f in fields(c):
        v = getattr(c, f.name)
        if f.type in (float, "float"):
            assert type(v) is float and math.isfinite(v), f.name
        elif f.type in (int, "int"):
            assert type(v) is int, f.name
    assert 1 <= c.torch_threads <= MAX_TORCH_THREADS and c.seed >= 0 and c.lr > 0
    assert all(type(h) is int and h >= 1 for h in c.hidden)


@pytest.fixture(scope="module")
def policy(tmp_path_factory):
    agent = DDQNAgent(4, 3, DDQNConfig(hidden=(8,)))
    path = save_policy(tmp_path_factory.mktemp("p") / "p.pt", agent, "test-v1", {"sensor": "test"})
    return path, path.read_bytes(), {k: v.clone() for k, v in agent.online.state_dict().items()}


@given(st.lists(st.tuples(st.floats(0, 1, exclude_max=True), st.integers(1, 255)), min_size=1, max_size=8))
def test_flipped_policy_bytes_never_load_other_weights(policy, tmp_path_factory, flips):
    path, data, weights = policy
    bad = bytearray(data)
    for where, mask in flips:
        bad[int(where * len(bad))] ^= mask
    target = tmp_path_factory.mktemp("flip") / "p.pt"
    target.write_bytes(bytes(bad))
    try:
        agent, _ = load_policy(target, 4, 3, "test-v1")
    except ValueError as e:
        assert str(target) in str(e)
        return
    for k, v in agent.online.state_dict().items():
        assert torch.equal(v, weights[k]), k
