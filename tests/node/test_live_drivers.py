"""The drivers' path live: the bag's VLP-16 packets over UDP to the node's port on 127.0.0.1, its IMU as
MIP and its GNSS as UBX over pseudo-terminals; the node's /odometry matches the truth about as well as the
estimator offline on the same bag (the device clocks are mapped to the host's by the node)."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from pierlio.benchmarks.ate import ate
from pierlio.lio.run import extrinsics_from_recording
from pierlio.recordings.source import open_recording
from pierlio.recordings.typestore import ODOMETRY
from pierlio.ros.interface import DEFAULT_QOS
from tests.node.live_helpers import LiveProcess, write_params
from tests.node.sensor_feed import Pty, SensorFeeder, free_udp_port, schedule
from tests.node.test_live_replay import ATE_BOUND_M, Trajectory, poses_of

pytestmark = pytest.mark.netns
FEED_S = 16.0  # seconds of the bag fed (init takes ~3 s): keeps the test short


def xyz_rpy(T: np.ndarray) -> list[float]:
    yaw, pitch, roll = Rotation.from_matrix(T[:3, :3]).as_euler("ZYX")
    return [float(v) for v in (*T[:3, 3], roll, pitch, yaw)]


def drivers_params(bag: Path, udp_port: int, imu: Pty, gnss: Pty) -> dict[str, Any]:
    with open_recording(bag) as recording:
        ex = extrinsics_from_recording(recording)
    antenna = [float(v) for v in ex.p_B_antenna] + [0.0, 0.0, 0.0]
    return {
        "input": "drivers",
        "drivers": {"vlp16_port": udp_port, "imu_device": imu.path, "imu_configure": False,
                    "gnss_device": gnss.path, "gnss_configure": False},
        "extrinsics": {"lidar": xyz_rpy(ex.T_B_lidar), "imu": xyz_rpy(ex.T_B_imu), "gnss": antenna},
    }  # fmt: skip


def test_drivers_path_gives_the_same_odometry(
    pier_bag: Path, pier_offline: Trajectory, pier_truth: Trajectory, tmp_path: Path
) -> None:
    from pierlio.ros.dds_backend import DdsBackend

    imu, gnss, port = Pty(), Pty(), free_udp_port()
    config = write_params(tmp_path / "drivers.yaml", drivers_params(pier_bag, port, imu, gnss))
    feeder = SensorFeeder(schedule(pier_bag, FEED_S), port, imu, gnss)
    received: list[Any] = []
    diagnostics: list[Any] = []
    try:
        with DdsBackend("recorder") as recorder:
            recorder.subscription("/odometry", ODOMETRY, DEFAULT_QOS, received.append)
            recorder.subscription("/diagnostics", "diagnostic_msgs/msg/DiagnosticArray", DEFAULT_QOS,
                                  diagnostics.append)  # fmt: skip
            node = LiveProcess(config)
            try:
                node.wait_running()
                time.sleep(0.5)  # the driver threads open their ports
                feeder.start()
                while feeder._thread.is_alive():
                    recorder.spin_once(0.05)
                during = len(diagnostics)
                end = time.monotonic() + 1.0
                while time.monotonic() < end:
                    recorder.spin_once(0.05)
            finally:
                feeder.stop()
                code = node.stop()
    finally:
        imu.close()
        gnss.close()
    assert code == 0, node.output()
    t_host, T_live = poses_of(received)
    t_live = t_host - feeder.host_minus_stamp_ns  # back on the bag's clock (to within the transport latency)
    live_ate = ate(t_live, T_live, *pier_truth, "first-pose")
    # Offline over the same span (the feed is the bag's first FEED_S seconds).
    t_off, T_off = pier_offline
    span = t_off <= t_live[-1]
    offline_ate = ate(t_off[span], T_off[span], *pier_truth, "first-pose")
    print(f"\ndrivers' path: {len(received)} poses from {feeder.sent}; ATE first-pose {live_ate.rmse_m:.4f} m "
          f"(offline {offline_ate.rmse_m:.4f} m)")  # fmt: skip
    assert len(received) >= 0.85 * span.sum()
    assert live_ate.rmse_m < ATE_BOUND_M
    assert abs(live_ate.rmse_m - offline_ate.rmse_m) < 0.1
    names = {s.name: s for s in diagnostics[during - 1].status}
    inputs = {n: {kv.key: kv.value for kv in names[f"pierlio: input {n}"].values} for n in ("lidar", "imu", "gnss")}
    print({n: {k: v[k] for k in ("received", "malformed")} for n, v in inputs.items()})
    assert int(inputs["lidar"]["packets"]) > 0.9 * feeder.sent["udp"]
    assert int(inputs["imu"]["received"]) > 0.95 * feeder.sent["imu"]
    assert int(inputs["gnss"]["received"]) > 0.8 * feeder.sent["gnss"]
    assert inputs["imu"]["checksum_errors"] == "0"
