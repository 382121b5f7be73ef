"""Tests for hsr.sync.ApproximateTimeSync (ROS1 message_filters ApproximateTime policy).

References, never the library's own output:
- the timeline scenarios and expected sets of ROS1 message_filters
  test/test_approximate_time_policy.cpp, with its queue sizes, its rate bounds and the default
  age penalty 0.1;
- max_interval scenarios (absent from the ROS suite) traced by hand through approximate_time.h;
- `RosModel` below: approximate_time.h transcribed step by step in Python (same state, same
  order of operations), compared with the C++ core on random streams;
- the properties the ROS wiki states for the policy (messages used once, sets do not cross,
  output depends on the stamps only).
"""

from __future__ import annotations

import gc
import math
import random
import threading
import weakref
from collections import deque

import numpy as np
import pytest
from hsr.sync import ApproximateTimeSync
from hypothesis import given, settings, target
from hypothesis import strategies as st

INF = math.inf


def run(sync, timeline):
    """Push (stamp, source) events, payload = position; each set as (stamps, payloads)."""
    out = []
    for n, (stamp, source) in enumerate(timeline):
        for s in sync.push(source, stamp, n):
            out.append((tuple(t for t, _ in s), tuple(p for _, p in s)))
    return out


def stamps(sync, timeline):
    return [s for s, _ in run(sync, timeline)]


# --------------------------------------------------------------------------------------
# ROS test_approximate_time_policy.cpp, translated (queue sizes as there, age_penalty 0.1)
# --------------------------------------------------------------------------------------


def test_exact_match():
    # A: a..b..c   B: A..B..C
    tl = [(0, 0), (0, 1), (3, 0), (3, 1), (6, 0), (6, 1)]
    assert stamps(ApproximateTimeSync(2, 10), tl) == [(0, 0), (3, 3), (6, 6)]


def test_perfect_match():
    # A: a..b..c.   B: .A..B..C   -> (a,A) (b,B); (c,C) not yet provable
    tl = [(0, 0), (1, 1), (3, 0), (4, 1), (6, 0), (7, 1)]
    assert stamps(ApproximateTimeSync(2, 10), tl) == [(0, 1), (3, 4)]


def test_imperfect_match():
    # A: a.xb..c.   B: .A...B.C   -> (a,A) (c,B)
    tl = [(0, 0), (1, 1), (2, 0), (3, 0), (5, 1), (6, 0), (7, 1)]
    assert stamps(ApproximateTimeSync(2, 10), tl) == [(0, 1), (6, 5)]


def test_acceleration():
    # A: a...........b....c.   B: .......A.......B..C   -> (b,A) (c,C)
    tl = [(0, 0), (7, 1), (12, 0), (15, 1), (17, 0), (18, 1)]
    assert stamps(ApproximateTimeSync(2, 10), tl) == [(12, 7), (17, 18)]


DROPPED_TL = [(0, 0), (1, 1), (3, 1), (4, 0), (7, 1), (8, 0), (10, 0), (11, 1), (13, 0), (14, 1)]


def test_dropped_messages_queue_1():
    # A: a...b...c.d..e.   B: .A.B...C...D..E   queue 1 (too small) -> (b,B) (d,D)
    sync = ApproximateTimeSync(2, queue_size=1)
    assert stamps(sync, DROPPED_TL) == [(4, 3), (10, 11)]
    assert sum(sync.dropped) > 0


def test_dropped_messages_queue_2():
    # queue 2 (just enough) -> (a,A) (b,B) (c,C) (d,D)
    sync = ApproximateTimeSync(2, queue_size=2)
    assert stamps(sync, DROPPED_TL) == [(0, 1), (4, 3), (8, 7), (10, 11)]


def test_long_queue():
    # queue 5.  A: abcdefghiklmnp.   B: ...j......o....   -> (l,o)
    tl = [(t, 0) for t in range(9)] + [(3, 1)] + [(t, 0) for t in range(9, 13)] + [(10, 1), (13, 0)]
    assert stamps(ApproximateTimeSync(2, queue_size=5), tl) == [(10, 10)]


