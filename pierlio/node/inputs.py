"""The ROS input path: sensor topics (as other drivers publish them) turned into measurements.

Each callback converts one message and hands the measurement to the node's queue; it never runs the
estimator, so the subscriptions are drained promptly while a scan is being registered. A message that
deserializes but does not convert (a NaN reading, an impossible status, a cloud without x/y/z) is counted as
malformed on its input and dropped; one bad publisher must never stop the node.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

from pierlio.core.errors import PierlioError
from pierlio.drivers.types import GnssFix, ImuSample, PointCloud
from pierlio.node.health import Health, InputStatus
from pierlio.node.params import NodeParams
from pierlio.recordings.convert import gnss_from_msg, imu_from_msg, packets_from_msg
from pierlio.recordings.pointcloud2 import cloud_from_msg
from pierlio.recordings.sweeps import SweepDecoder
from pierlio.recordings.tf import StampedTransform, tf_from_msg
from pierlio.recordings.typestore import IMU, NAVSATFIX, POINTCLOUD2, TF_MESSAGE, VELODYNE_SCAN
from pierlio.ros.interface import (
    TF_STATIC_LISTENER_QOS,
    TF_STATIC_TOPIC,
    Backend,
    QosProfile,
    Reliability,
    Subscription,
)

Measurement = ImuSample | PointCloud | GnssFix | list[StampedTransform]
Sink = Callable[[str, Measurement], None]
# Exceptions a converter raises on a message with the right type but wrong content.
_BAD_CONTENT = (PierlioError, ValueError, TypeError, AttributeError, IndexError, KeyError, OverflowError)


def sensor_qos(depth: int) -> QosProfile:
    """Best effort (matches reliable and best-effort publishers) with a deep history: a burst that arrives
    while the spinner is busy is kept, not overwritten as sensor-data QoS (depth 5) would."""
    from pierlio.ros.interface import Durability

    return QosProfile(Reliability.BEST_EFFORT, Durability.VOLATILE, depth)


def _check_imu(sample: ImuSample) -> ImuSample:
    values = (*sample.angular_velocity_rad_s, *sample.linear_acceleration_m_s2)
    if not all(math.isfinite(v) for v in values):
        raise ValueError("IMU reading is not finite")
    return sample


def _check_fix(fix: GnssFix) -> GnssFix:
    # A NO_FIX message may carry NaN positions (and is then only a sign of life); any other must be finite.
    if fix.quality.value > 0 and not all(math.isfinite(v) for v in (fix.lat_deg, fix.lon_deg, fix.height_m)):
        raise ValueError("fix position is not finite")
    return fix


class RosInputs:
    """Subscribes the sensor topics of ``params`` on ``backend``; measurements go to ``sink``."""

    def __init__(self, backend: Backend, params: NodeParams, sink: Sink, health: Health) -> None:
        self._sink = sink
        self._params = params
        t, timeouts = params.topics, params.timeouts
        qos = sensor_qos(params.sensor_queue_depth)
        self.imu = health.add("imu", timeouts.imu_s, required=True)
        self.lidar = health.add("lidar", timeouts.lidar_s, required=True)
        self.gnss = health.add("gnss", timeouts.gnss_s, required=False)
        self._decoder = SweepDecoder()
        self.subscriptions: dict[str, Subscription] = {}
        self.subscriptions["imu"] = backend.subscription(t.imu, IMU, qos, self._on_imu)
        self.subscriptions["gnss"] = backend.subscription(t.gnss, NAVSATFIX, qos, self._on_gnss)
        if params.lidar == "points":
            self.subscriptions["lidar"] = backend.subscription(t.points, POINTCLOUD2, qos, self._on_points)
        else:
            self.subscriptions["lidar"] = backend.subscription(t.packets, VELODYNE_SCAN, qos, self._on_packets)
        if params.extrinsics.from_tf_static:
            self.subscriptions["tf_static"] = backend.subscription(
                TF_STATIC_TOPIC, TF_MESSAGE, TF_STATIC_LISTENER_QOS, self._on_tf_static
            )

    def transport_malformed(self) -> dict[str, int]:
        """Messages the backend could not even deserialize, per input (counted by the backend)."""
        return {name: sub.malformed for name, sub in self.subscriptions.items()}

    def _convert(self, status: InputStatus, kind: str, convert: Callable[[], Measurement | None]) -> None:
        try:
            record = convert()
        except _BAD_CONTENT as err:
            status.bad(f"{type(err).__name__}: {err}")
            return
        status.seen()
        if record is not None:
            self._sink(kind, record)

    def _on_imu(self, msg: Any) -> None:
        self._convert(self.imu, "imu", lambda: _check_imu(imu_from_msg(msg)))

    def _on_gnss(self, msg: Any) -> None:
        self._convert(self.gnss, "gnss", lambda: _check_fix(gnss_from_msg(msg)))

    def _on_points(self, msg: Any) -> None:
        def convert() -> PointCloud:
            read = cloud_from_msg(msg)
            cloud: PointCloud = read.cloud
            if len(cloud) and not np.all(np.isfinite(cloud.xyz_m)):
                raise ValueError("cloud holds non-finite points after decoding")
            return cloud

        self._convert(self.lidar, "scan", convert)

    def _on_packets(self, msg: Any) -> None:
        clouds: list[PointCloud] = []

        def convert() -> None:
            raw, stamps = packets_from_msg(msg)
            before = sum(self._decoder.skipped.values())
            clouds.extend(self._decoder.push(raw, stamps))
            skipped = sum(self._decoder.skipped.values()) - before
            if skipped:
                self.lidar.error(f"{skipped} packets skipped ({dict(self._decoder.skipped)})")
            self.lidar.extra["packets"] = self._decoder.packets

        self._convert(self.lidar, "scan", convert)
        for cloud in clouds:
            self._sink("scan", cloud)

    def _on_tf_static(self, msg: Any) -> None:
        try:
            transforms = tf_from_msg(msg)
        except _BAD_CONTENT:
            return  # not a sensor input: a bad /tf_static leaves the extrinsics unknown, which is reported
        self._sink("tf", transforms)
