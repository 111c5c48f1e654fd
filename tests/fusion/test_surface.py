"""The water level: estimated, not pinned to the start height; a chain (one level per state) that follows a
slow tide; its linearized factor against the exact residual; and the bookkeeping that rolls back with a
failed smoother batch."""

from __future__ import annotations

import math

import gtsam
import numpy as np
import pytest
from gtsam.symbol_shorthand import W, X

from pierlio.fusion.errors import FusionError
from pierlio.fusion.surface import LevelParams, WaterLevel, height_factor

HEAVE_M, PERIOD_S, RATE_HZ = 0.15, 2.0, 10.0


def _heave_graph(
    level: WaterLevel, duration_s: float, tide_m_s: float = 0.0, rate_hz: float = RATE_HZ, rise_sigma_m: float = 5e-3
) -> tuple[gtsam.Values, np.ndarray]:
    """States on a regular wave starting on its crest, their relative heights known to ``rise_sigma_m`` (what
    the IMU and LiDAR give between states), the first state anchored at 0 in L (so the true level is
    -HEAVE_M)."""
    n = int(duration_s * rate_hz)
    t = np.arange(n) / rate_hz
    z = HEAVE_M * np.cos(2 * math.pi * t / PERIOD_S) + tide_m_s * t - HEAVE_M
    graph, values = gtsam.NonlinearFactorGraph(), gtsam.Values()
    tight = gtsam.noiseModel.Isotropic.Sigma(6, 1e-3)
    step = gtsam.noiseModel.Diagonal.Sigmas(np.array([1e-3] * 3 + [1e-3, 1e-3, rise_sigma_m]))
    graph.add(gtsam.PriorFactorPose3(X(0), gtsam.Pose3(), tight))
    for k in range(n):
        values.insert(X(k), gtsam.Pose3(gtsam.Rot3(), np.array([0.0, 0.0, 0.0])))
        if k:
            graph.add(
                gtsam.BetweenFactorPose3(X(k - 1), X(k), gtsam.Pose3(gtsam.Rot3(), [0, 0, z[k] - z[k - 1]]), step)
            )
        factors, new = level.factors_for(k, int(t[k] * 1e9), gtsam.Pose3(), None if k == 0 else 0.0)
        for f in factors:
            graph.add(f)
        values.insert(new)
    return gtsam.LevenbergMarquardtOptimizer(graph, values).optimize(), z


def test_the_level_is_the_mean_water_not_the_start_height() -> None:
    level = WaterLevel(LevelParams(height_sigma_m=0.3, walk_m_per_sqrt_s=0.002))
    result, z = _heave_graph(level, 20.0)
    # Started on a crest: the level sits a wave amplitude below the start, and every height is right.
    levels = np.array([result.atDouble(W(k)) for k in range(z.size)])
    np.testing.assert_allclose(levels, -HEAVE_M, atol=0.015)
    heights = np.array([result.atPose3(X(k)).translation()[2] for k in range(z.size)])
    assert np.abs(heights - z).max() < 0.02


def test_the_chain_follows_a_slow_tide() -> None:
    level = WaterLevel(LevelParams(height_sigma_m=0.3, walk_m_per_sqrt_s=0.005))
    tide = 0.0003  # m/s: about a metre an hour, a strong tide
    # Relative heights known to 1 mm a step (a LiDAR seeing the deck): 3.5 cm over the 1200 steps.
    result, _ = _heave_graph(level, 600.0, tide_m_s=tide, rate_hz=2.0, rise_sigma_m=1e-3)
    assert level.current == 1199  # one level per state
    levels = np.array([result.atDouble(W(k)) for k in range(1200)])
    true_levels = -HEAVE_M + tide * np.arange(1200) / 2.0
    np.testing.assert_allclose(levels, true_levels, atol=0.04)
    assert levels[-1] - levels[0] > 0.12  # it moved with the tide (0.18 m)


def _exact_error(pose: gtsam.Pose3, level_m: float, sigma_m: float) -> float:
    return 0.5 * ((float(pose.translation()[2]) - level_m) / sigma_m) ** 2


def test_the_linearized_height_factor_matches_the_exact_residual_near_its_linearization_point() -> None:
    at_pose = gtsam.Pose3(gtsam.Rot3.RzRyRx(0.3, -0.2, 1.1), np.array([1.0, -2.0, 0.4]))
    factor = height_factor(0, 0, 0.3, at_pose, 0.1)
    assert set(factor.keys()) == {X(0), W(0)}
    rng = np.random.default_rng(7)
    for _ in range(20):
        # What a state moves by once added: centimetres to half a metre, a degree or two, a level change.
        xi = np.concatenate([rng.normal(0.0, 0.02, 3), rng.normal(0.0, 0.3, 3)])
        values = gtsam.Values()
        values.insert(X(0), at_pose.retract(xi))
        level = 0.1 + float(rng.normal(0.0, 0.05))
        values.insert(W(0), level)
        exact = _exact_error(values.atPose3(X(0)), level, 0.3)
        # The residual to within 2 cm (a fifteenth of its sigma), so the error to that share of its square root.
        assert abs(np.sqrt(2 * factor.error(values)) - np.sqrt(2 * exact)) < 0.02 / 0.3
    at = gtsam.Values()
    at.insert(X(0), at_pose)
    at.insert(W(0), 0.1)
    assert factor.error(at) == pytest.approx(_exact_error(at_pose, 0.1, 0.3), abs=1e-12)


def test_a_tilted_state_measures_its_height_in_l_not_along_its_own_axis() -> None:
    tilted = gtsam.Pose3(gtsam.Rot3.Rx(0.5), np.array([0.0, 0.0, 0.0]))
    factor = height_factor(0, 0, 0.3, tilted, 0.0)
    values = gtsam.Values()
    values.insert(X(0), tilted.retract(np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.1])))  # 0.1 m along body z
    values.insert(W(0), 0.0)
    expected_dz = 0.1 * np.cos(0.5)
    assert np.sqrt(2 * factor.error(values)) * 0.3 == pytest.approx(expected_dz, abs=1e-9)


def _at_height(z_m: float) -> gtsam.Pose3:
    return gtsam.Pose3(gtsam.Rot3(), np.array([0.0, 0.0, z_m]))


def test_a_level_handed_out_in_a_failed_batch_is_forgotten() -> None:
    level = WaterLevel(LevelParams(height_sigma_m=0.3, walk_m_per_sqrt_s=0.002))
    factors, values = level.factors_for(0, 0, gtsam.Pose3(), None)
    assert level.current == 0 and values.exists(W(0)) and len(factors) == 1  # the first: only the height
    level.committed()
    factors, values = level.factors_for(1, 100_000_000, _at_height(0.1), 0.0)
    factors2, _ = level.factors_for(2, 200_000_000, _at_height(0.1), 0.0)  # two states in one batch
    assert level.current == 2 and values.exists(W(1)) and len(factors) == len(factors2) == 2  # walk and height
    level.rollback()
    assert level.current == 0  # both gone: the next walks from the last committed level
    factors, values = level.factors_for(3, 300_000_000, _at_height(0.1), 0.0)
    assert level.current == 3 and values.exists(W(3)) and set(factors[0].keys()) == {W(0), W(3)}
    with pytest.raises(FusionError, match="not after"):
        level.factors_for(3, 300_000_000, _at_height(0.1), 0.0)
    level.reset()
    assert level.current is None
