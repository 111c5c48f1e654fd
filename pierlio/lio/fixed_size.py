"""Fixed-size maths of the per-scan bookkeeping, compiled (numba): one pose's exponential, the projection of
one matrix onto SO(3), the attitude chain of one IMU interval, the eigen solutions of 3x3 and 6x6 matrices.

On a matrix this small numpy's fixed cost per call is the whole cost: on this VM an SVD of a 3x3 took ~30
us, a 6x6 eigen solution ~20 us and the ~20 products of a sweep's attitude chain ~150 us, and a scan asks
for each several times. Compiled, a call costs a microsecond or two. The formulas are those of ``so3``
(which delegates here for single poses) and the solvers LAPACK's, as numpy's are; tests/lio/test_fixed_size.py
holds them to numpy to rounding.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import numpy.typing as npt
from numba import njit

FloatArray = npt.NDArray[np.float64]

SERIES_MAX_ANGLE_RAD = 0.05  # the sin/cos series to t^4 is exact to 3e-12 below this (so3 uses it too)


@njit(cache=True, nogil=True)
def _coefficients(theta2: float) -> tuple[float, float, float]:
    """sin(t)/t, (1 - cos t)/t^2, (t - sin t)/t^3 of one angle from t^2: the series near zero."""
    if theta2 < SERIES_MAX_ANGLE_RAD**2:
        a = 1.0 - theta2 / 6.0 * (1.0 - theta2 / 20.0)
        b = 0.5 - theta2 / 24.0 * (1.0 - theta2 / 30.0)
        return a, b, 1.0 / 6.0 - theta2 / 120.0 * (1.0 - theta2 / 42.0)
    theta = math.sqrt(theta2)
    s = math.sin(theta)
    return s / theta, (1.0 - math.cos(theta)) / theta2, (theta - s) / (theta2 * theta)


@njit(cache=True, nogil=True)
def _exp_into(out: FloatArray, x: float, y: float, z: float) -> tuple[float, float, float]:
    """Exp([x, y, z]) written into ``out`` (3, 3), by Rodrigues: I + a K + b K^2; returns (a, b, c)."""
    a, b, c = _coefficients(x * x + y * y + z * z)
    xx, yy, zz, xy, xz, yz = x * x, y * y, z * z, x * y, x * z, y * z
    # K^2 = w w^T - |w|^2 I
    out[0, 0] = 1.0 - b * (yy + zz)
    out[1, 1] = 1.0 - b * (xx + zz)
    out[2, 2] = 1.0 - b * (xx + yy)
    out[0, 1], out[1, 0] = -a * z + b * xy, a * z + b * xy
    out[0, 2], out[2, 0] = a * y + b * xz, -a * y + b * xz
    out[1, 2], out[2, 1] = -a * x + b * yz, a * x + b * yz
    return a, b, c


@njit(cache=True, nogil=True)
def _exp_so3(x: float, y: float, z: float) -> FloatArray:
    R = np.empty((3, 3))
    _exp_into(R, x, y, z)
    return R


@njit(cache=True, nogil=True)
def _exp_se3(xi: FloatArray) -> FloatArray:
    """V = I + b K + c K^2 for the translation."""
    x, y, z = xi[0], xi[1], xi[2]
    R = np.empty((3, 3))
    _, b, c = _exp_into(R, x, y, z)
    T = np.eye(4)
    for i in range(3):
        for j in range(3):
            T[i, j] = R[i, j]
    r0, r1, r2 = xi[3], xi[4], xi[5]
    # K rho and K^2 rho = w (w . rho) - |w|^2 rho
    k0, k1, k2 = y * r2 - z * r1, z * r0 - x * r2, x * r1 - y * r0
    dot, n2 = x * r0 + y * r1 + z * r2, x * x + y * y + z * z
    T[0, 3] = r0 + b * k0 + c * (x * dot - n2 * r0)
    T[1, 3] = r1 + b * k1 + c * (y * dot - n2 * r1)
    T[2, 3] = r2 + b * k2 + c * (z * dot - n2 * r2)
    return T


@njit(cache=True, nogil=True)
def _chain_attitudes(R0: FloatArray, omega_B: FloatArray, dt_s: FloatArray) -> FloatArray:
    m = omega_B.shape[0]
    R = np.empty((m, 3, 3))
    for i in range(3):
        for j in range(3):
            R[0, i, j] = R0[i, j]
    step = np.empty((3, 3))
    for k in range(m - 1):
        h = 0.5 * dt_s[k]
        _exp_into(step, (omega_B[k, 0] + omega_B[k + 1, 0]) * h, (omega_B[k, 1] + omega_B[k + 1, 1]) * h,
                  (omega_B[k, 2] + omega_B[k + 1, 2]) * h)  # fmt: skip
        for i in range(3):
            for j in range(3):
                R[k + 1, i, j] = R[k, i, 0] * step[0, j] + R[k, i, 1] * step[1, j] + R[k, i, 2] * step[2, j]
    return R


@njit(cache=True, nogil=True)
def _project_to_so3(R: FloatArray) -> FloatArray:
    U, _, Vt = np.linalg.svd(R)
    M: FloatArray = U @ Vt
    # det(U V^T) by the triple product of its rows (an orthogonal matrix: +-1, no LU needed)
    det = (M[0, 0] * (M[1, 1] * M[2, 2] - M[1, 2] * M[2, 1]) - M[0, 1] * (M[1, 0] * M[2, 2] - M[1, 2] * M[2, 0])
           + M[0, 2] * (M[1, 0] * M[2, 1] - M[1, 1] * M[2, 0]))  # fmt: skip
    if det > 0.0:
        return M
    # A reflection: flip the weakest axis, U diag(1, 1, sign(det)) V^T = U V^T - (1 - sign(det)) u3 v3^T.
    d = np.sign(det)
    for i in range(3):
        for j in range(3):
            M[i, j] -= (1.0 - d) * U[i, 2] * Vt[2, j]
    return M


@njit(cache=True, nogil=True)
def _eigh(A: FloatArray) -> tuple[npt.NDArray[np.floating[Any]], npt.NDArray[np.floating[Any]]]:
    return np.linalg.eigh(A)


@njit(cache=True, nogil=True)
def _eigvalsh(A: FloatArray) -> npt.NDArray[np.floating[Any]]:
    return np.linalg.eigvalsh(A)


# The entry points hand the compiled code C-ordered float64 only: one machine-code version per function,
# the one warm_up loads, so that no view or integer array compiles a new one in the middle of a run.


def _c(a: npt.ArrayLike) -> FloatArray:
    return np.ascontiguousarray(a, dtype=np.float64)


def exp_so3(omega: npt.ArrayLike) -> FloatArray:
    """(3, 3) Exp(omega) of one rotation vector (3,)."""
    x, y, z = (float(c) for c in _c(omega).reshape(3))
    return np.asarray(_exp_so3(x, y, z), dtype=np.float64)


def exp_se3(xi: npt.ArrayLike) -> FloatArray:
    """(4, 4) Exp(xi) of one twist (6,) = [omega, rho]: [[Exp(omega), V(omega) rho], [0, 1]]."""
    return np.asarray(_exp_se3(_c(xi).reshape(6)), dtype=np.float64)


def chain_attitudes(R0: npt.ArrayLike, omega_B: npt.ArrayLike, dt_s: npt.ArrayLike) -> FloatArray:
    """(m, 3, 3) the attitude at each of m knots: R_k+1 = R_k Exp((w_k + w_k+1) / 2 dt_k), from R0 (3, 3),
    the body rates (m, 3) and the intervals (m - 1,)."""
    return np.asarray(_chain_attitudes(_c(R0), _c(omega_B), _c(dt_s)), dtype=np.float64)


def project_to_so3(R: npt.ArrayLike) -> FloatArray:
    """(3, 3) the nearest rotation to R (3, 3), by its SVD U S V^T: U diag(1, 1, det(U V^T)) V^T."""
    return np.asarray(_project_to_so3(_c(R)), dtype=np.float64)


def eigh(A: npt.ArrayLike) -> tuple[FloatArray, FloatArray]:
    """(eigenvalues ascending, eigenvectors as columns) of a symmetric matrix (its lower triangle, as numpy)."""
    w, V = _eigh(_c(A))
    return np.asarray(w, dtype=np.float64), np.asarray(V, dtype=np.float64)


def eigvalsh(A: npt.ArrayLike) -> FloatArray:
    """The eigenvalues, ascending, of a symmetric matrix."""
    return np.asarray(_eigvalsh(_c(A)), dtype=np.float64)


def warm_up() -> None:
    """Load (or compile) every function for the types the estimator passes (see kernels.warm_up)."""
    exp_so3(np.zeros(3))
    exp_se3(np.zeros(6))
    chain_attitudes(np.eye(3), np.zeros((2, 3)), np.zeros(1))
    project_to_so3(np.eye(3))
    eigh(np.eye(3))
    eigvalsh(np.eye(6))
