"""The ROS 2 transport layer of the live node: one small interface, two backends behind it.

``open_backend`` gives a node on rclpy when ROS 2 is sourced, else on the DDS backend, which speaks ROS 2's
wire protocol through cyclonedds (``rt/`` topics, ``pkg::msg::dds_::Name_`` types, CDR payloads, rmw's QoS,
``ros_discovery_info``). Node logic uses only ``interface.py``: rosbags message objects in and out.
"""

from __future__ import annotations

from pierlio.ros.choose import open_backend, rclpy_available
from pierlio.ros.interface import (
    DEFAULT_QOS,
    SENSOR_DATA_QOS,
    TF_QOS,
    TF_STATIC_LISTENER_QOS,
    TF_STATIC_QOS,
    Backend,
    Durability,
    ParameterValue,
    Publisher,
    QosProfile,
    Reliability,
    Subscription,
    Timer,
    natural_qos,
)
from pierlio.ros.params import load_parameter_file

__all__ = [
    "DEFAULT_QOS",
    "SENSOR_DATA_QOS",
    "TF_QOS",
    "TF_STATIC_LISTENER_QOS",
    "TF_STATIC_QOS",
    "Backend",
    "Durability",
    "ParameterValue",
    "Publisher",
    "QosProfile",
    "Reliability",
    "Subscription",
    "Timer",
    "load_parameter_file",
    "natural_qos",
    "open_backend",
    "rclpy_available",
]
