"""Sending configuration steps and waiting for each one's ACK-ACK / ACK-NAK, over any byte link.

A step whose answer does not come within the timeout is sent again, a bounded number of times: a reply
lost on a noisy line is common, and re-applying a VALSET is harmless. A NAK is final: the receiver has
read the request and refused it, so resending cannot help and the caller must hear which step failed.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

from pierlio.core.errors import DriverError, ProtocolError
from pierlio.drivers.serial_port import ByteLink
from pierlio.drivers.ubx.config import ConfigStep
from pierlio.drivers.ubx.stream import UbxStreamReader

_CFG_CLASS = 0x06
_VALSET_ID = 0x8A


@dataclass(frozen=True, slots=True)
class StepOutcome:
    name: str
    attempts: int


@dataclass(frozen=True, slots=True)
class ConfigureReport:
    """Every step that was acknowledged, with how many sends it took."""

    steps: tuple[StepOutcome, ...]

    @property
    def resends(self) -> int:
        return sum(s.attempts - 1 for s in self.steps)


def _valset_answer(message: object) -> str | None:
    """'ACK' or 'NAK' when ``message`` answers a CFG-VALSET, else None."""
    identity = getattr(message, "identity", "")
    if identity not in ("ACK-ACK", "ACK-NAK"):
        return None
    if getattr(message, "clsID", None) != _CFG_CLASS or getattr(message, "msgID", None) != _VALSET_ID:
        return None
    return "ACK" if identity == "ACK-ACK" else "NAK"


def _drain(link: ByteLink) -> None:
    # A late reply to an earlier attempt must not be taken as this attempt's answer.
    while link.read(0.0):
        pass


def _await_answer(link: ByteLink, reader: UbxStreamReader, timeout_s: float, clock: Callable[[], float]) -> str | None:
    deadline = clock() + timeout_s
    while (left := deadline - clock()) > 0:
        for message in reader.feed(link.read(min(left, 0.05))):
            answer = _valset_answer(message)
            if answer is not None:
                return answer
    return None


def run_step(
    link: ByteLink,
    step: ConfigStep,
    timeout_s: float,
    retries: int,
    clock: Callable[[], float] = time.monotonic,
) -> StepOutcome:
    """Send one step until acknowledged; ProtocolError on NAK, DriverError when every attempt timed out."""
    reader = UbxStreamReader()
    for attempt in range(1, retries + 2):
        _drain(link)
        link.write(step.frame)
        answer = _await_answer(link, reader, timeout_s, clock)
        if answer == "ACK":
            return StepOutcome(step.name, attempt)
        if answer == "NAK":
            raise ProtocolError(f"receiver refused {step.name} (ACK-NAK)")
    raise DriverError(f"no ACK for {step.name} after {retries + 1} attempts of {timeout_s:g} s")


def configure(link: ByteLink, steps: list[ConfigStep], timeout_s: float = 1.0, retries: int = 3) -> ConfigureReport:
    """Run every step in order, stopping at the first one the receiver refuses or never answers."""
    return ConfigureReport(tuple(run_step(link, step, timeout_s, retries) for step in steps))
