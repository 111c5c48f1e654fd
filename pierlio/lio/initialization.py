"""Initialization in motion: a boat on waves is never still, so gravity cannot be read off a static period.

The first seconds are registered as LiDAR odometry in a provisional frame L0 (the first scan's base
frame): each scan's rotation is predicted by the gyro and its translation at constant velocity, and the same
motion deskews it. Then, for consecutive scans i, j, the IMU's gravity-free increments (integrated from the
LiDAR attitude at i) give two linear equations per pair,

    p_j = p_i + v_i dt + g dt^2 / 2 + dp_ij,        v_j = v_i + g dt + dv_ij,

whose least-squares solution is gravity in L0 and every scan's velocity. |g| must come out at the
configured value (a check that the window was long enough and the LiDAR good enough). L is L0 turned so that
gravity points down, keeping the first scan's heading: a 6-axis IMU suffices.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from pierlio.core.errors import NavError
from pierlio.drivers.types import PointCloud
from pierlio.fusion.params import ImuNoiseParams
from pierlio.lio import so3
from pierlio.lio.config import InitParams
from pierlio.lio.deskew import ClampedMotion, deskew, reference_time_ns
from pierlio.lio.imu_buffer import ImuArrays, ImuBuffer
from pierlio.lio.propagation import ImuBias, NavState, Strapdown
from pierlio.lio.registration import RegistrationResult, ScanToMap

FloatArray = np.ndarray


@dataclass
class InitScan:
    stamp_ns: int
    points_B: FloatArray  # deskewed, in B at stamp_ns
    registration: RegistrationResult


@dataclass(frozen=True)
class InitResult:
    """The window's scans in the gravity-aligned L, their velocities, and the gyro bias found."""

    scans: list[InitScan]
    T_L_B: list[FloatArray]
    v_L: list[FloatArray]
    gyro_bias_rad_s: FloatArray
    gravity_L0: FloatArray
    R_L_L0: FloatArray


