"""The AHRS roll/pitch factor: the up direction from a quaternion, blind to yaw, with a true Jacobian."""

from __future__ import annotations

import gtsam
import numpy as np
import pytest
from gtsam.symbol_shorthand import X
from scipy.spatial.transform import Rotation

from pierlio.fusion.attitude import inflated_sigma, tilt_factor, up_in_base
from pierlio.fusion.errors import FusionError


def _wxyz(rotation: Rotation) -> tuple[float, float, float, float]:
    x, y, z, w = rotation.as_quat()
    return (float(w), float(x), float(y), float(z))


def test_up_in_base_is_the_worlds_z_seen_from_the_body() -> None:
    R_W_I = Rotation.from_euler("xyz", [10.0, -5.0, 70.0], degrees=True)
    R_B_I = Rotation.from_euler("z", 90.0, degrees=True).as_matrix()  # the IMU mounted turned left
    up = up_in_base(_wxyz(R_W_I), R_B_I)
    np.testing.assert_allclose(up, R_B_I @ R_W_I.as_matrix().T @ [0.0, 0.0, 1.0], atol=1e-12)
    np.testing.assert_allclose(up_in_base((1.0, 0.0, 0.0, 0.0), np.eye(3)), [0.0, 0.0, 1.0])
    # The yaw does not change where up is.
    turned = Rotation.from_euler("z", 123.0, degrees=True) * R_W_I
    np.testing.assert_allclose(up_in_base(_wxyz(turned), R_B_I), up, atol=1e-12)


@pytest.mark.parametrize("quat", [(float("nan"), 0.0, 0.0, 1.0), (0.5, 0.0, 0.0, 0.0), (1.0, 0.0, 0.0)])
def test_a_bad_quaternion_is_refused(quat: tuple[float, ...]) -> None:
    with pytest.raises(FusionError, match="unit quaternion"):
        up_in_base(quat, np.eye(3))  # type: ignore[arg-type]


def test_the_factor_sees_tilt_not_yaw_and_its_jacobian_is_exact() -> None:
    rng = np.random.default_rng(4)
    R_L_B = Rotation.from_euler("xyz", [4.0, -7.0, 30.0], degrees=True).as_matrix()
    pose = gtsam.Pose3(gtsam.Rot3(R_L_B), np.array([1.0, 2.0, 0.3]))
    up_true = R_L_B.T @ [0.0, 0.0, 1.0]
    factor = tilt_factor(X(0), up_true, 0.01)
    values = gtsam.Values()
    values.insert(X(0), pose)
    assert factor.error(values) < 1e-20
    yawed = gtsam.Values()
    yawed.insert(X(0), gtsam.Pose3(gtsam.Rot3.Rz(0.8), np.zeros(3)).compose(pose))  # a turn about L's up
    assert factor.error(yawed) < 1e-20
    tilted = gtsam.Values()
    across = np.cross(up_true, [1.0, 0.0, 0.0])
    across /= np.linalg.norm(across)  # a body axis at right angles to up: all of a turn about it is tilt
    tilted.insert(X(0), pose.compose(gtsam.Pose3(gtsam.Rot3.Expmap(0.01 * across), np.zeros(3))))
    assert factor.error(tilted) == pytest.approx(0.5 * (0.01 / 0.01) ** 2, rel=1e-3)  # 1 sigma of tilt
    # The analytic Jacobian against central differences along each tangent direction.
    guess = pose.compose(gtsam.Pose3.Expmap(rng.normal(scale=0.05, size=6)))
    at = gtsam.Values()
    at.insert(X(0), guess)
    J = factor.linearize(at).jacobian()[0] * 0.01  # whitened: undo the 1/sigma
    numeric = np.zeros((2, 6))
    for i in range(6):
        step = np.zeros(6)
        step[i] = 1e-6
        plus, minus = gtsam.Values(), gtsam.Values()
        plus.insert(X(0), guess.retract(step))
        minus.insert(X(0), guess.retract(-step))
        numeric[:, i] = (factor.unwhitenedError(plus) - factor.unwhitenedError(minus)) / 2e-6
    np.testing.assert_allclose(J, numeric, atol=1e-7)


def test_correlated_errors_are_not_counted_again_and_again() -> None:
    assert inflated_sigma(0.01, 30.0, 0.2) == pytest.approx(0.01 * np.sqrt(150.0))
    assert inflated_sigma(0.01, 30.0, 60.0) == 0.01  # factors farther apart than the correlation: as is
    assert inflated_sigma(0.01, 0.0, 0.2) == 0.01
