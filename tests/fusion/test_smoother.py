"""The smoother on a synthetic LiDAR-inertial run in waves (no GNSS): it tracks the truth, pins roll and pitch
with gravity, estimates the gyro bias, bridges an IMU gap, skips NaN samples, takes loop closures robustly,
and turns an indeterminate system into a FusionError it recovers from."""

from __future__ import annotations

import gtsam
import numpy as np
import numpy.typing as npt
import pytest
from gtsam.symbol_shorthand import X
from scipy.spatial.transform import Rotation

from pierlio.drivers.types import FixQuality, GnssFix
from pierlio.fusion.errors import FusionError
from pierlio.fusion.params import FusionParams, LoopParams, RobustKernel, SmootherParams
from pierlio.fusion.preintegration import ImuBias, ImuPreintegrator
from pierlio.fusion.smoother import Smoother
from tests.fusion.synthetic import Result, Run, estimate, make_run

Isotropic = gtsam.noiseModel.Isotropic

FloatArray = npt.NDArray[np.float64]


@pytest.fixture(scope="module")
def run() -> Run:
    return make_run(40.0, seed=7)


@pytest.fixture(scope="module")
def base(run: Run) -> Result:
    return estimate(run)


def _tilt_deg(R_true: FloatArray, R_est: FloatArray) -> float:
    """The angle between the true and estimated up axes seen from the body (roll/pitch error, yaw-free)."""
    up_true, up_est = R_true.T @ [0.0, 0.0, 1.0], R_est.T @ [0.0, 0.0, 1.0]
    return float(np.degrees(np.arccos(np.clip(up_true @ up_est, -1.0, 1.0))))


def test_the_lidar_inertial_run_tracks_the_truth(run: Run, base: Result) -> None:
    sm, kf = base.smoother, run.keyframe_ns
    assert sm.keyframes() == list(range(len(kf))) and sm.latest == len(kf) - 1
    err = base.position_error_L_m(run)
    # Measured: 0.069 m RMS, 0.158 m max over 40 s and ~13 m, limited by the LiDAR factors' own random walk
    # (5 mm, 0.5 mrad per 0.1 s link) in yaw, which no IMU can see.
    assert np.sqrt(np.mean(err**2)) < 0.12 and err.max() < 0.25
    v_err = [np.linalg.norm(sm.state(k).v_L - run.v_L(int(kf[k]))) for k in sm.keyframes()]
    assert max(v_err) < 0.05  # measured 0.016 m/s
    # Gravity pins roll and pitch: measured 0.06 deg at worst, against several tenths for the LiDAR alone.
    chain = run.lidar_chain()
    tilt = [_tilt_deg(run.T_L_B(int(kf[k]))[:3, :3], sm.state(k).T_L_B[:3, :3]) for k in sm.keyframes()]
    chain_tilt = [_tilt_deg(run.T_L_B(int(kf[k]))[:3, :3], chain[k][:3, :3]) for k in sm.keyframes()]
    assert max(tilt) < 0.15 and max(tilt) < 0.25 * max(chain_tilt)


def test_the_imu_biases_are_estimated(run: Run, base: Result) -> None:
    k = base.smoother.latest
    assert k is not None
    est = base.smoother.state(k).bias
    accel_true, gyro_true = run.true_bias(int(run.keyframe_ns[k]))
    gyro_err = est.gyro_rad_s - gyro_true
    # Measured errors (2, -6, 12) e-5 rad/s against a true bias of (12, 97, -38) e-5: x and y are seen
    # through gravity, z only through the LiDAR's rotations.
    assert np.all(np.abs(gyro_err[:2]) < 1.5e-4) and abs(gyro_err[2]) < 3e-4
    assert np.linalg.norm(gyro_err) < 0.25 * np.linalg.norm(gyro_true)
    assert np.linalg.norm(est.accel_m_s2 - accel_true) < 0.4 * np.linalg.norm(accel_true)  # measured 0.2


def test_the_pose_covariance_grows_along_the_chain_and_there_is_no_enu_frame(base: Result) -> None:
    sm = base.smoother
    first, last = sm.pose_covariance(0), sm.pose_covariance(sm.keyframes()[-1])
    for C in (first, last):
        assert C.shape == (6, 6) and np.all(np.linalg.eigvalsh(C) > 0.0)
    assert np.trace(last[3:, 3:]) > 10 * np.trace(first[3:, 3:])
    assert sm.T_ENU_L() is None and sm.T_ENU_L_covariance() is None and sm.datum is None


