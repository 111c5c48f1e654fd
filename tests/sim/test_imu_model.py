"""The simulated 3DM-GX5 IMU: what it reads for known motions, its noise against the datasheet (Allan
deviation), its mount, its AHRS attitude, and determinism across chunked sampling."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from pierlio.core.errors import ConfigError, SimError
from pierlio.core.model import validate_mapping
from pierlio.drivers.types import ImuSample
from pierlio.sim.motion import GRAVITY_M_S2, BodyMotion
from pierlio.sim.sensors.allan import (
    GaussMarkov,
    cluster_sizes,
    gauss_markov_adev,
    gauss_markov_peak,
    overlapping_adev,
    white_noise_adev,
)
from pierlio.sim.sensors.imu import ImuModel, ImuSpec, to_samples
from pierlio.sim.sensors.mount import Mount

G = np.array([0.0, 0.0, GRAVITY_M_S2])
QUIET = {  # a perfect IMU: every error source off
    "gyro_noise_density_deg_s_rthz": 0.0,
    "gyro_bias_instability_deg_h": 0.0,
    "gyro_turn_on_bias_sigma_deg_s": 0.0,
    "accel_noise_density_ug_rthz": 0.0,
    "accel_bias_instability_mg": 0.0,
    "accel_turn_on_bias_sigma_mg": 0.0,
    "ahrs_roll_pitch_sigma_deg": 0.0,
    "ahrs_yaw_sigma_deg": 0.0,
}


def spinning(times_ns: np.ndarray, yaw_rate: float = 0.0, yaw_accel: float = 0.0, yaw0: float = 0.0) -> BodyMotion:
    """A level boat turning about z in place at yaw(t) = yaw0 + rate t + accel t^2 / 2."""
    n = len(times_ns)
    t = times_ns / 1e9
    yaw = yaw0 + yaw_rate * t + 0.5 * yaw_accel * t**2
    R = Rotation.from_euler("z", yaw[:, None]).as_matrix()
    omega = np.zeros((n, 3))
    omega[:, 2] = yaw_rate + yaw_accel * t
    alpha = np.zeros((n, 3))
    alpha[:, 2] = yaw_accel
    zeros = np.zeros((n, 3))
    return BodyMotion(times_ns.astype(np.int64), zeros, R, zeros, zeros, omega, alpha)


def still_run(spec: ImuSpec, seconds: float, seed: int = 0) -> tuple[ImuModel, BodyMotion]:
    model = ImuModel(spec, np.random.default_rng(seed))
    return model, spinning(model.sample_times_ns(0, round(seconds * 1e9)))


def test_still_and_level_reads_gravity_plus_bias() -> None:
    spec = ImuSpec()
    model, motion = still_run(spec, 60.0)
    batch = model.sample(motion)
    n = len(batch)
    assert n == round(60 * spec.rate_hz) and batch.gyro_rad_s.shape == (n, 3) and batch.quat_wxyz is not None
    white_gyro = spec.gyro_noise_density_rad_s_rthz * math.sqrt(spec.effective_rate_hz)
    white_accel = spec.accel_noise_density_m_s2_rthz * math.sqrt(spec.effective_rate_hz)
    gyro_residual = batch.gyro_rad_s - batch.gyro_bias_rad_s
    accel_residual = batch.accel_m_s2 - batch.accel_bias_m_s2 - G
    np.testing.assert_allclose(gyro_residual.mean(axis=0), 0.0, atol=4 * white_gyro / math.sqrt(n))
    np.testing.assert_allclose(accel_residual.mean(axis=0), 0.0, atol=4 * white_accel / math.sqrt(n))
    np.testing.assert_allclose(gyro_residual.std(axis=0), white_gyro, rtol=0.05)
    np.testing.assert_allclose(accel_residual.std(axis=0), white_accel, rtol=0.05)
    # The turn-on bias dominates: tenths of a deg/s and mg, not zero, and constant enough over a minute.
    bias_gyro = batch.gyro_bias_rad_s.mean(axis=0)
    assert 1e-5 < np.abs(bias_gyro).max() < math.radians(0.25)
    np.testing.assert_allclose(batch.gyro_rad_s.mean(axis=0), bias_gyro, atol=4 * white_gyro / math.sqrt(n))
    assert np.abs(batch.accel_m_s2.mean(axis=0) - G).max() < 10 * 2e-3 * GRAVITY_M_S2


def test_constant_yaw_rate_is_read_on_z() -> None:
    model = ImuModel(ImuSpec(), np.random.default_rng(3))
    batch = model.sample(spinning(model.sample_times_ns(0, 20 * 10**9), yaw_rate=0.5))
    rate = (batch.gyro_rad_s - batch.gyro_bias_rad_s).mean(axis=0)
    np.testing.assert_allclose(rate, [0.0, 0.0, 0.5], atol=2e-4)
    np.testing.assert_allclose((batch.accel_m_s2 - batch.accel_bias_m_s2).mean(axis=0), G, atol=2e-4)


def test_lever_arm_adds_centripetal_and_tangential_terms() -> None:
    spec = validate_mapping(ImuSpec, {**QUIET, "mount": {"translation_m": (0.5, 0.2, 0.3)}}, "imu")
    model = ImuModel(spec, np.random.default_rng(0))
    omega, alpha = 2.0, 1.5
    motion = spinning(model.sample_times_ns(0, 10**9), yaw_rate=omega, yaw_accel=alpha)
    batch = model.sample(motion)
    w = motion.omega_B[:, 2]
    # omega x (omega x r) = -w^2 (rx, ry, 0); alpha x r = alpha (-ry, rx, 0).
    expected = np.column_stack((-(w**2) * 0.5 - alpha * 0.2, -(w**2) * 0.2 + alpha * 0.5, np.full(len(w), 9.80665)))
    np.testing.assert_allclose(batch.accel_m_s2, expected, atol=1e-12)
    np.testing.assert_allclose(batch.gyro_rad_s, motion.omega_B, atol=1e-15)


def test_mount_rotation_re_expresses_vectors_in_the_imu_frame() -> None:
    flipped = validate_mapping(ImuSpec, {**QUIET, "mount": Mount(rpy_deg=(180.0, 0.0, 0.0))}, "imu")
    model = ImuModel(flipped, np.random.default_rng(0))
    batch = model.sample(spinning(model.sample_times_ns(0, 10**8), yaw_rate=0.3))
    np.testing.assert_allclose(batch.accel_m_s2, np.tile([0.0, 0.0, -GRAVITY_M_S2], (len(batch), 1)), atol=1e-12)
    np.testing.assert_allclose(batch.gyro_rad_s[:, 2], -0.3, atol=1e-12)
    turned = validate_mapping(ImuSpec, {**QUIET, "mount": Mount(rpy_deg=(0.0, 0.0, 90.0))}, "imu")
    assert turned.T_B_I.shape == (4, 4)
    omega_I, f_I = ImuModel(turned, np.random.default_rng(0)).ideal_outputs(spinning(np.array([0])))
    np.testing.assert_allclose(f_I[0], G, atol=1e-12)
    # A sensor yawed +90 deg in B has its x along B's y: B's +x is the sensor's -y.
    zero = np.zeros((1, 3))
    probe = BodyMotion(np.array([0]), zero, np.eye(3)[None], zero, zero, np.array([[1.0, 0.0, 0.0]]), zero)
    omega_I, _ = ImuModel(turned, np.random.default_rng(0)).ideal_outputs(probe)
    np.testing.assert_allclose(omega_I[0], [0.0, -1.0, 0.0], atol=1e-12)


def test_ahrs_attitude_is_enu_with_bounded_slow_errors() -> None:
    quiet = validate_mapping(ImuSpec, QUIET, "imu")
    model = ImuModel(quiet, np.random.default_rng(0))
    exact = model.sample(spinning(model.sample_times_ns(0, 10**8), yaw0=math.pi / 2))
    assert exact.quat_wxyz is not None
    expected = np.tile([math.sqrt(0.5), 0, 0, math.sqrt(0.5)], (len(exact), 1))
    np.testing.assert_allclose(exact.quat_wxyz, expected, atol=1e-12)
    model, motion = still_run(ImuSpec(), 300.0, seed=5)
    batch = model.sample(motion)
    assert batch.quat_wxyz is not None and np.all(batch.quat_wxyz[:, 0] >= 0.0)
    xyzw = np.column_stack((batch.quat_wxyz[:, 1:], batch.quat_wxyz[:, 0]))
    error = (Rotation.from_quat(xyzw) * Rotation.from_matrix(motion.R_W_B).inv()).as_rotvec()
    tilt_deg, yaw_deg = np.degrees(np.hypot(error[:, 0], error[:, 1])), np.degrees(np.abs(error[:, 2]))
    assert tilt_deg.max() < 4 * 0.25 * math.sqrt(2) and yaw_deg.max() < 4 * 0.8
    assert tilt_deg.mean() > 0.02 and yaw_deg.mean() > 0.02  # the errors are there
    assert np.abs(np.diff(np.degrees(error), axis=0)).max() < 0.05  # and slowly varying (no white jitter)
    off = validate_mapping(ImuSpec, {"output_orientation": False}, "imu")
    assert (
        ImuModel(off, np.random.default_rng(0)).sample(spinning(np.arange(0, 10**8, off.period_ns))).quat_wxyz is None
    )


def test_chunked_sampling_equals_one_shot() -> None:
    spec = ImuSpec(rate_hz=400.0)
    whole_model = ImuModel(spec, np.random.default_rng(42))
    times = whole_model.sample_times_ns(10**9, 31 * 10**9)
    whole = whole_model.sample(spinning(times, yaw_rate=0.2))
    chunked_model = ImuModel(spec, np.random.default_rng(42))
    cuts = [0, 1, 977, 5000, 5000, len(times)]
    parts = [chunked_model.sample(spinning(times[a:b], yaw_rate=0.2)) for a, b in itertools.pairwise(cuts)]
    for field in ("stamp_ns", "gyro_rad_s", "accel_m_s2", "quat_wxyz", "gyro_bias_rad_s", "accel_bias_m_s2"):
        np.testing.assert_array_equal(np.concatenate([getattr(p, field) for p in parts]), getattr(whole, field))
    other = ImuModel(spec, np.random.default_rng(43)).sample(spinning(times, yaw_rate=0.2))
    assert not np.allclose(other.gyro_rad_s, whole.gyro_rad_s)


def test_time_grid_and_its_enforcement() -> None:
    model = ImuModel(ImuSpec(rate_hz=300.0), np.random.default_rng(0))
    times = model.sample_times_ns(1_000_000_001, 1_010_000_000)
    assert np.all(np.diff(times) == 3_333_333) and times[0] >= 1_000_000_001 and times[0] % 3_333_333 == 0
    model.sample(spinning(times))
    with pytest.raises(SimError, match="consecutive"):
        model.sample(spinning(times + 10**9))
    with pytest.raises(SimError, match="apart"):
        ImuModel(ImuSpec(), np.random.default_rng(0)).sample(spinning(np.array([0, 10_000_000, 30_000_000])))
    with pytest.raises(ConfigError, match="rate_hz"):
        validate_mapping(ImuSpec, {"rate_hz": 50.0}, "imu")


def test_to_samples_carries_every_reading() -> None:
    model, motion = still_run(ImuSpec(rate_hz=100.0), 0.05)
    batch = model.sample(motion)
    samples = to_samples(batch)
    assert len(samples) == 5 and all(isinstance(s, ImuSample) for s in samples)
    assert samples[3].stamp_ns == int(batch.stamp_ns[3]) == 30_000_000
    assert samples[3].angular_velocity_rad_s == tuple(batch.gyro_rad_s[3])
    assert samples[3].linear_acceleration_m_s2 == tuple(batch.accel_m_s2[3])
    assert batch.quat_wxyz is not None and samples[3].quat_wxyz == tuple(batch.quat_wxyz[3])


def test_allan_deviation_of_white_noise_is_density_over_root_tau() -> None:
    rate, density = 200.0, 0.02
    noise = density * math.sqrt(rate) * np.random.default_rng(11).standard_normal((400_000, 2))
    adev = overlapping_adev(noise, rate)
    assert adev.adev.shape == (len(adev.tau_s), 2) and adev.tau_s[0] == pytest.approx(1 / rate)
    for tau, tolerance in ((0.01, 0.02), (1.0, 0.05), (20.0, 0.2)):
        np.testing.assert_allclose(adev.at(tau), white_noise_adev(density, tau), rtol=tolerance)
    with pytest.raises(ValueError, match="cluster sizes"):
        overlapping_adev(noise[:10], rate, np.array([5]))


def test_gauss_markov_generator_matches_its_analytic_allan_curve() -> None:
    x_peak, ratio = gauss_markov_peak()
    assert x_peak == pytest.approx(1.8926, abs=1e-3) and ratio == pytest.approx(0.6174, abs=1e-3)
    process = GaussMarkov(2.0, 1.5, 0.01, 2, np.random.default_rng(8)).next(300_000)
    assert process.std() == pytest.approx(2.0, rel=0.05)
    adev = overlapping_adev(process, 100.0, cluster_sizes(300_000, 5))
    for tau in (0.1, 1.0, 3.0, 10.0):
        np.testing.assert_allclose(adev.at(tau), gauss_markov_adev(2.0, 1.5, tau), rtol=0.12)


def test_long_still_run_meets_the_datasheet_allan_deviation() -> None:
    """Two hours still at 100 Hz: the acceptance check of the IMU model against the 3DM-GX5-AHRS sheet."""
    spec = ImuSpec()
    model, motion = still_run(spec, 7200.0, seed=2024)
    batch = model.sample(motion)
    adev = overlapping_adev(np.hstack((batch.gyro_rad_s, batch.accel_m_s2)), spec.effective_rate_hz)
    at_1s = adev.at(1.0)
    np.testing.assert_allclose(at_1s[:3], spec.gyro_noise_density_rad_s_rthz, rtol=0.2)
    np.testing.assert_allclose(at_1s[3:], spec.accel_noise_density_m_s2_rthz, rtol=0.2)
    # The bias-instability floor: the flat part of the curve between the white-noise fall and the record end.
    plateau = (adev.tau_s >= 10.0) & (adev.tau_s <= 720.0)
    gyro_deg_h = np.degrees(adev.adev[plateau, :3]) * 3600.0
    accel_mg = adev.adev[plateau, 3:] / (GRAVITY_M_S2 * 1e-3)
    for curve, instability in (
        (gyro_deg_h, spec.gyro_bias_instability_deg_h),
        (accel_mg, spec.accel_bias_instability_mg),
    ):
        assert np.all(curve.min(axis=0) > 0.4 * instability) and np.all(curve.min(axis=0) < 1.1 * instability)
        assert np.all(curve.max(axis=0) > 0.8 * instability) and np.all(curve.max(axis=0) < 1.6 * instability)
