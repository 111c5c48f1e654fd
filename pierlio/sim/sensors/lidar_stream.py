"""From the simulated packet stream to what a ROS driver records: one VelodyneScan per turn and its sweep.

Packets are grouped into a scan message at the turn's cut angle (as ros-drivers/velodyne does with
``cut_angle``), stamped with its last packet. The point clouds are the project's driver decoding those
same packets and cutting sweeps per point, so `/velodyne_points` is exactly what the driver would publish.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from pierlio.drivers.types import PointCloud
from pierlio.drivers.vlp16 import ScanAssembler, decode_packets
from pierlio.drivers.vlp16.packet import PACKET_DTYPE
from pierlio.sim.sensors.lidar import PacketBatch

POINTS_LATENCY_NS = 5_000_000  # the driver's decode and publish after the sweep's last packet


@dataclass(frozen=True)
class ScanMessage:
    """The packets of one turn, as a ``velodyne_msgs/VelodyneScan`` holds them."""

    stamp_ns: int  # header stamp: the last packet's
    raw: npt.NDArray[np.uint8]
    packet_stamps_ns: npt.NDArray[np.int64]


@dataclass(frozen=True)
class SweepMessage:
    """One decoded sweep and when the driver would publish it."""

    log_ns: int
    cloud: PointCloud


class LidarStream:
    """Feed packet batches in time order; collect finished scan messages and sweeps."""

    def __init__(self, cut_angle_deg: float = 0.0) -> None:
        self._cut_cdeg = round(cut_angle_deg * 100) % 36000
        self._assembler = ScanAssembler(cut_angle_deg)
        self._raw: list[npt.NDArray[np.uint8]] = []
        self._stamps: list[npt.NDArray[np.int64]] = []
        self._last_rel: int | None = None

    def push(self, batch: PacketBatch) -> tuple[list[ScanMessage], list[SweepMessage]]:
        if len(batch) == 0:
            return [], []
        messages = self._group(batch)
        points = decode_packets(batch.raw, batch.stamp_ns)
        sweeps = [s for s in self._assembler.push(points) if s.complete]
        return messages, [self._sweep(s.cloud) for s in sweeps]

    def finish(self) -> list[ScanMessage]:
        """The unfinished last turn's packets (its sweep is incomplete and not published)."""
        if not self._raw:
            return []
        return [self._flush()]

    def _group(self, batch: PacketBatch) -> list[ScanMessage]:
        azimuth = np.ascontiguousarray(batch.raw).view(PACKET_DTYPE)[:, 0]["blocks"]["azimuth"][:, 0].astype(int)
        rel = (azimuth - self._cut_cdeg) % 36000
        previous = np.concatenate([[self._last_rel if self._last_rel is not None else rel[0]], rel[:-1]])
        starts = np.flatnonzero(rel < previous)  # the angle past the cut wrapped: a new turn begins here
        self._last_rel = int(rel[-1])
        messages = []
        begin = 0
        for cut in starts:
            self._raw.append(batch.raw[begin:cut])
            self._stamps.append(batch.stamp_ns[begin:cut])
            messages.append(self._flush())
            begin = int(cut)
        self._raw.append(batch.raw[begin:])
        self._stamps.append(batch.stamp_ns[begin:])
        return [m for m in messages if m.raw.shape[0]]

    def _flush(self) -> ScanMessage:
        raw, stamps = np.concatenate(self._raw), np.concatenate(self._stamps)
        self._raw, self._stamps = [], []
        return ScanMessage(int(stamps[-1]) if stamps.size else 0, raw, stamps)

    @staticmethod
    def _sweep(cloud: PointCloud) -> SweepMessage:
        return SweepMessage(int(cloud.time_ns.max()) + POINTS_LATENCY_NS, cloud)