def test_double_publish():
    # A: a..b   B: .A.B   -> pushing b publishes (a,A) and then (b,B), in that order
    sync = ApproximateTimeSync(2, 10)
    assert sync.push(0, 0, "a") == []
    assert sync.push(1, 1, "A") == []
    assert sync.push(1, 3, "B") == []
    assert sync.push(0, 3, "b") == [((0.0, "a"), (1.0, "A")), ((3.0, "b"), (3.0, "B"))]
    assert sync.published == 2


def test_four_topics():
    # A: a....e..i.m..n.  B: .b....g..j....o  C: ..c...h...k....  D: ...d.f.....l...
    tl = [(0, 0), (1, 1), (2, 2), (3, 3), (5, 0), (5, 3), (6, 1), (6, 2),
          (8, 0), (9, 1), (10, 2), (11, 3), (10, 0), (13, 0), (14, 1)]  # fmt: skip
    assert stamps(ApproximateTimeSync(4, 10), tl) == [(0, 1, 2, 3), (5, 6, 6, 5), (10, 9, 10, 11)]


def test_early_publish():
    # A: a......e  B: .b  C: ..c  D: ...d   -> e alone proves (a,b,c,d) optimal
    sync = ApproximateTimeSync(4, 10)
    tl = [(0, 0), (1, 1), (2, 2), (3, 3)]
    assert run(sync, tl) == []
    assert sync.push(0, 7, "e") == [((0.0, 0), (1.0, 1), (2.0, 2), (3.0, 3))]


RATE_TL = [(0, 0), (1, 1), (3, 0), (4, 1), (6, 0), (7, 1)]


def test_rate_bound():
    # A: a..b..c.  B: .A..B..C.  Bound on A 1.5: as without; bound 2: (c,C) provable too.
    assert stamps(ApproximateTimeSync(2, 10, inter_message_lower_bound=[1.5, 0]), RATE_TL) == [
        (0, 1),
        (3, 4),
    ]
    assert stamps(ApproximateTimeSync(2, 10, inter_message_lower_bound=[2, 0]), RATE_TL) == [
        (0, 1),
        (3, 4),
        (6, 7),
    ]


def test_rate_bound_all():
    # ROS setInterMessageLowerBound(s*2) on every topic: one number here.
    assert stamps(ApproximateTimeSync(2, 10), RATE_TL) == [(0, 1), (3, 4)]
    sync = ApproximateTimeSync(2, 10, inter_message_lower_bound=2)
    assert sync.inter_message_lower_bound == (2.0, 2.0)
    assert stamps(sync, RATE_TL) == [(0, 1), (3, 4), (6, 7)]


# --------------------------------------------------------------------------------------
# max_interval (hand-traced through approximate_time.h; not in the ROS suite)
# --------------------------------------------------------------------------------------


def test_max_interval_rejects_wide_sets():
    # A: a(0) b(10)   B: A(5) B(15), arrival a A b B. Without a limit: (a,A).
    tl = [(0, 0), (5, 1), (10, 0), (15, 1)]
    assert stamps(ApproximateTimeSync(2, 10), tl) == [(0, 5)]
    # 4.9: every pair of fronts spans 5 > 4.9, so the oldest front is deleted each time.
    sync = ApproximateTimeSync(2, 10, max_interval=4.9)
    assert stamps(sync, tl) == []
    assert sync.dropped == (2, 1)
    assert sync.pending == (0, 1)
    # The test is span > max_interval: exactly 5 is allowed.
    assert stamps(ApproximateTimeSync(2, 10, max_interval=5.0), tl) == [(0, 5)]


def test_max_interval_keeps_matching():
    # max 1.  A: a(0) b(4) c(10) d(11)   B: A(3) B(5) C(10.5). a is too old for A; B too old for c.
    tl = [(0, 0), (3, 1), (4, 0), (5, 1), (10, 0), (10.5, 1), (11, 0)]
    sync = ApproximateTimeSync(2, 10, max_interval=1.0)
    assert run(sync, tl) == [((4, 3), (2, 1)), ((10, 10.5), (4, 5))]
    assert sync.dropped == (1, 1)
    assert sync.published == 2
    assert sync.pending == (1, 0)


