"""The GNSS pieces on their own: the factor's analytic Jacobians, the screening of fixes (each reason), the
covariance fallbacks, the extrapolation, the closed-form alignment and its outlier check, and the gate."""

from __future__ import annotations

import math

import gtsam
import numpy as np
import numpy.typing as npt
import pytest

from pierlio.drivers.types import FixQuality, GnssFix
from pierlio.fusion import gnss as g
from pierlio.fusion.alignment import fit_rejecting_outliers, fit_yaw_translation, horizontal_baseline
from pierlio.fusion.gating import mahalanobis, threshold
from pierlio.fusion.params import GnssParams

FloatArray = npt.NDArray[np.float64]
COV_1CM = ((1e-4, 0.0, 0.0), (0.0, 1e-4, 0.0), (0.0, 0.0, 4e-4))


def _fix(quality: FixQuality = FixQuality.RTK_FIXED, cov: object = COV_1CM, h: float | None = 0.01,
         v: float | None = 0.02, lat: float = 35.1) -> GnssFix:  # fmt: skip
    return GnssFix(0, lat, 129.04, 30.0, quality, 20, cov, h, v)  # type: ignore[arg-type]


def _numerical(f: object, x0: object, dim: int, retract: object, eps: float = 1e-6) -> FloatArray:
    J = np.zeros((3, dim))
    for i in range(dim):
        d = np.zeros(dim)
        d[i] = eps
        J[:, i] = (f(retract(x0, d)) - f(retract(x0, -d))) / (2 * eps)  # type: ignore[operator]
    return J


def _check_jacobians(
    E: gtsam.Pose3, X: gtsam.Pose3, v: FloatArray, lever: FloatArray, dt: float, z: FloatArray
) -> None:
    r, H_X, H_V, H_E = g.residual(E, X, v, lever, dt, z)

    def pose_retract(P: gtsam.Pose3, d: FloatArray) -> gtsam.Pose3:
        return P.retract(d)

    num_X = _numerical(lambda P: g.residual(E, P, v, lever, dt, z)[0], X, 6, pose_retract)
    num_E = _numerical(lambda P: g.residual(P, X, v, lever, dt, z)[0], E, 6, pose_retract)
    num_V = _numerical(lambda u: g.residual(E, X, u, lever, dt, z)[0], v, 3, np.add)
    np.testing.assert_allclose(H_X, num_X, atol=1e-6)
    np.testing.assert_allclose(H_E, num_E, atol=1e-6)
    np.testing.assert_allclose(H_V, num_V, atol=1e-6)
    np.testing.assert_allclose(r, E.transformFrom(X.transformFrom(lever) + v * dt) - z, atol=1e-9)


def test_the_factor_jacobians_match_numerical_derivatives() -> None:
    rng = np.random.default_rng(0)
    for _ in range(5):
        E = gtsam.Pose3(gtsam.Rot3.Expmap(rng.normal(size=3)), rng.normal(size=3) * 50)
        X = gtsam.Pose3(gtsam.Rot3.Expmap(rng.normal(size=3)), rng.normal(size=3) * 5)
        v, lever, z = rng.normal(size=3), rng.normal(size=3), rng.normal(size=3)
        _check_jacobians(E, X, v, lever, float(rng.uniform(-0.2, 0.2)), z)


def test_the_custom_factor_gives_the_same_residual_and_whitening() -> None:
    E = gtsam.Pose3(gtsam.Rot3.Yaw(0.3), [10.0, -4.0, 1.0])
    X, v = gtsam.Pose3(gtsam.Rot3.Roll(0.1), [1.0, 2.0, 0.0]), np.array([0.5, 0.1, 0.0])
    z, lever = np.array([12.0, -1.0, 1.5]), np.array([-0.2, 0.0, 0.8])
    factor = g.gnss_factor((1, 2, 3), z, lever, 0.05, gtsam.noiseModel.Isotropic.Sigma(3, 0.1))
    values = gtsam.Values()
    values.insert(1, X)
    values.insert(2, v)
    values.insert(3, E)
    r = g.residual(E, X, v, lever, 0.05, z)[0]
    assert factor.error(values) == pytest.approx(0.5 * float(r @ r) / 0.01)


def test_each_screening_reason() -> None:
    p = GnssParams()
    assert g.screen(_fix(lat=math.nan), p, aligning=False) == (None, g.NAN)
    assert g.screen(_fix(FixQuality.NO_FIX), p, aligning=False) == (None, g.NO_FIX)
    assert g.screen(_fix(FixQuality.SINGLE), GnssParams(min_quality="dgnss"), aligning=False) == (None, g.QUALITY)
    # While aligning (nothing to gate against) only the stricter quality and accuracy pass.
    assert g.screen(_fix(FixQuality.DGNSS), p, aligning=True) == (None, g.QUALITY)
    wide = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 4.0))
    assert g.screen(_fix(FixQuality.RTK_FLOAT, wide), p, aligning=True) == (None, g.SIGMA)
    assert g.screen(_fix(FixQuality.DGNSS, wide), p, aligning=False)[1] == g.ACCEPTED
    huge = ((36.0, 0.0, 0.0), (0.0, 36.0, 0.0), (0.0, 0.0, 100.0))
    assert g.screen(_fix(FixQuality.SINGLE, huge), p, aligning=False) == (None, g.SIGMA)
    zeros = ((0.0,) * 3,) * 3
    assert g.screen(_fix(cov=zeros, h=None, v=None), p, aligning=False) == (None, g.NO_COVARIANCE)
    cov, reason = g.screen(_fix(), p, aligning=False)
    assert reason == g.ACCEPTED and cov is not None
    np.testing.assert_allclose(np.diag(cov), np.array([1e-4, 1e-4, 4e-4]) + p.sigma_floor_m**2)


