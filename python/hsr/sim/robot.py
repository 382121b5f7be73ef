"""A TurtleBot3-burger-like unicycle: exact kinematics on the arc, odometry with optional noise.

Poses are world ``(x, y, yaw)``: metres and radians, yaw counter-clockwise from the world x
axis, wrapped to (-pi, pi]. A motion ``(dx, dy, dtheta)`` is expressed in the frame of the pose
it starts from (x forward, y left): what odometry reports and what ``hsr.Estimator.step``
takes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from numbers import Real

import numpy as np

from hsr._checks import finite as _finite
from hsr.estimator import motion_from_velocity

__all__ = [
    "ACTIONS",
    "RobotConfig",
    "OdometryNoise",
    "wrap_angle",
    "compose",
    "compose_motion",
    "relative_motion",
    "integrate",
    "Odometry",
]

#: The planner's five actions: angular velocity (rad/s) at the constant linear velocity.
#: Index 0 turns left fastest, as in ROBOTIS turtlebot3_dqn
#: (``((5 - 1)/2 - action) * 1.5 * 0.5``).
ACTIONS = (1.5, 0.75, 0.0, -0.75, -1.5)


@dataclass(frozen=True)
class RobotConfig:
    """The robot and its control step. Metres, seconds, radians."""

    radius: float = 0.105  #: TurtleBot3 burger footprint radius
    height: float = 0.19  #: TurtleBot3 burger height
    dt: float = 0.2  #: control period: each action is held this long
    linear_velocity: float = 0.15  #: m/s, the same for every action
    angular_velocities: tuple[float, ...] = ACTIONS  #: rad/s, one per discrete action

    def __post_init__(self) -> None:
        for name in ("radius", "height", "dt"):
            v = _finite(getattr(self, name), name)
            if v <= 0:
                raise ValueError(f"{name} must be > 0, got {v}")
            object.__setattr__(self, name, v)
        object.__setattr__(self, "linear_velocity", _finite(self.linear_velocity, "linear_velocity"))
        w = tuple(_finite(x, f"angular_velocities[{i}]") for i, x in enumerate(self.angular_velocities))
        if not w:
            raise ValueError("angular_velocities must hold at least one action")
        object.__setattr__(self, "angular_velocities", w)

    @property
    def n_actions(self) -> int:
        return len(self.angular_velocities)


@dataclass(frozen=True)
class OdometryNoise:
    """Zero-mean Gaussian noise added to each step's odometry (standard deviations)."""

    dx: float = 0.0  #: metres, along the previous heading
    dy: float = 0.0  #: metres, to the left of it
    dtheta: float = 0.0  #: radians

    def __post_init__(self) -> None:
        for name in ("dx", "dy", "dtheta"):
            v = _finite(getattr(self, name), f"odom_noise.{name}")
            if v < 0:
                raise ValueError(f"odom_noise.{name} must be >= 0, got {v}")
            object.__setattr__(self, name, v)

    @classmethod
    def of(cls, value: object) -> OdometryNoise:
        """From an ``OdometryNoise``, one number (the same sigma for dx [m], dy [m] and
        dtheta [rad]) or a ``(dx, dy, dtheta)`` triple."""
        if isinstance(value, cls):
            return value
        if isinstance(value, (Real, np.floating, np.integer)) and not isinstance(value, bool):
            return cls(float(value), float(value), float(value))
        if isinstance(value, (tuple, list, np.ndarray)) and len(value) == 3:
            return cls(*value)
        raise TypeError(
            f"odom_noise must be a number, a (dx, dy, dtheta) triple or an OdometryNoise, got {type(value).__name__}"
        )

    @property
    def enabled(self) -> bool:
        return self.dx > 0 or self.dy > 0 or self.dtheta > 0


def wrap_angle(a: float) -> float:
    """Wrap an angle to (-pi, pi]."""
    w = math.remainder(a, 2.0 * math.pi)  # [-pi, pi]
    return math.pi if w == -math.pi else w


def compose(pose, motion) -> tuple[float, float, float]:
    """The world pose reached from ``pose`` by ``motion`` (expressed in ``pose``'s frame)."""
    x, y, th = pose
    dx, dy, dth = motion
    c, s = math.cos(th), math.sin(th)
    return (x + c * dx - s * dy, y + s * dx + c * dy, wrap_angle(th + dth))


def compose_motion(first, second) -> tuple[float, float, float]:
    """``first`` then ``second`` as one motion in ``first``'s starting frame (SE(2) product).
    dtheta is not wrapped, so composed turns keep their sign and size."""
    dx1, dy1, dth1 = first
    dx2, dy2, dth2 = second
    c, s = math.cos(dth1), math.sin(dth1)
    return (dx1 + c * dx2 - s * dy2, dy1 + s * dx2 + c * dy2, dth1 + dth2)


def relative_motion(pose_a, pose_b) -> tuple[float, float, float]:
    """The motion from world pose ``a`` to ``b`` in ``a``'s frame (dtheta wrapped)."""
    xa, ya, tha = pose_a
    xb, yb, thb = pose_b
    c, s = math.cos(tha), math.sin(tha)
    ex, ey = xb - xa, yb - ya
    return (c * ex + s * ey, -s * ex + c * ey, wrap_angle(thb - tha))


Pose = tuple[float, float, float]


def integrate(pose, v: float, w: float, dt: float) -> tuple[Pose, Pose]:
    """Hold (v, w) for dt from ``pose``: exact on the arc (``hsr.motion_from_velocity``).

    Returns ``(new_pose, motion)``, the motion in ``pose``'s frame."""
    motion = motion_from_velocity(v, w, dt)
    return compose(pose, motion), motion


class Odometry:
    """Wheel odometry: the true per-step motion plus optional Gaussian noise.

    The noise is drawn from the ``rng`` passed to :meth:`measure` (the environment's seeded
    stream), so a seed fixes it.
    """

    def __init__(self, noise: object = 0.0) -> None:
        self.noise = OdometryNoise.of(noise)
        self._sigma = np.array([self.noise.dx, self.noise.dy, self.noise.dtheta])

    def measure(self, motion, rng: np.random.Generator | None) -> tuple[float, float, float]:
        """The odometry reading for one step's true ``motion``."""
        if not self.noise.enabled:
            return (float(motion[0]), float(motion[1]), float(motion[2]))
        if rng is None:
            raise ValueError("rng must be a numpy Generator when odometry noise is enabled")
        e = rng.normal(0.0, 1.0, 3) * self._sigma
        return (motion[0] + float(e[0]), motion[1] + float(e[1]), motion[2] + float(e[2]))
