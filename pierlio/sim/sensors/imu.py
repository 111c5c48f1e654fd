"""A simulated 3DM-GX5-AHRS class IMU: rates and specific force in the IMU frame I, with noise, biases and an
optional AHRS attitude, from the boat's true motion.

Noise model, per axis (design section 5):
- white noise of density N, sampled discretely: sigma = N * sqrt(rate) per sample (the Allan deviation of
  the output is then N / sqrt(tau), as a datasheet's density means);
- a turn-on bias, constant over a run, drawn once per model;
- an in-run bias, a first-order Gauss-Markov process of correlation time T whose Allan hump peaks at the
  datasheet's bias instability: sigma_GM = B / 0.617, the hump sitting at tau ~ 1.89 T (see ``allan``).
  With T = 100 s the analytic total Allan curve stays between 0.77 B and B from tau ~ 10 s to ~ 600 s: the
  flat floor a datasheet plots, drawn by one Gauss-Markov hump instead of flicker noise. Its driving noise
  sigma_GM * sqrt(2 / T) is the bias random walk an estimator's preintegration would be tuned with
  (``*_bias_random_walk_*``).

The AHRS attitude is that of I in a gravity-aligned frame whose yaw is the world's (ENU). The real device
reports NED; we emit the ROS/ENU convention, as the microstrain ROS driver does. Its errors are slowly
varying Gauss-Markov tilts (roll/pitch) and a heading error, applied as a small rotation in the world frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from pydantic import Field
from scipy.spatial.transform import Rotation

from pierlio.core.errors import SimError
from pierlio.core.model import StrictModel
from pierlio.core.timebase import NS_PER_S
from pierlio.drivers.types import ImuSample
from pierlio.sim.motion import GRAVITY_M_S2, BodyMotion
from pierlio.sim.sensors.allan import GaussMarkov, gauss_markov_peak
from pierlio.sim.sensors.mount import Mount

FloatArray = npt.NDArray[np.float64]
UG_M_S2 = GRAVITY_M_S2 * 1e-6  # one micro-g
DEG_H_RAD_S = math.radians(1.0) / 3600.0


class ImuSpec(StrictModel):
    """Datasheet numbers of the IMU (3DM-GX5-AHRS defaults) and its mount on the boat."""

    rate_hz: float = Field(200.0, ge=100.0, le=1000.0)
    gyro_noise_density_deg_s_rthz: float = Field(0.005, ge=0.0)
    gyro_bias_instability_deg_h: float = Field(8.0, ge=0.0)
    gyro_bias_corr_time_s: float = Field(100.0, gt=0.0)
    gyro_turn_on_bias_sigma_deg_s: float = Field(0.05, ge=0.0)
    accel_noise_density_ug_rthz: float = Field(100.0, ge=0.0)
    accel_bias_instability_mg: float = Field(0.04, ge=0.0)
    accel_bias_corr_time_s: float = Field(100.0, gt=0.0)
    accel_turn_on_bias_sigma_mg: float = Field(2.0, ge=0.0)
    output_orientation: bool = True
    ahrs_roll_pitch_sigma_deg: float = Field(0.25, ge=0.0)
    ahrs_roll_pitch_corr_time_s: float = Field(30.0, gt=0.0)
    ahrs_yaw_sigma_deg: float = Field(0.8, ge=0.0)
    ahrs_yaw_corr_time_s: float = Field(300.0, gt=0.0)
    # T_B_I: the IMU frame I in the base frame B (the lever arm of I's origin, and R_B_I).
    mount: Mount = Mount()

    @property
    def period_ns(self) -> int:
        """The sample period on the integer-nanosecond clock (the effective rate is 1e9 / this)."""
        return round(NS_PER_S / self.rate_hz)

    @property
    def effective_rate_hz(self) -> float:
        return NS_PER_S / self.period_ns

    @property
    def gyro_noise_density_rad_s_rthz(self) -> float:
        return math.radians(self.gyro_noise_density_deg_s_rthz)

    @property
    def accel_noise_density_m_s2_rthz(self) -> float:
        return self.accel_noise_density_ug_rthz * UG_M_S2

    @property
    def gyro_bias_gm_sigma_rad_s(self) -> float:
        """Stationary std of the in-run gyro bias: its Allan hump equals the bias instability."""
        return self.gyro_bias_instability_deg_h * DEG_H_RAD_S / gauss_markov_peak()[1]

    @property
    def accel_bias_gm_sigma_m_s2(self) -> float:
        return self.accel_bias_instability_mg * 1e3 * UG_M_S2 / gauss_markov_peak()[1]

    @property
    def gyro_bias_random_walk_rad_s2_rthz(self) -> float:
        """The Gauss-Markov bias's driving noise density, sigma * sqrt(2 / T)."""
        return self.gyro_bias_gm_sigma_rad_s * math.sqrt(2.0 / self.gyro_bias_corr_time_s)

    @property
    def accel_bias_random_walk_m_s3_rthz(self) -> float:
        return self.accel_bias_gm_sigma_m_s2 * math.sqrt(2.0 / self.accel_bias_corr_time_s)

    @property
    def R_B_I(self) -> FloatArray:
        return self.mount.rotation()

    @property
    def T_B_I(self) -> FloatArray:
        return self.mount.matrix()


