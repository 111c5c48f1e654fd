"""The optional AHRS roll/pitch factor: where the AHRS says "up" is in the body, never its yaw.

An AHRS (the 3DM-GX5's own filter) reports the IMU's orientation in a gravity-aligned frame, ENU and FLU
(the MIP driver converts). Its yaw is magnetic and drifts near a steel pier, so only the up direction it
implies is used: u_B = R_B_I R_W_I^T e_z, the world's up in base_link. The estimate's up is u_B(X) =
R_L_B^T e_z (L is gravity-aligned too). The residual is the estimate's up in a tangent basis (b1, b2) of
the measured one, two numbers that are zero when the two agree and do not see a rotation about up.

Under a right perturbation R Exp(omega), u = R^T e_z moves to Exp(-omega) u, i.e. by u x omega: the
Jacobian is [b1; b2] skew(u), and nothing for the translation.

An AHRS's tilt error is not white: it wanders over tens of seconds (the simulator's model: 0.25 deg, 30 s
Gauss-Markov). A factor at every state with the sensor's sigma would count the same error a hundred times.
Each factor's sigma is therefore inflated by sqrt(correlation time / interval since the previous factor),
so that one correlation time's worth of factors carries about one measurement's information.
"""

from __future__ import annotations

import math

import gtsam
import numpy as np

from pierlio.fusion.errors import FusionError
from pierlio.fusion.noise import FloatArray, skew


def up_in_base(quat_wxyz: tuple[float, float, float, float], R_B_imu: FloatArray) -> FloatArray:
    """(3,) the world's up in base_link from an AHRS orientation of the IMU in ENU (w, x, y, z)."""
    q = np.asarray(quat_wxyz, dtype=np.float64)
    norm = float(np.linalg.norm(q)) if q.shape == (4,) else float("nan")
    if not math.isfinite(norm) or abs(norm - 1.0) > 1e-3:
        raise FusionError(f"AHRS quaternion {tuple(q.tolist())} is not a finite unit quaternion")
    w, x, y, z = q / norm
    # The third row of R_W_I: the world's z axis in the IMU frame.
    up_I = np.array([2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y)])
    return np.asarray(R_B_imu @ up_I, dtype=np.float64)


def inflated_sigma(sigma_rad: float, correlation_time_s: float, interval_s: float) -> float:
    """The per-factor sigma for factors ``interval_s`` apart on an error correlated over ``correlation_time_s``."""
    return sigma_rad * math.sqrt(max(correlation_time_s / max(interval_s, 1e-9), 1.0))


def _tangent_basis(u: FloatArray) -> FloatArray:
    """(2, 3) two unit vectors orthogonal to the unit vector u and to each other."""
    seed = np.array([1.0, 0.0, 0.0]) if abs(u[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    b1 = np.cross(u, seed)
    b1 /= np.linalg.norm(b1)
    return np.vstack([b1, np.cross(u, b1)])


def tilt_factor(key_x: int, up_B: FloatArray, sigma_rad: float) -> gtsam.CustomFactor:
    """A roll/pitch factor on pose ``key_x``: its up direction against the measured ``up_B`` (unit, in B)."""
    u_meas = np.asarray(up_B, dtype=np.float64)
    u_meas = u_meas / np.linalg.norm(u_meas)
    basis = _tangent_basis(u_meas)

    def error(this: gtsam.CustomFactor, values: gtsam.Values, jacobians: list[FloatArray] | None) -> FloatArray:
        u = values.atPose3(this.keys()[0]).rotation().matrix()[2, :]  # R_L_B^T e_z
        if jacobians is not None:
            jacobians[0] = np.hstack([basis @ skew(u), np.zeros((2, 3))])
        return np.asarray(basis @ u, dtype=np.float64)

    return gtsam.CustomFactor(gtsam.noiseModel.Isotropic.Sigma(2, sigma_rad), [key_x], error)