def test_max_interval_zero_is_exact_matching():
    sync = ApproximateTimeSync(3, 10, max_interval=0.0)
    tl = [(0, 0), (0.5, 1), (1, 0), (1, 1), (1, 2), (2, 2), (2, 0), (2, 1), (2.5, 1)]
    for spans, _ in run(sync, tl):
        assert max(spans) == min(spans)
    assert stamps(ApproximateTimeSync(3, 10, max_interval=0.0), tl) == [(1, 1, 1), (2, 2, 2)]


# --------------------------------------------------------------------------------------
# payloads, counters, out of order, duplicates, reset
# --------------------------------------------------------------------------------------


def test_payloads_are_returned_as_given():
    sync = ApproximateTimeSync(2)
    a, b = object(), {"frame": [1, 2, 3]}
    assert sync.push(0, 1.0, a) == []
    (s,) = sync.push(1, 1.0, b)
    assert s[0][1] is a and s[1][1] is b
    assert isinstance(s[0][0], float)


def test_out_of_order_is_dropped_and_counted():
    sync = ApproximateTimeSync(2)
    sync.push(0, 5.0, "a5")
    assert sync.push(0, 4.0, "a4") == []  # older than 5 on source 0: dropped (ROS: warning)
    assert sync.dropped == (1, 0)
    assert sync.pending == (1, 0)
    assert sync.push(1, 5.0, "b5") == [((5.0, "a5"), (5.0, "b5"))]
    assert sync.push(0, 4.5, "late") == []  # still older than the last accepted stamp, 5
    assert sync.dropped == (2, 0)
    assert len(sync._payloads) == sum(sync.pending)


def test_duplicate_stamps_are_fine():
    sync = ApproximateTimeSync(2)
    out = []
    for n in range(4):
        for s in range(2):
            out += sync.push(s, 1.0, (s, n))
    # equal fronts: span 0 is provably optimal at once; each message used once, in order
    assert out == [((1.0, (0, n)), (1.0, (1, n))) for n in range(4)]
    assert sync.dropped == (0, 0)


def test_counters_types():
    sync = ApproximateTimeSync(3, 4)
    assert sync.dropped == (0, 0, 0) and isinstance(sync.dropped, tuple)
    assert sync.published == 0 and isinstance(sync.published, int)
    assert sync.pending == (0, 0, 0)
    assert (sync.n_sources, sync.queue_size) == (3, 4)
    assert (sync.max_interval, sync.age_penalty) == (INF, 0.1)
    assert "ApproximateTimeSync(n_sources=3" in repr(sync)


def test_reset_forgets_everything():
    sync = ApproximateTimeSync(2, 3)
    for n in range(20):
        sync.push(n % 2, n * 0.7 + (n % 2) * 0.3, n)
    assert sync.published > 0
    sync.reset()
    assert sync.published == 0 and sync.dropped == (0, 0) and sync.pending == (0, 0)
    assert len(sync._payloads) == 0
    # last stamps are forgotten: an early stamp is accepted again, and it behaves as new
    assert sync.push(0, 0.0, "a") == []
    assert sync.push(1, 0.0, "A") == [((0.0, "a"), (0.0, "A"))]


def test_numpy_scalars_accepted():
    sync = ApproximateTimeSync(np.int64(2), np.int32(5), np.float64(2.0), np.float32(0.5))
    assert (sync.queue_size, sync.max_interval, sync.age_penalty) == (5, 2.0, 0.5)
    assert sync.push(np.int64(0), np.float32(1.5), "a") == []
    assert sync.push(np.uint8(1), np.float64(1.5), "b") == [((1.5, "a"), (1.5, "b"))]
    assert sync.push(1, np.int64(3), "c") == []


class _Payload:
    pass


