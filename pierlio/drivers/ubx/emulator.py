"""A ZED-F9P stand-in on a file descriptor (a pseudo-terminal's master side in tests, a socket pair in sims).

It answers each CFG-VALSET with ACK-ACK, or ACK-NAK when the request names a key it is scripted to refuse,
or with nothing for the first ``drop_replies`` requests (a reply lost on the line). Settings it accepted
are applied the way a receiver would: once NAV-PVT is enabled on its port it streams one burst of the
enabled messages per measurement period (``speedup`` shortens the period so tests run fast).
"""

from __future__ import annotations

import os
import select
import threading
import time
from collections.abc import Callable, Iterable

from pyubx2 import GET, SET, UBXMessage

from pierlio.drivers.ubx.stream import UbxStreamReader
from pierlio.drivers.ubx.synth import SolutionTruth, boat_track, epoch_burst

_STREAMED = ("NAV-PVT", "NAV-HPPOSLLH", "NAV-COV", "NAV-SAT", "NAV-EOE")


class ReceiverEmulator:
    """Run with ``with ReceiverEmulator(fd, ...) as emu:``; counters are safe to read after exit."""

    def __init__(
        self,
        fd: int,
        *,
        port: str = "UART1",
        nak_keys: Iterable[str] = (),
        drop_replies: int = 0,
        speedup: float = 1.0,
        track: Callable[[int, int], SolutionTruth] = boat_track,
    ) -> None:
        self._fd = fd
        self._port = port
        self._nak_keys = frozenset(nak_keys)
        self._drop_left = drop_replies
        self._speedup = speedup
        self._track = track
        self._reader = UbxStreamReader(msgmode=SET)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="ubx-emulator", daemon=True)
        self.settings: dict[str, int] = {"CFG_RATE_MEAS": 1000, "CFG_RATE_NAV": 1}
        self.valsets = 0
        self.acks = 0
        self.naks = 0
        self.dropped_replies = 0
        self.epochs_sent = 0
        self.bytes_lost = 0  # output the host did not read in time (a full pty buffer)

    def __enter__(self) -> ReceiverEmulator:
        os.set_blocking(self._fd, False)
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join(timeout=5.0)

    def rates(self) -> dict[str, int]:
        """Output rate of each streamed message on this emulator's port, as configured so far."""
        return {m: self.settings.get(f"CFG_MSGOUT_UBX_{m.replace('-', '_')}_{self._port}", 0) for m in _STREAMED}

    def _period_s(self) -> float:
        return self.settings["CFG_RATE_MEAS"] * max(self.settings["CFG_RATE_NAV"], 1) / 1000.0 / self._speedup

    def _run(self) -> None:
        next_epoch = time.monotonic()
        while not self._stop.is_set():
            ready, _, _ = select.select([self._fd], [], [], 0.002)
            if ready:
                self._receive()
            if self.rates()["NAV-PVT"] > 0 and time.monotonic() >= next_epoch:
                self._send_epoch()
                next_epoch = max(next_epoch + self._period_s(), time.monotonic() - self._period_s())

    def _receive(self) -> None:
        try:
            data = os.read(self._fd, 4096)
        except (BlockingIOError, OSError):  # EIO: the host side is not open (yet, or any more)
            time.sleep(0.002)
            return
        for message in self._reader.feed(data):
            if message.identity == "CFG-VALSET":
                self._answer_valset(message)

    def _answer_valset(self, message: object) -> None:
        self.valsets += 1
        items = {k: int(v) for k, v in vars(message).items() if k.startswith("CFG_")}
        if self._nak_keys & items.keys():
            self.naks += 1
            self._send(UBXMessage("ACK", "ACK-NAK", GET, clsID=0x06, msgID=0x8A).serialize())
            return
        if self._drop_left > 0:  # the request was heard and applied; only the reply goes missing
            self._drop_left -= 1
            self.dropped_replies += 1
            self.settings.update(items)
            return
        self.settings.update(items)
        self.acks += 1
        self._send(UBXMessage("ACK", "ACK-ACK", GET, clsID=0x06, msgID=0x8A).serialize())

    def _send_epoch(self) -> None:
        truth = self._track(self.epochs_sent, self.settings["CFG_RATE_MEAS"])
        self._send(epoch_burst(truth, self.rates(), self.epochs_sent))
        self.epochs_sent += 1

    def _send(self, data: bytes) -> None:
        try:
            written = os.write(self._fd, data)
        except (BlockingIOError, OSError):
            written = 0
        self.bytes_lost += len(data) - written
