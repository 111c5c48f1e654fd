"""End to end in the private namespace: `pierlio replay` of a simulated under-pier bag drives `pierlio live`
(DDS backend, a process of its own), and this test, a third participant, records /odometry. The ATE of
what it received against the bag's truth is compared with `run_estimator` offline on the same bag."""

from __future__ import annotations

import subprocess
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from pierlio.benchmarks.ate import ate
from pierlio.recordings.convert import odometry_from_msg
from pierlio.recordings.tf import odometry_pose
from pierlio.recordings.typestore import ODOMETRY
from pierlio.ros.interface import DEFAULT_QOS
from tests.node.live_helpers import CLI, REPO, LiveProcess, write_params

pytestmark = pytest.mark.netns
REPLAYED = ["/imu/data", "/gnss/fix", "/velodyne_points", "/tf_static"]
# Measured: offline 0.033 m, live 0.04-0.06 m on this bag (the live odometry is the causal estimate at
# each scan; offline reports the final smoothed trajectory).
ATE_BOUND_M = 0.25
Trajectory = tuple[np.ndarray, np.ndarray]


def poses_of(messages: list[Any]) -> tuple[np.ndarray, np.ndarray]:
    samples = [odometry_from_msg(m) for m in messages]
    return np.array([s.stamp_ns for s in samples], dtype=np.int64), np.array([odometry_pose(s) for s in samples])


def _queue_depth(diagnostic: Any) -> int | None:
    for status in diagnostic.status:
        if status.name == "pierlio: estimator":
            return int({kv.key: kv.value for kv in status.values}["queue_depth"])
    return None


def wait_for_backlog(recorder: Any, received: list[Any], diagnostics: list[Any], deadline_s: float = 60.0) -> None:
    """Spin until the node has worked off what the player sent: its queue reported empty and no odometry for a
    second. A loaded machine lags the node by seconds (it queues, it does not drop), so a fixed wait would stop
    it with scans still queued; at least 1.5 s, so that the sensors are reported lost."""
    start = time.monotonic()
    seen, quiet_since = len(diagnostics), time.monotonic()
    while time.monotonic() - start < deadline_s:
        count = len(received)
        recorder.spin_once(0.05)
        if len(received) != count:
            quiet_since = time.monotonic()
        drained = any(_queue_depth(d) == 0 for d in diagnostics[seen:])
        now = time.monotonic()
        if drained and now - quiet_since > 1.0 and now - start > 1.5:
            return
    raise AssertionError(f"the live node did not work off its queue within {deadline_s:g} s")


def test_replay_drives_live_node_odometry_matches_offline(
    pier_bag: Path, pier_offline: Trajectory, pier_truth: Trajectory, tmp_path: Path
) -> None:
    from pierlio.ros.dds_backend import DdsBackend

    config = write_params(tmp_path / "live.yaml", {"extrinsics": {"from_tf_static": True}})
    received: list[Any] = []
    diagnostics: list[Any] = []
    with DdsBackend("recorder") as recorder:
        recorder.subscription("/odometry", ODOMETRY, DEFAULT_QOS, received.append)
        recorder.subscription("/diagnostics", "diagnostic_msgs/msg/DiagnosticArray", DEFAULT_QOS, diagnostics.append)
        node = LiveProcess(config)
        try:
            node.wait_running()
            topics = [a for t in REPLAYED for a in ("--topic", t)]
            player = subprocess.Popen([*CLI, "replay", str(pier_bag), *topics], cwd=REPO, stdout=subprocess.PIPE,
                                      stderr=subprocess.STDOUT, text=True)  # fmt: skip
            while player.poll() is None:
                recorder.spin_once(0.05)
            during = len(diagnostics)
            wait_for_backlog(recorder, received, diagnostics)
            assert player.returncode == 0, player.communicate()[0]
        finally:
            code = node.stop()
    assert code == 0, node.output()
    assert "thrusters neutral" in node.output()

    t_live, T_live = poses_of(received)
    live_ate = ate(t_live, T_live, *pier_truth, "first-pose")
    offline_ate = ate(*pier_offline, *pier_truth, "first-pose")
    print(f"\n/odometry received: {len(received)} poses (offline: {len(pier_offline[0])} states)")
    print(f"ATE first-pose: live {live_ate.rmse_m:.4f} m, offline {offline_ate.rmse_m:.4f} m "
          f"(path {offline_ate.path_length_m:.1f} m)")  # fmt: skip
    assert len(received) >= 0.9 * len(pier_offline[0])  # every scan after initialization, none lost
    assert np.all(np.diff(t_live) > 0)
    assert offline_ate.rmse_m < ATE_BOUND_M
    assert live_ate.rmse_m < ATE_BOUND_M
    # While the bag played the diagnostics said the estimator was tracking and the IMU input was fine;
    # once it had ended they said the sensors were lost.
    # (Judged halfway through: the last report before the player exits can fall after the bag's IMU ended,
    # while the player still waits for its last messages to be acknowledged.)
    names = {s.name: s for s in diagnostics[during // 2].status}
    assert names["pierlio: estimator"].message in ("tracking", "tracking; the last scan was degenerate")
    values = {kv.key: kv.value for kv in names["pierlio: input imu"].values}
    assert int(values["received"]) > 1000 and values["malformed"] == "0"
    last = {s.name: s for s in diagnostics[-1].status}
    assert int({kv.key: kv.value for kv in last["pierlio: input imu"].values}["received"]) > 4000
    assert last["pierlio: estimator"].message == "cannot estimate: imu, lidar lost"
    assert last["pierlio: input imu"].level == 2 and "silent for" in last["pierlio: input imu"].message
