"""The IMU-rate fast path: the same poses as ``Estimator.latest_pose`` (a real estimator on a short simulated
bag, and injected states with a lever arm), and odometry published while the estimator's thread is stuck."""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, cast

import numpy as np
import pytest

from pierlio.drivers.types import GnssFix, ImuSample, PointCloud
from pierlio.fusion.preintegration import ImuBias
from pierlio.fusion.records import KeyframeState
from pierlio.lio import so3
from pierlio.lio.config import EstimatorConfig
from pierlio.lio.estimator import Estimator
from pierlio.lio.estimator_types import EstimatorStats, Extrinsics
from pierlio.lio.run import extrinsics_from_recording
from pierlio.node.fast_odometry import BaseState, FastOdometry, Propagated, optimized_state
from pierlio.node.live import LiveNode
from pierlio.node.params import params_from_mapping
from pierlio.recordings.convert import imu_to_msg
from pierlio.recordings.source import open_recording
from tests.node.fake_backend import FakeBackend
from tests.node.live_helpers import simulate_under_pier

TOL = 1e-6  # m, rad, m/s


def pose_error(a: Propagated, t_ns: int, T: np.ndarray, v: np.ndarray) -> tuple[float, float, float]:
    """(position m, rotation rad, velocity m/s) differences; a stamp mismatch is a failure of its own."""
    assert a.t_ns == t_ns
    dR = so3.log_so3(a.T_L_B[:3, :3].T @ T[:3, :3])
    return (float(np.linalg.norm(a.T_L_B[:3, 3] - T[:3, 3])), float(np.linalg.norm(dR)),
            float(np.linalg.norm(a.v_L - v)))  # fmt: skip


# -- against a real estimator on a short simulated bag ---------------------------------------------------


@pytest.fixture(scope="module")
def short_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return simulate_under_pier(tmp_path_factory.mktemp("fast") / "bag", 10, 4)


def test_agrees_with_latest_pose_of_the_estimator(short_bag: Path) -> None:
    """Every other scan the state arrives before the sample's step, the others after (a replay then covers
    samples already stepped from the previous state): both must give latest_pose at every sample."""
    with open_recording(short_bag) as recording:
        ex = extrinsics_from_recording(recording)
        items = [item.record for item in recording.measurements(["imu", "scan", "gnss"])]
    est = Estimator(EstimatorConfig(), ex)
    fast = FastOdometry(ex.T_B_imu)
    scans_seen, compared, worst = 0, 0, np.zeros(3)
    for record in items:
        step_first = scans_seen % 2 == 1
        if isinstance(record, ImuSample):
            if step_first:
                fast.on_imu(record)
            est.add_imu(record)
        elif isinstance(record, PointCloud):
            est.add_scan(record)
        elif isinstance(record, GnssFix):
            est.add_gnss(record)
        if est.stats.scans != scans_seen:
            scans_seen = est.stats.scans
            state = optimized_state(est)
            if state is not None:
                fast.rebase(state)
        if isinstance(record, ImuSample) and not step_first:
            fast.on_imu(record)
        latest, mine = est.latest_pose(propagate=True), fast.latest()
        if not isinstance(record, ImuSample) or latest is None:
            continue
        assert mine is not None
        worst = np.maximum(worst, pose_error(mine, *latest))
        compared += 1
    assert est.initialized and fast.rebases >= 20
    assert compared > 500
    assert np.all(worst < TOL), worst


# -- against latest_pose on injected states, with a lever arm ---------------------------------------------


@dataclass
class _States:
    """A stand-in for the estimator's smoother: whatever state the test puts there is the latest."""

    latest: KeyframeState

    def state(self, k: int) -> KeyframeState:
        return self.latest


def moving_samples(n: int, rng: np.random.Generator) -> list[ImuSample]:
    """A rolling, heaving, turning boat at ~200 Hz with jittered stamps and noise."""
    t = 10**18 + np.cumsum(rng.integers(4_000_000, 6_000_000, n))
    s = (t - t[0]) / 1e9
    gyro = np.stack([0.6 * np.sin(2.1 * s), 0.3 * np.cos(1.3 * s), 0.2 + 0.1 * np.sin(0.4 * s)], axis=1)
    accel = np.stack([0.5 * np.sin(0.9 * s), 0.2 * np.cos(1.7 * s), 9.81 + 0.8 * np.sin(2.5 * s)], axis=1)
    gyro += rng.normal(0, 0.01, gyro.shape)
    accel += rng.normal(0, 0.05, accel.shape)
    return [ImuSample(int(ti), tuple(g), tuple(a)) for ti, g, a in zip(t.tolist(), gyro, accel, strict=True)]


