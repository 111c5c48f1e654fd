"""A streaming UBX reader over arbitrary byte chunks that never loses a good message after a bad one.

pyubx2 does the checksum and the field parsing; only the frame boundary search lives here. pyubx2's own
UBXReader trusts a frame's length field: when a corrupted length makes a "frame" swallow the next real
message, that message is gone once the checksum fails. Here a bad frame costs exactly one byte (its first
sync byte) and scanning resumes right after it, so every untouched message further on is still found.

NMEA sentences that a receiver interleaves on the same port are recognised by their own checksum and
skipped without being counted as junk; everything else that is not inside a good frame is a stray byte.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from pyubx2 import GET, VALNONE, UBXReader, calc_checksum
from pyubx2.exceptions import UBXMessageError, UBXParseError, UBXTypeError

_SYNC1 = 0xB5
_SYNC2 = 0x62
_DOLLAR = 0x24
_HEADER_LEN = 6  # sync (2) + class + id + length (2)
_OVERHEAD = 8  # header plus the two checksum bytes
# The longest NMEA sentence allowed is 82 characters; u-blox proprietary PUBX lines run a little longer.
_NMEA_MAX_LEN = 128
# Largest payload accepted as plausible; a bigger length field is taken as corruption, not waited for.
DEFAULT_MAX_PAYLOAD = 8192


@dataclass(frozen=True, slots=True)
class StreamStats:
    """What the reader has seen so far; every input byte is in exactly one of these buckets."""

    ubx_messages: int = 0
    ubx_bytes: int = 0
    nmea_sentences: int = 0
    nmea_bytes: int = 0
    checksum_errors: int = 0
    parse_errors: int = 0  # frames with a valid checksum that pyubx2 could not decode
    stray_bytes: int = 0
    truncated: bool = False  # the stream ended inside what looked like the start of a frame


def nmea_sentence_ok(line: bytes) -> bool:
    """True for ``$<ascii body>*HH`` followed by a line ending, with the XOR checksum of the body."""
    text = line.rstrip(b"\r\n")
    if len(text) < 6 or text[0] != _DOLLAR or text[-3] != ord("*"):
        return False
    body = text[1:-3]
    if any(c < 0x20 or c > 0x7E for c in body):
        return False
    xor = 0
    for c in body:
        xor ^= c
    try:
        return int(text[-2:], 16) == xor
    except ValueError:
        return False


class UbxStreamReader:
    """Feed bytes in any chunking; get parsed pyubx2 messages out in stream order.

    ``msgmode`` is pyubx2's GET (receiver output) or SET (host commands, as an emulator hears them).
    """

    def __init__(self, msgmode: int = GET, max_payload: int = DEFAULT_MAX_PAYLOAD) -> None:
        self._msgmode = msgmode
        self._max_payload = max_payload
        self._buf = bytearray()
        self._counts: dict[str, int] = dict.fromkeys(
            ("ubx_messages", "ubx_bytes", "nmea_sentences", "nmea_bytes", "checksum_errors"), 0
        )
        self._counts.update(parse_errors=0, stray_bytes=0)
        self._truncated = False

    @property
    def stats(self) -> StreamStats:
        return StreamStats(truncated=self._truncated, **self._counts)

    @property
    def pending_bytes(self) -> int:
        """Bytes held back because they may be the start of a frame still arriving."""
        return len(self._buf)

    def feed(self, chunk: bytes) -> list[Any]:
        """Add ``chunk`` and return every message completed by it."""
        self._buf += chunk
        return self._scan(final=False)

    def finish(self) -> list[Any]:
        """The stream has ended: salvage any good message behind an incomplete frame start."""
        out = self._scan(final=True)
        self._buf.clear()
        return out

    def _scan(self, final: bool) -> list[Any]:
        buf = self._buf
        out: list[Any] = []
        i = 0
        while i < len(buf):
            nxt = self._next_candidate(i)
            self._counts["stray_bytes"] += nxt - i
            i = nxt
            if i >= len(buf):
                break
            step = self._try_ubx(i, out) if buf[i] == _SYNC1 else self._try_nmea(i)
            if step == 0:  # an incomplete candidate: wait for more, or at the end give up one byte
                if not final:
                    break
                self._truncated = self._truncated or buf[i] == _SYNC1  # a cut-off '$' line is just stray
                step = -1
            if step < 0:
                self._counts["stray_bytes"] += 1
                step = 1
            i += step
        del buf[:i]
        return out

    def _next_candidate(self, start: int) -> int:
        """Index of the next byte that could open a UBX frame or an NMEA sentence."""
        end = len(self._buf)
        sync = self._buf.find(_SYNC1, start)
        # Look for '$' only before the next sync byte: back-to-back frames then cost no scan of the buffer.
        dollar = self._buf.find(_DOLLAR, start, sync if sync >= 0 else end)
        if dollar >= 0:
            return dollar
        return sync if sync >= 0 else end

    def _try_ubx(self, i: int, out: list[Any]) -> int:
        """Bytes consumed by a good frame at ``i``; 0 if more input is needed; -1 if not a frame."""
        buf = self._buf
        if len(buf) - i < 2:
            return 0
        if buf[i + 1] != _SYNC2:
            return -1
        if len(buf) - i < _HEADER_LEN:
            return 0
        length = buf[i + 4] | (buf[i + 5] << 8)
        if length > self._max_payload:
            return -1
        end = i + _OVERHEAD + length
        if end > len(buf):
            return 0
        frame = bytes(buf[i:end])
        if calc_checksum(frame[2:-2]) != frame[-2:]:
            self._counts["checksum_errors"] += 1
            return -1
        try:
            out.append(UBXReader.parse(frame, msgmode=self._msgmode, validate=VALNONE))
        except (UBXParseError, UBXMessageError, UBXTypeError, ValueError, IndexError):
            # A checksum-valid frame is real framing even when pyubx2 cannot read its fields; skip it whole.
            self._counts["parse_errors"] += 1
            self._counts["ubx_bytes"] += len(frame)
            return len(frame)
        self._counts["ubx_messages"] += 1
        self._counts["ubx_bytes"] += len(frame)
        return len(frame)

    def _try_nmea(self, i: int) -> int:
        """Bytes consumed by a valid NMEA sentence at ``i``; 0 if more input is needed; -1 if none."""
        buf = self._buf
        newline = buf.find(b"\n", i, i + _NMEA_MAX_LEN)
        if newline < 0:
            return 0 if len(buf) - i < _NMEA_MAX_LEN else -1
        line = bytes(buf[i : newline + 1])
        if not nmea_sentence_ok(line):
            return -1
        self._counts["nmea_sentences"] += 1
        self._counts["nmea_bytes"] += len(line)
        return len(line)


def read_all(data: bytes, msgmode: int = GET) -> tuple[list[Any], StreamStats]:
    """Every message in a complete byte string, and the counts."""
    reader = UbxStreamReader(msgmode=msgmode)
    messages = reader.feed(data)
    messages += reader.finish()
    return messages, reader.stats
