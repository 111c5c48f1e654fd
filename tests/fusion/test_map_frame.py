"""The map-frame anchor: what it measures, the frame chain's bookkeeping, and that a small graph places a
tilted map by the states' heights."""

from __future__ import annotations

import gtsam
import numpy as np
import pytest
from gtsam.symbol_shorthand import M, X

from pierlio.fusion.errors import FusionError
from pierlio.fusion.map_frame import MapFrame, MapFrameParams, anchor_factor

PARAMS = MapFrameParams(tilt_sigma_rad=0.01, walk_m_per_sqrt_m=0.016, walk_rad_per_sqrt_m=8e-4)
SECOND = 1_000_000_000


def _pose(p: np.ndarray, R: gtsam.Rot3 | None = None) -> np.ndarray:
    return gtsam.Pose3(R if R is not None else gtsam.Rot3(), p).matrix()


def test_the_anchor_measures_the_position_not_the_orientation() -> None:
    """A 1 cm offset along the registration's sigma of 1 cm is one sigma; a 1 deg tilt between the graph's
    orientation and the registration's costs next to nothing (the orientation is not measured)."""
    factor = anchor_factor(1, 0, _pose(np.array([3.0, 4.0, 0.0])), np.eye(3) * 1e-4)
    values = gtsam.Values()
    values.insert(M(0), gtsam.Pose3())
    values.insert(X(1), gtsam.Pose3(gtsam.Rot3(), np.array([3.01, 4.0, 0.0])))
    assert factor.error(values) == pytest.approx(0.5, rel=1e-3)  # 0.5 * whitened^2
    values.update(X(1), gtsam.Pose3(gtsam.Rot3.Rx(np.radians(1.0)), np.array([3.0, 4.0, 0.0])))
    assert factor.error(values) < 1e-3


def test_frames_begin_at_keyframes_and_refuse_time_going_backwards() -> None:
    frames = MapFrame(PARAMS)
    cov = np.eye(3) * 1e-4
    factors, values = frames.factors_for(3, 1 * SECOND, np.eye(4), cov, None, new_frame=False)
    assert values.exists(M(3)) and len(factors) == 2  # the first state begins a frame: its prior, the anchor
    assert isinstance(factors[0], gtsam.PriorFactorPose3)
    frames.committed()
    factors, values = frames.factors_for(4, 2 * SECOND, np.eye(4), cov, gtsam.Pose3(), new_frame=False)
    assert values.size() == 0 and len(factors) == 1 and frames.current == 3  # shares state 3's frame
    assert factors[0].keys() == [M(3), X(4)]
    frames.committed()
    factors, values = frames.factors_for(5, 3 * SECOND, np.eye(4), cov, gtsam.Pose3(), new_frame=True)
    assert isinstance(factors[0], gtsam.BetweenFactorPose3) and frames.current == 5
    frames.rollback()  # the smoother dropped that batch: state 3's frame is the newest again
    assert frames.current == 3
    with pytest.raises(FusionError, match="does not follow"):
        frames.factors_for(6, 1 * SECOND, np.eye(4), cov, gtsam.Pose3(), new_frame=True)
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
        factors, new = frames.factors_for(k, (k + 1) * SECOND, _pose(p_map), np.eye(3) * 1e-4, previous, k % 5 == 0)
        for factor in factors:
            graph.add(factor)
        values.insert(new)
        previous = gtsam.Pose3()
    result = gtsam.LevenbergMarquardtOptimizer(graph, values).optimize()
    found_tilt = gtsam.Rot3.Logmap(result.atPose3(M(15)).rotation())[0]
    assert found_tilt == pytest.approx(tilt, abs=0.2 * tilt)
    end = result.atPose3(X(19)).translation()
    assert abs(end[2]) < 0.01 and end[1] == pytest.approx(9.5, abs=0.01)


