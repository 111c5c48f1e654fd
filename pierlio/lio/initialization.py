"""Initialization in motion: a boat on waves is never still, so gravity cannot be read off a static period.

The first seconds are registered as LiDAR odometry in a provisional frame L0 (the first scan's base
frame): each scan's rotation is predicted by the gyro and its translation at constant velocity, and the same
motion deskews it. Then, for consecutive scans i, j, the IMU's gravity-free increments (integrated from the
LiDAR attitude at i) give two linear equations per pair,

    p_j = p_i + v_i dt + g dt^2 / 2 + dp_ij,        v_j = v_i + g dt + dv_ij,

whose least-squares solution is gravity in L0 and every scan's velocity (the gyro bias is left to the
smoother: two seconds of LiDAR attitudes cannot resolve it better than its turn-on spread). |g| must come out at the
configured value (a check that the window was long enough and the LiDAR good enough). L is L0 turned so that
gravity points down, keeping the first scan's heading: a 6-axis IMU suffices.

Once a window passes, it is registered once more with the IMU's prediction (gravity and velocities now
known) and fitted again (``refine_passes``): the constant-velocity pass lags the heave in waves.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from pierlio.core.errors import NavError
from pierlio.drivers.types import PointCloud
from pierlio.fusion.params import ImuNoiseParams
from pierlio.fusion.preintegration import ImuBias
from pierlio.lio import so3
from pierlio.lio.config import InitParams
from pierlio.lio.deskew import ClampedMotion, deskew, reference_time_ns
from pierlio.lio.imu_buffer import ImuArrays, ImuBuffer
from pierlio.lio.propagation import NavState, Strapdown
from pierlio.lio.registration import RegistrationResult, ScanToMap

FloatArray = np.ndarray


@dataclass
class InitScan:
    stamp_ns: int
    points_B: FloatArray  # deskewed, in B at stamp_ns
    registration: RegistrationResult
    cloud: PointCloud  # as received (cropped): a refinement pass deskews and registers it again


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
    fit_rms_m: float = float("nan")  # position residual of the last gravity fit
    gravity_tilt_sigma_deg: float = float("nan")  # how well the last fit pinned gravity's direction (1 sigma)
    last_failure: str = ""  # why the last attempt was not accepted, for the user

    def __post_init__(self) -> None:
        no_lever = self.T_B_imu.copy()
        no_lever[:3, 3] = 0.0
        # Rotation from the gyro, translation at constant velocity: gravity and the accelerometer are unknown.
        self._motion_model = Strapdown(no_lever, gravity_L=np.zeros(3))
        self._strapdown = Strapdown(self.T_B_imu, gravity_L=np.zeros(3))
        self._increments: dict[tuple[int, int, bytes], tuple[FloatArray, FloatArray]] = {}

    def restart(self, reason: str) -> None:
        """Forget the window (its result could not be used, for ``reason``); the next scan begins a new one."""
        self.scans.clear()
        self._increments.clear()
        self.result = None
        self.last_failure = reason

    def add_scan(self, cloud: PointCloud, imu: ImuBuffer) -> None:
        ref_ns = reference_time_ns(cloud)
        if not self.scans:
            points = deskew(cloud, self.T_B_lidar, None, ref_ns)
            reg = self.frontend.register(points, ref_ns, np.eye(4))
            self.scans.append(InitScan(ref_ns, points, reg, cloud))
            return
        last = self.scans[-1]
        v_L0 = self._velocity_guess()
        state = NavState(last.stamp_ns, last.registration.T_L_B[:3, :3], last.registration.T_L_B[:3, 3], v_L0)
        arrays = imu.between(min(last.stamp_ns, int(cloud.time_ns.min())), ref_ns)
        still = ImuArrays(arrays.stamp_ns, arrays.gyro_rad_s, np.zeros_like(arrays.accel_m_s2))
        motion = self._motion_model.propagate(state, ImuBias.zero(), still, ref_ns)
        points = deskew(cloud, self.T_B_lidar, ClampedMotion(motion, last.stamp_ns), ref_ns)
        reg = self.frontend.register(points, ref_ns, motion.pose_at(ref_ns))
        self.scans.append(InitScan(ref_ns, points, reg, cloud))
        span_s = (ref_ns - self.scans[0].stamp_ns) / 1e9
        if len(self.scans) >= self.params.min_scans and span_s >= self.params.window_s:
            self._try_solve(imu)

    def _velocity_guess(self) -> FloatArray:
        """Constant velocity, but only along the directions the last registration constrained: along a
        degenerate one (a long quay wall) registration keeps the guess, and a guess that keeps its own
        velocity would run away. Without the IMU's translation the boat is assumed not to move there."""
        if len(self.scans) < 2:
            return np.zeros(3)
        a, b = self.scans[-2], self.scans[-1]
        v_L0 = (b.registration.T_L_B[:3, 3] - a.registration.T_L_B[:3, 3]) / ((b.stamp_ns - a.stamp_ns) / 1e9)
        weak = _weak_translation_axes(b.registration)
        if weak.size == 0:
            return v_L0
        R = b.registration.T_L_B[:3, :3]
        v_B = R.T @ v_L0
        v_B -= weak @ (weak.T @ v_B)
        return np.asarray(R @ v_B, dtype=np.float64)

    def _try_solve(self, imu: ImuBuffer) -> None:
        self.attempts += 1
        poses = [s.registration.T_L_B for s in self.scans]
        stamps = [s.stamp_ns for s in self.scans]
        # The gyro bias starts at zero: over a 2 s window the LiDAR's attitude noise (~0.05 deg per scan) makes
        # any estimate of it noisier than the 3DM-GX5's turn-on bias itself; the smoother estimates it instead.
        bias = np.zeros(3)
        g_L0, v_L0 = self._gravity_and_velocities(poses, stamps, imu, bias)
        g_norm = float(np.linalg.norm(g_L0))
        bad_fit, unobserved, wrong_g = self._failed_checks(g_L0)
        span_s = (stamps[-1] - stamps[0]) / 1e9
        if unobserved and not (bad_fit or wrong_g) and span_s < self.params.max_window_s:
            return  # consistent but not yet pinned: a longer baseline pins the tilt (sigma ~ span^-2.5)
        self.last_failure = _failure(self, bad_fit, unobserved, g_norm)
        if bad_fit or unobserved or wrong_g:
            # Not yet consistent (too little excitation or a bad scan): slide the window and try again.
            self.scans.pop(0)
            return
        for _ in range(self.params.refine_passes):
            scans, g, v = self._refine(imu, g_L0, v_L0)
            if any(self._failed_checks(g)):
                break  # the pass made it worse (a registration went wrong): keep the one before
            self.scans, g_L0, v_L0 = scans, g, v
            poses = [s.registration.T_L_B for s in scans]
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

    def _refine(
        self, imu: ImuBuffer, g_L0: FloatArray, v_L0: list[FloatArray]
    ) -> tuple[list[InitScan], FloatArray, list[FloatArray]]:
        """The window registered again, each scan deskewed and predicted by the IMU with the gravity and
        velocities just found, and those fitted again on the new poses.

        The first pass predicts translation at constant velocity (gravity is unknown, so the accelerometer is
        of no use yet). In waves, where the map constrains height weakly (the deck far above, open water below),
        its heave lagged the truth by up to 0.1 m. The smoother, trusting those heights, then began with a
        vertical velocity 0.04-0.07 m/s off, which took 15 s to decay: the pose published under the pier sank
        0.12 m. With the IMU's prediction, as tracking has it, the worst height in the window came within 0.03-0.08 m
        (tests/lio/test_initialization.py; 0.11-0.36 m before).
        """
        strapdown = Strapdown(self.T_B_imu, gravity_L=g_L0)
        self.frontend.local_map.clear()
        first = self.scans[0]
        # The first scan seeds the map again as it was (no motion known before it to deskew it with).
        reg = self.frontend.register(first.points_B, first.stamp_ns, first.registration.T_L_B)
        refined = [InitScan(first.stamp_ns, first.points_B, reg, first.cloud)]
        for scan, v_prev in zip(self.scans[1:], v_L0[:-1], strict=True):
            prev = refined[-1]
            T = prev.registration.T_L_B
            state = NavState(prev.stamp_ns, T[:3, :3], T[:3, 3], v_prev)
            arrays = imu.between(min(prev.stamp_ns, int(scan.cloud.time_ns.min())), scan.stamp_ns)
            motion = strapdown.propagate(state, ImuBias.zero(), arrays, scan.stamp_ns)
            points = deskew(scan.cloud, self.T_B_lidar, ClampedMotion(motion, prev.stamp_ns), scan.stamp_ns)
            reg = self.frontend.register(points, scan.stamp_ns, motion.pose_at(scan.stamp_ns))
            refined.append(InitScan(scan.stamp_ns, points, reg, scan.cloud))
        poses, stamps = [s.registration.T_L_B for s in refined], [s.stamp_ns for s in refined]
        g, v = self._gravity_and_velocities(poses, stamps, imu, np.zeros(3))
        return refined, g, v

    def _failed_checks(self, g_L0: FloatArray) -> tuple[bool, bool, bool]:
        """Of the last fit: (the motion fit is poor, gravity's tilt is not pinned, |g| is wrong)."""
        p = self.params
        bad_fit = not self.fit_rms_m <= p.max_fit_rms_m
        # Along a direction the LiDAR cannot see (a long quay wall), the fit's gravity tilts freely: |g| still
        # comes out right, the roll or pitch does not, and the tilt's leak of gravity runs the velocity away.
        unobserved = not self.gravity_tilt_sigma_deg <= p.max_gravity_tilt_sigma_deg
        wrong_g = abs(float(np.linalg.norm(g_L0)) - self.imu_noise.gravity_m_s2) > p.gravity_tolerance_m_s2
        return bad_fit, unobserved, wrong_g

    def _gravity_and_velocities(
        self, poses: list[FloatArray], stamps: list[int], imu: ImuBuffer, gyro_bias: FloatArray
    ) -> tuple[FloatArray, list[FloatArray]]:
        """g and v_0 from every scan's position against the first one (long baselines: over 2 s gravity moves
        a body 20 m, so centimetre LiDAR noise costs milli-g), then each scan's velocity from them.

        With V_i and P_i the gravity-free velocity and position increments integrated from scan 0 (each
        interval from its own LiDAR attitude): p_j = p_0 + v_0 t_j + g t_j^2 / 2 + P_j, v_j = v_0 + g t_j + V_j.
        """
        n = len(poses)
        bias = ImuBias.of(np.zeros(3), gyro_bias)
        t = np.array([(st - stamps[0]) / 1e9 for st in stamps])
        V = np.zeros((n, 3))
        P = np.zeros((n, 3))
        # Each interval's increment depends only on its own scans (their attitudes are registered once): a
        # window that slides or grows reuses all but the newest, instead of propagating the window again.
        self._increments = {key: inc for key, inc in self._increments.items() if key[0] >= stamps[0]}
        for i in range(n - 1):
            key = (stamps[i], stamps[i + 1], gyro_bias.tobytes())
            if key not in self._increments:
                state = NavState(stamps[i], poses[i][:3, :3], np.zeros(3), np.zeros(3))
                end = self._strapdown.propagate(state, bias, imu.between(stamps[i], stamps[i + 1]), stamps[i + 1])
                inc = end.state_at(stamps[i + 1])
                self._increments[key] = (inc.p_L, inc.v_L)
            dp, dv = self._increments[key]
            dt = t[i + 1] - t[i]
            P[i + 1] = P[i] + V[i] * dt + dp
            V[i + 1] = V[i] + dv
        rows, rhs, weights = [], [], []
        for j in range(1, n):
            W = _translation_weight(self.scans[j].registration)
            A = np.hstack([np.eye(3) * t[j], np.eye(3) * (0.5 * t[j] ** 2)])
            rows.append(W @ A)
            rhs.append(W @ (poses[j][:3, 3] - poses[0][:3, 3] - P[j]))
            weights.append(W)
        # A boat's speed is bounded: a weak prior keeps an unobserved axis (a long wall) from taking any value.
        rows.append(np.hstack([np.eye(3), np.zeros((3, 3))]) / _SPEED_PRIOR_SIGMA_M_S)
        rhs.append(np.zeros(3))
        A, b = np.vstack(rows), np.concatenate(rhs)
        x, *_ = np.linalg.lstsq(A, b, rcond=None)
        if not np.all(np.isfinite(x)):
            raise NavError("initialization: the gravity and velocity fit is not finite")
        v0, g = x[:3], x[3:]
        self.gravity_tilt_sigma_deg = _tilt_sigma_deg(A, g)
        m = len(weights)  # the scans' rows, before the speed prior
        residual = np.array(rows[:m]) @ x - np.array(rhs[:m])
        self.fit_rms_m = _constrained_rms_m(residual, np.array(weights), self.params.max_fit_rms_m)
        if abs(float(np.linalg.norm(g)) - self.imu_noise.gravity_m_s2) <= self.params.gravity_tolerance_m_s2:
            # The magnitude is known: keep the direction, fix the size, and solve v_0 again with it.
            g = g / np.linalg.norm(g) * self.imu_noise.gravity_m_s2
            v0, *_ = np.linalg.lstsq(A[:, :3], b - A[:, 3:] @ g, rcond=None)
        return g, [v0 + g * t[i] + V[i] for i in range(n)]


