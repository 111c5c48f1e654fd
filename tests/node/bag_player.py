"""A bag's sensor topics published in real time from a thread of the test, with the IMU switchable off
(a sensor that stops publishing) and the elapsed bag time visible to the test."""

from __future__ import annotations

import threading
import time
from pathlib import Path

from pierlio.core.errors import TransportError
from pierlio.recordings.source import open_storage
from pierlio.ros.interface import Backend, natural_qos

TOPICS = {
    "/imu/data": "sensor_msgs/msg/Imu",
    "/gnss/fix": "sensor_msgs/msg/NavSatFix",
    "/velodyne_points": "sensor_msgs/msg/PointCloud2",
    "/tf_static": "tf2_msgs/msg/TFMessage",
}


class BagPlayer:
    def __init__(self, backend: Backend, bag: Path) -> None:
        self.publishers = {t: backend.publisher(t, m, natural_qos(t, m, "publisher")) for t, m in TOPICS.items()}
        self.bag = bag
        self.imu_on = threading.Event()
        self.imu_on.set()
        self.elapsed_s = 0.0
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)

    def start(self) -> None:
        self.thread.start()

    def close(self) -> None:
        self.stop.set()
        self.thread.join(5.0)

    def _run(self) -> None:
        storage = open_storage(self.bag)
        try:
            first = None
            start = time.monotonic()
            for raw in storage.messages(list(TOPICS)):
                first = raw.log_ns if first is None else first
                self.elapsed_s = (raw.log_ns - first) / 1e9
                delay = start + self.elapsed_s - time.monotonic()
                if delay > 0 and self.stop.wait(delay):
                    return
                if raw.topic == "/imu/data" and not self.imu_on.is_set():
                    continue
                try:
                    self.publishers[raw.topic].publish_serialized(raw.data)
                except TransportError:
                    return  # the test's node went away (a failed assertion): nothing more to play to
        finally:
            storage.close()
