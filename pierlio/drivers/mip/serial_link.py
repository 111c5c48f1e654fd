"""The byte transport a MIP device is reached through, and its pyserial implementation.

The device logic only needs ``write`` and a ``read`` that waits at most a given time, so tests and other
links (a pty, a socket) can stand in for a serial port.
"""

from __future__ import annotations

from typing import Protocol

import serial

from pierlio.core.errors import TransportError


class Transport(Protocol):
    """Anything that moves bytes to and from a device."""

    def write(self, data: bytes) -> None: ...

    def read(self, max_bytes: int, timeout_s: float) -> bytes:
        """Up to ``max_bytes`` bytes; returns as soon as some arrive, or b"" after ``timeout_s``."""
        ...

    def close(self) -> None: ...


class SerialLink:
    """A serial port opened with pyserial (8N1, no flow control: what the 3DM-GX5 uses)."""

    def __init__(self, port: str, baudrate: int = 115_200) -> None:
        self._name = port
        try:
            self._port = serial.Serial(port, baudrate=baudrate, timeout=0.0, write_timeout=2.0)
        except (serial.SerialException, OSError, ValueError) as err:
            raise TransportError(f"cannot open serial port {port}: {err}") from err

    def write(self, data: bytes) -> None:
        try:
            self._port.write(data)
            self._port.flush()
        except (serial.SerialException, OSError) as err:
            raise TransportError(f"write to {self._name} failed: {err}") from err

    def read(self, max_bytes: int, timeout_s: float) -> bytes:
        try:
            # Block for the first byte only, then take whatever else is already waiting.
            self._port.timeout = max(timeout_s, 0.0)
            first: bytes = self._port.read(1)
            if not first:
                return b""
            waiting = min(int(self._port.in_waiting), max_bytes - 1)
            rest: bytes = self._port.read(waiting) if waiting > 0 else b""
            return first + rest
        except (serial.SerialException, OSError) as err:
            raise TransportError(f"read from {self._name} failed: {err}") from err

    def close(self) -> None:
        self._port.close()

    def __enter__(self) -> SerialLink:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