def test_agrees_with_latest_pose_with_a_lever_arm_and_bias() -> None:
    rng = np.random.default_rng(7)
    T_B_imu = so3.transform(so3.exp_so3(np.array([0.05, -0.1, 1.2])), np.array([0.4, -0.15, 0.3]))
    est = Estimator(EstimatorConfig(), Extrinsics(np.eye(4), T_B_imu, np.zeros(3)))
    fast = FastOdometry(T_B_imu)
    samples = moving_samples(600, rng)
    rebase_at = set(range(30, 600, 23))
    k, compared, worst = 0, 0, np.zeros(3)
    for i, sample in enumerate(samples):
        est.add_imu(sample)
        if i in rebase_at:  # a state between two earlier samples, as a scan's reference time is
            k += 1
            t_ns = (samples[i - 12].stamp_ns + samples[i - 11].stamp_ns) // 2
            T = so3.transform(so3.exp_so3(rng.normal(0, 0.3, 3)), rng.normal(0, 5.0, 3))
            bias = ImuBias.of(rng.normal(0, 0.05, 3), rng.normal(0, 0.01, 3))
            state = KeyframeState(k, t_ns, T, rng.normal(0, 1.0, 3), bias)
            est._smoother, est._k = cast(Any, _States(state)), k
            fast.rebase(cast(BaseState, optimized_state(est)))
        mine = fast.on_imu(sample)
        latest = est.latest_pose(propagate=True)
        if latest is None or i < 30:
            assert mine is None
            continue
        assert mine is not None
        worst = np.maximum(worst, pose_error(mine, *latest))
        compared += 1
    assert compared == 570 and fast.rebases == len(rebase_at)
    assert np.all(worst < TOL), worst
    # The lever arm matters at this size: without it the same poses differ by far more than the tolerance.
    plain = FastOdometry(so3.transform(T_B_imu[:3, :3], np.zeros(3)))
    plain.rebase(cast(BaseState, optimized_state(est)))
    for sample in samples[-30:]:
        plain.on_imu(sample)
    latest = est.latest_pose(propagate=True)
    assert latest is not None and (p := plain.latest()) is not None
    assert pose_error(p, *latest)[0] > 1e-3


def test_drops_old_and_bad_samples_and_stops_after_reset() -> None:
    fast = FastOdometry(np.eye(4))
    samples = moving_samples(40, np.random.default_rng(1))
    for sample in samples[:20]:
        assert fast.on_imu(sample) is None  # no state yet
    fast.rebase(BaseState(samples[5].stamp_ns + 1, np.eye(4), np.zeros(3), ImuBias.zero()))
    assert (got := fast.latest()) is not None and got.t_ns == samples[19].stamp_ns  # replayed at once
    assert fast.on_imu(samples[10]) is None and fast.dropped == 1
    assert fast.on_imu(ImuSample(samples[20].stamp_ns, (float("nan"), 0.0, 0.0), (0.0, 0.0, 9.8))) is None
    assert fast.dropped == 2
    assert (got := fast.on_imu(samples[20])) is not None and got.t_ns == samples[20].stamp_ns
    fast.reset()
    assert fast.on_imu(samples[21]) is None and fast.latest() is None
    # A state older than every buffered sample by more than the bridgeable hold: refused, said why.
    fast.rebase(BaseState(samples[0].stamp_ns - 10**9, np.eye(4), np.zeros(3), ImuBias.zero()))
    assert fast.on_imu(samples[22]) is None and "IMU samples miss" in fast.last_failure


# -- the node: odometry while the estimator's thread is stuck ---------------------------------------------


class SlowEstimator:
    """One state at the first sample; every later measurement waits for ``hold`` (a long registration)."""

    def __init__(self, config: EstimatorConfig, ex: Extrinsics) -> None:
        self.ex, self.stats = ex, EstimatorStats()
        self.records: list[Any] = []
        self.gnss_decisions: list[Any] = []
        self.initialized = True
        self.hold = threading.Lock()
        self.handled = 0
        self._smoother: _States | None = None
        self._k = 0

    def add_imu(self, sample: ImuSample) -> None:
        with self.hold:
            self.handled += 1
            if self._smoother is None:
                self._smoother = _States(KeyframeState(0, sample.stamp_ns, np.eye(4), np.zeros(3), ImuBias.zero()))
                self.stats.scans = 1

    def latest_state(self) -> KeyframeState | None:
        return None if self._smoother is None else self._smoother.state(self._k)

    def latest_pose(self, propagate: bool = True) -> None:
        return None

    def T_ENU_L(self) -> None:
        return None


