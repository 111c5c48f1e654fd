"""The live node's parameters: the ``pierlio: ros__parameters:`` section of a ROS 2 parameter file.

ROS 2 hands parameters over flat (``topics.imu``); they are nested again here and validated by one strict
model, so a misspelt key is a one-line ConfigError naming it, as everywhere else in the project. Every
default is visible in ``ros2/config/pierlio.params.yaml``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any, Literal

import numpy as np
from pydantic import Field, field_validator

from pierlio.core.errors import ConfigError
from pierlio.core.model import StrictModel, validate_mapping
from pierlio.ros.interface import ParameterValue
from pierlio.ros.params import load_parameter_file

NODE_NAME = "pierlio"
XyzRpy = tuple[float, float, float, float, float, float]


class TopicNames(StrictModel):
    points: str = "/velodyne_points"
    packets: str = "/velodyne_packets"
    imu: str = "/imu/data"
    gnss: str = "/gnss/fix"
    odometry_imu: str = "/odometry/imu"
    odometry: str = "/odometry"
    path: str = "/path"
    map_cloud: str = "/map_cloud"
    pose_start_frame: str = "/pose_start_frame"
    diagnostics: str = "/diagnostics"
    mission_start: str = "/mission/start"
    mission_stop: str = "/mission/stop"
    estop: str = "/estop"
    thrust_command: str = "/thrust_command"


class FrameNames(StrictModel):
    map: str = "map"
    odom: str = "odom"
    base: str = "base_link"
    lidar: str = "velodyne"
    imu: str = "imu_link"
    gnss: str = "gnss_link"
    start: str = "start"  # the mission's start frame S, the frame of /pose_start_frame


class ExtrinsicsParams(StrictModel):
    """Sensor mounts in base_link as [x, y, z (m), roll, pitch, yaw (rad)] (yaw-pitch-roll, REP-103).

    With ``from_tf_static`` the node takes them from /tf_static instead (what a replayed bag or a robot
    description publishes) and estimates nothing until base_link -> lidar and -> imu have arrived."""

    from_tf_static: bool = False
    lidar: XyzRpy = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    imu: XyzRpy = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    gnss: XyzRpy = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)

    @field_validator("lidar", "imu", "gnss")
    @classmethod
    def _finite(cls, value: XyzRpy) -> XyzRpy:
        if not all(math.isfinite(v) for v in value):
            raise ValueError("every value must be finite")
        return value


class DriverParams(StrictModel):
    """The drivers' own path: VLP-16 over UDP, 3DM-GX5 (MIP) and ZED-F9P (UBX) over serial ports.
    ``*_configure`` false reads a stream already set up (a unit configured once, or a test's feeder)."""

    vlp16_host: str = "127.0.0.1"
    vlp16_port: int = Field(2368, ge=0, le=65535)
    imu_device: str = ""
    imu_baud: int = Field(921600, gt=0)
    imu_configure: bool = True
    imu_rate_hz: float = Field(200.0, gt=0.0, le=1000.0)
    gnss_device: str = ""
    gnss_baud: int = Field(460800, gt=0)
    gnss_configure: bool = True
    gnss_rate_hz: float = Field(5.0, gt=0.0, le=25.0)


class RateParams(StrictModel):
    diagnostics_hz: float = Field(1.0, gt=0.0, le=50.0)
    map_cloud_hz: float = Field(0.2, gt=0.0, le=10.0)
    path_hz: float = Field(1.0, gt=0.0, le=50.0)
    imu_odometry_every: int = Field(1, ge=1)  # publish /odometry/imu every n-th IMU sample


class TimeoutParams(StrictModel):
    """How long an input may stay silent before it counts as lost (diagnostics, thrusters to neutral)."""

    imu_s: float = Field(0.2, gt=0.0)
    lidar_s: float = Field(0.5, gt=0.0)
    gnss_s: float = Field(3.0, gt=0.0)
    pose_s: float = Field(0.3, gt=0.0)  # the pose the controller steers on is older than this: neutral


class MissionParams(StrictModel):
    """A waypoint mission in S: a built-in name or a YAML file ('' for none: the node only estimates)."""

    mission: str = ""
    boat_config: str = ""  # controller gains and thruster geometry; '' is the reference boat
    sway_suppression: bool = True
    path_following: bool = True


class ThrusterParams(StrictModel):
    device: str = ""  # the M5Stack's serial port; '' runs without thrusters (commands are only published)
    baud: int = Field(115200, gt=0)


class NodeParams(StrictModel):
    input: Literal["ros", "drivers"] = "ros"
    lidar: Literal["points", "packets"] = "points"  # which LiDAR topic the ROS input subscribes
    estimator_config: str = ""  # an EstimatorConfig YAML; '' is the built-in configuration
    use_gnss: bool = True
    sensor_queue_depth: int = Field(100, ge=1, le=10000)  # history kept per sensor subscription
    topics: TopicNames = TopicNames()
    frames: FrameNames = FrameNames()
    extrinsics: ExtrinsicsParams = ExtrinsicsParams()
    drivers: DriverParams = DriverParams()
    rates: RateParams = RateParams()
    timeouts: TimeoutParams = TimeoutParams()
    mission: MissionParams = MissionParams()
    thrusters: ThrusterParams = ThrusterParams()


def nest(flat: Mapping[str, ParameterValue]) -> dict[str, Any]:
    """``{"a.b": 1}`` -> ``{"a": {"b": 1}}``; a name that is both a value and a group is an error."""
    out: dict[str, Any] = {}
    for name, value in flat.items():
        *groups, leaf = name.split(".")
        node = out
        for group in groups:
            child = node.setdefault(group, {})
            if not isinstance(child, dict):
                raise ConfigError(f"parameter '{name}': '{group}' is already a value, not a group")
            node = child
        if isinstance(node.get(leaf), dict):
            raise ConfigError(f"parameter '{name}' is a group of parameters, not a value")
        node[leaf] = value
    return out


def params_from_mapping(flat: Mapping[str, ParameterValue], source: str) -> NodeParams:
    return validate_mapping(NodeParams, nest(flat), source)


def load_node_params(path: Path, node_name: str = NODE_NAME) -> tuple[NodeParams, dict[str, ParameterValue]]:
    """The validated parameters and the flat mapping they came from (which the backend is given)."""
    flat = load_parameter_file(path, node_name)
    return params_from_mapping(flat, str(path)), flat


def xyz_rpy_matrix(value: XyzRpy) -> np.ndarray:
    """4x4 T_parent_child of [x, y, z, roll, pitch, yaw]: R = Rz(yaw) Ry(pitch) Rx(roll)."""
    x, y, z, roll, pitch, yaw = value
    cr, sr, cp, sp, cy, sy = (math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch),
                              math.cos(yaw), math.sin(yaw))  # fmt: skip
    T = np.eye(4)
    T[:3, :3] = [
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ]
    T[:3, 3] = (x, y, z)
    return T
