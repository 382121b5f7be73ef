"""A robot's planner loop without ROS: depth frames + odometry -> hsr.Pipeline -> hsr.Planner
-> a velocity command, every control period (docs/planner.md).

The simulator stands in for the robot (``SimRobot``: what a robot driver gives, a stamped depth
frame and the odometry pose, and what it takes, a velocity command); on a robot, replace it by
the driver and keep ``drive``. Run it:

    python examples/planner_loop.py --policy laser --sensor camera90 --steps 300
"""

from __future__ import annotations

import argparse
import dataclasses
import math
from typing import NamedTuple

import hsr
import numpy as np
from hsr.layout import make_layout
from hsr.names import DEFAULT
from hsr.sim.robot import compose, relative_motion

#: The simulated camera's pixels are point samples (docs/sim.md): homogenize each pixel at its
#: centre. A real camera's pixels have a footprint: leave ``footprint`` at True there.
FOOTPRINT = False


class Frame(NamedTuple):
    """One depth frame: per camera an (H, W) float32 image in metres (NaN: no return) and its
    (fx, fy, cx, cy), and the stamp it was taken at, seconds."""

    stamp: float
    depths: tuple[np.ndarray, ...]
    intrinsics: tuple[tuple[float, float, float, float], ...]


class SimRobot:
    """hsr's simulator as the robot: a depth camera, odometry, and a base that drives at the
    commanded velocities (the simulator drives the policy's five actions: another command is
    an error). The odometry frame is the pose the robot starts at."""

    def __init__(self, sensor: str = "camera90", seed: int = 0, **env_options) -> None:
        from hsr.sim import NavEnv

        if sensor == "laser" or sensor == "camera360":
            raise ValueError(f"sensor: SimRobot is one depth camera (camera90 ... camera180), got {sensor!r}")
        self.env = NavEnv(sensor, trace=True, **env_options)
        self.obs, self.info = self.env.reset(seed=seed)
        self.start = tuple(self.info["pose"])
        self.pose = (0.0, 0.0, 0.0)  # the odometry pose: the motions measured, composed
        self.now = 0.0  # seconds since the start
        self.goals = self.collisions = 0

    # what a robot driver gives

    @property
    def control_period(self) -> float:
        return self.env.robot.dt

    @property
    def extrinsics(self) -> tuple[np.ndarray, ...]:
        """Each camera's optical frame in the robot's base frame (4x4)."""
        return self.env.camera.extrinsics

    @property
    def fov_deg(self) -> float:
        return self.env.camera.config.fov_deg

    def frame(self) -> Frame | None:
        """The depth frame of this control period, None when the camera dropped it."""
        trace = self.info["trace"]
        if not trace.depths:
            return None
        depths = tuple(d for _, d in sorted(trace.depths, key=lambda t: t[0]))
        return Frame(self.now, depths, tuple(sc.intrinsics for sc in self.env.sub_cameras))

    def odometry_pose(self) -> tuple[float, float, float]:
        return self.pose

    def goal_xy(self) -> tuple[float, float]:
        """The current goal in the odometry frame (the task's goal, from the start pose)."""
        gx, gy = self.info["goal"]
        dx, dy, _ = relative_motion(self.start, (gx, gy, 0.0))
        return dx, dy

    # what it takes

    def drive(self, linear: float, angular: float) -> bool:
        """Hold (linear, angular) for one control period. True when the task then restarted
        the robot at its start pose (after a collision or its step limit: the simulator's
        episodes; a real base never returns True)."""
        robot = self.env.robot
        matches = [i for i, w in enumerate(robot.angular_velocities) if w == angular]
        if linear != robot.linear_velocity or not matches:
            raise ValueError(f"the simulator drives the policy's actions only, got ({linear}, {angular})")
        self.obs, _, terminated, truncated, self.info = self.env.step(matches[0])
        self.pose = compose(self.pose, self.info["odometry"])
        self.now += robot.dt
        self.goals += self.info["goal_reached"]
        self.collisions += self.info["collision"]
        if terminated or truncated:
            self.obs, self.info = self.env.reset()
            self.pose = (0.0, 0.0, 0.0)
            return True
        return False

    def close(self) -> None:
        self.env.close()


def camera_pipeline(fov_deg: float, extrinsics, setup=DEFAULT, band=(0.12, 3.5)) -> hsr.Pipeline:
    """The planner's scan from one camera (of one or more pinholes): the library's default
    setup, the robot-frame height band the 0.19 m robot can hit, the planner's range band."""
    layout = make_layout(setup.layout, fov_deg, range_min=band[0], range_max=band[1])
    return hsr.Pipeline(
        layout,
        tuple(extrinsics),
        estimator=setup.estimator,
        aperture=setup.aperture,
        mark_unseen=setup.mark_unseen,
        min_height=0.05,
        max_height=0.25,
    )


@dataclasses.dataclass
class Log:
    """What ``drive`` did, one entry per control period."""

    ranges: list = dataclasses.field(default_factory=list)
    commands: list = dataclasses.field(default_factory=list)


def drive(planner: hsr.Planner, robot, pipeline: hsr.Pipeline, steps: int, log: Log | None = None) -> hsr.Command:
    """The loop: each control period, the newest depth frame and the odometry motion since the
    last frame through the pipeline, then the planner's command to the base. Returns the last
    command (a stop ends the loop: ``Command.stop`` says why)."""
    if not math.isclose(planner.contract.control_period, robot.control_period):
        raise ValueError(
            f"the policy was trained at {planner.contract.control_period} s per step, the loop runs at "
            f"{robot.control_period} s"
        )
    planner.check_slots(pipeline)  # the scan's slots are where the policy reads them
    ranges, stamp, at = None, -math.inf, robot.odometry_pose()
    cmd = None
    for _ in range(steps):
        frame, pose = robot.frame(), robot.odometry_pose()
        if frame is not None:
            motion = relative_motion(at, pose)  # the motion since the last frame, in its frame
            ranges, _ = pipeline.step_depth(frame.depths, frame.intrinsics, *motion, footprint=FOOTPRINT)
            stamp, at = frame.stamp, pose
        cmd = planner.step(ranges, pose, robot.goal_xy(), scan_age=robot.now - stamp)
        if log is not None:
            log.ranges.append(None if ranges is None else ranges.copy())
            log.commands.append(cmd)
        if cmd.stop is not None:
            break
        if robot.drive(cmd.linear, cmd.angular):  # moved elsewhere: what the scan knew is void
            pipeline.reset()
            at = robot.odometry_pose()
    return cmd


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--policy", default="laser", help="a shipped policy, a policy file or an .onnx file")
    ap.add_argument("--sensor", default="camera90", help="the simulated camera (camera90 ... camera180)")
    ap.add_argument("--steps", type=int, default=300, help="control periods to drive")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    planner = hsr.Planner.load(args.policy)
    robot = SimRobot(args.sensor, seed=args.seed)
    try:
        pipeline = camera_pipeline(robot.fov_deg, robot.extrinsics)
        last = drive(planner, robot, pipeline, args.steps)
    finally:
        robot.close()
    print(f"{robot.now / robot.control_period:.0f} control periods: goals {robot.goals}, collisions {robot.collisions}")
    if last is not None and last.stop:
        print(f"stopped: {last.stop} ({last.detail})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