def test_payload_dict_stays_bounded_and_payloads_are_freed():
    """10,000 pushes with overflow and out-of-order drops: nothing accumulates."""
    rng = random.Random(1)
    k, q = 3, 4
    sync = ApproximateTimeSync(k, queue_size=q, max_interval=0.5)
    refs = []
    biggest = 0
    n_sets = 0
    for n in range(10_000):
        s = rng.randrange(k) if rng.random() < 0.7 else 0  # source 0 floods: overflow drops
        stamp = n * 0.02 + rng.uniform(0.0, 0.05)  # shared clock with jitter: some out of order
        if rng.random() < 0.05:
            stamp -= 1.0  # late arrivals: out of order
        p = _Payload()
        refs.append(weakref.ref(p))
        n_sets += len(sync.push(s, stamp, p))
        del p
        held = len(sync._payloads)
        assert held == sum(sync.pending)
        biggest = max(biggest, held)
    assert biggest <= k * q
    assert n_sets == sync.published > 0
    assert sum(sync.dropped) > 1000
    assert sync.published * k + sum(sync.dropped) + sum(sync.pending) == 10_000
    gc.collect()
    alive = sum(r() is not None for r in refs)
    assert alive == len(sync._payloads)  # only the held ones are still referenced
    sync.reset()
    gc.collect()
    assert all(r() is None for r in refs)


def test_concurrent_pushes_are_serialized():
    sync = ApproximateTimeSync(2, queue_size=100)
    out = []
    lock = threading.Lock()

    def feed(source):
        for n in range(2000):
            sets = sync.push(source, float(n), (source, n))
            with lock:
                out.extend(sets)

    threads = [threading.Thread(target=feed, args=(s,)) for s in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    used = [p for s in out for _, p in s]
    assert len(used) == len(set(used))
    assert sync.published * 2 + sum(sync.dropped) + sum(sync.pending) == 4000
    assert len(sync._payloads) == sum(sync.pending)


# --------------------------------------------------------------------------------------
# bad input
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "kwargs, error, name",
    [
        (dict(n_sources=1), ValueError, "n_sources"),
        (dict(n_sources=0), ValueError, "n_sources"),
        (dict(n_sources=2**40), ValueError, "n_sources"),
        (dict(n_sources=2.0), TypeError, "n_sources"),
        (dict(n_sources=True), TypeError, "n_sources"),
        (dict(queue_size=0), ValueError, "queue_size"),
        (dict(queue_size=-1), ValueError, "queue_size"),
        (dict(queue_size="10"), TypeError, "queue_size"),
        (dict(queue_size=2**40), ValueError, "queue_size"),
        (dict(max_interval=-1.0), ValueError, "max_interval"),
        (dict(max_interval=math.nan), ValueError, "max_interval"),
        (dict(max_interval="1"), TypeError, "max_interval"),
        (dict(age_penalty=-0.1), ValueError, "age_penalty"),
        (dict(age_penalty=math.inf), ValueError, "age_penalty"),
        (dict(age_penalty=None), TypeError, "age_penalty"),
        (dict(inter_message_lower_bound=[1.0]), ValueError, "inter_message_lower_bound"),
        (dict(inter_message_lower_bound=[1.0, 2.0, 3.0]), ValueError, "inter_message_lower_bound"),
        (dict(inter_message_lower_bound=[0, -1.0]), ValueError, r"inter_message_lower_bound\[1\]"),
        (dict(inter_message_lower_bound=-1.0), ValueError, "inter_message_lower_bound"),
        (dict(inter_message_lower_bound=math.inf), ValueError, "inter_message_lower_bound"),
        (dict(inter_message_lower_bound=[0.0, "a"]), TypeError, r"inter_message_lower_bound\[1\]"),
        (dict(inter_message_lower_bound="ab"), TypeError, "inter_message_lower_bound"),
        (dict(inter_message_lower_bound=object()), TypeError, "inter_message_lower_bound"),
    ],
)
def test_bad_construction(kwargs, error, name):
    with pytest.raises(error, match=name):
        ApproximateTimeSync(**kwargs)


@pytest.mark.parametrize(
    "source, stamp, error, name",
    [
        ("0", 1.0, TypeError, "source"),
        (0.0, 1.0, TypeError, "source"),
        (True, 1.0, TypeError, "source"),
        (None, 1.0, TypeError, "source"),
        (2, 1.0, ValueError, "source"),
        (-1, 1.0, ValueError, "source"),
        (2**70, 1.0, ValueError, "source"),
        (0, "1", TypeError, "stamp"),
        (0, None, TypeError, "stamp"),
        (0, 1j, TypeError, "stamp"),
        (0, False, TypeError, "stamp"),
        (0, math.nan, ValueError, "stamp"),
        (0, math.inf, ValueError, "stamp"),
        (0, -math.inf, ValueError, "stamp"),
    ],
)
def test_bad_push(source, stamp, error, name):
    sync = ApproximateTimeSync(2)
    sync.push(0, 0.5, "kept")
    with pytest.raises(error, match=name):
        sync.push(source, stamp, "x")
    assert sync.pending == (1, 0) and sync.dropped == (0, 0)
    assert list(sync._payloads.values()) == ["kept"]


