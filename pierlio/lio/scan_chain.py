"""The scans between smoother states: registered, placed on the trajectory, but not variables of the graph.

A state for every 10 Hz scan made the smoother the estimator's largest and growing cost: each state adds a
pose, a velocity, a bias and a water level, one iSAM2 update and a preintegration, and iSAM2's update grew
with the graph (os_s9, 74 s: 1.6 ms per update over the first 50 states, 8.6 ms over states 450-500). LIO-SAM
keeps only keyframes in its graph. Here a scan becomes a state every ``state_interval_s`` and whenever it must
be one (a keyframe, which loop closures reference; a registration not trusted, which the IMU alone bridges).

A scan in between is not lost: its registration relative to the state before it is the same increment the
next state's LiDAR factor integrates, so composed with that state's optimized pose it lies on the smoothed
trajectory, and it moves with its state when a loop closes.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from pierlio.lio import so3

FloatArray = npt.NDArray[np.float64]


def compose_covariance(cov_a_i: FloatArray, T_i_b: FloatArray, cov_i_b: FloatArray) -> FloatArray:
    """(6, 6) the covariance of T_a_b = T_a_i T_i_b from those of its two parts (independent, right
    perturbations in the gtsam Pose3 tangent order): the first part's error carried into b's frame, plus the
    second's. A state's LiDAR factor spans several scans' increments, and is as uncertain as their sum:
    with only the last scan's covariance, three increments claimed the certainty of one, and on a pool run in
    30 cm waves the graph then rejected the gyro's pitch and drifted 0.3 m in height (ATE 0.164 against 0.048
    with the sum)."""
    Ad = so3.adjoint(so3.inverse(T_i_b))
    return np.asarray(Ad @ cov_a_i @ Ad.T + cov_i_b, dtype=np.float64)


@dataclass(frozen=True, slots=True)
class AnchoredScan:
    """A scan that is not a state: its pose relative to the state ``k`` before it."""

    t_ns: int
    k: int
    T_k_B: FloatArray  # (4, 4) T_L_B(state k)^-1 T_L_B(scan)
    v_L: FloatArray  # (3,) the IMU-propagated velocity at the scan


class ScanChain:
    """The anchored scans of one smoother's life, in time order."""

    def __init__(self) -> None:
        self._scans: list[AnchoredScan] = []

    def __len__(self) -> int:
        return len(self._scans)

    def add(self, scan: AnchoredScan) -> None:
        if self._scans and scan.t_ns <= self._scans[-1].t_ns:
            raise ValueError(f"anchored scan at {scan.t_ns} ns is not after the last one ({self._scans[-1].t_ns})")
        self._scans.append(scan)

    @property
    def last(self) -> AnchoredScan | None:
        return self._scans[-1] if self._scans else None

    def poses(self, pose_of: Callable[[int], FloatArray | None]) -> list[tuple[int, FloatArray]]:
        """(t_ns, T_L_B) of every scan whose state ``pose_of`` knows (T_L_B of the state, or None)."""
        rows = []
        for scan in self._scans:
            T_state = pose_of(scan.k)
            if T_state is not None:
                rows.append((scan.t_ns, np.asarray(T_state @ scan.T_k_B, dtype=np.float64)))
        return rows

    def retire(self, pose_of: Callable[[int], FloatArray | None]) -> list[tuple[int, FloatArray]]:
        """The poses as they stand now, and forget the scans (their smoother is being replaced)."""
        rows = self.poses(pose_of)
        self._scans.clear()
        return rows
