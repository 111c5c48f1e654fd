"""ROS messages (rosbags dataclasses) <-> the measurement records of ``pierlio.drivers.types``.

Readers take any message with the right fields, so ROS1 messages (whose Header also has ``seq``) and
messages deserialized from a bag's own definitions work alike. Writers build messages of a given type store
(the project's ROS 2 store by default). Point clouds live in ``pointcloud2.py``; transforms in ``tf.py``.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from typing import Any

import numpy as np
import numpy.typing as npt
from rosbags.typesys.store import Typestore

from pierlio.core.errors import RecordingError
from pierlio.drivers.types import FixQuality, GnssFix, ImuSample, OdometrySample
from pierlio.drivers.vlp16.packet import PACKET_SIZE, Datagram
from pierlio.recordings.typestore import (
    IMU,
    NAVSATFIX,
    ODOMETRY,
    STRING,
    UINT8_ARRAY,
    VELODYNE_PACKET,
    VELODYNE_SCAN,
    ros2_typestore,
)

NS_PER_S = 1_000_000_000
_INT32_MAX = 2**31 - 1

# NavSatFix cannot say float from fixed: both are GBAS. A fixed ambiguity solution reports centimetres,
# a float one decimetres, so the reported horizontal sigma decides (u-blox: fixed ~0.01-0.02 m).
RTK_FIXED_MAX_SIGMA_M = 0.05

# sensor_msgs/NavSatStatus and NavSatFix constants (not read from a store: ROS1 stores lack some).
STATUS_UNKNOWN, STATUS_NO_FIX, STATUS_FIX, STATUS_SBAS_FIX, STATUS_GBAS_FIX = -2, -1, 0, 1, 2
COVARIANCE_TYPE_UNKNOWN, COVARIANCE_TYPE_KNOWN = 0, 3
_STATUS_OF_QUALITY = {
    FixQuality.NO_FIX: STATUS_NO_FIX,
    FixQuality.SINGLE: STATUS_FIX,
    FixQuality.DGNSS: STATUS_SBAS_FIX,
    FixQuality.RTK_FLOAT: STATUS_GBAS_FIX,
    FixQuality.RTK_FIXED: STATUS_GBAS_FIX,
}

Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]


# -- time and header ------------------------------------------------------------------------------------


def stamp_to_ns(stamp: Any) -> int:
    """``builtin_interfaces/Time`` (ROS 2, or rosbags' form of ROS1 ``time``) to integer nanoseconds."""
    return int(stamp.sec) * NS_PER_S + int(stamp.nanosec)


def ns_to_stamp(stamp_ns: int, store: Typestore | None = None) -> Any:
    """Integer nanoseconds to ``builtin_interfaces/Time``; refuses what an int32 of seconds cannot hold."""
    sec, nanosec = divmod(int(stamp_ns), NS_PER_S)
    if not -_INT32_MAX - 1 <= sec <= _INT32_MAX:
        raise RecordingError(f"stamp {stamp_ns} ns does not fit a ROS time (int32 seconds)")
    return _store(store).types["builtin_interfaces/msg/Time"](sec=sec, nanosec=nanosec)


def make_header(stamp_ns: int, frame_id: str, store: Typestore | None = None) -> Any:
    """A ``std_msgs/Header``; in a ROS1 store it also gets ``seq`` (0: rosbag1 recorders fill it)."""
    s = _store(store)
    header_type = s.types["std_msgs/msg/Header"]
    extra = {"seq": 0} if any(name == "seq" for name, _ in s.fielddefs["std_msgs/msg/Header"][1]) else {}
    return header_type(stamp=ns_to_stamp(stamp_ns, s), frame_id=frame_id, **extra)


def _store(store: Typestore | None) -> Typestore:
    return store if store is not None else ros2_typestore()


def _vec3(v: Any) -> Vec3:
    return (float(v.x), float(v.y), float(v.z))


def _quat_xyzw_to_wxyz(q: Any) -> Quat:
    return (float(q.w), float(q.x), float(q.y), float(q.z))


def _vector3(store: Typestore, v: Sequence[float]) -> Any:
    return store.types["geometry_msgs/msg/Vector3"](x=float(v[0]), y=float(v[1]), z=float(v[2]))


def _quaternion(store: Typestore, quat_wxyz: Sequence[float]) -> Any:
    w, x, y, z = (float(c) for c in quat_wxyz)
    return store.types["geometry_msgs/msg/Quaternion"](x=x, y=y, z=z, w=w)


# -- sensor_msgs/Imu -----------------------------------------------------------------------------------


def imu_to_msg(sample: ImuSample, frame_id: str, store: Typestore | None = None) -> Any:
    """``sensor_msgs/Imu``; no orientation is written as REP-145 says: covariance[0] = -1."""
    s = _store(store)
    orientation_cov = np.zeros(9)
    if sample.quat_wxyz is None:
        orientation_cov[0] = -1.0
        orientation = _quaternion(s, (0.0, 0.0, 0.0, 0.0))
    else:
        orientation = _quaternion(s, sample.quat_wxyz)
    return s.types[IMU](
        header=make_header(sample.stamp_ns, frame_id, s),
        orientation=orientation,
        orientation_covariance=orientation_cov,
        angular_velocity=_vector3(s, sample.angular_velocity_rad_s),
        angular_velocity_covariance=np.zeros(9),
        linear_acceleration=_vector3(s, sample.linear_acceleration_m_s2),
        linear_acceleration_covariance=np.zeros(9),
    )


def imu_from_msg(msg: Any) -> ImuSample:
    """An ImuSample; an all-zero quaternion or orientation_covariance[0] == -1 means no orientation."""
    q = msg.orientation
    no_orientation = float(msg.orientation_covariance[0]) == -1.0 or (q.x == q.y == q.z == q.w == 0.0)
    return ImuSample(
        stamp_ns=stamp_to_ns(msg.header.stamp),
        angular_velocity_rad_s=_vec3(msg.angular_velocity),
        linear_acceleration_m_s2=_vec3(msg.linear_acceleration),
        quat_wxyz=None if no_orientation else _quat_xyzw_to_wxyz(q),
    )


# -- sensor_msgs/NavSatFix -----------------------------------------------------------------------------


def horizontal_sigma_m(fix: GnssFix) -> float | None:
    """The fix's 1-sigma horizontal accuracy: the receiver's hAcc when known, else the RMS of the east and
    north standard deviations of its covariance (equal to hAcc for drivers that write diag(h^2, h^2, v^2));
    None when neither is known."""
    if fix.h_acc_m is not None and math.isfinite(fix.h_acc_m):
        return fix.h_acc_m
    east, north = fix.cov_enu_m2[0][0], fix.cov_enu_m2[1][1]
    if math.isfinite(east) and math.isfinite(north) and east >= 0 and north >= 0:
        return math.sqrt((east + north) / 2.0)
    return None


def _covariance_known(cov: npt.NDArray[np.float64]) -> bool:
    return bool(np.all(np.isfinite(cov)) and np.any(cov != 0.0))


def gnss_to_msg(fix: GnssFix, frame_id: str, store: Typestore | None = None) -> Any:
    """``sensor_msgs/NavSatFix``: status from the quality (RTK float and fixed are both GBAS), the ENU
    covariance as KNOWN when it is finite and not all zero, else zeros and UNKNOWN. NO_FIX is written too
    (lat/lon may be NaN) so that dropouts stay visible in the bag."""
    s = _store(store)
    cov = np.asarray(fix.cov_enu_m2, dtype=np.float64).reshape(9)
    known = _covariance_known(cov)
    status = s.types["sensor_msgs/msg/NavSatStatus"](status=_STATUS_OF_QUALITY[fix.quality], service=0)
    return s.types[NAVSATFIX](
        header=make_header(fix.stamp_ns, frame_id, s),
        status=status,
        latitude=float(fix.lat_deg),
        longitude=float(fix.lon_deg),
        altitude=float(fix.height_m),
        position_covariance=cov if known else np.zeros(9),
        position_covariance_type=COVARIANCE_TYPE_KNOWN if known else COVARIANCE_TYPE_UNKNOWN,
    )


def gnss_from_msg(msg: Any) -> GnssFix:
    """A GnssFix from NavSatFix. What the message cannot carry is marked unknown: ``h_acc_m``, ``v_acc_m``
    and ``time_utc_ns`` are None, ``num_sv`` is 0, and an UNKNOWN covariance becomes NaN. GBAS is
    RTK_FIXED when the horizontal sigma is at most ``RTK_FIXED_MAX_SIGMA_M``, else RTK_FLOAT."""
    if int(msg.position_covariance_type) == COVARIANCE_TYPE_UNKNOWN:
        cov = np.full((3, 3), np.nan)
    else:
        cov = np.asarray(msg.position_covariance, dtype=np.float64).reshape(3, 3)
    cov_enu = (
        (float(cov[0, 0]), float(cov[0, 1]), float(cov[0, 2])),
        (float(cov[1, 0]), float(cov[1, 1]), float(cov[1, 2])),
        (float(cov[2, 0]), float(cov[2, 1]), float(cov[2, 2])),
    )
    fix = GnssFix(
        stamp_ns=stamp_to_ns(msg.header.stamp),
        lat_deg=float(msg.latitude),
        lon_deg=float(msg.longitude),
        height_m=float(msg.altitude),
        quality=FixQuality.NO_FIX,
        num_sv=0,
        cov_enu_m2=cov_enu,
    )
    return _with_quality(fix, int(msg.status.status))


def _with_quality(fix: GnssFix, status: int) -> GnssFix:
    if status in (STATUS_NO_FIX, STATUS_UNKNOWN):
        return fix
    if status == STATUS_FIX:
        quality = FixQuality.SINGLE
    elif status == STATUS_SBAS_FIX:
        quality = FixQuality.DGNSS
    elif status == STATUS_GBAS_FIX:
        sigma = horizontal_sigma_m(fix)
        fixed = sigma is not None and sigma <= RTK_FIXED_MAX_SIGMA_M
        quality = FixQuality.RTK_FIXED if fixed else FixQuality.RTK_FLOAT
    else:
        raise RecordingError(f"NavSatFix status {status} is not a NavSatStatus value (-2..2)")
    return dataclasses.replace(fix, quality=quality)


# -- nav_msgs/Odometry ---------------------------------------------------------------------------------


def _covariance36(values: tuple[float, ...] | None, what: str) -> npt.NDArray[np.float64]:
    if values is None:
        return np.zeros(36)
    array = np.asarray(values, dtype=np.float64)
    if array.shape != (36,):
        raise RecordingError(f"odometry {what} covariance has {array.size} values, not 36 (6x6 row-major)")
    return array


def odometry_to_msg(sample: OdometrySample, store: Typestore | None = None) -> Any:
    """``nav_msgs/Odometry`` with the sample's frame ids; a covariance of None is written as zeros."""
    s = _store(store)
    t = s.types
    pose = t["geometry_msgs/msg/Pose"](
        position=t["geometry_msgs/msg/Point"](
            x=float(sample.position_m[0]), y=float(sample.position_m[1]), z=float(sample.position_m[2])
        ),
        orientation=_quaternion(s, sample.quat_wxyz),
    )
    twist = t["geometry_msgs/msg/Twist"](
        linear=_vector3(s, sample.linear_velocity_body_m_s), angular=_vector3(s, sample.angular_velocity_body_rad_s)
    )
    return t[ODOMETRY](
        header=make_header(sample.stamp_ns, sample.frame_id, s),
        child_frame_id=sample.child_frame_id,
        pose=t["geometry_msgs/msg/PoseWithCovariance"](
            pose=pose, covariance=_covariance36(sample.pose_covariance, "pose")
        ),
        twist=t["geometry_msgs/msg/TwistWithCovariance"](
            twist=twist, covariance=_covariance36(sample.twist_covariance, "twist")
        ),
    )


def _optional_covariance(values: Any) -> tuple[float, ...] | None:
    array = np.asarray(values, dtype=np.float64)
    return None if not np.any(array) else tuple(float(v) for v in array)


def odometry_from_msg(msg: Any) -> OdometrySample:
    """An OdometrySample; an all-zero covariance (ROS: unknown) becomes None."""
    pose, twist = msg.pose.pose, msg.twist.twist
    return OdometrySample(
        stamp_ns=stamp_to_ns(msg.header.stamp),
        position_m=_vec3(pose.position),
        quat_wxyz=_quat_xyzw_to_wxyz(pose.orientation),
        linear_velocity_body_m_s=_vec3(twist.linear),
        angular_velocity_body_rad_s=_vec3(twist.angular),
        frame_id=str(msg.header.frame_id),
        child_frame_id=str(msg.child_frame_id),
        pose_covariance=_optional_covariance(msg.pose.covariance),
        twist_covariance=_optional_covariance(msg.twist.covariance),
    )


# -- velodyne_msgs/VelodyneScan ------------------------------------------------------------------------


def packets_to_msg(
    header_stamp_ns: int,
    packets: npt.NDArray[np.uint8],
    packet_stamps_ns: npt.ArrayLike,
    frame_id: str,
    store: Typestore | None = None,
) -> Any:
    """``velodyne_msgs/VelodyneScan`` from an (n, 1206) uint8 array and one stamp per packet."""
    s = _store(store)
    raw = np.asarray(packets)
    stamps = np.asarray(packet_stamps_ns, dtype=np.int64).reshape(-1)
    if raw.dtype != np.uint8 or raw.ndim != 2 or raw.shape[1] != PACKET_SIZE:
        raise RecordingError(f"packets must be an (n, {PACKET_SIZE}) uint8 array, not {raw.dtype} {raw.shape}")
    if stamps.shape[0] != raw.shape[0]:
        raise RecordingError(f"{raw.shape[0]} packets but {stamps.shape[0]} packet stamps")
    packet_type = s.types[VELODYNE_PACKET]
    # One small object per packet (76 per sweep), not per point; each row is a view, serialized by memcpy.
    items = [packet_type(stamp=ns_to_stamp(int(t), s), data=row) for t, row in zip(stamps, raw, strict=True)]
    return s.types[VELODYNE_SCAN](header=make_header(header_stamp_ns, frame_id, s), packets=items)


def packets_from_msg(msg: Any) -> tuple[npt.NDArray[np.uint8], npt.NDArray[np.int64]]:
    """(n, 1206) uint8 payloads and (n,) int64 packet stamps of a VelodyneScan."""
    if not msg.packets:
        return np.empty((0, PACKET_SIZE), np.uint8), np.empty(0, np.int64)
    raw = np.stack([np.asarray(p.data, dtype=np.uint8) for p in msg.packets])
    if raw.shape[1] != PACKET_SIZE:
        raise RecordingError(f"VelodynePacket data has {raw.shape[1]} bytes, not {PACKET_SIZE}")
    stamps = np.array([stamp_to_ns(p.stamp) for p in msg.packets], dtype=np.int64)
    return raw, stamps


def datagrams_from_msg(msg: Any) -> list[Datagram]:
    """The packets of a VelodyneScan as the driver's Datagrams (packet stamp, 1206-byte payload)."""
    raw, stamps = packets_from_msg(msg)
    return [Datagram(int(t), row.tobytes()) for t, row in zip(stamps, raw, strict=True)]


# -- std_msgs: raw bytes and text ----------------------------------------------------------------------


def bytes_to_msg(data: bytes, store: Typestore | None = None) -> Any:
    """``std_msgs/UInt8MultiArray`` holding ``data`` (one receiver burst), with an empty layout."""
    s = _store(store)
    layout = s.types["std_msgs/msg/MultiArrayLayout"](dim=[], data_offset=0)
    return s.types[UINT8_ARRAY](layout=layout, data=np.frombuffer(bytes(data), dtype=np.uint8))


def bytes_from_msg(msg: Any) -> bytes:
    return np.asarray(msg.data, dtype=np.uint8).tobytes()


def string_to_msg(text: str, store: Typestore | None = None) -> Any:
    return _store(store).types[STRING](data=text)


def string_from_msg(msg: Any) -> str:
    return str(msg.data)
