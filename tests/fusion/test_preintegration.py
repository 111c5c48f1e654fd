"""IMU preintegration: it meets the simulator's truth through a rotated, offset mount, removes a known bias,
and handles duplicated, out-of-order, NaN and missing samples the way its docstring says."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
import pytest
from scipy.spatial.transform import Rotation

from pierlio.drivers.types import ImuSample
from pierlio.fusion.errors import FusionError
from pierlio.fusion.params import ImuNoiseParams
from pierlio.fusion.preintegration import ImuBias, ImuPreintegrator, Preintegrated, arrays_from_samples
from pierlio.sim.sensors.imu import ImuBatch, ImuModel, ImuSpec
from pierlio.sim.track import MotionTrack
from tests.fusion.synthetic import IMU_MOUNT, wave_track

FloatArray = npt.NDArray[np.float64]
QUIET = {
    "gyro_noise_density_deg_s_rthz": 0.0,
    "gyro_bias_instability_deg_h": 0.0,
    "gyro_turn_on_bias_sigma_deg_s": 0.0,
    "accel_noise_density_ug_rthz": 0.0,
    "accel_bias_instability_mg": 0.0,
    "accel_turn_on_bias_sigma_mg": 0.0,
    "output_orientation": False,
}
S = 1_000_000_000


@pytest.fixture(scope="module")
def track() -> MotionTrack:
    return wave_track(12.0, 1)


def _imu(track: MotionTrack, **spec: object) -> tuple[ImuSpec, ImuBatch]:
    imu_spec = ImuSpec.model_validate({**QUIET, "mount": IMU_MOUNT, **spec})
    model = ImuModel(imu_spec, np.random.default_rng(4))
    return imu_spec, model.sample(track.sample(model.sample_times_ns(track.start_ns, track.end_ns)))


def _errors(track: MotionTrack, p: Preintegrated) -> tuple[float, float, float]:
    """Position, velocity and rotation error at t1 of the prediction from the true state at t0."""
    m = track.sample(np.array([p.t0_ns, p.t1_ns], dtype=np.int64), with_alpha=False)
    T0 = np.eye(4)
    T0[:3, :3], T0[:3, 3] = m.R_W_B[0], m.p_W[0]
    T1, v1 = p.predict(T0, m.v_W[0])
    rot = Rotation.from_matrix(T1[:3, :3].T @ m.R_W_B[1]).magnitude()
    return float(np.linalg.norm(T1[:3, 3] - m.p_W[1])), float(np.linalg.norm(v1 - m.v_W[1])), float(rot)


def _intervals(track: MotionTrack) -> list[tuple[int, int]]:
    """1 s intervals on waves whose ends fall between IMU samples."""
    starts = [track.start_ns + 2 * S + i * 1_500_000_000 for i in range(5)]
    return [(t + 1_234_567, t + S + 2_012_345) for t in starts]


def test_a_perfect_imu_predicts_the_truth_through_its_mount(track: MotionTrack) -> None:
    spec, batch = _imu(track)
    compensated = ImuPreintegrator(ImuNoiseParams(), spec.T_B_I)
    plain = ImuPreintegrator(ImuNoiseParams(compensate_angular_acceleration=False), spec.T_B_I)
    for t0, t1 in _intervals(track):
        p = compensated.preintegrate(batch.stamp_ns, batch.gyro_rad_s, batch.accel_m_s2, t0, t1, ImuBias.zero())
        assert p.pim.deltaTij() == pytest.approx((t1 - t0) / S, abs=1e-12)
        dp, dv, dr = _errors(track, p)
        # Measured at most 6e-5 m (1.03e-4 m with the controller's disturbance observer, which makes the boat
        # pitch harder), 3e-4 m/s, 5e-5 rad over 1 s in 30 cm / 2 s waves and a 1 rad/s turn, with a 23 cm lever
        # arm (the rest is 200 Hz sampling: it shrinks fivefold at 1 kHz); below the gyro's noise.
        assert dp < 1.5e-4 and dv < 5e-4 and dr < 1e-4, (dp, dv, dr)
        # The angular acceleration on that lever arm is what GTSAM leaves in: centimetres in a second.
        q = plain.preintegrate(batch.stamp_ns, batch.gyro_rad_s, batch.accel_m_s2, t0, t1, ImuBias.zero())
        assert _errors(track, q)[0] > 50 * dp


def test_a_known_bias_is_removed_in_the_imu_frame(track: MotionTrack) -> None:
    spec, batch = _imu(track, gyro_turn_on_bias_sigma_deg_s=0.5, accel_turn_on_bias_sigma_mg=20.0)
    bias = ImuBias(batch.accel_bias_m_s2[0], batch.gyro_bias_rad_s[0])
    assert np.linalg.norm(bias.gyro_rad_s) > 1e-3  # a bias that matters: 0.5 deg/s per axis
    pre = ImuPreintegrator(ImuNoiseParams(), spec.T_B_I)
    t0, t1 = _intervals(track)[0]
    unbiased = pre.preintegrate(batch.stamp_ns, batch.gyro_rad_s, batch.accel_m_s2, t0, t1, bias)
    ignored = pre.preintegrate(batch.stamp_ns, batch.gyro_rad_s, batch.accel_m_s2, t0, t1, ImuBias.zero())
    dp, _, dr = _errors(track, unbiased)
    assert dp < 3e-4 and dr < 1e-4
    assert _errors(track, ignored)[0] > 0.05 and _errors(track, ignored)[2] > 1e-2


def _window(batch: ImuBatch, t0: int, t1: int) -> tuple[npt.NDArray[np.int64], FloatArray, FloatArray]:
    keep = (batch.stamp_ns > t0 - 10_000_000) & (batch.stamp_ns < t1 + 10_000_000)
    return batch.stamp_ns[keep].copy(), batch.gyro_rad_s[keep].copy(), batch.accel_m_s2[keep].copy()


def _deltas(p: Preintegrated) -> FloatArray:
    rotvec = Rotation.from_matrix(p.pim.deltaRij().matrix()).as_rotvec()
    return np.concatenate([p.pim.deltaPij(), p.pim.deltaVij(), rotvec])


def test_duplicated_and_out_of_order_samples_change_nothing_but_the_counts(track: MotionTrack) -> None:
    spec, batch = _imu(track, gyro_noise_density_deg_s_rthz=0.005, accel_noise_density_ug_rthz=100.0)
    pre = ImuPreintegrator(ImuNoiseParams(), spec.T_B_I)
    t0, t1 = _intervals(track)[1]
    t, gyro, accel = _window(batch, t0, t1)
    clean = pre.preintegrate(t, gyro, accel, t0, t1, ImuBias.zero())
    rng = np.random.default_rng(0)
    dup = rng.choice(t.size, 15, replace=False)
    # Repeats carry other (wrong) values: the first reading of a stamp is the one kept.
    t2 = np.concatenate([t, t[dup]])
    gyro2, accel2 = np.vstack([gyro, gyro[dup] + 1.0]), np.vstack([accel, accel[dup] - 2.0])
    order = rng.permutation(t.size)
    mixed = np.concatenate([order, np.arange(t.size, t2.size)])
    p = pre.preintegrate(t2[mixed], gyro2[mixed], accel2[mixed], t0, t1, ImuBias.zero())
    assert p.n_duplicate == 15 and p.n_out_of_order > 50 and p.n_nan == 0
    assert clean.n_duplicate == 0 and clean.n_out_of_order == 0
    # A stable sort keeps the first of equal stamps in input order, so the repeats (appended last) lose.
    np.testing.assert_allclose(_deltas(p), _deltas(clean), atol=1e-12)
    assert p.n_used == clean.n_used == 200


def test_nan_samples_are_skipped_and_counted(track: MotionTrack) -> None:
    spec, batch = _imu(track)
    pre = ImuPreintegrator(ImuNoiseParams(), spec.T_B_I)
    t0, t1 = _intervals(track)[2]
    t, gyro, accel = _window(batch, t0, t1)
    bad = np.random.default_rng(1).choice(t.size, 20, replace=False)
    gyro[bad[:10], 0] = np.nan
    accel[bad[10:], 2] = np.inf
    p = pre.preintegrate(t, gyro, accel, t0, t1, ImuBias.zero())
    assert p.n_nan == 20 and p.n_used == 200 - int(np.count_nonzero((t[bad] > t0) & (t[bad] < t1)))
    assert not p.bridged_gap
    dp, dv, dr = _errors(track, p)
    assert dp < 1e-3 and dv < 2e-3 and dr < 2e-4  # interpolated across single missing samples


def test_a_gap_is_integrated_across_reported_and_loosened(track: MotionTrack) -> None:
    spec, batch = _imu(track)
    pre = ImuPreintegrator(ImuNoiseParams(), spec.T_B_I)
    t0 = track.start_ns + 3 * S + 1_234_567
    t1 = t0 + 3 * S
    t, gyro, accel = _window(batch, t0, t1)
    full = pre.preintegrate(t, gyro, accel, t0, t1, ImuBias.zero())
    hole = (t >= t0 + S // 2) & (t < t0 + S // 2 + 2 * S)
    p = pre.preintegrate(t[~hole], gyro[~hole], accel[~hole], t0, t1, ImuBias.zero())
    assert not full.bridged_gap and full.longest_gap_ns == spec.period_ns
    assert p.bridged_gap and p.longest_gap_ns == pytest.approx(2 * S + spec.period_ns, abs=spec.period_ns)
    # The covariance now says how little is known: rotation sigma from ~1e-4 rad to tenths of a radian.
    rot_sigma = np.sqrt(np.diag(p.pim.preintMeasCov())[:3])
    assert np.all(rot_sigma > 0.2) and np.all(np.sqrt(np.diag(full.pim.preintMeasCov())[:3]) < 1e-3)
    # Samples that stop before the interval ends are a gap at the end.
    tail = pre.preintegrate(t[t < t1 - S], gyro[t < t1 - S], accel[t < t1 - S], t0, t1, ImuBias.zero())
    assert tail.bridged_gap and tail.longest_gap_ns >= S


def test_bad_input_is_refused_with_a_message() -> None:
    pre = ImuPreintegrator(ImuNoiseParams())
    t = np.arange(0, 100_000_000, 5_000_000, dtype=np.int64)
    g, a = np.zeros((t.size, 3)), np.tile([0.0, 0.0, 9.8], (t.size, 1))
    with pytest.raises(FusionError, match="t1 > t0"):
        pre.preintegrate(t, g, a, 50_000_000, 50_000_000, ImuBias.zero())
    with pytest.raises(FusionError, match=r"gyro \(n, 3\)"):
        pre.preintegrate(t, g[:-1], a, 0, 50_000_000, ImuBias.zero())
    with pytest.raises(FusionError, match="integer nanoseconds"):
        pre.preintegrate(t / 1e9, g, a, 0, 50_000_000, ImuBias.zero())
    with pytest.raises(FusionError, match="none of the 20 samples"):
        pre.preintegrate(t, np.full_like(g, np.nan), a, 0, 50_000_000, ImuBias.zero())
    with pytest.raises(FusionError, match="T_B_imu"):
        ImuPreintegrator(ImuNoiseParams(), np.diag([1.0, 1.0, -1.0, 1.0]))  # a reflection, not a rotation


def test_arrays_from_samples_keep_order_and_units() -> None:
    samples = [ImuSample(10 + i, (0.1 * i, 0.0, -0.1), (0.0, 0.2, 9.8 + i)) for i in range(4)]
    t, gyro, accel = arrays_from_samples(samples)
    assert t.dtype == np.int64 and t.tolist() == [10, 11, 12, 13]
    assert gyro.shape == accel.shape == (4, 3)
    assert gyro[2, 0] == pytest.approx(0.2) and accel[3, 2] == pytest.approx(12.8)
    assert arrays_from_samples([])[1].shape == (0, 3)
