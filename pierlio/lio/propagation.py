"""Strapdown propagation of the base frame B in L from IMU samples, queried at any number of instants at once.

Integration runs once per IMU interval (a short loop: a sweep spans ~20 samples); everything a query needs
between two knots is kept so that the pose at each of a sweep's 30k point times is a few numpy operations.
Within an interval the body rate and the acceleration in L are taken as varying linearly between the knots
(the trapezoid rule): attitude R(t_k + tau) = R_k Exp(w_k tau + (w_k+1 - w_k) tau^2 / (2 dt)), velocity and
position the exact integrals of the linear acceleration, so queries at the knots reproduce the integration.

The IMU may sit anywhere on the boat: its rate is rotated into B, and its specific force is carried to B's
origin by removing the lever-arm terms alpha x r + omega x (omega x r). Biases are in the IMU frame.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from pierlio.core.errors import NavError
from pierlio.fusion.preintegration import ImuBias  # the one bias type, shared with the smoother
from pierlio.fusion.records import KeyframeState
from pierlio.lio import fixed_size, so3
from pierlio.lio.imu_buffer import ImuArrays, ImuBuffer

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]

GRAVITY_M_S2 = 9.80665
DEFAULT_MAX_EXTRAPOLATION_NS = 50_000_000  # hold the last reading at most this long past the newest sample
QUERY_SLACK_NS = 1_000_000  # a trajectory answers this far outside its span, continuing its end intervals


@dataclass(frozen=True, slots=True)
class NavState:
    """The base frame's attitude, position and velocity in L at one instant."""

    stamp_ns: int
    R_L_B: FloatArray  # (3, 3)
    p_L: FloatArray  # (3,)
    v_L: FloatArray  # (3,)

    @property
    def T_L_B(self) -> FloatArray:
        return so3.transform(self.R_L_B, self.p_L)


