"""hsr: make a cheap range sensor look like the laser a navigation policy was trained on.

Stages (each callable alone): ``homogenize`` a point cloud into beams of a ``ScanSpec``;
later stages sort, synchronize and estimate (see docs/method.md).
"""

from hsr.homogenize import Homogenizer, depth_to_points, homogenize
from hsr.scan_spec import ScanSpec

__all__ = ["ScanSpec", "Homogenizer", "homogenize", "depth_to_points"]
__version__ = "0.1.0"
