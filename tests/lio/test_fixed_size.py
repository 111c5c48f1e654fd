"""The compiled fixed-size maths against independent references: the matrix exponential, numpy's LAPACK."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.linalg import expm

from pierlio.lio import fixed_size


def _hat(xi: np.ndarray) -> np.ndarray:
    """The 4x4 twist matrix of xi = [omega, rho]."""
    x, y, z = xi[:3]
    X = np.zeros((4, 4))
    X[:3, :3] = [[0, -z, y], [z, 0, -x], [-y, x, 0]]
    X[:3, 3] = xi[3:]
    return X


@pytest.mark.parametrize("scale", [0.0, 1e-7, 1e-3, 0.049, 0.051, 0.5, 3.0])
def test_the_exponentials_are_the_matrix_exponential(scale: float) -> None:
    rng = np.random.default_rng(11)
    for _ in range(20):
        xi = rng.normal(size=6) * scale
        want = expm(_hat(xi))
        assert np.allclose(fixed_size.exp_se3(xi), want, rtol=0, atol=1e-12)
        assert np.allclose(fixed_size.exp_so3(xi[:3]), want[:3, :3], rtol=0, atol=1e-12)


def test_the_attitude_chain_multiplies_the_trapezoid_steps() -> None:
    rng = np.random.default_rng(5)
    omega = rng.normal(size=(23, 3)) * 0.8  # rad/s, a boat rolling on waves
    dt = rng.uniform(0.004, 0.006, 22)
    R0 = expm(_hat(np.r_[0.3, -0.2, 1.1, 0, 0, 0]))[:3, :3]
    got = fixed_size.chain_attitudes(R0, omega, dt)
    want = [R0]
    for k in range(22):
        want.append(want[-1] @ expm(_hat(np.r_[(omega[k] + omega[k + 1]) / 2 * dt[k], 0, 0, 0]))[:3, :3])
    assert got.shape == (23, 3, 3)
    assert np.allclose(got, np.array(want), rtol=0, atol=1e-12)
    assert fixed_size.chain_attitudes(R0, omega[:1], dt[:0]).tolist() == [R0.tolist()]  # one knot: R0 alone


def test_the_projection_is_the_nearest_rotation() -> None:
    rng = np.random.default_rng(2)
    for noise in (1e-12, 1e-3, 0.3):
        M = expm(_hat(np.r_[rng.normal(size=3), 0, 0, 0]))[:3, :3] + rng.normal(size=(3, 3)) * noise
        R = fixed_size.project_to_so3(M)
        U, _, Vt = np.linalg.svd(M)
        want = U @ np.diag([1, 1, np.sign(np.linalg.det(U @ Vt))]) @ Vt
        assert np.allclose(R, want, rtol=0, atol=1e-12)
        assert np.allclose(R @ R.T, np.eye(3), atol=1e-12) and np.linalg.det(R) == pytest.approx(1.0)
    reflection = np.diag([1.0, 1.0, -1.0])  # det -1: the nearest rotation flips the weakest axis back
    assert np.linalg.det(fixed_size.project_to_so3(reflection @ np.diag([3.0, 2.0, 1.0]))) == pytest.approx(1.0)


@pytest.mark.parametrize("n", [3, 6])
def test_the_eigen_solutions_are_lapacks(n: int) -> None:
    rng = np.random.default_rng(n)
    A = rng.normal(size=(n, n))
    A = A @ A.T
    w, V = fixed_size.eigh(A)
    w_np, V_np = np.linalg.eigh(A)
    assert np.allclose(w, w_np, rtol=1e-12, atol=1e-12)
    assert np.allclose(np.abs(V.T @ V_np), np.eye(n), atol=1e-9)  # the same vectors, up to sign
    assert np.allclose(fixed_size.eigvalsh(A), w_np, rtol=1e-12, atol=1e-12)
    assert np.allclose(fixed_size.eigh(np.asfortranarray(A))[0], w_np)  # any memory order


def test_views_and_integer_input_are_accepted() -> None:
    big = np.arange(36, dtype=np.int64).reshape(6, 6)
    sym = big + big.T
    assert np.allclose(fixed_size.eigvalsh(sym[3:, 3:]), np.linalg.eigvalsh(sym[3:, 3:].astype(float)))
    assert fixed_size.exp_se3(np.zeros(6, dtype=np.int64)).tolist() == np.eye(4).tolist()
