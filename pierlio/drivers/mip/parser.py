"""A streaming MIP parser: feed it bytes in any chunks, get checksum-valid packets back.

Resynchronisation rule: when a candidate fails (bad checksum, or fields that do not tile the payload),
scanning resumes at the byte after its sync byte, never after the whole claimed packet, so that a false
sync inside garbage cannot swallow a good packet that starts within its claimed length.
"""

from __future__ import annotations

from dataclasses import dataclass

from pierlio.drivers.mip.packet import (
    CHECKSUM_LEN,
    HEADER_LEN,
    SYNC,
    MipPacket,
    fields_are_well_formed,
    fletcher16,
)

# Compact the buffer once this many consumed bytes sit at its front (amortises the copy).
_COMPACT_AT = 1 << 16


@dataclass(frozen=True, slots=True)
class ParserStats:
    """What a parser has seen so far. ``stray_bytes`` counts every byte not inside a good packet."""

    packets: int = 0
    checksum_errors: int = 0
    malformed_packets: int = 0
    stray_bytes: int = 0
    ended_mid_packet: bool = False

    @property
    def bytes_lost(self) -> int:
        return self.stray_bytes


class MipParser:
    """Incremental parser; ``feed`` returns the packets completed by that chunk, ``finish`` the rest."""

    def __init__(self) -> None:
        self._buf = bytearray()
        self._pos = 0  # first unconsumed byte in _buf
        self._base = 0  # stream offset of _buf[0]
        self._packets = 0
        self._checksum_errors = 0
        self._malformed = 0
        self._stray = 0
        self._ended_mid_packet = False

    @property
    def stats(self) -> ParserStats:
        return ParserStats(self._packets, self._checksum_errors, self._malformed, self._stray, self._ended_mid_packet)

    def feed(self, chunk: bytes | bytearray | memoryview) -> list[MipPacket]:
        self._buf += chunk
        out = self._scan(at_end=False)
        self._compact()
        return out

    def finish(self) -> list[MipPacket]:
        """End of stream: a candidate that can no longer complete is treated as a false sync."""
        out = self._scan(at_end=True)
        self._compact()
        return out

    def _scan(self, *, at_end: bool) -> list[MipPacket]:
        out: list[MipPacket] = []
        buf = self._buf
        while True:
            start = buf.find(SYNC, self._pos)
            if start < 0:
                self._drop_tail_without_sync(at_end)
                return out
            self._stray += start - self._pos
            self._pos = start
            if len(buf) - start < HEADER_LEN:
                self._wait_or_give_up(at_end, start)
                if not at_end:
                    return out
                continue
            total = HEADER_LEN + buf[start + 3] + CHECKSUM_LEN
            if len(buf) - start < total:
                if not at_end:
                    return out
                self._wait_or_give_up(at_end, start)
                continue
            packet = self._candidate(start, total)
            if packet is None:
                self._stray += 1  # the false sync byte; rescan from the very next byte
                self._pos = start + 1
                continue
            out.append(packet)
            self._packets += 1
            self._pos = start + total

    def _candidate(self, start: int, total: int) -> MipPacket | None:
        view = memoryview(self._buf)[start : start + total]
        try:
            body_end = total - CHECKSUM_LEN
            expected = int.from_bytes(view[body_end:total], "big")
            if fletcher16(view[:body_end]) != expected:
                self._checksum_errors += 1
                return None
            payload = view[HEADER_LEN:body_end]
            if not fields_are_well_formed(payload):
                self._malformed += 1
                return None
            return MipPacket(view[2], bytes(payload), self._base + start)
        finally:
            view.release()

    def _wait_or_give_up(self, at_end: bool, start: int) -> None:
        # At the end of the stream an incomplete candidate is lost: skip its sync byte and keep scanning,
        # because a complete packet may still start inside its claimed length.
        if at_end:
            self._ended_mid_packet = True
            self._stray += 1
            self._pos = start + 1

    def _drop_tail_without_sync(self, at_end: bool) -> None:
        # Keep a trailing 0x75: it may be the first half of a sync split across chunks.
        end = len(self._buf)
        keep = 0 if at_end else int(end > self._pos and self._buf[end - 1] == SYNC[0])
        self._stray += end - keep - self._pos
        self._pos = end - keep

    def _compact(self) -> None:
        if self._pos >= _COMPACT_AT or self._pos == len(self._buf):
            del self._buf[: self._pos]
            self._base += self._pos
            self._pos = 0


def parse_bytes(data: bytes | bytearray | memoryview) -> tuple[list[MipPacket], ParserStats]:
    """Parse a whole stream at once (a file, a test vector)."""
    parser = MipParser()
    packets = parser.feed(data)
    packets += parser.finish()
    return packets, parser.stats
