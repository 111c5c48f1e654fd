"""Bytes in, fixes out: the stream reader, the epoch assembler and the epoch mapping in one pipe.

``UbxFixReader`` is the live form (feed chunks as a port delivers them); ``decode_ubx_bytes`` the batch form
for a recording already in memory. Both are pure of I/O.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from pierlio.drivers.ubx.decode import UbxFix, fix_from_epoch
from pierlio.drivers.ubx.epochs import EpochAssembler, UbxEpoch
from pierlio.drivers.ubx.stream import StreamStats, UbxStreamReader


@dataclass(frozen=True, slots=True)
class UbxDecodeResult:
    """Every fix of a byte string, the reader's counts, and the number of epochs without a NAV-PVT."""

    fixes: tuple[UbxFix, ...]
    stats: StreamStats
    epochs: int
    epochs_without_pvt: int


class UbxFixReader:
    """Feed raw receiver bytes; get each epoch's fix once the epoch is complete."""

    def __init__(self) -> None:
        self._reader = UbxStreamReader()
        self._assembler = EpochAssembler()
        self.epochs = 0
        self.epochs_without_pvt = 0

    @property
    def stats(self) -> StreamStats:
        return self._reader.stats

    def feed(self, chunk: bytes, rx_stamp_ns: int | None = None) -> list[UbxFix]:
        """Add bytes that arrived at host time ``rx_stamp_ns`` (None in a recording without host times)."""
        return self._push_all(self._reader.feed(chunk), rx_stamp_ns)

    def finish(self) -> list[UbxFix]:
        """End of stream: the last complete messages and the epoch in progress."""
        fixes = self._push_all(self._reader.finish(), None)
        return fixes + self._to_fixes(self._assembler.flush())

    def _push_all(self, messages: list[Any], rx_stamp_ns: int | None) -> list[UbxFix]:
        epochs: list[UbxEpoch] = []
        for message in messages:
            epochs += self._assembler.push(message, rx_stamp_ns)
        return self._to_fixes(epochs)

    def _to_fixes(self, epochs: list[UbxEpoch]) -> list[UbxFix]:
        fixes: list[UbxFix] = []
        for epoch in epochs:
            self.epochs += 1
            fix = fix_from_epoch(epoch)
            if fix is None:
                self.epochs_without_pvt += 1
            else:
                fixes.append(fix)
        return fixes


def decode_ubx_bytes(data: bytes) -> UbxDecodeResult:
    """Decode a complete recording held in memory."""
    reader = UbxFixReader()
    fixes = reader.feed(data) + reader.finish()
    return UbxDecodeResult(tuple(fixes), reader.stats, reader.epochs, reader.epochs_without_pvt)
