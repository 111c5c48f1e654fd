"""IMU preintegration between two arbitrary instants, from raw sample arrays, with the IMU's mount on the boat.

The samples need not align with the interval's ends: the signal is taken as piecewise linear between
samples (linearly interpolated at t0 and t1, held beyond the first and last sample), and each sub-interval
is integrated with its trapezoidal mean. Input hygiene, decided once here for every caller:
- samples with a NaN or infinite component are skipped and counted;
- out-of-order stamps are sorted (stably) and counted: a bag's reordering is common and harmless once
  sorted, while refusing would lose a whole keyframe for one late sample;
- repeated stamps keep the first sample, the others are counted as duplicates;
- a stretch without samples longer than ``max_sample_gap_s`` (inside the interval or at its ends) is
  integrated across, reported, and the whole interval gets the gap noise densities (motion-level).
Counts refer to the arrays passed in: pass the interval's own samples (plus one either side) to count per
interval.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import gtsam
import numpy as np
import numpy.typing as npt
from scipy.spatial.transform import Rotation

from pierlio.core.timebase import NS_PER_S
from pierlio.drivers.types import ImuSample
from pierlio.fusion.errors import FusionError
from pierlio.fusion.noise import check_transform, check_vector, matrix
from pierlio.fusion.params import ImuNoiseParams

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]


@dataclass(frozen=True, slots=True)
class ImuBias:
    """Accelerometer and gyroscope biases in the IMU frame (what is subtracted from the raw readings)."""

    accel_m_s2: FloatArray
    gyro_rad_s: FloatArray

    @classmethod
    def zero(cls) -> ImuBias:
        return cls(np.zeros(3), np.zeros(3))

    @classmethod
    def of(cls, accel_m_s2: npt.ArrayLike, gyro_rad_s: npt.ArrayLike) -> ImuBias:
        return cls(check_vector(accel_m_s2, 3, "accel bias"), check_vector(gyro_rad_s, 3, "gyro bias"))

    @classmethod
    def from_gtsam(cls, bias: gtsam.imuBias.ConstantBias) -> ImuBias:
        return cls(np.asarray(bias.accelerometer(), dtype=np.float64), np.asarray(bias.gyroscope(), dtype=np.float64))

    def to_gtsam(self) -> gtsam.imuBias.ConstantBias:
        return gtsam.imuBias.ConstantBias(self.accel_m_s2, self.gyro_rad_s)


@dataclass(frozen=True)
class Preintegrated:
    """One interval's preintegrated IMU, linearized at ``bias``, and what the input looked like."""

    pim: gtsam.PreintegratedCombinedMeasurements
    t0_ns: int
    t1_ns: int
    bias: ImuBias
    n_used: int  # valid samples strictly inside (t0, t1)
    n_nan: int
    n_duplicate: int
    n_out_of_order: int
    longest_gap_ns: int  # longest stretch without a sample over [t0, t1], counting the ends
    bridged_gap: bool  # longest_gap_ns exceeded the threshold: the gap noise densities were used

    def predict(self, T_L_B: npt.ArrayLike, v_L: npt.ArrayLike) -> tuple[FloatArray, FloatArray]:
        """The base frame's pose and velocity at t1 from those at t0 (gravity along -z of L)."""
        state = gtsam.NavState(gtsam.Pose3(check_transform(T_L_B, "T_L_B")), check_vector(v_L, 3, "v_L"))
        out = self.pim.predict(state, self.bias.to_gtsam())
        return matrix(out.pose()), np.asarray(out.velocity(), dtype=np.float64)