@dataclass(frozen=True, slots=True)
class ImuBatch:
    """n consecutive IMU outputs, in I; the true total biases (turn-on + in-run) ride along for diagnostics."""

    stamp_ns: npt.NDArray[np.int64]  # (n,)
    gyro_rad_s: FloatArray  # (n, 3)
    accel_m_s2: FloatArray  # (n, 3) specific force, gravity included
    quat_wxyz: FloatArray | None  # (n, 4) AHRS attitude of I in the gravity-aligned ENU frame, w >= 0
    gyro_bias_rad_s: FloatArray  # (n, 3)
    accel_bias_m_s2: FloatArray  # (n, 3)

    def __len__(self) -> int:
        return int(self.stamp_ns.shape[0])


class ImuModel:
    """Stateful IMU emulation: call ``sample`` on consecutive chunks of the truth; the same seed gives the
    same output however the run is chunked (each noise source owns a child generator of ``rng``)."""

    def __init__(self, spec: ImuSpec, rng: np.random.Generator) -> None:
        self.spec = spec
        dt_s = spec.period_ns / NS_PER_S
        gyro_white, accel_white, gyro_bias, accel_bias, ahrs = rng.spawn(5)
        self._gyro_white, self._accel_white = gyro_white, accel_white
        self._gyro_turn_on = math.radians(spec.gyro_turn_on_bias_sigma_deg_s) * gyro_bias.standard_normal(3)
        self._accel_turn_on = spec.accel_turn_on_bias_sigma_mg * 1e3 * UG_M_S2 * accel_bias.standard_normal(3)
        self._gyro_gm = GaussMarkov(spec.gyro_bias_gm_sigma_rad_s, spec.gyro_bias_corr_time_s, dt_s, 3, gyro_bias)
        self._accel_gm = GaussMarkov(spec.accel_bias_gm_sigma_m_s2, spec.accel_bias_corr_time_s, dt_s, 3, accel_bias)
        tilt, yaw = ahrs.spawn(2)
        rp_sigma, yaw_sigma = math.radians(spec.ahrs_roll_pitch_sigma_deg), math.radians(spec.ahrs_yaw_sigma_deg)
        self._tilt_gm = GaussMarkov(rp_sigma, spec.ahrs_roll_pitch_corr_time_s, dt_s, 2, tilt)
        self._yaw_gm = GaussMarkov(yaw_sigma, spec.ahrs_yaw_corr_time_s, dt_s, 1, yaw)
        self._white_scale = math.sqrt(spec.effective_rate_hz)
        self._last_ns: int | None = None

    def sample_times_ns(self, t0_ns: int, t1_ns: int) -> npt.NDArray[np.int64]:
        """The IMU's sample instants in [t0, t1): multiples of the period, so consecutive spans concatenate."""
        period = self.spec.period_ns
        first = -(-t0_ns // period) * period
        return np.arange(first, t1_ns, period, dtype=np.int64)

    def sample(self, motion: BodyMotion) -> ImuBatch:
        """The IMU's outputs at ``motion``'s instants (which must continue the previous chunk's grid)."""
        self._check_times(motion.time_ns)
        n = len(motion)
        gyro_bias = self._gyro_turn_on + self._gyro_gm.next(n)
        accel_bias = self._accel_turn_on + self._accel_gm.next(n)
        gyro_noise = self.spec.gyro_noise_density_rad_s_rthz * self._white_scale
        accel_noise = self.spec.accel_noise_density_m_s2_rthz * self._white_scale
        omega_I, f_I = self.ideal_outputs(motion)
        gyro = omega_I + gyro_bias + gyro_noise * self._gyro_white.standard_normal((n, 3))
        accel = f_I + accel_bias + accel_noise * self._accel_white.standard_normal((n, 3))
        quat = self._ahrs_quat_wxyz(motion) if self.spec.output_orientation else None
        return ImuBatch(motion.time_ns.copy(), gyro, accel, quat, gyro_bias, accel_bias)

    def ideal_outputs(self, motion: BodyMotion) -> tuple[FloatArray, FloatArray]:
        """Error-free (angular rate, specific force) in I. The accelerometer sits at the lever arm r, so it
        also feels the rigid-body terms alpha x r + omega x (omega x r) on top of the motion at B's origin."""
        r = np.asarray(self.spec.mount.translation_m, dtype=np.float64)
        omega, alpha = motion.omega_B, motion.alpha_B
        lever = np.cross(alpha, r) + np.cross(omega, np.cross(omega, r))
        f_B = motion.specific_force_B() + lever
        R_B_I = self.spec.R_B_I
        # Rows are vectors in B; v_I = R_B_I^T v_B, i.e. row @ R_B_I.
        return omega @ R_B_I, f_B @ R_B_I

    def _ahrs_quat_wxyz(self, motion: BodyMotion) -> FloatArray:
        n = len(motion)
        error_W = np.column_stack((self._tilt_gm.next(n), self._yaw_gm.next(n)))
        R_W_I = motion.R_W_B @ self.spec.R_B_I
        xyzw = (Rotation.from_rotvec(error_W) * Rotation.from_matrix(R_W_I)).as_quat()
        wxyz = np.column_stack((xyzw[:, 3], xyzw[:, :3]))
        return np.where(wxyz[:, :1] < 0.0, -wxyz, wxyz)

    def _check_times(self, time_ns: npt.NDArray[np.int64]) -> None:
        """The bias recursions assume one period between samples: refuse gaps, repeats and resets."""
        if time_ns.size == 0:
            return
        period = self.spec.period_ns
        steps = np.diff(time_ns)
        if steps.size and not np.all(steps == period):
            bad = int(np.flatnonzero(steps != period)[0])
            raise SimError(f"IMU samples must be {period} ns apart; step {bad} is {int(steps[bad])} ns "
                           "(sample the motion at ImuModel.sample_times_ns)")  # fmt: skip
        if self._last_ns is not None and int(time_ns[0]) != self._last_ns + period:
            raise SimError(f"IMU chunk starts at {int(time_ns[0])} ns, expected {self._last_ns + period} ns "
                           "(chunks must be consecutive)")  # fmt: skip
        self._last_ns = int(time_ns[-1])


def to_samples(batch: ImuBatch) -> list[ImuSample]:
    """The batch as ImuSample records (the driver-level type every consumer reads)."""
    quats = batch.quat_wxyz.tolist() if batch.quat_wxyz is not None else [None] * len(batch)
    return [
        ImuSample(stamp, (w[0], w[1], w[2]), (f[0], f[1], f[2]), None if q is None else (q[0], q[1], q[2], q[3]))
        for stamp, w, f, q in zip(
            batch.stamp_ns.tolist(), batch.gyro_rad_s.tolist(), batch.accel_m_s2.tolist(), quats, strict=True
        )
    ]