def _anchor_sigma_m(factors: list[gtsam.NonlinearFactor]) -> float:
    """The anchor's (the last factor's) translation sigma along x, from its error at a 1 mm offset."""
    anchor = factors[-1]
    frame, state = anchor.keys()
    values = gtsam.Values()
    values.insert(frame, gtsam.Pose3())
    values.insert(state, gtsam.Pose3(gtsam.Rot3(), np.array([1e-3, 0.0, 0.0])))
    return float(1e-3 / np.sqrt(2.0 * anchor.error(values)))


def test_anchors_closer_than_the_correlation_time_share_its_information() -> None:
    """With a 0.8 s correlation time, anchors 0.2 s apart each get 4x the registration's variance, 1 s
    apart their own; a dropped batch takes its anchor's time back with it."""
    frames = MapFrame(MapFrameParams(0.01, 0.016, 8e-4, correlation_time_s=0.8))
    cov, fifth = np.eye(3) * 1e-4, SECOND // 5
    assert _anchor_sigma_m(frames.factors_for(0, SECOND, np.eye(4), cov, None, True)[0]) == pytest.approx(0.01)
    frames.committed()
    sigma = _anchor_sigma_m(frames.factors_for(1, SECOND + fifth, np.eye(4), cov, gtsam.Pose3(), False)[0])
    assert sigma == pytest.approx(0.02)
    frames.committed()
    frames.factors_for(2, SECOND + 2 * fifth, np.eye(4), cov, gtsam.Pose3(), False)
    frames.rollback()  # state 2's batch dropped: the next anchor is 0.4 s after state 1's, not 0.2 s
    sigma = _anchor_sigma_m(frames.factors_for(2, SECOND + 3 * fifth, np.eye(4), cov, gtsam.Pose3(), False)[0])
    assert sigma == pytest.approx(0.01 * np.sqrt(2.0))
    frames.committed()
    sigma = _anchor_sigma_m(frames.factors_for(3, 2 * SECOND + 3 * fifth, np.eye(4), cov, gtsam.Pose3(), False)[0])
    assert sigma == pytest.approx(0.01)
    frames.reset()
    assert _anchor_sigma_m(frames.factors_for(9, 9 * SECOND, np.eye(4), cov, None, True)[0]) == pytest.approx(0.01)


def _walk_sigmas(factor: gtsam.NonlinearFactor) -> np.ndarray:
    assert isinstance(factor, gtsam.BetweenFactorPose3)
    return np.asarray(factor.noiseModel().sigmas(), dtype=np.float64)


def test_the_frames_walk_with_the_distance_moved_not_the_time() -> None:
    """A frame 4 m on walks by 2 x the per-sqrt-metre sigmas, however long it took; one begun where the last
    did, a minute later, by the floor; a dropped batch takes its frame's origin back with it."""
    frames = MapFrame(PARAMS)
    cov = np.eye(3) * 1e-4
    frames.factors_for(0, SECOND, _pose(np.array([1.0, 2.0, 0.0])), cov, None, True)
    frames.committed()
    moved = frames.factors_for(1, 90 * SECOND, _pose(np.array([1.0, 6.0, 0.0])), cov, gtsam.Pose3(), True)[0][0]
    assert np.allclose(_walk_sigmas(moved), [2 * 8e-4] * 3 + [2 * 0.016] * 3)
    frames.rollback()  # state 1's batch dropped: its frame, and where it began, are gone
    held = frames.factors_for(1, 60 * SECOND, _pose(np.array([1.0, 2.0, 0.0])), cov, gtsam.Pose3(), True)[0][0]
    assert np.allclose(_walk_sigmas(held), [1e-5] * 3 + [1e-3] * 3)
    frames.committed()
    again = frames.factors_for(2, 61 * SECOND, _pose(np.array([2.0, 2.0, 0.0])), cov, gtsam.Pose3(), True)[0][0]
    assert np.allclose(_walk_sigmas(again), [8e-4] * 3 + [0.016] * 3)  # 1 m from state 1's origin
