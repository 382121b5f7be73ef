"""Fuzzing NavEnv: random sequences of reset (with hostile seeds and options), step (with
hostile actions) and close. Documented outcomes: a valid transition, TypeError/ValueError for
a bad argument, RuntimeError for a call out of order (step before reset, after the episode
ended, after close)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from _strategies import HOSTILE_FLOAT, NOT_A_NUMBER
from hsr.sim import NavEnv
from hypothesis import given, settings
from hypothesis import strategies as st

ACTION = st.one_of(st.integers(0, 4), st.integers(-3, 8), st.sampled_from([np.int64(2), 2.0, 1.5, "1", None, True]))
SEED = st.one_of(st.none(), st.integers(0, 2**31), st.integers(-5, -1), st.sampled_from([2**70, 1.5, "3"]))
POSE = st.tuples(st.floats(-2.4, 2.4), st.floats(-2.4, 2.4), st.floats(-7, 7))
OPTIONS = st.one_of(
    st.none(),
    st.fixed_dictionaries({"goal_index": st.one_of(st.integers(-2, 20), NOT_A_NUMBER)}),
    st.fixed_dictionaries(
        {"start_pose": st.one_of(POSE, st.tuples(HOSTILE_FLOAT, HOSTILE_FLOAT, HOSTILE_FLOAT), NOT_A_NUMBER)}
    ),
    st.sampled_from([{"bogus": 1}, [], "options"]),
)
CALL = st.one_of(
    st.tuples(st.just("step"), ACTION),
    st.tuples(st.just("step"), ACTION),
    st.tuples(st.just("reset"), SEED, OPTIONS),
    st.just(("close",)),
)


@pytest.fixture(scope="module")
def env():
    e = NavEnv(sensor="laser")
    yield e
    e.close()


@settings(max_examples=40)
@given(st.lists(CALL, max_size=25))
def test_navenv_random_sequences(calls):
    e = NavEnv(sensor="laser")
    closed = False
    try:
        for c in calls:
            try:
                if c[0] == "close":
                    e.close()
                    closed = True
                elif c[0] == "reset":
                    obs, info = e.reset(seed=c[1], options=c[2])
                    assert obs.shape == e.observation_space.shape and np.all(np.isfinite(obs))
                else:
                    obs, reward, term, trunc, info = e.step(c[1])
                    assert obs.shape == e.observation_space.shape and np.all(np.isfinite(obs))
                    assert math.isfinite(reward) and isinstance(term, bool) and isinstance(trunc, bool)
            except (TypeError, ValueError):
                pass
            except RuntimeError:
                pass  # documented: out of order (also every call after close)
    finally:
        if not closed:
            e.close()


def test_start_pose_outside_the_arena_is_refused(env):
    with pytest.raises(ValueError, match="start_pose"):
        env.reset(options={"start_pose": (1e9, 0.0, 0.0)})
