"""Strapdown propagation against the simulator's truth, its bias and lever-arm handling, and its refusals."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from pierlio.core.errors import NavError
from pierlio.fusion.preintegration import ImuBias
from pierlio.lio import so3
from pierlio.lio.imu_buffer import ImuArrays
from pierlio.lio.propagation import GRAVITY_M_S2, NavState, Strapdown
from tests.lio.simdata import SECOND_NS, pier_run


def _angle_deg(R_a: np.ndarray, R_b: np.ndarray) -> np.ndarray:
    rotvec = np.asarray(Rotation.from_matrix(np.swapaxes(R_a, -1, -2) @ R_b).as_rotvec(), dtype=np.float64)
    angle: np.ndarray = np.degrees(np.linalg.norm(rotvec, axis=-1))
    return angle


def test_one_second_in_waves_meets_the_truth() -> None:
    """Noise-free IMU, mounted upside down and off-centre, 30 cm / 2 s waves: 1 s from a true state."""
    data = pier_run(0.3)
    track = data.run.track
    t0 = track.start_ns + 2 * SECOND_NS + 1_234_567  # between IMU samples, as a scan's time is
    t1 = t0 + SECOND_NS
    traj = Strapdown(data.T_B_imu).propagate(data.truth_state(t0), ImuBias.zero(), data.imu.between(t0, t1), t1)
    query = np.sort(np.random.default_rng(0).integers(t0, t1 + 1, 20_000))
    R, p = traj.poses(query)
    truth = track.sample(query, with_alpha=False)
    assert np.max(np.linalg.norm(p - truth.p_W, axis=1)) < 1e-3
    assert np.max(_angle_deg(R, truth.R_W_B)) < 0.01
    assert np.max(np.linalg.norm(traj.velocities(query) - truth.v_W, axis=1)) < 5e-3
    # The boat really moved and rolled in that second: the test is not of a boat at rest.
    assert np.linalg.norm(truth.p_W[-1] - truth.p_W[0]) > 0.1
    assert np.max(_angle_deg(truth.R_W_B[:1], truth.R_W_B)) > 2.0


def test_biases_are_removed_in_the_imu_frame() -> None:
    data = pier_run(0.3)
    t0 = data.run.track.start_ns + 2 * SECOND_NS
    t1 = t0 + SECOND_NS // 2
    imu = data.imu.between(t0, t1)
    bias = ImuBias(gyro_rad_s=np.array([0.002, -0.001, 0.003]), accel_m_s2=np.array([0.05, 0.02, -0.03]))
    biased = ImuArrays(imu.stamp_ns, imu.gyro_rad_s + bias.gyro_rad_s, imu.accel_m_s2 + bias.accel_m_s2)
    strapdown = Strapdown(data.T_B_imu)
    state = data.truth_state(t0)
    clean = strapdown.propagate(state, ImuBias.zero(), imu, t1)
    corrected = strapdown.propagate(state, bias, biased, t1)
    ignored = strapdown.propagate(state, ImuBias.zero(), biased, t1)
    np.testing.assert_allclose(corrected.p_L, clean.p_L, atol=1e-9)
    np.testing.assert_allclose(corrected.R_L_B, clean.R_L_B, atol=1e-12)
    assert np.linalg.norm(ignored.p_L[-1] - clean.p_L[-1]) > 3e-3  # ~ 0.06 m/s^2 over 0.5 s


def test_queries_agree_with_the_knots_and_with_each_other() -> None:
    data = pier_run(0.3)
    t0 = data.run.track.start_ns + 3 * SECOND_NS + 777
    t1 = t0 + SECOND_NS // 10
    imu = data.imu.between(t0, t1)
    traj = Strapdown(data.T_B_imu).propagate(data.truth_state(t0), ImuBias.zero(), imu, t1)
    inside = imu.stamp_ns[(imu.stamp_ns > t0) & (imu.stamp_ns < t1)]
    np.testing.assert_array_equal(traj.sample_ns, inside)
    assert traj.start_ns == t0 and traj.end_ns == t1 and inside.size == 20
    R, p = traj.poses(traj.knots_ns)
    np.testing.assert_allclose(R, traj.R_L_B, atol=1e-12)
    np.testing.assert_allclose(p, traj.p_L, atol=1e-12)
    np.testing.assert_allclose(traj.velocities(traj.knots_ns), traj.v_L, atol=1e-12)
    # Velocity is the derivative of position (central difference over 1 us).
    mid = np.arange(t0 + 1000, t1 - 1000, 997_003, dtype=np.int64)
    _, p_hi = traj.poses(mid + 1000)
    _, p_lo = traj.poses(mid - 1000)
    np.testing.assert_allclose((p_hi - p_lo) / 2e-6, traj.velocities(mid), atol=1e-6)
    # Moving points without matrices equals T(ref)^-1 T(t_i) x_i with them.
    rng = np.random.default_rng(1)
    times = rng.integers(t0, t1 + 1, 500)
    pts = rng.normal(size=(500, 3)) * 10
    R_i, p_i = traj.poses(times)
    T_ref = traj.pose_at(t1)
    expected = (np.einsum("nij,nj->ni", R_i, pts) + p_i - T_ref[:3, 3]) @ T_ref[:3, :3]
    np.testing.assert_allclose(traj.move_points(times, pts, t1), expected, atol=1e-9)
    state = traj.state_at(t1)
    np.testing.assert_allclose(state.T_L_B, T_ref, atol=1e-9)
    # At a knot the stored pose is returned as is; between knots (1 ns off) the polynomial agrees with it.
    for knot in (t0, int(inside[7]), t1):
        off = knot + 1 if knot < t1 else knot - 1
        np.testing.assert_allclose(traj.pose_at(knot), traj.pose_at(off), atol=1e-8)
        np.testing.assert_allclose(traj.state_at(knot).v_L, traj.velocities(np.array([off]))[0], atol=1e-6)


def test_a_still_level_boat_stays_put_whatever_the_mount() -> None:
    """An IMU upside down and off-centre on a still boat reads gravity along its -z: no motion follows."""
    data = pier_run(0.3)
    R_B_I = data.T_B_imu[:3, :3]
    stamps = np.arange(0, SECOND_NS + 1, 5_000_000, dtype=np.int64)
    accel = np.tile(R_B_I.T @ np.array([0.0, 0.0, GRAVITY_M_S2]), (stamps.size, 1))
    imu = ImuArrays(stamps, np.zeros((stamps.size, 3)), accel)
    state = NavState(0, np.eye(3), np.zeros(3), np.zeros(3))
    traj = Strapdown(data.T_B_imu).propagate(state, ImuBias.zero(), imu, SECOND_NS)
    assert np.allclose(traj.p_L, 0.0, atol=1e-12) and np.allclose(traj.R_L_B, np.eye(3), atol=1e-12)
    assert accel[0, 2] < 0  # upside down indeed


def test_extrapolation_is_bounded_and_reported() -> None:
    stamps = np.arange(0, 100_000_001, 5_000_000, dtype=np.int64)
    accel = np.tile([0.0, 0.0, GRAVITY_M_S2], (stamps.size, 1))
    imu = ImuArrays(stamps, np.zeros((stamps.size, 3)), accel)
    state = NavState(0, np.eye(3), np.zeros(3), np.array([1.0, 0.0, 0.0]))
    strapdown = Strapdown(np.eye(4), max_extrapolation_ns=30_000_000)
    traj = strapdown.propagate(state, ImuBias.zero(), imu, 120_000_000)
    assert traj.extrapolated_ns == 20_000_000
    np.testing.assert_allclose(traj.pose_at(120_000_000)[:3, 3], [0.12, 0.0, 0.0], atol=1e-12)
    with pytest.raises(NavError, match=r"40\.0 ms"):
        strapdown.propagate(state, ImuBias.zero(), imu, 140_000_000)
    with pytest.raises(NavError, match="backwards"):
        strapdown.propagate(NavState(50, np.eye(3), np.zeros(3), np.zeros(3)), ImuBias.zero(), imu, 10)
    with pytest.raises(NavError, match="no IMU samples"):
        strapdown.propagate(state, ImuBias.zero(), ImuArrays(stamps[:0], accel[:0], accel[:0]), 10)
    with pytest.raises(NavError, match="outside"):
        traj.poses(np.array([122_000_000]))
    # Just outside (a float32-rounded point time, a firing across a cut): the end intervals continue.
    np.testing.assert_allclose(traj.poses(np.array([-500_000]))[1], [[-0.0005, 0.0, 0.0]], atol=1e-12)
    np.testing.assert_allclose(traj.poses(np.array([120_500_000]))[1], [[0.1205, 0.0, 0.0]], atol=1e-12)
    with pytest.raises(NavError, match="rigid"):
        Strapdown(np.ones((4, 4)))


def test_so3_helpers_round_trip() -> None:
    rng = np.random.default_rng(2)
    rotvecs = np.vstack([rng.normal(size=(200, 3)), rng.normal(size=(20, 3)) * 1e-8, [[np.pi - 1e-9, 0.0, 0.0]]])
    R = so3.exp_so3(rotvecs)
    np.testing.assert_allclose(R, Rotation.from_rotvec(rotvecs).as_matrix(), atol=1e-12)
    for Rw in R:
        np.testing.assert_allclose(so3.exp_so3(so3.log_so3(Rw)), Rw, atol=1e-9)
    v = rng.normal(size=(rotvecs.shape[0], 3))
    np.testing.assert_allclose(so3.rotate(rotvecs, v), np.einsum("nij,nj->ni", R, v), atol=1e-12)
    small = rotvecs * 1e-2  # the series branch
    np.testing.assert_allclose(so3.rotate(small, v), np.einsum("nij,nj->ni", so3.exp_so3(small), v), atol=1e-12)
    xi = rng.normal(size=(50, 6))
    xi[:, :3] *= 2.5 / np.maximum(np.linalg.norm(xi[:, :3], axis=1, keepdims=True), 2.5)  # angles below pi
    moved = so3.exp_se3_apply(xi, v[:50])
    for i in range(50):
        T = so3.exp_se3(xi[i])
        np.testing.assert_allclose(moved[i], T[:3, :3] @ v[i] + T[:3, 3], atol=1e-12)
        np.testing.assert_allclose(so3.log_se3(T), xi[i], atol=1e-9)
        np.testing.assert_allclose(so3.inverse(T) @ T, np.eye(4), atol=1e-12)
