"""Per-point motion compensation of a sweep: every point moved to the sweep's reference instant.

A VLP-16 sweep takes 0.1 s, during which a boat on waves rolls and pitches by degrees; each point was
measured from the pose at its own time. Deskewing expresses every point in the base frame B at one
reference instant: p_B(ref) = T_L_B(ref)^-1 T_L_B(t_i) T_B_lidar p_i.

The reference instant is the sweep's END (its last point's time): the newest instant the sweep describes,
so the registered pose is as fresh as the data allows (IMU-rate odometry runs on from it with the least
latency) and propagation never has to run backwards from the previous scan's pose. With IMU propagation
the deskew error grows with velocity error times (ref - t_i), at most 0.1 s: 5 mm for 5 cm/s.

Modes, for the ablation benchmark: the IMU-propagated motion (``ImuTrajectory``, rotation and translation
per point), kiss-icp's constant velocity from the two previous poses, and none (the sweep taken as rigid).
"""

from __future__ import annotations

from typing import Literal, Protocol

import numpy as np
import numpy.typing as npt

from pierlio.core.errors import NavError
from pierlio.drivers.types import PointCloud
from pierlio.lio import kernels, so3

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]
DeskewMode = Literal["imu", "constant_velocity", "none"]


class PointMotion(Protocol):
    """What deskewing needs of a motion: points seen in B at their own instants, expressed in B at ref."""

    def move_points(self, time_ns: IntArray, points_B: FloatArray, ref_ns: int) -> FloatArray: ...


class ConstantVelocity:
    """kiss-icp's motion model: the body twist between two earlier poses, assumed to continue unchanged."""

    def __init__(self, T_L_B_a: FloatArray, t_a_ns: int, T_L_B_b: FloatArray, t_b_ns: int) -> None:
        if t_b_ns <= t_a_ns:
            raise NavError(f"constant velocity needs two poses in time order, got {t_a_ns} and {t_b_ns} ns")
        # Twist per second in B: T_b = T_a Exp(xi (t_b - t_a)), so T(ref)^-1 T(t) = Exp(xi (t - ref)).
        self.xi_per_s = so3.log_se3(so3.inverse(T_L_B_a) @ T_L_B_b) / ((t_b_ns - t_a_ns) / 1e9)

    def move_points(self, time_ns: IntArray, points_B: FloatArray, ref_ns: int) -> FloatArray:
        dt_s = (np.asarray(time_ns, dtype=np.int64) - ref_ns) / 1e9
        return so3.exp_se3_apply(dt_s[:, None] * self.xi_per_s[None, :], points_B)

    def predict(self, T_L_B_b: FloatArray, t_b_ns: int, t_ns: int) -> FloatArray:
        """(4, 4) the pose at ``t_ns`` continuing the twist from ``T_L_B_b`` (kiss-icp's initial guess)."""
        return np.asarray(T_L_B_b @ so3.exp_se3(self.xi_per_s * ((t_ns - t_b_ns) / 1e9)), dtype=np.float64)


def reference_time_ns(cloud: PointCloud) -> int:
    """The instant a deskewed sweep describes: its last point's time (the sweep stamp when it is empty)."""
    return int(cloud.time_ns.max()) if len(cloud) else int(cloud.stamp_ns)


def crop(cloud: PointCloud, min_range_m: float, max_range_m: float) -> PointCloud:
    """The sweep without non-finite points and without points outside [min, max] range from the sensor
    (the minimum removes the boat's own mast and crew; the maximum, far sparse returns)."""
    keep, xyz = kernels.within_range(np.ascontiguousarray(cloud.xyz_m), min_range_m, max_range_m)
    if xyz.shape[0] == len(cloud):
        return cloud
    return PointCloud(
        stamp_ns=cloud.stamp_ns,
        xyz_m=xyz,
        intensity=cloud.intensity[keep],
        ring=cloud.ring[keep],
        time_ns=cloud.time_ns[keep],
        return_type=cloud.return_type[keep],
    )


def to_base(xyz_lidar: FloatArray, T_B_lidar: FloatArray) -> FloatArray:
    """(n, 3) sensor-frame points in B (one rigid transform; no motion)."""
    return np.asarray(xyz_lidar @ T_B_lidar[:3, :3].T + T_B_lidar[:3, 3], dtype=np.float64)


# The motion is evaluated on knots this far apart and each point moved by the affine map interpolated
# linearly between its two knots: the chord of a 1 rad/s roll over 5 ms misses the arc by r (5 mrad)^2 / 8
# (0.3 mm at 100 m), and a sweep needs 21 motion queries instead of one per point. The rounding to a 100 us
# grid it replaces was 17 times coarser (2.5 mm at 50 m) and cost ~1.5 ms more per sweep.
DESKEW_STEP_NS = 5_000_000
_BASIS = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])


def deskew(
    cloud: PointCloud, T_B_lidar: FloatArray, motion: PointMotion | None, ref_ns: int, step_ns: int = DESKEW_STEP_NS
) -> FloatArray:
    """(n, 3) the sweep's points in B at ``ref_ns``, each moved by ``motion`` from its own time, interpolated
    between knots at most ``step_ns`` apart (0: exactly at its own time); ``motion`` None: the rigid sweep,
    i.e. no deskew."""
    xyz = np.asarray(cloud.xyz_m, dtype=np.float64)
    if motion is None or len(cloud) == 0:
        return to_base(xyz, T_B_lidar)
    time_ns = np.asarray(cloud.time_ns, dtype=np.int64)
    if step_ns <= 0:
        return motion.move_points(time_ns, to_base(xyz, T_B_lidar), ref_ns)
    t0, t1 = int(time_ns.min()), int(time_ns.max())
    gaps = max(-(-(t1 - t0) // step_ns), 1)
    knots = t0 + (np.arange(gaps + 1, dtype=np.int64) * (t1 - t0)) // gaps
    # The motion of each knot as an affine map, from where it moves the origin and the unit vectors.
    moved = motion.move_points(np.repeat(knots, 4), np.tile(_BASIS, (knots.size, 1)), ref_ns).reshape(-1, 4, 3)
    offset = moved[:, 0]
    A = np.ascontiguousarray((moved[:, 1:] - offset[:, None, :]).transpose(0, 2, 1))
    # The mounting folded into each knot's map, A (R p + t) + o = (A R) p + (A t + o): the sweep's points
    # are moved once, straight from the sensor frame.
    R, t = T_B_lidar[:3, :3], T_B_lidar[:3, 3]
    A_lidar, offset_lidar = A @ R, A @ t + offset
    # Each point blends its two knots' maps in one compiled pass (kernels.blend): numpy needed eight rows
    # of products per point and a transpose, and spent 1.2 ms per sweep on it.
    moved = kernels.blend(np.ascontiguousarray(xyz), np.ascontiguousarray(time_ns), t0, t1, A_lidar, offset_lidar)
    return np.asarray(moved, dtype=np.float64)


class ClampedMotion:
    """A motion known from ``start_ns`` on (an IMU propagation from the previous state): a sweep's first
    points, taken a few microseconds before that state, are moved from the start."""

    def __init__(self, motion: PointMotion, start_ns: int) -> None:
        self._motion, self._start = motion, start_ns

    def move_points(self, time_ns: np.ndarray, points_B: FloatArray, ref_ns: int) -> FloatArray:
        return self._motion.move_points(np.maximum(time_ns, self._start), points_B, ref_ns)
