"""The boat's true motion as arrays at arbitrary instants: what every simulated sensor samples.

Frames: W is the simulator's world (ENU at the scenario's datum, z = 0 the mean water level); B is the
boat's base frame at its centre of gravity (REP-103: x forward, y left, z up). R_W_B is the attitude
Rz(yaw) Ry(pitch) Rx(roll), the ZYX convention of the dynamics.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]
GRAVITY_M_S2 = 9.80665


@dataclass(frozen=True)
class BodyMotion:
    """n samples of the base frame's motion; every array's first axis is time.

    ``a_W`` is the kinematic acceleration (gravity not included); a strapdown accelerometer at the origin
    of B measures ``R_W_B.T @ (a_W + [0, 0, g])``.
    """

    time_ns: npt.NDArray[np.int64]  # (n,) absolute
    p_W: FloatArray  # (n, 3) position of B's origin in W
    R_W_B: FloatArray  # (n, 3, 3)
    v_W: FloatArray  # (n, 3) velocity of B's origin, in W
    a_W: FloatArray  # (n, 3) acceleration of B's origin, in W
    omega_B: FloatArray  # (n, 3) angular velocity of B relative to W, in B
    alpha_B: FloatArray  # (n, 3) angular acceleration, in B

    def __len__(self) -> int:
        return int(self.time_ns.shape[0])

    def specific_force_B(self) -> FloatArray:
        """(n, 3) what an ideal accelerometer at B's origin reads (gravity included: +g on z when level)."""
        f_W = self.a_W + np.array([0.0, 0.0, GRAVITY_M_S2])
        return np.asarray(np.einsum("nji,nj->ni", self.R_W_B, f_W), dtype=np.float64)


def rotation_zyx(roll: FloatArray, pitch: FloatArray, yaw: FloatArray) -> FloatArray:
    """(n, 3, 3) Rz(yaw) Ry(pitch) Rx(roll), vectorized."""
    cr, sr, cp, sp, cy, sy = np.cos(roll), np.sin(roll), np.cos(pitch), np.sin(pitch), np.cos(yaw), np.sin(yaw)
    rows = [
        cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr,
        sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr,
        -sp, cp * sr, cp * cr,
    ]  # fmt: skip
    return np.stack(rows, axis=-1).reshape(*np.shape(roll), 3, 3)


def rotate_zyx(vectors: FloatArray, euler: FloatArray) -> FloatArray:
    """Rz(yaw) Ry(pitch) Rx(roll) applied to each row of ``vectors`` (n, 3) with its own ``euler`` (n, 3).

    Three plane rotations in sequence: far cheaper than building n matrices when n is a sweep's points.
    """
    x, y, z = vectors[:, 0], vectors[:, 1], vectors[:, 2]
    cr, sr = np.cos(euler[:, 0]), np.sin(euler[:, 0])
    y, z = cr * y - sr * z, sr * y + cr * z
    cp, sp = np.cos(euler[:, 1]), np.sin(euler[:, 1])
    x, z = cp * x + sp * z, -sp * x + cp * z
    cy, sy = np.cos(euler[:, 2]), np.sin(euler[:, 2])
    x, y = cy * x - sy * y, sy * x + cy * y
    return np.stack([x, y, z], axis=1)


def euler_rates_to_body(roll: FloatArray, pitch: FloatArray, rates: FloatArray) -> FloatArray:
    """(n, 3) body angular velocity from ZYX Euler angles and their rates (roll_dot, pitch_dot, yaw_dot)."""
    sr, cr, sp, cp = np.sin(roll), np.cos(roll), np.sin(pitch), np.cos(pitch)
    rd, pd, yd = rates[..., 0], rates[..., 1], rates[..., 2]
    return np.stack([rd - yd * sp, pd * cr + yd * sr * cp, -pd * sr + yd * cr * cp], axis=-1)
