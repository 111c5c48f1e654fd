"""A floating boat's height: within a wave of a water level that the graph itself estimates.

Where the LiDAR sees nothing above or below to fix the height (water absorbs the beams; a vertical quay wall
constrains nothing along z) the IMU's double integration would carry it away. Each state's height is therefore
tied to the water level by a weak factor, r = z_L(X_k) - h_j, sigma = the wave's reach.

The level h is a variable, not the start height: a boat starts on a crest or in a trough, and pinning the mean
height to where it started offsets every pose by the start's heave (measured before this: a 0.11 m constant
height error in 30 cm waves, nine tenths of the open-sea ATE). With h free, the IMU's view of the heave
oscillation puts the start on its wave and h at the mean.

Every state k has its own level h_k, tied to the previous state's by a random walk (tide, set-down), so the
levels form a chain beside the states' chain, and an hour-long run follows the tide continuously. (Before,
a level was shared by all the states of a 10 s span. Neither layout keeps iSAM2's update cost flat with a
state per scan: on os_s9, 74 s, the mean update grew 2.1 -> 8.4 ms along the run with shared levels and
3.1 -> 11.3 ms with the chain; what bounds it is fewer states, see lio/scan_chain.py, and a factor that
does not call back into Python, see ``height_factor``.) With the walk's
millimetres per state the chain still averages the heights of the last tens of seconds (the level's
variance from the walk, q^2 tau, meets that of the mean of tau * rate heights, sigma^2 / (tau rate)).
"""

from __future__ import annotations

from dataclasses import dataclass

import gtsam
import numpy as np
from gtsam.symbol_shorthand import W, X

from pierlio.fusion.errors import FusionError
from pierlio.fusion.variable_chain import VariableChain


@dataclass(frozen=True, slots=True)
class LevelParams:
    height_sigma_m: float  # how far a state may sit from the level: the wave's reach
    walk_m_per_sqrt_s: float  # how fast the level may wander (tide, set-down)


def height_factor(k: int, j: int, sigma_m: float, pose: gtsam.Pose3, level_m: float) -> gtsam.LinearContainerFactor:
    """State ``k``'s height in L against level ``j``, r = z_L(X_k) - h_j, linearized at (``pose``, ``level_m``).

    r is linear in the translation and the level; the Jacobian's only dependence on the state is the pose's
    rotation (GTSAM's Pose3 retract moves the translation by R dt, so dz/d dt is R's third row), and a state
    turns by little after it is added. Linear, the factor never calls back into Python: a CustomFactor is
    handed a copy of iSAM2's whole Values at each linearization, and with one per state that copy made
    iSAM2's update grow with the run (up30, 80 s: 1.2 -> 4.1 ms per update from the first to the last
    quarter; linear: 1.0 -> 2.6, the rest from the loop closures; the same ATE)."""
    r0 = float(pose.translation()[2]) - float(level_m)
    J_x = np.concatenate([np.zeros(3), pose.rotation().matrix()[2, :]]).reshape(1, 6)
    noise = gtsam.noiseModel.Isotropic.Sigma(1, sigma_m)
    linear = gtsam.JacobianFactor(X(k), J_x, W(j), np.array([[-1.0]]), np.array([-r0]), noise)
    at = gtsam.Values()
    at.insert(X(k), pose)
    at.insert(W(j), float(level_m))
    return gtsam.LinearContainerFactor(linear, at)


class WaterLevel(VariableChain):
    """Hands out, per new state, its level variable, the walk from the previous state's level, and the tie."""

    def __init__(self, params: LevelParams) -> None:
        self.params = params
        super().__init__()

    def factors_for(
        self, k: int, t_ns: int, pose_guess: gtsam.Pose3, level_guess_m: float | None
    ) -> tuple[list[gtsam.NonlinearFactor], gtsam.Values]:
        """The factors and new values for state ``k`` at ``t_ns``. ``pose_guess`` (the state's initial value)
        is where the height factor is linearized, and its height seeds the first level; ``level_guess_m``
        (the previous level's estimate) seeds each later one."""
        z_guess_m = float(pose_guess.translation()[2])
        values = gtsam.Values()
        factors: list[gtsam.NonlinearFactor] = []
        self._begin()
        if self._last is None:
            values.insert(W(k), float(z_guess_m))
        else:
            k_prev, t_prev = self._last
            if k <= k_prev or t_ns <= t_prev:
                raise FusionError(f"the level of state {k} at {t_ns} ns is not after state {k_prev}'s at {t_prev} ns")
            dt = (t_ns - t_prev) / 1e9
            values.insert(W(k), float(z_guess_m if level_guess_m is None else level_guess_m))
            walk = gtsam.noiseModel.Isotropic.Sigma(1, self.params.walk_m_per_sqrt_s * float(np.sqrt(dt)))
            factors.append(gtsam.BetweenFactorDouble(W(k_prev), W(k), 0.0, walk))
        self._last = (k, t_ns)
        factors.append(height_factor(k, k, self.params.height_sigma_m, pose_guess, values.atDouble(W(k))))
        return factors, values
