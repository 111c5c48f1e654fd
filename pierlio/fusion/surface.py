"""A floating boat's height: within a wave of a water level that the graph itself estimates.

Where the LiDAR sees nothing above or below to fix the height (water absorbs the beams; a vertical quay wall
constrains nothing along z) the IMU's double integration would carry it away. Each state's height is therefore
tied to the water level by a weak factor, r = z_L(X_k) - h_j, sigma = the wave's reach.

The level h is a variable, not the start height: a boat starts on a crest or in a trough, and pinning the mean
height to where it started offsets every pose by the start's heave (measured before this: a 0.11 m constant
height error in 30 cm waves, nine tenths of the open-sea ATE). With h free, the IMU's view of the heave
oscillation puts the start on its wave and h at the mean. The level is a chain, a new variable every
``interval_s`` tied to the previous by a random walk (tide, set-down), so an hour-long run follows the tide
and old states stay connected only to their own level.
"""

from __future__ import annotations

from dataclasses import dataclass

import gtsam
import numpy as np
from gtsam.symbol_shorthand import W, X

from pierlio.fusion.noise import FloatArray


@dataclass(frozen=True, slots=True)
class LevelParams:
    height_sigma_m: float  # how far a state may sit from the level: the wave's reach
    interval_s: float  # a new level variable this often
    walk_m_per_sqrt_s: float  # how fast the level may wander (tide, set-down)


def _height_error(this: gtsam.CustomFactor, values: gtsam.Values, jacobians: list[FloatArray] | None) -> FloatArray:
    key_x, key_w = this.keys()
    pose = values.atPose3(key_x)
    r = np.array([pose.translation()[2] - values.atDouble(key_w)])
    if jacobians is not None:
        # GTSAM's Pose3 retract moves the translation by R * dt: d z / d dt is R's third row.
        jacobians[0] = np.concatenate([np.zeros(3), pose.rotation().matrix()[2, :]]).reshape(1, 6)
        jacobians[1] = np.array([[-1.0]])
    return r


def height_factor(k: int, j: int, sigma_m: float) -> gtsam.CustomFactor:
    """State ``k``'s height in L against level ``j``."""
    noise = gtsam.noiseModel.Isotropic.Sigma(1, sigma_m)
    return gtsam.CustomFactor(noise, [X(k), W(j)], _height_error)


class WaterLevel:
    """Hands out, per new state, the factor to the current level, opening a new level when one is due."""

    def __init__(self, params: LevelParams) -> None:
        self.params = params
        self._j = -1
        self._opened_ns = 0
        self._uncommitted: tuple[int, int] | None = None  # (j, opened_ns) before a level not yet committed

    @property
    def current(self) -> int | None:
        """The newest level's index; None before the first state."""
        return None if self._j < 0 else self._j

    def factors_for(
        self, k: int, t_ns: int, z_guess_m: float, level_guess_m: float | None
    ) -> tuple[list[gtsam.NonlinearFactor], gtsam.Values]:
        """The factors and new values for state ``k`` at ``t_ns``. ``z_guess_m`` (the state's height) seeds the
        first level; ``level_guess_m`` (the current level's estimate) seeds each later one."""
        values = gtsam.Values()
        factors: list[gtsam.NonlinearFactor] = []
        p = self.params
        if self._j < 0:
            self._uncommitted = (self._j, self._opened_ns)
            self._j, self._opened_ns = 0, t_ns
            values.insert(W(0), float(z_guess_m))
        elif (t_ns - self._opened_ns) / 1e9 >= p.interval_s:
            dt = (t_ns - self._opened_ns) / 1e9
            self._uncommitted = (self._j, self._opened_ns)
            self._j, self._opened_ns = self._j + 1, t_ns
            seed = float(z_guess_m if level_guess_m is None else level_guess_m)
            values.insert(W(self._j), seed)
            walk = gtsam.noiseModel.Isotropic.Sigma(1, p.walk_m_per_sqrt_s * float(np.sqrt(dt)))
            factors.append(gtsam.BetweenFactorDouble(W(self._j - 1), W(self._j), 0.0, walk))
        factors.append(height_factor(k, self._j, p.height_sigma_m))
        return factors, values

    def committed(self) -> None:
        """The smoother took the last batch: the levels handed out are variables now."""
        self._uncommitted = None

    def rollback(self) -> None:
        """The smoother dropped the last batch: a level opened in it never existed."""
        if self._uncommitted is not None:
            self._j, self._opened_ns = self._uncommitted
            self._uncommitted = None

    def reset(self) -> None:
        """Forget the chain (the smoother it lived in was restarted)."""
        self._j, self._uncommitted = -1, None
