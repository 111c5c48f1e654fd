"""The node's logic without a network: parameters, the device clock mapping, inputs that drop malformed
messages, and the thruster guard (estimator failure, sensor loss, stale pose -> neutral), on a fake backend
and a scripted estimator."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, cast

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from pierlio.core.errors import ConfigError
from pierlio.drivers.types import ImuSample
from pierlio.fusion.preintegration import ImuBias
from pierlio.fusion.records import KeyframeState
from pierlio.lio.config import EstimatorConfig
from pierlio.lio.estimator import Estimator
from pierlio.lio.estimator_types import EstimatorStats, Extrinsics
from pierlio.node.clock import ClockMapper
from pierlio.node.live import LiveNode
from pierlio.node.params import NodeParams, load_node_params, nest, params_from_mapping, xyz_rpy_matrix
from pierlio.recordings.convert import imu_to_msg
from tests.node.fake_backend import FakeBackend

REPO = Path(__file__).resolve().parents[2]


# -- parameters ------------------------------------------------------------------------------------


def test_shipped_parameter_file_is_valid_and_complete() -> None:
    params, flat = load_node_params(REPO / "ros2" / "config" / "pierlio.params.yaml")
    assert params == NodeParams()  # the file spells out every default
    assert len(flat) > 50


def test_unknown_or_bad_parameters_are_one_line_errors() -> None:
    with pytest.raises(ConfigError, match=r"unknown key 'topics.imuu'") as err:
        params_from_mapping({"topics.imuu": "/imu"}, "f.yaml")
    assert "\n" not in str(err.value)
    with pytest.raises(ConfigError, match=r"'input'"):
        params_from_mapping({"input": "serial"}, "f.yaml")
    with pytest.raises(ConfigError, match="already a value"):
        nest({"a": 1, "a.b": 2})
    assert params_from_mapping({"drivers.vlp16_port": 2369}, "f").drivers.vlp16_port == 2369


def test_xyz_rpy_is_yaw_pitch_roll() -> None:
    T = xyz_rpy_matrix((1.0, 2.0, 3.0, 0.1, -0.2, 0.3))
    expected = Rotation.from_euler("ZYX", [0.3, -0.2, 0.1]).as_matrix()
    np.testing.assert_allclose(T[:3, :3], expected, atol=1e-12)
    np.testing.assert_allclose(T[:3, 3], [1.0, 2.0, 3.0])


# -- clocks ----------------------------------------------------------------------------------------


def test_clock_mapper_takes_the_least_delayed_arrival_and_follows_drift() -> None:
    rng = np.random.default_rng(3)
    clock = ClockMapper("imu", drift_ppm=100.0)
    offset = 5_000_000_000_000  # host - device
    out = []
    for k in range(2000):  # 200 Hz for 10 s, the device clock 20 ppm slow, latency 0.2 .. 5 ms
        device = k * 5_000_000
        host = offset + round(device * (1 + 20e-6)) + int(rng.uniform(200_000, 5_000_000))
        out.append(clock.map(device, host) - (offset + round(device * (1 + 20e-6))))
    error_ms = np.array(out[200:]) / 1e6
    assert np.all(np.diff(np.array(out)) > -5_000_000)
    assert error_ms.min() >= 0.0 and error_ms.max() < 1.5  # within the minimum latency, drift followed
    host_now = offset + 10_005_000_000
    clock.observe(0, host_now)  # the device restarted (its clock back at 0): re-learned, not averaged in
    assert clock.resets == 1 and clock.to_host(1_000) == host_now + 1_000


# -- the node on a fake backend ----------------------------------------------------------------------


@dataclass
class _OneState:
    """What the node reads of the estimator's smoother: the latest optimized state."""

    latest: KeyframeState

    def state(self, k: int) -> KeyframeState:
        return self.latest


class ScriptedEstimator:
    """Initialized at once at the origin; ``fail`` makes the next measurement raise (a bug, not bad data)."""

    def __init__(self, config: EstimatorConfig, ex: Extrinsics) -> None:
        self.ex, self.stats = ex, EstimatorStats()
        self.records: list[Any] = []
        self.gnss_decisions: list[Any] = []
        self.initialized, self.fail = True, False
        self.last_ns = 0
        self._smoother: _OneState | None = None
        self._k = 0

    def add_imu(self, sample: ImuSample) -> None:
        if self.fail:
            raise RuntimeError("gtsam: indeterminant linear system")
        self.last_ns = sample.stamp_ns
        # An optimized state at every sample, handed to the IMU-rate path (which steps the controller).
        self._smoother = _OneState(KeyframeState(0, sample.stamp_ns, np.eye(4), np.zeros(3), ImuBias.zero()))
        self.stats.scans += 1

    def latest_state(self) -> KeyframeState | None:
        return None if self._smoother is None else self._smoother.state(self._k)

    def latest_pose(self, propagate: bool = True) -> tuple[int, np.ndarray, np.ndarray]:
        return self.last_ns, np.eye(4), np.zeros(3)

    def T_ENU_L(self) -> None:
        return None


