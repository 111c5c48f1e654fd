"""When a registration becomes a LiDAR factor, when the map takes the scan anyway, and the factor's covariance."""

from __future__ import annotations

import numpy as np
import pytest

from pierlio.lio import scan_health, so3
from pierlio.lio.config import HealthParams
from pierlio.lio.degeneracy import DegeneracyReport
from pierlio.lio.registration import RegistrationResult


def _reg(
    moved_m: float = 0.05, inliers: float = 0.8, first: bool = False, cov_scale: float = 1e-4
) -> RegistrationResult:
    guess = so3.transform(np.eye(3), np.array([1.0, 2.0, 0.0]))
    result = guess @ so3.transform(np.eye(3), np.array([moved_m, 0.0, 0.0]))
    report = DegeneracyReport(np.eye(6), np.ones(6), 1.0, np.eye(6), np.ones(6), np.zeros(6, dtype=bool))
    return RegistrationResult(
        stamp_ns=1, T_L_B=result, T_L_B_guess=guess, correspondences=500, source_points=600, inlier_share=inliers,
        mean_residual_m=0.02, threshold_m=0.1, covariance=np.eye(6) * cov_scale, degeneracy=report, first_scan=first,
    )  # fmt: skip


@pytest.mark.parametrize(
    ("reg", "trusted", "why", "unmapped"),
    [
        (_reg(), True, "ok", False),
        (_reg(first=True), False, "empty map", False),
        (_reg(inliers=0.1), False, "inlier share 0.10", True),  # new view, small pull: the map takes it
        (_reg(moved_m=1.5), False, "correction 1.50 m", False),
        (_reg(moved_m=1.5, inliers=0.1), False, "inlier share 0.10", False),  # pulled far: kept out of the map
    ],
)
def test_judge_and_unmapped(reg: RegistrationResult, trusted: bool, why: str, unmapped: bool) -> None:
    h = HealthParams()
    assert scan_health.judge(reg, h) == (trusted, why)
    assert scan_health.sees_the_unmapped(reg, h) is unmapped


def test_covariance_scaled_and_fallback() -> None:
    h = HealthParams(lidar_sigma_scale=3.0)
    np.testing.assert_allclose(scan_health.lidar_covariance(_reg(), h), np.eye(6) * 9e-4)
    fallback = scan_health.lidar_covariance(_reg(cov_scale=float("nan")), h)
    assert np.all(np.isfinite(fallback)) and np.all(np.linalg.eigvalsh(fallback) > 0)
    fallback[0, 0] = 5.0  # a copy: the next caller's fallback is unchanged
    assert scan_health.lidar_covariance(_reg(first=True), h)[0, 0] == pytest.approx(1e-2)
