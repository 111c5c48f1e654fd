"""The back end's parameters, with units in every name.

The IMU defaults are the simulated 3DM-GX5 numbers (what ``pierlio.sim.sensors.imu.ImuSpec`` emits) inflated
as estimators do: white noise x2, bias random walk x3, turn-on bias sigma x2. The inflation absorbs what the
factor graph does not model (the in-run bias is a Gauss-Markov process, not a random walk; vibration; the
trapezoidal integration of a 200 Hz signal on waves) and keeps the IMU from overruling the LiDAR on a
sample of bad luck. A real user configures their own device's datasheet numbers.

The smoother is plain iSAM2, not a fixed-lag smoother: a loop closure on the way back out from under the
pier relates a keyframe to one a minute or more old, and a fixed lag would have marginalized it (a lag
long enough to keep it costs what iSAM2 costs, without iSAM2's exact relinearization of old states).
"""

from __future__ import annotations

import math
from typing import Literal

from pydantic import Field, model_validator

from pierlio.core.geodesy import Datum
from pierlio.core.model import StrictModel
from pierlio.drivers.types import FixQuality

SIM_GYRO_NOISE_RAD_S_RTHZ = math.radians(0.005)  # 8.73e-5
SIM_ACCEL_NOISE_M_S2_RTHZ = 100e-6 * 9.80665  # 9.81e-4
SIM_GYRO_BIAS_RW_RAD_S2_RTHZ = 8.9e-6
SIM_ACCEL_BIAS_RW_M_S3_RTHZ = 9.0e-5
SIM_GYRO_TURN_ON_SIGMA_RAD_S = math.radians(0.05)
SIM_ACCEL_TURN_ON_SIGMA_M_S2 = 2e-3 * 9.80665
WHITE_INFLATION, WALK_INFLATION, TURN_ON_INFLATION = 2.0, 3.0, 2.0

QualityName = Literal["single", "dgnss", "rtk_float", "rtk_fixed"]
_QUALITY = {
    "single": FixQuality.SINGLE,
    "dgnss": FixQuality.DGNSS,
    "rtk_float": FixQuality.RTK_FLOAT,
    "rtk_fixed": FixQuality.RTK_FIXED,
}


class ImuNoiseParams(StrictModel):
    """Continuous-time noise densities of the IMU, its initial bias uncertainty, and how gaps are bridged."""

    gyro_noise_density_rad_s_rthz: float = Field(WHITE_INFLATION * SIM_GYRO_NOISE_RAD_S_RTHZ, gt=0.0)
    accel_noise_density_m_s2_rthz: float = Field(WHITE_INFLATION * SIM_ACCEL_NOISE_M_S2_RTHZ, gt=0.0)
    gyro_bias_random_walk_rad_s2_rthz: float = Field(WALK_INFLATION * SIM_GYRO_BIAS_RW_RAD_S2_RTHZ, gt=0.0)
    accel_bias_random_walk_m_s3_rthz: float = Field(WALK_INFLATION * SIM_ACCEL_BIAS_RW_M_S3_RTHZ, gt=0.0)
    gyro_bias_initial_sigma_rad_s: float = Field(TURN_ON_INFLATION * SIM_GYRO_TURN_ON_SIGMA_RAD_S, gt=0.0)
    accel_bias_initial_sigma_m_s2: float = Field(TURN_ON_INFLATION * SIM_ACCEL_TURN_ON_SIGMA_M_S2, gt=0.0)
    gravity_m_s2: float = Field(9.80665, gt=9.7, lt=9.9)
    # GTSAM's integration covariance (position from velocity): a small floor, not a tuning knob.
    integration_sigma_m_s_rthz: float = Field(1e-4, gt=0.0)
    # A stretch without samples longer than this is a gap: preintegrated across, but with the densities below,
    # the size of the boat's own motion on waves, so the factor stops claiming to know what happened.
    max_sample_gap_s: float = Field(0.05, gt=0.0)
    gap_gyro_noise_density_rad_s_rthz: float = Field(0.3, gt=0.0)
    gap_accel_noise_density_m_s2_rthz: float = Field(1.0, gt=0.0)
    # GTSAM corrects a lever arm for the centripetal term only; this removes the angular-acceleration term too.
    compensate_angular_acceleration: bool = True


class InitialPriorSigmas(StrictModel):
    """1-sigma priors on the first keyframe. Position and yaw fix L's gauge (L starts at the first pose, with
    its heading); roll/pitch come from a gravity estimate, so the IMU may still correct them."""

    roll_pitch_rad: float = Field(0.05, ge=1e-6, le=math.pi)
    yaw_rad: float = Field(1e-3, ge=1e-6, le=math.pi)
    position_m: float = Field(1e-3, ge=1e-6, le=1e3)
    velocity_m_s: float = Field(0.5, ge=1e-6, le=100.0)


