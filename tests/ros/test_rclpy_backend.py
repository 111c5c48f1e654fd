"""The rclpy backend, where ROS 2 Jazzy is sourced (skipped elsewhere): messages cross rclpy as serialized
bytes equal to rosbags' CDR, every node type arrives intact, parameters and timers work, and the DDS
backend and an rclpy node hear each other (when rmw_cyclonedds_cpp or rmw_fastrtps_cpp is the rmw)."""

from __future__ import annotations

import importlib
from collections.abc import Iterator
from typing import Any

import pytest

from pierlio.ros.choose import rclpy_available
from pierlio.ros.interface import DEFAULT_QOS, TF_STATIC_LISTENER_QOS, TF_STATIC_QOS, natural_qos
from tests.ros.dds_helpers import spin_until, wait_matched
from tests.ros.messages import NODE_TYPES, cdr, message, topic_of

pytestmark = [
    pytest.mark.skipif(not rclpy_available(), reason="rclpy (ROS 2 Jazzy) is not installed"),
    pytest.mark.netns,
]


@pytest.fixture
def node() -> Iterator[Any]:
    from pierlio.ros.rclpy_backend import RclpyBackend

    with RclpyBackend("pierlio_test", parameters={"rate_hz": 100, "topics.imu": "/imu/data"}) as backend:
        yield backend


@pytest.mark.parametrize("msgtype", NODE_TYPES)
def test_rclpy_serializes_as_rosbags_does(msgtype: str) -> None:
    from pierlio.ros.rclpy_backend import message_class

    serialization = importlib.import_module("rclpy.serialization")
    reference = cdr(message(msgtype), msgtype)
    ros_msg = serialization.deserialize_message(reference, message_class(msgtype))
    assert bytes(serialization.serialize_message(ros_msg))[: len(reference)] == reference


def test_every_type_is_exchanged_intact(node: Any) -> None:
    received: dict[str, list[Any]] = {t: [] for t in NODE_TYPES}
    publishers = []
    for msgtype in NODE_TYPES:
        topic = topic_of(msgtype)
        node.subscription(topic, msgtype, natural_qos(topic, msgtype, "subscriber"), received[msgtype].append)
        publishers.append(node.publisher(topic, msgtype, natural_qos(topic, msgtype, "publisher")))
    wait_matched(publishers)
    for publisher in publishers:
        publisher.publish(message(publisher.msgtype))
    assert spin_until([node], lambda: all(len(v) == 1 for v in received.values()))
    for msgtype, got in received.items():
        assert cdr(got[0], msgtype) == cdr(message(msgtype), msgtype)


def test_parameters_timers_and_late_joiners(node: Any) -> None:
    assert node.parameters["rate_hz"] == 100
    assert node.parameters["topics.imu"] == "/imu/data"
    ticks: list[int] = []
    node.timer(0.01, lambda: ticks.append(node.now_ns()))
    assert spin_until([node], lambda: len(ticks) >= 5, 2.0)
    msgtype = "tf2_msgs/msg/TFMessage"
    node.publisher("/tf_static", msgtype, TF_STATIC_QOS).publish(message(msgtype))
    late: list[Any] = []
    node.subscription("/tf_static", msgtype, TF_STATIC_LISTENER_QOS, late.append)
    assert spin_until([node], lambda: len(late) == 1)


def test_rclpy_and_dds_backends_hear_each_other(node: Any) -> None:
    pytest.importorskip("cyclonedds", reason="the DDS backend needs the cyclonedds package")
    from pierlio.ros.dds_backend import DdsBackend

    msgtype = "sensor_msgs/msg/Imu"
    with DdsBackend("pierlio_dds_peer") as dds:
        from_dds: list[Any] = []
        node.subscription("/cross/imu", msgtype, DEFAULT_QOS, from_dds.append)
        publisher = dds.publisher("/cross/imu", msgtype, DEFAULT_QOS)
        wait_matched([publisher], timeout_s=10.0)
        publisher.publish(message(msgtype))
        assert spin_until([node, dds], lambda: len(from_dds) == 1, 10.0)
        assert cdr(from_dds[0], msgtype) == cdr(message(msgtype), msgtype)
        names = node.node.get_node_names_and_namespaces()
        assert ("pierlio_dds_peer", "/") in names  # ros_discovery_info made the DDS node visible
