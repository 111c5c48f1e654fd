"""ROS 2 message types written by hand from the .msg files as cyclonedds IdlStructs, for a peer that owes
nothing to the backend's generated types.

No ``from __future__ import annotations`` here, unlike everywhere else: cyclonedds reads the field types
from the class annotations and cannot resolve them from strings.
"""

from dataclasses import dataclass

from cyclonedds.idl import IdlStruct
from cyclonedds.idl import types as T  # noqa: N812 (cyclonedds' own examples name it so)


@dataclass
class String_(IdlStruct, typename="std_msgs::msg::dds_::String_"):
    data: str


@dataclass
class Time_(IdlStruct, typename="builtin_interfaces::msg::dds_::Time_"):
    sec: T.int32
    nanosec: T.uint32


@dataclass
class Header_(IdlStruct, typename="std_msgs::msg::dds_::Header_"):
    stamp: Time_
    frame_id: str


@dataclass
class NavSatStatus_(IdlStruct, typename="sensor_msgs::msg::dds_::NavSatStatus_"):
    status: T.int8
    service: T.uint16


@dataclass
class NavSatFix_(IdlStruct, typename="sensor_msgs::msg::dds_::NavSatFix_"):
    header: Header_
    status: NavSatStatus_
    latitude: T.float64
    longitude: T.float64
    altitude: T.float64
    position_covariance: T.array[T.float64, 9]  # type: ignore[type-arg, valid-type]
    position_covariance_type: T.uint8
