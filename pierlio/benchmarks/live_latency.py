"""Latency and load of `pierlio live` over a replay: IMU message in -> /odometry/imu out, CPU, queue depth.

``python -m pierlio.benchmarks.live_latency BAG [--rate X]`` (inside scripts/netns-run: it opens DDS
participants) starts the node as a process of its own (DDS backend, extrinsics from the bag's /tf_static),
replays BAG to it from a third process (``pierlio replay``: serializing a sweep in this process would hold the
GIL while the probe stamps arrivals, and count as the node's latency), and listens to both /imu/data and
/odometry/imu. The latency of one
sample is the arrival of its odometry (matched by header stamp: /odometry/imu carries the IMU sample's
stamp) minus the arrival of the IMU message itself, both on this process's clock; the transport there and
back is included. CPU is the node process's user+system time over the replay's wall time (/proc). The queue
depth is what the node's diagnostics report once a second; a growing backlog shows as a rising trend.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from pierlio.recordings.convert import stamp_to_ns
from pierlio.recordings.typestore import IMU, ODOMETRY
from pierlio.ros.interface import DEFAULT_QOS, natural_qos

REPLAYED = ["/imu/data", "/gnss/fix", "/velodyne_points", "/tf_static"]
_CLK_TCK = os.sysconf("SC_CLK_TCK")


@dataclass
class LatencyReport:
    imu_messages: int
    odometry_messages: int
    matched: int
    latency_p50_ms: float
    latency_p99_ms: float
    latency_max_ms: float
    cpu_percent: float  # of one core
    replay_wall_s: float
    queue_depth_samples: list[int]
    queue_depth_max: int
    queue_depth_first_third_mean: float
    queue_depth_last_third_mean: float


def cpu_seconds(pid: int) -> float:
    """User + system CPU time of a process (and its reaped children) from /proc/PID/stat."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    utime, stime = int(fields[11]), int(fields[12])
    return (utime + stime) / _CLK_TCK


_CLI = [sys.executable, "-c", "from pierlio.app.cli import main; main()"]


def _start_node(config: Path) -> subprocess.Popen[str]:
    proc = subprocess.Popen([*_CLI, "live", "--config", str(config), "--backend", "dds"], stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)  # fmt: skip
    assert proc.stdout is not None
    for line in proc.stdout:
        if "pierlio live: running" in line:
            threading.Thread(target=lambda: [None for _ in proc.stdout or []], daemon=True).start()
            return proc
    raise RuntimeError(f"pierlio live did not start (exit {proc.wait()})")


def _arrivals(into: dict[int, int]) -> Callable[[Any], None]:
    """A callback keeping the first arrival (monotonic ns) of each header stamp."""

    def keep(msg: Any) -> None:
        into.setdefault(stamp_to_ns(msg.header.stamp), time.monotonic_ns())

    return keep


def measure(bag: Path, rate: float = 1.0) -> LatencyReport:
    from pierlio.ros.dds_backend import DdsBackend

    imu_rx: dict[int, int] = {}
    odom_rx: dict[int, int] = {}
    depths: list[int] = []

    def on_diag(msg: Any) -> None:
        for status in msg.status:
            for kv in status.values:
                if kv.key == "queue_depth":
                    depths.append(int(kv.value))

    with tempfile.TemporaryDirectory() as tmp, DdsBackend("latency_probe") as probe:
        config = Path(tmp) / "live.yaml"
        config.write_text(yaml.safe_dump({"pierlio": {"ros__parameters": {"extrinsics": {"from_tf_static": True}}}}))
        probe.subscription("/imu/data", IMU, natural_qos("/imu/data", IMU, "subscriber"), _arrivals(imu_rx))
        probe.subscription("/odometry/imu", ODOMETRY, DEFAULT_QOS, _arrivals(odom_rx))
        probe.subscription("/diagnostics", "diagnostic_msgs/msg/DiagnosticArray", DEFAULT_QOS, on_diag)
        node = _start_node(config)
        player: subprocess.Popen[bytes] | None = None
        try:
            cpu0, wall0 = cpu_seconds(node.pid), time.monotonic()
            topics = [a for t in REPLAYED for a in ("--topic", t)]
            log = Path(tmp) / "replay.log"
            with log.open("w") as out:
                player = subprocess.Popen([*_CLI, "replay", str(bag), "--rate", str(rate), *topics], stdout=out,
                                          stderr=subprocess.STDOUT)  # fmt: skip
                while player.poll() is None:
                    probe.spin_once(0.02)
            if player.returncode != 0:
                raise RuntimeError(f"pierlio replay failed: {log.read_text()[-500:]}")
            # The player's start-up is not replay time: the wall time is the span of the IMU's arrivals.
            wall = (max(imu_rx.values()) - min(imu_rx.values())) / 1e9 if imu_rx else time.monotonic() - wall0
            cpu = cpu_seconds(node.pid) - cpu0
            end = time.monotonic() + 1.0
            while time.monotonic() < end:
                probe.spin_once(0.02)
        finally:
            if player is not None and player.poll() is None:
                player.terminate()
                player.wait(15)
            node.terminate()
            node.wait(15)
    return _report(imu_rx, odom_rx, depths, cpu, wall)


def _report(imu_rx: dict[int, int], odom_rx: dict[int, int], depths: list[int], cpu: float,
            wall: float) -> LatencyReport:  # fmt: skip
    common = sorted(set(imu_rx) & set(odom_rx))
    lat_ms = np.array([(odom_rx[s] - imu_rx[s]) / 1e6 for s in common]) if common else np.zeros(1)
    third = max(len(depths) // 3, 1)
    return LatencyReport(
        imu_messages=len(imu_rx), odometry_messages=len(odom_rx), matched=len(common),
        latency_p50_ms=float(np.percentile(lat_ms, 50)), latency_p99_ms=float(np.percentile(lat_ms, 99)),
        latency_max_ms=float(lat_ms.max()), cpu_percent=100.0 * cpu / max(wall, 1e-9), replay_wall_s=wall,
        queue_depth_samples=depths, queue_depth_max=max(depths, default=0),
        queue_depth_first_third_mean=float(np.mean(depths[:third])) if depths else 0.0,
        queue_depth_last_third_mean=float(np.mean(depths[-third:])) if depths else 0.0,
    )  # fmt: skip


def main(argv: list[str]) -> int:
    if not argv or argv[0] in ("-h", "--help"):
        print("usage: python -m pierlio.benchmarks.live_latency BAG [--rate X]  (inside scripts/netns-run)")
        return 0 if argv else 2
    rate = float(argv[argv.index("--rate") + 1]) if "--rate" in argv else 1.0
    report = measure(Path(argv[0]), rate)
    print(json.dumps({k: v for k, v in asdict(report).items() if k != "queue_depth_samples"}, indent=2))
    print("queue depth per second:", report.queue_depth_samples)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
