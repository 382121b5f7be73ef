"""hsr: make a cheap range sensor look like the laser a navigation policy was trained on.

Stages, each callable alone: ``homogenize`` a point cloud into the beams of a ``ScanSpec``;
``PaperLayout`` / ``AlignedLayout`` ``.sort`` them into the planner's slots; an ``Estimator``
fills the slots the camera cannot see; a ``Pipeline`` chains them for one sensor.
See docs/method.md.
"""

from hsr.estimator import Estimator, EstimatorConfig, Source, motion_from_velocity
from hsr.homogenize import Homogenizer, depth_to_points, homogenize
from hsr.layout import AlignedLayout, Layout, PaperLayout, PlannerSpec
from hsr.pipeline import Pipeline
from hsr.scan_spec import ScanSpec
from hsr.sync import ApproximateTimeSync

__all__ = [
    "ScanSpec",
    "Homogenizer",
    "homogenize",
    "depth_to_points",
    "Layout",
    "PlannerSpec",
    "PaperLayout",
    "AlignedLayout",
    "Estimator",
    "EstimatorConfig",
    "Source",
    "motion_from_velocity",
    "Pipeline",
    "ApproximateTimeSync",
]
__version__ = "0.1.0"
