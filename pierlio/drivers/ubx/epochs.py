"""Grouping a receiver's NAV messages into navigation epochs by their iTOW.

A ZED-F9P emits one burst of NAV messages per solution, all carrying the same iTOW (GPS time of week, ms).
NAV-EOE, when enabled, closes a burst explicitly; without it a burst ends when a message with another
iTOW arrives, or when the stream ends. Messages without an iTOW (ACKs, MON, RXM) do not touch epochs.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

# The messages the fix is built from, and the epoch field each one fills.
_SLOTS = {
    "NAV-PVT": "pvt",
    "NAV-HPPOSLLH": "hpposllh",
    "NAV-COV": "cov",
    "NAV-SAT": "sat",
}


@dataclass(frozen=True, slots=True)
class UbxEpoch:
    """The messages of one navigation epoch (pyubx2 messages; None when absent from the burst).

    ``ended_by_eoe`` says whether NAV-EOE closed it (the receiver vouches the burst is complete).
    ``rx_stamp_ns`` is the host time the epoch's first message arrived, when the caller knows it.
    """

    itow_ms: int
    pvt: Any = None
    hpposllh: Any = None
    cov: Any = None
    sat: Any = None
    ended_by_eoe: bool = False
    rx_stamp_ns: int | None = None


class EpochAssembler:
    """Push messages in stream order; completed epochs come back as soon as they are known complete."""

    def __init__(self) -> None:
        self._current: UbxEpoch | None = None

    def push(self, message: Any, rx_stamp_ns: int | None = None) -> list[UbxEpoch]:
        """Add one message; return the epochs it completes (zero, one, or two on an iTOW jump + EOE)."""
        itow = getattr(message, "iTOW", None)
        if not isinstance(itow, int) or getattr(message, "identity", "")[:4] != "NAV-":
            return []
        done: list[UbxEpoch] = []
        if self._current is not None and self._current.itow_ms != itow:
            done.append(self._current)
            self._current = None
        if self._current is None:
            self._current = UbxEpoch(itow_ms=itow, rx_stamp_ns=rx_stamp_ns)
        identity = message.identity
        if identity == "NAV-EOE":
            done.append(replace(self._current, ended_by_eoe=True))
            self._current = None
        elif identity in _SLOTS:
            self._current = replace(self._current, **{_SLOTS[identity]: message})
        return done

    def flush(self) -> list[UbxEpoch]:
        """The stream ended: hand back the burst in progress, if any."""
        done = [self._current] if self._current is not None else []
        self._current = None
        return done


def group_epochs(messages: list[Any]) -> list[UbxEpoch]:
    """All epochs of a finished message list, in order."""
    assembler = EpochAssembler()
    epochs: list[UbxEpoch] = []
    for message in messages:
        epochs += assembler.push(message)
    return epochs + assembler.flush()
