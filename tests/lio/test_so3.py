"""The rotation helpers against independent implementations (scipy's Rotation, gtsam's Pose3), across the
angle regimes their code paths split on: near zero, either side of the series threshold, large, near pi."""

from __future__ import annotations

import gtsam
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from pierlio.lio import so3

# Either side of each switch in so3: the small-angle log, the 0.05 rad series, and up to near pi.
ANGLES_RAD = [0.0, 1e-9, 1e-5, 0.01, 0.0499, 0.0501, 0.3, 1.5, 3.0]


def _twists(angle_rad: float, n: int = 20) -> np.ndarray:
    rng = np.random.default_rng(int(angle_rad * 1e6) + 7)
    axes = rng.normal(size=(n, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    return np.hstack([axes * angle_rad, rng.normal(scale=2.0, size=(n, 3))])


@pytest.mark.parametrize("angle_rad", ANGLES_RAD)
def test_one_rotation_agrees_with_scipy_and_with_the_batched_path(angle_rad: float) -> None:
    omegas = _twists(angle_rad)[:, :3]
    batched = so3.exp_so3(omegas)
    for omega, R_batched in zip(omegas, batched, strict=True):
        R = so3.exp_so3(omega)
        # the series below 0.05 rad is exact to 3e-12 (so3._SERIES_MAX_ANGLE_RAD)
        np.testing.assert_allclose(R, Rotation.from_rotvec(omega).as_matrix(), rtol=0, atol=5e-12)
        np.testing.assert_allclose(R, R_batched, rtol=0, atol=1e-13)
        np.testing.assert_allclose(so3.log_so3(R), omega, rtol=0, atol=1e-11)


@pytest.mark.parametrize("angle_rad", ANGLES_RAD)
def test_se3_exp_and_log_agree_with_gtsam(angle_rad: float) -> None:
    for xi in _twists(angle_rad):
        T = so3.exp_se3(xi)
        np.testing.assert_allclose(T, gtsam.Pose3.Expmap(xi).matrix(), rtol=0, atol=1e-12)
        np.testing.assert_allclose(so3.log_se3(T), gtsam.Pose3.Logmap(gtsam.Pose3(T)), rtol=0, atol=1e-11)
        np.testing.assert_allclose(so3.log_se3(T), xi, rtol=0, atol=1e-11)
        moved = so3.exp_se3_apply(xi[None, :], np.array([[0.3, -1.0, 2.0]]))[0]
        np.testing.assert_allclose(moved, T[:3, :3] @ [0.3, -1.0, 2.0] + T[:3, 3], rtol=0, atol=1e-12)


def test_log_near_pi_keeps_the_axis() -> None:
    axis = np.array([1.0, 2.0, -2.0]) / 3.0
    for angle_rad in (np.pi - 1e-3, np.pi - 1e-6):
        omega = so3.log_so3(Rotation.from_rotvec(axis * angle_rad).as_matrix())
        assert np.linalg.norm(omega) == pytest.approx(angle_rad, abs=1e-6)
        assert abs(float(omega @ axis)) / np.linalg.norm(omega) == pytest.approx(1.0, abs=1e-9)
