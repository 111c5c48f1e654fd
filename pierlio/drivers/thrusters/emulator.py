"""A microcontroller emulator: the reference firmware (firmware.py) running in a thread on a file descriptor.

Give it the master end of a pseudo-terminal (``os.openpty()``) and open the slave end with pyserial on the
PC side: the bytes then go through a real tty, with real timing, exactly as they would over USB serial.
The emulator can also inject faults the tests need (line noise) without touching the firmware logic.
"""

from __future__ import annotations

import os
import select
import threading
import time
from collections.abc import Callable

from pierlio.core.errors import TransportError
from pierlio.drivers.thrusters.firmware import Firmware, FirmwareConfig
from pierlio.drivers.thrusters.protocol import LinkState, Pwm4

# How long one loop iteration may sleep waiting for bytes: the firmware's watchdog resolution.
_POLL_S = 0.001


class EmulatorThread:
    """Run :class:`Firmware` against ``fd`` until :meth:`stop`; use as a context manager.

    ``fd`` is not closed by the emulator: the caller opened it and closes it.
    """

    def __init__(
        self,
        fd: int,
        config: FirmwareConfig | None = None,
        clock_ns: Callable[[], int] = time.monotonic_ns,
    ) -> None:
        self._fd = fd
        self._clock_ns = clock_ns
        self.firmware = Firmware(config or FirmwareConfig(), clock_ns())
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="thruster-emulator", daemon=True)
        self._inject = bytearray()
        self.error: BaseException | None = None
        # Every change of (state, outputs), stamped: lets a test prove what the ESCs saw, not just the end.
        self.history: list[tuple[int, LinkState, Pwm4]] = []

    def __enter__(self) -> EmulatorThread:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def start(self) -> None:
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)
        if self.error is not None:
            raise TransportError(f"thruster emulator failed: {self.error}") from self.error

    def inject(self, data: bytes) -> None:
        """Send raw bytes to the PC ahead of the next reply (to test the PC's decoder on junk)."""
        with self._lock:
            self._inject += data

    def _run(self) -> None:
        try:
            while not self._stop.is_set():
                ready, _, _ = select.select([self._fd], [], [], _POLL_S)
                data = os.read(self._fd, 4096) if ready else b""
                with self._lock:
                    out = self._step(data, self._clock_ns())
                if out:
                    os.write(self._fd, out)
        except OSError as err:
            # EIO on the master end means the PC side closed its tty: a normal end while stopping.
            if not self._stop.is_set():
                self.error = err

    def _step(self, data: bytes, now_ns: int) -> bytes:
        fw = self.firmware
        before = (fw.state, fw.pwm_out_us)
        out = bytes(self._inject) + (fw.receive(data, now_ns) if data else b"") + fw.tick(now_ns)
        self._inject.clear()
        if (fw.state, fw.pwm_out_us) != before:
            self.history.append((now_ns, fw.state, fw.pwm_out_us))
        return out
