"""ROS 2's wire conventions without opening a socket: type names, payload framing, the IDL types' agreement
with rosbags' bytes, RIHS01 type hashes and USER_DATA."""

from __future__ import annotations

import importlib
import typing
from typing import Any

import numpy as np
import pytest

from pierlio.core.errors import TransportError
from pierlio.recordings.typestore import ros2_typestore
from pierlio.ros import wire
from pierlio.ros.idl_types import dds_type_name, idl_struct
from tests.ros.messages import NODE_TYPES, cdr, message

pytest.importorskip("cyclonedds", reason="the DDS backend's IDL types need the cyclonedds package")

# Published by ROS 2 Jazzy (the type_description hashes of its generated interfaces); independent of rosbags.
JAZZY_HASHES = {
    "std_msgs/msg/String": "RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18",
    "sensor_msgs/msg/Imu": "RIHS01_7d9a00ff131080897a5ec7e26e315954b8eae3353c3f995c55faf71574000b5b",
    "geometry_msgs/msg/Vector3": "RIHS01_cc12fe83e4c02719f1ce8070bfd14aecd40f75a96696a67a2a1f37f7dbb0765d",
    "geometry_msgs/msg/TwistWithCovariance": "RIHS01_49f574f033f095d8b6cd1beaca5ca7925e296e84af1716d16c89d38b059c8c18",
}


@pytest.mark.parametrize("msgtype", NODE_TYPES)
def test_idl_type_describes_the_rosbags_bytes_exactly(msgtype: str) -> None:
    # cyclonedds' own XCDR1 codec, driven by the IDL type the topic advertises, reads rosbags' bytes and
    # writes back the very same bytes (plus the 4-byte alignment padding its writer adds): the type
    # information peers receive describes the payload field for field.
    reference = cdr(message(msgtype), msgtype)
    cls = idl_struct(msgtype, ros2_typestore())
    sample = cls.deserialize(reference)
    again = sample.serialize(use_version_2=False)
    assert again.ljust(len(again) + (-len(again) % 4), b"\0") == wire.pad4(reference)
    assert again[: len(reference)] == reference


@pytest.mark.parametrize("msgtype", NODE_TYPES)
def test_serialize_is_rosbags_cdr_padded_to_four_bytes(msgtype: str) -> None:
    msg = message(msgtype)
    reference = cdr(msg, msgtype)
    payload = wire.serialize(msg, msgtype, ros2_typestore())
    assert payload[:4] == wire.CDR_LE_HEADER
    assert payload[: len(reference)] == reference
    assert payload[len(reference) :] == b"\0" * (-len(reference) % 4)
    assert len(payload) % 4 == 0
    back = wire.deserialize(payload, msgtype, ros2_typestore())
    assert cdr(back, msgtype) == reference


def test_dds_names_follow_rosidl() -> None:
    assert dds_type_name("sensor_msgs/msg/Imu") == "sensor_msgs::msg::dds_::Imu_"
    assert dds_type_name("velodyne_msgs/msg/VelodyneScan") == "velodyne_msgs::msg::dds_::VelodyneScan_"
    assert wire.dds_topic_name("/imu/data") == "rt/imu/data"
    assert idl_struct("nav_msgs/msg/Odometry", ros2_typestore()).__idl__.idl_transformed_typename == (
        "nav_msgs::msg::dds_::Odometry_"
    )
    with pytest.raises(TransportError, match="not a ROS 2 message type"):
        dds_type_name("Imu")
    with pytest.raises(TransportError, match="fully qualified"):
        wire.dds_topic_name("imu")


def test_big_endian_input_is_rewritten_little_endian() -> None:
    msgtype = "sensor_msgs/msg/Imu"
    msg = message(msgtype)
    store = ros2_typestore()
    big = bytes(store.serialize_cdr(msg, msgtype, little_endian=False))
    assert big[:2] == b"\x00\x00"
    assert wire.normalize_serialized(big, msgtype, store) == wire.pad4(cdr(msg, msgtype))
    with pytest.raises(TransportError, match="not CDR"):
        wire.normalize_serialized(b"\x12\x34\x00\x00abcd", msgtype, store)


def test_wrong_type_and_malformed_payloads_are_refused() -> None:
    store = ros2_typestore()
    with pytest.raises(TransportError, match="cannot send a std_msgs/msg/String as sensor_msgs/msg/Imu"):
        wire.serialize(message("std_msgs/msg/String"), "sensor_msgs/msg/Imu", store)
    truncated = cdr(message("sensor_msgs/msg/Imu"), "sensor_msgs/msg/Imu")[:100]
    with pytest.raises(TransportError, match="malformed sensor_msgs/msg/Imu"):
        wire.deserialize(truncated, "sensor_msgs/msg/Imu", store)
    huge_length = wire.CDR_LE_HEADER + np.array([2**31], dtype="<u4").tobytes()
    with pytest.raises(TransportError, match="malformed"):
        wire.deserialize(huge_length, "std_msgs/msg/String", store)


@pytest.mark.parametrize(("msgtype", "expected"), sorted(JAZZY_HASHES.items()))
def test_type_hash_matches_ros2_jazzy(msgtype: str, expected: str) -> None:
    store = ros2_typestore()
    assert wire.type_hash(msgtype, store) == expected
    assert wire.endpoint_user_data(msgtype, store) == f"typehash={expected};".encode()


def test_user_data_round_trip() -> None:
    assert wire.participant_user_data() == b"enclave=/;"
    assert wire.parse_user_data(b"enclave=/;typehash=RIHS01_ab;junk;=x;") == {"enclave": "/", "typehash": "RIHS01_ab"}


def test_byte_and_char_are_uint8_as_rmw_cyclonedds_describes_them() -> None:
    cdds_types: Any = importlib.import_module("cyclonedds.idl.types")
    store = ros2_typestore()
    status = typing.get_type_hints(idl_struct("diagnostic_msgs/msg/DiagnosticStatus", store), include_extras=True)
    gid = typing.get_type_hints(idl_struct("rmw_dds_common/msg/Gid", store), include_extras=True)
    assert status["level"] == cdds_types.uint8  # ROS byte
    assert gid["data"] == cdds_types.array[cdds_types.uint8, 16]  # ROS char[16]
