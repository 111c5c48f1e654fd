"""`pierlio replay`: a small bag written with BagWriter is replayed on ROS 2 and a subscriber gets every
message in order with the recorded timing; bad bags and options fail with one clear error, before any
DDS participant exists (those tests need no network)."""

from __future__ import annotations

import math
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from pierlio.app.replay_cmd import replay, replay_bag
from pierlio.core.errors import ConfigError, RecordingError
from pierlio.drivers.types import FixQuality
from pierlio.recordings import BagWriter
from pierlio.recordings.source import open_storage
from pierlio.recordings.typestore import IMU, NAVSATFIX
from pierlio.ros.interface import DEFAULT_QOS, natural_qos
from tests.recordings import samples
from tests.ros.dds_helpers import spin_until

REPO = Path(__file__).resolve().parents[2]
DURATION_NS = 1_500_000_000
SENSOR_TOPICS = ("/imu/data", "/gnss/fix", "/velodyne_points", "/velodyne_packets", "/tf_static")


def _write_bag(path: Path) -> Path:
    """IMU 100 Hz, GNSS 5 Hz, clouds and packet scans 10 Hz, /tf_static once; truth and a string ride along
    and are not sensor topics. Log times are the stamps plus a small, varying transport delay."""
    rng = np.random.default_rng(5)
    t0 = samples.T0_NS
    with BagWriter(path) as bag:
        bag.write_tf_static(t0, [("base_link", "velodyne", np.eye(4))])
        bag.write_string("/sim/scenario", t0, '{"name": "test"}')
        for k in range(0, DURATION_NS, 10_000_000):
            stamp = t0 + k
            log = stamp + int(rng.integers(100_000, 900_000))
            bag.write_imu("/imu/data", log, samples.imu(rng, stamp, with_orientation=False), "imu_link")
            if k % 200_000_000 == 0:
                bag.write_gnss("/gnss/fix", log + 1, samples.fix(stamp, FixQuality.RTK_FIXED, 0.02), "gnss_link")
                bag.write_odometry("/ground_truth/odom", log + 2, samples.odometry(rng, stamp))
            if k % 100_000_000 == 0:
                bag.write_points("/velodyne_points", log + 3, samples.cloud(rng, stamp, 200), "velodyne")
                packets = rng.integers(0, 256, (76, 1206), dtype=np.uint8)
                bag.write_packets("/velodyne_packets", log + 4, stamp, packets, stamp + np.arange(76), "velodyne")
    return path


@pytest.fixture
def bag(tmp_path: Path) -> Path:
    return _write_bag(tmp_path / "run")


def _recorded(bag: Path, topics: tuple[str, ...]) -> tuple[list[tuple[int, str, bytes]], dict[str, str]]:
    storage = open_storage(bag)
    try:
        types = {t: i.msgtype for t, i in storage.topics().items()}
        return [(m.log_ns, m.topic, bytes(m.data)) for m in storage.messages(topics)], types
    finally:
        storage.close()


# -- end to end -------------------------------------------------------------------------------------


