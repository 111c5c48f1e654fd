"""The estimator end to end on simulated bags: accuracy against truth and plain kiss-icp, GNSS under the deck,
and the abuse a real recording brings (gaps, duplicated and out-of-order stamps, NaN points, a moving start)."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from pierlio.benchmarks.ate import AteResult, ate, interpolate_poses
from pierlio.benchmarks.gnss_eval import count_rejections
from pierlio.benchmarks.peers import run_kiss_icp
from pierlio.drivers.t200 import T200Model
from pierlio.drivers.types import GnssFix, ImuSample, OdometrySample, PointCloud
from pierlio.lio.config import EstimatorConfig
from pierlio.lio.estimator import Estimator
from pierlio.lio.estimator_types import Extrinsics
from pierlio.lio.run import RunResult, extrinsics_from_recording, run_estimator, sim_extras
from pierlio.recordings.source import open_recording
from pierlio.recordings.tf import odometry_pose
from pierlio.sim.boat_config import load_boat_config
from pierlio.sim.record import record
from pierlio.sim.scenario import StartPose, WaveSpec, builtin_scenario

SECOND = 1_000_000_000


def _simulate(factory: pytest.TempPathFactory, scenario_name: str, seed: int, waves: WaveSpec) -> Path:
    """A 30 s bag of a built-in scenario."""
    scenario = builtin_scenario(scenario_name).model_copy(update={"duration_s": 30.0, "seed": seed, "waves": waves})
    out = factory.mktemp("estimator") / scenario_name
    record(scenario, load_boat_config(), T200Model.default(), out)
    return out


def _ours_and_kiss(bag: Path) -> tuple[RunResult, AteResult, AteResult]:
    """Ours (GNSS off) and plain kiss-icp on the same bag, with their first-pose ATE."""
    with open_recording(bag) as rec:
        ours = run_estimator(rec, EstimatorConfig(use_gnss=False))
    with open_recording(bag) as rec:
        peer = run_kiss_icp(rec)
    mine = ate(ours.stamps_ns, ours.T_L_B, ours.truth_stamps_ns, ours.truth_T, "first-pose")
    theirs = ate(peer.stamps_ns, peer.T_L_B, peer.truth_stamps_ns, peer.truth_T, "first-pose")
    return ours, mine, theirs


@pytest.fixture(scope="module")
def wavy_pier(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """30 s of the under-pier run in 30 cm / 2 s waves: open water, then in under the deck."""
    return _simulate(tmp_path_factory, "under-pier", 5, WaveSpec(height_m=0.3, period_s=2.0, heading_deg=-60.0))


def test_under_pier_in_waves_beats_kiss_icp(wavy_pier: Path) -> None:
    ours, mine, theirs = _ours_and_kiss(wavy_pier)
    assert ours.stats.recoveries == 0 and ours.stats.smoother_errors == 0
    # A pose at every scan, from a smoother that holds only some of them as states (every 0.3 s, keyframes).
    assert len(ours.stamps_ns) >= 0.95 * ours.stats.scans
    assert ours.stats.states <= 0.6 * ours.stats.scans, ours.stats
    # The per-stage times (the speed benchmark's breakdown) are parts of the processing time.
    stages = ours.stats.stage_s
    top = sum(v for k, v in stages.items() if ": " not in k)
    assert 0.5 * ours.stats.processing_s < top <= ours.stats.processing_s, dict(stages)
    assert 0 < stages["registration: icp"] < stages["registration"], dict(stages)
    assert 0 < stages["initialization"] < 0.5 * ours.stats.processing_s, dict(stages)
    assert mine.rmse_m <= 0.10, mine
    assert mine.rmse_m * 1.5 <= theirs.rmse_m, (mine, theirs)


@pytest.fixture(scope="module")
def wavy_quay(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """30 s of the open-sea square beside the quay in 30 cm / 2 s waves: nothing above or below the LiDAR
    pins the height, and a long wall leaves the motion along it to the IMU."""
    return _simulate(tmp_path_factory, "open-sea-square", 11, WaveSpec(height_m=0.3, period_s=2.0, heading_deg=30.0))


def test_open_sea_in_waves_beats_kiss_icp_twice(wavy_quay: Path) -> None:
    _, mine, theirs = _ours_and_kiss(wavy_quay)
    # Before the water level was a variable of the graph, the start's heave (the boat starts wherever the
    # wave has it) offset every height: 0.108 m ATE on a 68 s run, against 0.039 m after (this bag: 0.027
    # against kiss-icp's 0.29).
    assert mine.rmse_m <= 0.08, mine
    assert mine.rmse_m * 2.0 <= theirs.rmse_m, (mine, theirs)


@pytest.mark.parametrize("seed", [4, 9])
def test_calm_open_sea_beside_the_quay_is_no_worse_than_kiss_icp(
    tmp_path_factory: pytest.TempPathFactory, seed: int
) -> None:
    """Calm water: nothing excites the IMU, and only the quay's few fenders see along the wall, so the
    along-wall velocity is observable only through point-to-point ICP's answer there. Keeping the IMU's
    prediction along the wall ran away on seed 4 (6.6 m ATE over these 30 s; kiss-icp 0.26 m); ICP's answer
    with the 0.3 m floor kept it bounded but worse than kiss-icp (0.44 and 0.33 m); with its own 3 cm sigma on
    a map fed at a fifth of a voxel, 0.079 and 0.125 m (kiss-icp 0.258 and 0.350)."""
    bag = _simulate(tmp_path_factory, "open-sea-square", seed, WaveSpec(height_m=0.0, period_s=2.0))
    ours, mine, theirs = _ours_and_kiss(bag)
    print(f"calm quay, seed {seed}: ATE {mine.rmse_m:.3f} m, kiss-icp {theirs.rmse_m:.3f} m")
    assert len(ours.stamps_ns) >= 0.8 * ours.stats.scans, ours.stats
    assert mine.rmse_m <= 0.2, (mine, theirs)
    assert mine.rmse_m <= theirs.rmse_m, (mine, theirs)


@pytest.mark.parametrize(("seed", "y_m"), [(43, 12.0), (48, 9.0)])
def test_calm_water_heading_at_the_quay_wall_is_no_worse_than_kiss_icp(
    tmp_path_factory: pytest.TempPathFactory, seed: int, y_m: float
) -> None:
    """Calm water, 9-12 m off the quay wall and heading at it, then along it (40 s). The front end's
    registration chain is good here, and the relative LiDAR factor alone let the IMU bend the smoothed
    trajectory away from it: 0.214 and 0.069 m ATE against kiss-icp's 0.061 and 0.047. With the registered
    positions as measurements in the map frame (fusion/map_frame.py): 0.041 and 0.039 m."""
    calm, start = WaveSpec(height_m=0.0, period_s=2.0), StartPose(x_m=-25.0, y_m=y_m, yaw_deg=-90.0)
    update = {"duration_s": 40.0, "seed": seed, "waves": calm, "start": start}
    scenario = builtin_scenario("open-sea-square").model_copy(update=update)
    bag = tmp_path_factory.mktemp("wall") / f"wall{seed}"
    record(scenario, load_boat_config(), T200Model.default(), bag)
    ours, mine, theirs = _ours_and_kiss(bag)
    print(f"heading at the wall, seed {seed}: ATE {mine.rmse_m:.3f} m, kiss-icp {theirs.rmse_m:.3f} m")
    assert len(ours.stamps_ns) >= 0.8 * ours.stats.scans, ours.stats
    assert mine.rmse_m <= theirs.rmse_m, (mine, theirs)


def test_gnss_under_the_deck_rejects_corrupted_fixes_and_does_no_harm(wavy_pier: Path) -> None:
    with open_recording(wavy_pier) as rec:
        with_gnss = run_estimator(rec, EstimatorConfig(use_gnss=True))
        _, truth = sim_extras(rec)
    with open_recording(wavy_pier) as rec:
        without = run_estimator(rec, EstimatorConfig(use_gnss=False))
    counts = count_rejections([(f, used) for f, used, _ in with_gnss.gnss_decisions], truth)
    assert sorted(f.stamp_ns for f, _, _ in with_gnss.gnss_decisions) == sorted(truth)  # each one decided on
    assert counts.good_used > 20  # open water first: RTK fixes were used
    assert counts.corrupted > 5  # then under the deck: the receiver reported corrupted fixes
    assert counts.corrupted_rejected_share >= 0.95, counts
    # The trajectory's shape (SE(3)-aligned: GNSS moves L's origin, which first-pose alignment would count);
    # RTK's own ~1-2 cm noise is the allowed cost (measured 0.014 against 0.010 m; was 0.02 apart before the
    # fixes' time correlation was accounted for).
    e_on = ate(with_gnss.stamps_ns, with_gnss.T_L_B, with_gnss.truth_stamps_ns, with_gnss.truth_T, "se3")
    e_off = ate(without.stamps_ns, without.T_L_B, without.truth_stamps_ns, without.truth_T, "se3")
    assert e_on.rmse_m <= e_off.rmse_m + 0.01, (e_on, e_off)


def _fed_the_first(bag: Path, seconds: int) -> tuple[Estimator, GnssFix | None]:
    """An estimator (GNSS on) fed the bag's first ``seconds``, not finished; and the last fix it was given."""
    last_fix: GnssFix | None = None
    with open_recording(bag) as rec:
        estimator, t0_ns = Estimator(EstimatorConfig(use_gnss=True), extrinsics_from_recording(rec)), None
        for item in rec.measurements({"scan", "imu", "gnss"}):
            t0_ns = item.log_ns if t0_ns is None else t0_ns
            if item.log_ns > t0_ns + seconds * SECOND:
                break
            if isinstance(item.record, ImuSample):
                estimator.add_imu(item.record)
            elif isinstance(item.record, PointCloud):
                estimator.add_scan(item.record)
            elif isinstance(item.record, GnssFix):
                estimator.add_gnss(item.record)
                last_fix = item.record
    return estimator, last_fix


