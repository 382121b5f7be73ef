"""One logger per entity family of a recording (docs/recording.md): each knows its entities'
static data (``attach``, once per environment) and turns a :class:`~hsr.viz._columns.Batch` of
recorded steps into columns (``flush``). They share a :class:`~hsr.viz._sink.Sink`."""

from hsr.viz.loggers.evaluation import EvalLogger
from hsr.viz.loggers.rl import RLLogger
from hsr.viz.loggers.sensors import SensorsLogger
from hsr.viz.loggers.stages import StagesLogger
from hsr.viz.loggers.sync import SyncLogger
from hsr.viz.loggers.world import WorldLogger

#: Family name -> logger class, in the order of hsr.viz.STAGES.
LOGGERS = {
    "world": WorldLogger,
    "sensors": SensorsLogger,
    "stages": StagesLogger,
    "sync": SyncLogger,
    "rl": RLLogger,
    "eval": EvalLogger,
}

__all__ = ["LOGGERS", "WorldLogger", "SensorsLogger", "StagesLogger", "SyncLogger", "RLLogger", "EvalLogger"]
