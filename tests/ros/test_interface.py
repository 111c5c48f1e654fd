"""The backend-independent parts: QoS presets and the natural QoS of a topic, ROS name rules, parameter
files, and the choice of backend."""

from __future__ import annotations

from pathlib import Path

import pytest

from pierlio.core.errors import ConfigError, TransportError
from pierlio.ros import choose
from pierlio.ros.interface import (
    DEFAULT_QOS,
    SENSOR_DATA_QOS,
    TF_QOS,
    TF_STATIC_LISTENER_QOS,
    TF_STATIC_QOS,
    Durability,
    QosProfile,
    Reliability,
    check_period,
    natural_qos,
    resolve_topic,
    validate_namespace,
    validate_node_name,
)
from pierlio.ros.params import load_parameter_file, parameters_for_node


def test_presets_are_ros2s() -> None:
    assert (SENSOR_DATA_QOS.reliability, SENSOR_DATA_QOS.durability, SENSOR_DATA_QOS.depth) == (
        Reliability.BEST_EFFORT,
        Durability.VOLATILE,
        5,
    )
    assert (DEFAULT_QOS.reliability, DEFAULT_QOS.durability, DEFAULT_QOS.depth) == (
        Reliability.RELIABLE,
        Durability.VOLATILE,
        10,
    )
    assert (TF_STATIC_QOS.reliability, TF_STATIC_QOS.durability, TF_STATIC_QOS.depth) == (
        Reliability.RELIABLE,
        Durability.TRANSIENT_LOCAL,
        1,
    )
    assert (TF_QOS.reliability, TF_QOS.durability, TF_QOS.depth) == (Reliability.RELIABLE, Durability.VOLATILE, 100)
    with pytest.raises(ConfigError, match="depth"):
        QosProfile(Reliability.RELIABLE, Durability.VOLATILE, 0)


def test_natural_qos() -> None:
    imu = "sensor_msgs/msg/Imu"
    assert natural_qos("/tf_static", "tf2_msgs/msg/TFMessage", "publisher") == TF_STATIC_QOS
    assert natural_qos("/tf_static", "tf2_msgs/msg/TFMessage", "subscriber") == TF_STATIC_LISTENER_QOS
    assert natural_qos("/tf", "tf2_msgs/msg/TFMessage", "subscriber") == TF_QOS
    assert natural_qos("/imu/data", imu, "publisher") == DEFAULT_QOS
    assert natural_qos("/imu/data", imu, "subscriber") == SENSOR_DATA_QOS
    assert natural_qos("/odometry", "nav_msgs/msg/Odometry", "subscriber") == DEFAULT_QOS


@pytest.mark.parametrize(
    ("name", "namespace", "expected"),
    [
        ("/imu/data", "/", "/imu/data"),
        ("imu/data", "/", "/imu/data"),
        ("imu/data", "/boat", "/boat/imu/data"),
        ("~/status", "/boat", "/boat/pierlio/status"),
        ("~", "/", "/pierlio"),
    ],
)
def test_topic_resolution(name: str, namespace: str, expected: str) -> None:
    assert resolve_topic(name, namespace, "pierlio") == expected


@pytest.mark.parametrize("bad", ["", "/imu//data", "/imu/", "/2d/x", "/imu data", "~x"])
def test_bad_topic_names_are_refused(bad: str) -> None:
    with pytest.raises(ConfigError):
        resolve_topic(bad, "/", "pierlio")


def test_node_names_and_namespaces() -> None:
    assert validate_node_name("pierlio_node") == "pierlio_node"
    assert validate_namespace("/boat/a") == "/boat/a"
    for bad in ("1node", "my-node", ""):
        with pytest.raises(ConfigError, match="node name"):
            validate_node_name(bad)
    for bad in ("boat", "/boat/", "//"):
        with pytest.raises(ConfigError, match="namespace"):
            validate_namespace(bad)


def test_timer_period() -> None:
    assert check_period(0.01) == 10_000_000
    for bad in (0, -1.0, float("nan"), float("inf"), True):
        with pytest.raises(ConfigError, match="timer period"):
            check_period(bad)


PARAMS_YAML = """
/**:
  ros__parameters:
    use_sim_time: false
    rate_hz: 10
pierlio:
  ros__parameters:
    topics:
      imu: /imu/data
      gnss: /gnss/fix
    rate_hz: 100
    gains: [1, 2.5, 3]
    flags: [true, false]
other:
  ros__parameters:
    rate_hz: 1
"""


def test_parameter_file_is_flattened_and_merged_in_order(tmp_path: Path) -> None:
    path = tmp_path / "params.yaml"
    path.write_text(PARAMS_YAML, encoding="utf-8")
    params = load_parameter_file(path, "pierlio")
    assert params == {
        "use_sim_time": False,
        "rate_hz": 100,
        "topics.imu": "/imu/data",
        "topics.gnss": "/gnss/fix",
        "gains": [1.0, 2.5, 3.0],
        "flags": [True, False],
    }
    assert load_parameter_file(path, "other")["rate_hz"] == 1
    assert parameters_for_node({"/boat/pierlio": {"ros__parameters": {"a": 1}}}, "pierlio", "/boat", "x") == {"a": 1}


@pytest.mark.parametrize(
    ("data", "message"),
    [
        ({"someone_else": {"ros__parameters": {"a": 1}}}, "no section for node /pierlio"),
        ({"pierlio": {"parameters": {"a": 1}}}, "exactly one key, 'ros__parameters'"),
        ({"pierlio": {"ros__parameters": {"a": [1, "x"]}}}, "one type"),
        ({"pierlio": {"ros__parameters": {"a": []}}}, "empty list"),
        ({"pierlio": {"ros__parameters": {"a": {"b": None}}}}, "a.b: NoneType is not a ROS 2 parameter type"),
        ({"pierlio": {"ros__parameters": {"a": float("nan")}}}, "NaN"),
        ([1, 2], "expected a mapping"),
    ],
)
def test_bad_parameter_files_name_the_problem(data: object, message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        parameters_for_node(data, "pierlio", "/", "params.yaml")


def test_backend_choice(monkeypatch: pytest.MonkeyPatch) -> None:
    with pytest.raises(ConfigError, match="auto, rclpy or dds"):
        choose.open_backend("n", prefer="zenoh")  # type: ignore[arg-type]
    monkeypatch.setattr(choose, "rclpy_available", lambda: False)
    with pytest.raises(TransportError, match="sourced ROS 2 Jazzy"):
        choose.open_backend("n", prefer="rclpy")
