"""The rosbags typestore of ROS 2 Jazzy, used to write and read rosbag2 files of rdja topics."""

from __future__ import annotations

from functools import lru_cache

from rosbags.typesys import Stores, get_typestore
from rosbags.typesys.store import Typestore

__all__ = ["MSG_TYPES", "jazzy_typestore"]

#: ROS type names of the messages rdja topics carry.
MSG_TYPES = {
    "JointState": "sensor_msgs/msg/JointState",
    "WrenchStamped": "geometry_msgs/msg/WrenchStamped",
    "PointStamped": "geometry_msgs/msg/PointStamped",
    "DiagnosticArray": "diagnostic_msgs/msg/DiagnosticArray",
    "Clock": "rosgraph_msgs/msg/Clock",
}


@lru_cache(maxsize=1)
def jazzy_typestore() -> Typestore:
    """The rosbags typestore of ROS 2 Jazzy (message definitions and their RIHS01 hashes)."""
    return get_typestore(Stores.ROS2_JAZZY)
