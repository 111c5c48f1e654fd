"""The front end's map as a frame the graph estimates: each scan-to-map position is a measurement in it.

The registration holds every scan against one map, so its position error does not add up from scan to
scan; it is the map's own error, which changes slowly (a map extended while the boat moves drifts with it).
The LiDAR's relative-pose factor between states alone models that error as a random walk with the
covariances of the scans summed, and lets the IMU bend the trajectory by as much. In calm water there is
little to correct that with: on seven calm 40 s runs heading at a quay wall the chain of registrations
came out at 0.022 m ATE (se3-aligned), the smoothed trajectory at 0.043-0.080 and kiss-icp at 0.026-0.048
(first-pose: 0.069-0.214 smoothed against kiss-icp's 0.035-0.257).

So each state also gets its registered position, tied through a map frame M = T_L_map: a relative pose
M -> X_k measured as the registered T_map_B, with the registration's translation covariance and a rotation
sigma of ``_FREE_ROTATION_RAD`` (only the translation is a measurement: the orientation comes from the
relative factor, the gyro and gravity; anchoring it too dragged the tilt along with ICP's, 0.18-0.28 m ATE
on the wall runs). M starts at L (the map is built there from the initialization's poses), except for a
tilt within ``tilt_sigma_rad``: the graph's gravity places the map's tilt, which ICP's rotation alone lets
wander by tenths of a degree. A new frame begins at every keyframe, walking from the one before by
``walk_m_per_sqrt_m`` and ``walk_rad_per_sqrt_m`` per square root of the distance the registration moved
between them, so a loop closure or GNSS can still move the trajectory off the map where the map has drifted;
the states between keyframes share their keyframe's frame (a frame per state cost 13-15 % more time per scan
through the wider Bayes tree, for the same accuracy).

The walk follows the distance, not the time, because a map drifts as it is extended, and a boat holding
station extends nothing (a 360 deg LiDAR turning in place sees what it saw). A walk per second (0.01 m and
0.5 mrad per sqrt s) let the frames of a boat held 180 s near the pier walk 0.13 m and 0.38 deg off a
registration that stayed put; that boat's estimate drifted 0.11 m, mostly through its loop closures (see
lio/loop_closure.py; 0.09 m with this walk alone). The walk per metre is the old one at 0.4 m/s, about the
missions' speed. A floor keeps the between factor well-posed when the boat has not moved.

Consecutive anchors are not independent measurements: a scan-to-map error lasts as long as the view does.
Each anchor's covariance is multiplied by (``correlation_time_s`` / time since the previous anchor), at least
1, as GNSS fixes are (fusion/gnss.py correlation_inflation). Without it, in beam seas (a lone quay wall,
0.25 m / 3 s waves) the anchors, off by 5-9 cm with the wave (6 x their claimed sigma), outweighed RTK
fixes: 0.063 m ENU error, against 0.036 with a 0.8 s correlation time (30 runs GNSS off: mean ATE 0.056 ->
0.052 m, 18 better; a calm 40 s quay run lost 0.23 m along the wall in its first 10 s instead of 0.07).

Measured (GNSS off; 18 calm quay runs / 12 held-out calm runs / 7 runs in waves or under the pier), mean
ATE in m: without 0.085 / 0.122 / 0.029, with 0.053 / 0.084 / 0.031; held-out runs worse than kiss-icp: 5
without, none with. With a frame per state and a faster walk (0.03 m, 1 mrad per sqrt s) it was worse
everywhere (0.100 / 0.089 / 0.039); with no walk slightly better in calm water (0.050 / 0.080 / 0.031), but
that leaves GNSS nothing to correct.
"""

from __future__ import annotations

from dataclasses import dataclass

import gtsam
import numpy as np
from gtsam.symbol_shorthand import M, X

from pierlio.fusion.errors import FusionError
from pierlio.fusion.noise import FloatArray, correlation_inflation, diagonal
from pierlio.fusion.variable_chain import VariableChain

_PINNED = 1e-3  # sigma (m, rad) of the first map frame's yaw and position: L and the map start together
_FREE_ROTATION_RAD = 1.0  # the anchor's rotation sigma: the registration's orientation is not used
_WALK_FLOOR_RAD, _WALK_FLOOR_M = 1e-5, 1e-3  # the walk between frames that began at the same place


@dataclass(frozen=True, slots=True)
class MapFrameParams:
    tilt_sigma_rad: float  # how far the map may lean from L at the start
    walk_m_per_sqrt_m: float  # per square root of the distance moved between two frames' keyframes
    walk_rad_per_sqrt_m: float
    correlation_time_s: float = 0.0  # how long a scan-to-map position error stays the same


