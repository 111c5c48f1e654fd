"""From a source name to scans: pick the reader (pcap, bag, live UDP), batch packets, assemble sweeps.

This is the one place that knows where packets come from; everything after it sees only Datagrams.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from urllib.parse import urlsplit

import numpy as np

from pierlio.core.errors import PierlioError, RecordingError
from pierlio.drivers.vlp16.bag import DEFAULT_TOPIC, read_bag_packets
from pierlio.drivers.vlp16.calibration import Calibration
from pierlio.drivers.vlp16.decode import decode_packets, stack_payloads
from pierlio.drivers.vlp16.packet import DATA_PORT, PACKET_SIZE, Datagram, Model
from pierlio.drivers.vlp16.pcap import read_pcap
from pierlio.drivers.vlp16.position import POSITION_PACKET_SIZE, PositionPacket, decode_position
from pierlio.drivers.vlp16.scans import Scan, ScanAssembler
from pierlio.drivers.vlp16.udp import UdpReceiver

_PCAP_MAGICS = {b"\xd4\xc3\xb2\xa1", b"\xa1\xb2\xc3\xd4", b"\x4d\x3c\xb2\xa1", b"\xa1\xb2\x3c\x4d"}
BATCH_PACKETS = 512  # about 0.7 s of dual-return data: big enough for numpy, small enough for memory


@dataclass
class DecodeResult:
    """What a whole source gave: sweeps in order, and the counts a user needs to trust them."""

    scans: list[Scan] = field(default_factory=list)
    packets: int = 0
    skipped: Counter[str] = field(default_factory=Counter)
    positions: list[PositionPacket] = field(default_factory=list)

    @property
    def points(self) -> int:
        return sum(len(scan.cloud) for scan in self.scans)


def _udp(spec: str, max_packets: int | None, timeout_s: float | None) -> Iterator[Datagram]:
    parts = urlsplit(spec)
    try:
        port = parts.port or DATA_PORT
    except ValueError as err:
        raise RecordingError(f"{spec}: bad port") from err
    with UdpReceiver(parts.hostname or "127.0.0.1", port) as receiver:
        yield from receiver.receive(max_packets=max_packets, timeout_s=timeout_s)


def open_source(
    spec: str,
    topic: str = DEFAULT_TOPIC,
    skipped: Counter[str] | None = None,
    max_packets: int | None = None,
    timeout_s: float | None = None,
) -> Iterator[Datagram]:
    """``udp://host:port``, a ``.pcap`` file, or a bag (rosbag2 folder or file, ROS1 ``.bag``)."""
    if spec.startswith("udp://"):
        return _udp(spec, max_packets, timeout_s)
    path = Path(spec)
    if not path.exists():
        raise RecordingError(f"{path}: no such file or folder")
    if path.is_file() and (path.suffix in {".pcap", ".cap"} or _has_pcap_magic(path)):
        return read_pcap(path, skipped)
    return read_bag_packets(path, topic)


def _has_pcap_magic(path: Path) -> bool:
    with path.open("rb") as handle:
        return handle.read(4) in _PCAP_MAGICS


def _batches(datagrams: Iterable[Datagram], size: int) -> Iterator[list[Datagram]]:
    batch: list[Datagram] = []
    for dg in datagrams:
        batch.append(dg)
        if len(batch) >= size:
            yield batch
            batch = []
    if batch:
        yield batch


def decode_datagrams(
    datagrams: Iterable[Datagram],
    calibration: Calibration | None = None,
    cut_angle_deg: float = 0.0,
    force_model: Model | None = None,
    skipped: Counter[str] | None = None,
) -> DecodeResult:
    """Decode a stream of datagrams in batches; position packets are decoded alongside."""
    result = DecodeResult(skipped=skipped if skipped is not None else Counter())
    assembler = ScanAssembler(cut_angle_deg)
    for batch in _batches(datagrams, BATCH_PACKETS):
        data = [dg for dg in batch if len(dg.payload) == PACKET_SIZE]
        for dg in batch:
            if len(dg.payload) == POSITION_PACKET_SIZE:
                _add_position(result, dg)
        other = len(batch) - len(data) - sum(len(dg.payload) == POSITION_PACKET_SIZE for dg in batch)
        if other:
            result.skipped["wrong size"] += other
        raw, _ = stack_payloads(dg.payload for dg in data)
        reference = np.array([dg.stamp_ns for dg in data], dtype=np.int64)
        points = decode_packets(raw, reference, calibration, force_model)
        result.packets += points.packets
        result.skipped.update(points.skipped)
        result.scans.extend(assembler.push(points))
    result.scans.extend(assembler.finish())
    return result


def _add_position(result: DecodeResult, dg: Datagram) -> None:
    try:
        result.positions.append(decode_position(dg.payload))
    except PierlioError:
        result.skipped["bad position packet"] += 1
