"""Byte-level framing of the thruster link: CRC-16/CCITT-FALSE, COBS, and a streaming frame splitter.

Each frame on the wire is ``COBS(body + crc16_le(body)) + b"\\x00"``. COBS (consistent overhead byte
stuffing) removes every zero byte from the encoded frame, so ``0x00`` is an unambiguous delimiter: after any
corruption the receiver resynchronises at the very next zero, and a damaged frame can never swallow the good
frame behind it (which a corrupted length byte in a sync+length scheme can). The cost is one byte per 254
plus the delimiter, i.e. two bytes on every frame of this protocol. See docs/thruster-link.md.

Everything here is a pure function of bytes; the splitter only buffers.
"""

from __future__ import annotations

import binascii
from dataclasses import dataclass

from pierlio.core.errors import ProtocolError

DELIMITER = 0x00
CRC_INIT = 0xFFFF
# Largest decoded frame (body + CRC) either side may send; a longer run without a delimiter is junk.
MAX_FRAME_BYTES = 64
# COBS adds one code byte per 254 data bytes (and one at the start).
MAX_ENCODED_BYTES = MAX_FRAME_BYTES + MAX_FRAME_BYTES // 254 + 1


def crc16_ccitt_false(data: bytes, init: int = CRC_INIT) -> int:
    """CRC-16/CCITT-FALSE: poly 0x1021, init 0xFFFF, not reflected, no final XOR (check 0x29B1)."""
    # binascii.crc_hqx is exactly this polynomial, unreflected, with the caller's initial value.
    return binascii.crc_hqx(data, init)


def cobs_encode(data: bytes) -> bytes:
    """COBS-encode ``data``: the result holds no zero byte and is at most len+len//254+1 long."""
    out = bytearray()
    for chunk in data.split(b"\x00"):
        # A chunk longer than 254 bytes is cut into full blocks (code 0xFF = 254 bytes, no implied zero).
        while len(chunk) >= 254:
            out.append(0xFF)
            out += chunk[:254]
            chunk = chunk[254:]
        out.append(len(chunk) + 1)
        out += chunk
    return bytes(out)


def cobs_decode(encoded: bytes) -> bytes:
    """Invert :func:`cobs_encode`; a zero byte or a code running past the end is a ProtocolError."""
    out = bytearray()
    i, n = 0, len(encoded)
    while i < n:
        code = encoded[i]
        if code == 0:
            raise ProtocolError("COBS: zero byte inside an encoded frame")
        end = i + code
        if end > n:
            raise ProtocolError(f"COBS: code {code} at offset {i} runs past the frame end ({n} bytes)")
        block = encoded[i + 1 : end]
        if DELIMITER in block:
            raise ProtocolError("COBS: zero byte inside an encoded frame")
        out += block
        i = end
        # A zero is implied after every block except a full one (0xFF) and the last one.
        if code != 0xFF and i < n:
            out.append(0)
    return bytes(out)


def wrap(body: bytes) -> bytes:
    """Append the CRC (little-endian) to ``body``, COBS-encode and delimit it: the bytes to send."""
    if len(body) + 2 > MAX_FRAME_BYTES:
        raise ProtocolError(f"frame body of {len(body)} bytes exceeds the {MAX_FRAME_BYTES - 2}-byte limit")
    crc = crc16_ccitt_false(body)
    return cobs_encode(body + crc.to_bytes(2, "little")) + bytes([DELIMITER])


def unwrap(encoded: bytes) -> bytes:
    """One encoded frame (without its delimiter) back to its body; bad COBS or CRC is a ProtocolError."""
    raw = cobs_decode(encoded)
    if len(raw) < 3:
        raise ProtocolError(f"frame of {len(raw)} bytes is too short to hold a body and a CRC")
    body, got = raw[:-2], int.from_bytes(raw[-2:], "little")
    want = crc16_ccitt_false(body)
    if got != want:
        raise CrcError(f"CRC mismatch: frame says 0x{got:04X}, body gives 0x{want:04X}")
    return body


class CrcError(ProtocolError):
    """A frame decoded cleanly but its CRC does not match its body."""


@dataclass
class SplitterStats:
    """What the splitter threw away, by cause (counts only ever grow)."""

    frames_ok: int = 0
    crc_errors: int = 0
    malformed: int = 0
    oversize: int = 0
    bytes_discarded: int = 0


class FrameSplitter:
    """Cut a byte stream at delimiters into checked frame bodies, counting and skipping damaged ones.

    Feed it whatever the transport returned; it keeps the unfinished tail. A run longer than any legal frame
    is dropped as it grows (memory stays bounded on a stream of junk) and the next delimiter starts afresh.
    """

    def __init__(self) -> None:
        self._pending = bytearray()
        self._overflowed = False
        self.stats = SplitterStats()

    def feed(self, data: bytes) -> list[bytes]:
        """Return the good frame bodies completed by ``data``, in order."""
        bodies: list[bytes] = []
        start = 0
        while True:
            end = data.find(DELIMITER, start)
            if end < 0:
                self._append(data[start:])
                return bodies
            self._append(data[start:end])
            body = self._finish()
            if body is not None:
                bodies.append(body)
            start = end + 1

    def _append(self, part: bytes) -> None:
        if self._overflowed:
            self.stats.bytes_discarded += len(part)
            return
        self._pending += part
        if len(self._pending) > MAX_ENCODED_BYTES:
            self.stats.oversize += 1
            self.stats.bytes_discarded += len(self._pending)
            self._pending.clear()
            self._overflowed = True

    def _finish(self) -> bytes | None:
        encoded = bytes(self._pending)
        self._pending.clear()
        if self._overflowed:
            self._overflowed = False
            return None
        if not encoded:  # back-to-back delimiters are legal padding (a sender may flush with one)
            return None
        try:
            body = unwrap(encoded)
        except CrcError:
            self.stats.crc_errors += 1
        except ProtocolError:
            self.stats.malformed += 1
        else:
            self.stats.frames_ok += 1
            return body
        self.stats.bytes_discarded += len(encoded)
        return None
