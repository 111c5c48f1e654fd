"""What the node publishes about the pose: odometry at IMU and scan rate, the path, TF, the map, the pose in S.

Frames (REP-105): ``odom`` is the estimator's frame L and ``odom -> base_link`` its pose, at IMU rate (the
latest optimized state carried through the IMU samples since). ``map -> odom`` is T_ENU_L once GNSS has
aligned L to east-north-up at the estimator's datum, and the identity before that or without GNSS (then
``map`` and ``odom`` coincide). The estimator keeps no separate drift-only chain, so corrections of the
latest state (a loop closure, GNSS) show in ``odom -> base_link`` as small steps rather than in ``map ->
odom`` alone; see the report of issue 7 for the estimator change that would move them.
"""

from __future__ import annotations

import math
from collections import deque
from typing import Any

import numpy as np

from pierlio.drivers.types import OdometrySample, PointCloud
from pierlio.lio.estimator_types import Extrinsics
from pierlio.node.params import NodeParams
from pierlio.recordings.convert import make_header, odometry_to_msg
from pierlio.recordings.pointcloud2 import cloud_to_msg
from pierlio.recordings.tf import quat_wxyz_from_rotation, tf_static_to_msg
from pierlio.recordings.typestore import ODOMETRY, POINTCLOUD2, TF_MESSAGE
from pierlio.ros.interface import DEFAULT_QOS, TF_QOS, TF_STATIC_QOS, TF_STATIC_TOPIC, TF_TOPIC, Backend

FloatArray = np.ndarray
PATH = "nav_msgs/msg/Path"
POSE_STAMPED = "geometry_msgs/msg/PoseStamped"
MAX_PATH_POSES = 20_000  # about half an hour of scans; older poses leave the published path


def _triple(v: Any) -> tuple[float, float, float]:
    a = np.asarray(v, dtype=np.float64).reshape(3)
    return (float(a[0]), float(a[1]), float(a[2]))


def odometry_sample(
    t_ns: int, T_L_B: FloatArray, v_L: FloatArray, omega_B: FloatArray, frame: str, child: str
) -> OdometrySample:
    """The pose of ``child`` in ``frame`` with the twist in the child frame, as nav_msgs/Odometry defines it."""
    R = np.asarray(T_L_B[:3, :3])
    return OdometrySample(
        stamp_ns=int(t_ns),
        position_m=_triple(T_L_B[:3, 3]),
        quat_wxyz=quat_wxyz_from_rotation(R),
        linear_velocity_body_m_s=_triple(R.T @ np.asarray(v_L, dtype=np.float64)),
        angular_velocity_body_rad_s=_triple(omega_B),
        frame_id=frame,
        child_frame_id=child,
    )


def yaw_quat_wxyz(yaw_rad: float) -> tuple[float, float, float, float]:
    return (math.cos(yaw_rad / 2.0), 0.0, 0.0, math.sin(yaw_rad / 2.0))


