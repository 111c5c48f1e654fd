"""What the estimator hands out: its trajectories (as optimized, the front end's own, at the IMU's rate),
the latest pose, the map and the ENU alignment, read from the state ``Estimator`` keeps (estimator.py).
"""

from __future__ import annotations

import numpy as np

from pierlio.core.errors import NavError
from pierlio.drivers.types import GnssFix
from pierlio.fusion.records import KeyframeState
from pierlio.fusion.smoother import Smoother
from pierlio.lio.gnss_feed import GnssFeed
from pierlio.lio.imu_buffer import ImuBuffer
from pierlio.lio.loop_closure import LoopCloser
from pierlio.lio.propagation import Strapdown
from pierlio.lio.scan_chain import ScanChain

FloatArray = np.ndarray


class EstimatorReadout:
    """The read side of ``Estimator``, which sets these."""

    imu: ImuBuffer
    _smoother: Smoother | None
    _k: int
    _gnss: GnssFeed
    _strapdown: Strapdown
    _chain: ScanChain
    _loops: LoopCloser
    _finished: list[tuple[int, FloatArray]]  # states of smoothers retired by a recovery
    _frontend_poses: list[tuple[int, FloatArray]]  # (scan time, the pose the front end carried)

    @property
    def gnss_decisions(self) -> list[tuple[GnssFix, bool, str]]:
        """Every fix offered to the smoother, in order: (fix, used, why)."""
        return self._gnss.decisions

    @property
    def initialized(self) -> bool:
        return self._smoother is not None

    def trajectory(self) -> tuple[np.ndarray, np.ndarray]:
        """(stamps ns (n,), T_L_B (n, 4, 4)) of every smoother state, as finally optimized."""
        rows = list(self._finished)
        if self._smoother is not None:
            rows += [(s.t_ns, s.T_L_B) for s in (self._smoother.state(k) for k in self._smoother.keyframes())]
            rows += self._chain.poses(self._state_pose)
        rows.sort(key=lambda r: r[0])
        return _stacked(rows)

    def frontend_trajectory(self) -> tuple[np.ndarray, np.ndarray]:
        """(stamps ns (n,), T_map_B (n, 4, 4)) of every scan as the front end placed it in its own map: the
        registration where it was trusted, the IMU-predicted guess where not. The map starts in L and drifts
        from it, and the smoother places it (see the module docstring). Scoring both against the truth shows
        what the back end adds, or costs."""
        return _stacked(self._frontend_poses)

    def imu_rate_trajectory(self) -> tuple[np.ndarray, np.ndarray]:
        """The optimized states carried through the IMU samples between them (the IMU-rate odometry)."""
        if self._smoother is None:
            return np.zeros(0, dtype=np.int64), np.zeros((0, 4, 4))
        states = [self._smoother.state(k) for k in self._smoother.keyframes()]
        return self._strapdown.through_states(states, self.imu)

    def latest_state(self) -> KeyframeState | None:
        """The latest optimized state (pose, velocity, bias); None before initialization."""
        return None if self._smoother is None else self._smoother.state(self._k)

    def latest_pose(self, propagate: bool = True) -> tuple[int, FloatArray, FloatArray] | None:
        """(t_ns, T_L_B 4x4, v_L) of the latest scan (hung from its optimized state); None before
        initialization.

        With ``propagate`` the latest optimized state is carried through the IMU samples received since, to
        the newest one: what a controller steers on between scans. Should that fail (a gap), the optimized
        state is returned.
        """
        if self._smoother is None:
            return None
        s = self._smoother.state(self._k)
        scan = self._chain.last
        if not propagate and scan is not None and scan.k == self._k:
            return scan.t_ns, s.T_L_B @ scan.T_k_B, scan.v_L
        last = self.imu.last_ns
        if not propagate or last is None or last <= s.t_ns:
            return s.t_ns, s.T_L_B, s.v_L
        try:
            traj = self._strapdown.propagate_from(s, self.imu.between(s.t_ns, last), last)
        except NavError:
            return s.t_ns, s.T_L_B, s.v_L
        state = traj.state_at(last)
        return last, state.T_L_B, state.v_L

    def map_points(self) -> FloatArray:
        poses = dict(zip(*self._keyed_poses(), strict=True))
        return self._loops.map_points(poses)

    def T_ENU_L(self) -> FloatArray | None:
        return None if self._smoother is None else self._smoother.T_ENU_L()

    def datum(self) -> object:
        return None if self._smoother is None else self._smoother.datum

    def _state_pose(self, k: int) -> FloatArray | None:
        if self._smoother is None or not self._smoother.has(k):
            return None
        return self._smoother.state(k).T_L_B

    def _keyed_poses(self) -> tuple[list[int], list[FloatArray]]:
        if self._smoother is None:
            return [], []
        keys = self._smoother.keyframes()
        return keys, [self._smoother.pose(key) for key in keys]


def _stacked(rows: list[tuple[int, FloatArray]]) -> tuple[np.ndarray, np.ndarray]:
    """(stamps ns (n,), poses (n, 4, 4)) of (stamp, pose) rows; empty arrays for none."""
    if not rows:
        return np.zeros(0, dtype=np.int64), np.zeros((0, 4, 4))
    return np.array([r[0] for r in rows], dtype=np.int64), np.array([r[1] for r in rows])