def test_an_imu_gap_of_two_seconds_is_bridged(run: Run, base: Result) -> None:
    t = run.imu.stamp_ns - run.track.start_ns
    hole = (t >= 15_000_000_000) & (t < 17_000_000_000)
    res = estimate(run, imu_keep=~hole)
    bridged = [p for p in res.intervals if p.bridged_gap]
    assert 19 <= len(bridged) <= 22  # every keyframe interval touching the 2 s hole
    assert max(p.longest_gap_ns for p in res.intervals) == pytest.approx(2.005e9, abs=5e6)
    err, base_err = res.position_error_L_m(run), base.position_error_L_m(run)
    assert np.sqrt(np.mean(err**2)) < np.sqrt(np.mean(base_err**2)) + 0.02 and err.max() < 0.3  # 0.073 vs 0.069


def test_nan_imu_samples_are_skipped(run: Run, base: Result) -> None:
    spoilt = make_run(40.0, seed=7)
    bad = np.random.default_rng(3).choice(len(spoilt.imu), size=len(spoilt.imu) // 20, replace=False)
    spoilt.imu.gyro_rad_s[bad[::2], 1] = np.nan
    spoilt.imu.accel_m_s2[bad[1::2], 0] = np.nan
    res = estimate(spoilt)
    assert sum(p.n_nan for p in res.intervals) >= len(bad)
    err, base_err = res.position_error_L_m(spoilt), base.position_error_L_m(run)
    assert abs(np.sqrt(np.mean(err**2)) - np.sqrt(np.mean(base_err**2))) < 0.01


@pytest.fixture(scope="module")
def drifting() -> Run:
    """A run whose LiDAR is four times worse: it drifts tens of centimetres, a loop has something to fix."""
    r = make_run(20.0, seed=9)
    r.lidar_sigma_rot_rad, r.lidar_sigma_pos_m = 2e-3, 1e-2
    return r


def _loop(run: Run, params: FusionParams, offset_m: FloatArray) -> tuple[float, float, bool, str]:
    """End-point error before and after a loop closure last -> first (off by ``offset_m``), and the decision."""
    res = estimate(run, params)
    sm, kf = res.smoother, run.keyframe_ns
    j = len(kf) - 1
    before = float(np.linalg.norm(sm.state(j).T_L_B[:3, 3] - run.T_L_B(int(kf[j]))[:3, 3]))
    T = np.linalg.inv(run.T_L_B(int(kf[0]))) @ run.T_L_B(int(kf[j]))
    T[:3, 3] += offset_m
    decision = sm.add_loop(0, j, T, np.diag([1e-6] * 3 + [1e-4] * 3))
    sm.update()
    after = float(np.linalg.norm(sm.state(j).T_L_B[:3, 3] - run.T_L_B(int(kf[j]))[:3, 3]))
    return before, after, decision.used, decision.reason


def test_a_good_loop_closes_the_drift(drifting: Run) -> None:
    before, after, used, _ = _loop(drifting, FusionParams(), np.zeros(3))
    assert used and before > 0.1 and after < 0.03 and after < 0.2 * before


def test_a_wrong_loop_is_absorbed_by_the_kernel_or_refused_by_the_gate(drifting: Run) -> None:
    wrong = np.array([3.0, 0.0, 0.0])
    before, after, used, _ = _loop(drifting, FusionParams(), wrong)
    assert used and after < before + 0.1  # Cauchy: the 3 m outlier barely moves the trajectory
    no_kernel = FusionParams(loops=LoopParams(kernel=RobustKernel(kind="none")))
    assert _loop(drifting, no_kernel, wrong)[1] > 1.0  # without it the loop drags the end metres away
    gated = FusionParams(loops=LoopParams(gate_probability=0.999))
    before_g, after_g, used_g, reason = _loop(drifting, gated, wrong)
    assert not used_g and reason == "gate" and after_g == pytest.approx(before_g)
    assert _loop(drifting, gated, np.zeros(3))[2]  # the true loop passes the same gate


def _start(run: Run, n: int) -> tuple[Smoother, ImuPreintegrator]:
    params = FusionParams()
    sm, pre = Smoother(params), ImuPreintegrator(params.imu, run.imu_spec.T_B_I)
    kf = run.keyframe_ns
    sm.initialize(0, int(kf[0]), run.T_L_B(int(kf[0])), run.v_L(int(kf[0])))
    for k in range(1, n):
        _add(sm, pre, run, k)
    sm.update()
    return sm, pre


def _add(sm: Smoother, pre: ImuPreintegrator, run: Run, k: int) -> None:
    imu, kf = run.imu, run.keyframe_ns
    p = pre.preintegrate(imu.stamp_ns, imu.gyro_rad_s, imu.accel_m_s2, int(kf[k - 1]), int(kf[k]), ImuBias.zero())
    sm.add_keyframe(k, int(kf[k]), p, lidar_between=run.lidar_between(k))


def test_an_indeterminate_system_is_a_fusion_error_and_the_smoother_carries_on(run: Run) -> None:
    sm, pre = _start(run, 10)
    before = sm.state(9).T_L_B
    _add(sm, pre, run, 10)
    # A pose constrained in position only: its rotation is free, the linear system singular.
    stray, values = gtsam.symbol("m", 999), gtsam.Values()
    values.insert(stray, gtsam.Pose3())
    sm.add_factor(gtsam.GPSFactor(stray, [1.0, 2.0, 3.0], gtsam.noiseModel.Isotropic.Sigma(3, 0.1)), values)
    with pytest.raises(FusionError, match=r"indeterminate near variable m999.*back at its last good state"):
        sm.update()
    # Back where it was: keyframe 10 went with the failed batch, 9 is untouched, and the run goes on.
    assert sm.keyframes() == list(range(10)) and sm.latest == 9
    np.testing.assert_allclose(sm.state(9).T_L_B, before, atol=1e-5)  # re-solved from the same point
    for k in range(10, 30):
        _add(sm, pre, run, k)
        sm.update()
    # ... to the same answer as a smoother fed the same way that never saw the bad factor.
    reference, _ = _start(run, 10)
    for k in range(10, 30):
        _add(reference, pre, run, k)
        reference.update()
    np.testing.assert_allclose(sm.state(29).T_L_B, reference.state(29).T_L_B, atol=1e-4)
    np.testing.assert_allclose(sm.state(29).v_L, reference.state(29).v_L, atol=1e-4)


def test_a_state_read_twice_is_the_same_until_the_next_update_changes_it(run: Run) -> None:
    sm, _ = _start(run, 10)
    first = sm.state(9)
    assert sm.state(9) is first  # read again: not solved again
    with pytest.raises(ValueError, match="read-only"):
        first.T_L_B[0, 3] = 1.0  # shared: nobody may change it in place
    # A strong pull on keyframe 9 moves it at the next update, and the state read then shows it.
    moved = first.T_L_B.copy()
    moved[:3, 3] += [0.5, 0.0, 0.0]
    sm.add_factor(gtsam.PriorFactorPose3(X(9), gtsam.Pose3(moved), gtsam.noiseModel.Isotropic.Sigma(6, 1e-3)))
    sm.update()
    after = sm.state(9)
    assert after is not first and after.T_L_B[0, 3] - first.T_L_B[0, 3] > 0.4


def _chain(run: Run, wildfire: float, n: int) -> tuple[Smoother, ImuPreintegrator]:
    """n keyframes added and solved one at a time, as the estimator does, at a wildfire threshold."""
    params = FusionParams(smoother=SmootherParams(wildfire_threshold=wildfire))
    sm, pre = Smoother(params), ImuPreintegrator(params.imu, run.imu_spec.T_B_I)
    sm.initialize(0, int(run.keyframe_ns[0]), run.T_L_B(int(run.keyframe_ns[0])), run.v_L(int(run.keyframe_ns[0])))
    sm.update()
    for k in range(1, n):
        _add(sm, pre, run, k)
        sm.update()
    return sm, pre


def test_a_full_solve_brings_the_states_the_wildfire_left_behind_to_the_exact_estimate(run: Run) -> None:
    n = 40
    exact, _ = _chain(run, 0.0, n)  # every update back-substitutes the whole tree
    lagging, pre = _chain(run, 0.05, n)  # stops below cliques that changed by less than 5 cm
    for sm in (exact, lagging):  # a 3 cm pull on the last state moves every state by less than that
        T = sm.state(n - 1).T_L_B.copy()
        T[:3, 3] += [0.03, 0.0, 0.0]
        sm.add_factor(gtsam.PriorFactorPose3(X(n - 1), gtsam.Pose3(T), Isotropic.Sigma(6, 1e-2)))
        sm.update()

    def apart_m() -> float:
        return max(float(np.linalg.norm(lagging.state(k).T_L_B[:3, 3] - exact.state(k).T_L_B[:3, 3])) for k in range(n))

    assert apart_m() > 0.01  # measured 0.027 m: older states kept their estimates from before the pull
    lagging.solve_fully()
    exact.solve_fully()
    assert apart_m() < 1e-4  # measured 3e-6 m
    # The next update reads iSAM2 again: a new state is there, and solved.
    _add(lagging, pre, run, n)
    lagging.update()
    assert lagging.latest == n and np.all(np.isfinite(lagging.state(n).T_L_B))


def test_misuse_is_refused_with_a_message(run: Run) -> None:
    kf, imu = run.keyframe_ns, run.imu
    pre = ImuPreintegrator(FusionParams().imu, run.imu_spec.T_B_I)
    p01 = pre.preintegrate(imu.stamp_ns, imu.gyro_rad_s, imu.accel_m_s2, int(kf[0]), int(kf[1]), ImuBias.zero())
    fresh = Smoother()
    with pytest.raises(FusionError, match="not initialized"):
        fresh.add_keyframe(1, int(kf[1]), p01)
    fix = GnssFix(int(kf[0]), 35.1, 129.04, 30.0, FixQuality.RTK_FIXED, 20, ((1e-4, 0, 0), (0, 1e-4, 0), (0, 0, 4e-4)))
    assert fresh.add_gnss(0, fix).reason == "not initialized"
    sm, _ = _start(run, 2)
    with pytest.raises(FusionError, match="already initialized"):
        sm.initialize(0, int(kf[0]), np.eye(4), np.zeros(3))
    with pytest.raises(FusionError, match="must come after keyframe 1"):
        sm.add_keyframe(1, int(kf[1]), p01)
    with pytest.raises(FusionError, match="the IMU spans"):
        sm.add_keyframe(2, int(kf[2]), p01)
    p12 = pre.preintegrate(imu.stamp_ns, imu.gyro_rad_s, imu.accel_m_s2, int(kf[1]), int(kf[2]), ImuBias.zero())
    with pytest.raises(FusionError, match="keyframe 7 is not in the smoother"):
        sm.add_keyframe(2, int(kf[2]), p12, lidar_between=(7, np.eye(4), np.eye(6)))
    with pytest.raises(FusionError, match="not positive definite"):
        sm.add_keyframe(2, int(kf[2]), p12, lidar_between=(1, np.eye(4), np.diag([1.0] * 5 + [0.0])))
    with pytest.raises(FusionError, match="not a rotation"):
        sm.add_keyframe(2, int(kf[2]), p12, lidar_prior=(np.diag([1.0, 1.0, 2.0, 1.0]), np.eye(6)))
    # iSAM2 keeps a relinearization threshold per kind of variable and crashes on a kind it does not know.
    stray = gtsam.Values()
    stray.insert(gtsam.symbol("q", 0), gtsam.Pose3())
    with pytest.raises(FusionError, match=r"a new variable q0 of dimension 6: the graph holds only"):
        sm.add_factor(gtsam.PriorFactorPose3(gtsam.symbol("q", 0), gtsam.Pose3(), Isotropic.Sigma(6, 1.0)), stray)
    level = gtsam.Values()
    level.insert(gtsam.symbol("w", 99), np.zeros(2))  # a level is a scalar
    with pytest.raises(FusionError, match=r"w99 of dimension 2"):
        sm.add_factor(gtsam.PriorFactorVector(gtsam.symbol("w", 99), np.zeros(2), Isotropic.Sigma(2, 1.0)), level)
    sm.add_keyframe(2, int(kf[2]), p12)  # IMU only is fine
    with pytest.raises(FusionError, match="not been optimized yet"):
        sm.add_gnss(2, fix)
    with pytest.raises(FusionError, match="keyframe 2 is not in the smoother"):
        sm.state(2)
    with pytest.raises(FusionError, match="two different keyframes"):
        sm.add_loop(1, 1, np.eye(4), np.eye(6))
    sm.update()
    assert sm.latest == 2 and Rotation.from_matrix(sm.state(2).T_L_B[:3, :3]).magnitude() < 1.0
