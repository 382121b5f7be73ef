"""Fuzzing configs and files: DDQNConfig from any dict, policy files with flipped bytes.

A config dict builds exactly when every value is of its field's type and in its documented
range (the field comments of hsr.rl.config.DDQNConfig, written out here as ``_valid``), and
then holds those very values; otherwise a TypeError/ValueError names a bad key. A policy file
with any byte flipped either fails to load with a ValueError naming the file (a flip inside
the checksummed payload: the checksum error), or loads the very same weights (a flip the
format does not depend on), never different ones silently."""

from __future__ import annotations

import math
import re
from dataclasses import fields
from numbers import Integral, Real

import numpy as np
import pytest
import torch
from _strategies import HOSTILE_FLOAT, HOSTILE_INT, NOT_A_NUMBER
from hsr.rl import DDQNAgent, DDQNConfig
from hsr.rl.config import MAX_HIDDEN, MAX_SEED, MAX_TORCH_THREADS
from hsr.rl.policy import load_policy, save_policy
from hypothesis import given
from hypothesis import strategies as st

NAMES = [f.name for f in fields(DDQNConfig)]
DEFAULTS = DDQNConfig().to_dict()
HOSTILE = st.one_of(
    HOSTILE_FLOAT,
    HOSTILE_INT,
    NOT_A_NUMBER,
    st.sampled_from(["hard", "polyak", "soft"]),
    st.lists(st.integers(-2, 600), max_size=3),
)

#: each field's documented range, as (kind, low, low inclusive, high, high inclusive)
RANGES = {
    "gamma": ("float", 0.0, True, 1.0, True),
    "n_step": ("int", 1, True, None, None),
    "lr": ("float", 0.0, False, None, None),
    "batch_size": ("int", 1, True, None, None),
    "buffer_size": ("int", 1, True, None, None),
    "learning_starts": ("int", 0, True, None, None),
    "replay_ratio": ("float", 0.0, False, 64.0, True),
    "target_every": ("int", 1, True, None, None),
    "tau": ("float", 0.0, False, 1.0, True),
    "eps_start": ("float", 0.0, True, 1.0, True),
    "eps_end": ("float", 0.0, True, 1.0, True),
    "eps_decay_steps": ("int", 0, True, None, None),
    "huber_delta": ("float", 0.0, False, None, None),
    "reward_scale": ("float", 0.0, False, None, None),
    "grad_clip": ("float", 0.0, False, None, None),
    "torch_threads": ("int", 1, True, MAX_TORCH_THREADS, True),
    "seed": ("int", 0, True, MAX_SEED, True),
    "n_envs": ("int", 1, True, 256, True),
}
assert set(RANGES) | {"hidden", "target_update"} == set(NAMES), "a DDQNConfig field without a range here"


def _is_int(v) -> bool:
    return not isinstance(v, (bool, np.bool_)) and isinstance(v, (Integral, np.integer))


def _in(v, low, low_in, high, high_in) -> bool:
    if low is not None and not (v >= low if low_in else v > low):
        return False
    return high is None or (v <= high if high_in else v < high)


def _valid(name: str, v) -> bool:
    """``v`` is a value DDQNConfig documents for field ``name``."""
    if name == "hidden":
        if isinstance(v, (str, bytes)) or not hasattr(v, "__iter__"):
            return False
        v = list(v)
        return bool(v) and all(_is_int(h) and 1 <= h <= MAX_HIDDEN for h in v)
    if name == "target_update":
        return isinstance(v, str) and v in ("hard", "polyak")
    if name not in RANGES:
        return False  # unknown key
    kind, *bounds = RANGES[name]
    if kind == "int":
        return _is_int(v) and _in(v, *bounds)
    if isinstance(v, (bool, np.bool_)) or not isinstance(v, Real) or not math.isfinite(float(v)):
        return False
    return _in(float(v), *bounds)


def _in_range_value(name: str):
    """Values of ``name`` inside its documented range, bounds included."""
    if name == "hidden":
        return st.lists(st.integers(1, 600), min_size=1, max_size=3)
    if name == "target_update":
        return st.sampled_from(["hard", "polyak"])
    kind, low, low_in, high, high_in = RANGES[name]
    if kind == "int":
        return st.integers(low, high if high is not None else 10**7)
    top = high if high is not None else 1e6
    inside = st.floats(low, top, exclude_min=not low_in, exclude_max=high is not None and not high_in)
    bounds = [v for v, included in ((low, low_in), (high, high_in)) if v is not None and included]
    return inside | st.sampled_from(bounds) if bounds else inside


@st.composite
def overrides(draw):
    keys = draw(st.lists(st.sampled_from(NAMES + ["bogus"]), max_size=4, unique=True))
    out = {}
    for k in keys:
        # mostly in range, so that most dicts build and their values are checked
        hostile = k == "bogus" or draw(st.integers(0, 2)) == 2
        out[k] = draw(HOSTILE if hostile else _in_range_value(k))
    return out


BUILT = {"configs": 0, "refused": 0, "examples": 0}


