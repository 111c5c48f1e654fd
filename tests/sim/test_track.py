"""The dense truth: interpolation agrees with the physics log, and its kinematics agree with each other."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pierlio.core.errors import SimError
from pierlio.sim import dynamics as dyn
from pierlio.sim.motion import GRAVITY_M_S2, rotate_zyx, rotation_zyx
from pierlio.sim.track import MotionTrack

RATE_HZ = 200.0
T0_NS = 1_781_517_600_000_000_000


def _rolling_turn(seconds: float = 10.0) -> np.ndarray:
    """A boat turning at a steady rate while rolling and heaving at 0.5 Hz: analytic, so the log is exact."""
    t = np.arange(int(seconds * RATE_HZ) + 1) / RATE_HZ
    w, r, u = math.pi, 0.2, 0.5
    st = np.zeros((t.size, dyn.N_STATE))
    st[:, dyn.PSI], st[:, dyn.R], st[:, dyn.U] = r * t, r, u
    st[:, dyn.X], st[:, dyn.Y] = u / r * np.sin(r * t), u / r * (1 - np.cos(r * t))
    st[:, dyn.Z], st[:, dyn.ZD] = 0.05 * np.sin(w * t), 0.05 * w * np.cos(w * t)
    st[:, dyn.PHI], st[:, dyn.PHID] = 0.1 * np.sin(w * t), 0.1 * w * np.cos(w * t)
    return st


def test_track_reproduces_the_log_and_the_gyro() -> None:
    st = _rolling_turn()
    track = MotionTrack(st, RATE_HZ, T0_NS)
    nodes = T0_NS + np.arange(st.shape[0], dtype=np.int64) * 5_000_000
    m = track.sample(nodes)
    np.testing.assert_allclose(m.p_W, st[:, [dyn.X, dyn.Y, dyn.Z]], atol=1e-5)
    np.testing.assert_allclose(track.euler(nodes), st[:, [dyn.PHI, dyn.THETA, dyn.PSI]], atol=1e-5)
    gyro = np.array([dyn.body_rates(list(row)) for row in st])
    np.testing.assert_allclose(m.omega_B, gyro, atol=1e-4)


def test_acceleration_and_velocity_are_consistent() -> None:
    track = MotionTrack(_rolling_turn(), RATE_HZ, T0_NS)
    dt_ns = 1_000_000
    times = T0_NS + np.arange(1000, 8000, dtype=np.int64) * dt_ns
    m = track.sample(times)
    # Trapezoidal integration of the acceleration must give back the velocity change.
    dv = np.cumsum((m.a_W[1:] + m.a_W[:-1]) / 2, axis=0) * dt_ns / 1e9
    np.testing.assert_allclose(m.v_W[1:] - m.v_W[0], dv, atol=1e-6)
    # Centripetal acceleration of the steady turn: u * r toward the centre, about 0.1 m/s^2.
    horizontal = np.linalg.norm(m.a_W[:, :2], axis=1)
    assert np.median(horizontal) == pytest.approx(0.5 * 0.2, rel=0.02)


def test_specific_force_of_a_still_level_boat_is_gravity() -> None:
    st = np.zeros((100, dyn.N_STATE))
    m = MotionTrack(st, RATE_HZ, 0).sample(np.arange(0, 400_000_000, 10_000_000, dtype=np.int64))
    np.testing.assert_allclose(m.specific_force_B(), np.tile([0.0, 0.0, GRAVITY_M_S2], (40, 1)), atol=1e-12)


def test_rotate_zyx_equals_the_matrices() -> None:
    rng = np.random.default_rng(3)
    euler, vectors = rng.normal(size=(50, 3)), rng.normal(size=(50, 3))
    R = rotation_zyx(euler[:, 0], euler[:, 1], euler[:, 2])
    np.testing.assert_allclose(rotate_zyx(vectors, euler), np.einsum("nij,nj->ni", R, vectors), atol=1e-12)
    np.testing.assert_allclose(R @ R.transpose(0, 2, 1), np.broadcast_to(np.eye(3), R.shape), atol=1e-12)


def test_queries_outside_the_run_are_refused() -> None:
    track = MotionTrack(_rolling_turn(1.0), RATE_HZ, T0_NS)
    with pytest.raises(SimError, match="outside the run"):
        track.pose(np.array([T0_NS + 2_000_000_000], dtype=np.int64))
    with pytest.raises(SimError, match="at least 4 states"):
        MotionTrack(np.zeros((2, dyn.N_STATE)), RATE_HZ)
