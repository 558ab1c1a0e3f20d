"""Force/torque sources, all delivering the project's wrench convention (vfal.spatial.wrench)."""

from vfal.drivers.ft.base import BiasedWrenchBuffer, NoSampleError
from vfal.drivers.ft.mounting import SensorMounting
from vfal.drivers.ft.netft import NetFTConfig, NetFTError, NetFTSensor, RDTRecord
from vfal.drivers.ft.stream_motion_ft import StreamMotionWrenchSource

__all__ = [
    "BiasedWrenchBuffer",
    "NetFTConfig",
    "NetFTError",
    "NetFTSensor",
    "NoSampleError",
    "RDTRecord",
    "SensorMounting",
    "StreamMotionWrenchSource",
]
