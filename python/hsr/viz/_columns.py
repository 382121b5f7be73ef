"""A batch of recorded environment steps as preallocated numpy columns, and the array helpers
the loggers share."""

from __future__ import annotations

import colorsys
from dataclasses import dataclass

import numpy as np

from hsr.trace import StepTrace
from hsr.viz._sink import Times

#: NavEnv ``info`` keys a recorded step keeps, as (column, info key); optional ones only when
#: the first row of a batch has them.
_INFO_COLUMNS = (
    ("pose", "pose"),
    ("goal", "goal"),
    ("laser", "laser_scan"),
    ("ranges", "ranges"),
    ("source", "source"),
)
_OPTIONAL_INFO_COLUMNS = (("exact", "laser_scan_exact"), ("laser360", "laser_scan_360"), ("synced", "synced"))


@dataclass
class Batch:
    """The rows a flush hands to every logger: ``columns`` of ``n`` rows, the step traces
    (None where the environment traced nothing), and the time columns."""

    n: int
    columns: dict
    traces: list
    times: Times
    steps: np.ndarray
    episodes: np.ndarray


class StepColumns:
    """One batch of recorded environment steps as preallocated numpy columns.

    A step writes one row (a few small array copies); a flush reads the filled slices. Each
    batch gets fresh arrays (the previous ones may still be referenced by the Rerun SDK, which
    converts without copying)."""

    def __init__(self, capacity: int) -> None:
        self.capacity = capacity
        self.n = 0
        self.arrays: dict[str, np.ndarray] = {}
        self.info_keys: tuple = ()
        self.traces: list[StepTrace | None] = []

    def _start(self, info: dict) -> None:
        cap = self.capacity
        a = {
            "step": np.empty(cap, np.int64),
            "episode": np.empty(cap, np.int64),
            "action": np.empty(cap, np.float64),
            "reward": np.empty(cap, np.float64),
        }
        keys = []
        if all(k in info for _, k in _INFO_COLUMNS):  # a NavEnv: the world, sensors, stages
            keys = list(_INFO_COLUMNS) + [c for c in _OPTIONAL_INFO_COLUMNS if c[1] in info]
            for name, k in keys:
                v = np.asarray(info[k])
                a[name] = np.empty((cap,) + v.shape, v.dtype)
            a["prev"] = np.empty_like(a["pose"])
        self.arrays, self.info_keys = a, tuple(keys)

    def append(self, step: int, episode: int, action, reward, info: dict, prev) -> None:
        if self.n == 0:
            self._start(info)
        i, a = self.n, self.arrays
        a["step"][i] = step
        a["episode"][i] = episode
        a["action"][i] = action
        a["reward"][i] = reward
        for name, k in self.info_keys:
            a[name][i] = info[k]
        if self.info_keys:
            a["prev"][i] = prev
        self.traces.append(info.get("trace"))
        self.n = i + 1

    def shift(self, d_step: int, d_episode: int) -> None:
        """Move the buffered rows on the timelines (a trainer's resumed counters)."""
        if self.n:
            self.arrays["step"][: self.n] += d_step
            self.arrays["episode"][: self.n] += d_episode

    def take(self, sink) -> Batch | None:
        """The filled rows as a :class:`Batch` (None when empty), and a fresh, empty batch."""
        if not self.n:
            return None
        n, a, traces = self.n, {k: v[: self.n] for k, v in self.arrays.items()}, self.traces
        self.n, self.arrays, self.info_keys, self.traces = 0, {}, (), []
        return Batch(n, a, traces, sink.times(a["step"], a["episode"]), a["step"], a["episode"])


def palette(n: int) -> np.ndarray:
    """Fig. 2: one colour per camera beam (by its index in X), RGBA uint8 (n, 4)."""
    out = np.empty((max(n, 1), 4), np.uint8)
    for i in range(max(n, 1)):
        r, g, b = colorsys.hsv_to_rgb(0.8 * i / max(n - 1, 1), 0.85, 0.95)
        out[i] = (int(255 * r), int(255 * g), int(255 * b), 255)
    return out[:n]


def top_down(r: np.ndarray, angles: np.ndarray) -> np.ndarray:
    """Robot-frame polar (range, angle) -> 2-D view coordinates, forward up, left to the left:
    (u, v) = (-y, -x). Shape (..., 2) float32."""
    out = np.empty(r.shape + (2,), np.float32)
    out[..., 0] = -r * np.sin(angles)
    out[..., 1] = -r * np.cos(angles)
    return out


def top_down_xy(xy: np.ndarray) -> np.ndarray:
    """Robot-frame points (..., 2) (x forward, y left) -> the same view coordinates as
    :func:`top_down`: (u, v) = (-y, -x). Shape (..., 2) float32."""
    xy = np.asarray(xy)
    return np.stack([-xy[..., 1], -xy[..., 0]], axis=-1).astype(np.float32)


def stack(arrays: list) -> np.ndarray:
    """``np.stack`` of same-shape arrays; for 1-D ones one concatenate (3x faster for many
    small arrays, the common case here)."""
    first = arrays[0]
    if getattr(first, "ndim", 0) == 1:
        return np.concatenate(arrays).reshape(len(arrays), -1)
    return np.stack(arrays)


def quat_z(yaw: np.ndarray) -> np.ndarray:
    q = np.zeros((len(yaw), 4), np.float32)
    q[:, 2] = np.sin(0.5 * yaw)
    q[:, 3] = np.cos(0.5 * yaw)
    return q