class SmootherParams(StrictModel):
    """iSAM2's relinearization: every ``relinearize_skip`` updates, variables whose correction exceeds the
    threshold (in tangent units: rad, m, m/s) are relinearized."""

    # 0.1 (LIO-SAM's too), not 0.01: at 0.01 the velocities and water levels of the last tens of seconds
    # crossed it on every update (100-260 variables relinearized, each re-eliminating its path to the root:
    # 11 ms per update on os_s9, 2 ms at 0.1). iSAM2 still solves for the full correction; only the
    # linearization point lags, and ATE in waves and under the pier was unchanged (up30 0.036, os30 0.028).
    relinearize_threshold: float = Field(0.1, gt=0.0)
    # The biases in their own units: at 0.1 (10 mg, 5.7 deg/s, wider than the biases themselves) they were
    # never relinearized. At these, on 30 simulated runs, the mean first-pose ATE (GNSS off) went 0.062 ->
    # 0.056 m (17 of 30 better; beam seas 0.135 -> 0.069 and 0.229 -> 0.190, up20 0.128 -> 0.098; worst
    # f_os41 0.057 -> 0.071), at the same cost. Tighter (2 mg, 0.02 deg/s) was no better (0.061); so were
    # 0.01 on the poses' rotations or the velocities. iSAM2 still stops well short of its graph's optimum (a
    # batch Levenberg-Marquardt from its estimate cut the cost 4x), but that moves the positions by ~5 %.
    relinearize_threshold_accel_bias_m_s2: float = Field(0.005, gt=0.0)
    relinearize_threshold_gyro_bias_rad_s: float = Field(0.001, gt=0.0)
    relinearize_skip: int = Field(1, ge=1)
    # iSAM2's back-substitution stops below a clique whose solution changed by less than this (GTSAM's
    # default). Along a weakly held stretch (under the deck, along the pier) each new state shifts the whole
    # stretch by millimetres, and every update re-solves all of it. On an 80 s under-pier run (h_up12, loops
    # off) the first read after an update grew from 0.16 to 0.76 ms by 70 s; at 0.01 it stayed at 0.05 ms.
    # Three interleaved runs each: up20 5.60 -> 5.24 ms/scan, h_up12 5.76 -> 5.34. Not adopted: the threshold
    # is one number for every tangent unit (10 mrad of attitude, 0.01 rad/s of gyro bias at 0.01). Below it,
    # an older state's estimate is not refreshed, and the lag can build up over updates. The run's own
    # read-out is exact anyway (GraphCore.solve_fully), but what reads older states during the run is not:
    # loop closure's submap and its relative pose, GNSS gating, a divergence restart. On the synthetic
    # 40 s run of tests/fusion/test_smoother.py the worst tilt read without the full solve went from 0.06 deg to
    # 0.15. On 26 simulated bags, GNSS off, in open water it was worse on 3 of 7 (0.125 -> 0.151 m at
    # worst); the ENU error and the under-pier runs were within 3 mm (2026-12-22).
    wildfire_threshold: float = Field(0.001, ge=0.0)
    # Check only the variables near the top of the Bayes tree for relinearization (GTSAM's speed option:
    # without it every update scans every variable).
    partial_relinearization_check: bool = True
    # QR, not Cholesky: Cholesky of the normal equations squares the condition number of the IMU factors'
    # information, and on a 40 s synthetic run GTSAM 4.3 reported an indeterminate system after ~220
    # keyframes with Cholesky and never with QR. On the evaluation sweeps (2026-12-21) Cholesky could not
    # start the smoother on any calm open-sea square (no trajectory on 4 of 4), for 25-35 % less smoother time.
    factorization: Literal["cholesky", "qr"] = "qr"
    # A loop closure or the GNSS alignment moves many states at once: iterate more then (iSAM2 takes one
    # Gauss-Newton step per update), until the latest pose moves less than the tolerance.
    max_iterations_after_correction: int = Field(10, ge=0, le=100)
    convergence_tolerance_m: float = Field(1e-4, gt=0.0)


class RobustKernel(StrictModel):
    """An M-estimator on the whitened residual; ``width`` is in sigmas."""

    kind: Literal["none", "huber", "cauchy"]
    width: float = Field(1.345, gt=0.0)


class DatumConfig(StrictModel):
    lat_deg: float = Field(ge=-90.0, le=90.0)
    lon_deg: float = Field(ge=-180.0, le=180.0)
    h_m: float = 0.0

    def datum(self) -> Datum:
        return Datum(self.lat_deg, self.lon_deg, self.h_m)


class CorrelationTimes(StrictModel):
    """How long a receiver's error stays the same, per solution quality: multipath and a float ambiguity
    change over tens of seconds, atmospheric residuals of a single-point fix over minutes. Fixes closer
    together than this are not independent measurements."""

    rtk_fixed_s: float = Field(2.0, ge=0.0)
    rtk_float_s: float = Field(20.0, ge=0.0)
    dgnss_s: float = Field(30.0, ge=0.0)
    single_s: float = Field(60.0, ge=0.0)

    def of(self, quality: FixQuality) -> float:
        times = {FixQuality.RTK_FIXED: self.rtk_fixed_s, FixQuality.RTK_FLOAT: self.rtk_float_s,
                 FixQuality.DGNSS: self.dgnss_s}  # fmt: skip
        return times.get(quality, self.single_s)


