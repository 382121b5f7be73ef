"""hsr.io: robot logs in and out without ROS (``pip install 'hsr[bags]'``).

Reads ROS 1 ``.bag`` files, ROS 2 bag folders (sqlite3 or mcap storage) and plain ``.mcap``
files with ``rosbags``, giving numpy; writes the planner's scan back as LaserScan.

    from hsr import Pipeline
    from hsr.io import Bag, OdometryTrack, depth_frames

    with Bag("run.bag") as bag:
        odom = OdometryTrack.from_bag(bag, "/odom")
        pipe, prev = None, None
        for f in depth_frames(bag, "/camera/depth/image_raw"):
            pipe = pipe or Pipeline.camera(90.0, extrinsic)
            motion = odom.motion(prev, f.stamp) if prev is not None else (0.0, 0.0, 0.0)
            ranges, source = pipe.step_depth(f.depth, f.intrinsics, *motion, depth_scale=f.depth_scale)
            prev = f.stamp

``hsr scan`` (:func:`hsr.io.scan.convert`) does all of it from the command line; ``hsr sim-bag``
(:func:`hsr.io.simbag.write_sim_bag`) writes a simulated run as such a log. See docs/io.md.
"""

from hsr.io.bag import FORMATS, Bag, BagError, Message, bag_format
from hsr.io.decode import (
    DEPTH_ENCODINGS,
    camera_intrinsics,
    depth_image,
    laser_ranges,
    odometry_pose,
    pointcloud2_xyz,
    pose_matrix,
)
from hsr.io.frames import (
    CloudFrame,
    DepthFrame,
    LaserFrame,
    OdometryTrack,
    cloud_frames,
    default_info_topic,
    depth_frames,
    frame_pose,
    laser_scans,
    static_transforms,
)
from hsr.io.scan import Agreement, GoalTrack, ScanConfig, ScanReport, convert
from hsr.io.simbag import SimBag, write_sim_bag
from hsr.io.write import LogWriter, ScanWriter, output_format

__all__ = [
    "FORMATS",
    "Bag",
    "BagError",
    "Message",
    "bag_format",
    "DEPTH_ENCODINGS",
    "depth_image",
    "camera_intrinsics",
    "pointcloud2_xyz",
    "odometry_pose",
    "laser_ranges",
    "pose_matrix",
    "DepthFrame",
    "CloudFrame",
    "LaserFrame",
    "OdometryTrack",
    "depth_frames",
    "cloud_frames",
    "laser_scans",
    "static_transforms",
    "frame_pose",
    "default_info_topic",
    "ScanConfig",
    "ScanReport",
    "convert",
    "Agreement",
    "GoalTrack",
    "SimBag",
    "write_sim_bag",
    "LogWriter",
    "ScanWriter",
    "output_format",
]
