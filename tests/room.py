"""A tiny 2-D world for the estimation tests and benchmark (plain numpy, no hsr).

- :class:`Room`: static walls as line segments (closed polygons: the outer boundary and any
  obstacles), exact ray casting ``ranges(pose, angles)`` -> nearest intersection distance
  (+inf where a ray hits nothing), and ``clearance(x, y)``: the distance to the nearest wall.
- Unicycle kinematics in closed form: :func:`integrate` moves a world pose (x, y, theta) by
  (v, w) held for dt along the exact arc; :func:`relative_motion` gives the motion between two
  world poses in the first pose's frame, (dx, dy, dtheta) -- what odometry reports and what
  ``Estimator.step`` takes.
- :func:`to_robot` / :func:`to_world`: points between the world and a robot pose's frame.

Frames: world x, y; a robot pose's frame has x forward (along theta), y left; angles in
radians, counter-clockwise.
"""

from __future__ import annotations

import math

import numpy as np

TWO_PI = 2.0 * math.pi

# The planner's five actions: v = 0.15 m/s, w in {-1.5, -0.75, 0, 0.75, 1.5} rad/s, dt = 0.2 s.
V = 0.15
OMEGAS = (-1.5, -0.75, 0.0, 0.75, 1.5)
DT = 0.2


def wrap(a):
    """Wrap angles to (-pi, pi]."""
    a = np.asarray(a, dtype=np.float64)
    w = np.remainder(a + math.pi, TWO_PI) - math.pi  # [-pi, pi)
    return np.where(w <= -math.pi, w + TWO_PI, w)


def ccw(a_from, a_to):
    """Counter-clockwise angular distance from a_from to a_to, in [0, 2*pi)."""
    d = np.remainder(np.asarray(a_to, dtype=np.float64) - a_from, TWO_PI)
    return np.where(d >= TWO_PI, d - TWO_PI, d)


def polygon(vertices) -> np.ndarray:
    """(V, 2) vertices of a closed polygon -> (V, 2, 2) wall segments."""
    v = np.asarray(vertices, dtype=np.float64)
    return np.stack([v, np.roll(v, -1, axis=0)], axis=1)


def box(x0, y0, x1, y1) -> np.ndarray:
    return polygon([(x0, y0), (x1, y0), (x1, y1), (x0, y1)])


class Room:
    """Static walls (S, 2, 2): segment s from walls[s, 0] to walls[s, 1]."""

    def __init__(self, *segment_sets) -> None:
        self.walls = np.concatenate([np.asarray(s, dtype=np.float64).reshape(-1, 2, 2) for s in segment_sets])

    @classmethod
    def default(cls) -> Room:
        """A 3.2 m x 2.6 m room, an L-shaped notch in one corner and two box obstacles.

        Small enough that most ranges are under the laser's 3.5 m; non-convex, so there are
        occlusions.
        """
        outer = polygon([(0.0, 0.0), (3.2, 0.0), (3.2, 1.9), (2.6, 1.9), (2.6, 2.6), (0.0, 2.6)])
        return cls(outer, box(1.2, 1.0, 1.6, 1.35), box(2.3, 0.35, 2.55, 0.7))

    @classmethod
    def convex(cls) -> Room:
        """A plain rectangle 3.0 m x 2.4 m (no occlusion: every wall point is visible)."""
        return cls(polygon([(0.0, 0.0), (3.0, 0.0), (3.0, 2.4), (0.0, 2.4)]))

    def cast(self, origin, directions) -> np.ndarray:
        """Distances from a world point along world directions (radians) to the nearest wall."""
        o = np.asarray(origin, dtype=np.float64)[:2]
        th = np.asarray(directions, dtype=np.float64)
        d = np.stack([np.cos(th), np.sin(th)], axis=-1)[..., None, :]  # (..., 1, 2)
        a = self.walls[:, 0]  # (S, 2)
        e = self.walls[:, 1] - a  # (S, 2)
        # o + t d = a + u e  ->  t = cross(a - o, e) / cross(d, e), u = cross(a - o, d) / cross(d, e)
        ao = a - o
        den = d[..., 0] * e[:, 1] - d[..., 1] * e[:, 0]  # (..., S)
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (ao[:, 0] * e[:, 1] - ao[:, 1] * e[:, 0]) / den
            u = (ao[:, 0] * d[..., 1] - ao[:, 1] * d[..., 0]) / den
        hit = (np.abs(den) > 1e-15) & (t > 0) & (u >= 0) & (u <= 1)
        return np.where(hit, t, np.inf).min(axis=-1)

    def ranges(self, pose, angles) -> np.ndarray:
        """True ranges seen from a robot pose (x, y, theta) at robot-frame angles (radians)."""
        x, y, th = pose
        return self.cast((x, y), th + np.asarray(angles, dtype=np.float64))

    def clearance(self, x, y):
        """Distance from world point(s) to the nearest wall segment (float, or an array)."""
        p = np.stack(np.broadcast_arrays(np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64)), -1)
        a = self.walls[:, 0]
        e = self.walls[:, 1] - a
        q = p[..., None, :] - a  # (..., S, 2)
        t = np.clip((q * e).sum(-1) / (e * e).sum(-1), 0.0, 1.0)
        d = np.hypot(*np.moveaxis(q - t[..., None] * e, -1, 0)).min(-1)
        return float(d) if d.ndim == 0 else d

    def inside(self, x, y):
        """Even-odd test against all walls: inside the outer polygon and outside obstacles."""
        x = np.asarray(x, dtype=np.float64)[..., None]
        y = np.asarray(y, dtype=np.float64)[..., None]
        (x0, y0), (x1, y1) = self.walls[:, 0].T, self.walls[:, 1].T
        with np.errstate(divide="ignore", invalid="ignore"):
            cross = ((y0 > y) != (y1 > y)) & (x < x0 + (y - y0) * (x1 - x0) / (y1 - y0))
        r = cross.sum(-1) % 2 == 1
        return bool(r) if r.ndim == 0 else r