def test_fixes_after_the_last_state_are_decided_on_at_the_end(wavy_pier: Path) -> None:
    # A fix waits for the state nearer to it to be solved; at the end no later state comes.
    estimator, last_fix = _fed_the_first(wavy_pier, 12)  # open water, RTK
    assert last_fix is not None and estimator.initialized
    t_last_scan = int(estimator.records[-1].t_s * 1e9)
    near = dataclasses.replace(last_fix, stamp_ns=t_last_scan + 10_000_000)  # after the last state
    far = dataclasses.replace(last_fix, stamp_ns=t_last_scan + 5 * SECOND)  # nowhere near any state
    estimator.add_gnss(near)
    estimator.add_gnss(far)
    estimator.finish()
    decided = {fix.stamp_ns: (used, why) for fix, used, why in estimator.gnss_decisions}
    assert near.stamp_ns in decided and far.stamp_ns in decided, (len(decided), last_fix)
    assert not decided[far.stamp_ns][0]  # 5 s from the state it would be moved to: refused, with its reason


def test_gaps_duplicates_disorder_nan_and_a_moving_start(wavy_pier: Path) -> None:
    """Start 4 s in (the boat already moving), lose the LiDAR for 2 s and the IMU for 0.3 s, repeat and swap
    IMU stamps, and salt sweeps with NaN points: no crash, no restart loop, bounded error."""
    with open_recording(wavy_pier) as rec:
        ex = extrinsics_from_recording(rec)
        items = list(rec.measurements({"scan", "imu", "truth"}))
    t0 = items[0].log_ns + 4 * SECOND
    estimator = Estimator(EstimatorConfig(use_gnss=False), ex)
    rng = np.random.default_rng(1)
    truth: list[OdometrySample] = []
    held: ImuSample | None = None
    for n, item in enumerate(m for m in items if m.log_ns >= t0):
        rec_ = item.record
        since = item.log_ns - t0
        if isinstance(rec_, OdometrySample):
            truth.append(rec_)
        elif isinstance(rec_, PointCloud):
            if 8 * SECOND <= since < 10 * SECOND:
                continue  # a 2 s LiDAR gap
            if n % 7 == 0:
                xyz = rec_.xyz_m.copy()
                xyz[rng.choice(len(xyz), 50, replace=False)] = np.nan
                rec_ = dataclasses.replace(rec_, xyz_m=xyz)
            estimator.add_scan(rec_)
        elif isinstance(rec_, ImuSample):
            if 14 * SECOND <= since < 14 * SECOND + 300_000_000:
                continue  # an IMU gap
            if n % 97 == 0:
                estimator.add_imu(rec_)  # a duplicate
            if n % 131 == 0 and held is None:
                held = rec_  # delivered after its successor: out of order
                continue
            estimator.add_imu(rec_)
            if held is not None:
                estimator.add_imu(held)
                held = None
    estimator.finish()
    stamps, poses = estimator.trajectory()
    assert estimator.stats.recoveries <= 1
    assert estimator.imu.stats.duplicates > 0 and estimator.imu.stats.out_of_order > 0
    assert len(stamps) > 150
    truth_t = np.array([s.stamp_ns for s in truth])
    truth_T = np.array([odometry_pose(s) for s in truth])
    error = ate(stamps, poses, truth_t, truth_T, "first-pose")
    assert error.rmse_m < 0.3, error


