"""ScanSpec: the angular and range layout of a LaserScan-like array (ROS sensor_msgs/LaserScan).

The class lives in the C++ core; this module is its public home. Fields, in radians and metres:
``angle_min``, ``angle_max``, ``angle_increment``, ``range_min`` (default 0.12, TurtleBot3
LDS-01), ``range_max`` (default 3.5), and the derived ``n_beams`` and ``full_circle``.

- ``ScanSpec(angle_min, angle_max, angle_increment, range_min=0.12, range_max=3.5)``
- ``ScanSpec.from_fov(fov_deg)``: the paper's equations (2)-(7) (Table 1).
- ``ScanSpec.laser(n_beams=24)``: the full circle, beam 0 at angle 0, counter-clockwise.
"""

from hsr._core import ScanSpec

__all__ = ["ScanSpec"]
