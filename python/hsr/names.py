"""Names the simulator, the CLI and ``hsr reproduce`` share; no heavy imports (the CLI's
argument parser reads them before anything loads pybullet)."""

#: The sensors hsr simulates: the laser, one depth camera of 90-180 degrees, two 180 degree
#: cameras (``camera360``).
SENSORS = ("laser", "camera90", "camera120", "camera150", "camera180", "camera360")
CAMERAS = SENSORS[1:]
#: The arenas of :meth:`hsr.sim.World.named`.
WORLDS = ("stage", "empty", "dense")
