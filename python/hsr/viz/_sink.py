"""Where every logger's rows go: one ``rerun.RecordingStream``, the three timelines, the
per-entity row counts, and the static properties sent with an entity's first rows."""

from __future__ import annotations

import contextlib
from collections.abc import Sequence

import numpy as np
import rerun as rr

#: Timeline name -> Rerun time type.
TIMELINES = {"step": "sequence", "sim_time": "duration", "episode": "sequence"}


class Times(list):
    """The three time columns of a batch of rows, and its row count."""

    def __init__(self, n: int, columns: list) -> None:
        super().__init__(columns)
        self.n = n


class Sink:
    """A recording stream seen through hsr's timelines (``step``, ``sim_time`` = step * dt,
    ``episode``). ``counts`` holds the rows sent per entity path (summaries and tests)."""

    def __init__(self, stream: rr.RecordingStream) -> None:
        self.stream = stream
        self.dt = 0.2  # replaced by each attached environment's control period
        self.counts: dict[str, int] = {}
        self._deferred: dict[str, list] = {}

    def times(self, steps: Sequence[int] | np.ndarray, episodes: Sequence[int] | np.ndarray) -> Times:
        s = np.asarray(steps, np.int64)
        return Times(
            len(s),
            [
                rr.TimeColumn("step", sequence=s),
                rr.TimeColumn("sim_time", duration=s * self.dt),
                rr.TimeColumn("episode", sequence=np.asarray(episodes, np.int64)),
            ],
        )

    def send(self, path: str, times: Times, columns) -> None:
        """Columns of ``times.n`` rows at ``path`` (its deferred static properties first)."""
        for a in self._deferred.pop(path, ()):
            self.stream.log(path, a, static=True)
        self.stream.send_columns(path, indexes=times, columns=columns, strict=True)
        self.counts[path] = self.counts.get(path, 0) + times.n

    def later(self, path: str, archetype) -> None:
        """Static properties (names, colours, radii) of a per-step entity, logged with its
        first rows: an entity that never gets data stays out of the tree."""
        self._deferred.setdefault(path, []).append(archetype)

    def log(self, path: str, archetype, static: bool = False) -> None:
        self.stream.log(path, archetype, static=static)

    @contextlib.contextmanager
    def at_step(self, step: int, episode: int):
        """Row-oriented logs at one time (the first step of a newly attached environment)."""
        st = self.stream
        st.set_time("step", sequence=step)
        st.set_time("sim_time", duration=step * self.dt)
        st.set_time("episode", sequence=episode)
        try:
            yield
        finally:
            st.reset_time()