def anchor_factor(k: int, j: int, T_map_B: FloatArray, cov_t_B_m2: FloatArray) -> gtsam.BetweenFactorPose3:
    """State ``k``'s registered pose ``T_map_B`` in map frame ``j``; ``cov_t_B_m2`` is the registration's
    translation covariance (body axes, as GTSAM's relative-pose error is expressed)."""
    cov = np.zeros((6, 6))
    cov[:3, :3] = np.eye(3) * _FREE_ROTATION_RAD**2
    cov[3:, 3:] = np.asarray(cov_t_B_m2, dtype=np.float64)
    return gtsam.BetweenFactorPose3(M(j), X(k), gtsam.Pose3(np.asarray(T_map_B, dtype=np.float64)),
                                    gtsam.noiseModel.Gaussian.Covariance(cov))  # fmt: skip


class MapFrame(VariableChain):
    """Hands out, per state, its map frame variable, the walk from the previous one, and the anchor."""

    def __init__(self, params: MapFrameParams) -> None:
        self.params = params
        super().__init__()
        self._anchored_ns: int | None = None  # the newest anchor's time
        self._origin_map: FloatArray | None = None  # where the newest frame began, as registered in the map

    def _snapshot(self) -> object:
        return (super()._snapshot(), self._anchored_ns, self._origin_map)

    def _restore(self, snapshot: object) -> None:
        assert isinstance(snapshot, tuple)
        last, self._anchored_ns, self._origin_map = snapshot
        super()._restore(last)

    def reset(self) -> None:
        self._anchored_ns = self._origin_map = None
        super().reset()

    def walk_sigmas(self, p_map: FloatArray) -> list[float]:
        """[rotation x3, translation x3] sigmas of the walk from the newest frame to one beginning at
        ``p_map`` (the registered position in the map)."""
        moved_m = 0.0 if self._origin_map is None else float(np.linalg.norm(p_map - self._origin_map))
        root = float(np.sqrt(moved_m))
        rad = max(self.params.walk_rad_per_sqrt_m * root, _WALK_FLOOR_RAD)
        m = max(self.params.walk_m_per_sqrt_m * root, _WALK_FLOOR_M)
        return [rad] * 3 + [m] * 3

    def inflation(self, t_ns: int) -> float:
        """The factor on an anchor's covariance at ``t_ns`` (noise.correlation_inflation, as for GNSS fixes)."""
        interval_s = None if self._anchored_ns is None else (t_ns - self._anchored_ns) / 1e9
        return correlation_inflation(self.params.correlation_time_s, interval_s)

    def factors_for(
        self,
        k: int,
        t_ns: int,
        T_map_B: FloatArray,
        cov_t_B_m2: FloatArray,
        previous: gtsam.Pose3 | None,
        new_frame: bool,
    ) -> tuple[list[gtsam.NonlinearFactor], gtsam.Values]:
        """The factors and new values for state ``k`` (``new_frame``: a keyframe, which begins a frame; the
        first state always does). ``previous`` is the current frame's estimate (None before the first)."""
        values = gtsam.Values()
        factors: list[gtsam.NonlinearFactor] = []
        self._begin()
        p = self.params
        p_map = np.asarray(T_map_B, dtype=np.float64)[:3, 3].copy()
        if self._last is None:
            values.insert(M(k), gtsam.Pose3())
            sigmas = [p.tilt_sigma_rad, p.tilt_sigma_rad, _PINNED, _PINNED, _PINNED, _PINNED]
            factors.append(gtsam.PriorFactorPose3(M(k), gtsam.Pose3(), diagonal(sigmas)))
            self._last = (k, t_ns)
            self._origin_map = p_map
        elif new_frame:
            k_prev, t_prev = self._last
            if k <= k_prev or t_ns <= t_prev or previous is None:
                raise FusionError(f"the map frame of state {k} at {t_ns} ns does not follow state {k_prev}'s")
            values.insert(M(k), previous)
            walk = diagonal(self.walk_sigmas(p_map))
            factors.append(gtsam.BetweenFactorPose3(M(k_prev), M(k), gtsam.Pose3(), walk))
            self._last = (k, t_ns)
            self._origin_map = p_map
        cov = np.asarray(cov_t_B_m2, dtype=np.float64) * self.inflation(t_ns)
        factors.append(anchor_factor(k, self._last[0], T_map_B, cov))
        self._anchored_ns = t_ns
        return factors, values