class PoseOutputs:
    """Publishers of the pose products: ``publish_imu_rate`` and ``publish_pose_start`` from the thread that
    received the IMU sample, the others from the estimator's thread (each publisher has one publishing thread)."""

    def __init__(self, backend: Backend, params: NodeParams) -> None:
        self._b = backend
        self._store = backend.store
        self._frames = params.frames
        t = params.topics
        self.odom_imu = backend.publisher(t.odometry_imu, ODOMETRY, DEFAULT_QOS)
        self.odom = backend.publisher(t.odometry, ODOMETRY, DEFAULT_QOS)
        self.path_pub = backend.publisher(t.path, PATH, DEFAULT_QOS)
        self.tf = backend.publisher(TF_TOPIC, TF_MESSAGE, TF_QOS)
        self.tf_static = backend.publisher(TF_STATIC_TOPIC, TF_MESSAGE, TF_STATIC_QOS)
        self.map_cloud = backend.publisher(t.map_cloud, POINTCLOUD2, DEFAULT_QOS)
        self.pose_S = backend.publisher(t.pose_start_frame, POSE_STAMPED, DEFAULT_QOS)
        self.T_map_odom = np.eye(4)
        self._path: deque[Any] = deque(maxlen=MAX_PATH_POSES)
        self.published = {"odometry_imu": 0, "odometry": 0, "path": 0, "map_cloud": 0, "pose_start_frame": 0}

    def publish_static(self, ex: Extrinsics, stamp_ns: int) -> None:
        """base_link -> each sensor, once (transient local: late joiners get it)."""
        f = self._frames
        antenna = np.eye(4)
        antenna[:3, 3] = ex.p_B_antenna
        items = [(f.base, f.lidar, ex.T_B_lidar), (f.base, f.imu, ex.T_B_imu), (f.base, f.gnss, antenna)]
        self.tf_static.publish(tf_static_to_msg(stamp_ns, items, self._store))

    def publish_imu_rate(self, t_ns: int, T_L_B: FloatArray, v_L: FloatArray, omega_B: FloatArray) -> None:
        f = self._frames
        sample = odometry_sample(t_ns, T_L_B, v_L, omega_B, f.odom, f.base)
        self.odom_imu.publish(odometry_to_msg(sample, self._store))
        items = [(f.map, f.odom, self.T_map_odom), (f.odom, f.base, T_L_B)]
        self.tf.publish(tf_static_to_msg(t_ns, items, self._store))
        self.published["odometry_imu"] += 1

    def publish_scan_rate(self, t_ns: int, T_L_B: FloatArray, v_L: FloatArray, omega_B: FloatArray) -> None:
        f = self._frames
        sample = odometry_sample(t_ns, T_L_B, v_L, omega_B, f.odom, f.base)
        msg = odometry_to_msg(sample, self._store)
        self.odom.publish(msg)
        self._path.append(self._store.types[POSE_STAMPED](header=msg.header, pose=msg.pose.pose))
        self.published["odometry"] += 1

    def set_map_alignment(self, T_ENU_L: FloatArray | None) -> None:
        self.T_map_odom = np.eye(4) if T_ENU_L is None else np.asarray(T_ENU_L, dtype=np.float64)

    def publish_path(self, stamp_ns: int) -> None:
        if not self._path:
            return
        header = make_header(stamp_ns, self._frames.odom, self._store)
        self.path_pub.publish(self._store.types[PATH](header=header, poses=list(self._path)))
        self.published["path"] += 1

    def publish_map(self, stamp_ns: int, points_L: FloatArray) -> None:
        """The map's points in odom (x, y, z only; the other PointCloud2 fields are zero)."""
        pts = np.asarray(points_L, dtype=np.float64).reshape(-1, 3)
        n = pts.shape[0]
        cloud = PointCloud(stamp_ns, pts, np.zeros(n, np.uint8), np.zeros(n, np.uint16),
                           np.full(n, stamp_ns, np.int64), np.zeros(n, np.uint8))  # fmt: skip
        self.map_cloud.publish(cloud_to_msg(cloud, self._frames.odom, self._store))
        self.published["map_cloud"] += 1

    def publish_pose_start(self, t_ns: int, pose_S: FloatArray, z_m: float) -> None:
        """The planar pose [x, y, yaw] in the mission's start frame S (height carried from L)."""
        t = self._store.types
        w, x, y, z = yaw_quat_wxyz(float(pose_S[2]))
        pose = t["geometry_msgs/msg/Pose"](
            position=t["geometry_msgs/msg/Point"](x=float(pose_S[0]), y=float(pose_S[1]), z=float(z_m)),
            orientation=t["geometry_msgs/msg/Quaternion"](x=x, y=y, z=z, w=w),
        )
        header = make_header(t_ns, self._frames.start, self._store)
        self.pose_S.publish(t[POSE_STAMPED](header=header, pose=pose))
        self.published["pose_start_frame"] += 1
