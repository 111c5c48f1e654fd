"""The chi-square innovation gate, for any factor: its residual against the current estimate, weighed by the
factor's own noise plus the estimate's uncertainty in the variables it touches.

Linearizing the factor (with its plain Gaussian noise, not the robust one) at the estimate gives the
whitened Jacobian A and b = -whitened residual; with P the joint marginal covariance of its variables,
d^2 = b^T (A P A^T + I)^-1 b is the squared Mahalanobis distance of the innovation.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable

import gtsam
import numpy as np
from scipy.stats import chi2

from pierlio.fusion.noise import FloatArray

JointCovariance = Callable[[list[int]], FloatArray]


@functools.lru_cache(maxsize=64)  # scipy's ppf costs ~0.3 ms, asked at every fix with the same arguments
def threshold(probability: float, dof: int) -> float:
    """The Mahalanobis distance (not squared) below which a consistent innovation falls with ``probability``."""
    return math.sqrt(float(chi2.ppf(probability, dof)))


def joint_covariance(isam: gtsam.ISAM2, keys: list[int]) -> FloatArray:
    """The joint marginal covariance of ``keys`` in that order (assembled blockwise, so the order is ours,
    not the solver's)."""
    joint = isam.jointMarginalCovariance(keys)
    blocks = [[np.asarray(joint.at(ki, kj), dtype=np.float64) for kj in keys] for ki in keys]
    return np.asarray(np.block(blocks), dtype=np.float64)


def mahalanobis(factor: gtsam.NonlinearFactor, values: gtsam.Values, covariance: JointCovariance) -> float:
    """The innovation's Mahalanobis distance for ``factor`` (built with Gaussian noise) at ``values``."""
    linear = factor.linearize(values)
    A, b = linear.jacobian()
    P = covariance(list(linear.keys()))
    S = A @ P @ A.T + np.eye(A.shape[0])
    return math.sqrt(max(float(b @ np.linalg.solve(S, b)), 0.0))