def test_imu_odometry_is_published_while_the_estimator_holds_its_lock() -> None:
    backend = FakeBackend()
    made: list[SlowEstimator] = []

    def factory(config: EstimatorConfig, ex: Extrinsics) -> Estimator:
        made.append(SlowEstimator(config, ex))
        return cast(Estimator, made[-1])

    node = LiveNode(backend, params_from_mapping({}, "test"), factory)
    node.start()
    samples = moving_samples(60, np.random.default_rng(2))
    sent = backend.sent["/odometry/imu"]
    try:
        backend.deliver("/imu/data", imu_to_msg(samples[0], "imu_link", backend.store))
        deadline = time.monotonic() + 2.0
        while node.fast is None or node.fast.rebases == 0:
            assert time.monotonic() < deadline, "the estimator's thread never handed over a state"
            time.sleep(0.002)
        with made[0].hold:  # the estimator's thread is stuck from here on
            for sample in samples[1:]:
                before = len(sent)
                backend.deliver("/imu/data", imu_to_msg(sample, "imu_link", backend.store))
                assert len(sent) == before + 1  # published within the callback, not later
                stamp = sent[-1].header.stamp
                assert stamp.sec * 10**9 + stamp.nanosec == sample.stamp_ns
            assert made[0].handled <= 2 and node.queue.qsize() >= len(samples) - 3
        assert backend.sent["/tf"], "odom -> base_link goes with the odometry"
        deadline = time.monotonic() + 2.0
        while made[0].handled < len(samples) and time.monotonic() < deadline:
            time.sleep(0.002)
        assert made[0].handled == len(samples)  # released, the estimator still gets every sample
    finally:
        node.close()


def mission_node() -> tuple[LiveNode, FakeBackend, list[SlowEstimator]]:
    backend = FakeBackend()
    made: list[SlowEstimator] = []

    def factory(config: EstimatorConfig, ex: Extrinsics) -> Estimator:
        made.append(SlowEstimator(config, ex))
        return cast(Estimator, made[-1])

    node = LiveNode(backend, params_from_mapping({"mission.mission": "square-ccw", "timeouts.imu_s": 5.0}, "test"),
                    factory)  # fmt: skip
    node.start()
    return node, backend, made


def start_mission(node: LiveNode, backend: FakeBackend, samples: list[ImuSample]) -> int:
    """Start the mission and feed samples until the controller steps on the fast path's pose; how many fed."""
    backend.deliver("/mission/start", backend.store.types["std_msgs/msg/Empty"](structure_needs_at_least_one_member=0))
    for i, sample in enumerate(samples):
        backend.deliver("/imu/data", imu_to_msg(sample, "imu_link", backend.store))
        if node.mission.active and backend.sent["/thrust_command"]:
            return i + 1
        time.sleep(0.002)
    raise AssertionError(f"no mission step: {node.mission.status}")


def test_a_pose_carried_too_long_past_the_state_trips_the_guard_but_is_still_published() -> None:
    node, backend, made = mission_node()
    samples = moving_samples(300, np.random.default_rng(4))
    try:
        fed = start_mission(node, backend, samples)
        node.guard()
        assert node.thrust.state == "armed"
        with made[0].hold:  # no new state: the fast path carries the first one on and on
            for sample in samples[fed:]:
                backend.deliver("/imu/data", imu_to_msg(sample, "imu_link", backend.store))
                time.sleep(0.002)
            assert backend.sent["/odometry/imu"][-1].header.stamp.nanosec == samples[-1].stamp_ns % 10**9
            assert node.fast is not None and (last := node.fast.latest()) is not None and last.state_age_ns > 10**9
            node.guard()
            assert node.thrust.state == "neutral" and node.thrust.reason == "pose older than 0.3 s"
    finally:
        node.close()


def test_a_failing_fast_path_stops_the_mission_and_publishes_nothing_more() -> None:
    node, backend, _ = mission_node()
    samples = moving_samples(400, np.random.default_rng(3))
    try:
        start_mission(node, backend, samples)
        assert node.mission.active and node.fast is not None

        def broken(sample: ImuSample) -> Propagated | None:
            raise FloatingPointError("overflow in exp_so3")

        node.fast.on_imu = broken  # type: ignore[method-assign]
        published = len(backend.sent["/odometry/imu"])
        backend.deliver("/imu/data", imu_to_msg(samples[-1], "imu_link", backend.store))
        assert not node.mission.active and node.thrust.state == "neutral"
        assert "IMU-rate odometry failed: FloatingPointError" in node.health.faults[-1]
        backend.deliver("/imu/data", imu_to_msg(ImuSample(samples[-1].stamp_ns + 5_000_000, (0.0, 0.0, 0.0),
                                                          (0.0, 0.0, 9.8)), "imu_link", backend.store))  # fmt: skip
        assert len(backend.sent["/odometry/imu"]) == published
    finally:
        node.close()