def test_a_diverged_state_is_recovered_from_without_stopping(wavy_pier: Path) -> None:
    """A speed limit below the boat's own speed makes every state look diverged: each restart must leave a
    usable smoother and the run must go on producing a pose per scan."""
    config = EstimatorConfig(use_gnss=False)
    config = config.model_copy(update={"health": config.health.model_copy(update={"max_speed_m_s": 0.05})})
    with open_recording(wavy_pier) as rec:
        result = run_estimator(rec, config)
    assert result.stats.recoveries > 10
    assert len(result.stamps_ns) >= 0.9 * result.stats.scans
    assert np.all(np.diff(result.stamps_ns) > 0)


def test_an_initialization_refusal_says_why() -> None:
    """The reasons the user reads when no pose comes out (pierlio run prints the last one)."""
    from types import SimpleNamespace
    from typing import cast

    from pierlio.fusion.params import ImuNoiseParams
    from pierlio.lio.config import InitParams
    from pierlio.lio.initialization import Initializer, _failure

    init = cast(
        Initializer,
        SimpleNamespace(params=InitParams(), imu_noise=ImuNoiseParams(), fit_rms_m=0.2, gravity_tilt_sigma_deg=0.4),
    )
    assert "0.200 m RMS" in _failure(init, True, False, 9.8)
    assert "tilt was pinned only to 0.40 deg" in _failure(init, False, True, 9.8)
    assert "|g| came out 9.20" in _failure(init, False, False, 9.2)
    assert _failure(init, False, False, 9.80665) == ""