# --------------------------------------------------------------------------------------
# reference model: ROS1 approximate_time.h, step by step
# --------------------------------------------------------------------------------------


class RosModel:
    """approximate_time.h's add/process/publishCandidate with the same state, in Python.

    Messages are (stamp, id). One addition, hsr's documented deviation: a stamp older than the
    last accepted one on its source is dropped before add() (ROS only warns).
    """

    def __init__(self, k, queue_size, max_interval=INF, age_penalty=0.1, bounds=None):
        self.k, self.queue_size = k, queue_size
        self.max_interval, self.age_penalty = max_interval, age_penalty
        self.bounds = list(bounds) if bounds is not None else [0.0] * k
        self.deques = [deque() for _ in range(k)]
        self.past = [[] for _ in range(k)]
        self.num_non_empty = 0
        self.candidate = None
        self.candidate_start = self.candidate_end = self.pivot_time = 0.0
        self.pivot = None
        self.has_dropped = [False] * k
        self.last = [None] * k
        self.dropped = [0] * k
        self.out = []

    def add(self, i, stamp, mid):
        if self.last[i] is not None and stamp < self.last[i]:
            self.dropped[i] += 1
            return
        self.last[i] = stamp
        d = self.deques[i]
        d.append((stamp, mid))
        if len(d) == 1:
            self.num_non_empty += 1
            if self.num_non_empty == self.k:
                self.process()
        if len(d) + len(self.past[i]) > self.queue_size:
            self.num_non_empty = 0
            for j in range(self.k):
                self.recover(j, len(self.past[j]))
            d.popleft()
            self.dropped[i] += 1
            self.has_dropped[i] = True
            if self.pivot is not None:
                self.candidate = None
                self.pivot = None
                self.process()

    def recover(self, j, n):
        for _ in range(n):
            self.deques[j].appendleft(self.past[j].pop())
        if self.deques[j]:
            self.num_non_empty += 1

    def delete_front(self, j):
        self.deques[j].popleft()
        self.dropped[j] += 1
        if not self.deques[j]:
            self.num_non_empty -= 1

    def move_front_to_past(self, j):
        self.past[j].append(self.deques[j].popleft())
        if not self.deques[j]:
            self.num_non_empty -= 1

    def make_candidate(self):
        self.candidate = [d[0] for d in self.deques]
        for j in range(self.k):
            self.dropped[j] += len(self.past[j])
            self.past[j].clear()

    def publish_candidate(self):
        self.out.append(tuple(self.candidate))
        self.candidate = None
        self.pivot = None
        self.num_non_empty = 0
        for j in range(self.k):
            while self.past[j]:
                self.deques[j].appendleft(self.past[j].pop())
            self.deques[j].popleft()
            if self.deques[j]:
                self.num_non_empty += 1

    @staticmethod
    def boundary(times, end):
        index, time = 0, times[0]
        for j, t in enumerate(times):
            if (t < time) ^ end:
                index, time = j, t
        return index, time

    def virtual_time(self, j):
        if self.deques[j]:
            return self.deques[j][0][0]
        return max(self.pivot_time, self.past[j][-1][0] + self.bounds[j])

    def process(self):
        scale = 1 + self.age_penalty
        while self.num_non_empty == self.k:
            fronts = [d[0][0] for d in self.deques]
            end_index, end_time = self.boundary(fronts, True)
            start_index, start_time = self.boundary(fronts, False)
            for j in range(self.k):
                if j != end_index:
                    self.has_dropped[j] = False
            if self.pivot is None:
                if end_time - start_time > self.max_interval:
                    self.delete_front(start_index)
                    continue
                if self.has_dropped[end_index]:
                    self.delete_front(start_index)
                    continue
                self.make_candidate()
                self.candidate_start, self.candidate_end = start_time, end_time
                self.pivot, self.pivot_time = end_index, end_time
                self.move_front_to_past(start_index)
            else:
                if (end_time - self.candidate_end) * scale >= start_time - self.candidate_start:
                    self.move_front_to_past(start_index)
                else:
                    self.make_candidate()
                    self.candidate_start, self.candidate_end = start_time, end_time
                    self.move_front_to_past(start_index)
            if start_index == self.pivot:
                self.publish_candidate()
            elif (end_time - self.candidate_end) * scale >= self.pivot_time - self.candidate_start:
                self.publish_candidate()
            elif self.num_non_empty < self.k:
                moves = [0] * self.k
                while True:
                    vt = [self.virtual_time(j) for j in range(self.k)]
                    _, v_end = self.boundary(vt, True)
                    v_start_index, v_start = self.boundary(vt, False)
                    v_growth = (v_end - self.candidate_end) * scale
                    if v_growth >= self.pivot_time - self.candidate_start:
                        self.publish_candidate()
                        break
                    if v_growth < v_start - self.candidate_start:
                        self.num_non_empty = 0
                        for j in range(self.k):
                            self.recover(j, moves[j])
                        break
                    self.move_front_to_past(v_start_index)
                    moves[v_start_index] += 1

    @property
    def pending(self):
        return tuple(len(d) + len(p) for d, p in zip(self.deques, self.past))