def integrate(pose, v, w, dt):
    """World pose after holding (v, w) for dt: the exact arc (a straight line for w == 0)."""
    x, y, th = (float(c) for c in pose)
    dth = w * dt
    if w == 0.0:
        return (x + v * dt * math.cos(th), y + v * dt * math.sin(th), th)
    r = v / w
    return (x + r * (math.sin(th + dth) - math.sin(th)), y - r * (math.cos(th + dth) - math.cos(th)), th + dth)


def relative_motion(pose0, pose1):
    """(dx, dy, dtheta): pose1 in pose0's frame (the odometry increment)."""
    x0, y0, t0 = pose0
    x1, y1, t1 = pose1
    c, s = math.cos(t0), math.sin(t0)
    ddx, ddy = x1 - x0, y1 - y0
    return (c * ddx + s * ddy, -s * ddx + c * ddy, float(wrap(t1 - t0)))


def to_world(pose, pts) -> np.ndarray:
    """(M, 2) robot-frame points -> world."""
    x, y, th = pose
    c, s = math.cos(th), math.sin(th)
    p = np.asarray(pts, dtype=np.float64).reshape(-1, 2)
    return np.stack([x + c * p[:, 0] - s * p[:, 1], y + s * p[:, 0] + c * p[:, 1]], axis=1)


def to_robot(pose, pts) -> np.ndarray:
    """(M, 2) world points -> robot frame."""
    x, y, th = pose
    c, s = math.cos(th), math.sin(th)
    q = np.asarray(pts, dtype=np.float64).reshape(-1, 2) - (x, y)
    return np.stack([c * q[:, 0] + s * q[:, 1], -s * q[:, 0] + c * q[:, 1]], axis=1)


def drive(
    room: Room, pose, n_steps: int, rng: np.random.Generator, omegas=OMEGAS, v=V, dt=DT, margin=0.2, lookahead=12
):
    """A collision-free sequence of the planner's actions from ``pose``.

    Each step picks a random action among those whose ``lookahead``-step continuation keeps
    ``margin`` metres of clearance (staying inside the room); if none does, the action whose
    continuation has the most clearance ("bouncing off walls"). Returns a list of
    (w, pose_before, pose_after).
    """
    out = []
    for _ in range(n_steps):
        scores = []
        for w in omegas:
            ps = [pose]
            for _k in range(lookahead):
                ps.append(integrate(ps[-1], v, w, dt))
            xy = np.array(ps[1:])[:, :2]
            c = np.where(room.inside(xy[:, 0], xy[:, 1]), room.clearance(xy[:, 0], xy[:, 1]), -1.0)
            scores.append(float(c.min()))
        ok = [w for w, sc in zip(omegas, scores) if sc > margin]
        w = ok[rng.integers(len(ok))] if ok else omegas[int(np.argmax(scores))]
        nxt = integrate(pose, v, w, dt)
        out.append((w, pose, nxt))
        pose = nxt
    return out
