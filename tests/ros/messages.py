"""One message of every type the live node publishes or subscribes, built with the project's converters
from seeded random values; sizes chosen so that the wire padding (0..3 bytes) and DDS fragmentation
(a VelodyneScan is larger than one UDP datagram) are both exercised."""

from __future__ import annotations

from typing import Any

import numpy as np

from pierlio.drivers.types import FixQuality
from pierlio.recordings import convert
from pierlio.recordings.pointcloud2 import cloud_to_msg
from pierlio.recordings.tf import tf_static_to_msg
from pierlio.recordings.typestore import ros2_typestore
from tests.recordings import samples

T0_NS = samples.T0_NS
NODE_TYPES = (
    "sensor_msgs/msg/Imu",
    "sensor_msgs/msg/NavSatFix",
    "sensor_msgs/msg/PointCloud2",
    "nav_msgs/msg/Odometry",
    "nav_msgs/msg/Path",
    "tf2_msgs/msg/TFMessage",
    "geometry_msgs/msg/PoseStamped",
    "diagnostic_msgs/msg/DiagnosticArray",
    "std_msgs/msg/String",
    "velodyne_msgs/msg/VelodyneScan",
    "std_msgs/msg/Empty",  # /mission/start, /mission/stop
    "std_msgs/msg/Bool",  # /estop
    "std_msgs/msg/Float64MultiArray",  # /thrust_command
)


def topic_of(msgtype: str) -> str:
    """A distinct test topic per type: /test/sensor_msgs/Imu."""
    pkg, _, name = msgtype.split("/")
    return f"/test/{pkg}/{name}"


def _pose_stamped(rng: np.random.Generator, stamp_ns: int) -> Any:
    t = ros2_typestore().types
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    pose = t["geometry_msgs/msg/Pose"](
        position=t["geometry_msgs/msg/Point"](x=float(rng.normal()), y=float(rng.normal()), z=float(rng.normal())),
        orientation=t["geometry_msgs/msg/Quaternion"](x=float(q[1]), y=float(q[2]), z=float(q[3]), w=float(q[0])),
    )
    return t["geometry_msgs/msg/PoseStamped"](header=convert.make_header(stamp_ns, "map"), pose=pose)


def _diagnostics(stamp_ns: int) -> Any:
    t = ros2_typestore().types
    kv = t["diagnostic_msgs/msg/KeyValue"]
    statuses = [
        t["diagnostic_msgs/msg/DiagnosticStatus"](
            level=level,
            name=f"pierlio: {name}",
            message=message,
            hardware_id=hw,
            values=[kv(key="count", value=str(17 * (level + 1))), kv(key="état", value="ok")],
        )
        for level, name, message, hw in ((0, "estimator", "tracking", ""), (2, "gnss", "rejected 3 fixes", "f9p"))
    ]
    return t["diagnostic_msgs/msg/DiagnosticArray"](header=convert.make_header(stamp_ns, ""), status=statuses)


def message(msgtype: str, seed: int = 7) -> Any:
    """The sample message of ``msgtype``; the same seed gives the same message in any process."""
    rng = np.random.default_rng(seed)
    stamp = T0_NS + seed * 1000
    t = ros2_typestore().types
    if msgtype == "sensor_msgs/msg/Imu":
        return convert.imu_to_msg(samples.imu(rng, stamp, with_orientation=True), "imu_link")
    if msgtype == "sensor_msgs/msg/NavSatFix":
        return convert.gnss_to_msg(samples.fix(stamp, FixQuality.RTK_FIXED, 0.02), "gnss_link")
    if msgtype == "sensor_msgs/msg/PointCloud2":
        return cloud_to_msg(samples.cloud(rng, stamp, 333), "velodyne")
    if msgtype == "nav_msgs/msg/Odometry":
        return convert.odometry_to_msg(samples.odometry(rng, stamp))
    if msgtype == "nav_msgs/msg/Path":
        poses = [_pose_stamped(rng, stamp + i * 100_000_000) for i in range(7)]
        return t["nav_msgs/msg/Path"](header=convert.make_header(stamp, "map"), poses=poses)
    if msgtype == "tf2_msgs/msg/TFMessage":
        T = np.eye(4)
        T[:3, 3] = rng.normal(size=3)
        return tf_static_to_msg(stamp, [("base_link", "velodyne", T), ("base_link", "imu_link", np.eye(4))])
    if msgtype == "geometry_msgs/msg/PoseStamped":
        return _pose_stamped(rng, stamp)
    if msgtype == "diagnostic_msgs/msg/DiagnosticArray":
        return _diagnostics(stamp)
    if msgtype == "std_msgs/msg/String":
        return convert.string_to_msg("quai n°3, pile rangée B")
    if msgtype == "velodyne_msgs/msg/VelodyneScan":
        packets = rng.integers(0, 256, (76, 1206), dtype=np.uint8)
        return convert.packets_to_msg(stamp, packets, stamp + np.arange(76) * 1_327_000, "velodyne")
    if msgtype == "std_msgs/msg/Empty":
        return t["std_msgs/msg/Empty"]()
    if msgtype == "std_msgs/msg/Bool":
        return t["std_msgs/msg/Bool"](data=True)
    if msgtype == "std_msgs/msg/Float64MultiArray":
        dim = t["std_msgs/msg/MultiArrayDimension"](label="thruster", size=4, stride=4)
        layout = t["std_msgs/msg/MultiArrayLayout"](dim=[dim], data_offset=0)
        return t["std_msgs/msg/Float64MultiArray"](layout=layout, data=rng.normal(size=4) * 10.0)
    raise KeyError(msgtype)


def cdr(msg: Any, msgtype: str) -> bytes:
    """rosbags' serialization (little endian, encapsulation header included): the reference bytes."""
    return bytes(ros2_typestore().serialize_cdr(msg, msgtype, little_endian=True))
