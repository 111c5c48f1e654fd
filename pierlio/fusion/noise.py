"""Checked conversions between the caller's numpy poses and covariances and GTSAM's types.

Every pose and covariance that enters the graph passes through here, so a NaN, a non-rotation or a
covariance that is not positive definite is refused with a message naming it, before GTSAM would turn it
into an indeterminate system or a silent NaN estimate.
"""

from __future__ import annotations

import gtsam
import numpy as np
import numpy.typing as npt

from pierlio.fusion.errors import FusionError
from pierlio.fusion.params import RobustKernel

FloatArray = npt.NDArray[np.float64]
_ROTATION_TOL = 1e-6
_EYE3 = np.eye(3)
_LAST_ROW = np.array([0.0, 0.0, 0.0, 1.0])
_SYMMETRY_TOL = 1e-9
# Smallest eigenvalue relative to the largest: below this a covariance is singular in double precision.
_CONDITION_FLOOR = 1e-14


def check_transform(T: npt.ArrayLike, what: str) -> FloatArray:
    """A 4x4 rigid transform as float64, or a FusionError saying what is wrong with it."""
    M = np.asarray(T, dtype=np.float64)
    if M.shape != (4, 4):
        raise FusionError(f"{what}: expected a 4x4 transform, got shape {M.shape}")
    if not np.all(np.isfinite(M)):
        raise FusionError(f"{what}: transform has non-finite entries")
    R = M[:3, :3]
    # np.allclose's test (|a - b| <= atol + 1e-5 |b|) written out: allclose itself cost ~20x the arithmetic,
    # and every pose entering the graph passes here.
    if not (np.abs(R.T @ R - _EYE3) <= _ROTATION_TOL + 1e-5 * _EYE3).all() or np.linalg.det(R) < 0.0:
        raise FusionError(f"{what}: the upper-left 3x3 block is not a rotation")
    if not (np.abs(M[3] - _LAST_ROW) <= 1e-8 + 1e-5 * _LAST_ROW).all():
        raise FusionError(f"{what}: the last row must be [0, 0, 0, 1]")
    return M


def check_vector(v: npt.ArrayLike, n: int, what: str) -> FloatArray:
    a = np.asarray(v, dtype=np.float64).reshape(-1)
    if a.shape != (n,) or not np.all(np.isfinite(a)):
        raise FusionError(f"{what}: expected {n} finite numbers, got {np.asarray(v).tolist()!r}")
    return a


def check_covariance(cov: npt.ArrayLike, n: int, what: str) -> FloatArray:
    """An n x n symmetric positive definite covariance (symmetrized), or a FusionError."""
    C = np.asarray(cov, dtype=np.float64)
    if C.shape != (n, n):
        raise FusionError(f"{what}: expected a {n}x{n} covariance, got shape {C.shape}")
    if not np.all(np.isfinite(C)):
        raise FusionError(f"{what}: covariance has non-finite entries")
    scale = max(float(np.max(np.abs(C))), 1e-300)
    if np.max(np.abs(C - C.T)) > _SYMMETRY_TOL * scale:
        raise FusionError(f"{what}: covariance is not symmetric")
    C = 0.5 * (C + C.T)
    eig = np.linalg.eigvalsh(C)
    if eig[0] <= _CONDITION_FLOOR * eig[-1] or eig[-1] <= 0.0:
        raise FusionError(f"{what}: covariance is not positive definite (eigenvalues {eig[0]:.3g}..{eig[-1]:.3g})")
    return C


def pose3(T: npt.ArrayLike, what: str) -> gtsam.Pose3:
    return gtsam.Pose3(check_transform(T, what))


def matrix(pose: gtsam.Pose3) -> FloatArray:
    return np.asarray(pose.matrix(), dtype=np.float64)


def gaussian(cov: FloatArray) -> gtsam.noiseModel.Base:
    """A full Gaussian noise model from a checked covariance."""
    return gtsam.noiseModel.Gaussian.Covariance(cov)


def diagonal(sigmas: npt.ArrayLike) -> gtsam.noiseModel.Base:
    return gtsam.noiseModel.Diagonal.Sigmas(np.asarray(sigmas, dtype=np.float64))


def robust(kernel: RobustKernel, base: gtsam.noiseModel.Base) -> gtsam.noiseModel.Base:
    """``base`` wrapped in the configured M-estimator (or unchanged for ``none``)."""
    if kernel.kind == "none":
        return base
    estimator = (
        gtsam.noiseModel.mEstimator.Huber.Create(kernel.width)
        if kernel.kind == "huber"
        else gtsam.noiseModel.mEstimator.Cauchy.Create(kernel.width)
    )
    return gtsam.noiseModel.Robust.Create(estimator, base)


def correlation_inflation(correlation_time_s: float, interval_s: float | None) -> float:
    """The factor on a measurement's covariance when measurements come closer together than their errors
    decorrelate: (correlation time / interval since the previous one), at least 1, so that one correlation
    time of them carries the information of one. 1 for the first (``interval_s`` None) or a non-positive
    interval."""
    if interval_s is None or not interval_s > 0.0:
        return 1.0
    return max(1.0, correlation_time_s / interval_s)


def skew(v: FloatArray) -> FloatArray:
    """[v]x, the cross-product matrix: skew(a) @ b == cross(a, b)."""
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])