class ImuTrajectory:
    """The propagated motion between ``start_ns`` and ``end_ns``: knots at the state's time, every IMU sample
    in between, and the end; each knot holds the pose, velocity, body rate and acceleration in L."""

    def __init__(
        self,
        knots_ns: IntArray,
        R_L_B: FloatArray,
        p_L: FloatArray,
        v_L: FloatArray,
        omega_B: FloatArray,
        a_L: FloatArray,
        extrapolated_ns: int,
    ) -> None:
        self.knots_ns, self.R_L_B, self.p_L, self.v_L = knots_ns, R_L_B, p_L, v_L
        self.omega_B, self.a_L = omega_B, a_L
        self.extrapolated_ns = extrapolated_ns  # how long a reading was held beyond the samples at either end
        dt = np.maximum(np.diff(knots_ns) / 1e9, 1e-12)[:, None]
        # Per interval, the polynomial coefficients of tau, tau^2 (rotation vector) and tau, tau^2, tau^3
        # (position offset), stacked (5, m-1, 3): one gather and one product per query instead of a dozen.
        rate_slope = (omega_B[1:] - omega_B[:-1]) / (2 * dt)
        jerk = (a_L[1:] - a_L[:-1]) / dt
        self._coef = np.stack([omega_B[:-1], rate_slope, v_L[:-1], a_L[:-1] / 2, jerk / 6])

    @property
    def start_ns(self) -> int:
        return int(self.knots_ns[0])

    @property
    def end_ns(self) -> int:
        return int(self.knots_ns[-1])

    @property
    def sample_ns(self) -> IntArray:
        """The IMU sample instants strictly inside the span (where IMU-rate odometry is published)."""
        return np.asarray(self.knots_ns[1:-1], dtype=np.int64)

    def poses(self, query_ns: IntArray) -> tuple[FloatArray, FloatArray]:
        """(R_L_B (n, 3, 3), p_L (n, 3)) at each query instant."""
        k, rotvec, dp = self._local(query_ns)
        R = np.take(self.R_L_B, k, axis=0) @ so3.exp_so3(rotvec)
        return R, np.take(self.p_L, k, axis=0) + dp

    def velocities(self, query_ns: IntArray) -> FloatArray:
        """(n, 3) v_L at each query instant (the derivative of the position polynomial)."""
        k, tau = self._interval(query_ns)
        c = np.take(self._coef, k, axis=1)
        t = tau[:, None]
        return np.asarray(c[2] + t * (2 * c[3] + t * 3 * c[4]), dtype=np.float64)

    def state_at(self, t_ns: int) -> NavState:
        i = self._knot(t_ns)
        if i is not None:
            return NavState(int(t_ns), so3.project_to_so3(self.R_L_B[i]), self.p_L[i].copy(), self.v_L[i].copy())
        R, p = self.poses(np.array([t_ns], dtype=np.int64))
        v = self.velocities(np.array([t_ns], dtype=np.int64))
        return NavState(int(t_ns), so3.project_to_so3(R[0]), p[0], v[0])

    def pose_at(self, t_ns: int) -> FloatArray:
        """(4, 4) T_L_B at one instant."""
        R, p = self._pose(t_ns)
        return so3.transform(R, p)

    def _pose(self, t_ns: int) -> tuple[FloatArray, FloatArray]:
        i = self._knot(t_ns)
        if i is not None:
            return self.R_L_B[i], self.p_L[i]
        R, p = self.poses(np.array([t_ns], dtype=np.int64))
        return R[0], p[0]

    def _knot(self, t_ns: int) -> int | None:
        """The index of the knot at exactly ``t_ns``, if one is: the estimator asks for the span's ends (the
        state, the scan's reference time) several times per scan, and there the pose is stored as is."""
        i = int(np.searchsorted(self.knots_ns, t_ns))
        return i if i < self.knots_ns.shape[0] and int(self.knots_ns[i]) == t_ns else None

    def move_points(self, time_ns: IntArray, points_B: FloatArray, ref_ns: int) -> FloatArray:
        """(n, 3) points seen in B at their own instants, expressed in B at ``ref_ns``:
        T_L_B(ref)^-1 T_L_B(t_i) x_i, without building a matrix per point."""
        R_ref, p_ref = self._pose(ref_ns)
        Rt = R_ref.T
        k, rotvec, dp = self._local(time_ns)
        A = Rt @ self.R_L_B  # (m, 3, 3): one matrix per knot, a sweep touches ~20 of them
        offset: FloatArray = (np.take(self.p_L, k, axis=0) + dp - p_ref) @ Rt.T
        return so3.matvec(np.take(A, k, axis=0), so3.rotate(rotvec, points_B)) + offset

    def _interval(self, query_ns: IntArray) -> tuple[IntArray, FloatArray]:
        """Each query's interval and offset in it; up to QUERY_SLACK_NS outside the span, the end intervals'
        polynomials are continued (a sweep's first point may precede the previous sweep's last by a few
        nanoseconds of float32 time rounding, or by a firing's few microseconds after a cut)."""
        q = np.asarray(query_ns, dtype=np.int64)
        if q.size and (int(q.min()) < self.start_ns - QUERY_SLACK_NS or int(q.max()) > self.end_ns + QUERY_SLACK_NS):
            raise NavError(
                f"propagation asked for {int(q.min())}..{int(q.max())} ns, outside {self.start_ns}..{self.end_ns}"
            )
        k = np.clip(np.searchsorted(self.knots_ns, q, side="right") - 1, 0, self.knots_ns.shape[0] - 2)
        tau = (q - self.knots_ns[k]) / 1e9
        return k, tau

    def _local(self, query_ns: IntArray) -> tuple[IntArray, FloatArray, FloatArray]:
        """Interval index, the rotation vector from the knot's attitude and the position offset from its p."""
        k, tau = self._interval(query_ns)
        t2 = tau * tau
        powers = np.stack([tau, t2, tau, t2, t2 * tau])[:, :, None]
        # np.take, not fancy indexing: several times faster on a sweep's 30k rows.
        terms = np.take(self._coef, k, axis=1) * powers  # (5, n, 3)
        return k, terms[0] + terms[1], terms[2] + terms[3] + terms[4]


