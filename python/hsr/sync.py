"""Approximate time synchronization of several message streams (ROS message_filters).

:class:`ApproximateTimeSync` pairs messages of ``n_sources`` streams by their stamps with the
ApproximateTime policy of ROS1 ``message_filters``: every message is used in at most one set,
sets do not cross (per source, each set's message comes after the previous set's), and each set
has the smallest time span possible given the messages that arrived (up to ``age_penalty``).
The algorithm runs in the C++ core; this wrapper holds the payloads. See docs/sync.md.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Iterable
from numbers import Real
from typing import Any

import numpy as np

from hsr import _core
from hsr._checks import as_float as _as_float
from hsr._checks import as_int as _as_int

__all__ = ["ApproximateTimeSync"]

_INT_MAX = 2**31 - 1


class ApproximateTimeSync:
    """Synchronize ``n_sources`` streams by stamp (ROS ApproximateTime policy).

    Args:
        n_sources: number of streams, >= 2.
        queue_size: messages held per stream, >= 1. When a stream holds more, its oldest message
            is dropped (ROS: at least 2 recommended; size it to cover the largest lag between
            streams).
        max_interval: the widest span (latest minus earliest stamp, seconds) a set may have;
            ``inf`` = no limit.
        age_penalty: later sets are penalized by ``1 + age_penalty`` when compared (ROS1
            default 0.1); larger values publish sooner at some cost in quality.
        inter_message_lower_bound: the smallest gap between two stamps of a stream, seconds:
            ``None`` (0 for all), one number for all, or one per stream. It never changes which
            sets are formed, only lets them be published earlier (when the stream really
            respects it).

    ``push(source, stamp, payload)`` returns the sets this message completed, oldest first;
    each set is a tuple with one ``(stamp, payload)`` per source, in source order. Payloads are
    any Python objects; the synchronizer keeps a reference only while it may still use them.

    Thread-safe: concurrent ``push`` calls are serialized.
    """

    def __init__(
        self,
        n_sources: int = 2,
        queue_size: int = 10,
        max_interval: float = math.inf,
        age_penalty: float = 0.1,
        inter_message_lower_bound: float | Iterable[float] | None = None,
    ) -> None:
        n = _as_int(n_sources, "n_sources")
        q = _as_int(queue_size, "queue_size")
        if not 2 <= n <= _INT_MAX:
            raise ValueError(f"n_sources must be in [2, {_INT_MAX}], got {n}")
        if not 1 <= q <= _INT_MAX:
            raise ValueError(f"queue_size must be in [1, {_INT_MAX}], got {q}")
        mi = _as_float(max_interval, "max_interval")
        ap = _as_float(age_penalty, "age_penalty")
        bound = inter_message_lower_bound
        if bound is None:
            bounds = [0.0] * n
        elif isinstance(bound, (Real, np.floating, np.integer)) and not isinstance(bound, (bool, np.bool_)):
            bounds = [float(bound)] * n
        elif isinstance(bound, (str, bytes)) or not isinstance(bound, (Iterable, np.ndarray)):
            raise TypeError(
                f"inter_message_lower_bound must be None, a number or a sequence of numbers, got {type(bound).__name__}"
            )
        else:
            bounds = [_as_float(b, f"inter_message_lower_bound[{i}]") for i, b in enumerate(bound)]
        self._impl = _core.ApproximateTimeSync(n, q, mi, ap, bounds)
        self._payloads: dict[int, Any] = {}
        self._next_id = 0
        self._lock = threading.Lock()

    def push(self, source: int, stamp: float, payload: Any = None) -> list[tuple[tuple[float, Any], ...]]:
        """Add ``payload`` stamped ``stamp`` (seconds) on stream ``source``.

        Returns the sets completed by this message, oldest first (usually zero or one, possibly
        more). A stamp older than the last one accepted on the same source is dropped and
        counted in :attr:`dropped` (ROS warns and keeps it). Raises TypeError for a non-int
        source or a non-real stamp, ValueError for a source out of range or a non-finite stamp.
        """
        s = _as_int(source, "source")
        t = _as_float(stamp, "stamp")
        n = self._impl.n_sources
        if not 0 <= s < n:
            raise ValueError(f"source must be in [0, {n}), got {s}")
        if not math.isfinite(t):
            raise ValueError(f"stamp must be finite, got {t}")
        with self._lock:
            pid = self._next_id
            self._next_id += 1
            payloads = self._payloads
            payloads[pid] = payload
            try:
                sets, dropped = self._impl.push(s, t, pid)
            except BaseException:
                payloads.pop(pid, None)
                raise
            for d in dropped:
                del payloads[d]
            return [tuple((st, payloads.pop(i)) for st, i in ids) for ids in sets]

    def reset(self) -> None:
        """Forget every held message and zero the counters."""
        with self._lock:
            self._impl.reset()
            self._payloads.clear()

    @property
    def n_sources(self) -> int:
        return self._impl.n_sources

    @property
    def queue_size(self) -> int:
        return self._impl.queue_size

    @property
    def max_interval(self) -> float:
        return self._impl.max_interval

    @property
    def age_penalty(self) -> float:
        return self._impl.age_penalty

    @property
    def inter_message_lower_bound(self) -> tuple[float, ...]:
        return self._impl.inter_message_lower_bound

    @property
    def dropped(self) -> tuple[int, ...]:
        """Per source: messages discarded without being published (queue overflow, superseded
        by a better candidate, too old for any set, out of order)."""
        return self._impl.dropped

    @property
    def published(self) -> int:
        """Sets published since construction or :meth:`reset`."""
        return self._impl.published

    @property
    def pending(self) -> tuple[int, ...]:
        """Per source: messages held now (neither published nor dropped yet)."""
        return self._impl.pending

    def __repr__(self) -> str:
        return (
            f"ApproximateTimeSync(n_sources={self.n_sources}, queue_size={self.queue_size}, "
            f"max_interval={self.max_interval}, age_penalty={self.age_penalty}, "
            f"inter_message_lower_bound={self.inter_message_lower_bound})"
        )
