"""MIP framing: the packet layout, the Fletcher-16 checksum, and splitting a payload into fields.

A packet is ``0x75 0x65 | descriptor set | payload length | payload | sum1 sum2``. The payload is a run of
fields, each ``length (incl. itself and the descriptor) | descriptor | data``. Values inside are big-endian.
Everything here is a pure function of bytes; streams and transports live elsewhere.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

from pierlio.core.errors import ProtocolError

SYNC = b"\x75\x65"
HEADER_LEN = 4  # sync1, sync2, descriptor set, payload length
CHECKSUM_LEN = 2
MAX_PAYLOAD = 255
FIELD_HEADER_LEN = 2  # field length, field descriptor
MAX_FIELD_DATA = 255 - FIELD_HEADER_LEN


def fletcher16(data: bytes | bytearray | memoryview) -> int:
    """MIP's 16-bit Fletcher checksum (sum1 in the high byte, as transmitted first).

    Both running sums are taken modulo 256, not 255: that is how MIP defines it.
    """
    sum1 = 0
    sum2 = 0
    for byte in bytes(data):
        sum1 = (sum1 + byte) & 0xFF
        sum2 = (sum2 + sum1) & 0xFF
    return (sum1 << 8) | sum2


@dataclass(frozen=True, slots=True)
class RawField:
    """One field as it came off the wire: the descriptor set it rode in, its descriptor and its data."""

    descriptor_set: int
    descriptor: int
    data: bytes


@dataclass(frozen=True, slots=True)
class MipPacket:
    """One checksum-valid packet; ``offset`` is where its sync byte sat in the stream it was parsed from."""

    descriptor_set: int
    payload: bytes
    offset: int = 0

    @property
    def fields(self) -> tuple[RawField, ...]:
        return split_fields(self.descriptor_set, self.payload)

    def to_bytes(self) -> bytes:
        return frame(self.descriptor_set, self.payload)


def split_fields(descriptor_set: int, payload: bytes) -> tuple[RawField, ...]:
    """Cut a payload into its fields; a field length that is too short or runs past the end is an error."""
    fields: list[RawField] = []
    pos = 0
    while pos < len(payload):
        length = payload[pos]
        if length < FIELD_HEADER_LEN or pos + length > len(payload):
            raise ProtocolError(
                f"MIP field at payload byte {pos} claims length {length}, payload has {len(payload) - pos} left"
            )
        fields.append(RawField(descriptor_set, payload[pos + 1], bytes(payload[pos + 2 : pos + length])))
        pos += length
    return tuple(fields)


def fields_are_well_formed(payload: bytes | bytearray | memoryview) -> bool:
    """True when the field lengths tile the payload exactly (used by the parser to reject false syncs)."""
    pos = 0
    end = len(payload)
    while pos < end:
        length = payload[pos]
        if length < FIELD_HEADER_LEN:
            return False
        pos += length
    return pos == end


def encode_field(descriptor: int, data: bytes) -> bytes:
    """One field's bytes: its length (counting itself and the descriptor), descriptor, data."""
    if len(data) > MAX_FIELD_DATA:
        raise ProtocolError(f"MIP field 0x{descriptor:02X} data of {len(data)} bytes exceeds {MAX_FIELD_DATA}")
    return bytes((len(data) + FIELD_HEADER_LEN, descriptor)) + data


def frame(descriptor_set: int, payload: bytes) -> bytes:
    """Wrap a payload in sync, header and checksum."""
    if len(payload) > MAX_PAYLOAD:
        raise ProtocolError(f"MIP payload of {len(payload)} bytes exceeds {MAX_PAYLOAD}")
    head = SYNC + bytes((descriptor_set, len(payload))) + payload
    return head + fletcher16(head).to_bytes(2, "big")


def build_packet(descriptor_set: int, fields: Iterable[tuple[int, bytes]]) -> bytes:
    """A complete packet from (descriptor, data) pairs."""
    payload = b"".join(encode_field(descriptor, data) for descriptor, data in fields)
    return frame(descriptor_set, payload)