class Strapdown:
    """Propagation for one IMU mounting: ``T_B_imu`` (4x4) and gravity in L (default 9.80665 m/s^2 down)."""

    def __init__(
        self,
        T_B_imu: FloatArray,
        gravity_L: FloatArray | None = None,
        max_extrapolation_ns: int = DEFAULT_MAX_EXTRAPOLATION_NS,
    ) -> None:
        T = np.asarray(T_B_imu, dtype=np.float64)
        if T.shape != (4, 4) or not np.allclose(T[:3, :3] @ T[:3, :3].T, np.eye(3), atol=1e-6):
            raise NavError("T_B_imu must be a 4x4 rigid transform")
        self.R_B_imu = T[:3, :3].copy()
        self.p_B_imu = T[:3, 3].copy()
        self.gravity_L = np.array([0.0, 0.0, -GRAVITY_M_S2]) if gravity_L is None else np.asarray(gravity_L, float)
        self.max_extrapolation_ns = max_extrapolation_ns

    def propagate(self, state: NavState, bias: ImuBias, imu: ImuArrays, end_ns: int) -> ImuTrajectory:
        """The motion from ``state`` to ``end_ns`` through the samples (from ImuBuffer.between(state, end))."""
        if end_ns < state.stamp_ns:
            raise NavError(f"cannot propagate backwards: state at {state.stamp_ns} ns, asked for {end_ns} ns")
        if len(imu) == 0:
            raise NavError(f"no IMU samples to propagate from {state.stamp_ns} ns to {end_ns} ns")
        knots, gyro, accel, extrapolated = _knots(imu, state.stamp_ns, end_ns)
        if extrapolated > self.max_extrapolation_ns:
            raise NavError(
                f"IMU samples miss {extrapolated / 1e6:.1f} ms of {state.stamp_ns}..{end_ns} ns "
                f"(at most {self.max_extrapolation_ns / 1e6:.1f} ms may be bridged)"
            )
        omega_B = (gyro - bias.gyro_rad_s) @ self.R_B_imu.T
        f_B = (accel - bias.accel_m_s2) @ self.R_B_imu.T - self._lever_terms(knots, omega_B)
        R = fixed_size.chain_attitudes(state.R_L_B, omega_B, np.diff(knots) / 1e9)
        a_L = np.einsum("nij,nj->ni", R, f_B) + self.gravity_L
        v_L, p_L = _integrate(state.v_L, state.p_L, a_L, np.diff(knots) / 1e9)
        return ImuTrajectory(knots, R, p_L, v_L, omega_B, a_L, extrapolated)

    def propagate_from(self, state: KeyframeState, imu: ImuArrays, end_ns: int) -> ImuTrajectory:
        """``propagate`` from an optimized state, with its own bias."""
        T, v = state.T_L_B, np.asarray(state.v_L, dtype=np.float64)
        return self.propagate(NavState(int(state.t_ns), T[:3, :3], T[:3, 3], v), state.bias, imu, end_ns)

    def through_states(self, states: list[KeyframeState], imu: ImuBuffer) -> tuple[IntArray, FloatArray]:
        """(stamps ns (n,), T_L_B (n, 4, 4)) at every IMU sample between consecutive ``states``, each carried
        from the state before it; intervals the IMU cannot bridge (a gap) are left out."""
        stamps: list[int] = []
        poses: list[FloatArray] = []
        for sa, sb in itertools.pairwise(states):
            arrays = imu.between(sa.t_ns, sb.t_ns)
            inside = arrays.stamp_ns[(arrays.stamp_ns >= sa.t_ns) & (arrays.stamp_ns < sb.t_ns)]
            if inside.size == 0:
                continue
            try:
                traj = self.propagate_from(sa, arrays, sb.t_ns)
            except NavError:
                continue
            R, p = traj.poses(inside)
            stamps += inside.tolist()
            poses += [so3.transform(Ri, pi) for Ri, pi in zip(R, p, strict=True)]
        return np.array(stamps, dtype=np.int64), np.array(poses).reshape(-1, 4, 4)

    def _lever_terms(self, knots_ns: IntArray, omega_B: FloatArray) -> FloatArray:
        """alpha x r + omega x (omega x r): what an accelerometer at r feels beyond the motion of B's origin."""
        if not np.any(self.p_B_imu) or knots_ns.shape[0] < 2:
            return np.zeros_like(omega_B)
        alpha = np.gradient(omega_B, (knots_ns - knots_ns[0]) / 1e9, axis=0)  # relative: ns since 1970 lose precision
        r = self.p_B_imu
        return np.asarray(np.cross(alpha, r) + np.cross(omega_B, np.cross(omega_B, r)), dtype=np.float64)


def _knots(imu: ImuArrays, t0_ns: int, t1_ns: int) -> tuple[IntArray, FloatArray, FloatArray, int]:
    """The integration grid: t0, the samples strictly inside (t0, t1), t1; readings interpolated linearly at
    the two ends (held constant past the first or last sample)."""
    t = imu.stamp_ns
    inside = (t > t0_ns) & (t < t1_ns)
    ends = np.array([t0_ns, t1_ns], dtype=np.int64)
    knots = np.concatenate([ends[:1], t[inside], ends[1:]]) if t1_ns > t0_ns else ends[:1].repeat(2)
    gyro = np.empty((knots.shape[0], 3))
    accel = np.empty((knots.shape[0], 3))
    for axis in range(3):
        gyro[:, axis] = np.interp(knots, t, imu.gyro_rad_s[:, axis])
        accel[:, axis] = np.interp(knots, t, imu.accel_m_s2[:, axis])
    # A reading held past either end of the samples is an extrapolation; report the longer one.
    extrapolated = max(int(t1_ns - t[-1]), int(t[0] - t0_ns), 0)
    return knots, gyro, accel, extrapolated


def _integrate(v0: FloatArray, p0: FloatArray, a_L: FloatArray, dt_s: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Velocity and position at the knots, exact for an acceleration linear within each interval."""
    dt = dt_s[:, None]
    dv = (a_L[:-1] + a_L[1:]) / 2 * dt
    v = np.concatenate([v0[None], v0 + np.cumsum(dv, axis=0)])
    dp = v[:-1] * dt + (2 * a_L[:-1] + a_L[1:]) * dt**2 / 6
    p = np.concatenate([p0[None], p0 + np.cumsum(dp, axis=0)])
    return v, p