def make_params(noise: ImuNoiseParams, T_B_imu: FloatArray, gap: bool) -> gtsam.PreintegrationCombinedParams:
    """GTSAM's parameters: L is z-up with gravity along -z; the measurements come in the IMU frame."""
    params = gtsam.PreintegrationCombinedParams.MakeSharedU(noise.gravity_m_s2)
    gyro = noise.gap_gyro_noise_density_rad_s_rthz if gap else noise.gyro_noise_density_rad_s_rthz
    accel = noise.gap_accel_noise_density_m_s2_rthz if gap else noise.accel_noise_density_m_s2_rthz
    params.setGyroscopeCovariance(gyro**2 * np.eye(3))
    params.setAccelerometerCovariance(accel**2 * np.eye(3))
    params.setIntegrationCovariance(noise.integration_sigma_m_s_rthz**2 * np.eye(3))
    params.setBiasOmegaCovariance(noise.gyro_bias_random_walk_rad_s2_rthz**2 * np.eye(3))
    params.setBiasAccCovariance(noise.accel_bias_random_walk_m_s3_rthz**2 * np.eye(3))
    params.setBodyPSensor(gtsam.Pose3(T_B_imu))
    return params


@dataclass(frozen=True)
class _Clean:
    """Valid, sorted, unique samples and what was dropped on the way."""

    t_ns: IntArray
    gyro: FloatArray
    accel: FloatArray
    n_nan: int
    n_duplicate: int
    n_out_of_order: int


class ImuPreintegrator:
    """Builds ``Preintegrated`` intervals for one IMU mounted at ``T_B_imu`` (the IMU frame in base_link)."""

    def __init__(self, noise: ImuNoiseParams, T_B_imu: npt.ArrayLike | None = None) -> None:
        self.noise = noise
        self.T_B_imu = check_transform(np.eye(4) if T_B_imu is None else T_B_imu, "T_B_imu")
        self._params = make_params(noise, self.T_B_imu, gap=False)
        self._gap_params = make_params(noise, self.T_B_imu, gap=True)
        # The lever arm expressed in the IMU frame, for the angular-acceleration term alpha x r.
        self._r_imu = self.T_B_imu[:3, :3].T @ self.T_B_imu[:3, 3]
        self._max_gap_ns = round(noise.max_sample_gap_s * NS_PER_S)

    def preintegrate(
        self,
        t_ns: npt.ArrayLike,
        gyro_rad_s: npt.ArrayLike,
        accel_m_s2: npt.ArrayLike,
        t0_ns: int,
        t1_ns: int,
        bias: ImuBias,
    ) -> Preintegrated:
        """Preintegrate over [t0_ns, t1_ns] from samples (n,), (n, 3), (n, 3) in the IMU frame."""
        if t1_ns <= t0_ns:
            raise FusionError(f"preintegration interval must have t1 > t0, got {t0_ns} .. {t1_ns} ns")
        clean = self._clean(t_ns, gyro_rad_s, accel_m_s2)
        accel = self._compensate_lever_arm(clean)
        knots, gyro_k, accel_k = _knots(clean.t_ns, clean.gyro, accel, t0_ns, t1_ns)
        gap_ns = _longest_gap(clean.t_ns, t0_ns, t1_ns)
        bridged = gap_ns > self._max_gap_ns
        pim = gtsam.PreintegratedCombinedMeasurements(self._gap_params if bridged else self._params, bias.to_gtsam())
        dt_s = np.diff(knots) / NS_PER_S
        gyro_mid = 0.5 * (gyro_k[1:] + gyro_k[:-1])
        # GTSAM applies each reading with the attitude at the start of its sub-interval; rotating it to the
        # sub-interval's middle makes the step second order (on waves this is ~1 cm/s of velocity per second).
        half_turn = Rotation.from_rotvec(gyro_mid * (0.5 * dt_s)[:, None])
        accel_mid = half_turn.apply(0.5 * (accel_k[1:] + accel_k[:-1]))
        for a, w, dt in zip(accel_mid, gyro_mid, dt_s, strict=True):
            pim.integrateMeasurement(a, w, float(dt))
        return Preintegrated(
            pim=pim,
            t0_ns=int(t0_ns),
            t1_ns=int(t1_ns),
            bias=bias,
            n_used=len(knots) - 2,
            n_nan=clean.n_nan,
            n_duplicate=clean.n_duplicate,
            n_out_of_order=clean.n_out_of_order,
            longest_gap_ns=gap_ns,
            bridged_gap=bridged,
        )

    def _clean(self, t_ns: npt.ArrayLike, gyro_rad_s: npt.ArrayLike, accel_m_s2: npt.ArrayLike) -> _Clean:
        t = np.asarray(t_ns)
        gyro = np.asarray(gyro_rad_s, dtype=np.float64)
        accel = np.asarray(accel_m_s2, dtype=np.float64)
        n = t.shape[0] if t.ndim == 1 else -1
        if n < 0 or gyro.shape != (n, 3) or accel.shape != (n, 3):
            raise FusionError(f"IMU samples: expected t (n,), gyro (n, 3), accel (n, 3); "
                              f"got {t.shape}, {gyro.shape}, {accel.shape}")  # fmt: skip
        if not np.issubdtype(t.dtype, np.integer):
            raise FusionError(f"IMU sample stamps must be integer nanoseconds, got dtype {t.dtype}")
        t = t.astype(np.int64)
        valid = np.all(np.isfinite(gyro), axis=1) & np.all(np.isfinite(accel), axis=1)
        t, gyro, accel = t[valid], gyro[valid], accel[valid]
        if t.size == 0:
            raise FusionError(f"IMU samples: none of the {n} samples is usable (all NaN or none given)")
        n_out_of_order = int(np.count_nonzero(np.diff(t) < 0))
        order = np.argsort(t, kind="stable")
        t, gyro, accel = t[order], gyro[order], accel[order]
        first = np.concatenate(([True], np.diff(t) > 0))  # stable sort: the first of equal stamps came first
        return _Clean(t[first], gyro[first], accel[first], n - int(valid.sum()), int((~first).sum()), n_out_of_order)

    def _compensate_lever_arm(self, clean: _Clean) -> FloatArray:
        """Remove alpha x r from the accelerometer (its integral telescopes, so the derivative's noise does
        not accumulate); GTSAM itself removes the centripetal omega x (omega x r)."""
        if not self.noise.compensate_angular_acceleration or clean.t_ns.size < 2 or not np.any(self._r_imu):
            return clean.accel
        t_s = (clean.t_ns - clean.t_ns[0]) / NS_PER_S
        alpha = np.gradient(clean.gyro, t_s, axis=0)
        return np.asarray(clean.accel - np.cross(alpha, self._r_imu), dtype=np.float64)


