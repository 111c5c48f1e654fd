"""Which topic carries what: the defaults of design section 3, each overridable (YAML or CLI)."""

from __future__ import annotations

from typing import Literal

from pydantic import field_validator

from pierlio.core.model import StrictModel
from pierlio.recordings.typestore import IMU, NAVSATFIX, ODOMETRY, POINTCLOUD2, STRING, UINT8_ARRAY, VELODYNE_SCAN

Kind = Literal["scan", "imu", "gnss", "truth"]
KINDS: tuple[Kind, ...] = ("scan", "imu", "gnss", "truth")


class Topics(StrictModel):
    """Topic names a reader looks for. ``points`` wins over ``packets`` when a bag has both (see source)."""

    points: str = "/velodyne_points"
    packets: str = "/velodyne_packets"
    imu: str = "/imu/data"
    gnss: str = "/gnss/fix"
    truth: str = "/ground_truth/odom"
    # Written by the simulator beside the measurements; read by `inspect` when present.
    ubx: str = "/gnss/ubx"
    scenario: str = "/sim/scenario"
    gnss_truth: str = "/sim/gnss_truth"

    @field_validator("*")
    @classmethod
    def _absolute(cls, value: str) -> str:
        # A bag stores fully qualified names: a name without the leading slash could never match.
        if not value.startswith("/") or len(value) < 2 or " " in value:
            raise ValueError(f"'{value}' is not an absolute ROS topic name such as /imu/data")
        return value

    def topic_and_type(self, role: str) -> tuple[str, str]:
        """The topic of a role (a field name: points, imu, ...) and the message type it must have."""
        return getattr(self, role), ROLE_TYPES[role]


ROLE_TYPES = {
    "points": POINTCLOUD2,
    "packets": VELODYNE_SCAN,
    "imu": IMU,
    "gnss": NAVSATFIX,
    "truth": ODOMETRY,
    "ubx": UINT8_ARRAY,
    "scenario": STRING,
    "gnss_truth": NAVSATFIX,
}
