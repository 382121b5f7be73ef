"""Fuzzing NavEnv: random sequences of reset (with hostile seeds and options), step (with
hostile actions) and close, against a model of the env's state written out here (closed, reset
yet, episode ended, steps taken). Documented outcomes: a valid transition, TypeError/ValueError
naming a bad argument, RuntimeError for a call out of order (step before reset, after the
episode ended, any call after close), each exactly when the model says so."""

from __future__ import annotations

import math
from numbers import Integral

import numpy as np
import pytest
from _strategies import HOSTILE_FLOAT, NOT_A_NUMBER
from hsr.sim import NavEnv
from hypothesis import given, settings
from hypothesis import strategies as st

MAX_STEPS = 5  # short episodes: truncation, and steps after it, happen within a sequence
N_ACTIONS, N_GOALS = 5, 16  # the robot's five angular velocities; World.stage()'s goals

VALID_ACTION = st.one_of(st.integers(0, 4), st.just(np.int64(2)))
ACTION = st.one_of(st.integers(-3, 8), st.sampled_from([np.int64(2), 2.0, 1.5, "1", None, True]))
VALID_SEED = st.one_of(st.none(), st.integers(0, 2**31))
SEED = st.one_of(VALID_SEED, st.integers(-5, -1), st.sampled_from([2**70, 1.5, "3", True]))
POSE = st.tuples(st.floats(-2.4, 2.4), st.floats(-2.4, 2.4), st.floats(-7, 7))
OPTIONS = st.one_of(
    st.none(),
    st.fixed_dictionaries({"goal_index": st.one_of(st.integers(-2, 20), NOT_A_NUMBER)}),
    st.fixed_dictionaries(
        {"start_pose": st.one_of(POSE, st.tuples(HOSTILE_FLOAT, HOSTILE_FLOAT, HOSTILE_FLOAT), NOT_A_NUMBER)}
    ),
    st.sampled_from([{"bogus": 1}, [], "options"]),
)


#: mostly valid steps; close rarely (sampled_from: integers would favour their bounds)
KINDS = st.sampled_from(["step"] * 14 + ["any step"] * 3 + ["reset"] * 4 + ["any reset"] * 3 + ["close"])


@st.composite
def call(draw):
    kind = draw(KINDS)
    if kind == "step":
        return ("step", draw(VALID_ACTION))
    if kind == "any step":
        return ("step", draw(ACTION))
    if kind == "reset":
        return ("reset", draw(VALID_SEED), None)
    if kind == "any reset":
        return ("reset", draw(SEED), draw(OPTIONS))
    return ("close",)


@st.composite
def sequences(draw):
    rest = draw(st.lists(call(), min_size=10, max_size=30))
    if not draw(st.sampled_from([True] * 4 + [False])):  # now and then no reset first
        return rest
    return [("reset", draw(VALID_SEED), None), *rest]


def _is_int(v) -> bool:
    return not isinstance(v, (bool, np.bool_)) and isinstance(v, (Integral, np.integer))


def _action_errors(a) -> list:
    if not _is_int(a):
        return [(TypeError, "action")]
    return [] if 0 <= a < N_ACTIONS else [(ValueError, "action")]


def _reset_errors(env, seed, options) -> list:
    """The (error class, argument named) that reset(seed, options) documents, [] if valid."""
    bad = []
    if seed is not None and not _is_int(seed):
        bad.append((TypeError, "seed"))
    elif seed is not None and seed < 0:
        bad.append((ValueError, "seed"))
    if options is None:
        return bad
    if not isinstance(options, dict):
        return [*bad, (TypeError, "options")]
    if set(options) - {"goal_index", "start_pose"}:
        return [*bad, (ValueError, "options")]
    if "goal_index" in options:
        g = options["goal_index"]
        if not _is_int(g):
            bad.append((TypeError, "goal_index"))
        elif not 0 <= g < N_GOALS:
            bad.append((ValueError, "goal_index"))
    if "start_pose" in options:
        pose = options["start_pose"]
        ok = isinstance(pose, tuple) and len(pose) == 3 and all(isinstance(v, float) for v in pose)
        h = env.world.half_size
        ok = ok and all(math.isfinite(v) for v in pose) and abs(pose[0]) < h and abs(pose[1]) < h
        # in the arena: refused only where the world's clearance is below collision_distance
        ok = ok and env.world.clearance_at(pose[0], pose[1]) >= env.collision_distance
        if not ok:
            bad.append(((TypeError, ValueError), "start_pose"))
    return bad


def _check_obs(env, obs) -> None:
    assert obs.shape == env.observation_space.shape and obs.dtype == np.float32
    assert np.all(np.isfinite(obs)) and env.observation_space.contains(obs)


COUNTS = {"examples": 0, "steps": 0, "truncated": 0, "resets": 0, "refused": 0, "out_of_order": 0, "after_end": 0}


