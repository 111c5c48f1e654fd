"""The start frame S of an autonomous run, eqs. (9)-(11).

The estimator's frame L has its origin wherever the estimator started; a mission's targets are written in S,
whose origin and heading are the robot's pose when the run began. Poses here are planar [x, y, theta].
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from pierlio.nav.geometry import FloatArray, rot2, wrap_angle


@dataclass(frozen=True)
class StartFrame:
    """S as seen from L: ``p_L_S`` = [x, y] of S's origin in L, ``theta_L_S`` its heading in L."""

    p_L_S: FloatArray
    theta_L_S: float

    @classmethod
    def at_pose(cls, pose_L_R: npt.ArrayLike) -> StartFrame:
        """S placed at the robot's current pose in L (what happens when a run starts)."""
        x, y, theta = np.asarray(pose_L_R, dtype=np.float64)
        return cls(np.array([x, y]), float(theta))

    def to_start(self, pose_L: npt.ArrayLike) -> FloatArray:
        """Eq. (10): a pose (or target) in L -> the same in S."""
        x, y, theta = np.asarray(pose_L, dtype=np.float64)
        p_S = rot2(-self.theta_L_S) @ (np.array([x, y]) - self.p_L_S)
        return np.array([p_S[0], p_S[1], wrap_angle(theta - self.theta_L_S)])

    def to_estimator(self, pose_S: npt.ArrayLike) -> FloatArray:
        """Eqs. (9) and (11): a pose (or target) in S -> the same in L."""
        x, y, theta = np.asarray(pose_S, dtype=np.float64)
        p_L = self.p_L_S + rot2(self.theta_L_S) @ np.array([x, y])
        return np.array([p_L[0], p_L[1], wrap_angle(theta + self.theta_L_S)])

    def velocity_to_start(self, v_L: npt.ArrayLike) -> FloatArray:
        """A world-frame velocity [vx, vy] in L -> in S (rotation only)."""
        return np.asarray(rot2(-self.theta_L_S) @ np.asarray(v_L, dtype=np.float64), dtype=np.float64)