def test_a_live_run_keeps_a_bounded_imu_history(wavy_pier: Path) -> None:
    """With imu_history_s the buffer holds that much behind the latest state, however long the run."""
    with open_recording(wavy_pier) as rec:
        estimator = Estimator(EstimatorConfig(use_gnss=False, imu_history_s=3.0), extrinsics_from_recording(rec))
        longest = 0
        truth: list[OdometrySample] = []
        for item in rec.measurements():
            if isinstance(item.record, ImuSample):
                estimator.add_imu(item.record)
            elif isinstance(item.record, PointCloud):
                estimator.add_scan(item.record)
                if estimator.initialized:
                    longest = max(longest, len(estimator.imu))
            elif isinstance(item.record, OdometrySample):
                truth.append(item.record)
    estimator.finish()
    assert estimator.imu.stats.trimmed > 2000  # 30 s at 200 Hz, most of it gone
    assert longest <= 200 * 3.5, longest  # 3 s behind the previous state, plus the scan in hand
    stamps, poses = estimator.trajectory()
    truth_t = np.array([t.stamp_ns for t in truth], dtype=np.int64)
    truth_T = np.array([odometry_pose(t) for t in truth])
    assert ate(stamps, poses, truth_t, truth_T, "first-pose").rmse_m <= 0.10


