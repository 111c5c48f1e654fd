"""The weak factors a new state gets besides its IMU and LiDAR factors, each when configured: its registered
position in the drifting map frame (fusion/map_frame.py), its height near the water level (fusion/surface.py)
and the AHRS's up direction (fusion/attitude.py).

The map frame and water level chains are extended batch by batch: a batch the smoother refused is rolled
back here too, and a recovery starts both afresh.
"""

from __future__ import annotations

import itertools
from collections import deque

import numpy as np
from gtsam.symbol_shorthand import M, W, X

from pierlio.fusion import attitude
from pierlio.fusion.errors import FusionError
from pierlio.fusion.map_frame import MapFrame, MapFrameParams
from pierlio.fusion.smoother import Smoother
from pierlio.fusion.surface import LevelParams, WaterLevel
from pierlio.lio.config import EstimatorConfig
from pierlio.lio.estimator_types import EstimatorStats

FloatArray = np.ndarray
_AHRS_KEPT_NS = 10_000_000_000  # AHRS orientations kept behind the newest one


class StatePriors:
    def __init__(self, config: EstimatorConfig, R_B_imu: FloatArray, stats: EstimatorStats) -> None:
        self._config, self._R_B_imu, self._stats = config, R_B_imu, stats
        sp = config.surface
        self._level = WaterLevel(LevelParams(sp.height_sigma_m, sp.level_walk_m_per_sqrt_s))
        ap = config.map_anchor
        self._map_frame = MapFrame(
            MapFrameParams(ap.tilt_sigma_rad, ap.walk_m_per_sqrt_m, ap.walk_rad_per_sqrt_m, ap.correlation_time_s)
        )
        self._ahrs: deque[tuple[int, tuple[float, float, float, float]]] = deque()  # (stamp, quat_wxyz)
        self._ahrs_last_ns: int | None = None  # the state time of the last AHRS factor

    def add_ahrs(self, stamp_ns: int, quat_wxyz: tuple[float, float, float, float]) -> None:
        if not self._config.ahrs.enabled:
            return
        self._ahrs.append((stamp_ns, quat_wxyz))
        while self._ahrs[0][0] < stamp_ns - _AHRS_KEPT_NS:  # states come 0.2 s apart: a bound
            self._ahrs.popleft()

    def add(self, smoother: Smoother, k: int, t_ns: int, anchor: tuple[FloatArray, FloatArray, bool] | None) -> None:
        """State ``k``'s priors; ``anchor`` is (its registered pose in the map, that position's covariance,
        whether it is a keyframe) where its registration was trusted."""
        if anchor is not None:
            self._map_anchor(smoother, k, t_ns, *anchor)
        self._surface(smoother, k, t_ns)
        self._tilt(smoother, k, t_ns)

    def committed(self) -> None:
        self._level.committed()
        self._map_frame.committed()

    def rollback(self) -> None:
        self._level.rollback()
        self._map_frame.rollback()

    def reset(self) -> None:
        self._level.reset()
        self._map_frame.reset()

    def _map_anchor(self, smoother: Smoother, k: int, t_ns: int, T_map_B: FloatArray, cov: FloatArray,
                    keyframe: bool) -> None:  # fmt: skip
        if not self._config.map_anchor.enabled:
            return
        j = self._map_frame.current
        # The current frame's estimate seeds the next one: needed only where a frame begins (a keyframe).
        previous = smoother.pose_value(M(j)) if keyframe and j is not None else None
        smoother.add_factors(*self._map_frame.factors_for(k, t_ns, T_map_B, cov, previous, keyframe))

    def _surface(self, smoother: Smoother, k: int, t_ns: int) -> None:
        if not self._config.surface.enabled:
            return
        j = self._level.current
        level = None if j is None else smoother.scalar(W(j))
        smoother.add_factors(*self._level.factors_for(k, t_ns, smoother.pose_value(X(k)), level))

    def _tilt(self, smoother: Smoother, k: int, t_ns: int) -> None:
        """The AHRS's up direction at state ``k`` (the sample nearest its time)."""
        p = self._config.ahrs
        if not p.enabled:
            return
        max_offset_ns = round(p.max_offset_s * 1e9)
        while len(self._ahrs) > 1 and self._ahrs[1][0] <= t_ns:
            self._ahrs.popleft()  # keep the last sample at or before t and everything after
        near = [a for a in itertools.islice(self._ahrs, 2) if abs(a[0] - t_ns) <= max_offset_ns]
        if not near:
            self._stats.ahrs_skipped["no AHRS orientation near the state"] += 1
            return
        _, quat = min(near, key=lambda a: abs(a[0] - t_ns))
        try:
            up_B = attitude.up_in_base(quat, self._R_B_imu)
        except FusionError:
            self._stats.ahrs_skipped["not a unit quaternion"] += 1
            return
        interval_s = (t_ns - self._ahrs_last_ns) / 1e9 if self._ahrs_last_ns is not None else p.correlation_time_s
        sigma = attitude.inflated_sigma(p.roll_pitch_sigma_rad, p.correlation_time_s, interval_s)
        smoother.add_factor(attitude.tilt_factor(X(k), up_B, sigma))
        self._ahrs_last_ns = t_ns
        self._stats.ahrs_factors += 1
