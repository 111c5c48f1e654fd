"""The serial transport to the receiver (pyserial): open, write, read-with-timeout, close.

Kept apart from the protocol so that the configure sequence and the fix reader run unchanged over a
pseudo-terminal in tests, a USB CDC port on the boat, or a recorded file.
"""

from __future__ import annotations

from types import TracebackType

import serial

from pierlio.core.errors import TransportError

DEFAULT_BAUD = 38_400  # the ZED-F9P's factory UART1 rate


class SerialLink:
    """A pyserial port; every failure surfaces as a TransportError naming the port."""

    def __init__(self, port: str, baudrate: int = DEFAULT_BAUD) -> None:
        self.port = port
        try:
            self._serial = serial.Serial(port=port, baudrate=baudrate, timeout=0, write_timeout=2.0)
        except (serial.SerialException, OSError, ValueError) as err:
            raise TransportError(f"{port}: cannot open serial port: {err}") from err

    def write(self, data: bytes) -> None:
        try:
            self._serial.write(data)
            self._serial.flush()
        except (serial.SerialException, OSError) as err:
            raise TransportError(f"{self.port}: write failed: {err}") from err

    def read(self, timeout_s: float) -> bytes:
        """What arrives within ``timeout_s`` (at least one byte unless it runs out; 0 means poll)."""
        try:
            self._serial.timeout = max(timeout_s, 0.0)
            first = bytes(self._serial.read(1))
            if not first:
                return b""
            waiting = int(self._serial.in_waiting)
            return first + (bytes(self._serial.read(waiting)) if waiting else b"")
        except (serial.SerialException, OSError) as err:
            raise TransportError(f"{self.port}: read failed: {err}") from err

    def close(self) -> None:
        try:
            self._serial.close()
        except (serial.SerialException, OSError) as err:
            raise TransportError(f"{self.port}: close failed: {err}") from err

    def __enter__(self) -> SerialLink:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()