@settings(max_examples=40)
@given(sequences())
def _random_sequences(calls):
    COUNTS["examples"] += 1
    e = NavEnv(sensor="laser", max_steps=MAX_STEPS)
    closed, started, done, steps, goals, start_distance = False, False, False, 0, 0, 1.0
    try:
        for c in calls:
            if c[0] == "close":
                e.close()
                e.close()  # idempotent
                closed = True
            elif c[0] == "reset":
                _, seed, options = c
                if closed:
                    with pytest.raises(RuntimeError, match="closed"):
                        e.reset(seed=seed, options=options)
                    COUNTS["out_of_order"] += 1
                    continue
                bad = _reset_errors(e, seed, options)
                if bad:
                    kinds = tuple(k for kind, _ in bad for k in (kind if isinstance(kind, tuple) else (kind,)))
                    with pytest.raises(kinds) as info:
                        e.reset(seed=seed, options=options)
                    assert any(isinstance(info.value, kind) and n in str(info.value) for kind, n in bad), (
                        bad,
                        repr(info.value),
                    )
                    COUNTS["refused"] += 1
                    continue  # a refused reset leaves the episode as it was
                obs, info = e.reset(seed=seed, options=options)
                _check_obs(e, obs)
                assert info["steps"] == 0 and info["goals_reached"] == 0 and not info["collision"]
                options = options or {}
                if "goal_index" in options:
                    assert info["goal_index"] == options["goal_index"]
                x, y, yaw = options.get("start_pose", e.world.start)
                assert np.allclose(info["pose"][:2], (x, y), rtol=0, atol=1e-12)
                if abs(yaw) < 100:  # (a huge yaw wraps modulo float(2 pi), not 2 pi)
                    assert math.isclose(math.cos(info["pose"][2]), math.cos(yaw), abs_tol=1e-9)
                    assert math.isclose(math.sin(info["pose"][2]), math.sin(yaw), abs_tol=1e-9)
                assert -math.pi <= info["pose"][2] <= math.pi
                started, done, steps, goals = True, False, 0, 0
                start_distance = math.dist(info["goal"], info["pose"][:2])
                COUNTS["resets"] += 1
            else:
                action = c[1]
                if closed or not started or done:
                    word = "closed" if closed else ("reset\\(\\) before step" if not started else "episode has ended")
                    with pytest.raises(RuntimeError, match=word):
                        e.step(action)
                    COUNTS["out_of_order"] += 1
                    COUNTS["after_end"] += not closed and started
                    continue
                bad = _action_errors(action)
                if bad:
                    ((kind, name),) = bad
                    with pytest.raises(kind, match=name):
                        e.step(action)
                    COUNTS["refused"] += 1
                    continue
                obs, reward, term, trunc, info = e.step(action)
                steps += 1
                _check_obs(e, obs)
                assert type(reward) is float and math.isfinite(reward)
                assert type(term) is bool and type(trunc) is bool
                assert info["steps"] == steps
                assert term == info["collision"] and term == (info["clearance"] < e.collision_distance)
                assert trunc == (not term and steps >= MAX_STEPS)
                if term:
                    assert reward == -200.0 and not info["goal_reached"]
                elif info["goal_reached"]:
                    assert reward == 200.0 and info["goals_reached"] == goals + 1
                    goals, start_distance = goals + 1, info["goal_distance"]  # the next goal's
                else:
                    # ROBOTIS's reward (docs/sim.md): 5 * yaw_reward * 2 ** (distance / start)
                    w = e.robot.angular_velocities[int(action)]
                    yaw = 1.0 - 2.0 * abs(math.remainder(info["heading"] - w * math.pi / 6, 2 * math.pi)) / math.pi
                    want = 5.0 * yaw * 2.0 ** (info["goal_distance"] / max(start_distance, 1e-6))
                    assert math.isclose(reward, want, rel_tol=1e-9, abs_tol=1e-9), (reward, want)
                done = term or trunc
                COUNTS["steps"] += 1
                COUNTS["truncated"] += trunc
    finally:
        if not closed:
            e.close()


def test_navenv_random_sequences():
    for k in COUNTS:
        COUNTS[k] = 0
    _random_sequences()
    # every branch is exercised, valid transitions most of all (bounds well below what
    # HSR_FUZZ_RANDOM=1 runs give)
    n = COUNTS["examples"]
    assert COUNTS["steps"] >= 3 * n and COUNTS["resets"] >= n // 2, COUNTS
    assert COUNTS["refused"] >= n // 2 and COUNTS["out_of_order"] >= n // 4, COUNTS
    assert COUNTS["truncated"] >= n // 4 and COUNTS["after_end"] >= n // 4, COUNTS


@pytest.fixture(scope="module")
def env():
    e = NavEnv(sensor="laser")
    yield e
    e.close()


def test_start_pose_outside_the_arena_is_refused(env):
    with pytest.raises(ValueError, match="start_pose"):
        env.reset(options={"start_pose": (1e9, 0.0, 0.0)})
