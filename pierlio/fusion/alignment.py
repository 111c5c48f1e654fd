"""T_ENU_L in closed form from the first fixes: both frames are gravity aligned, so only yaw and translation.

The yaw is unobservable until the antenna has moved (a boat turning on the spot on its antenna lever arm
sees it weakly, a straight run of a few metres sees it well), so the smoother buffers fixes until the
horizontal baseline reaches ``align_baseline_m`` and then starts T_ENU_L here, near the optimum: the graph
then refines it with every fix instead of searching for it from an arbitrary yaw (Gauss-Newton from a yaw
180 degrees off sits on a saddle).
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from pierlio.fusion.noise import FloatArray


def horizontal_baseline(p: FloatArray) -> float:
    """The largest horizontal distance of any point (rows of (n, 3)) from the first."""
    if p.shape[0] < 2:
        return 0.0
    return float(np.max(np.linalg.norm(p[:, :2] - p[0, :2], axis=1)))


def fit_yaw_translation(p_L: FloatArray, p_ENU: FloatArray, weights: FloatArray | None = None) -> FloatArray:
    """The 4x4 T_ENU_L = [Rz(yaw), t] minimizing sum w |T p_L - p_ENU|^2 (weighted 2-D Procrustes for the yaw,
    weighted centroids for the translation)."""
    w = np.ones(p_L.shape[0]) if weights is None else np.asarray(weights, dtype=np.float64)
    w = w / np.sum(w)
    c_L, c_E = w @ p_L, w @ p_ENU
    a, b = p_L - c_L, p_ENU - c_E
    cross = float(np.sum(w * (a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0])))
    dot = float(np.sum(w * (a[:, 0] * b[:, 0] + a[:, 1] * b[:, 1])))
    yaw = math.atan2(cross, dot)
    c, s = math.cos(yaw), math.sin(yaw)
    T = np.eye(4)
    T[:3, :3] = [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]
    T[:3, 3] = c_E - T[:3, :3] @ c_L
    return T


def fit_rejecting_outliers(
    p_L: FloatArray, p_ENU: FloatArray, cov_ENU: FloatArray, gate: float, slack_m: float
) -> tuple[FloatArray, npt.NDArray[np.bool_]]:
    """Fit, drop the fixes whose residual's Mahalanobis distance (their covariance (n, 3, 3) plus an isotropic
    slack for the odometry's own drift over the buffer) exceeds ``gate``, and refit on the rest. Alignment is
    not gated fix by fix (there is nothing to gate against yet), but a multipath jump among the first fixes
    must not set T_ENU_L: judged against all the others at once, it stands out."""
    weights = 1.0 / np.trace(cov_ENU[:, :2, :2], axis1=1, axis2=2)
    inliers = np.ones(p_L.shape[0], dtype=bool)
    T = fit_yaw_translation(p_L, p_ENU, weights)
    for _ in range(3):
        r = p_L @ T[:3, :3].T + T[:3, 3] - p_ENU
        S = cov_ENU + slack_m**2 * np.eye(3)
        d = np.sqrt(np.einsum("ni,ni->n", r, np.linalg.solve(S, r[:, :, None])[:, :, 0]))
        keep = d <= gate
        if np.array_equal(keep, inliers) or keep.sum() < 2:
            break
        inliers = keep
        T = fit_yaw_translation(p_L[inliers], p_ENU[inliers], weights[inliers])
    return T, inliers
