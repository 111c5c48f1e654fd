"""ATE through evo: alignments do what they say, truth is interpolated at the estimate's stamps."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from pierlio.benchmarks.ate import MetricsError, ate, interpolate_poses


def _line(n: int, speed: float = 1.0, dt_ns: int = 10_000_000) -> tuple[np.ndarray, np.ndarray]:
    t = np.arange(n, dtype=np.int64) * dt_ns
    T = np.tile(np.eye(4), (n, 1, 1))
    T[:, 0, 3] = speed * t / 1e9
    return t, T


def test_a_constant_offset_is_removed_by_first_pose_alignment_only() -> None:
    t, T = _line(200)
    est = T.copy()
    est[:, 1, 3] += 2.0
    assert ate(t, est, t, T, "first-pose").rmse_m == pytest.approx(0.0, abs=1e-9)
    assert ate(t, est, t, T, "none").rmse_m == pytest.approx(2.0)


def test_drift_is_measured_and_se3_alignment_reduces_it() -> None:
    t, T = _line(501)
    T[:, 1, 3] = 0.2 * T[:, 0, 3] ** 2  # a curve: Umeyama needs more than a line
    est = T.copy()
    est[:, 2, 3] += 0.02 * T[:, 0, 3]  # 2 % vertical drift over 5 m
    first = ate(t, est, t, T, "first-pose")
    assert first.end_error_m == pytest.approx(0.1, rel=1e-6)
    assert first.path_length_m > 5.0
    assert ate(t, est, t, T, "se3").rmse_m < first.rmse_m
    with pytest.raises(MetricsError, match="alignment"):
        ate(*_line(50), *_line(50), "se3")


def test_first_pose_yaw_alignment_ignores_the_first_poses_tilt_but_not_a_climb() -> None:
    t, T = _line(501)  # 5 m along x
    est = T.copy()
    heading, pitch = np.radians(30.0), np.radians(0.5)
    c, s = np.cos(heading), np.sin(heading)
    offset = np.array([[c, -s, 0.0, 3.0], [s, c, 0.0, -1.0], [0.0, 0.0, 1.0, 0.5], [0.0, 0.0, 0.0, 1.0]])
    est = offset @ est  # another origin and heading: what no estimator can know
    est[0, :3, :3] = est[0, :3, :3] @ Rotation.from_euler("y", pitch).as_matrix()  # the first pose tilted
    assert ate(t, est, t, T, "first-pose-yaw").rmse_m == pytest.approx(0.0, abs=1e-9)
    assert ate(t, est, t, T, "first-pose").end_error_m == pytest.approx(5.0 * np.sin(pitch), rel=1e-3)
    pitched = np.eye(4)
    pitched[:3, :3] = Rotation.from_euler("y", pitch).as_matrix()
    climbing = offset @ pitched @ T  # every pose tilted, and the path climbing with it
    assert ate(t, climbing, t, T, "first-pose-yaw").end_error_m == pytest.approx(5.0 * np.sin(pitch), rel=1e-3)


def test_truth_is_interpolated_between_its_samples() -> None:
    t, T = _line(11, dt_ns=100_000_000)
    mid = np.array([50_000_000, 950_000_000], dtype=np.int64)
    np.testing.assert_allclose(interpolate_poses(mid, t, T)[:, 0, 3], [0.05, 0.95])
    est_t = mid
    est = interpolate_poses(mid, t, T)
    assert ate(est_t, est, t, T, "none").rmse_m == pytest.approx(0.0, abs=1e-12)


def test_no_overlap_is_an_error() -> None:
    t, T = _line(10)
    with pytest.raises(MetricsError, match="overlap"):
        ate(t + 10**12, T, t, T)
