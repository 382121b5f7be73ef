"""hsr: make a cheap range sensor look like the laser a navigation policy was trained on.

Stages, each callable alone: ``homogenize`` a point cloud into the beams of a ``ScanSpec``;
``PaperLayout`` / ``AlignedLayout`` ``.sort`` them into the planner's slots; an ``Estimator``
fills the slots the camera cannot see; a ``Pipeline`` chains them for one sensor; a
``StepTrace`` passed to it collects what a step produced; a ``Planner`` turns the scan and a
goal into a trained policy's velocity command (docs/planner.md). ``import hsr`` also registers the
Gymnasium environment ``"hsr/Nav-v0"`` (loaded on ``gymnasium.make``). See docs/method.md and
docs/design.md.
"""

from hsr.estimator import Estimator, EstimatorConfig, Source, motion_from_velocity
from hsr.homogenize import Homogenizer, depth_to_points, homogenize
from hsr.layout import AlignedLayout, Layout, PaperLayout, PlannerSpec
from hsr.pipeline import Pipeline
from hsr.planner import Command, Planner, PolicyContract
from hsr.scan_spec import ScanSpec
from hsr.sync import ApproximateTimeSync
from hsr.trace import StepTrace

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
    "Planner",
    "PolicyContract",
    "Command",
    "ApproximateTimeSync",
    "StepTrace",
]
__version__ = "0.1.0"


def _register_env() -> None:
    """``gymnasium.make("hsr/Nav-v0")`` after ``import hsr``: registered by an entry-point
    string, so neither hsr.sim nor pybullet is imported until an environment is made."""
    try:
        from gymnasium.envs.registration import register, registry
    except ImportError:  # gymnasium is a dependency; without it there is nothing to register
        return
    from hsr.names import ENV_ID

    if ENV_ID not in registry:
        # No max_episode_steps: NavEnv truncates at its own max_steps (default 500, the paper's).
        register(id=ENV_ID, entry_point="hsr.sim.env:NavEnv")


_register_env()