def _replay(
    bag: Path,
    config: EstimatorConfig,
    imu: Callable[[int, ImuSample], ImuSample] = lambda n, r: r,
    after: Callable[[Estimator], None] = lambda e: None,
) -> tuple[Estimator, Extrinsics, np.ndarray, np.ndarray]:
    """Feed the bag to a fresh estimator item by item, each IMU sample (the n-th item) through ``imu``, and
    ``after`` called after every item; return it finished, its extrinsics and the truth (stamps, poses)."""
    with open_recording(bag) as rec:
        ex = extrinsics_from_recording(rec)
        estimator, truth = Estimator(config, ex), []
        for n, item in enumerate(rec.measurements({"scan", "imu", "truth"})):
            r = item.record
            if isinstance(r, ImuSample):
                estimator.add_imu(imu(n, r))
            elif isinstance(r, PointCloud):
                estimator.add_scan(r)
            elif isinstance(r, OdometrySample):
                truth.append(r)
            after(estimator)
    estimator.finish()
    truth_t = np.array([t.stamp_ns for t in truth], dtype=np.int64)
    return estimator, ex, truth_t, np.array([odometry_pose(t) for t in truth])


def _tilted_run(bag: Path, config: EstimatorConfig, pitch_deg: float, every_nan: int = 0) -> tuple[Estimator, float]:
    """Run with each AHRS orientation turned by ``pitch_deg`` about the IMU's y axis (every ``every_nan``-th
    item NaN); return the estimator and the states' mean attitude error about that axis, in degrees."""
    from scipy.spatial.transform import Rotation

    turn = Rotation.from_euler("y", pitch_deg, degrees=True)

    def tilt(n: int, r: ImuSample) -> ImuSample:
        if r.quat_wxyz is None:
            return r
        w, x, y, z = r.quat_wxyz
        qx, qy, qz, qw = (Rotation.from_quat([x, y, z, w]) * turn).as_quat()
        quat = (float("nan"),) * 4 if every_nan and n % every_nan == 0 else (qw, qx, qy, qz)
        return dataclasses.replace(r, quat_wxyz=quat)

    estimator, ex, truth_t, truth_T = _replay(bag, config, imu=tilt)
    stamps, poses = estimator.trajectory()
    axis_B = ex.T_B_imu[:3, :3] @ [0.0, 1.0, 0.0]
    i = np.clip(np.searchsorted(truth_t, stamps), 0, len(truth_t) - 1)
    relative = Rotation.from_matrix(np.transpose(truth_T[i][:, :3, :3], (0, 2, 1)) @ poses[:, :3, :3])
    errors = relative.as_rotvec() @ axis_B
    return estimator, float(np.degrees(np.mean(errors)))


def test_the_ahrs_roll_pitch_factor_is_optional_pulls_toward_the_ahrs_and_skips_bad_samples(wavy_pier: Path) -> None:
    """Off: no factor. On with the simulated AHRS (0.25 deg, 30 s correlated): a factor at nearly every state
    and no harm. On with an AHRS 3 deg off in pitch, trusted (no inflation): the states' pitch follows it,
    which a sign or axis error in the factor would not do; NaN orientations are skipped and counted."""
    off, pitch_off = _tilted_run(wavy_pier, EstimatorConfig(use_gnss=False), 0.0)
    assert off.stats.ahrs_factors == 0
    on_cfg = EstimatorConfig.model_validate({"use_gnss": False, "ahrs": {"enabled": True}})
    on, pitch_on = _tilted_run(wavy_pier, on_cfg, 0.0, every_nan=7)
    # Every state after the initialization's (about 20) either has its factor or says why not.
    skipped = on.stats.ahrs_skipped["not a unit quaternion"]
    assert skipped > 0 and on.stats.ahrs_factors + skipped >= on.stats.states - 30, on.stats
    assert abs(pitch_on - pitch_off) < 0.3, (pitch_on, pitch_off)
    trusted = {"use_gnss": False, "ahrs": {"enabled": True, "correlation_time_s": 0.0}}
    _, pitch_biased = _tilted_run(wavy_pier, EstimatorConfig.model_validate(trusted), 3.0)
    assert pitch_biased - pitch_off > 1.0, (pitch_biased, pitch_off)