def test_model_reproduces_the_ros_scenarios():
    # The model itself passes the ROS suite (so it is a fair reference for the random tests).
    def model_stamps(k, q, tl, **kw):
        m = RosModel(k, q, **kw)
        for n, (t, s) in enumerate(tl):
            m.add(s, t, n)
        return [tuple(t for t, _ in c) for c in m.out]

    assert model_stamps(2, 1, DROPPED_TL) == [(4, 3), (10, 11)]
    assert model_stamps(2, 2, DROPPED_TL) == [(0, 1), (4, 3), (8, 7), (10, 11)]
    assert model_stamps(2, 10, RATE_TL, bounds=[2, 0]) == [(0, 1), (3, 4), (6, 7)]
    tl = [(0, 0), (1, 1), (2, 0), (3, 0), (5, 1), (6, 0), (7, 1)]
    assert model_stamps(2, 10, tl) == [(0, 1), (6, 5)]


# --------------------------------------------------------------------------------------
# hypothesis: random interleavings
# --------------------------------------------------------------------------------------

GAPS = [-1.0, -0.25, 0.0, 0.0, 0.1, 0.5, 1.0, 1.0, 2.0, 3.0, 7.5]


@st.composite
def streams(draw, respect_order=False):
    k = draw(st.sampled_from([2, 3, 4]))
    sources = draw(st.lists(st.integers(0, k - 1), min_size=0, max_size=120))
    gaps = [g for g in GAPS if g >= 0] if respect_order else GAPS
    clock = [draw(st.floats(-1e3, 1e3, allow_nan=False, allow_infinity=False)) for _ in range(k)]
    events = []
    for s in sources:
        clock[s] += draw(st.sampled_from(gaps))
        events.append((clock[s], s))
    return k, events


configs = st.fixed_dictionaries(
    {
        "queue_size": st.integers(1, 12),
        "max_interval": st.sampled_from([INF, 0.0, 0.5, 1.0, 2.5, 10.0]),
        "age_penalty": st.sampled_from([0.0, 0.1, 0.5, 2.0]),
    }
)


def check_sets(k, events, sets, max_interval):
    """Messages used once, sets do not cross (per source, later in arrival and stamp), span ok."""
    used = set()
    prev = None
    for s in sets:
        assert len(s) == k
        for i, (stamp, payload) in enumerate(s):
            assert events[payload][1] == i  # the message of source i
            assert events[payload][0] == stamp
            assert payload not in used
            used.add(payload)
        if prev is not None:
            for i in range(k):
                assert prev[i][1] < s[i][1]  # strictly later message of that source
                assert prev[i][0] <= s[i][0]
        span = max(t for t, _ in s) - min(t for t, _ in s)
        assert span <= max_interval
        prev = s