@pytest.mark.netns
def test_replay_delivers_every_message_in_order_on_time(bag: Path) -> None:
    from pierlio.ros.dds_backend import DdsBackend
    from pierlio.ros.wire import pad4

    recorded, types = _recorded(bag, SENSOR_TOPICS)
    arrivals: list[tuple[float, str, bytes]] = []
    with DdsBackend("replay_listener") as node:
        for topic in (*SENSOR_TOPICS, "/ground_truth/odom", "/sim/scenario"):
            qos = natural_qos(topic, types[topic], "subscriber")

            def keep(data: Any, topic: str = topic) -> None:
                arrivals.append((time.monotonic(), topic, bytes(data)))

            node.subscription(topic, types[topic], qos, keep, raw=True)
        script = "import sys, pathlib; from pierlio.app.replay_cmd import replay; replay(pathlib.Path(sys.argv[1]))"
        command = [sys.executable, "-c", script, str(bag)]
        player = subprocess.Popen(command, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        try:
            # A deadline for the player to start (a fresh interpreter importing pierlio) and finish, not a
            # timing check (that is below): on a clean clone's CI run, with this VM at half speed (21.7 min
            # wall for 11.3 of CPU), 20 s was not enough once; alone the test takes 7 s.
            assert spin_until([node], lambda: len(arrivals) >= len(recorded), timeout_s=60.0)
            node.spin_once(0.3)  # anything extra (truth, scenario) would arrive now
            out, err = player.communicate(timeout=60)
        finally:
            if player.poll() is None:
                player.kill()
                player.wait()
    assert player.returncode == 0, err
    assert "/velodyne_packets" in out and "replayed (1 pass)" in out

    # Every message, in the bag's order on each topic, unchanged (payloads arrive padded to 4 bytes, as on any
    # rmw). Across topics DDS promises no order (separate writers; a loaded listener may take two readers'
    # samples in either order): that the whole stream keeps the bag's timing is the check below.
    for topic in SENSOR_TOPICS:
        got = [data for _, t, data in arrivals if t == topic]
        assert got == [pad4(data) for _, t, data in recorded if t == topic], topic
    assert len(arrivals) == len(recorded)

    # Timing: each arrival against its recorded log time, both from the first message; the jitter is that
    # error less its median (a constant offset, e.g. the first message's shorter path, is not jitter).
    wall = np.array([a[0] for a in arrivals]) - arrivals[0][0]
    log = np.array([r[0] for r in recorded], dtype=np.float64) - recorded[0][0]
    error_ms = 1e3 * (wall - log / 1e9)
    jitter_ms = np.abs(error_ms - np.median(error_ms))
    p50, p99, worst = (float(np.percentile(jitter_ms, q)) for q in (50, 99, 100))
    print(f"\nreplay of {len(error_ms)} messages: median offset {np.median(error_ms):.3f} ms, jitter p50 {p50:.3f} ms,")
    # The player's clock against the bag's: the drift over the recording from a line fitted to the error, so that
    # one late message (bounded by `worst`) is not taken for a wrong rate, as the last arrival's time alone was
    # (CI, VM loaded: the last message was the worst, 26.5 ms late, with no drift in the rest).
    slope_ms_per_s, _ = np.polyfit(log / 1e9, error_ms, 1)
    drift_ms = float(slope_ms_per_s * log[-1] / 1e9)
    print(f"p99 {p99:.3f} ms, max {worst:.3f} ms; span {wall[-1]:.4f} s for {log[-1] / 1e9:.4f} s recorded, "
          f"drift {drift_ms:.3f} ms")  # fmt: skip
    assert p99 < 15.0  # measured: 0.3-0.6 ms idle, 5 ms with both cores busy
    assert worst < 50.0
    assert abs(drift_ms) < 20.0


@pytest.mark.netns
def test_rate_topics_loop_and_stop(bag: Path) -> None:
    from pierlio.ros.dds_backend import DdsBackend

    recorded, _ = _recorded(bag, ("/imu/data",))
    per_pass = len(recorded)
    got: list[float] = []
    stop = threading.Event()
    with DdsBackend("replay_listener") as listener, DdsBackend("replayer") as player:
        listener.subscription("/imu/data", IMU, DEFAULT_QOS, lambda m: got.append(time.monotonic()))
        listener.subscription("/gnss/fix", NAVSATFIX, DEFAULT_QOS, lambda m: got.append(math.nan))
        result: dict[str, Any] = {}

        def play() -> None:
            result["stats"] = replay_bag(bag, rate=4.0, topics=["/imu/data"], loop=True, backend=player, stop=stop)

        thread = threading.Thread(target=play)
        thread.start()
        assert spin_until([listener], lambda: len(got) >= 2 * per_pass + 5, timeout_s=10.0)
        stop.set()
        thread.join(5.0)
        assert not thread.is_alive()
        assert player.ok()  # a caller's backend is left running
    stats = result["stats"]
    assert stats.passes >= 2 and stats.interrupted
    assert set(stats.counts) == {"/imu/data"}
    assert not any(math.isnan(t) for t in got)  # nothing on /gnss/fix: only the chosen topic
    first_pass_s = got[per_pass - 1] - got[0]
    recorded_s = (recorded[-1][0] - recorded[0][0]) / 1e9
    assert first_pass_s == pytest.approx(recorded_s / 4.0, abs=0.05)


# -- errors: one line, before any participant --------------------------------------------------------


def test_bad_inputs_are_one_clear_error(tmp_path: Path, bag: Path) -> None:
    with pytest.raises(RecordingError, match="no such file"):
        replay(tmp_path / "missing")
    (tmp_path / "empty").mkdir()
    with pytest.raises(RecordingError, match="not a rosbag2 folder"):
        replay(tmp_path / "empty")
    ros1 = tmp_path / "old.bag"
    ros1.write_bytes(b"#ROSBAG V2.0\n")
    with pytest.raises(RecordingError, match="rosbag2"):
        replay(ros1)
    with pytest.raises(RecordingError, match=r"no topic /nope \(the bag has: .*/imu/data"):
        replay(bag, topics=["/imu/data", "/nope"])
    for rate in (0.0, -1.0, float("nan")):
        with pytest.raises(ConfigError, match="--rate"):
            replay(bag, rate=rate)
    text_only = tmp_path / "text"
    with BagWriter(text_only) as writer:
        writer.write_string("/notes", 1, "hello")
    with pytest.raises(RecordingError, match="no sensor topics"):
        replay(text_only)
