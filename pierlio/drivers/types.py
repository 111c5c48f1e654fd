"""Measurement types: small immutable records with integer-nanosecond stamps and SI units.

Names carry their frames and conventions (``quat_wxyz``, ``angular_velocity_rad_s``) so that a reader never
has to guess. Arrays are numpy and are not copied on construction; treat them as read-only.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class ImuSample:
    """One IMU reading in the IMU's body frame (REP-103: x forward, y left, z up).

    ``linear_acceleration_m_s2`` is specific force (gravity included: +9.81 on z when level and still).
    ``quat_wxyz`` is the optional AHRS orientation of the body in a gravity-aligned frame.
    """

    stamp_ns: int
    angular_velocity_rad_s: tuple[float, float, float]
    linear_acceleration_m_s2: tuple[float, float, float]
    quat_wxyz: tuple[float, float, float, float] | None = None


class FixQuality(enum.IntEnum):
    """GNSS solution quality, ordered from worst to best."""

    NO_FIX = 0
    SINGLE = 1
    DGNSS = 2
    RTK_FLOAT = 3
    RTK_FIXED = 4


@dataclass(frozen=True, slots=True)
class GnssFix:
    """A receiver's position solution: WGS-84 geodetic, ellipsoidal height, covariance in metres^2 (ENU)."""

    stamp_ns: int
    lat_deg: float
    lon_deg: float
    height_m: float
    quality: FixQuality
    num_sv: int
    cov_enu_m2: tuple[tuple[float, float, float], tuple[float, float, float], tuple[float, float, float]]
    # The receiver's own 1-sigma accuracy estimates and its UTC time of the solution (None when the
    # receiver did not report them or did not trust its clock); stamp_ns may then be a host arrival time.
    h_acc_m: float | None = None
    v_acc_m: float | None = None
    time_utc_ns: int | None = None


@dataclass(frozen=True, slots=True)
class PointCloud:
    """One LiDAR sweep in the sensor frame: one row per point, each with its own time.

    ``time_ns`` is absolute per point (the start of the sweep is ``stamp_ns``); ``ring`` is the laser index
    ordered by elevation (0 = lowest); ``return_type`` follows the VLP-16 convention (0 strongest/single,
    1 last, 2 both in dual mode).
    """

    stamp_ns: int
    xyz_m: FloatArray
    intensity: npt.NDArray[np.uint8]
    ring: npt.NDArray[np.uint16]
    time_ns: npt.NDArray[np.int64]
    return_type: npt.NDArray[np.uint8]

    def __len__(self) -> int:
        return int(self.xyz_m.shape[0])


@dataclass(frozen=True, slots=True)
class OdometrySample:
    """A pose and twist, as ``nav_msgs/Odometry`` carries them (ground truth, or an estimator's output).

    The pose is the child frame (the boat's base) in ``frame_id``; the twist is expressed in the child frame,
    as ROS defines it. The covariances are optional (6x6 row-major, ROS order x y z rx ry rz).
    """

    stamp_ns: int
    position_m: tuple[float, float, float]
    quat_wxyz: tuple[float, float, float, float]
    linear_velocity_body_m_s: tuple[float, float, float]
    angular_velocity_body_rad_s: tuple[float, float, float]
    frame_id: str = "world"
    child_frame_id: str = "base_link"
    pose_covariance: tuple[float, ...] | None = None
    twist_covariance: tuple[float, ...] | None = None


@dataclass(frozen=True, slots=True)
class ThrustCommand:
    """Per-thruster forces in newtons, in the paper's numbering T1..T4 (left-front, left-rear,
    right-rear, right-front), positive along each thruster's +45 degree push direction."""

    stamp_ns: int
    forces_n: tuple[float, float, float, float]