def _scan_rate_ate(bag: Path, config: EstimatorConfig) -> tuple[float, float]:
    """(ATE of the pose as it stood right after each scan, of the final smoothed trajectory), both scored in
    one frame: the truth placed on the smoothed trajectory's first pose (its first-pose alignment)."""
    published: dict[int, np.ndarray] = {}

    def publish(estimator: Estimator) -> None:
        latest = estimator.latest_pose(propagate=False)
        if latest is not None:
            published.setdefault(latest[0], latest[1])  # as first published, never revised

    estimator, _, truth_t, truth_T = _replay(bag, config, after=publish)
    smoothed_t, smoothed_T = estimator.trajectory()
    order = np.argsort(truth_t, kind="stable")
    T_truth_L = interpolate_poses(smoothed_t[:1], truth_t[order], truth_T[order])[0] @ np.linalg.inv(smoothed_T[0])
    stamps = np.array(sorted(published), dtype=np.int64)
    published_T = np.einsum("ij,njk->nik", T_truth_L, np.array([published[t] for t in stamps]))
    live = ate(stamps, published_T, truth_t, truth_T, "none")
    final = ate(smoothed_t, smoothed_T, truth_t, truth_T, "first-pose")
    return live.rmse_m, final.rmse_m


def test_the_pose_published_at_each_scan_is_nearly_as_good_as_the_smoothed_one(wavy_pier: Path) -> None:
    """What the node publishes and the controller steers on is the pose right after each scan, before later
    scans and loop closures revise it. The live drivers' test caught it sinking under the deck (a front-end
    change that the smoothed trajectory hid: the initialization's heave lagged, see Initializer._refine); this
    catches it offline.

    Both are scored in the frame the smoothed trajectory is scored in. Aligning the published trajectory on
    its own first pose instead (the initialization's last state, whose height and tilt the smoother revises
    by 2-3 cm and 0.1-0.2 deg afterwards) turns that one pose's error into an offset of every later pose:
    0.067-0.075 m against 0.030 smoothed with ``frame_voxel_share`` 0.2, although each published pose came
    within 1 cm of its final value in height. Here: 0.033 m published against 0.031 smoothed (at
    ``frame_voxel_share`` 0.5: 0.023 against 0.020)."""
    live, final = _scan_rate_ate(wavy_pier, EstimatorConfig(use_gnss=False))
    print(f"scan-rate pose ATE {live:.3f} m, smoothed {final:.3f} m")
    assert live <= 0.05, (live, final)
    assert live <= final + 0.02, (live, final)


def test_fixes_during_the_initialization_window_go_to_its_states(wavy_pier: Path) -> None:
    """The fixes that arrive while the first seconds are registered wait for the smoother; it starts with a
    state per window scan, and each fix goes to the one nearest it. Offered at the window's last state, as
    a tracked state offers what waits, all but the last few were refused for their time offset."""
    from pierlio.fusion.gnss import TIME_OFFSET
    from pierlio.lio.estimator_types import INIT_REASON

    estimator, _ = _fed_the_first(wavy_pier, 12)  # open water, RTK
    estimator.finish()
    window = [r.t_s for r in estimator.records if r.reason == INIT_REASON]
    assert estimator.initialized and len(window) >= 10
    decided = estimator.gnss_decisions
    inside = [(used, why) for fix, used, why in decided if window[0] <= fix.stamp_ns / 1e9 <= window[-1]]
    assert len(inside) >= 5  # ~2 s of the scenario's 5 Hz receiver
    assert not [why for _, why in inside if why == TIME_OFFSET], inside
    assert sum(used for used, _ in inside) >= 0.8 * len(inside)
    # keyframes.csv (the state records) says the same as the decisions
    assert sum(r.gnss_used for r in estimator.records) == estimator.stats.gnss_used
    assert sum(r.gnss_used + r.gnss_rejected for r in estimator.records) == len(estimator.gnss_decisions)


