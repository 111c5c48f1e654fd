"""Classic libpcap captures: reading Ethernet/IPv4/UDP payloads, and a small writer for tests.

Both byte orders and both the microsecond and the nanosecond magic are read. Frames that are not IPv4 UDP
(ARP, IPv6, fragments) are counted and passed over; a record cut short by the end of the file ends the
read and is counted too, so everything before it is kept.
"""

from __future__ import annotations

import struct
from collections import Counter
from collections.abc import Iterable, Iterator
from pathlib import Path

from pierlio.core.errors import RecordingError
from pierlio.drivers.vlp16.packet import DATA_PORT, Datagram

_MAGIC_US = 0xA1B2C3D4
_MAGIC_NS = 0xA1B23C4D
_LINKTYPE_ETHERNET = 1
_ETHERTYPE_IPV4 = 0x0800
_ETHERTYPE_VLAN = 0x8100
_UDP = 17


def _header(head: bytes, path: Path) -> tuple[str, int]:
    """Byte order ('<' or '>') and nanoseconds per sub-second tick, from the global header."""
    if len(head) < 24:
        raise RecordingError(f"{path}: too short to be a pcap file")
    for order in "<>":
        (magic,) = struct.unpack(order + "I", head[:4])
        if magic in (_MAGIC_US, _MAGIC_NS):
            (linktype,) = struct.unpack(order + "I", head[20:24])
            if linktype != _LINKTYPE_ETHERNET:
                raise RecordingError(f"{path}: link type {linktype} is not Ethernet")
            return order, 1 if magic == _MAGIC_NS else 1000
    raise RecordingError(f"{path}: not a classic pcap file (pcapng is not supported)")


def udp_payload(frame: bytes) -> tuple[int, bytes] | None:
    """(destination port, payload) of an Ethernet frame carrying unfragmented IPv4 UDP, else None."""
    offset, ethertype = 14, int.from_bytes(frame[12:14], "big") if len(frame) >= 14 else 0
    if ethertype == _ETHERTYPE_VLAN and len(frame) >= 18:
        offset, ethertype = 18, int.from_bytes(frame[16:18], "big")
    if ethertype != _ETHERTYPE_IPV4 or len(frame) < offset + 20:
        return None
    ihl = (frame[offset] & 0x0F) * 4
    flags_fragment = int.from_bytes(frame[offset + 6 : offset + 8], "big")
    if frame[offset + 9] != _UDP or flags_fragment & 0x3FFF or ihl < 20:
        return None
    udp = offset + ihl
    if len(frame) < udp + 8:
        return None
    port, length = struct.unpack(">HH", frame[udp + 2 : udp + 6])
    payload = frame[udp + 8 : udp + length]
    return (port, payload) if length >= 8 and len(payload) == length - 8 else None


def read_pcap(path: Path, skipped: Counter[str] | None = None) -> Iterator[Datagram]:
    """Every UDP payload in the capture, stamped with its capture time."""
    counts = skipped if skipped is not None else Counter()
    try:
        data = path.read_bytes()
    except OSError as err:
        raise RecordingError(f"{path}: cannot read: {err.strerror or err}") from err
    order, tick_ns = _header(data[:24], path)
    record = struct.Struct(order + "IIII")
    offset = 24
    while offset < len(data):
        if offset + 16 > len(data):
            counts["truncated pcap record"] += 1
            return
        seconds, fraction, captured, _ = record.unpack_from(data, offset)
        frame = data[offset + 16 : offset + 16 + captured]
        offset += 16 + captured
        if len(frame) < captured:
            counts["truncated pcap record"] += 1
            return
        found = udp_payload(frame)
        if found is None:
            counts["not IPv4 UDP"] += 1
            continue
        yield Datagram(seconds * 1_000_000_000 + fraction * tick_ns, found[1], found[0])


def _frame(payload: bytes, port: int) -> bytes:
    """Ethernet + IPv4 + UDP around a payload, from 192.168.1.201:2368 (the sensor's factory address)."""
    udp = struct.pack(">HHHH", DATA_PORT if port == DATA_PORT else port, port, 8 + len(payload), 0) + payload
    ip = struct.pack(
        ">BBHHHBBH4s4s",
        0x45,
        0,
        20 + len(udp),
        0,
        0,
        64,
        _UDP,
        0,
        bytes([192, 168, 1, 201]),
        bytes([255, 255, 255, 255]),
    )
    ether = b"\xff" * 6 + b"\x60\x76\x88\x00\x00\x01" + _ETHERTYPE_IPV4.to_bytes(2, "big")
    return ether + ip + udp


def write_pcap(path: Path, datagrams: Iterable[Datagram], big_endian: bool = False, nanosecond: bool = False) -> None:
    """Write datagrams as a classic pcap (port 2368 unless a datagram names another)."""
    order = ">" if big_endian else "<"
    tick_ns = 1 if nanosecond else 1000
    chunks = [
        struct.pack(order + "IHHiIII", _MAGIC_NS if nanosecond else _MAGIC_US, 2, 4, 0, 0, 65535, _LINKTYPE_ETHERNET)
    ]
    for dg in datagrams:
        frame = _frame(dg.payload, dg.port or DATA_PORT)
        seconds, rest = divmod(dg.stamp_ns, 1_000_000_000)
        chunks.append(struct.pack(order + "IIII", seconds, rest // tick_ns, len(frame), len(frame)) + frame)
    try:
        path.write_bytes(b"".join(chunks))
    except OSError as err:
        raise RecordingError(f"{path}: cannot write: {err.strerror or err}") from err
