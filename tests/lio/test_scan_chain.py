"""The scans between smoother states: placed by their state's optimized pose, moved with it, retired with
their smoother; and the covariance of the increments a state's LiDAR factor spans."""

from __future__ import annotations

import numpy as np
import pytest

from pierlio.lio import so3
from pierlio.lio.scan_chain import AnchoredScan, ScanChain, compose_covariance


def _pose(rotvec: list[float], t: list[float]) -> np.ndarray:
    return so3.transform(so3.exp_so3(np.array([rotvec]))[0], np.array(t))


def test_a_scan_follows_its_state_when_the_state_moves() -> None:
    chain = ScanChain()
    T_k_B = _pose([0.0, 0.0, 0.1], [0.3, 0.0, 0.0])
    chain.add(AnchoredScan(100, 4, T_k_B, np.zeros(3)))
    chain.add(AnchoredScan(200, 5, T_k_B, np.zeros(3)))
    before = {4: _pose([0.0, 0.0, 0.0], [1.0, 2.0, 0.0])}
    ((t, T),) = chain.poses(before.get)  # state 5 unknown: its scan is left out, not guessed
    assert t == 100
    np.testing.assert_allclose(T, before[4] @ T_k_B, atol=1e-12)
    after = {4: _pose([0.0, 0.0, 0.5], [1.5, 2.0, 0.1]), 5: np.eye(4)}  # a loop closure moved state 4
    rows = chain.poses(after.get)
    assert [r[0] for r in rows] == [100, 200]
    np.testing.assert_allclose(rows[0][1], after[4] @ T_k_B, atol=1e-12)
    assert chain.last is not None and chain.last.k == 5


def test_retired_scans_are_returned_once_and_order_is_enforced() -> None:
    chain = ScanChain()
    chain.add(AnchoredScan(100, 1, np.eye(4), np.zeros(3)))
    with pytest.raises(ValueError, match="not after"):
        chain.add(AnchoredScan(100, 1, np.eye(4), np.zeros(3)))
    assert len(chain.retire({1: np.eye(4)}.get)) == 1
    assert len(chain) == 0 and chain.last is None


def test_the_composed_covariance_matches_sampled_increments() -> None:
    rng = np.random.default_rng(7)
    T_a_i, T_i_b = _pose([0.1, -0.2, 0.6], [0.4, 0.1, -0.05]), _pose([-0.05, 0.1, 0.3], [0.3, -0.2, 0.02])
    L1, L2 = rng.normal(0.0, 0.02, (6, 6)), rng.normal(0.0, 0.02, (6, 6))
    cov1, cov2 = L1 @ L1.T + 1e-5 * np.eye(6), L2 @ L2.T + 1e-5 * np.eye(6)
    n = 20000
    xi1 = rng.multivariate_normal(np.zeros(6), cov1, n)
    xi2 = rng.multivariate_normal(np.zeros(6), cov2, n)
    T_ab = T_a_i @ T_i_b
    errors = np.array(
        [
            so3.log_se3(so3.inverse(T_ab) @ T_a_i @ so3.exp_se3(e1) @ T_i_b @ so3.exp_se3(e2))
            for e1, e2 in zip(xi1, xi2, strict=True)
        ]
    )
    sampled = np.cov(errors.T)
    predicted = compose_covariance(cov1, T_i_b, cov2)
    scale = np.sqrt(np.outer(np.diag(predicted), np.diag(predicted)))
    np.testing.assert_allclose(sampled / scale, predicted / scale, atol=0.05)
    # Without carrying the first error into b's frame (a plain sum) the rotation-translation terms are wrong.
    assert np.abs((cov1 + cov2 - sampled) / scale).max() > 0.1