def test_window_fixes_lost_with_a_failed_update_are_not_counted_as_used(
    wavy_pier: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The batch that takes the initialization window's fixes fails (a NaN prior poisons it): those fixes are
    reported as dropped, in the decisions, the summary's counts and the window states' records, and the
    run goes on to use the fixes after it."""
    import gtsam
    from gtsam.symbol_shorthand import V

    from pierlio.fusion.smoother import Smoother
    from pierlio.lio.estimator_types import INIT_REASON
    from pierlio.lio.gnss_feed import GNSS_BATCH_FAILED

    update = Smoother.update
    calls: list[int] = []

    def poison_second(self: Smoother) -> None:
        # Fault injection through the pending batch (private state: no public way to fail it). The first
        # update starts the smoother from the window; the second carries the window's fixes.
        calls.append(1)
        if len(calls) == 2 and self._book.last_k is not None:
            noise = gtsam.noiseModel.Isotropic.Sigma(3, 0.1)
            self._new_factors.add(gtsam.PriorFactorVector(V(self._book.last_k), np.full(3, np.nan), noise))
        update(self)

    monkeypatch.setattr(Smoother, "update", poison_second)
    estimator, _ = _fed_the_first(wavy_pier, 25)
    estimator.finish()
    window = [r for r in estimator.records if r.reason == INIT_REASON]
    lost = [fix for fix, used, why in estimator.gnss_decisions if why == GNSS_BATCH_FAILED]
    assert estimator.stats.smoother_errors >= 1 and len(lost) >= 5, estimator.stats
    offset_s = EstimatorConfig().fusion.gnss.max_time_offset_s  # a fix this far before the first state goes to it
    assert all(window[0].t_s - offset_s <= fix.stamp_ns / 1e9 <= window[-1].t_s for fix in lost), (
        [fix.stamp_ns / 1e9 for fix in lost],
        window[0].t_s,
        window[-1].t_s,
    )
    assert sum(f"{GNSS_BATCH_FAILED}:" in r.gnss_reasons for r in window) >= 1
    assert estimator.stats.gnss_used == sum(used for _, used, _ in estimator.gnss_decisions) > 0  # later fixes
    assert estimator.stats.gnss_rejected[GNSS_BATCH_FAILED] == len(lost)
    assert sum(r.gnss_used for r in estimator.records) == estimator.stats.gnss_used
    assert sum(r.gnss_used + r.gnss_rejected for r in estimator.records) == len(estimator.gnss_decisions)


def test_fixes_lost_with_a_failed_smoother_update_are_not_counted_as_used(
    wavy_pier: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A state's batch that iSAM2 cannot solve takes its GNSS factors with it: those fixes must be reported
    as dropped (decision and counts), not as used. The failure is real: a NaN prior poisons one batch."""
    import gtsam
    from gtsam.symbol_shorthand import V

    from pierlio.fusion.smoother import Smoother
    from pierlio.lio.gnss_feed import GNSS_BATCH_FAILED

    update = Smoother.update
    poisoned: list[int] = []

    def poison_once(self: Smoother) -> None:
        # Fault injection through the smoother's pending batch (its private state: no public way to fail it).
        # The first batch that carries GNSS factors (on this bag: the alignment's) gets a NaN velocity prior.
        if not poisoned and self._enu_touched and self._book.last_k is not None:
            k = self._book.last_k
            noise = gtsam.noiseModel.Isotropic.Sigma(3, 0.1)
            self._new_factors.add(gtsam.PriorFactorVector(V(k), np.full(3, np.nan), noise))
            poisoned.append(k)
        update(self)

    monkeypatch.setattr(Smoother, "update", poison_once)
    with open_recording(wavy_pier) as rec:
        result = run_estimator(rec, EstimatorConfig(use_gnss=True))
    assert poisoned and result.stats.smoother_errors >= 1
    lost = [fix for fix, used, why in result.gnss_decisions if why == GNSS_BATCH_FAILED]
    assert lost
    assert result.stats.gnss_used == sum(used for _, used, _ in result.gnss_decisions)
    assert result.stats.gnss_rejected[GNSS_BATCH_FAILED] == len(lost)
    assert len(result.stamps_ns) >= 0.9 * result.stats.scans  # the run went on past the failure


def test_fixes_held_for_an_alignment_that_never_came_are_not_counted_as_used(wavy_pier: Path) -> None:
    """A fix offered before L is aligned to ENU is held until the boat has travelled far enough with good
    fixes (``align_baseline_m``); a run that ends first (here the bag's first 7 s: ~1.5 m at 0.3 m/s) put none
    of them into the graph. Before, they were reported as used: 'GPS used' on a run that never used it."""
    from pierlio.lio.gnss_feed import NEVER_ALIGNED

    estimator, _ = _fed_the_first(wavy_pier, 7)
    estimator.finish()
    held = [fix for fix, used, why in estimator.gnss_decisions if why == NEVER_ALIGNED]
    assert estimator.initialized and estimator.T_ENU_L() is None
    assert len(held) >= 5  # RTK at 1 Hz in open water after the initialization
    assert not any(used for _, used, _ in estimator.gnss_decisions)
    assert estimator.stats.gnss_used == 0 and estimator.stats.gnss_rejected[NEVER_ALIGNED] == len(held)
    # keyframes.csv says the same as the summary
    assert sum(r.gnss_used for r in estimator.records) == 0
    assert sum(r.gnss_rejected for r in estimator.records) == len(estimator.gnss_decisions)
    assert sum(f"{NEVER_ALIGNED}:" in r.gnss_reasons for r in estimator.records) >= 1


def test_a_smoother_that_cannot_start_begins_a_new_window_not_a_loop(
    wavy_pier: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The first window's smoother is made unsolvable (a NaN prior in its batch). The estimator must give
    that window up and start a new one, not retry with the same scans plus one at every scan (a window
    growing without end, each attempt re-registering all of it: 227 s for a 60 s bag when Cholesky made
    every start fail)."""
    import gtsam
    from gtsam.symbol_shorthand import V

    from pierlio.fusion.smoother import Smoother

    update = Smoother.update
    poisoned: list[int] = []  # the first stamp of the window made unsolvable

    def poison_window(self: Smoother) -> None:
        # Any start from the first window (its first scan's stamp) fails, as a window does that cannot be
        # solved; a start from a new window does not. Fault injection through the pending batch.
        first = self._book.times_ns.get(0)
        if not self._committed_keys and first is not None and (not poisoned or poisoned[0] == first):
            noise = gtsam.noiseModel.Isotropic.Sigma(3, 0.1)
            self._new_factors.add(gtsam.PriorFactorVector(V(0), np.full(3, np.nan), noise))
            poisoned[:] = [first]
        update(self)

    monkeypatch.setattr(Smoother, "update", poison_window)
    with open_recording(wavy_pier) as rec:
        result = run_estimator(rec, EstimatorConfig(use_gnss=False))
    stats = result.stats
    failed = {why: n for why, n in stats.scans_dropped.items() if "indeterminate" in why}
    assert poisoned and sum(failed.values()) == stats.smoother_errors == 1, stats.scans_dropped
    assert len(result.stamps_ns) >= 0.7 * stats.scans, (len(result.stamps_ns), stats.scans)
    assert stats.processing_s < result.duration_s  # still faster than real time
    ate_m = ate(result.stamps_ns, result.T_L_B, result.truth_stamps_ns, result.truth_T).rmse_m
    assert ate_m < 0.15, ate_m
