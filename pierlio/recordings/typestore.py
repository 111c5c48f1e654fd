"""The one rosbags type store every recording is read and written with: ROS 2 plus velodyne_msgs.

Bags that embed their own definitions (rosbag2 v4+, MCAP, ROS1) are deserialized with those; this store is
what the writer serializes with and what a bag without definitions falls back to.
"""

from __future__ import annotations

from functools import lru_cache

from rosbags.typesys import Stores, get_typestore
from rosbags.typesys.store import Typestore

from pierlio.drivers.vlp16.bag import register_velodyne_types

# Jazzy is the newest LTS store rosbags 0.11 ships; its standard messages match Humble's field for field.
ROS2_STORE = Stores.ROS2_JAZZY

IMU = "sensor_msgs/msg/Imu"
NAVSATFIX = "sensor_msgs/msg/NavSatFix"
ODOMETRY = "nav_msgs/msg/Odometry"
POINTCLOUD2 = "sensor_msgs/msg/PointCloud2"
VELODYNE_SCAN = "velodyne_msgs/msg/VelodyneScan"
VELODYNE_PACKET = "velodyne_msgs/msg/VelodynePacket"
UINT8_ARRAY = "std_msgs/msg/UInt8MultiArray"
STRING = "std_msgs/msg/String"
TF_MESSAGE = "tf2_msgs/msg/TFMessage"


@lru_cache(maxsize=1)
def ros2_typestore() -> Typestore:
    """ROS 2 Jazzy's standard types plus ``velodyne_msgs/msg/VelodynePacket`` and ``VelodyneScan``.

    Built once per process (code generation takes a noticeable fraction of a second); treat it as read-only.
    """
    store: Typestore = register_velodyne_types(get_typestore(ROS2_STORE))
    return store
