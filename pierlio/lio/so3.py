"""Vectorized rotation and rigid-motion helpers (rotation vectors, SO(3)/SE(3) exponentials and logarithms).

Rotation vectors are axis * angle in radians. The se(3) tangent order is the gtsam Pose3 one: rotation first,
then translation, ``xi = [omega, rho]``, with ``Exp(xi) = [[Exp(omega), V(omega) rho], [0, 1]]``. Rotating
many vectors by their own rotation vector is done without building (n, 3, 3) matrices: a sweep has 30k points.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from pierlio.lio import fixed_size

FloatArray = npt.NDArray[np.float64]

_SMALL_ANGLE_RAD = 1e-6  # below this the logarithm's series is exact to double precision
_SERIES_MAX_ANGLE_RAD = fixed_size.SERIES_MAX_ANGLE_RAD


def _sin_coefficients(theta2: FloatArray) -> tuple[FloatArray, FloatArray]:
    """sin(t)/t and (1 - cos t)/t^2 from t^2: a short series when every angle is small (the per-point case:
    a point's rotation from its IMU knot is a milliradian), sinc otherwise; both exact at zero."""
    if theta2.size == 0 or float(np.max(theta2)) < _SERIES_MAX_ANGLE_RAD**2:
        return 1.0 - theta2 / 6.0 * (1.0 - theta2 / 20.0), 0.5 - theta2 / 24.0 * (1.0 - theta2 / 30.0)
    theta = np.sqrt(theta2)
    half = np.sinc(theta / (2 * np.pi))  # sin(t/2) / (t/2)
    return np.sinc(theta / np.pi), 0.5 * half * half


def _coefficients(theta: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """sin(t)/t, (1 - cos t)/t^2, (t - sin t)/t^3, the last by its Taylor series near zero."""
    a, b = _sin_coefficients(theta * theta)
    small = theta < 1e-3
    t = np.where(small, 1.0, theta)
    c = np.where(small, 1.0 / 6.0 - theta * theta / 120.0, (t - np.sin(t)) / (t * t * t))
    return a, b, c


def _norm2(v: FloatArray) -> FloatArray:
    return np.asarray(np.einsum("...i,...i->...", v, v), dtype=np.float64)


def cross(a: FloatArray, b: FloatArray) -> FloatArray:
    """Row-wise a x b for (n, 3) arrays (cheaper than np.cross on many short rows)."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)


def rotate(rotvec: FloatArray, vectors: FloatArray) -> FloatArray:
    """(n, 3) each row of ``vectors`` rotated by its own rotation vector (Rodrigues, no matrices)."""
    a, b = _sin_coefficients(_norm2(rotvec))
    wxv = cross(rotvec, vectors)
    return np.asarray(vectors + a[..., None] * wxv + b[..., None] * cross(rotvec, wxv), dtype=np.float64)


def _skew_one(x: float, y: float, z: float) -> FloatArray:
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def exp_so3(rotvec: FloatArray) -> FloatArray:
    """(..., 3, 3) rotation matrices of rotation vectors (..., 3)."""
    rotvec = np.asarray(rotvec, dtype=np.float64)
    if rotvec.shape == (3,):
        return fixed_size.exp_so3(rotvec)  # one rotation: compiled, numpy's per-call cost is all of it
    a, b = _sin_coefficients(_norm2(rotvec))
    K = skew(rotvec)
    eye = np.broadcast_to(np.eye(3), K.shape)
    return np.asarray(eye + a[..., None, None] * K + b[..., None, None] * (K @ K), dtype=np.float64)


def log_so3(R: FloatArray) -> FloatArray:
    """(3,) the rotation vector of one rotation matrix (robust near 0 and pi)."""
    cos_theta = min(max((float(R[0, 0]) + float(R[1, 1]) + float(R[2, 2]) - 1.0) / 2.0, -1.0), 1.0)
    theta = math.acos(cos_theta)
    w = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]], dtype=np.float64)
    if theta < _SMALL_ANGLE_RAD:
        return 0.5 * w
    if np.pi - theta < 1e-4:
        # Near pi the antisymmetric part vanishes: take the axis from the symmetric part instead.
        B = (R + np.eye(3)) / 2.0
        axis = B[int(np.argmax(np.diag(B)))]
        axis = axis / np.linalg.norm(axis)
        if np.dot(axis, w) < 0.0:
            axis = -axis
        return np.asarray(theta * axis, dtype=np.float64)
    return (theta / (2.0 * math.sin(theta))) * w


def matvec(M: FloatArray, v: FloatArray) -> FloatArray:
    """(n, 3) M_i @ v_i for stacks (n, 3, 3) and (n, 3), column by column (batched matmul of 3x3 is slow)."""
    return np.asarray(M[:, :, 0] * v[:, 0:1] + M[:, :, 1] * v[:, 1:2] + M[:, :, 2] * v[:, 2:3], dtype=np.float64)


def skew(v: FloatArray) -> FloatArray:
    """(..., 3, 3) the cross-product matrices of vectors (..., 3)."""
    v = np.asarray(v, dtype=np.float64)
    zero = np.zeros(v.shape[:-1])
    x, y, z = v[..., 0], v[..., 1], v[..., 2]
    rows = [zero, -z, y, z, zero, -x, -y, x, zero]
    return np.stack(rows, axis=-1).reshape(*v.shape[:-1], 3, 3)


def exp_se3_apply(xi: FloatArray, points: FloatArray) -> FloatArray:
    """(n, 3) each point moved by its own twist Exp(xi_i) (xi (n, 6) = [omega, rho]), without matrices."""
    omega, rho = xi[:, :3], xi[:, 3:]
    _, b, c = _coefficients(np.sqrt(_norm2(omega)))
    wxr = cross(omega, rho)
    translation = rho + b[:, None] * wxr + c[:, None] * cross(omega, wxr)  # V(omega) rho
    return rotate(omega, points) + translation


def exp_se3(xi: FloatArray) -> FloatArray:
    """(4, 4) the rigid transform Exp(xi) of one twist (6,) = [omega, rho] (compiled: ``fixed_size``)."""
    return fixed_size.exp_se3(xi)


def log_se3(T: FloatArray) -> FloatArray:
    """(6,) the twist [omega, rho] with Exp(xi) = T."""
    omega = log_so3(T[:3, :3])
    x, y, z = (float(c) for c in omega)
    theta2 = x * x + y * y + z * z
    # V^-1 = I - K/2 + e K^2 in closed form, e = (1 - t sin t / (2 (1 - cos t))) / t^2 (its series near 0).
    if theta2 < _SERIES_MAX_ANGLE_RAD**2:
        e = 1.0 / 12.0 + theta2 / 720.0 + theta2 * theta2 / 30240.0
    else:
        theta = math.sqrt(theta2)
        e = (1.0 - theta * math.sin(theta) / (2.0 * (1.0 - math.cos(theta)))) / theta2
    K = _skew_one(x, y, z)
    V_inv = np.eye(3) - 0.5 * K + e * (K @ K)
    return np.concatenate([omega, V_inv @ T[:3, 3]])


def inverse(T: FloatArray) -> FloatArray:
    """(4, 4) the inverse of a rigid transform (transpose, not a general matrix inverse)."""
    out = np.eye(4)
    out[:3, :3] = T[:3, :3].T
    out[:3, 3] = -T[:3, :3].T @ T[:3, 3]
    return out


def transform(R: FloatArray, p: FloatArray) -> FloatArray:
    """(4, 4) from a rotation (3, 3) and a translation (3,)."""
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = p
    return T


def project_to_so3(R: FloatArray) -> FloatArray:
    """The nearest rotation matrix (SVD; compiled: ``fixed_size``), to remove rounding drift after many
    products."""
    return fixed_size.project_to_so3(R)


def orthonormalized(T: FloatArray) -> FloatArray:
    """A copy of the (4, 4) pose with its rotation projected onto SO(3): kiss-icp's Sophus aborts the whole
    process on a rotation a few 1e-12 off orthogonal, which a pose composed over many products becomes."""
    out = np.array(T, dtype=np.float64)
    out[:3, :3] = project_to_so3(out[:3, :3])
    return out


def adjoint(T: FloatArray) -> FloatArray:
    """(6, 6) the adjoint of a pose in the gtsam Pose3 tangent order [rotation, translation]:
    T Exp(xi) = Exp(Ad(T) xi) T."""
    R, p = T[:3, :3], T[:3, 3]
    Ad = np.zeros((6, 6))
    Ad[:3, :3] = R
    Ad[3:, 3:] = R
    Ad[3:, :3] = skew(p) @ R
    return Ad
