"""``world/*``: the arena, the goals, the robot's pose, its goal and its trajectory."""

from __future__ import annotations

import numpy as np
import rerun as rr

from hsr.sim.world import Box, Cylinder
from hsr.viz._columns import Batch, quat_z
from hsr.viz._envview import EnvView
from hsr.viz._sink import Sink
from hsr.viz.blueprint import HEADING_COLOR, ROBOT_COLOR, TRAIL_COLOR

WALL_COLOR = (120, 120, 130)
OBSTACLE_COLOR = (160, 110, 70)
TRAIL_POINTS = 250  #: at most this many poses per trajectory row (about 3 kB)
TRAIL_Z = 0.02  #: m, just above the floor


class WorldLogger:
    pending = 0  #: rows buffered here (none: it sends from the recorder's batches)

    def __init__(self, sink: Sink) -> None:
        self.sink = sink
        # The current episode's poses (x, y) so far, across batches: each recorded step logs
        # them as one strip, so a new episode (a new run) starts a new trajectory.
        self.trail_episode, self.trail = None, np.zeros((0, 2))

    def attach(self, view: EnvView, seen: dict) -> None:
        log, w, robot = self.sink.log, view.env.world, view.env.robot
        log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        log("world/arena/walls", _boxes(w.walls, WALL_COLOR), static=True)
        log("world/arena/boxes", _boxes([o for o in w.obstacles if isinstance(o, Box)], OBSTACLE_COLOR), static=True)
        cyls = [o for o in w.obstacles if isinstance(o, Cylinder)]
        log(
            "world/arena/cylinders",
            rr.Cylinders3D(
                centers=[(c.x, c.y, c.height / 2) for c in cyls] or np.zeros((0, 3)),
                radii=[c.radius for c in cyls] or np.zeros(0),
                lengths=[c.height for c in cyls] or np.zeros(0),
                colors=OBSTACLE_COLOR,
                fill_mode="solid",
            ),
            static=True,
        )
        g = np.asarray(w.goals, np.float64)
        log(
            "world/goals",
            rr.Points3D(
                np.c_[g, np.full(len(g), 0.01)],
                radii=0.04,
                colors=(250, 200, 40, 110),
                labels=[f"g{i}" for i in range(len(g))],
                show_labels=False,
            ),
            static=True,
        )
        self.sink.later("world/goal", rr.Points3D.from_fields(radii=0.2, colors=(250, 200, 40, 160)))
        self.sink.later("world/trajectory", rr.LineStrips3D.from_fields(radii=0.025, colors=TRAIL_COLOR))
        r, h = robot.radius, robot.height
        log(
            "world/robot/body",
            rr.Cylinders3D(centers=[(0, 0, h / 2)], radii=r, lengths=h, colors=ROBOT_COLOR),
            static=True,
        )
        log(
            "world/robot/heading",
            rr.Arrows3D(origins=[(0, 0, h + 0.01)], vectors=[(r + 0.2, 0, 0)], colors=HEADING_COLOR, radii=0.05),
            static=True,
        )

    def flush(self, b: Batch, view: EnvView) -> None:
        c, n, send = b.columns, b.n, self.sink.send
        poses = c["pose"]
        send(
            "world/robot",
            b.times,
            rr.Transform3D.columns(
                translation=np.c_[poses[:, :2], np.zeros(n)].astype(np.float32), quaternion=quat_z(poses[:, 2])
            ),
        )
        send(
            "world/goal", b.times, rr.Points3D.columns(positions=np.c_[c["goal"], np.full(n, 0.01)].astype(np.float32))
        )
        send("world/trajectory", b.times, rr.LineStrips3D.columns(strips=self._strips(b)))

    def _strips(self, b: Batch) -> list:
        """Each row's strip: its episode's poses up to this step, the reset pose first
        (``prev`` of an episode's first recorded step), decimated to :data:`TRAIL_POINTS`."""
        poses, prev, strips = b.columns["pose"][:, :2], b.columns["prev"][:, :2], []
        starts = np.flatnonzero(np.r_[True, b.episodes[1:] != b.episodes[:-1]])
        for lo, hi in zip(starts, np.r_[starts[1:], b.n]):
            if b.episodes[lo] != self.trail_episode:  # a new episode: from its reset pose
                self.trail_episode, self.trail = b.episodes[lo], prev[lo : lo + 1]
            base = len(self.trail)
            self.trail = np.concatenate([self.trail, poses[lo:hi]])
            for m in range(base + 1, base + 1 + hi - lo):
                strips.append(_strip(self.trail, m))
        return strips


def _strip(points: np.ndarray, m: int) -> np.ndarray:
    """The first ``m`` of ``points`` (x, y) as a 3-D strip at :data:`TRAIL_Z`: every k-th
    one, the last always kept, at most :data:`TRAIL_POINTS`."""
    k = max(1, -(-(m - 1) // (TRAIL_POINTS - 1)))
    idx = np.r_[np.arange(0, m - 1, k), m - 1] if m > 1 else np.zeros(1, np.int64)
    out = np.full((len(idx), 3), TRAIL_Z, np.float32)
    out[:, :2] = points[idx]
    return out


def _boxes(boxes, color) -> rr.Boxes3D:
    return rr.Boxes3D(
        centers=[(b.x, b.y, b.height / 2) for b in boxes] or np.zeros((0, 3)),
        half_sizes=[(b.half_x, b.half_y, b.height / 2) for b in boxes] or np.zeros((0, 3)),
        rotation_axis_angles=[rr.RotationAxisAngle(axis=(0, 0, 1), radians=b.yaw) for b in boxes] or None,
        colors=color,
        fill_mode="solid",
    )