def make_node(**overrides: Any) -> tuple[LiveNode, FakeBackend, list[ScriptedEstimator]]:
    backend = FakeBackend()
    made: list[ScriptedEstimator] = []

    def factory(config: EstimatorConfig, ex: Extrinsics) -> Estimator:
        made.append(ScriptedEstimator(config, ex))
        return cast(Estimator, made[-1])

    flat = {"mission.mission": "square-ccw", "timeouts.imu_s": 0.2, "timeouts.pose_s": 0.3, **overrides}
    node = LiveNode(backend, params_from_mapping(flat, "test"), factory)
    node.start()
    return node, backend, made


def feed_imu(node: LiveNode, backend: FakeBackend, n: int, t0_ns: int = 10**18) -> None:
    for k in range(n):
        sample = ImuSample(t0_ns + k * 5_000_000, (0.0, 0.0, 0.01), (0.0, 0.0, 9.81))
        backend.deliver("/imu/data", imu_to_msg(sample, "imu_link", backend.store))


def wait(done: Callable[[], bool], timeout_s: float = 2.0) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline and not done():
        time.sleep(0.005)
    return done()


def start_mission(node: LiveNode, backend: FakeBackend) -> None:
    backend.deliver("/mission/start", backend.store.types["std_msgs/msg/Empty"](structure_needs_at_least_one_member=0))
    # The IMU-rate path steps the controller once the estimator's thread has handed it a state: keep the IMU coming.
    for k in range(400):
        feed_imu(node, backend, 1, t0_ns=10**18 + k * 5_000_000)
        if node.thrust.state == "armed" and len(backend.sent["/thrust_command"]) > 0:
            return
        time.sleep(0.005)
    raise AssertionError(f"no mission step: {node.mission.status}")


def test_estimator_failure_puts_the_thrusters_to_neutral() -> None:
    node, backend, made = make_node()
    try:
        start_mission(node, backend)
        made[0].fail = True
        feed_imu(node, backend, 1, t0_ns=11 * 10**17)
        assert wait(lambda: node.thrust.state == "neutral")
        assert "estimator failure" in node.thrust.reason and not node.mission.active
        assert list(backend.sent["/thrust_command"][-1].data) == [0.0] * 4
        node.publish_diagnostics()
        status = {s.name: s for s in backend.sent["/diagnostics"][-1].status}["pierlio: estimator"]
        assert status.level == 2 and "indeterminant" in status.message
    finally:
        node.close()


@pytest.mark.parametrize("fault", ["imu lost", "pose stale"])
def test_guard_neutral_on_sensor_loss_or_stale_pose(fault: str) -> None:
    node, backend, _ = make_node(**({"timeouts.imu_s": 5.0} if fault == "pose stale" else {}))
    try:
        start_mission(node, backend)
        node.guard()
        assert node.thrust.state == "armed"  # all fresh: the guard lets it run
        time.sleep(0.35)  # no IMU: the sensor (0.2 s) or the pose (0.3 s) times out
        node.guard()
        assert node.thrust.state == "neutral"
        assert node.thrust.reason == ("sensor lost: imu" if fault == "imu lost" else "pose older than 0.3 s")
    finally:
        node.close()


def test_malformed_messages_are_counted_and_dropped() -> None:
    node, backend, made = make_node()
    try:
        bad = imu_to_msg(ImuSample(1, (float("nan"), 0.0, 0.0), (0.0, 0.0, 9.8)), "imu_link", backend.store)
        backend.deliver("/imu/data", bad)
        backend.deliver("/imu/data", backend.store.types["std_msgs/msg/String"](data="not an imu"))
        feed_imu(node, backend, 3)
        assert wait(lambda: made[0].last_ns == 10**18 + 2 * 5_000_000)
        imu = node.health.inputs["imu"]
        assert (imu.received, imu.malformed) == (3, 2)
    finally:
        node.close()


def test_estop_topic_latches_neutral_and_refuses_a_new_mission() -> None:
    node, backend, _ = make_node()
    try:
        start_mission(node, backend)
        backend.deliver("/estop", backend.store.types["std_msgs/msg/Bool"](data=True))
        assert node.thrust.state == "estopped" and not node.mission.active  # at once, in the callback
        start_mission_again = backend.store.types["std_msgs/msg/Empty"](structure_needs_at_least_one_member=0)
        backend.deliver("/mission/start", start_mission_again)
        for k in range(200):  # the start request is taken at the controller's next step on a fresh pose
            feed_imu(node, backend, 1, t0_ns=12 * 10**17 + k * 5_000_000)
            if "refused" in node.mission.status:
                break
            time.sleep(0.005)
        assert "refused" in node.mission.status
        assert node.thrust.state == "estopped"
    finally:
        node.close()


def test_live_command_refuses_a_bad_file_before_opening_any_participant(tmp_path: Path) -> None:
    from pierlio.app.live_cmd import BackendOption, live

    with pytest.raises(ConfigError, match="cannot read config"):
        live(tmp_path / "missing.yaml", BackendOption.dds)
    other = tmp_path / "other.yaml"
    other.write_text("someone_else:\n  ros__parameters: {}\n")
    with pytest.raises(ConfigError, match="no section for node /pierlio"):
        live(other, BackendOption.dds)
    typo = tmp_path / "typo.yaml"
    typo.write_text("pierlio:\n  ros__parameters:\n    timeouts: {imu: 0.2}\n")
    with pytest.raises(ConfigError, match=r"unknown key 'timeouts.imu'"):
        live(typo, BackendOption.dds)
