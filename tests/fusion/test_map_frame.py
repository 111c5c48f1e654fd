"""The map-frame anchor: its Jacobians against finite differences, the frame chain's bookkeeping, and that
a small graph places a tilted map where gravity-free positions alone could not."""

from __future__ import annotations

import gtsam
import numpy as np
import pytest
from gtsam.symbol_shorthand import M, X

from pierlio.fusion.errors import FusionError
from pierlio.fusion.map_frame import MapFrame, MapFrameParams, anchor_factor

PARAMS = MapFrameParams(tilt_sigma_rad=0.01, walk_m_per_sqrt_s=0.01, walk_rad_per_sqrt_s=5e-4)
SECOND = 1_000_000_000


def _random_pose(rng: np.random.Generator) -> gtsam.Pose3:
    return gtsam.Pose3(gtsam.Rot3.Expmap(rng.normal(0.0, 0.5, 3)), rng.normal(0.0, 5.0, 3))


def test_jacobians_match_finite_differences() -> None:
    rng = np.random.default_rng(7)
    p_map = rng.normal(0.0, 10.0, 3)
    factor = anchor_factor(1, 1, p_map, np.eye(3))  # unit noise: whitened = raw
    values = gtsam.Values()
    values.insert(X(1), _random_pose(rng))
    values.insert(M(1), _random_pose(rng))
    A, b = factor.linearize(values).jacobian()  # columns: X(1) then M(1); b = -error
    eps = 1e-6
    for block, key in enumerate((X(1), M(1))):
        for i in range(6):
            step = np.zeros(6)
            step[i] = eps
            moved = gtsam.Values(values)
            moved.update(key, values.atPose3(key).retract(step))
            numeric = (factor.unwhitenedError(moved) - factor.unwhitenedError(values)) / eps
            np.testing.assert_allclose(A[:, 6 * block + i], numeric, atol=1e-4)
    np.testing.assert_allclose(-b, factor.unwhitenedError(values), atol=1e-12)


def test_frames_chain_pin_the_first_and_refuse_time_going_backwards() -> None:
    frames = MapFrame(PARAMS)
    factors, values = frames.factors_for(3, 1 * SECOND, np.zeros(3), np.eye(3) * 1e-4, None)
    assert values.exists(M(3)) and len(factors) == 2  # the prior and the anchor
    assert isinstance(factors[0], gtsam.PriorFactorPose3)
    frames.committed()
    factors, values = frames.factors_for(4, 2 * SECOND, np.ones(3), np.eye(3) * 1e-4, gtsam.Pose3())
    assert isinstance(factors[0], gtsam.BetweenFactorPose3) and frames.current == 4
    frames.rollback()  # the smoother dropped that batch: state 3's frame is the newest again
    assert frames.current == 3
    with pytest.raises(FusionError, match="does not follow"):
        frames.factors_for(5, 1 * SECOND, np.zeros(3), np.eye(3), gtsam.Pose3())
    frames.reset()
    assert frames.current is None


def test_a_tilted_map_is_placed_by_the_states_heights() -> None:
    """Positions registered in a map tilted 0.3 deg about x: with the states' heights known (as gravity and
    the water level make them), the graph finds the tilt and the horizontal positions stay right."""
    tilt = np.radians(0.3)
    T_L_map = gtsam.Pose3(gtsam.Rot3.Rx(tilt), np.zeros(3))
    graph, values = gtsam.NonlinearFactorGraph(), gtsam.Values()
    frames = MapFrame(PARAMS)
    previous = None
    for k in range(20):
        p_L = np.array([0.0, 0.5 * k, 0.0])  # along y: the tilt about x lifts it
        p_map = T_L_map.transformTo(p_L)
        values.insert(X(k), gtsam.Pose3(gtsam.Rot3(), p_map))  # start where the map says
        # Level and at height 0 (gravity, the water level); nothing said about x and y.
        sigmas = np.array([1e-3, 1e-3, 1e-3, 1e3, 1e3, 0.005])
        graph.add(gtsam.PriorFactorPose3(X(k), gtsam.Pose3(), gtsam.noiseModel.Diagonal.Sigmas(sigmas)))
        factors, new = frames.factors_for(k, (k + 1) * SECOND, p_map, np.eye(3) * 1e-4, previous)
        for factor in factors:
            graph.add(factor)
        values.insert(new)
        previous = gtsam.Pose3()
    result = gtsam.LevenbergMarquardtOptimizer(graph, values).optimize()
    found_tilt = gtsam.Rot3.Logmap(result.atPose3(M(19)).rotation())[0]
    assert found_tilt == pytest.approx(tilt, abs=0.2 * tilt)
    end = result.atPose3(X(19)).translation()
    assert abs(end[2]) < 0.01 and end[1] == pytest.approx(9.5, abs=0.01)
