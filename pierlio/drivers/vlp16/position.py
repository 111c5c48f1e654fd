"""VLP-16 position packets: the 512-byte payloads on port 8308 with PPS state and the GPS's NMEA line.

Layout (VLP-16 user manual): bytes 198-201 microseconds past the hour (uint32 LE), byte 202 PPS status,
bytes 206.. the NMEA sentence ($GPRMC or $GPGGA) as ASCII, NUL padded. Only these fields are decoded.
"""

from __future__ import annotations

import enum
import struct
from dataclasses import dataclass

from pierlio.core.errors import ProtocolError

POSITION_PACKET_SIZE = 512
_TOH_OFFSET = 198
_PPS_OFFSET = 202
_NMEA_OFFSET = 206


class PpsStatus(enum.IntEnum):
    ABSENT = 0
    SYNCHRONIZING = 1
    LOCKED = 2
    ERROR = 3


@dataclass(frozen=True, slots=True)
class Rmc:
    """The parts of a $GPRMC sentence a clock or a position check needs."""

    valid: bool
    utc_hhmmss: str
    date_ddmmyy: str
    lat_deg: float | None
    lon_deg: float | None


@dataclass(frozen=True, slots=True)
class PositionPacket:
    toh_us: int
    pps: PpsStatus
    nmea: str
    nmea_checksum_ok: bool

    @property
    def rmc(self) -> Rmc | None:
        """The sentence parsed as RMC, or None if it is not a well-formed one."""
        return parse_rmc(self.nmea) if self.nmea_checksum_ok else None


def nmea_checksum_ok(sentence: str) -> bool:
    """True when the two hex digits after '*' are the XOR of the characters between '$' and '*'."""
    if not sentence.startswith("$") or "*" not in sentence:
        return False
    body, _, given = sentence[1:].partition("*")
    value = 0
    for char in body:
        value ^= ord(char)
    return given[:2].upper() == f"{value:02X}"


def _degrees(value: str, hemisphere: str, width: int) -> float | None:
    if not value or hemisphere not in "NSEW" or not hemisphere:
        return None
    degrees = float(value[:width]) + float(value[width:]) / 60.0
    return -degrees if hemisphere in "SW" else degrees


def parse_rmc(sentence: str) -> Rmc | None:
    """$GPRMC,hhmmss,A,ddmm.mm,N,dddmm.mm,E,speed,course,ddmmyy,... -> Rmc."""
    fields = sentence.split("*")[0].split(",")
    if len(fields) < 10 or not fields[0].endswith("RMC"):
        return None
    try:
        return Rmc(
            valid=fields[2] == "A",
            utc_hhmmss=fields[1],
            date_ddmmyy=fields[9],
            lat_deg=_degrees(fields[3], fields[4], 2),
            lon_deg=_degrees(fields[5], fields[6], 3),
        )
    except ValueError:
        return None


def decode_position(payload: bytes) -> PositionPacket:
    """Decode one position packet; a payload of the wrong size is a ProtocolError."""
    if len(payload) != POSITION_PACKET_SIZE:
        raise ProtocolError(f"position packet must be {POSITION_PACKET_SIZE} bytes, got {len(payload)}")
    (toh_us,) = struct.unpack_from("<I", payload, _TOH_OFFSET)
    try:
        pps = PpsStatus(payload[_PPS_OFFSET])
    except ValueError as err:
        raise ProtocolError(f"position packet: unknown PPS status {payload[_PPS_OFFSET]}") from err
    text = payload[_NMEA_OFFSET:].split(b"\x00", 1)[0].decode("ascii", errors="replace").strip()
    return PositionPacket(toh_us, pps, text, nmea_checksum_ok(text))


def encode_position(toh_us: int, pps: PpsStatus, nmea: str) -> bytes:
    """Build a position packet (for tests and the simulator)."""
    text = nmea.encode("ascii") + b"\r\n"
    if len(text) > POSITION_PACKET_SIZE - _NMEA_OFFSET:
        raise ProtocolError("NMEA sentence too long for a position packet")
    payload = bytearray(POSITION_PACKET_SIZE)
    struct.pack_into("<IB", payload, _TOH_OFFSET, toh_us, int(pps))
    payload[_NMEA_OFFSET : _NMEA_OFFSET + len(text)] = text
    return bytes(payload)
