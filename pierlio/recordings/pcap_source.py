"""A pcap capture as a Recording: LiDAR only, every UDP payload stamped with its capture time.

Packets are decoded in small batches so that a sweep's log time (the capture time of the last packet of the
batch that completed it) trails the true completion by at most ``BATCH_PACKETS`` packets (about 21 ms).
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Collection, Iterator
from pathlib import Path

import numpy as np

from pierlio.core.errors import PierlioError, RecordingError
from pierlio.drivers.vlp16.calibration import Calibration
from pierlio.drivers.vlp16.packet import DATA_PORT, PACKET_SIZE, Datagram
from pierlio.drivers.vlp16.pcap import read_pcap
from pierlio.recordings.recording import LidarSource, Recording, Stamped
from pierlio.recordings.storage import RawMessage, TopicInfo
from pierlio.recordings.sweeps import SweepDecoder
from pierlio.recordings.topics import Kind

BATCH_PACKETS = 16
_UDP = "udp"
_DATA = "vlp16 data packet"
PCAP_MAGICS = {b"\xd4\xc3\xb2\xa1", b"\xa1\xb2\xc3\xd4", b"\x4d\x3c\xb2\xa1", b"\xa1\xb2\x3c\x4d"}


def looks_like_pcap(path: Path) -> bool:
    """A classic pcap by its magic (either byte order, micro- or nanosecond stamps)."""
    try:
        with path.open("rb") as handle:
            return handle.read(4) in PCAP_MAGICS
    except OSError as err:
        raise RecordingError(f"{path}: cannot read: {err.strerror or err}") from err


def _topic(port: int) -> str:
    return f"udp:{port}"


class PcapRecording(Recording):
    """The packets of a capture; ``scan`` is the only measurement kind (topic ``udp:2368``)."""

    lidar_source: LidarSource | None = "packets"

    def __init__(self, path: Path, calibration: Calibration | None = None, cut_angle_deg: float = 0.0) -> None:
        super().__init__(path)
        self._calibration = calibration
        self._cut_angle_deg = cut_angle_deg
        self._info: list[TopicInfo] | None = None

    @property
    def present_kinds(self) -> tuple[Kind, ...]:
        return ("scan",)

    def topics_info(self) -> list[TopicInfo]:
        """One pseudo-topic per UDP port (a pcap has no index: this reads the capture once)."""
        if self._info is None:
            counts: Counter[int] = Counter()
            sizes: dict[int, set[int]] = {}
            for dg in read_pcap(self.path):
                counts[dg.port] += 1
                sizes.setdefault(dg.port, set()).add(len(dg.payload))
            self._info = [
                TopicInfo(_topic(port), _DATA if sizes[port] == {PACKET_SIZE} else _UDP, n)
                for port, n in sorted(counts.items())
            ]
        return self._info

    def messages(self, topics: Collection[str]) -> Iterator[RawMessage]:
        wanted = set(topics)
        for dg in read_pcap(self.path):
            if _topic(dg.port) in wanted:
                yield RawMessage(dg.stamp_ns, _topic(dg.port), _UDP, dg.payload)

    def close(self) -> None:
        """Nothing stays open: each pass reads the capture anew."""

    def decode(self, raw: RawMessage) -> object:
        raise RecordingError(f"{self.path}: pcap payloads are raw UDP bytes, not ROS messages")

    def measurements(self, kinds: Collection[Kind] | None = None) -> Iterator[Stamped]:
        other = sorted(set(kinds or ()) - {"scan"})
        if other:
            raise RecordingError(f"{self.path}: a pcap holds only LiDAR packets, no {', '.join(other)}")
        return self._iterate()

    def _iterate(self) -> Iterator[Stamped]:
        sweeps = SweepDecoder(self._calibration, self._cut_angle_deg)
        skipped: Counter[str] = Counter()
        batch: list[Datagram] = []
        for dg in read_pcap(self.path, skipped):
            if len(dg.payload) != PACKET_SIZE:
                skipped["not a data packet"] += 1
                continue
            batch.append(dg)
            if len(batch) == BATCH_PACKETS:
                yield from self._push(sweeps, batch)
                batch = []
        yield from self._push(sweeps, batch)
        sweeps.finish()
        self.stats.packets = sweeps.packets
        self.stats.skipped_packets = +(sweeps.skipped + skipped)
        self.stats.partial_sweeps = sweeps.partial_sweeps

    def _push(self, sweeps: SweepDecoder, batch: list[Datagram]) -> Iterator[Stamped]:
        if not batch:
            return
        raw = np.frombuffer(b"".join(dg.payload for dg in batch), dtype=np.uint8).reshape(-1, PACKET_SIZE)
        stamps = np.array([dg.stamp_ns for dg in batch], dtype=np.int64)
        try:
            clouds = sweeps.push(raw, stamps)
        except PierlioError as err:
            raise RecordingError(f"{self.path}: packet captured at {batch[0].stamp_ns} ns: {err}") from err
        for cloud in clouds:
            self.stats.scans += 1
            yield Stamped(batch[-1].stamp_ns, "scan", _topic(DATA_PORT), cloud)