def test_covariance_falls_back_to_the_accuracy_estimates() -> None:
    full = ((4e-4, 1e-4, 0.0), (1e-4, 4e-4, 0.0), (0.0, 0.0, 9e-4))
    np.testing.assert_allclose(g.fix_covariance(_fix(cov=full)), np.array(full))  # type: ignore[arg-type]
    zeros = ((0.0,) * 3,) * 3
    fallback = g.fix_covariance(_fix(cov=zeros, h=0.5, v=1.0))
    assert fallback is not None
    np.testing.assert_allclose(fallback, np.diag([0.25, 0.25, 1.0]))  # hAcc whole on each horizontal axis
    nan = ((math.nan,) * 3,) * 3
    assert g.fix_covariance(_fix(cov=nan, h=None, v=1.0)) is None


def test_the_lever_arm_turns_with_the_body_and_the_extrapolation_loosens_with_time() -> None:
    arm = np.array([0.0, 0.0, 0.8])
    turned = g.lever_arm(arm, np.array([0.3, 0.0, 0.0]), 0.1)  # rolling at 0.3 rad/s for 0.1 s
    assert turned[1] == pytest.approx(-0.8 * math.sin(0.03)) and np.linalg.norm(turned) == pytest.approx(0.8)
    p = GnssParams()
    assert np.all(g.extrapolation_covariance(p, 0.8, 0.0, 0.05) == 0.0)
    small, large = g.extrapolation_covariance(p, 0.8, 0.05, 0.05), g.extrapolation_covariance(p, 0.8, 0.2, 0.05)
    assert 0.0 < small[0, 0] < large[0, 0] and large[0, 1] == 0.0


def test_alignment_recovers_yaw_and_translation_and_drops_a_jump() -> None:
    rng = np.random.default_rng(3)
    p_L = np.column_stack([np.linspace(0, 6, 30), 0.5 * np.sin(np.linspace(0, 3, 30)), 0.1 * rng.normal(size=30)])
    yaw, t = math.radians(-137.0), np.array([250.0, -40.0, 1.5])
    R = np.array([[math.cos(yaw), -math.sin(yaw), 0.0], [math.sin(yaw), math.cos(yaw), 0.0], [0.0, 0.0, 1.0]])
    p_ENU = p_L @ R.T + t + rng.normal(size=(30, 3)) * 0.01
    T = fit_yaw_translation(p_L, p_ENU)
    assert math.atan2(T[1, 0], T[0, 0]) == pytest.approx(yaw, abs=math.radians(0.3))
    np.testing.assert_allclose(T[:3, 3], t, atol=0.05)
    assert horizontal_baseline(p_L) == pytest.approx(np.max(np.hypot(p_L[:, 0], p_L[:, 1] - p_L[0, 1])))
    jumped = p_ENU.copy()
    jumped[7] += [5.0, 0.0, 0.0]
    cov = np.tile(np.diag([1e-4, 1e-4, 4e-4]), (30, 1, 1))
    naive = fit_yaw_translation(p_L, jumped)
    T2, inliers = fit_rejecting_outliers(p_L, jumped, cov, threshold(0.999, 3), 0.1)
    assert inliers.sum() == 29 and not inliers[7]
    assert abs(math.atan2(T2[1, 0], T2[0, 0]) - yaw) < 0.2 * abs(math.atan2(naive[1, 0], naive[0, 0]) - yaw)


def test_the_gate_statistic_adds_the_estimate_covariance() -> None:
    # A prior on one 3-vector: innovation 3 m on x, factor sigma 1 m; the estimate's own sigma 2 m on x.
    key = 5
    factor = gtsam.PriorFactorVector(key, np.array([3.0, 0.0, 0.0]), gtsam.noiseModel.Isotropic.Sigma(3, 1.0))
    values = gtsam.Values()
    values.insert(key, np.zeros(3))
    assert mahalanobis(factor, values, lambda keys: np.diag([4.0, 0.0, 0.0])) == pytest.approx(3.0 / math.sqrt(5.0))
    assert mahalanobis(factor, values, lambda keys: np.zeros((3, 3))) == pytest.approx(3.0)
    assert threshold(0.999, 3) == pytest.approx(math.sqrt(16.266), abs=1e-3)