@dataclass
class Initializer:
    """Collects the first scans; ``result`` is set once gravity has been found."""

    params: InitParams
    imu_noise: ImuNoiseParams
    frontend: ScanToMap
    T_B_lidar: FloatArray
    T_B_imu: FloatArray
    scans: list[InitScan] = field(default_factory=list)
    result: InitResult | None = None
    attempts: int = 0

    def __post_init__(self) -> None:
        no_lever = self.T_B_imu.copy()
        no_lever[:3, 3] = 0.0
        # Rotation from the gyro, translation at constant velocity: gravity and the accelerometer are unknown.
        self._motion_model = Strapdown(no_lever, gravity_L=np.zeros(3))
        self._strapdown = Strapdown(self.T_B_imu, gravity_L=np.zeros(3))

    def add_scan(self, cloud: PointCloud, imu: ImuBuffer) -> None:
        ref_ns = reference_time_ns(cloud)
        if not self.scans:
            points = deskew(cloud, self.T_B_lidar, None, ref_ns)
            reg = self.frontend.register(points, ref_ns, np.eye(4))
            self.scans.append(InitScan(ref_ns, points, reg))
            return
        last = self.scans[-1]
        v_L0 = self._velocity_guess()
        state = NavState(last.stamp_ns, last.registration.T_L_B[:3, :3], last.registration.T_L_B[:3, 3], v_L0)
        arrays = imu.between(min(last.stamp_ns, int(cloud.time_ns.min())), ref_ns)
        still = ImuArrays(arrays.stamp_ns, arrays.gyro_rad_s, np.zeros_like(arrays.accel_m_s2))
        motion = self._motion_model.propagate(state, ImuBias.zero(), still, ref_ns)
        points = deskew(cloud, self.T_B_lidar, ClampedMotion(motion, last.stamp_ns), ref_ns)
        reg = self.frontend.register(points, ref_ns, motion.pose_at(ref_ns))
        self.scans.append(InitScan(ref_ns, points, reg))
        span_s = (ref_ns - self.scans[0].stamp_ns) / 1e9
        if len(self.scans) >= self.params.min_scans and span_s >= self.params.window_s:
            self._try_solve(imu)

    def _velocity_guess(self) -> FloatArray:
        if len(self.scans) < 2:
            return np.zeros(3)
        a, b = self.scans[-2], self.scans[-1]
        return (b.registration.T_L_B[:3, 3] - a.registration.T_L_B[:3, 3]) / ((b.stamp_ns - a.stamp_ns) / 1e9)

    def _try_solve(self, imu: ImuBuffer) -> None:
        self.attempts += 1
        poses = [s.registration.T_L_B for s in self.scans]
        stamps = [s.stamp_ns for s in self.scans]
        bias = self._gyro_bias(poses, stamps, imu)
        g_L0, v_L0 = self._gravity_and_velocities(poses, stamps, imu, bias)
        g_norm = float(np.linalg.norm(g_L0))
        if abs(g_norm - self.imu_noise.gravity_m_s2) > self.params.gravity_tolerance_m_s2:
            # Not yet consistent (too little excitation or a bad scan): slide the window and try again.
            self.scans.pop(0)
            return
        R_L_L0 = _align_down(g_L0)
        T_L_L0 = so3.transform(R_L_L0, np.zeros(3))
        origin = -(R_L_L0 @ poses[0][:3, 3])
        T_L = []
        for T in poses:
            T_new = T_L_L0 @ T
            T_new[:3, 3] += origin
            T_L.append(T_new)
        v_L = [R_L_L0 @ v for v in v_L0]
        self.result = InitResult(list(self.scans), T_L, v_L, bias, g_L0, R_L_L0)

    def _gyro_bias(self, poses: list[FloatArray], stamps: list[int], imu: ImuBuffer) -> FloatArray:
        """Long-baseline gyro bias: the gyro's rotation over the window against the LiDAR's, clamped to 3 sigma
        of the turn-on bias (the graph refines it; a wrong large value would only hurt)."""
        arrays = imu.between(stamps[0], stamps[-1])
        state = NavState(stamps[0], poses[0][:3, :3], np.zeros(3), np.zeros(3))
        traj = self._strapdown.propagate(state, ImuBias.zero(), arrays, stamps[-1])
        R_gyro = traj.pose_at(stamps[-1])[:3, :3]
        R_lidar = poses[-1][:3, :3]
        span_s = (stamps[-1] - stamps[0]) / 1e9
        # Body-frame error of the integrated gyro over the window, per second, back in the IMU frame.
        err_B = so3.log_so3(R_lidar.T @ R_gyro) / span_s
        bias = self.T_B_imu[:3, :3].T @ err_B
        limit = 3 * self.imu_noise.gyro_bias_initial_sigma_rad_s
        return np.asarray(np.clip(bias, -limit, limit), dtype=np.float64)

    def _gravity_and_velocities(
        self, poses: list[FloatArray], stamps: list[int], imu: ImuBuffer, gyro_bias: FloatArray
    ) -> tuple[FloatArray, list[FloatArray]]:
        n = len(poses)
        rows: list[FloatArray] = []
        rhs: list[FloatArray] = []
        bias = ImuBias(gyro_bias, np.zeros(3))
        for i in range(n - 1):
            t0, t1 = stamps[i], stamps[i + 1]
            dt = (t1 - t0) / 1e9
            state = NavState(t0, poses[i][:3, :3], np.zeros(3), np.zeros(3))
            traj = self._strapdown.propagate(state, bias, imu.between(t0, t1), t1)
            end = traj.state_at(t1)
            dp, dv = end.p_L, end.v_L  # gravity-free increments in L0
            # Unknowns: [v_0 .. v_{n-1}, g], 3 each.
            pos = np.zeros((3, 3 * (n + 1)))
            pos[:, 3 * i : 3 * i + 3] = np.eye(3) * dt
            pos[:, 3 * n :] = np.eye(3) * (0.5 * dt * dt)
            rows.append(pos)
            rhs.append(poses[i + 1][:3, 3] - poses[i][:3, 3] - dp)
            vel = np.zeros((3, 3 * (n + 1)))
            vel[:, 3 * (i + 1) : 3 * i + 6] = np.eye(3)
            vel[:, 3 * i : 3 * i + 3] -= np.eye(3)
            vel[:, 3 * n :] = -np.eye(3) * dt
            rows.append(vel)
            rhs.append(dv)
        A, b = np.vstack(rows), np.concatenate(rhs)
        x, *_ = np.linalg.lstsq(A, b, rcond=None)
        if not np.all(np.isfinite(x)):
            raise NavError("initialization: the gravity and velocity fit is not finite")
        return x[3 * n :], [x[3 * i : 3 * i + 3] for i in range(n)]


def _align_down(g: FloatArray) -> FloatArray:
    """The smallest rotation taking the direction of ``g`` to -z (the heading is kept)."""
    a = g / np.linalg.norm(g)
    b = np.array([0.0, 0.0, -1.0])
    axis = np.cross(a, b)
    s, c = float(np.linalg.norm(axis)), float(np.dot(a, b))
    if s < 1e-12:
        return np.eye(3) if c > 0 else np.diag([1.0, -1.0, -1.0])
    return np.asarray(so3.exp_so3((axis / s * np.arctan2(s, c))[None])[0], dtype=np.float64)