def _knots(
    t: IntArray, gyro: FloatArray, accel: FloatArray, t0_ns: int, t1_ns: int
) -> tuple[IntArray, FloatArray, FloatArray]:
    """The interval's breakpoints (t0, the samples strictly inside, t1) and the signal at each."""
    inside = (t > t0_ns) & (t < t1_ns)
    knots = np.concatenate(([t0_ns], t[inside], [t1_ns])).astype(np.int64)
    ends = np.array([t0_ns, t1_ns], dtype=np.float64)
    tf = t.astype(np.float64)

    def at(values: FloatArray) -> FloatArray:
        end_values = np.column_stack([np.interp(ends, tf, values[:, i]) for i in range(3)])
        return np.vstack((end_values[:1], values[inside], end_values[1:]))

    return knots, at(gyro), at(accel)


def _longest_gap(t: IntArray, t0_ns: int, t1_ns: int) -> int:
    """The longest time over [t0, t1] between the samples that bound it (an end with no sample beyond it
    counts from the end itself)."""
    before = t[t <= t0_ns]
    after = t[t >= t1_ns]
    start = before[-1] if before.size else t0_ns
    end = after[0] if after.size else t1_ns
    span = np.concatenate(([start], t[(t > t0_ns) & (t < t1_ns)], [end]))
    return int(np.max(np.diff(span)))


def arrays_from_samples(samples: Sequence[ImuSample]) -> tuple[IntArray, FloatArray, FloatArray]:
    """ImuSample records to the (stamp_ns (n,), gyro (n, 3), accel (n, 3)) arrays ``preintegrate`` takes."""
    t = np.fromiter((s.stamp_ns for s in samples), dtype=np.int64, count=len(samples))
    gyro = np.array([s.angular_velocity_rad_s for s in samples], dtype=np.float64).reshape(-1, 3)
    accel = np.array([s.linear_acceleration_m_s2 for s in samples], dtype=np.float64).reshape(-1, 3)
    return t, gyro, accel