@settings(max_examples=300, deadline=None)
@given(streams(), configs, st.data())
def test_random_streams_never_fail_and_keep_the_invariants(stream, cfg, data):
    k, events = stream
    bounds = data.draw(st.lists(st.sampled_from([0.0, 0.1, 1.0]), min_size=k, max_size=k))
    sync = ApproximateTimeSync(k, inter_message_lower_bound=bounds, **cfg)
    sets = []
    for n, (t, s) in enumerate(events):
        sets += sync.push(s, t, n)
        assert len(sync._payloads) == sum(sync.pending)
        assert all(p <= cfg["queue_size"] for p in sync.pending)
    check_sets(k, events, sets, cfg["max_interval"])
    assert sync.published == len(sets)
    pushed = [sum(1 for _, s in events if s == i) for i in range(k)]
    for i in range(k):
        assert pushed[i] == sync.published + sync.dropped[i] + sync.pending[i]


@settings(max_examples=300, deadline=None)
@given(streams(), configs, st.data())
def test_random_streams_match_the_ros_model(stream, cfg, data):
    k, events = stream
    bounds = data.draw(st.lists(st.sampled_from([0.0, 0.1, 1.0]), min_size=k, max_size=k))
    sync = ApproximateTimeSync(k, inter_message_lower_bound=bounds, **cfg)
    model = RosModel(k, cfg["queue_size"], cfg["max_interval"], cfg["age_penalty"], bounds)
    for n, (t, s) in enumerate(events):
        got = sync.push(s, t, n)
        before = len(model.out)
        model.add(s, t, n)
        assert got == [tuple(c) for c in model.out[before:]]
        assert sync.dropped == tuple(model.dropped)
        assert sync.pending == model.pending


@settings(max_examples=200, deadline=None)
@given(
    streams(respect_order=True),
    st.sampled_from([0.0, 0.1, 0.5]),
    st.sampled_from([INF, 1.0, 3.0]),
    st.randoms(use_true_random=False),
)
def test_output_depends_on_stamps_not_on_arrival_order(stream, age_penalty, max_interval, rnd):
    """ROS wiki property: with queues large enough, any interleaving of the same per-source
    streams publishes the same sets. A flush, one message per source far beyond every stamp
    pushed after the streams (the same suffix for both orders), makes every set of the streams
    provable, so the two outputs must be equal, not merely agree on a common prefix."""
    k, events = stream
    per_source = [[t for t, s in events if s == i] for i in range(k)]
    flush = max((t for t, _ in events), default=0.0) + 1e6

    def publish(order):
        sync = ApproximateTimeSync(k, queue_size=len(events) + 2, max_interval=max_interval,
                                   age_penalty=age_penalty)  # fmt: skip
        pos = [0] * k
        out = []
        for s in order:
            out += [tuple(t for t, _ in x) for x in sync.push(s, per_source[s][pos[s]], None)]
            pos[s] += 1
        for s in range(k):
            out += [tuple(t for t, _ in x) for x in sync.push(s, flush, None)]
        return out

    order = [s for _, s in events]
    shuffled = order[:]
    rnd.shuffle(shuffled)
    a, b = publish(order), publish(shuffled)
    assert a == b
    # Not vacuous: the flush publishes itself, and with no span limit every stream's messages
    # form sets (the first message of each source at the least).
    assert a and a[-1] == (flush,) * k
    real = [x for x in a if flush not in x]
    if max_interval == INF and all(per_source):
        assert real
    target(float(len(real)), label="sets of the streams")


@settings(max_examples=100, deadline=None)
@given(
    st.lists(
        st.tuples(st.integers(0, 2), st.floats(allow_nan=False, allow_infinity=False)),
        max_size=60,
    )
)
def test_arbitrary_finite_stamps_never_fail(events):
    """Huge, tiny, negative, unsorted finite stamps: no exception, no reuse, all accounted for."""
    sync = ApproximateTimeSync(3, queue_size=3, inter_message_lower_bound=[0.0, 1.0, 1e300])
    used = set()
    for n, (s, t) in enumerate(events):
        for x in sync.push(s, t, n):
            for _, p in x:
                assert p not in used
                used.add(p)
    assert len(used) == 3 * sync.published
    assert len(sync._payloads) == sum(sync.pending)
