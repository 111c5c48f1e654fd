"""Static transforms <-> ``tf2_msgs/TFMessage``, and the rotation/quaternion conversions they need.

A transform is given as (parent, child, T_parent_child): the 4x4 pose of the child frame in the parent
frame, as ``geometry_msgs/TransformStamped`` carries it (header.frame_id = parent, child_frame_id = child).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt
from rosbags.typesys.store import Typestore

from pierlio.core.errors import RecordingError
from pierlio.drivers.types import OdometrySample
from pierlio.recordings.convert import make_header, stamp_to_ns
from pierlio.recordings.typestore import TF_MESSAGE, ros2_typestore

FloatArray = npt.NDArray[np.float64]
_RIGID_TOL = 1e-6


@dataclass(frozen=True, slots=True)
class StampedTransform:
    """One transform read back from a TFMessage."""

    stamp_ns: int
    parent: str
    child: str
    T_parent_child: FloatArray


def quat_wxyz_from_rotation(R: FloatArray) -> tuple[float, float, float, float]:
    """Unit quaternion (w >= 0) of a rotation matrix; the largest-diagonal branch keeps it well conditioned."""
    m = np.asarray(R, dtype=np.float64)
    trace = float(np.trace(m))
    if trace > 0.0:
        s = 2.0 * np.sqrt(trace + 1.0)
        q = np.array([0.25 * s, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s])
    else:
        i = int(np.argmax(np.diag(m)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * np.sqrt(1.0 + m[i, i] - m[j, j] - m[k, k])
        q = np.empty(4)
        q[0] = (m[k, j] - m[j, k]) / s
        q[1 + i] = 0.25 * s
        q[1 + j] = (m[j, i] + m[i, j]) / s
        q[1 + k] = (m[k, i] + m[i, k]) / s
    q /= np.linalg.norm(q)
    if q[0] < 0:
        q = -q
    return (float(q[0]), float(q[1]), float(q[2]), float(q[3]))


def rotation_from_quat_wxyz(quat_wxyz: Sequence[float]) -> FloatArray:
    """Rotation matrix of a quaternion (normalised first; a zero quaternion is an error)."""
    q = np.asarray(quat_wxyz, dtype=np.float64)
    norm = float(np.linalg.norm(q))
    if not np.isfinite(norm) or norm < 1e-9:
        raise RecordingError(f"quaternion {tuple(q)} has no rotation (zero or not finite)")
    w, x, y, z = q / norm
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def _check_rigid(T: FloatArray, name: str) -> None:
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        raise RecordingError(f"transform {name} must be a finite 4x4 matrix, not shape {T.shape}")
    R = T[:3, :3]
    rigid = np.allclose(T[3], [0.0, 0.0, 0.0, 1.0]) and np.allclose(R @ R.T, np.eye(3), atol=_RIGID_TOL)
    if not rigid or np.linalg.det(R) <= 0:
        raise RecordingError(f"transform {name} is not a rigid transform (rotation not orthonormal or bad last row)")


def tf_static_to_msg(
    stamp_ns: int, transforms: Sequence[tuple[str, str, npt.ArrayLike]], store: Typestore | None = None
) -> Any:
    """``tf2_msgs/TFMessage`` of (parent, child, T_parent_child) transforms, all stamped ``stamp_ns``."""
    s = store if store is not None else ros2_typestore()
    t = s.types
    items = []
    for parent, child, matrix in transforms:
        T = np.asarray(matrix, dtype=np.float64)
        _check_rigid(T, f"{parent} -> {child}")
        w, x, y, z = quat_wxyz_from_rotation(T[:3, :3])
        transform = t["geometry_msgs/msg/Transform"](
            translation=t["geometry_msgs/msg/Vector3"](x=float(T[0, 3]), y=float(T[1, 3]), z=float(T[2, 3])),
            rotation=t["geometry_msgs/msg/Quaternion"](x=x, y=y, z=z, w=w),
        )
        items.append(
            t["geometry_msgs/msg/TransformStamped"](
                header=make_header(stamp_ns, parent, s), child_frame_id=child, transform=transform
            )
        )
    return t[TF_MESSAGE](transforms=items)


def tf_from_msg(msg: Any) -> list[StampedTransform]:
    """Every transform of a TFMessage, as 4x4 matrices."""
    out = []
    for item in msg.transforms:
        tr, q = item.transform.translation, item.transform.rotation
        T = np.eye(4)
        T[:3, :3] = rotation_from_quat_wxyz((q.w, q.x, q.y, q.z))
        T[:3, 3] = (tr.x, tr.y, tr.z)
        out.append(StampedTransform(stamp_to_ns(item.header.stamp), str(item.header.frame_id), item.child_frame_id, T))
    return out


def odometry_pose(sample: OdometrySample) -> FloatArray:
    """(4, 4) T_frame_child of an odometry record (its pose; the twist is not part of it)."""
    T = np.eye(4)
    T[:3, :3] = rotation_from_quat_wxyz(sample.quat_wxyz)
    T[:3, 3] = sample.position_m
    return T
