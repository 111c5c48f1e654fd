"""Mission and faults against `pierlio live` in a process of its own, its thrusters the reference firmware
on a pseudo-terminal: a mission started by topic commands the ESCs, a stop disarms them, an e-stop latches
neutral at once, malformed messages are counted and dropped, an IMU that stops is reported, and SIGTERM
exits 0 with the outputs at neutral."""

from __future__ import annotations

import os
import signal
import time
import tty
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from pierlio.drivers.thrusters.emulator import EmulatorThread
from pierlio.drivers.thrusters.protocol import LinkState
from pierlio.drivers.types import ImuSample
from pierlio.recordings.convert import imu_to_msg
from pierlio.recordings.typestore import IMU
from pierlio.ros.interface import DEFAULT_QOS
from tests.node.bag_player import BagPlayer
from tests.node.live_helpers import LiveProcess, write_params

pytestmark = pytest.mark.netns
NEUTRAL = (1500, 1500, 1500, 1500)
DIAG = "diagnostic_msgs/msg/DiagnosticArray"


def statuses(array: Any) -> dict[str, dict[str, str]]:
    return {s.name: {"level": str(s.level), "message": s.message, **{kv.key: kv.value for kv in s.values}}
            for s in array.status}  # fmt: skip


def test_mission_stop_estop_faults_and_sigterm(pier_bag: Path, tmp_path: Path) -> None:
    from pierlio.ros.dds_backend import DdsBackend

    master, slave = os.openpty()
    tty.setraw(slave)
    emulator = EmulatorThread(master)
    emulator.start()
    params = {"extrinsics": {"from_tf_static": True}, "mission": {"mission": "square-ccw"},
              "thrusters": {"device": os.ttyname(slave)}}  # fmt: skip
    diagnostics: list[Any] = []
    node: LiveProcess | None = None
    try:
        with DdsBackend("operator") as op:
            op.subscription("/diagnostics", DIAG, DEFAULT_QOS, diagnostics.append)
            start = op.publisher("/mission/start", "std_msgs/msg/Empty", DEFAULT_QOS)
            stop = op.publisher("/mission/stop", "std_msgs/msg/Empty", DEFAULT_QOS)
            estop = op.publisher("/estop", "std_msgs/msg/Bool", DEFAULT_QOS)
            empty = op.store.types["std_msgs/msg/Empty"](structure_needs_at_least_one_member=0)
            player = BagPlayer(op, pier_bag)
            node = LiveProcess(write_params(tmp_path / "mission.yaml", params))
            node.wait_running()
            player.start()

            def spin_until(done: Callable[[], bool], timeout_s: float) -> bool:
                deadline = time.monotonic() + timeout_s
                while time.monotonic() < deadline and not done():
                    op.spin_once(0.02)
                return done()

            def state() -> LinkState:
                return emulator.firmware.state

            assert spin_until(
                lambda: bool(diagnostics) and statuses(diagnostics[-1])["pierlio: estimator"]["initialized"] == "True",
                15.0,
            )
            # Malformed: an Imu whose frame id is not UTF-8 (DDS carries it, ROS cannot read it), and an Imu
            # whose reading is NaN.
            imu_pub = player.publishers["/imu/data"]
            good = imu_to_msg(ImuSample(1, (0.0, 0.0, 0.0), (0.0, 0.0, 9.8)), "imu_link", op.store)
            imu_pub.publish_serialized(
                bytes(op.store.serialize_cdr(good, IMU)).replace(b"imu_link", b"\xff\xfe\xfd\xfc" * 2)
            )
            nan = ImuSample(1, (float("nan"), 0.0, 0.0), (0.0, 0.0, 9.8))
            imu_pub.publish(imu_to_msg(nan, "imu_link", op.store))

            # A mission started by topic arms the firmware and its commands move the ESC outputs.
            start.publish(empty)
            assert spin_until(lambda: state() == LinkState.ARMED and emulator.firmware.pwm_out_us != NEUTRAL, 3.0)
            spin_until(lambda: False, 1.0)
            moved = {pwm for _, s, pwm in emulator.history if s == LinkState.ARMED and pwm != NEUTRAL}
            assert len(moved) > 5  # a stream of commands, not one
            stop.publish(empty)
            assert spin_until(lambda: state() == LinkState.DISARMED, 1.0)
            assert emulator.firmware.pwm_out_us == NEUTRAL

            # Again, then the e-stop: neutral within a few telemetry periods, and it stays latched.
            start.publish(empty)
            assert spin_until(lambda: state() == LinkState.ARMED, 3.0)
            sent = time.monotonic()
            estop.publish(op.store.types["std_msgs/msg/Bool"](data=True))
            assert spin_until(lambda: state() == LinkState.ESTOPPED, 1.0)
            estop_latency_s = time.monotonic() - sent
            assert emulator.firmware.pwm_out_us == NEUTRAL
            start.publish(empty)
            spin_until(lambda: False, 0.5)
            assert state() == LinkState.ESTOPPED

            # The IMU stops publishing: the diagnostics say so.
            player.imu_on.clear()
            lost = lambda: statuses(diagnostics[-1])["pierlio: input imu"]["level"] == "2"  # noqa: E731
            assert spin_until(lost, 4.0)
            report = statuses(diagnostics[-1])
            assert "silent for" in report["pierlio: input imu"]["message"]
            assert report["pierlio: estimator"]["message"] == "cannot estimate: imu lost"
            assert report["pierlio: input imu"]["malformed_transport"] == "1"
            assert report["pierlio: input imu"]["malformed_content"] == "1"
            assert report["pierlio: thrusters"]["state"] == "estopped"
            player.close()
        code = node.stop(signal.SIGTERM)
        node = None
    finally:
        if node is not None:
            node.stop(signal.SIGKILL)
        emulator.stop()
        os.close(master)
        os.close(slave)
    print(f"\ne-stop topic -> firmware ESTOPPED in {1e3 * estop_latency_s:.0f} ms")
    assert code == 0
    assert emulator.firmware.pwm_out_us == NEUTRAL
    assert np.all([pwm == NEUTRAL for _, s, pwm in emulator.history if s != LinkState.ARMED])