_SPEED_PRIOR_SIGMA_M_S = 2.0
_MIN_POSITION_SIGMA_M = 0.01


def _constrained_rms_m(whitened: FloatArray, weights: FloatArray, sigma_bar_m: float) -> float:
    """The fit's RMS residual in metres over the axes the LiDAR constrained to better than ``sigma_bar_m``
    (per scan, in its covariance's eigenbasis): along a weak axis (a long wall) the LiDAR's position is
    allowed to be poor, and its weight in the fit says so. ``whitened`` (m, 3) are W r per scan."""
    sigmas = 1.0 / np.linalg.norm(weights, axis=2)  # (m, 3): W's rows are eigenvectors over their sigma
    kept = sigmas <= sigma_bar_m
    if not kept.any():
        return float("inf")
    return float(np.sqrt(np.mean((whitened * sigmas)[kept] ** 2)))


def _failure(init: Initializer, bad_fit: bool, unobserved: bool, g_norm: float) -> str:
    p = init.params
    if bad_fit:
        return f"the motion fit left {init.fit_rms_m:.3f} m RMS against the LiDAR (at most {p.max_fit_rms_m:g})"
    if unobserved:
        return (f"gravity's tilt was pinned only to {init.gravity_tilt_sigma_deg:.2f} deg (at most "
                f"{p.max_gravity_tilt_sigma_deg:g}): the LiDAR saw too little along some direction (a long bare "
                "wall, open water)")  # fmt: skip
    if abs(g_norm - init.imu_noise.gravity_m_s2) > p.gravity_tolerance_m_s2:
        expected = init.imu_noise.gravity_m_s2
        return f"|g| came out {g_norm:.2f} m/s^2 (expected {expected:g} +- {p.gravity_tolerance_m_s2:g})"
    return ""