@given(overrides())
def _config_from_any_dict(over):
    BUILT["examples"] += 1
    bad = [k for k, v in over.items() if not _valid(k, v)]
    d = {**DEFAULTS, **over}
    if bad:
        with pytest.raises((TypeError, ValueError)) as info:
            DDQNConfig.from_dict(d)
        assert any(k in str(info.value) for k in bad), (bad, str(info.value))
        BUILT["refused"] += 1
        return
    c = DDQNConfig.from_dict(d)  # every value in its range: it must build
    BUILT["configs"] += 1
    for name in NAMES:
        v, want = getattr(c, name), d[name]
        if name == "hidden":
            assert type(v) is tuple and v == tuple(int(h) for h in want) and all(type(h) is int for h in v)
        elif name in RANGES and RANGES[name][0] == "float":
            assert type(v) is float and v == float(want) and math.isfinite(v), name
        elif name in RANGES:
            assert type(v) is int and v == want, name
        else:
            assert v == want, name
        assert _valid(name, v), (name, v)  # every documented range, defaults included


def test_ddqn_config_from_any_dict():
    BUILT.update(configs=0, refused=0, examples=0)
    _config_from_any_dict()
    # both branches are common: many examples build a config and check its values
    assert min(BUILT["configs"], BUILT["refused"]) >= BUILT["examples"] // 4, BUILT


@pytest.mark.parametrize(
    "name,value", [("gamma", 1.5), ("tau", 0.0), ("huber_delta", -1.0), ("grad_clip", 0.0), ("reward_scale", -2.0)]
)
def test_ddqn_config_range_refusal_names_the_field(name, value):
    assert not _valid(name, value)
    with pytest.raises(ValueError, match=name):
        DDQNConfig.from_dict({**DEFAULTS, name: value})


@pytest.fixture(scope="module")
def policy(tmp_path_factory):
    agent = DDQNAgent(4, 3, DDQNConfig(hidden=(8,)))
    path = save_policy(tmp_path_factory.mktemp("p") / "p.pt", agent, "test-v1", {"sensor": "test"})
    data = path.read_bytes()
    # the checksummed payload's bytes, read back with torch alone: stored raw in the file
    payload = torch.load(path, weights_only=True)["payload"].numpy().tobytes()
    assert data.count(payload) == 1
    where = (data.find(payload), data.find(payload) + len(payload))
    return path, data, {k: v.clone() for k, v in agent.online.state_dict().items()}, where


def _same(agent, weights) -> None:
    state = agent.online.state_dict()
    assert set(state) == set(weights)
    for k, v in state.items():
        assert torch.equal(v, weights[k]), k


def test_unflipped_policy_loads_the_saved_weights(policy, tmp_path):
    path, data, weights, _ = policy
    copy = tmp_path / "copy.pt"
    copy.write_bytes(data)
    agent, meta = load_policy(copy, 4, 3, "test-v1")
    _same(agent, weights)
    assert meta == {"sensor": "test"}


#: every error load_policy documents for a bad file (hsr.rl.policy)
DOCUMENTED = re.compile(
    r"not a readable hsr policy file|is not an hsr policy file|without its payload or checksum"
    r"|corrupt \(SHA-256 checksum mismatch\)|payload is not a dict|format version|policy file has no"
    r"|policy file's .* is not|non-finite values|config is invalid|do not fit the network|has shape"
    r"|expects observations|actions; the environment"
)
FLIPS = {"loaded": 0, "checksum": 0, "examples": 0}


@given(
    st.lists(st.tuples(st.floats(0, 1, exclude_max=True), st.integers(1, 255)), min_size=1, max_size=8),
    st.booleans(),
)
def _flipped_policy_bytes(policy, tmp_path_factory, flips, in_payload):
    """``in_payload``: every flip lands inside the checksummed payload (else anywhere); a
    changed payload, the rest of the file intact, is refused by its checksum."""
    path, data, weights, (lo, hi) = policy
    FLIPS["examples"] += 1
    bad = bytearray(data)
    start, size = (lo, hi - lo) if in_payload else (0, len(bad))
    for where, mask in flips:
        bad[start + int(where * size)] ^= mask
    target = tmp_path_factory.mktemp("flip") / "p.pt"
    target.write_bytes(bytes(bad))
    outside_same = bad[:lo] == data[:lo] and bad[hi:] == data[hi:]
    if outside_same and bad[lo:hi] != data[lo:hi]:  # (flips at one place may cancel out)
        with pytest.raises(ValueError) as info:
            load_policy(target, 4, 3, "test-v1")
        assert str(info.value) == f"{target}: policy file is corrupt (SHA-256 checksum mismatch)"
        FLIPS["checksum"] += 1
        return
    try:
        agent, meta = load_policy(target, 4, 3, "test-v1")
    except ValueError as e:
        assert str(target) in str(e) and DOCUMENTED.search(str(e)), str(e)
        return
    FLIPS["loaded"] += 1
    _same(agent, weights)
    assert meta == {"sensor": "test"}


def test_flipped_policy_bytes_never_load_other_weights(policy, tmp_path_factory):
    FLIPS.update(loaded=0, checksum=0, examples=0)
    _flipped_policy_bytes(policy, tmp_path_factory)
    assert FLIPS["checksum"] >= FLIPS["examples"] // 4, FLIPS  # the checksum is exercised
