"""The GNSS factor with the antenna lever arm, the screening of fixes, and the extrapolation to the fix's time.

The factor ties three variables: the keyframe pose T_L_B (X), its velocity v_L (V) and the frame T_ENU_L (E):

    r = T_ENU_L * (p_L_B + R_L_B lever_B + v_L dt) - p_ENU_fix

where dt is the fix's time after the keyframe and lever_B = Exp(omega_B dt) p_B_antenna is the antenna arm
turned by the body's rate over dt: the fix is moved along the keyframe's motion rather than snapped to it
(at 1 m/s, 50 ms is 5 cm; a 0.8 m mast rolling at 0.3 rad/s sweeps 1.2 cm in 50 ms: both more than an RTK
fix's error). omega_B is a constant of the factor, taken from the estimate when the fix is added. What the
extrapolation misses (acceleration, angular acceleration) inflates the fix's covariance.
Jacobians are analytic, in GTSAM's Pose3 tangent convention (rotation then translation, perturbations on
the right: T exp(xi)).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import partial

import gtsam
import numpy as np

from pierlio.core.geodesy import Datum, geodetic_to_enu
from pierlio.drivers.types import FixQuality, GnssFix
from pierlio.fusion import noise
from pierlio.fusion.noise import FloatArray, skew
from pierlio.fusion.params import GnssParams

# Why a fix was or was not used; the smoother logs one per fix.
ACCEPTED, ALIGNING, ALIGNED = "accepted", "aligning", "aligned"
GATE, NO_FIX, QUALITY, SIGMA, NO_COVARIANCE = "gate", "no fix", "quality", "sigma too large", "no covariance"
NOT_INITIALIZED, NAN, TIME_OFFSET = "not initialized", "NaN", "time offset"
REACQUIRED = "outside the gate, but agrees with the fixes before it: the estimate drifted"


@dataclass(frozen=True, slots=True)
class Decision:
    """What became of one measurement. ``mahalanobis`` is the innovation's Mahalanobis distance (not squared)
    when a gate was evaluated, else NaN. Truthy when used."""

    used: bool
    reason: str
    mahalanobis: float = math.nan

    def __bool__(self) -> bool:
        return self.used


@dataclass(frozen=True, slots=True)
class GnssMeasurement:
    """A screened fix in the local ENU frame of the datum."""

    stamp_ns: int
    p_ENU_m: FloatArray  # (3,)
    cov_ENU_m2: FloatArray  # (3, 3), floored
    quality: FixQuality


def fix_covariance(fix: GnssFix) -> FloatArray | None:
    """The fix's ENU covariance; when it is absent (zeros, as NavSatFix's 'unknown') or unusable, one built
    from hAcc/vAcc (hAcc whole on each of east and north, the project's u-blox convention); else None."""
    cov = np.asarray(fix.cov_enu_m2, dtype=np.float64)
    if cov.shape == (3, 3) and np.all(np.isfinite(cov)):
        cov = 0.5 * (cov + cov.T)
        if np.linalg.eigvalsh(cov)[0] > 0.0:
            return cov
    h, v = fix.h_acc_m, fix.v_acc_m
    if h is not None and v is not None and math.isfinite(h) and math.isfinite(v) and h > 0.0 and v > 0.0:
        return np.diag([h * h, h * h, v * v])
    return None


def screen(fix: GnssFix, params: GnssParams, aligning: bool) -> tuple[FloatArray | None, str]:
    """The fix's floored covariance if it may be used, else None and the reason. While aligning (no gate yet)
    the stricter alignment quality and accuracy apply."""
    if not (math.isfinite(fix.lat_deg) and math.isfinite(fix.lon_deg) and math.isfinite(fix.height_m)):
        return None, NAN
    if fix.quality == FixQuality.NO_FIX:
        return None, NO_FIX
    if fix.quality < (params.align_min_fix_quality if aligning else params.min_fix_quality):
        return None, QUALITY
    cov = fix_covariance(fix)
    if cov is None:
        return None, NO_COVARIANCE
    largest_sigma = math.sqrt(float(np.linalg.eigvalsh(cov)[-1]))
    if largest_sigma > (params.align_max_sigma_m if aligning else params.max_sigma_m):
        return None, SIGMA
    return cov + params.sigma_floor_m**2 * np.eye(3), ACCEPTED


def correlation_inflation(params: GnssParams, quality: FixQuality, interval_s: float | None) -> float:
    """The factor on a fix's covariance in the graph: (correlation time / interval since the previous fix),
    at least 1. Without it the chi-square-consistent but shared error of a run of fixes (a float solution's
    0.3 m for seconds at a deck's edge) is averaged as if independent, and pulls a LiDAR-degenerate
    estimate by all of it. The gate still judges each fix by its own covariance."""
    return noise.correlation_inflation(params.correlation.of(quality), interval_s)


def measurement(fix: GnssFix, cov: FloatArray, datum: Datum) -> GnssMeasurement:
    p = geodetic_to_enu([fix.lat_deg, fix.lon_deg, fix.height_m], datum)
    return GnssMeasurement(fix.stamp_ns, np.asarray(p, dtype=np.float64), cov, fix.quality)


def lever_arm(p_B_antenna: FloatArray, omega_B_rad_s: FloatArray, dt_s: float) -> FloatArray:
    """The antenna arm turned by the body rate over dt: Exp(omega dt) p."""
    rotvec = np.asarray(omega_B_rad_s, dtype=np.float64) * dt_s
    return np.asarray(gtsam.Rot3.Expmap(rotvec).rotate(np.asarray(p_B_antenna, dtype=np.float64)), dtype=np.float64)


def antenna_L(T_L_B: gtsam.Pose3, v_L: FloatArray, lever_B: FloatArray, dt_s: float) -> FloatArray:
    """Where the antenna is in L at the fix's time (moved along the keyframe's velocity)."""
    return np.asarray(T_L_B.transformFrom(lever_B), dtype=np.float64) + v_L * dt_s


def residual(
    T_ENU_L: gtsam.Pose3, T_L_B: gtsam.Pose3, v_L: FloatArray, lever_B: FloatArray, dt_s: float, z: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """r (3,) and its Jacobians with respect to X (3x6), V (3x3) and E (3x6)."""
    R_EL = T_ENU_L.rotation().matrix()
    R_LB = T_L_B.rotation().matrix()
    q_L = antenna_L(T_L_B, v_L, lever_B, dt_s)
    r = np.asarray(T_ENU_L.transformFrom(q_L), dtype=np.float64) - z
    H_X = R_EL @ np.hstack((-R_LB @ skew(lever_B), R_LB))
    H_V = R_EL * dt_s
    H_E = np.hstack((-R_EL @ skew(q_L), R_EL))
    return r, H_X, H_V, H_E


def _error(
    z: FloatArray,
    lever_B: FloatArray,
    dt_s: float,
    this: gtsam.CustomFactor,
    values: gtsam.Values,
    jacobians: list[FloatArray] | None,
) -> FloatArray:
    key_x, key_v, key_e = this.keys()
    r, H_X, H_V, H_E = residual(values.atPose3(key_e), values.atPose3(key_x), values.atVector(key_v), lever_B, dt_s, z)
    if jacobians is not None:
        jacobians[0], jacobians[1], jacobians[2] = H_X, H_V, H_E
    return r


def gnss_factor(
    keys: tuple[int, int, int], z: FloatArray, lever_B: FloatArray, dt_s: float, noise: gtsam.noiseModel.Base
) -> gtsam.CustomFactor:
    """The factor on ``keys`` = (X(k), V(k), T_ENU_L) for one measurement ``z`` in ENU."""
    error = partial(_error, np.array(z, dtype=np.float64), np.array(lever_B, dtype=np.float64), float(dt_s))
    return gtsam.CustomFactor(noise, list(keys), error)


def extrapolation_covariance(params: GnssParams, arm_m: float, dt_s: float, rate_age_s: float) -> FloatArray:
    """What moving the fix along the keyframe's motion for dt misses: an acceleration a, (a dt^2 / 2)^2, and an
    angular acceleration alpha acting on the rate's age (half the previous interval, plus dt / 2) over the
    arm, (arm alpha age dt)^2."""
    translation = 0.5 * params.extrapolation_accel_m_s2 * dt_s * dt_s
    rotation = arm_m * params.extrapolation_angular_accel_rad_s2 * (rate_age_s + 0.5 * abs(dt_s)) * abs(dt_s)
    return (translation * translation + rotation * rotation) * np.eye(3)