def _tilt_sigma_deg(A: FloatArray, g: FloatArray) -> float:
    """The 1-sigma uncertainty of gravity's direction from the weighted fit's design matrix: the worst axis
    of g's covariance across g, over |g|."""
    H = A.T @ A
    if np.linalg.cond(H) > 1e14:
        return float("inf")
    cov_g = np.linalg.inv(H)[3:, 3:]
    u = g / max(float(np.linalg.norm(g)), 1e-9)
    P = np.eye(3) - np.outer(u, u)
    worst = float(np.max(np.linalg.eigvalsh(P @ cov_g @ P)))
    return float(np.degrees(np.sqrt(max(worst, 0.0)) / max(float(np.linalg.norm(g)), 1e-9)))


def _weak_translation_axes(reg: RegistrationResult) -> FloatArray:
    """(3, k) orthonormal body-frame translation directions the registration did not constrain."""
    if reg.first_scan:
        return np.zeros((3, 0))
    directions = reg.weak_directions[3:, :]
    keep = np.linalg.norm(directions, axis=0) > 0.5  # translation-dominated ones
    if not keep.any():
        return np.zeros((3, 0))
    q, _ = np.linalg.qr(directions[:, keep])
    return np.asarray(q, dtype=np.float64)


def _translation_weight(reg: RegistrationResult) -> FloatArray:
    """(3, 3) W with W^T W the registration's translation information, in L0 (sigmas floored at 1 cm)."""
    cov_B = np.asarray(reg.covariance, dtype=np.float64)[3:, 3:]
    if reg.first_scan or not np.all(np.isfinite(cov_B)):
        return np.eye(3) / 0.1
    R = reg.T_L_B[:3, :3]
    cov = R @ cov_B @ R.T + np.eye(3) * _MIN_POSITION_SIGMA_M**2
    values, vectors = np.linalg.eigh(cov)
    return np.asarray((vectors / np.sqrt(np.maximum(values, 1e-12))).T, dtype=np.float64)


def _align_down(g: FloatArray) -> FloatArray:
    """The smallest rotation taking the direction of ``g`` to -z (the heading is kept)."""
    a = g / np.linalg.norm(g)
    b = np.array([0.0, 0.0, -1.0])
    axis = np.cross(a, b)
    s, c = float(np.linalg.norm(axis)), float(np.dot(a, b))
    if s < 1e-12:
        return np.eye(3) if c > 0 else np.diag([1.0, -1.0, -1.0])
    return np.asarray(so3.exp_so3((axis / s * np.arctan2(s, c))[None])[0], dtype=np.float64)
