"""From decoded MIP records to the project's ImuSample: SI units, REP-103 body frame, integer-ns stamps.

The 3DM-GX5 sensor frame is x forward, y right, z down (FRD) and its attitude outputs are relative to NED.
REP-103 wants x forward, y left, z up (FLU) relative to ENU, so vectors get (x, -y, -z) and the attitude
becomes q_ENU_FLU = q_ENU_NED * q_NED_FRD * q_FRD_FLU. We take the device quaternion to be q_NED_FRD
(Hamilton, scalar first: it rotates sensor-frame vectors into NED), the usual aerospace reading.
"""

from __future__ import annotations

import math

import numpy as np

from pierlio.drivers.mip.fields import (
    CompQuaternion,
    FilterQuaternion,
    GpsTimestamp,
    MipRecord,
    ReferenceTime,
    ScaledAccel,
    ScaledGyro,
    first_of,
)
from pierlio.drivers.types import ImuSample

STANDARD_GRAVITY_M_S2 = 9.80665  # the g the device scales accelerations by
GPS_WEEK_NS = 7 * 86_400 * 1_000_000_000

_FRD_TO_FLU = np.array([1.0, -1.0, -1.0])
_HALF_SQRT2 = math.sqrt(0.5)
_Q_ENU_NED = np.array([0.0, _HALF_SQRT2, _HALF_SQRT2, 0.0])  # swaps x/y, flips z
_Q_FRD_FLU = np.array([0.0, 1.0, 0.0, 0.0])  # 180 degrees about x


def quat_multiply_wxyz(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product a*b, scalar first."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return np.array(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ]
    )


def quat_ned_frd_to_enu_flu(
    quat_wxyz: tuple[float, float, float, float],
) -> tuple[float, float, float, float]:
    """Re-express a device attitude (sensor FRD in NED) as a REP-103 one (body FLU in ENU), w >= 0."""
    q = quat_multiply_wxyz(quat_multiply_wxyz(_Q_ENU_NED, np.asarray(quat_wxyz, dtype=float)), _Q_FRD_FLU)
    q = q / np.linalg.norm(q)
    if q[0] < 0.0:
        q = -q  # q and -q are the same rotation; keep a canonical sign
    return (float(q[0]), float(q[1]), float(q[2]), float(q[3]))


def frd_to_flu(xyz: tuple[float, float, float], scale: float = 1.0) -> tuple[float, float, float]:
    v = np.asarray(xyz, dtype=float) * _FRD_TO_FLU * scale
    return (float(v[0]), float(v[1]), float(v[2]))


def record_stamp_ns(record: MipRecord) -> int | None:
    """The device's own time of a record: the reference clock (0xD5) if present, else GPS time (0x12)."""
    ref = first_of(record, ReferenceTime)
    if ref is not None:
        return ref.stamp_ns
    gps = first_of(record, GpsTimestamp)
    if gps is not None and gps.valid_flags != 0:
        return gps.week * GPS_WEEK_NS + round(gps.tow_s * 1e9)
    return None


def to_imu_sample(record: MipRecord, fallback_stamp_ns: int | None = None) -> ImuSample | None:
    """An ImuSample from a record with both scaled accel and gyro; None if either (or a stamp) is missing.

    ``fallback_stamp_ns`` (e.g. the host's receive time) is used only when the packet carries no time.
    """
    accel = first_of(record, ScaledAccel)
    gyro = first_of(record, ScaledGyro)
    stamp = record_stamp_ns(record)
    if stamp is None:
        stamp = fallback_stamp_ns
    if accel is None or gyro is None or stamp is None:
        return None
    attitude = first_of(record, CompQuaternion) or first_of(record, FilterQuaternion)
    quat = quat_ned_frd_to_enu_flu(attitude.quat_wxyz) if attitude is not None else None
    return ImuSample(
        stamp_ns=stamp,
        angular_velocity_rad_s=frd_to_flu(gyro.xyz_rad_s),
        linear_acceleration_m_s2=frd_to_flu(accel.xyz_g, STANDARD_GRAVITY_M_S2),
        quat_wxyz=quat,
    )