class GnssParams(StrictModel):
    """Which fixes are used, how they are gated and weighted, and how T_ENU_L is created."""

    min_quality: QualityName = "single"
    max_sigma_m: float = Field(5.0, gt=0.0)  # the largest 1-sigma axis of a usable fix's covariance
    sigma_floor_m: float = Field(0.005, ge=0.0)  # receivers over-claim: no fix is trusted beyond this
    # Chi-square gate on the 3-D innovation against the estimate plus its covariance.
    gate_probability: float = Field(0.999, gt=0.5, lt=1.0)
    kernel: RobustKernel = RobustKernel(kind="huber", width=1.345)
    # A fix is attached to a keyframe at most this far in time, moved along the keyframe's velocity and
    # rate; the unmodelled (angular) acceleration over that offset inflates its covariance.
    max_time_offset_s: float = Field(0.25, ge=0.0)
    extrapolation_accel_m_s2: float = Field(2.0, ge=0.0)
    extrapolation_angular_accel_rad_s2: float = Field(2.0, ge=0.0)
    # Alignment: fixes of at least this quality and accuracy (and no gate) until the antenna has travelled
    # this far horizontally; then T_ENU_L is solved for in closed form and gating starts.
    align_min_quality: QualityName = "rtk_float"
    align_max_sigma_m: float = Field(0.5, gt=0.0)
    align_baseline_m: float = Field(3.0, gt=0.0)
    # The fit's outlier check allows the odometry this much drift over the buffered stretch.
    align_slack_m: float = Field(0.1, ge=0.0)
    # T_ENU_L's prior. Yaw and translation are left to the fixes (the weak sigmas only keep the system
    # determinate). Roll and pitch are all but zero: L's z is gravity by construction (the IMU factors' gravity
    # is fixed in L), and ENU's up is the ellipsoid normal, off the plumb line by arc seconds (the deflection
    # of the vertical, at most ~1e-4 rad). At 0.01 rad the 3-4 m of open water before the pier let the fixes'
    # correlated vertical errors tilt T_ENU_L, and the ENU error under the deck grew with the distance; at
    # 0.001, on 26 bags with GNSS (the 20 evaluation bags and six under-pier variants), the ENU error was
    # lower on 15, within 3 mm on 10 and 8 mm higher on one (0.048 -> 0.020, 0.089 -> 0.039, 0.110 -> 0.063 m
    # under the deck), the first-pose ATE lower on 5, within 3 mm on 17 and up to 9 mm higher on 4.
    enu_roll_pitch_sigma_rad: float = Field(0.001, gt=0.0, le=1.0)
    enu_yaw_sigma_rad: float = Field(3.0, gt=0.0)
    enu_position_sigma_m: float = Field(100.0, gt=0.0)
    datum: DatumConfig | None = None  # None: the first usable fix
    # A lockout (fusion/reacquire.py): after this long of refused fixes of at least ``reacquire_min_quality``
    # whose innovations agree with one another (within their covariances and ``align_slack_m``), those fixes
    # are used, as it is the estimate that drifted. None: the gate alone decides.
    reacquire_after_s: float | None = Field(3.0, gt=0.0)
    reacquire_min_quality: QualityName = "rtk_fixed"
    # Each fix's weight in the graph is divided by (correlation time / fix interval), so that one
    # correlation time of fixes carries the information of one fix, not of all of them.
    correlation: CorrelationTimes = CorrelationTimes()

    @property
    def min_fix_quality(self) -> FixQuality:
        return _QUALITY[self.min_quality]

    @property
    def align_min_fix_quality(self) -> FixQuality:
        return _QUALITY[self.align_min_quality]

    @property
    def reacquire_min_fix_quality(self) -> FixQuality:
        return _QUALITY[self.reacquire_min_quality]

    @model_validator(mode="after")
    def _alignment_is_stricter(self) -> GnssParams:
        if self.align_min_fix_quality < self.min_fix_quality or self.align_max_sigma_m > self.max_sigma_m:
            raise ValueError("alignment must be at least as strict as use: align_min_quality >= min_quality "
                             "and align_max_sigma_m <= max_sigma_m")  # fmt: skip
        return self


class LoopParams(StrictModel):
    """Loop closures are verified by the front end; here they get a robust kernel (Cauchy at its 95 %
    efficiency width) and, optionally, a chi-square gate on the relative pose against the estimate. The gate
    is off by default: registration covariances are usually overconfident, and an overconfident odometry
    makes a true loop after a long drift look like an outlier."""

    kernel: RobustKernel = RobustKernel(kind="cauchy", width=2.3849)
    gate_probability: float | None = Field(None, gt=0.5, lt=1.0)


class LidarFactorParams(StrictModel):
    """LiDAR odometry / scan-to-map factors; their covariance comes from the registration."""

    kernel: RobustKernel = RobustKernel(kind="none")


class FusionParams(StrictModel):
    imu: ImuNoiseParams = ImuNoiseParams()
    initial: InitialPriorSigmas = InitialPriorSigmas()
    smoother: SmootherParams = SmootherParams()
    gnss: GnssParams = GnssParams()
    loops: LoopParams = LoopParams()
    lidar: LidarFactorParams = LidarFactorParams()
